//! Transport settings shared by every asom process.
//!
//! The defaults never leave the machine: Zenoh runs as a peer with multicast scouting off,
//! the recognizer listens on `tcp/127.0.0.1:7447` and everything else connects there; nothing
//! listens on another address unless a config file or flag says so (`deploy/` holds configs
//! for real networks). iceoryx2 uses its default settings under a file prefix of our own, so
//! a test or a second deployment on the same machine can be isolated with `--iceoryx-prefix`.

use std::path::PathBuf;

use asom_proto::Keys;
use clap::{Args, ValueEnum};

/// Where the recognizer listens by default, and where the others connect.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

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

/// Which side of the Zenoh link a process is on: it decides the default endpoints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Listens (the recognizer).
    Server,
    /// Connects (consumers, remote ingest).
    Client,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ZenohMode {
    Peer,
    Client,
    Router,
}

/// Zenoh settings. A config file (JSON5, Zenoh's own format) is read first; flags override it.
#[derive(Args, Clone, Debug, Default)]
pub struct ZenohArgs {
    /// Zenoh config file (JSON5). Without one: a peer on loopback, multicast scouting off.
    #[arg(long, env = "ASOM_ZENOH_CONFIG")]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh endpoints to listen on (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long = "listen")]
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long = "connect")]
    pub connect: Vec<String>,
    /// Zenoh mode (peer, or client of a router).
    #[arg(long, value_enum)]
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
        if !self.listen.is_empty() {
            set(&mut config, "listen/endpoints", json_list(&self.listen))?;
        }
        if !self.connect.is_empty() {
            set(&mut config, "connect/endpoints", json_list(&self.connect))?;
        }
        Ok(config)
    }
}

/// iceoryx2 settings.
#[derive(Args, Clone, Debug, Default)]
pub struct IceoryxArgs {
    /// iceoryx2 config file (TOML, iceoryx2's own format).
    #[arg(long, env = "ASOM_ICEORYX_CONFIG")]
    pub iceoryx_config: Option<PathBuf>,
    /// Prefix of iceoryx2's shared-memory files: processes only meet under the same prefix.
    #[arg(long, env = "ASOM_ICEORYX_PREFIX")]
    pub iceoryx_prefix: Option<String>,
}

impl IceoryxArgs {
    pub fn config(&self) -> Result<iceoryx2::config::Config, LinkError> {
        use iceoryx2::prelude::*;
        let mut config = match &self.iceoryx_config {
            Some(path) => {
                let fail = |reason: String| LinkError::IceoryxConfigFile { path: path.display().to_string(), reason };
                let file = FilePath::new(path.as_os_str().as_encoded_bytes()).map_err(|e| fail(format!("{e:?}")))?;
                iceoryx2::config::Config::from_file(&file).map_err(|e| fail(format!("{e:?}")))?
            }
            None => iceoryx2::config::Config::default(),
        };
        if let Some(prefix) = &self.iceoryx_prefix {
            let fail = |reason: String| LinkError::IceoryxPrefix { prefix: prefix.clone(), reason };
            if prefix.is_empty() || !prefix.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-') {
                return Err(fail("use letters, digits, '_' and '-'".into()));
            }
            config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| fail(format!("{e:?}")))?;
        }
        Ok(config)
    }
}

