//! Robot model: URDF → fixed-size kinematic chains.
