//! What a model's neurons picture ([`ModelPostures`]), answered on Zenoh for consumers that draw
//! the imagined continuation of a trace (the dashboard). A trace carries winners; their
//! postures come once per model from here, under `<prefix>/postures/model/<model_id>`.
//!
//! The shelf keeps the encoded postures of the last few models served (a stream begun on the
//! model before a swap still sends traces of it for a while); answers are rate-limited, since
//! each is hundreds of kilobytes.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use anyhow::{anyhow, Result};
use asom_model::Pipeline;
use asom_proto::{encode, Keys, ModelPostures, WireFormat};
use tracing::{debug, warn};
use zenoh::key_expr::KeyExpr;
use zenoh::Wait;

use crate::service::{zenoh_encoding, AnswerBudget};

/// Models whose postures are kept: the one served and those before it.
const MODELS_KEPT: usize = 4;
/// Posture answers a second at most (each is the size of a map of postures).
const ANSWERS_PER_SECOND: f64 = 20.0;
/// Posture queries waiting to be answered; more are dropped by Zenoh's ring channel.
const QUERIES_WAITING: usize = 16;

/// The wire form of what `model`'s first-layer neurons picture.
pub fn model_postures(model: &Pipeline, model_id: u64) -> ModelPostures {
    let postures = model.neuron_postures();
    let layout = model.preprocessor().layout();
    let grid = model.first_layer_grid();
    ModelPostures {
        model_id,
        layout: layout.name.clone(),
        map_rows: grid.rows as u32,
        map_cols: grid.cols as u32,
        joints: postures.joints.iter().map(|&j| layout.joints[j].clone()).collect(),
        bones: postures.bones.iter().map(|&(child, parent)| [child as u32, parent as u32]).collect(),
        neck: postures.neck.iter().map(|&j| j as u32).collect(),
        positions: postures.positions,
    }
}

/// The last few models' postures, encoded once.
pub struct PostureShelf {
    keys: Keys,
    format: WireFormat,
    models: Mutex<VecDeque<(u64, zenoh::bytes::ZBytes)>>,
}

impl PostureShelf {
    pub fn new(keys: &Keys, format: WireFormat) -> Self {
        PostureShelf { keys: keys.clone(), format, models: Mutex::new(VecDeque::new()) }
    }

    /// Keeps `model`'s postures (the oldest beyond [`MODELS_KEPT`] go).
    pub fn add(&self, model: &Pipeline, model_id: u64) {
        let body = zenoh::bytes::ZBytes::from(encode(&model_postures(model, model_id), self.format));
        let mut models = self.models.lock().unwrap_or_else(|p| p.into_inner());
        models.retain(|(id, _)| *id != model_id);
        models.push_back((model_id, body));
        while models.len() > MODELS_KEPT {
            models.pop_front();
        }
    }

    /// Each kept model whose key meets `asked`, with its key.
    fn answers(&self, asked: &KeyExpr<'_>) -> Vec<(String, zenoh::bytes::ZBytes)> {
        let models = self.models.lock().unwrap_or_else(|p| p.into_inner());
        models
            .iter()
            .map(|(id, body)| (self.keys.model_postures(*id), body))
            .filter(|(key, _)| KeyExpr::try_from(key.as_str()).is_ok_and(|k| k.intersects(asked)))
            .map(|(key, body)| (key, body.clone()))
            .collect()
    }
}

/// The postures queryable on `<prefix>/postures/model/*`, answered from the shelf on the runtime.
pub fn declare(runtime: &tokio::runtime::Runtime, session: &zenoh::Session, keys: &Keys, shelf: Arc<PostureShelf>) -> Result<()> {
    let queryable = session
        .declare_queryable(keys.all_model_postures())
        .complete(false)
        .with(zenoh::handlers::RingChannel::new(QUERIES_WAITING))
        .wait()
        .map_err(|e| anyhow!("declaring the postures queryable: {e}"))?;
    let encoding = zenoh_encoding(shelf.format).with_schema("asom.ModelPostures.v1");
    runtime.spawn(async move {
        let (mut budget, mut dropped) = (AnswerBudget::new(ANSWERS_PER_SECOND), 0u64);
        while let Ok(query) = queryable.recv_async().await {
            if !budget.take() {
                dropped += 1;
                if dropped.is_power_of_two() {
                    warn!(dropped, "posture queries dropped unanswered: more than {ANSWERS_PER_SECOND} a second");
                }
                continue;
            }
            for (key, body) in shelf.answers(query.key_expr()) {
                if let Err(e) = query.reply(key, body).encoding(encoding.clone()).await {
                    debug!("posture reply failed: {e}");
                }
            }
        }
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use asom_proto::decode;


    /// The wire postures name the layout's joints, check out, and a shelf answers a model's
    /// key and the wildcard, keeps the last four models, and nothing else.
    #[test]
    fn the_shelf_answers_the_models_it_keeps() {
        let (model, _) = crate::engine::tests::model();
        let postures = model_postures(&model, 7);
        postures.check().unwrap();
        let grid = model.first_layer_grid();
        assert_eq!((postures.map_rows as usize, postures.map_cols as usize), (grid.rows, grid.cols));
        let layout = model.preprocessor().layout();
        assert!(postures.joints.iter().all(|j| layout.joints.contains(j)));

        let keys = Keys::default();
        let shelf = PostureShelf::new(&keys, WireFormat::Bincode);
        for id in 1..=5 {
            shelf.add(&model, id);
        }
        let asked = |key: &str| shelf.answers(&KeyExpr::try_from(key.to_string()).unwrap());
        assert_eq!(asked(&keys.all_model_postures()).len(), 4, "the oldest went");
        assert!(asked(&keys.model_postures(1)).is_empty());
        let one = asked(&keys.model_postures(5));
        assert_eq!(one.len(), 1);
        assert_eq!(one[0].0, keys.model_postures(5));
        let back: ModelPostures = decode(&one[0].1.to_bytes(), WireFormat::Bincode).unwrap();
        assert_eq!(back, model_postures(&model, 5));
    }
}
