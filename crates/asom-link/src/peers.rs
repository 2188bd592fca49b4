//! What the Zenoh peers tell each other besides predictions: decoding a sample by its
//! encoding, the recognizers' liveliness tokens, and their status queryables.

use asom_proto::Keys;

use crate::LinkError;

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

