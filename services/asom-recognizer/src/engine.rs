//! The recognizer's logic, without a transport: frames in, predictions and traces out.
//!
//! One [`Engine`] holds the trained pipeline and a table of live streams. The model's side of
//! a stream is one [`SequenceReader`]: each accepted frame is pushed into it, and a prediction
//! asks it for the action with the rest simulated up to the horizon; on a sequence's last
//! frame nothing is left to simulate. The offline `asom eval` reads sequences through the same
//! reader, so a stream and a file of the same frames get the same decisions.
//!
//! What is the service's stays here: the stream table, sequence numbers and sources,
//! counters, idle expiry and length caps, and the wire messages.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use asom_model::config::Architecture;
use asom_model::preprocess::FrameRejection;
use asom_model::{Pipeline, SequenceReader, Vec3};
use asom_proto::{
    Counters, FrameError, LayoutId, ModelInfo, Prediction, PredictionKind, SimulatedTrace, SkeletonFrame, StreamStatus,
};

/// How the engine predicts and when it forgets streams.
#[derive(Clone, Debug, PartialEq)]
pub struct EngineConfig {
    /// Publish a prediction every k accepted frames (1: every frame). Final recognitions are
    /// always published.
    pub predict_every: u32,
    /// Frames an action is assumed to last; predictions simulate up to it. `None`: the mean
    /// length of the model's training sequences.
    pub horizon_frames: Option<u32>,
    /// A stream with no frame for this long is recognised from what was seen and dropped.
    pub idle_timeout: Duration,
    /// Include the activity map in every trace (900 floats for a 30 x 30 map).
    pub trace_activity: bool,
    /// At most this many live streams; frames of further streams are rejected (bounded memory).
    pub max_streams: usize,
    /// A sequence without an END is recognised and restarted after this many frames.
    pub max_sequence_frames: u32,
}

impl Default for EngineConfig {
    fn default() -> Self {
        EngineConfig {
            predict_every: 1,
            horizon_frames: None,
            idle_timeout: Duration::from_secs(2),
            trace_activity: false,
            max_streams: 4096,
            max_sequence_frames: 3000,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EngineError {
    #[error("predict_every must be at least 1")]
    PredictEvery,
    #[error("horizon_frames must be at least 1")]
    Horizon,
    #[error("max_streams and max_sequence_frames must be at least 1")]
    Limits,
    #[error("the model's joint layout {0:?} has no wire layout id (known: kinect-v1, kinect-v2, azure-kinect, mediapipe-pose, florence)")]
    UnknownLayout(String),
}

/// Why a frame was not used. [`Rejection::code`] names its counter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejection {
    #[error(transparent)]
    Invalid(#[from] FrameError),
    #[error("layout {got} but the model was trained on {expected}")]
    LayoutMismatch { expected: &'static str, got: &'static str },
    #[error("sequence number {got} after {last}: out of order")]
    OutOfOrder { last: u64, got: u64 },
    #[error("sequence number {0} repeated")]
    Duplicate(u64),
    #[error("stream {stream} belongs to source {owner:#x}; source {other:#x} sent a frame for it")]
    OtherSource { stream: u64, owner: u64, other: u64 },
    #[error("{0} streams are live, the configured maximum")]
    TooManyStreams(usize),
    #[error("body axes undefined and no earlier good frame (hips coincide)")]
    Degenerate,
    #[error("the preprocessing refused the frame: {0}")]
    Unusable(String),
}

impl Rejection {
    pub fn code(&self) -> &'static str {
        match self {
            Rejection::Invalid(e) => e.code(),
            Rejection::LayoutMismatch { .. } => "layout_mismatch",
            Rejection::OutOfOrder { .. } => "out_of_order",
            Rejection::Duplicate(_) => "duplicate",
            Rejection::OtherSource { .. } => "stream_owned_by_other_source",
            Rejection::TooManyStreams(_) => "too_many_streams",
            Rejection::Degenerate => "degenerate",
            Rejection::Unusable(_) => "unusable",
        }
    }
}

/// A prediction and the trajectory it came from: what goes out on Zenoh.
#[derive(Clone, Debug, PartialEq)]
pub struct Output {
    pub prediction: Prediction,
    pub trace: SimulatedTrace,
}

/// One live stream: the model's reader of its current sequence and what the service tracks.
struct Stream<'m> {
    source_id: u64,
    body_id: u32,
    reader: SequenceReader<'m>,
    last_sequence: u64,
    last_capture_ns: u64,
    last_received_ns: u64,
    true_label: i32,
    last_seen: Instant,
    last_action: Option<usize>,
    /// Sequence-number gaps seen on this stream.
    frames_missing: u64,
}

pub struct Engine<'m> {
    model: &'m Pipeline,
    config: EngineConfig,
    layout: LayoutId,
    horizon: u32,
    info: ModelInfo,
    streams: HashMap<u64, Stream<'m>>,
    counters: Counters,
    frame_buffer: Vec<Vec3>,
}

