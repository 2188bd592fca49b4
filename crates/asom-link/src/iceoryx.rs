//! iceoryx2: the settings of a process (config file, shared-memory prefix) and the three
//! services every process opens with the same parameters (an opener must not ask for more
//! than the creator set up): frames and ingest events (publish-subscribe), and the event
//! service a publisher notifies after sending, so that a recognizer sleeps until there is
//! something to read instead of polling. A C++ or Python publisher uses these too
//! (`docs/wire-format.md`).

use std::path::PathBuf;

use asom_proto::{IngestEvent, Keys, SkeletonFrame};
use clap::Args;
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
}