/// The namespace of every key and service name.
#[derive(Args, Clone, Debug)]
pub struct KeyArgs {
    /// Prefix of every Zenoh key and iceoryx2 service name.
    #[arg(long, env = "ASOM_KEY_PREFIX", default_value = "asom")]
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

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::prelude::{FileName, SemanticString};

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
        }
    }

    #[test]
    fn settings_files_become_flags_in_place() {
        let dir = std::env::temp_dir().join(format!("asom-settings-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("r.toml");
        std::fs::write(&file, "model = \"m.asom\"\npredict-every = 5\nidle-timeout = 1.5\nlisten = [\"tcp/127.0.0.1:1\", \"tcp/127.0.0.1:2\"]\ntrace-activity = true\nzenoh-frames = false\n").unwrap();
        let args: Vec<std::ffi::OsString> = ["asom", "recognizer", "--settings", file.to_str().unwrap(), "--predict-every", "2"].iter().map(Into::into).collect();
        let got: Vec<String> = expand_settings(args).unwrap().into_iter().map(|a| a.into_string().unwrap()).collect();
        let want = [
            "asom", "recognizer", "--idle-timeout", "1.5", "--listen", "tcp/127.0.0.1:1", "--listen", "tcp/127.0.0.1:2", "--model", "m.asom",
            "--predict-every", "5", "--trace-activity", "--predict-every", "2",
        ];
        assert_eq!(got, want);
        for (text, expected) in [("[asom]\nx = 1\n", "not a flag value"), ("Model = 1\n", "not a flag name"), ("model = \n", "settings file")] {
            std::fs::write(&file, text).unwrap();
            let err = expand_settings(vec!["a".into(), "--settings".into(), file.clone().into()]).unwrap_err().to_string();
            assert!(err.contains(expected) && err.contains("r.toml"), "{text} -> {err}");
        }
        assert!(expand_settings(vec!["a".into(), "--settings".into()]).is_err());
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
        let prefix = IceoryxArgs { iceoryx_prefix: Some("a/b".into()), ..Default::default() };
        assert!(prefix.config().is_err());
        let ok = IceoryxArgs { iceoryx_prefix: Some("asom_test_1".into()), ..Default::default() };
        assert_eq!(ok.config().unwrap().global.prefix, FileName::new(b"asom_test_1").unwrap());
    }
}

/// iceoryx2 service settings, the same in every process that opens the services (an opener
/// must not ask for more than the creator set up). A C++ or Python publisher uses these too
/// (`docs/wire-format.md`).
pub mod iceoryx {
    use asom_proto::{IngestEvent, Keys, SkeletonFrame};
    use iceoryx2::port::publisher::Publisher;
    use iceoryx2::port::subscriber::Subscriber;
    use iceoryx2::prelude::*;

    /// Frames a subscriber can hold before the oldest is overwritten (safe overflow): 4096
    /// frames is 1.4 s of 100 streams at 30 fps.
    pub const FRAME_QUEUE: usize = 4096;
    pub const EVENT_QUEUE: usize = 64;
    pub const MAX_PUBLISHERS: usize = 16;
    pub const MAX_SUBSCRIBERS: usize = 8;
    pub const MAX_NODES: usize = 32;

    pub type FramePublisher = Publisher<ipc::Service, SkeletonFrame, ()>;
    pub type FrameSubscriber = Subscriber<ipc::Service, SkeletonFrame, ()>;
    pub type EventPublisher = Publisher<ipc::Service, IngestEvent, ()>;
    pub type EventSubscriber = Subscriber<ipc::Service, IngestEvent, ()>;

    pub struct Ports {
        pub node: Node<ipc::Service>,
        pub frames: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, SkeletonFrame, ()>,
        pub events: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, IngestEvent, ()>,
    }

    /// Creates a node (after removing what crashed processes left behind) and opens or creates
    /// both services.
    pub fn open(config: &iceoryx2::config::Config, keys: &Keys, node_name: &str) -> Result<Ports, String> {
        let name = NodeName::new(node_name).map_err(|e| format!("node name {node_name:?}: {e:?}"))?;
        let node = NodeBuilder::new()
            .config(config)
            .name(&name)
            // Our processes handle SIGINT / SIGTERM themselves.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| format!("creating the iceoryx2 node: {e:?}"))?;
        node.try_cleanup_dead_nodes();
        let service_name = |s: String| -> Result<ServiceName, String> {
            ServiceName::new(&s).map_err(|e| format!("service name {s:?}: {e:?}"))
        };
        let frames = node
            .service_builder(&service_name(keys.frame_service())?)
            .publish_subscribe::<SkeletonFrame>()
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(FRAME_QUEUE)
            .history_size(0)
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| format!("opening iceoryx2 service {}: {e:?}", keys.frame_service()))?;
        let events = node
            .service_builder(&service_name(keys.ingest_event_service())?)
            .publish_subscribe::<IngestEvent>()
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(EVENT_QUEUE)
            .history_size(0)
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| format!("opening iceoryx2 service {}: {e:?}", keys.ingest_event_service()))?;
        Ok(Ports { node, frames, events })
    }
}

/// Expands `--settings FILE` into the flags the file sets, in its place.
///
/// The file is TOML with one key per long flag, without the dashes: `model = "m.asom"`,
/// `predict-every = 5`, `listen = ["tcp/127.0.0.1:7447"]` (repeated), `trace-activity = true`
/// (a switch; `false` leaves it off). Flags written after `--settings` override the file
/// (the commands accept a flag twice and keep the last).
pub fn expand_settings(args: Vec<std::ffi::OsString>) -> Result<Vec<std::ffi::OsString>, SettingsError> {
    let mut out = Vec::with_capacity(args.len());
    let mut iter = args.into_iter();
    while let Some(arg) = iter.next() {
        let path = if arg == "--settings" {
            Some(iter.next().ok_or(SettingsError::MissingPath)?)
        } else {
            arg.to_str().and_then(|a| a.strip_prefix("--settings=")).map(Into::into)
        };
        match path {
            Some(path) => out.extend(settings_flags(std::path::Path::new(&path))?),
            None => out.push(arg),
        }
    }
    Ok(out)
}

#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    #[error("--settings needs a file")]
    MissingPath,
    #[error("settings file {path}: {reason}")]
    File { path: String, reason: String },
}