impl<'m> Engine<'m> {
    /// An engine serving `model`, identified on the wire by `model_id`.
    pub fn new(model: &'m Pipeline, model_id: u64, config: EngineConfig) -> Result<Self, EngineError> {
        if config.predict_every == 0 {
            return Err(EngineError::PredictEvery);
        }
        if config.horizon_frames == Some(0) {
            return Err(EngineError::Horizon);
        }
        if config.max_streams == 0 || config.max_sequence_frames == 0 {
            return Err(EngineError::Limits);
        }
        let layout_name = &model.preprocessor().layout().name;
        let layout = LayoutId::from_name(layout_name)
            .filter(|l| l.joint_count() == model.preprocessor().layout().joint_count())
            .ok_or_else(|| EngineError::UnknownLayout(layout_name.clone()))?;
        let horizon = config.horizon_frames.unwrap_or_else(|| model.mean_training_frames().round().max(1.0) as u32);
        let grid = model.first_layer_grid();
        let info = ModelInfo {
            model_id,
            architecture: match model.config().architecture {
                Architecture::Asom => "asom".into(),
                Architecture::Som => "som".into(),
            },
            layout: layout.name().into(),
            classes: model.class_names().to_vec(),
            map_rows: grid.rows as u32,
            map_cols: grid.cols as u32,
            horizon_frames: horizon,
        };
        Ok(Engine {
            model,
            config,
            layout,
            horizon,
            info,
            streams: HashMap::new(),
            counters: Counters::default(),
            frame_buffer: Vec::new(),
        })
    }

    pub fn model_info(&self) -> &ModelInfo {
        &self.info
    }

    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    pub fn live_streams(&self) -> usize {
        self.streams.len()
    }

    /// Counts a payload that did not even parse as a frame.
    pub fn count_bad_payload(&mut self) {
        self.counters.payloads_rejected += 1;
    }

    fn reject(&mut self, why: Rejection) -> Rejection {
        *self.counters.frames_rejected.entry(why.code().to_string()).or_default() += 1;
        why
    }

