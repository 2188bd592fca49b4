//! The Zenoh config of a process: a config file (JSON5, Zenoh's own format) read first, flags
//! over it, and without either a peer on loopback with multicast scouting off.

use std::path::PathBuf;


use crate::LinkError;

/// Where the recognizer listens by default, and where the others connect.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// The largest Zenoh message a process takes (a model file sent with a swap query is the
/// largest we send), unless its config file says otherwise.
pub const MAX_MESSAGE_BYTES: usize = 64 << 20;
const MAX_MESSAGE_KEY: &str = "transport/link/rx/max_message_size";
const ZENOH_DEFAULT_MAX_MESSAGE: &str = "1073741824";

/// Which side of the Zenoh link a process is on: it decides the default endpoints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Listens (the recognizer).
    Server,
    /// Connects (consumers, remote ingest).
    Client,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum ZenohMode {
    Peer,
    Client,
    Router,
}

/// Zenoh settings. A config file (JSON5, Zenoh's own format) is read first; flags override it.
#[derive(Clone, Debug, Default)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct ZenohArgs {
    /// Zenoh config file (JSON5). Without one: a peer on loopback, multicast scouting off.
    #[cfg_attr(feature = "cli", arg(long, env = "ASOM_ZENOH_CONFIG"))]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh endpoints to listen on (repeatable), e.g. tcp/127.0.0.1:7447.
    #[cfg_attr(feature = "cli", arg(long = "listen"))]
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to (repeatable), e.g. tcp/127.0.0.1:7447.
    #[cfg_attr(feature = "cli", arg(long = "connect"))]
    pub connect: Vec<String>,
    /// Zenoh mode (peer, or client of a router).
    #[cfg_attr(feature = "cli", arg(long, value_enum))]
    pub zenoh_mode: Option<ZenohMode>,
}

fn set(config: &mut zenoh::Config, key: &str, value: String) -> Result<(), LinkError> {
    config
        .insert_json5(key, &value)
        .map_err(|e| LinkError::ZenohSetting { key: key.into(), value, reason: e.to_string() })
}

fn json_list(items: &[String]) -> String {
    let quoted: Vec<String> = items.iter().map(|s| format!("{s:?}")).collect();
    format!("[{}]", quoted.join(","))
}

impl ZenohArgs {
    /// The Zenoh config for a process in `role`.
    pub fn config(&self, role: Role) -> Result<zenoh::Config, LinkError> {
        let mut config = match &self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| LinkError::ZenohConfigFile { path: path.display().to_string(), reason: e.to_string() })?,
            None => {
                let mut c = zenoh::Config::default();
                set(&mut c, "mode", "\"peer\"".into())?;
                set(&mut c, "scouting/multicast/enabled", "false".into())?;
                let (listen, connect): (&[&str], &[&str]) = match role {
                    Role::Server => (&[DEFAULT_ENDPOINT], &[]),
                    Role::Client => (&[], &[DEFAULT_ENDPOINT]),
                };
                let owned = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
                set(&mut c, "listen/endpoints", json_list(&owned(listen)))?;
                set(&mut c, "connect/endpoints", json_list(&owned(connect)))?;
                c
            }
        };
        if let Some(mode) = self.zenoh_mode {
            let m = match mode {
                ZenohMode::Peer => "\"peer\"",
                ZenohMode::Client => "\"client\"",
                ZenohMode::Router => "\"router\"",
            };
            set(&mut config, "mode", m.into())?;
        }
        // A client reaches everything through its router: it listens only if told to, and
        // waits for the router (started later, or restarting) instead of giving up.
        if self.zenoh_mode == Some(ZenohMode::Client) && self.zenoh_config.is_none() {
            set(&mut config, "listen/endpoints", "[]".into())?;
            set(&mut config, "connect/timeout_ms", "-1".into())?;
            set(&mut config, "connect/exit_on_failure", "false".into())?;
        }
        // Zenoh reassembles a message of up to 1 GiB from any peer by default: one bad or
        // hostile sender could make a process hold that much. Ours are frames (1,176 bytes),
        // predictions, statuses and model files (a Table 1 model is 4 MB), so 64 MiB bounds
        // it; a config file that sets another value keeps it.
        if config.get_json(MAX_MESSAGE_KEY).ok().as_deref() == Some(ZENOH_DEFAULT_MAX_MESSAGE) {
            set(&mut config, MAX_MESSAGE_KEY, MAX_MESSAGE_BYTES.to_string())?;
        }
        if !self.listen.is_empty() {
            set(&mut config, "listen/endpoints", json_list(&self.listen))?;
        }
        if !self.connect.is_empty() {
            set(&mut config, "connect/endpoints", json_list(&self.connect))?;
        }
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_stay_on_loopback_without_scouting() {
        for (role, listen, connect) in [
            (Role::Server, "[\"tcp/127.0.0.1:7447\"]", "[]"),
            (Role::Client, "[]", "[\"tcp/127.0.0.1:7447\"]"),
        ] {
            let c = ZenohArgs::default().config(role).unwrap();
            assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
            assert_eq!(c.get_json("listen/endpoints").unwrap().replace(' ', ""), listen);
            assert_eq!(c.get_json("connect/endpoints").unwrap().replace(' ', ""), connect);
            assert_eq!(c.get_json(MAX_MESSAGE_KEY).unwrap(), MAX_MESSAGE_BYTES.to_string());
        }
    }

    /// Every Zenoh config in deploy/ parses (they are only read here, never opened), and the
    /// loopback one is the built-in default.
    #[test]
    fn deploy_configs_are_valid_zenoh_configs() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/zenoh");
        let mut seen = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if let Err(e) = zenoh::Config::from_file(&path) {
                panic!("{}: {e}", path.display());
            }
            seen += 1;
        }
        assert_eq!(seen, 4);
        let file = ZenohArgs { zenoh_config: Some(dir.join("peer-loopback.json5")), ..Default::default() }.config(Role::Server).unwrap();
        let builtin = ZenohArgs::default().config(Role::Server).unwrap();
        for key in ["mode", "listen/endpoints", "connect/endpoints", "scouting/multicast/enabled"] {
            assert_eq!(file.get_json(key).unwrap(), builtin.get_json(key).unwrap(), "{key}");
        }
    }

    #[test]
    fn flags_override_and_bad_values_are_named() {
        let args = ZenohArgs { connect: vec!["tcp/127.0.0.1:9000".into()], ..Default::default() };
        let c = args.config(Role::Client).unwrap();
        assert!(c.get_json("connect/endpoints").unwrap().contains("9000"));
        let bad = ZenohArgs { listen: vec!["nonsense".into()], ..Default::default() };
        let err = bad.config(Role::Server).unwrap_err().to_string();
        assert!(err.contains("listen/endpoints"), "{err}");
        let missing = ZenohArgs { zenoh_config: Some("/nonexistent/z.json5".into()), ..Default::default() };
        assert!(missing.config(Role::Server).unwrap_err().to_string().contains("/nonexistent/z.json5"));
    }
}
