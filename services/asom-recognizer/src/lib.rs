//! The recognizer daemon.
//!
//! [`engine`] is the logic (per-stream state, validation, predictions with internal
//! simulation) and runs without any transport; [`service`] wires it to iceoryx2 (frames from
//! a capture process on this machine), Zenoh (frames from other machines; predictions,
//! traces, a liveliness token and a status queryable out) and the process's signals;
//! [`share`] decides which streams this recognizer serves when several share a namespace;
//! [`swap`] lets a new model take over without stopping; [`queue`] is a worker's input,
//! fair among streams so that one flooding stream cannot hold the others back; [`receive`]
//! fills the queues and says how far the input has been read; [`postures`] answers what a
//! model's neurons picture, for drawing what a trace imagines.
//!
//! The `cli` feature (on by default) derives [`RecognizerArgs`]'s command-line flags with clap and
//! builds the `asom-recognizer` binary; a program embedding the service without it fills the settings
//! itself.

pub mod engine;
pub mod postures;
pub mod queue;
pub mod receive;
pub mod service;
pub mod share;
pub mod swap;

pub use engine::{Engine, EngineConfig, EngineError, Output, Rejection};
pub use service::{run, worker_count, RecognizerArgs};
pub use swap::SwappableEngine;
