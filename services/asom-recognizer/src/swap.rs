//! Model hot swap: an [`Engine`] whose model can be replaced while its streams run.
//!
//! A [`SwappableEngine`] holds the engine of the model it serves now and the engines of
//! earlier models that still read streams begun on them. A frame goes to the engine that
//! reads its stream, unless it begins something new there (a START, or a continuous stream
//! between actions): then that engine lets the stream go (a marked sequence gets its final,
//! as a START gives it) and the current model reads it from this frame on. An older engine
//! with no stream left is dropped, its counters kept. So a sequence or action that began on
//! a model ends on it, every later one is read by the new model, and no frame is refused
//! because of the swap.

use std::sync::Arc;
use std::time::Instant;

use asom_model::Pipeline;
use asom_proto::{Counters, ModelInfo, PredictionKind, SkeletonFrame, StreamStatus};

use crate::engine::{Engine, EngineConfig, EngineError, Output, Rejection};

self_cell::self_cell!(
    /// An engine together with the model it borrows.
    struct ModelEngine {
        owner: Arc<Pipeline>,
        #[covariant]
        dependent: Engine,
    }
);

impl ModelEngine {
    fn build(model: Arc<Pipeline>, model_id: u64, config: &EngineConfig) -> Result<Self, EngineError> {
        ModelEngine::try_new(model, |m| Engine::new(m, model_id, config.clone()))
    }

    fn engine(&self) -> &Engine<'_> {
        self.borrow_dependent()
    }

    fn with<R>(&mut self, f: impl FnOnce(&mut Engine<'_>) -> R) -> R {
        self.with_dependent_mut(|_, engine| f(engine))
    }
}

/// Why a model cannot take over from the served one.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SwapError {
    #[error("the new model cannot be served: {0}")]
    Engine(#[from] EngineError),
    #[error("the new model cannot read frames of layout {served:?}, which the served model reads (it reads {reads}): restart the recognizer to change sensors")]
    OtherLayout { served: String, reads: String },
}

/// Checks that `model`, with these engine settings, can take over from a model of layout
/// `served_layout` (the frames coming in now are of it); its description if so.
pub fn check_successor(model: &Pipeline, model_id: u64, config: &EngineConfig, served_layout: &str) -> Result<ModelInfo, SwapError> {
    let engine = Engine::new(model, model_id, config.clone())?;
    if !engine.readable_layouts().contains(&served_layout) {
        return Err(SwapError::OtherLayout { served: served_layout.to_string(), reads: engine.readable_layouts().join(", ") });
    }
    Ok(engine.model_info().clone())
}

pub struct SwappableEngine {
    config: EngineConfig,
    current: ModelEngine,
    /// Engines of earlier models, newest last, each reading at least one stream.
    retiring: Vec<ModelEngine>,
    /// What retired engines counted.
    retired: Counters,
}

impl SwappableEngine {
    pub fn new(model: Arc<Pipeline>, model_id: u64, config: EngineConfig) -> Result<Self, EngineError> {
        let current = ModelEngine::build(model, model_id, &config)?;
        Ok(SwappableEngine { config, current, retiring: Vec::new(), retired: Counters::default() })
    }

    /// New streams and new sequences are read by `model` from now on; what is open goes on
    /// with the model it began on. On an error nothing changes.
    pub fn swap(&mut self, model: Arc<Pipeline>, model_id: u64) -> Result<(), EngineError> {
        let next = ModelEngine::build(model, model_id, &self.config)?;
        let previous = std::mem::replace(&mut self.current, next);
        self.retiring.push(previous);
        self.drop_finished();
        Ok(())
    }

    /// The model now served.
    pub fn model_info(&self) -> &ModelInfo {
        self.current.engine().model_info()
    }

    /// Earlier models still reading streams.
    pub fn retiring_models(&self) -> usize {
        self.retiring.len()
    }

