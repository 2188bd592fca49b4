//! # asom-experiments
//!
//! The experiments around the model, as a library the `asom` binary drives with flags,
//! progress bars and printing, and that tests can call without it:
//!
//! - [`reproduce`]: the paper's Tables 2 and 3 under the paper's and the cross-subject
//!   protocols, over seeds, resumable, with [`results`] (the run records, the paper's own
//!   tables, the Markdown report) and, with the `plots` feature, [`figures`] (Figs. 2 and 3,
//!   confusion matrices, U-matrices) drawn by [`plot`].
//! - [`parallel`]: one work queue over the machine's cores, and the parallel evaluation
//!   `asom train`, `eval` and `demo` use.
//! - [`loadtest`]: synthetic streams through the real processes, measured at every hop with
//!   [`measure`]; [`processes`] supervises the children.

pub mod error;
#[cfg(feature = "plots")]
pub mod figures;
pub mod loadtest;
pub mod measure;
pub mod parallel;
#[cfg(feature = "plots")]
pub mod plot;
pub mod processes;
pub mod reproduce;
pub mod results;

pub use error::{ExperimentError, Result};

/// An error and its sources, joined by ": " (what `{:#}` shows for an anyhow error).
pub fn error_chain(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}
