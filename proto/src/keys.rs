//! Zenoh key expressions and iceoryx2 service names, defined once: the one table of names.
//! Every process builds its keys from [`Keys`]; a new key is added here, never written as a
//! string elsewhere.
//!
//! Under a namespace prefix (default `asom`):
//!
//! | key | what | payload |
//! |---|---|---|
//! | `asom/frames/<stream>` | frames from remote capture, into a recognizer | `SkeletonFrame` bytes |
//! | `asom/prediction/<stream>` | predictions, partial and final | `Prediction` |
//! | `asom/trace/<stream>` | winner trajectories, observed and simulated | `SimulatedTrace` |
//! | `asom/alive/recognizer/<id>` | liveliness token of a running recognizer | none |
//! | `asom/status/recognizer/<id>` | queryable: model, streams, counters | `RecognizerStatus` (JSON) |
//!
//! iceoryx2 services (same prefix): `asom/frames` (`SkeletonFrame`) and `asom/ingest-events`
//! (`IngestEvent`).

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    #[error("key prefix {prefix:?}: {reason}")]
    BadPrefix { prefix: String, reason: &'static str },
    #[error("recognizer id {id:?}: {reason}")]
    BadId { id: String, reason: &'static str },
}

/// The key expressions of one deployment namespace.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    prefix: String,
}

impl Default for Keys {
    fn default() -> Self {
        Keys { prefix: "asom".into() }
    }
}

fn check_chunks(text: &str) -> Result<(), &'static str> {
    if text.is_empty() {
        return Err("is empty");
    }
    if text.starts_with('/') || text.ends_with('/') || text.contains("//") {
        return Err("has an empty chunk (leading, trailing or double '/')");
    }
    if text.chars().any(|c| matches!(c, '*' | '$' | '?' | '#') || c.is_whitespace() || c.is_control()) {
        return Err("may not contain wildcards, '$', '?', '#' or whitespace");
    }
    Ok(())
}

impl Keys {
    pub fn new(prefix: &str) -> Result<Self, KeyError> {
        check_chunks(prefix).map_err(|reason| KeyError::BadPrefix { prefix: prefix.into(), reason })?;
        Ok(Keys { prefix: prefix.into() })
    }

    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// Checks a recognizer id: one key chunk.
    pub fn check_id(id: &str) -> Result<(), KeyError> {
        check_chunks(id).map_err(|reason| KeyError::BadId { id: id.into(), reason })?;
        if id.contains('/') {
            return Err(KeyError::BadId { id: id.into(), reason: "must be a single key chunk (no '/')" });
        }
        Ok(())
    }

    pub fn frames(&self, stream_id: u64) -> String {
        format!("{}/frames/{stream_id}", self.prefix)
    }

    pub fn all_frames(&self) -> String {
        format!("{}/frames/*", self.prefix)
    }

    pub fn prediction(&self, stream_id: u64) -> String {
        format!("{}/prediction/{stream_id}", self.prefix)
    }

    pub fn all_predictions(&self) -> String {
        format!("{}/prediction/*", self.prefix)
    }

    pub fn trace(&self, stream_id: u64) -> String {
        format!("{}/trace/{stream_id}", self.prefix)
    }

    pub fn all_traces(&self) -> String {
        format!("{}/trace/*", self.prefix)
    }

    pub fn recognizer_alive(&self, id: &str) -> String {
        format!("{}/alive/recognizer/{id}", self.prefix)
    }

    pub fn all_recognizers_alive(&self) -> String {
        format!("{}/alive/recognizer/*", self.prefix)
    }

    pub fn recognizer_status(&self, id: &str) -> String {
        format!("{}/status/recognizer/{id}", self.prefix)
    }

    pub fn all_recognizer_status(&self) -> String {
        format!("{}/status/recognizer/*", self.prefix)
    }

    /// The recognizer's swap-model queryable: a query with a model file's bytes as payload
    /// (or none: reload the file it was started with) replaces the model it serves.
    pub fn recognizer_swap(&self, id: &str) -> String {
        format!("{}/control/recognizer/{id}/swap-model", self.prefix)
    }

    pub fn all_recognizer_swap(&self) -> String {
        format!("{}/control/recognizer/*/swap-model", self.prefix)
    }

    /// A liveliness token naming the model a recognizer serves (16 hex digits), replaced
    /// when the model is: the token key itself carries no payload.
    pub fn recognizer_model(&self, id: &str, model_id: u64) -> String {
        format!("{}/alive/model/{id}/{model_id:016x}", self.prefix)
    }

    pub fn recognizer_models(&self, id: &str) -> String {
        format!("{}/alive/model/{id}/*", self.prefix)
    }

    /// The postures a model's neurons picture ([`crate::ModelPostures`]): a queryable every
    /// recognizer holding that model answers (16 hex digits, as the model token).
    pub fn model_postures(&self, model_id: u64) -> String {
        format!("{}/postures/model/{model_id:016x}", self.prefix)
    }

    pub fn all_model_postures(&self) -> String {
        format!("{}/postures/model/*", self.prefix)
    }

    /// The last chunk of a key, parsed as a stream id (`asom/prediction/17` -> 17).
    pub fn stream_of(key: &str) -> Option<u64> {
        key.rsplit('/').next()?.parse().ok()
    }

    /// iceoryx2 service carrying `SkeletonFrame`s.
    pub fn frame_service(&self) -> String {
        format!("{}/frames", self.prefix)
    }

    /// iceoryx2 service carrying `IngestEvent`s.
    pub fn ingest_event_service(&self) -> String {
        format!("{}/ingest-events", self.prefix)
    }

    /// iceoryx2 event service a publisher notifies after sending frames or ingest events.
    pub fn frames_ready_service(&self) -> String {
        format!("{}/frames-ready", self.prefix)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_built_under_the_prefix() {
        let k = Keys::new("lab/robot1").unwrap();
        assert_eq!(k.prediction(17), "lab/robot1/prediction/17");
        assert_eq!(k.all_traces(), "lab/robot1/trace/*");
        assert_eq!(k.recognizer_status("r1"), "lab/robot1/status/recognizer/r1");
        assert_eq!(Keys::stream_of(&k.prediction(17)), Some(17));
        assert_eq!(Keys::stream_of("asom/prediction/x"), None);
        assert_eq!(Keys::default().frame_service(), "asom/frames");
    }

    #[test]
    fn bad_prefixes_and_ids_are_refused() {
        for bad in ["", "/asom", "asom/", "a//b", "asom/*", "a b", "a$b", "a?b", "a#b"] {
            assert!(Keys::new(bad).is_err(), "{bad:?}");
        }
        assert!(Keys::check_id("r1").is_ok());
        assert!(Keys::check_id("a/b").is_err());
        assert!(Keys::check_id("**").is_err());
    }
}
