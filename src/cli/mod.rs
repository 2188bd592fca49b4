//! The `asom` command line: one module per subcommand.

pub mod calibrate;
pub mod consumers;
pub mod continuous;
pub mod convert;
pub mod demo;
pub mod layouts;
pub mod live;
pub mod loadtest;
pub mod router;
pub mod progress;
pub mod record_frames;
pub mod reproduce;
pub mod swap;
pub mod train;

use std::path::Path;

use anyhow::{Context, Result};
use asom_model::PipelineConfig;

/// Reads a pipeline config file (TOML), or the given built-in default when there is none.
pub fn read_config(path: Option<&Path>, builtin: &str) -> Result<PipelineConfig> {
    match path {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading config {}", path.display()))?;
            PipelineConfig::from_toml(&text).with_context(|| format!("in config {}", path.display()))
        }
        None => PipelineConfig::from_toml(builtin).context("in the built-in config"),
    }
}

/// Says once, on stderr, that frames of another layout are read through a joint mapping.
pub fn say_mapping(mapping: &asom_model::layout::JointMapping, model_layout: &asom_model::JointLayout) {
    let stand_ins: Vec<&str> = mapping.stand_ins(model_layout).collect();
    let mirrored = if mapping.mirror { ", mirrored (the layouts' sides differ)" } else { "" };
    let stood = if stand_ins.is_empty() { String::new() } else { format!("; stood in for: {}", stand_ins.join(", ")) };
    eprintln!("reading {} frames as {} by joint name{mirrored}{stood}", mapping.from, mapping.to);
}

/// Prints a value as pretty JSON on stdout.
pub fn print_json<T: serde::Serialize>(value: &T) -> Result<()> {
    println!("{}", serde_json::to_string_pretty(value)?);
    Ok(())
}
