//! # asom-data
//!
//! Skeleton sequences for the model: a seeded synthetic action generator.
pub mod synth;
