//! iceoryx2: the settings of a process (config file, shared-memory prefix) and the three
//! services every process opens with the same parameters (an opener must not ask for more
//! than the creator set up): frames and ingest events (publish-subscribe), and the event
//! service a publisher notifies after sending, so that a recognizer sleeps until there is
//! something to read instead of polling. A C++ or Python publisher uses these too
//! (`docs/wire-format.md`).

use std::path::PathBuf;

use asom_proto::{IngestEvent, Keys, SkeletonFrame};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::LinkError;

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
/// Told after frames or ingest events were sent (`<prefix>/frames-ready`).
pub type WakeNotifier = Notifier<ipc::Service>;
/// Sleeps until a publisher says it sent something.
pub type WakeListener = Listener<ipc::Service>;

pub struct Ports {
    pub node: Node<ipc::Service>,
    pub frames: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, SkeletonFrame, ()>,
    pub events: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, IngestEvent, ()>,
    /// The wake-up service: publishers notify it after a send, the recognizer listens.
    pub wake: iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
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
    let wake = node
        .service_builder(&service_name(keys.frames_ready_service())?)
        .event()
        .max_notifiers(MAX_PUBLISHERS)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| format!("opening iceoryx2 service {}: {e:?}", keys.frames_ready_service()))?;
    Ok(Ports { node, frames, events, wake })
}

/// What [`remove_domain`] found.
#[derive(Debug, PartialEq, Eq)]
pub enum DomainRemoval {
    /// Nothing of the domain is left; this many dead nodes' resources were reclaimed first.
    Removed { dead_nodes: usize },
    /// A node is still alive (or cannot be told dead): nothing was removed.
    InUse { nodes: usize },
}

/// Removes what an iceoryx2 domain (one prefix) holds once no process uses it: the resources
/// of nodes whose processes died (their ports, and the services left without ports), then the
/// domain's node counter, a 16-byte `<prefix>..._node.<version>.global_mgmt` file that
/// iceoryx2 keeps for as long as the domain might be used again. For a prefix made for one
/// run (the demo, the load test, a test), called after every process of the run has exited;
/// a daemon's fixed prefix keeps its one counter file across restarts and needs none of this.
/// While any node lives it removes nothing.
pub fn remove_domain(config: &iceoryx2::config::Config) -> Result<DomainRemoval, String> {
    let (mut in_use, mut dead) = (0, Vec::new());
    Node::<ipc::Service>::list(config, |node| {
        match node {
            NodeState::Dead(view) => dead.push(view),
            _ => in_use += 1,
        }
        CallbackProgression::Continue
    })
    .map_err(|e| format!("listing the iceoryx2 nodes: {e:?}"))?;
    if in_use > 0 {
        return Ok(DomainRemoval::InUse { nodes: in_use });
    }
    let dead_nodes = dead.len();
    for view in dead {
        view.try_remove_stale_resources().map_err(|e| format!("removing a dead node's resources: {e:?}"))?;
    }
    // SAFETY: no node of the domain is alive (checked above), and a per-run prefix is not
    // opened by anyone after its run: nobody holds or is about to take the counter.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(config) }
        .map_err(|e| format!("removing the domain's node counter: {e:?}"))?;
    Ok(DomainRemoval::Removed { dead_nodes })
}

/// The files a domain (one prefix) has under /dev/shm and under iceoryx2's root path: what
/// a process of it leaves behind, and what [`remove_domain`] removes.
pub fn domain_files(config: &iceoryx2::config::Config) -> Vec<PathBuf> {
    fn walk(dir: &std::path::Path, prefix: &[u8], out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let path = entry.path();
            if path.is_dir() {
                walk(&path, prefix, out);
            } else if entry.file_name().as_encoded_bytes().starts_with(prefix) {
                out.push(path);
            }
        }
    }
    let prefix = config.global.prefix.as_bytes();
    let root = PathBuf::from(String::from_utf8_lossy(config.global.root_path().as_bytes()).into_owned());
    let mut out = Vec::new();
    walk(std::path::Path::new("/dev/shm"), prefix, &mut out);
    walk(&root, prefix, &mut out);
    out
}

