//! Demonstrations and the grasp dataset: trials run by the scripted demonstrator, and training
//! pairs (the object cloud perception makes of a trial's first camera frame, the 26 measured
//! joints of the grasp) from recorded trials.
//!
//! - [`trial`]: one grasp trial with the executor and the simulator in one process, lock-step,
//!   optionally recorded with the recorder's writer.
//! - [`demonstrator`]: grasps proposed from the true geometry, run, judged, kept when distinct.
//! - [`generate`]: demonstrations over the catalogue into a dataset folder (deterministic,
//!   resumable, sharded); [`merge`] joins shards.
//! - [`manifest`]: `manifest.json`, every trial and its outcome, checked on load, saved
//!   atomically.
//! - [`trial_file`]: a trial's recording read back (first frame bit for bit, cycles).
//! - [`annotate`]: which cycle's joints are the grasp.
//! - [`build`]: manifest → `pairs.safetensors` + `pairs.json` ([`pairs`]).
//! - [`avp`]: Unitree avp_teleoperate / xr_teleoperate episodes → trials of the same format.
//! - [`show`]: counts per object and split, a contact sheet of first frames with masks and
//!   the annotated palms.

pub mod annotate;
pub mod avp;
pub mod build;
pub mod demonstrator;
pub mod error;
pub mod generate;
pub mod manifest;
pub mod merge;
pub mod pairs;
pub mod show;
pub mod trial;
pub mod trial_file;

pub use error::DatasetError;
