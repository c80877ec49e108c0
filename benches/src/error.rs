//! The one error type of the harness library (the `bdg` binary wraps it in anyhow).

use shm_schema::ports::PortError;

/// Why a measurement could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A file, socket or process operation failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// An iceoryx2 port could not be opened or used.
    #[error(transparent)]
    Port(#[from] PortError),
    /// A peer process was started with arguments it does not understand, or misbehaved.
    #[error("bench peer: {0}")]
    Peer(String),
    /// Waiting for a peer or a child process took longer than it can take when healthy.
    #[error("timed out: {0}")]
    Timeout(String),
    /// The robot model or the scripted grasp could not be built.
    #[error("robot model: {0}")]
    Model(String),
    /// A figure could not be drawn or written.
    #[error("cannot draw {path}: {message}")]
    Plot {
        /// The PNG.
        path: String,
        /// plotters' reason.
        message: String,
    },
}

impl BenchError {
    /// An I/O error with what was being done.
    pub fn io(what: impl Into<String>, source: std::io::Error) -> Self {
        BenchError::Io {
            what: what.into(),
            source,
        }
    }
}
