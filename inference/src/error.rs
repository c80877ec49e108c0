//! What can go wrong in synthesis, each with what a user needs to act on it.

/// An error of the inference library.
#[derive(Debug, thiserror::Error)]
pub enum InferenceError {
    /// A configuration that makes no network or no training.
    #[error("configuration: {0}")]
    Config(String),
    /// A cloud the encoder cannot use.
    #[error("cloud: {0}")]
    Cloud(String),
    /// A checkpoint that cannot be read or written, naming the file and what is wrong.
    #[error("checkpoint {file}: {why}")]
    Checkpoint {
        /// The file.
        file: String,
        /// What is wrong.
        why: String,
    },
    /// Training data that cannot be used.
    #[error("training data: {0}")]
    Data(String),
    /// candle refused an operation (a shape bug or an allocation failure).
    #[error("tensor operation: {0}")]
    Tensor(#[from] candle_core::Error),
}
