//! Demonstrations and the training dataset.
//!
//! - [`trial`]: one grasp trial with the executor and the simulator in one process, lock-step,
//!   optionally recorded with the recorder's writer.
//! - [`demonstrator`]: grasps proposed from the true geometry, run, judged, kept when distinct.

pub mod demonstrator;
pub mod trial;
