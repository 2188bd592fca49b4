//! The capture-ingest process: where frames come from, and when they are sent.
//!
//! [`schedule`] turns sequences into a time-ordered frame plan (pure, testable);
//! [`jsonl`] parses frames written as JSON Lines by another program; [`service`] publishes
//! them over iceoryx2 (or Zenoh, for capture on another machine) and announces the start and
//! stop of the source.
//!
//! The `cli` feature (on by default) derives [`IngestArgs`]'s command-line flags with clap and
//! builds the `asom-ingest` binary; a program embedding the service without it fills the settings
//! itself.

pub mod jsonl;
pub mod schedule;
pub mod service;

pub use service::{run, IngestArgs, SyntheticLoad};
