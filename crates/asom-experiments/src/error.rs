//! Typed errors of the experiments; each names what it was doing, the cause is its source.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// The plan or a setting does not make sense (named in the message).
    #[error("{0}")]
    Invalid(String),
    #[error("{what}")]
    Model {
        what: String,
        #[source]
        source: asom_model::ModelError,
    },
    #[error("{what}")]
    Load {
        what: String,
        #[source]
        source: asom_data::LoadError,
    },
    #[error("{}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("encoding JSON")]
    Json(#[from] serde_json::Error),
    /// A figure could not be drawn (no font, say).
    #[error("figure {}: {reason}", path.display())]
    Plot { path: PathBuf, reason: String },
    /// The load test's processes or links failed.
    #[error("{0}")]
    Loadtest(String),
}

pub type Result<T, E = ExperimentError> = std::result::Result<T, E>;

impl ExperimentError {
    pub(crate) fn model(what: impl Into<String>) -> impl FnOnce(asom_model::ModelError) -> Self {
        let what = what.into();
        move |source| ExperimentError::Model { what, source }
    }

    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| ExperimentError::Io { path, source }
    }
}
