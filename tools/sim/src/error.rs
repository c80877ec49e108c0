//! Errors of the simulator library. Each says what was wrong and with which value.

use std::path::PathBuf;

/// Why a scene, a model or a command was refused.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scene file could not be read.
    #[error("cannot read scene file {path}: {source}")]
    ReadScene {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The scene text is not valid TOML for a [`crate::SceneConfig`].
    #[error("scene {origin} is not a valid scene: {source}")]
    ParseScene {
        /// File name or `<string>`.
        origin: String,
        /// The TOML error (with line and column).
        source: toml::de::Error,
    },
    /// A scene value is out of its range.
    #[error("scene value {field} = {value} is invalid: {reason}")]
    BadScene {
        /// Dotted path of the field, e.g. `object.mass_kg`.
        field: String,
        /// The value given.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
    /// A mesh object's file could not be read or made into a solid.
    #[error("{field}: mesh {path} {reason}")]
    Mesh {
        /// Dotted path of the field, e.g. `object.shape.path`.
        field: String,
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A name that breaks its rule.
    #[error("name = \"{name}\" is invalid: {reason}")]
    BadName {
        /// The name given.
        name: String,
        /// What it must be.
        reason: &'static str,
    },
    /// The object catalogue file could not be read, or its layout is wrong.
    #[error("catalogue {origin}: {detail}")]
    CatalogueFile {
        /// File name or `<string>`.
        origin: String,
        /// What is wrong, one line.
        detail: String,
    },
    /// An object of the catalogue is malformed or out of range.
    #[error("catalogue {origin}: object {object}: {detail}")]
    Catalogue {
        /// File name or `<string>`.
        origin: String,
        /// The object's name (or its position, `#3`, when it has none).
        object: String,
        /// The field and the rule, one line.
        detail: String,
    },
    /// The URDF text could not be parsed.
    #[error("robot model is not valid URDF: {0}")]
    ParseUrdf(#[from] urdf_rs::UrdfError),
    /// The URDF lacks something the simulator needs, or has something it cannot build.
    #[error("robot model: {0}")]
    Model(String),
    /// A physics period that is not a whole number of physics steps.
    #[error("period {period_s} s is not a positive whole number of {dt_s} s physics steps")]
    BadPeriod {
        /// The period asked for, s.
        period_s: f64,
        /// The physics step, s.
        dt_s: f64,
    },
}

/// Why a [`shm_schema::JointCommand`] was rejected (the previous targets stay in force).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// An unknown mode, or a target NaN, infinite or outside its joint limits.
    #[error("command rejected: {0}")]
    Invalid(#[from] shm_schema::ValidationError),
}