    /// [`Engine::on_frame`] (or [`Engine::on_late_frame`] when `late`), on the engine that
    /// reads the frame's stream.
    pub fn read(&mut self, frame: &SkeletonFrame, received_ns: u64, now: Instant, late: bool, out: &mut Vec<Output>) -> Result<(), Rejection> {
        let read = |engine: &mut Engine<'_>, out: &mut Vec<Output>| {
            if late {
                engine.on_late_frame(frame, received_ns, now, out)
            } else {
                engine.on_frame(frame, received_ns, now, out)
            }
        };
        let Some(at) = self.retiring.iter().position(|e| e.engine().has_stream(frame.stream_id)) else {
            return self.current.with(|e| read(e, out));
        };
        if !self.retiring[at].engine().begins_anew(frame) {
            let read = self.retiring[at].with(|e| read(e, out));
            self.drop_finished();
            return read;
        }
        let used = self.retiring[at].with(|e| e.hand_over(frame.stream_id, out));
        self.drop_finished();
        self.current.with(|e| {
            e.continue_segments(frame.stream_id, used);
            read(e, out)
        })
    }

    pub fn on_source_stopped(&mut self, source_id: u64, out: &mut Vec<Output>) {
        self.each(|e| e.on_source_stopped(source_id, out));
    }

    pub fn expire_idle(&mut self, read_until: Instant, waiting: impl Fn(u64) -> bool, out: &mut Vec<Output>) {
        self.each(|e| e.expire_idle(read_until, &waiting, out));
    }

    pub fn close_all(&mut self, kind: PredictionKind, out: &mut Vec<Output>) {
        self.each(|e| e.close_all(kind, out));
    }

    /// Every engine's counters, the retired ones' included.
    pub fn counters(&self) -> Counters {
        let mut total = self.retired.clone();
        total.add(self.current.engine().counters());
        for e in &self.retiring {
            total.add(e.engine().counters());
        }
        total
    }

    /// Every live stream, whichever model reads it.
    pub fn stream_status(&self, now: Instant) -> Vec<StreamStatus> {
        let mut list = self.current.engine().stream_status(now);
        for e in &self.retiring {
            list.extend(e.engine().stream_status(now));
        }
        list.sort_by_key(|s| s.stream_id);
        list
    }

    pub fn live_streams(&self) -> usize {
        self.current.engine().live_streams() + self.retiring.iter().map(|e| e.engine().live_streams()).sum::<usize>()
    }

    /// Runs `f` on every engine, oldest first, then drops the older ones left without streams.
    fn each(&mut self, mut f: impl FnMut(&mut Engine<'_>)) {
        for e in &mut self.retiring {
            e.with(&mut f);
        }
        self.current.with(&mut f);
        self.drop_finished();
    }

    fn drop_finished(&mut self) {
        let retired = &mut self.retired;
        self.retiring.retain(|e| {
            let live = e.engine().live_streams() > 0;
            if !live {
                retired.add(e.engine().counters());
            }
            live
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::tests::{frames_of, small_model_of_seed, unmarked};
    use asom_data::synth::{self, SynthConfig};
    use asom_proto::ActivityState;

    fn two_models() -> (Arc<Pipeline>, Arc<Pipeline>, asom_model::Dataset) {
        let (old, data) = small_model_of_seed("", "", 1);
        let (new, _) = small_model_of_seed("", "", 2);
        (Arc::new(old), Arc::new(new), data)
    }

    fn feed(engine: &mut SwappableEngine, frames: &[SkeletonFrame]) -> Vec<Output> {
        let mut out = Vec::new();
        for f in frames {
            engine.read(f, 0, Instant::now(), false, &mut out).expect("no frame refused");
        }
        out
    }

    /// A sequence open at the swap finishes on the model it began on, with the decision that
    /// model gives it offline; the stream's next sequence and a stream begun after the swap
    /// are read by the new model; no frame is refused; the old engine goes when its last
    /// stream ends, and what it counted stays counted.
    #[test]
    fn open_sequences_finish_on_their_model_and_new_ones_are_read_by_the_new_model() {
        let (old, new, data) = two_models();
        let (a, b) = (&data.sequences[0].sequence, &data.sequences[1].sequence);
        let mut engine = SwappableEngine::new(old.clone(), 1, EngineConfig::default()).unwrap();
        let first = frames_of(a, 1, 7);
        let half = first.len() / 2;
        let mut out = feed(&mut engine, &first[..half]);
        engine.swap(new.clone(), 2).unwrap();
        assert_eq!(engine.model_info().model_id, 2);
        assert_eq!(engine.retiring_models(), 1, "stream 1 is still read by the old model");
        out.extend(feed(&mut engine, &frames_of(b, 2, 7)[..3]));
        out.extend(feed(&mut engine, &first[half..]));
        assert_eq!(engine.retiring_models(), 0, "the old model's last stream ended");
        out.extend(feed(&mut engine, &frames_of(b, 1, 7)));

        let of = |stream: u64, model: u64| out.iter().filter(move |o| o.prediction.stream_id == stream && o.prediction.model_id == model);
        assert_eq!(of(1, 1).count(), first.len(), "every frame of the open sequence answered by the old model");
        let old_final = of(1, 1).next_back().unwrap();
        assert_eq!(old_final.prediction.kind, asom_proto::PredictionKind::FinalEnd);
        let offline = old.recognise(a).unwrap();
        assert_eq!((old_final.prediction.action as usize, &old_final.prediction.scores), (offline.class, &offline.scores));
        assert_eq!(of(2, 2).count(), 3, "a stream begun after the swap is the new model's");
        let new_final = of(1, 2).next_back().unwrap();
        assert_eq!(of(1, 2).count(), b.frames.len(), "the next sequence is the new model's, every frame");
        let offline = new.recognise(b).unwrap();
        assert_eq!((new_final.prediction.action as usize, &new_final.prediction.scores), (offline.class, &offline.scores));
        let counters = engine.counters();
        assert_eq!(counters.frames_accepted as usize, first.len() + 3 + b.frames.len());
        assert!(counters.frames_rejected.is_empty());
        assert_eq!(counters.finals_published, 2);
    }

    /// A START on a stream the old model reads ends its sequence there (`final_expired`, as
    /// one engine does) and begins the new one on the new model; idle streams of the old
    /// model expire from it.
    #[test]
    fn a_start_moves_a_stream_to_the_new_model_and_idle_old_streams_expire() {
        let (old, new, data) = two_models();
        let (a, b) = (&data.sequences[0].sequence, &data.sequences[1].sequence);
        let mut engine = SwappableEngine::new(old, 1, EngineConfig::default()).unwrap();
        feed(&mut engine, &frames_of(a, 1, 7)[..5]);
        feed(&mut engine, &frames_of(a, 3, 7)[..5]);
        engine.swap(new, 2).unwrap();
        let out = feed(&mut engine, &frames_of(b, 1, 7)[..4]);
        assert_eq!(out[0].prediction.kind, asom_proto::PredictionKind::FinalExpired);
        assert_eq!(out[0].prediction.model_id, 1);
        assert!(out[1..].iter().all(|o| o.prediction.model_id == 2 && o.prediction.kind == asom_proto::PredictionKind::Partial));
        assert_eq!(engine.retiring_models(), 1, "stream 3 is still open on the old model");
        let mut expired = Vec::new();
        engine.expire_idle(Instant::now() + std::time::Duration::from_secs(60), |_| false, &mut expired);
        assert_eq!(expired.iter().map(|o| (o.prediction.stream_id, o.prediction.model_id)).collect::<Vec<_>>(), [(3, 1), (1, 2)], "the older model's first");
        assert_eq!(engine.retiring_models(), 0);
        assert_eq!(engine.live_streams(), 0);
        assert_eq!(engine.counters().frames_accepted, 14);
    }

    /// A model that cannot read the layout of the frames coming in, or on which an accepted
    /// layout cannot be mapped, is refused before anything changes.
    #[test]
    fn a_successor_must_read_the_served_layout() {
        let (model, _, _) = two_models();
        let config = EngineConfig::default();
        assert_eq!(check_successor(&model, 5, &config, "kinect-v1").unwrap().model_id, 5);
        assert!(check_successor(&model, 5, &config, "kinect-v2").is_ok(), "a larger sensor's skeleton maps by name");
        let refused = check_successor(&model, 5, &config, "mediapipe-pose").unwrap_err();
        assert!(matches!(&refused, SwapError::OtherLayout { served, .. } if served == "mediapipe-pose"), "{refused}");
        let accept = EngineConfig { accept_layouts: vec![asom_model::layout::builtin_layouts().into_iter().find(|l| l.name == "florence").unwrap()], ..config };
        assert!(check_successor(&model, 5, &accept, "florence").is_ok(), "an accepted layout is read through its stand-ins");
    }

    /// A continuous stream goes on with its action on the old model and moves to the new one
    /// between actions: from that frame on it gets exactly the answers `asom eval
    /// --continuous` gives the rest of the stream with the new model, and its segments go on
    /// being numbered one higher each.
    #[test]
    fn a_continuous_stream_moves_between_actions_and_is_then_read_as_offline_by_the_new_model() {
        let (old, new, _) = two_models();
        let config = SynthConfig { subjects: 10, ..Default::default() };
        let continuous = asom_data::synth::continuous::ContinuousConfig { actions_per_stream: 4, ..Default::default() };
        let stream = asom_data::synth::continuous::stream(&config, &continuous, &synth::Subject::new(config.seed, 9), 0);
        let frames = unmarked(&stream.frames, 3, 1);
        let mut engine = SwappableEngine::new(old.clone(), 1, EngineConfig::default()).unwrap();
        let mut out = Vec::new();
        let mut swapped_after = None;
        for (i, f) in frames.iter().enumerate() {
            engine.read(f, 0, Instant::now(), false, &mut out).unwrap();
            let ended = out.last().is_some_and(|o| o.prediction.kind == asom_proto::PredictionKind::FinalSegment);
            if ended && swapped_after.is_none() {
                engine.swap(new.clone(), 2).unwrap();
                swapped_after = Some(i);
            }
        }
        let moved = swapped_after.expect("a segment ended") + 1;
        assert_eq!(engine.retiring_models(), 0, "the stream moved");
        let asserted = |o: &Output| (o.prediction.state == ActivityState::Action).then_some(o.prediction.action as usize);
        let horizon = new.mean_training_frames().round() as usize;
        let rest = asom_model::ContinuousStream { frames: stream.frames[moved..].to_vec(), labels: stream.labels[moved..].to_vec(), ..stream.clone() };
        let offline = asom_model::segment::read_stream(&new, &rest, horizon);
        assert!(out[..moved].iter().all(|o| o.prediction.model_id == 1));
        assert!(out[moved..].iter().all(|o| o.prediction.model_id == 2));
        assert_eq!(out[moved..].iter().map(asserted).collect::<Vec<_>>(), offline.asserted, "the new model's answers are asom eval's");
        let old_offline = asom_model::segment::read_stream(&old, &stream, old.mean_training_frames().round() as usize);
        assert_eq!(out[..moved].iter().map(asserted).collect::<Vec<_>>(), old_offline.asserted[..moved], "the old model's answers are asom eval's");
        let mut segments: Vec<u64> = out.iter().map(|o| o.prediction.segment_id).filter(|&s| s > 0).collect();
        segments.dedup();
        assert!(segments.len() >= 2, "an action after the swap: {segments:?}");
        assert_eq!(segments, (1..=segments.len() as u64).collect::<Vec<_>>(), "segment ids go on across the swap");
        assert_eq!(engine.counters().frames_accepted as usize, frames.len());
    }
}