    /// Takes one frame. Accepted frames may produce outputs (pushed to `out`): a prediction,
    /// and the final recognition of a sequence that this frame ended or restarted.
    /// A rejected frame changes nothing but the counters.
    pub fn on_frame(&mut self, frame: &SkeletonFrame, received_ns: u64, now: Instant, out: &mut Vec<Output>) -> Result<(), Rejection> {
        self.counters.frames_received += 1;
        let layout = frame.validate().map_err(|e| self.reject(e.into()))?;
        if layout != self.layout {
            return Err(self.reject(Rejection::LayoutMismatch { expected: self.layout.name(), got: layout.name() }));
        }
        if let Some(stream) = self.streams.get(&frame.stream_id) {
            if stream.source_id != frame.source_id {
                let why = Rejection::OtherSource { stream: frame.stream_id, owner: stream.source_id, other: frame.source_id };
                return Err(self.reject(why));
            }
            if !frame.is_start() {
                if frame.sequence == stream.last_sequence {
                    return Err(self.reject(Rejection::Duplicate(frame.sequence)));
                }
                if frame.sequence < stream.last_sequence {
                    return Err(self.reject(Rejection::OutOfOrder { last: stream.last_sequence, got: frame.sequence }));
                }
            }
        } else if self.streams.len() >= self.config.max_streams {
            return Err(self.reject(Rejection::TooManyStreams(self.streams.len())));
        }

        // A START on an open sequence: the old one was cut off; recognise what it had.
        if frame.is_start() {
            if let Some(old) = self.streams.remove(&frame.stream_id) {
                self.counters.streams_expired += 1;
                if let Some(o) = self.finish(frame.stream_id, old, PredictionKind::FinalExpired) {
                    out.push(o);
                }
            }
        }

        self.frame_buffer.clear();
        self.frame_buffer.extend(frame.joints().iter().map(|p| Vec3::from_array(*p)));
        let model = self.model;
        if !self.streams.contains_key(&frame.stream_id) {
            self.counters.streams_started += 1;
            self.streams.insert(
                frame.stream_id,
                Stream {
                    source_id: frame.source_id,
                    body_id: frame.body_id,
                    reader: model.reader(),
                    last_sequence: frame.sequence,
                    last_capture_ns: frame.capture_time_ns,
                    last_received_ns: received_ns,
                    true_label: frame.true_label,
                    last_seen: now,
                    last_action: None,
                    frames_missing: 0,
                },
            );
        } else if let Some(s) = self.streams.get_mut(&frame.stream_id) {
            // Gaps are frames that never reached us: counted, the sequence goes on.
            if frame.sequence > s.last_sequence + 1 {
                let gap = frame.sequence - s.last_sequence - 1;
                self.counters.frames_missing += gap;
                s.frames_missing += gap;
            }
        }
        let stream = self.streams.get_mut(&frame.stream_id).expect("inserted above");
        stream.last_sequence = frame.sequence;
        stream.last_seen = now;
        stream.last_capture_ns = frame.capture_time_ns;
        stream.last_received_ns = received_ns;
        stream.true_label = frame.true_label;
        stream.body_id = frame.body_id;
        if let Err(refused) = stream.reader.push(&self.frame_buffer) {
            let why = match refused {
                FrameRejection::Degenerate => Rejection::Degenerate,
                // Joint counts and finiteness were validated above: not expected, but counted.
                other => Rejection::Unusable(other.to_string()),
            };
            // An END still ends the sequence, with what was observed.
            if frame.is_end() {
                let old = self.streams.remove(&frame.stream_id).expect("present");
                if let Some(o) = self.finish(frame.stream_id, old, PredictionKind::FinalEnd) {
                    out.push(o);
                }
            }
            return Err(self.reject(why));
        }
        self.counters.frames_accepted += 1;
        let observed = stream.reader.observed() as u32;

        if frame.is_end() || observed >= self.config.max_sequence_frames {
            let kind = if frame.is_end() { PredictionKind::FinalEnd } else { PredictionKind::FinalLengthCap };
            let old = self.streams.remove(&frame.stream_id).expect("present");
            if let Some(o) = self.finish(frame.stream_id, old, kind) {
                out.push(o);
            }
        } else if observed % self.config.predict_every == 0 {
            let output = self.predict(frame.stream_id, PredictionKind::Partial);
            out.push(output);
        }
        Ok(())
    }

    /// A prediction for a live stream with the rest of the action simulated up to the horizon.
    fn predict(&mut self, stream_id: u64, kind: PredictionKind) -> Output {
        let stream = self.streams.get_mut(&stream_id).expect("caller checked");
        let prediction = stream.reader.predict(self.horizon as usize).expect("called after an accepted frame");
        let output = wire_output(&self.info, self.config.trace_activity, stream_id, stream, kind, prediction);
        stream.last_action = Some(output.prediction.action as usize);
        self.counters.predictions_published += 1;
        output
    }

    /// The final recognition of a stream leaving the table (none if it never had a usable frame).
    fn finish(&mut self, stream_id: u64, stream: Stream<'m>, kind: PredictionKind) -> Option<Output> {
        let prediction = stream.reader.finish()?;
        let output = wire_output(&self.info, self.config.trace_activity, stream_id, &stream, kind, prediction);
        self.counters.predictions_published += 1;
        self.counters.finals_published += 1;
        Some(output)
    }

    /// Streams of a source that announced it stopped: final recognitions, then forgotten.
    pub fn on_source_stopped(&mut self, source_id: u64, out: &mut Vec<Output>) {
        let ids: Vec<u64> = self.streams.iter().filter(|(_, s)| s.source_id == source_id).map(|(&id, _)| id).collect();
        self.close(ids, PredictionKind::FinalSourceStopped, out);
    }

