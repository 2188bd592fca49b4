//! The capture-ingest process: where frames come from, and when they are sent.
//!
//! [`schedule`] turns sequences into a time-ordered frame plan (pure, testable);
//! [`jsonl`] parses frames written as JSON Lines by another program; [`service`] publishes
//! them over iceoryx2 (or Zenoh, for capture on another machine) and announces the start and
//! stop of the source.

pub mod jsonl;
pub mod schedule;
pub mod service;

pub use service::{run, IngestArgs, SyntheticLoad};
