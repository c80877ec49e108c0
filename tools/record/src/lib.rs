//! Recording a running stack to MCAP, and what is done with a recording afterwards.
//!
//! - [`recorder`]: `bdg-record`'s engine. Every service under a prefix is taken sample by sample
//!   and written, chunked and zstd-compressed, with the stack's own messages as JSON (with JSON
//!   Schemas, [`schemas`], [`json`]) and the camera, the cloud and the robot as Foxglove's
//!   well-known protobuf messages ([`visual`]), so Foxglove and any MCAP reader open it.
//! - [`reader`]: opening a recording (a one-line error for anything that is not a complete one).
//! - [`camera_frames`]: a recording's camera frames read back bit for bit (`bdg-camera --from`,
//!   the dataset builder).
//! - [`recover`]: a file left by a killed recorder → a valid MCAP of every complete chunk.
//! - [`trial_writer`]: a recording written message by message, without a running stack.
//! - [`replay`]: the recorded inputs fed to `Executor::step` cycle by cycle, the commands compared
//!   bit for bit with the recorded ones.
//!
//! - [`trial_writer`]: the same recording written from inside one process (trials run without
//!   the stack's processes).
//!
//! [`topics::CHANNELS`] lists every channel once.

pub mod camera_frames;
pub mod cli;
pub mod json;
pub mod reader;
pub mod recorder;
pub mod recover;
pub mod replay;
pub mod scan;
pub mod schemas;
pub mod stats;
pub mod topics;
pub mod trial_writer;
pub mod visual;
mod writer;

/// The git revision the recorder was built from (`unknown` outside a checkout).
pub const GIT_REVISION: &str = env!("BDG_GIT_REVISION");

/// What went wrong with a recording, in one line naming the file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RecordError {
    /// The file cannot be used as a recording.
    #[error("{path}: {what}")]
    Read {
        /// The file.
        path: String,
        /// What is wrong.
        what: String,
    },
    /// The file could not be written.
    #[error("{path}: {what}")]
    Write {
        /// The file.
        path: String,
        /// What failed.
        what: String,
    },
    /// A port of the stack could not be opened or read.
    #[error("{0}")]
    Port(String),
}

impl RecordError {
    /// A read error about `path`.
    pub fn read(path: &str, what: impl Into<String>) -> Self {
        RecordError::Read {
            path: path.to_string(),
            what: what.into(),
        }
    }
}