    /// Streams idle for longer than the timeout: final recognitions, then forgotten.
    pub fn expire_idle(&mut self, now: Instant, out: &mut Vec<Output>) {
        let timeout = self.config.idle_timeout;
        let ids: Vec<u64> = self
            .streams
            .iter()
            .filter(|(_, s)| now.saturating_duration_since(s.last_seen) >= timeout)
            .map(|(&id, _)| id)
            .collect();
        self.counters.streams_expired += ids.len() as u64;
        self.close(ids, PredictionKind::FinalExpired, out);
    }

    /// Every live stream, recognised from what was seen (shutdown).
    pub fn close_all(&mut self, kind: PredictionKind, out: &mut Vec<Output>) {
        let ids: Vec<u64> = self.streams.keys().copied().collect();
        self.close(ids, kind, out);
    }

    fn close(&mut self, mut ids: Vec<u64>, kind: PredictionKind, out: &mut Vec<Output>) {
        ids.sort_unstable();
        for id in ids {
            if let Some(stream) = self.streams.remove(&id) {
                if let Some(o) = self.finish(id, stream, kind) {
                    out.push(o);
                }
            }
        }
    }

    /// The live streams, for the status queryable.
    pub fn stream_status(&self, now: Instant) -> Vec<StreamStatus> {
        let mut list: Vec<StreamStatus> = self
            .streams
            .iter()
            .map(|(&id, s)| StreamStatus {
                stream_id: id,
                body_id: s.body_id,
                source_id: s.source_id,
                frames_observed: s.reader.observed() as u32,
                last_sequence: s.last_sequence,
                frames_missing: s.frames_missing,
                last_action: s.last_action.map(|a| self.info.classes[a].clone()),
                idle_ms: now.saturating_duration_since(s.last_seen).as_millis() as u64,
            })
            .collect();
        list.sort_by_key(|s| s.stream_id);
        list
    }
}

/// The model's prediction as the wire's prediction and trace.
fn wire_output(
    info: &ModelInfo,
    with_activity: bool,
    stream_id: u64,
    stream: &Stream<'_>,
    kind: PredictionKind,
    prediction: asom_model::Prediction,
) -> Output {
    let asom_model::Prediction { recognition, trajectory, activity } = prediction;
    let (winners, observed) = (trajectory.winners, trajectory.observed);
    let simulated = winners.len() - observed;
    let prediction = Prediction {
        stream_id,
        body_id: stream.body_id,
        frame_sequence: stream.last_sequence,
        kind,
        frames_observed: observed as u32,
        frames_simulated: simulated as u32,
        simulated_fraction: simulated as f32 / winners.len() as f32,
        action: recognition.class as u32,
        action_name: info.classes[recognition.class].clone(),
        scores: recognition.scores,
        true_label: stream.true_label,
        model_id: info.model_id,
        capture_time_ns: stream.last_capture_ns,
        received_time_ns: stream.last_received_ns,
        published_time_ns: 0,
    };
    let trace = SimulatedTrace {
        stream_id,
        frame_sequence: stream.last_sequence,
        model_id: info.model_id,
        map_rows: info.map_rows,
        map_cols: info.map_cols,
        observed: winners[..observed].iter().map(|&w| w as u32).collect(),
        simulated: winners[observed..].iter().map(|&w| w as u32).collect(),
        activity: activity.filter(|_| with_activity),
    };
    Output { prediction, trace }
}

#[cfg(test)]
mod tests {
    use super::*;
    use asom_data::synth::{self, SynthConfig};
    use asom_model::PipelineConfig;

    fn model() -> (Pipeline, asom_model::Dataset) {
        small_model("", "")
    }

    /// A 10 x 10 A-SOM and SOM layer fitted briefly on two synthetic subjects, with extra
    /// `[preprocess]` and `[som]` lines.
    fn small_model(preprocess: &str, som: &str) -> (Pipeline, asom_model::Dataset) {
        let config = PipelineConfig::from_toml(&format!(
            "[preprocess]\nattention = \"all\"\n{preprocess}[asom]\nrows = 10\ncols = 10\nepochs = 3\n[som]\nrows = 10\ncols = 10\nepochs = 20\n{som}"
        ))
        .unwrap();
        let data = synth::dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
        (config.fit(&data, 1, &mut |_| {}).unwrap(), data)
    }

