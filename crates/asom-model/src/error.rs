//! Typed errors of the model library.

use thiserror::Error;

/// Everything that can go wrong configuring, fitting, using or loading a model.
#[derive(Debug, Error)]
pub enum ModelError {
    #[error("invalid configuration: {field}: {reason}")]
    InvalidConfig { field: String, reason: String },

    #[error("invalid joint layout {layout:?}: {reason}")]
    InvalidLayout { layout: String, reason: String },

    #[error("sequence {sequence}: frame {frame}: {reason}")]
    InvalidFrame { sequence: String, frame: usize, reason: String },

    #[error("sequence {sequence}: {reason}")]
    InvalidSequence { sequence: String, reason: String },

    #[error("training data: {0}")]
    InvalidTrainingData(String),

    #[error("calibration: {0}")]
    Calibration(String),

    #[error("{0} is not supported by this architecture")]
    Unsupported(String),

    #[error("{path}: {reason}")]
    Io { path: String, reason: String },

    #[error("model file: {0}")]
    ModelFile(ModelFileError),
}

// Not `#[from]`: that would also make the file error the source, and a context chain would
// print it twice.
impl From<ModelFileError> for ModelError {
    fn from(e: ModelFileError) -> Self {
        ModelError::ModelFile(e)
    }
}

/// Why a model file could not be read.
#[derive(Debug, Error)]
pub enum ModelFileError {
    #[error("not an asom model file (magic bytes {found:02x?}, expected {expected:02x?})")]
    BadMagic { found: Vec<u8>, expected: Vec<u8> },

    #[error("format version {found} is newer than this build understands (up to {supported}); upgrade asom")]
    NewerVersion { found: u32, supported: u32 },

    #[error("format version {found} is not supported (this build reads {supported}); retrain the model with this build")]
    UnsupportedVersion { found: u32, supported: u32 },

    #[error("truncated: {what} needs {needed} bytes, only {available} present")]
    Truncated { what: &'static str, needed: u64, available: u64 },

    #[error("payload of {declared} bytes exceeds the limit of {limit} bytes")]
    TooLarge { declared: u64, limit: u64 },

    #[error("{extra} unexpected bytes after the payload")]
    TrailingBytes { extra: u64 },

    #[error("checksum mismatch (stored {stored:08x}, computed {computed:08x}): the file is corrupted")]
    ChecksumMismatch { stored: u32, computed: u32 },

    #[error("payload does not decode: {0}")]
    Decode(String),

    #[error("payload decodes but is inconsistent: {0}")]
    Inconsistent(String),

    #[error("encoding failed: {0}")]
    Encode(String),
}

pub type Result<T, E = ModelError> = std::result::Result<T, E>;

pub(crate) fn invalid_config(field: &str, reason: impl Into<String>) -> ModelError {
    ModelError::InvalidConfig { field: field.to_string(), reason: reason.into() }
}
