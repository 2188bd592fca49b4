//! # asom-model
//!
//! The architecture of Gharaee, "Predicting the intended action using internal simulation of
//! perception", as a library: pure computation, no I/O beyond its own model files, no async,
//! no global state, deterministic for a given seed. One module per layer, in the paper's order:
//!
//! 1. [`preprocess`]: ego-centred transform, scaling, attention, dynamics.
//! 2. [`asom`]: the associative self-organizing map (eqs. 1-8) and internal simulation.
//! 3. [`ordered`]: the ordered vector representation (eqs. 16-20).
//! 4. [`som`]: the SOM layer (eqs. 2, 3, 6, 7).
//! 5. [`output`]: the supervised output layer (eqs. 9-10, sign erratum fixed); or, in place
//!    of layers 4 and 5, a [`softmax`] readout on the ordered vectors (not in the paper).
//!
//! [`config::PipelineConfig`] holds the hyperparameters (defaults: Table 1) and fits a
//! [`pipeline::Pipeline`], which recognises sequences, predicts from prefixes with the rest
//! internally simulated, and saves itself as a versioned, checksummed [`model_file`]. Every
//! use of a fitted model, live or offline, reads sequences through one [`reader`], so a
//! stream and a file of the same frames get the same decisions; [`segment`] finds the actions
//! of a continuous stream (no START / END) and reads each through its own reader;
//! [`departure`] names a reading's first frames by the direction of the first movement;
//! [`calibration`] turns a prediction's margin into the probability that it is right;
//! [`simulation_quality`] measures how well the internal simulation continues an action.

pub mod asom;
pub mod augment;
pub mod calibration;
pub mod config;
pub mod departure;
pub mod error;
pub mod layout;
pub mod map;
pub mod metrics;
pub mod model_file;
pub mod ordered;
pub mod output;
pub mod pipeline;
pub mod preprocess;
pub mod reader;
pub mod rng;
pub mod schedule;
pub mod segment;
pub mod sequence;
pub mod simulation_quality;
pub mod som;
pub mod softmax;
pub mod tracking;
mod two_threads;

pub use config::PipelineConfig;
pub use error::{ModelError, ModelFileError};
pub use layout::JointLayout;
pub use pipeline::{Pipeline, Prediction, Recognition};
pub use reader::SequenceReader;
pub use segment::{Activity, ContinuousReader};
pub use sequence::{ContinuousDataset, ContinuousStream, Dataset, Frame, LabelledSequence, Sequence};
/// The 3-vector joints are carried in (re-exported so callers need no glam of their own).
pub use glam::Vec3;
