//! # asom-data
//!
//! Skeleton sequences for the model: loaders for MSR Action3D, Florence 3D and a generic
//! CSV / JSON Lines format, each counting what it dropped or repaired, the evaluation protocols,
//! and (re-exported from `asom-synth`) the seeded synthetic action generator. No model code
//! here: loaders produce `asom_model::Dataset`s. With the `cli` feature (which the binaries
//! enable) the selection settings of [`select`] derive their command-line flags with clap.

pub mod continuous;
pub mod dropout;
pub mod florence;
pub mod generic;
pub mod layouts;
pub mod msr;
pub mod protocol;
pub mod report;
pub mod select;
/// The seeded synthetic action generator (its own crate, `asom-synth`, so that the model
/// crate's tests can use it without depending on the loaders).
pub use asom_synth as synth;

use std::path::Path;

use thiserror::Error;

/// Why a dataset could not be loaded.
#[derive(Debug, Error)]
pub enum LoadError {
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
    #[error("{0}")]
    Missing(String),
    #[error("{location}: {reason}")]
    Malformed { location: String, reason: String },
}

impl LoadError {
    pub(crate) fn io(path: &Path, e: std::io::Error) -> Self {
        LoadError::Io { path: path.display().to_string(), reason: e.to_string() }
    }
}

/// `ASOM_DATA_DIR` if it names a folder holding `msr-action3d/`: as given from the current
/// folder, else relative to `base` (tests and benchmarks run in their package's folder, while
/// a relative `ASOM_DATA_DIR` is meant from the workspace root).
pub fn data_dir_from_env(base: &Path) -> Option<std::path::PathBuf> {
    let dir = data_dir(None)?;
    [dir.clone(), base.join(&dir)].into_iter().find(|d| d.join("msr-action3d").is_dir())
}

/// The dataset folder: `--data-dir` if given, else `ASOM_DATA_DIR`.
pub fn data_dir(flag: Option<&Path>) -> Option<std::path::PathBuf> {
    flag.map(Path::to_path_buf).or_else(|| std::env::var_os("ASOM_DATA_DIR").map(Into::into))
}