    fn frames_of(sequence: &asom_model::Sequence, stream: u64, source: u64) -> Vec<SkeletonFrame> {
        let n = sequence.frames.len();
        sequence
            .frames
            .iter()
            .enumerate()
            .map(|(i, joints)| {
                let mut f = SkeletonFrame::new(stream, i as u64, LayoutId::KinectV1);
                f.source_id = source;
                for (slot, j) in f.positions.iter_mut().zip(joints) {
                    *slot = j.to_array();
                }
                f.flags = if i == 0 { SkeletonFrame::START } else { 0 } | if i + 1 == n { SkeletonFrame::END } else { 0 };
                f
            })
            .collect()
    }

    #[test]
    fn a_streamed_sequence_ends_in_the_offline_decision_and_partials_simulate_to_the_horizon() {
        let (model, data) = model();
        let mut engine = Engine::new(&model, 42, EngineConfig { horizon_frames: Some(50), ..Default::default() }).unwrap();
        let now = Instant::now();
        for s in &data.sequences[..4] {
            let mut out = Vec::new();
            let frames = frames_of(&s.sequence, 1, 7);
            for f in &frames {
                engine.on_frame(f, 0, now, &mut out).unwrap();
            }
            assert_eq!(out.len(), frames.len(), "one output per frame");
            let first = &out[0].prediction;
            assert_eq!((first.kind, first.frames_observed, first.frames_simulated), (PredictionKind::Partial, 1, 49));
            assert_eq!(out[0].trace.simulated.len(), 49);
            let last = out.last().unwrap();
            assert_eq!(last.prediction.kind, PredictionKind::FinalEnd);
            assert_eq!(last.prediction.frames_simulated, 0);
            let offline = model.recognise(&s.sequence).unwrap();
            assert_eq!(last.prediction.action as usize, offline.class);
            assert_eq!(last.prediction.scores, offline.scores);
            assert_eq!(engine.live_streams(), 0, "END closes the stream");
        }
    }

    #[test]
    fn partials_are_read_by_the_readout_the_offline_pipeline_picks_for_their_simulated_share() {
        let (model, data) = small_model("", "simulated_readouts = [0.5]\n");
        let mut engine = Engine::new(&model, 42, EngineConfig { horizon_frames: Some(20), ..Default::default() }).unwrap();
        let s = &data.sequences[0];
        let mut out = Vec::new();
        for f in &frames_of(&s.sequence, 1, 7) {
            engine.on_frame(f, 0, Instant::now(), &mut out).unwrap();
        }
        let mut shares = Vec::new();
        for o in out.iter().filter(|o| o.prediction.kind == PredictionKind::Partial) {
            let p = &o.prediction;
            let offline = model.predict_from_prefix(&s.sequence, p.frames_observed as usize, p.frames_simulated as usize).unwrap();
            assert_eq!(p.scores, offline.recognition.scores, "{} observed + {} simulated", p.frames_observed, p.frames_simulated);
            shares.push(p.simulated_fraction);
        }
        // Both readouts were exercised: mostly imagined early partials, mostly observed late ones.
        assert!(shares.iter().any(|&f| f > 0.25) && shares.iter().any(|&f| f < 0.25), "{shares:?}");
    }

    #[test]
    fn a_canonical_model_reads_each_stream_on_the_side_its_movement_so_far_picks() {
        let (model, data) = small_model("mirror = \"canonical\"\n", "");
        let wave = &data.sequences.iter().find(|s| data.class_names[s.label] == "high wave").unwrap().sequence;
        let image = asom_model::Sequence { id: "mirrored".into(), frames: wave.frames.iter().map(|f| data.layout.mirror_image(f).unwrap()).collect() };
        let mut engine = Engine::new(&model, 42, EngineConfig { horizon_frames: Some(60), ..Default::default() }).unwrap();
        let mut sides = Vec::new();
        for (stream, sequence) in [(1, wave), (2, &image)] {
            let mut out = Vec::new();
            for f in &frames_of(sequence, stream, 7) {
                engine.on_frame(f, 0, Instant::now(), &mut out).unwrap();
            }
            for o in &out {
                let p = &o.prediction;
                let offline = model.predict_from_prefix(sequence, p.frames_observed as usize, p.frames_simulated as usize).unwrap();
                assert_eq!(p.scores, offline.recognition.scores, "stream {stream}, {} observed", p.frames_observed);
                let mut frames = model.preprocessor().encode(sequence).unwrap();
                sides.push((stream, model.preprocessor().orient(&mut frames, p.frames_observed as usize).unwrap()));
            }
        }
        // The right-handed wave is read as captured, its mirror image mirrored.
        let mirrored_share = |stream| sides.iter().filter(|s| s.0 == stream && s.1).count() as f64 / sides.iter().filter(|s| s.0 == stream).count() as f64;
        assert!(mirrored_share(1) < 0.2 && mirrored_share(2) > 0.8, "{} {}", mirrored_share(1), mirrored_share(2));
    }