/// A prefix made for one run, removed ([`remove_domain`]) when this guard goes: declare it
/// before the processes of the run, so that it is dropped after they have exited.
pub struct PerRunDomain {
    config: iceoryx2::config::Config,
}

impl PerRunDomain {
    pub fn new(prefix: &str) -> Result<Self, LinkError> {
        Ok(PerRunDomain { config: IceoryxArgs { iceoryx_prefix: Some(prefix.to_string()), ..Default::default() }.config()? })
    }
}

impl Drop for PerRunDomain {
    fn drop(&mut self) {
        match remove_domain(&self.config) {
            Ok(DomainRemoval::Removed { .. }) => {}
            Ok(DomainRemoval::InUse { nodes }) => tracing::warn!(nodes, "the run's iceoryx2 files are left: a process of it is still running"),
            Err(e) => tracing::warn!("the run's iceoryx2 files are left: {e}"),
        }
    }
}

/// iceoryx2 settings.
#[derive(Clone, Debug, Default)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct IceoryxArgs {
    /// iceoryx2 config file (TOML, iceoryx2's own format).
    #[cfg_attr(feature = "cli", arg(long, env = "ASOM_ICEORYX_CONFIG"))]
    pub iceoryx_config: Option<PathBuf>,
    /// Prefix of iceoryx2's shared-memory files: processes only meet under the same prefix.
    #[cfg_attr(feature = "cli", arg(long, env = "ASOM_ICEORYX_PREFIX"))]
    pub iceoryx_prefix: Option<String>,
}

impl IceoryxArgs {
    pub fn config(&self) -> Result<iceoryx2::config::Config, LinkError> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iceoryx_prefixes_are_checked() {
        let prefix = IceoryxArgs { iceoryx_prefix: Some("a/b".into()), ..Default::default() };
        assert!(prefix.config().is_err());
        let ok = IceoryxArgs { iceoryx_prefix: Some("asom_test_1".into()), ..Default::default() };
        assert_eq!(ok.config().unwrap().global.prefix, FileName::new(b"asom_test_1").unwrap());
    }

    /// A clean exit leaves only the domain's node counter; removing the domain leaves nothing,
    /// and is refused while a node lives.
    #[test]
    fn a_domain_nobody_uses_is_removed_to_the_last_file() {
        let prefix = format!("asomu_{}_domain", std::process::id());
        let config = IceoryxArgs { iceoryx_prefix: Some(prefix.clone()), ..Default::default() }.config().unwrap();
        let keys = Keys::new("asom").unwrap();
        {
            let ports = open(&config, &keys, "domain-test").unwrap();
            let publisher = ports.frames.publisher_builder().create().unwrap();
            let subscriber = ports.frames.subscriber_builder().create().unwrap();
            let listener = ports.wake.listener_builder().create().unwrap();
            publisher.send_copy(SkeletonFrame::new(1, 0, asom_proto::LayoutId::KinectV1)).unwrap();
            assert!(subscriber.receive().unwrap().is_some());
            assert!(domain_files(&config).len() > 3, "{:?}", domain_files(&config));
            assert_eq!(remove_domain(&config).unwrap(), DomainRemoval::InUse { nodes: 1 });
            drop((publisher, subscriber, listener, ports));
        }
        let left = domain_files(&config);
        assert!(left.len() == 1 && left[0].to_string_lossy().ends_with(".global_mgmt"), "a clean exit left {left:?}");
        assert_eq!(remove_domain(&config).unwrap(), DomainRemoval::Removed { dead_nodes: 0 });
        assert_eq!(domain_files(&config), Vec::<PathBuf>::new());
    }
}
