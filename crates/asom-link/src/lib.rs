//! Transport settings shared by every asom process.
//!
//! The defaults never leave the machine: Zenoh runs as a peer with multicast scouting off,
//! the recognizer listens on `tcp/127.0.0.1:7447` and everything else connects there; nothing
//! listens on another address unless a config file or flag says so (`deploy/` holds configs
//! for real networks). iceoryx2 uses its default settings under a file prefix of our own, so
//! a test or a second deployment on the same machine can be isolated with `--iceoryx-prefix`.
//!
//! One module a concern: [`zenoh_config`] (the Zenoh config from a file and flags),
//! [`iceoryx`] (iceoryx2 settings and the two services), [`peers`] (liveliness and status
//! between processes), [`settings`] (`--settings FILE`), [`process`] (a process's `main`,
//! logging, runtime and signals).
//!
//! The settings are plain structs; with the `cli` feature (which the binaries enable) they
//! derive their command-line flags with clap, and `process::service_main` parses them.

pub mod iceoryx;
pub mod peers;
pub mod process;
pub mod settings;
pub mod zenoh_config;

use asom_proto::Keys;

pub use iceoryx::IceoryxArgs;
pub use peers::{decode_sample, follow_recognizers, query_status, recognizer_token, StatusReplies, TokenSubscriber};
#[cfg(feature = "cli")]
pub use process::service_main;
pub use process::{init_logging, runtime, wait_for_signal};
pub use settings::{expand_settings, SettingsError};
pub use zenoh_config::{Role, ZenohArgs, ZenohMode, DEFAULT_ENDPOINT};

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("zenoh config {path}: {reason}")]
    ZenohConfigFile { path: String, reason: String },
    #[error("zenoh setting {key} = {value}: {reason}")]
    ZenohSetting { key: String, value: String, reason: String },
    #[error("iceoryx2 config {path}: {reason}")]
    IceoryxConfigFile { path: String, reason: String },
    #[error("iceoryx2 prefix {prefix:?}: {reason}")]
    IceoryxPrefix { prefix: String, reason: String },
    #[error(transparent)]
    Key(#[from] asom_proto::KeyError),
    #[error("querying {key}: {reason}")]
    Query { key: String, reason: String },
}

/// The namespace of every key and service name.
#[derive(Clone, Debug)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct KeyArgs {
    /// Prefix of every Zenoh key and iceoryx2 service name.
    #[cfg_attr(feature = "cli", arg(long, env = "ASOM_KEY_PREFIX", default_value = "asom"))]
    pub key_prefix: String,
}

impl Default for KeyArgs {
    fn default() -> Self {
        KeyArgs { key_prefix: "asom".into() }
    }
}

impl KeyArgs {
    pub fn keys(&self) -> Result<Keys, LinkError> {
        Ok(Keys::new(&self.key_prefix)?)
    }
}