fn settings_flags(path: &std::path::Path) -> Result<Vec<std::ffi::OsString>, SettingsError> {
    let fail = |reason: String| SettingsError::File { path: path.display().to_string(), reason };
    let text = std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))?;
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| fail(e.to_string()))?;
    let mut flags = Vec::new();
    for (key, value) in table {
        if key.is_empty() || !key.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-') || key == "settings" {
            return Err(fail(format!("key {key:?} is not a flag name (lowercase, digits, '-')")));
        }
        let flag = format!("--{key}");
        let scalar = |v: &toml::Value| -> Result<String, SettingsError> {
            match v {
                toml::Value::String(s) => Ok(s.clone()),
                toml::Value::Integer(i) => Ok(i.to_string()),
                toml::Value::Float(f) => Ok(f.to_string()),
                other => Err(fail(format!("{key}: {} is not a flag value", other.type_str()))),
            }
        };
        match &value {
            toml::Value::Boolean(true) => flags.push(flag.into()),
            toml::Value::Boolean(false) => {}
            toml::Value::Array(items) => {
                for item in items {
                    flags.push(flag.clone().into());
                    flags.push(scalar(item)?.into());
                }
            }
            v => {
                flags.push(flag.into());
                flags.push(scalar(v)?.into());
            }
        }
    }
    Ok(flags)
}

/// Resolves on SIGINT or SIGTERM (Ctrl-C elsewhere): how every asom process is told to stop.
pub async fn wait_for_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// Decodes a sample by its encoding (bincode unless it says JSON); the error names its key.
pub fn decode_sample<T: serde::de::DeserializeOwned>(sample: &zenoh::sample::Sample) -> Result<T, String> {
    let format = asom_proto::WireFormat::from_mime(&sample.encoding().to_string()).unwrap_or_default();
    asom_proto::decode(&sample.payload().to_bytes(), format).map_err(|e| format!("{}: {e}", sample.key_expr()))
}

/// A subscriber to the recognizers' liveliness tokens.
pub type TokenSubscriber = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// Follows the recognizers' liveliness tokens, the ones already up included (history).
pub async fn follow_recognizers(session: &zenoh::Session, keys: &Keys) -> Result<TokenSubscriber, LinkError> {
    let key = keys.all_recognizers_alive();
    session
        .liveliness()
        .declare_subscriber(&key)
        .history(true)
        .await
        .map_err(|e| LinkError::Query { key, reason: format!("subscribing to liveliness: {e}") })
}

/// A liveliness sample as (recognizer id, now alive).
pub fn recognizer_token(sample: &zenoh::sample::Sample) -> (String, bool) {
    let id = sample.key_expr().as_str().rsplit('/').next().unwrap_or("").to_string();
    (id, sample.kind() == zenoh::sample::SampleKind::Put)
}

/// What one round of [`query_status`] heard.
#[derive(Debug, Default)]
pub struct StatusReplies {
    pub statuses: Vec<asom_proto::RecognizerStatus>,
    /// Replies that were errors or did not decode, each named by its key.
    pub bad: Vec<String>,
}

/// Asks every recognizer's status queryable once (all of them, not only the nearest) and
/// collects what answers within `timeout`. A reply that does not decode is reported, not
/// fatal: one broken or hostile peer must not hide the others.
pub async fn query_status(session: &zenoh::Session, keys: &Keys, timeout: std::time::Duration) -> Result<StatusReplies, LinkError> {
    let key = keys.all_recognizer_status();
    let replies = session
        .get(&key)
        .target(zenoh::query::QueryTarget::All)
        .timeout(timeout)
        .await
        .map_err(|e| LinkError::Query { key: key.clone(), reason: e.to_string() })?;
    let mut out = StatusReplies::default();
    while let Ok(reply) = replies.recv_async().await {
        match reply.result() {
            Ok(sample) => match asom_proto::decode::<asom_proto::RecognizerStatus>(&sample.payload().to_bytes(), asom_proto::WireFormat::Json) {
                Ok(status) => out.statuses.push(status),
                Err(e) => out.bad.push(format!("{}: {e}", sample.key_expr())),
            },
            Err(e) => out.bad.push(format!("{key}: error reply {:?}", e.payload().try_to_string().unwrap_or_default())),
        }
    }
    Ok(out)
}

/// The `main` of a standalone service binary: `--settings` expansion, flag parsing, logging
/// (info unless ASOM_LOG says otherwise), and one error line naming the binary on failure.
pub fn service_main<C: clap::Parser, E: std::fmt::Display>(name: &str, run: impl FnOnce(C) -> Result<(), E>) -> std::process::ExitCode {
    let args = match expand_settings(std::env::args_os().collect()) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{name}: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    let cli = C::parse_from(args);
    init_logging(&std::env::var("ASOM_LOG").unwrap_or_else(|_| "info,zenoh=warn".into()));
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // `{:#}` prints an anyhow error with its whole chain of context.
            eprintln!("{name}: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Logging for every asom process: `tracing` to stderr, filtered by `filter` (e.g. `info`,
/// `asom_recognizer=debug`), plain text when stderr is not a terminal.
pub fn init_logging(filter: &str) {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_new(filter).unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .try_init();
}
