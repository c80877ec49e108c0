//! One error type for the crate: every failure is one line naming the file and what is wrong
//! with it (the field, for a manifest or an episode's JSON).

/// What went wrong, naming the file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DatasetError {
    /// A file that cannot be used as it is.
    #[error("{path}: {what}")]
    File {
        /// The file (as given, or relative to the dataset).
        path: String,
        /// What is wrong with it.
        what: String,
    },
    /// A recording that cannot be read (bdg_record's own one-line error).
    #[error("{0}")]
    Recording(#[from] bdg_record::RecordError),
}

impl DatasetError {
    /// An error about `path`.
    pub fn at(path: impl std::fmt::Display, what: impl Into<String>) -> Self {
        DatasetError::File {
            path: path.to_string(),
            what: what.into(),
        }
    }
}