    #[test]
    fn rejections_are_counted_and_leave_the_stream_intact() {
        let (model, data) = model();
        let mut engine = Engine::new(&model, 1, EngineConfig { predict_every: 1000, max_streams: 2, ..Default::default() }).unwrap();
        let now = Instant::now();
        let frames = frames_of(&data.sequences[0].sequence, 5, 7);
        let mut out = Vec::new();
        engine.on_frame(&frames[0], 0, now, &mut out).unwrap();
        engine.on_frame(&frames[1], 0, now, &mut out).unwrap();
        let mut nan = frames[2];
        nan.positions[0][0] = f32::NAN;
        assert_eq!(engine.on_frame(&nan, 0, now, &mut out).unwrap_err().code(), "non_finite");
        assert_eq!(engine.on_frame(&frames[1], 0, now, &mut out).unwrap_err().code(), "duplicate");
        // A START on the open stream restarts it; the cut-off sequence gets its final.
        out.clear();
        engine.on_frame(&frames[0], 0, now, &mut out).unwrap();
        assert_eq!(out[0].prediction.kind, PredictionKind::FinalExpired);
        assert_eq!(out[0].prediction.frames_observed, 2);
        let mut other = frames[3];
        other.source_id = 8;
        assert_eq!(engine.on_frame(&other, 0, now, &mut out).unwrap_err().code(), "stream_owned_by_other_source");
        let mut florence = frames[3];
        florence.layout_id = LayoutId::Florence as u32;
        florence.joint_count = 15;
        assert_eq!(engine.on_frame(&florence, 0, now, &mut out).unwrap_err().code(), "layout_mismatch");
        for stream in [6, 7] {
            let mut f = frames[0];
            f.stream_id = stream;
            let r = engine.on_frame(&f, 0, now, &mut out);
            assert_eq!(r.is_err(), stream == 7, "the third stream is over max_streams");
        }
        // A gap is counted as missing frames; the stream goes on.
        engine.on_frame(&frames[5], 0, now, &mut out).unwrap();
        let c = engine.counters();
        assert_eq!(c.frames_missing, 4);
        let per_stream = engine.stream_status(now);
        assert_eq!(per_stream.iter().find(|s| s.stream_id == 5).unwrap().frames_missing, 4, "counted on the stream too");
        assert_eq!(c.frames_rejected["too_many_streams"], 1);
        assert_eq!(c.frames_rejected.values().sum::<u64>(), 5);
        // Idle streams expire with their final recognition.
        let mut finals = Vec::new();
        engine.expire_idle(now + Duration::from_secs(60), &mut finals);
        assert_eq!(finals.len(), 2);
        assert!(finals.iter().all(|o| o.prediction.kind == PredictionKind::FinalExpired));
        assert_eq!(engine.live_streams(), 0);
    }

    #[test]
    fn bad_settings_are_refused() {
        let (model, _) = model();
        assert_eq!(Engine::new(&model, 1, EngineConfig { predict_every: 0, ..Default::default() }).err(), Some(EngineError::PredictEvery));
        assert_eq!(Engine::new(&model, 1, EngineConfig { horizon_frames: Some(0), ..Default::default() }).err(), Some(EngineError::Horizon));
        assert_eq!(Engine::new(&model, 1, EngineConfig { max_streams: 0, ..Default::default() }).err(), Some(EngineError::Limits));
    }
}
