//! The recognizer's logic, without a transport: frames in, predictions and traces out.
//!
//! One [`Engine`] holds the trained pipeline and a table of live streams. The model's side of
//! a stream is one [`SequenceReader`]: each accepted frame is pushed into it, and a prediction
//! asks it for the action with the rest simulated up to the horizon; on a sequence's last
//! frame nothing is left to simulate. The offline `asom eval` reads sequences through the same
//! reader, so a stream and a file of the same frames get the same decisions.
//!
//! A stream whose frames carry no START / END marks is continuous: nobody cut it into
//! sequences, so a [`ContinuousReader`] finds where actions begin and end, reads each from
//! its own onset, and answers "no action" between them and "unknown" for an action it cannot
//! tell (`asom eval --continuous` calls the same reader on the same frames). Marked streams
//! are read as before, one sequence from START to END.
//!
//! What is the service's stays here: the stream table, sequence numbers and sources,
//! counters, idle expiry and length caps, and the wire messages.

use std::collections::{HashMap, VecDeque};
use std::time::{Duration, Instant};

use asom_model::config::Architecture;
use asom_model::preprocess::FrameRejection;
use asom_model::segment::{EndedSegment, LaggedAnswer};
use asom_model::layout::{builtin_layouts, JointMapping};
use asom_model::tracking::JointFill;
use asom_model::{Activity, ContinuousReader, JointLayout, Pipeline, SequenceReader, Vec3};
use asom_proto::{
    ActivityState, Counters, FrameError, ModelInfo, Prediction, PredictionKind, SimulatedTrace, SkeletonFrame, StreamStatus, MAX_JOINTS,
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
    /// Streams without START / END marks are continuous: actions are found in them (false:
    /// such a stream is one growing sequence, cut by `max_sequence_frames`).
    pub segment_unmarked: bool,
    /// Layouts besides the model's whose frames are read through a [`JointMapping`], with
    /// joints the frame's layout lacks stood in for. Without them, the model reads its own
    /// layout and every built-in layout that has all of its joints by name (the other order
    /// of the same sensor, a larger sensor's skeleton).
    pub accept_layouts: Vec<JointLayout>,
    /// Joints whose confidence is below this are filled by [`JointFill`]'s rule instead of
    /// being read as measured (0: every joint is read as sent).
    pub min_confidence: f32,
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
            segment_unmarked: true,
            accept_layouts: Vec::new(),
            min_confidence: 0.0,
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
    #[error("the model's joint layout {layout:?} has {joints} joints; a frame carries at most {MAX_JOINTS}")]
    LayoutTooLarge { layout: String, joints: usize },
    #[error("frames of layout {layout:?} cannot be read by this model: {reason}")]
    CannotMap { layout: String, reason: String },
}

/// Why a frame was not used. [`Rejection::code`] names its counter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejection {
    #[error(transparent)]
    Invalid(#[from] FrameError),
    #[error("layout id {got} is not one this model reads (it reads {expected})")]
    LayoutMismatch { expected: String, got: u32 },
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

/// A prediction and the trajectory it came from: what goes out on Zenoh (no trace for "no
/// action").
#[derive(Clone, Debug, PartialEq)]
pub struct Output {
    pub prediction: Prediction,
    pub trace: Option<SimulatedTrace>,
}

/// Where a segment or sequence began, on the wire's terms.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Onset {
    id: u64,
    sequence: u64,
    time_ns: u64,
}

/// A frame of a continuous stream as it arrived: enough to name it in an answer about it.
#[derive(Clone, Copy, Debug)]
struct Recent {
    /// Its index among the stream's accepted frames.
    index: u64,
    sequence: u64,
    capture_ns: u64,
    true_label: i32,
}

/// Frames of a continuous stream remembered (`Recent`): more than the longest pre-roll the
/// detector reads and the longest answer lag.
const RECENT_FRAMES: usize = 64;
const _: () = assert!(RECENT_FRAMES > asom_model::config::MAX_ANSWER_LAG, "every frame an answer may still be owed about is remembered");

/// Segment onsets a continuous stream remembers for lagged answers.
const RECENT_ONSETS: usize = 8;

/// How the model reads a stream. Both variants are large (a reader with its map state); one
/// lives per stream, so boxing either would only add an allocation per stream.
#[allow(clippy::large_enum_variant)]
enum Reading<'m> {
    /// One sequence, START to END.
    Marked { reader: SequenceReader<'m>, onset: Onset },
    /// A continuous stream: segments found as it goes.
    Continuous {
        reader: ContinuousReader<'m>,
        /// The last frames, to name where a segment that begins on buffered frames began, and
        /// which frame a lagged answer is about (`segment.answer_lag`).
        recent: VecDeque<Recent>,
        onset: Option<Onset>,
        /// The onsets of the last few segments, for answers about frames of a segment that
        /// has ended or been followed by another (`segment.answer_lag`) or whose final lingers.
        onsets: VecDeque<Onset>,
        /// Added to the reader's segment ids: segments the stream had under an earlier model
        /// (a hot swap) keep their numbers, and the next is one higher.
        segment_base: u64,
    },
}

/// One live stream: the model's reading of it and what the service tracks.
struct Stream<'m> {
    source_id: u64,
    body_id: u32,
    reading: Reading<'m>,
    last_sequence: u64,
    last_capture_ns: u64,
    last_received_ns: u64,
    true_label: i32,
    last_seen: Instant,
    last_action: Option<usize>,
    /// Sequence-number gaps seen on this stream.
    frames_missing: u64,
    /// The fill rule's state for joints sent with a low confidence, and the layout it is of.
    fill: Option<(u32, JointFill)>,
}

/// A layout the engine reads: its joint count, and how its frames become the model's.
struct LayoutReading {
    layout: JointLayout,
    /// `None`: the model's own layout.
    mapping: Option<JointMapping>,
}

pub struct Engine<'m> {
    model: &'m Pipeline,
    config: EngineConfig,
    /// By wire id.
    layouts: HashMap<u32, LayoutReading>,
    horizon: u32,
    info: ModelInfo,
    streams: HashMap<u64, Stream<'m>>,
    counters: Counters,
    frame_buffer: Vec<Vec3>,
    raw_buffer: Vec<Vec3>,
    /// Segment ids continuous streams handed over by an earlier model's engine had used.
    segment_bases: HashMap<u64, u64>,
}

/// The layouts a model reads: its own, every built-in one that maps onto it without a stand-in,
/// and the accepted ones (which may stand joints in).
fn readable_layouts(pipeline: &Pipeline, accept: &[JointLayout]) -> Result<HashMap<u32, LayoutReading>, EngineError> {
    let model = pipeline.preprocessor().layout();
    if model.joint_count() > MAX_JOINTS {
        return Err(EngineError::LayoutTooLarge { layout: model.name.clone(), joints: model.joint_count() });
    }
    let mut layouts = HashMap::from([(model.id, LayoutReading { layout: model.clone(), mapping: None })]);
    for other in builtin_layouts().into_iter().filter(|l| l.id != model.id && l.joint_count() <= MAX_JOINTS) {
        if let Ok(mapping) = pipeline.mapping_from(&other) {
            if mapping.stand_ins(model).next().is_none() {
                layouts.insert(other.id, LayoutReading { layout: other, mapping: Some(mapping) });
            }
        }
    }
    for other in accept.iter().filter(|l| l.id != model.id) {
        let cannot = |reason: String| EngineError::CannotMap { layout: other.name.clone(), reason };
        if other.joint_count() > MAX_JOINTS {
            return Err(cannot(format!("{} joints; a frame carries at most {MAX_JOINTS}", other.joint_count())));
        }
        let mapping = pipeline.mapping_from(other).map_err(|e| cannot(e.to_string()))?;
        layouts.insert(other.id, LayoutReading { layout: other.clone(), mapping: Some(mapping) });
    }
    Ok(layouts)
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
        let layouts = readable_layouts(model, &config.accept_layouts)?;
        let horizon = config.horizon_frames.unwrap_or_else(|| model.mean_training_frames().round().max(1.0) as u32);
        let grid = model.first_layer_grid();
        let info = ModelInfo {
            model_id,
            architecture: match model.config().architecture {
                Architecture::Asom => "asom".into(),
                Architecture::Som => "som".into(),
            },
            layout: model.preprocessor().layout().name.clone(),
            classes: model.class_names().to_vec(),
            map_rows: grid.rows as u32,
            map_cols: grid.cols as u32,
            horizon_frames: horizon,
            confidence: if model.calibration().is_some() { "probability" } else { "margin" }.into(),
            members: 1 + model.voters().len() as u32,
        };
        Ok(Engine {
            model,
            config,
            layouts,
            horizon,
            info,
            streams: HashMap::new(),
            counters: Counters::default(),
            frame_buffer: Vec::new(),
            raw_buffer: Vec::new(),
            segment_bases: HashMap::new(),
        })
    }

    pub fn model_info(&self) -> &ModelInfo {
        &self.info
    }

    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The layouts whose frames this engine reads, by name, the model's first.
    pub fn readable_layouts(&self) -> Vec<&str> {
        let mut names: Vec<(bool, &str)> = self.layouts.values().map(|l| (l.mapping.is_some(), l.layout.name.as_str())).collect();
        names.sort_unstable();
        names.into_iter().map(|(_, name)| name).collect()
    }

    pub fn live_streams(&self) -> usize {
        self.streams.len()
    }

    fn reject(&mut self, why: Rejection) -> Rejection {
        *self.counters.frames_rejected.entry(why.code().to_string()).or_default() += 1;
        why
    }

    /// Takes one frame. Accepted frames may produce outputs (pushed to `out`): a prediction,
    /// and the final recognition of a sequence or segment that this frame ended or restarted.
    /// A rejected frame changes nothing but the counters.
    pub fn on_frame(&mut self, frame: &SkeletonFrame, received_ns: u64, now: Instant, out: &mut Vec<Output>) -> Result<(), Rejection> {
        self.read(frame, received_ns, now, true, out)
    }

    /// [`Engine::on_frame`] for a frame that waited too long to be worth a partial answer (the
    /// recognizer is behind): it is read as any other, and a final it brings goes out, but no
    /// partial prediction is made for it (counted as `partials_shed`). The stream's state and
    /// its finals are exactly what [`Engine::on_frame`] would leave.
    pub fn on_late_frame(&mut self, frame: &SkeletonFrame, received_ns: u64, now: Instant, out: &mut Vec<Output>) -> Result<(), Rejection> {
        self.read(frame, received_ns, now, false, out)
    }

    fn read(&mut self, frame: &SkeletonFrame, received_ns: u64, now: Instant, answer: bool, out: &mut Vec<Output>) -> Result<(), Rejection> {
        self.counters.frames_received += 1;
        self.admit(frame)?;
        self.open_stream(frame, received_ns, now, out);
        self.frame_in_model_layout(frame);
        let stream = self.streams.get_mut(&frame.stream_id).expect("opened above");
        if matches!(stream.reading, Reading::Marked { .. }) {
            self.read_marked(frame, answer, out)
        } else {
            self.read_continuous(frame, answer, out)
        }
    }

    /// The frame's joints in the model's layout, in `frame_buffer` (admitted frames of an open
    /// stream only): low-confidence joints filled in the frame's own layout, then mapped.
    fn frame_in_model_layout(&mut self, frame: &SkeletonFrame) {
        let Some(reading) = self.layouts.get(&frame.layout_id) else { return };
        self.raw_buffer.clear();
        self.raw_buffer.extend(frame.joints().iter().map(|p| Vec3::from_array(*p)));
        if self.config.min_confidence > 0.0 {
            if let Some(stream) = self.streams.get_mut(&frame.stream_id) {
                let fill = match &mut stream.fill {
                    Some((id, fill)) if *id == frame.layout_id => fill,
                    slot => &mut slot.insert((frame.layout_id, JointFill::new(&reading.layout, self.config.min_confidence))).1,
                };
                fill.apply(&reading.layout, &mut self.raw_buffer, &frame.confidence[..reading.layout.joint_count()]);
            }
        }
        match &reading.mapping {
            None => std::mem::swap(&mut self.frame_buffer, &mut self.raw_buffer),
            Some(mapping) => mapping.apply_into(&self.raw_buffer, &mut self.frame_buffer),
        }
    }

    /// The checks a frame passes before it touches a stream: valid, a layout the model reads,
    /// in order, from the stream's source, and room for a new stream.
    fn admit(&mut self, frame: &SkeletonFrame) -> Result<(), Rejection> {
        let layout = frame.validate().map_err(|e| self.reject(e.into()))?;
        match self.layouts.get(&layout) {
            None => {
                let expected = self.readable_layouts().join(", ");
                return Err(self.reject(Rejection::LayoutMismatch { expected, got: layout }));
            }
            Some(l) if l.layout.joint_count() != frame.joint_count as usize => {
                let why = Rejection::Invalid(FrameError::JointCount { layout: l.layout.name.clone(), expected: l.layout.joint_count(), got: frame.joint_count });
                return Err(self.reject(why));
            }
            Some(_) => {}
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
        Ok(())
    }

    /// Starts the frame's stream if it has none, after closing one this frame cuts off: a
    /// START on an open stream, or another body on a continuous one (a new person). An END on
    /// a continuous stream cuts nothing off: it is that stream's last frame
    /// ([`Engine::read_continuous`]).
    fn open_stream(&mut self, frame: &SkeletonFrame, received_ns: u64, now: Instant, out: &mut Vec<Output>) {
        let cut_off = self
            .streams
            .get(&frame.stream_id)
            .is_some_and(|s| frame.is_start() || (matches!(s.reading, Reading::Continuous { .. }) && s.body_id != frame.body_id));
        if cut_off {
            let old = self.streams.remove(&frame.stream_id).expect("present");
            self.counters.streams_expired += 1;
            self.finish(frame.stream_id, old, PredictionKind::FinalExpired, out);
        }
        let model = self.model;
        if let Some(s) = self.streams.get_mut(&frame.stream_id) {
            // Gaps are frames that never reached us: counted, the sequence goes on.
            if frame.sequence > s.last_sequence + 1 {
                let gap = frame.sequence - s.last_sequence - 1;
                self.counters.frames_missing += gap;
                s.frames_missing += gap;
            }
        } else {
            self.counters.streams_started += 1;
            let marked = frame.is_start() || frame.is_end() || !self.config.segment_unmarked;
            let segment_base = self.segment_bases.remove(&frame.stream_id).unwrap_or(0);
            let reading = if marked {
                Reading::Marked { reader: model.reader(), onset: Onset { id: 1, sequence: frame.sequence, time_ns: frame.capture_time_ns } }
            } else {
                Reading::Continuous { reader: model.continuous_reader(), recent: VecDeque::new(), onset: None, onsets: VecDeque::new(), segment_base }
            };
            self.streams.insert(
                frame.stream_id,
                Stream {
                    source_id: frame.source_id,
                    body_id: frame.body_id,
                    reading,
                    last_sequence: frame.sequence,
                    last_capture_ns: frame.capture_time_ns,
                    last_received_ns: received_ns,
                    true_label: frame.true_label,
                    last_seen: now,
                    last_action: None,
                    frames_missing: 0,
                    fill: None,
                },
            );
        }
        let stream = self.streams.get_mut(&frame.stream_id).expect("inserted above");
        stream.last_sequence = frame.sequence;
        stream.last_seen = now;
        stream.last_capture_ns = frame.capture_time_ns;
        stream.last_received_ns = received_ns;
        stream.true_label = frame.true_label;
        stream.body_id = frame.body_id;
    }

    /// A frame of a marked sequence: read, then the final at END or the length cap, else a
    /// prediction every `predict_every` frames (unless the frame came too late to `answer`).
    fn read_marked(&mut self, frame: &SkeletonFrame, answer: bool, out: &mut Vec<Output>) -> Result<(), Rejection> {
        let stream = self.streams.get_mut(&frame.stream_id).expect("caller checked");
        let Reading::Marked { reader, .. } = &mut stream.reading else { unreachable!("caller checked") };
        if let Err(refused) = reader.push(&self.frame_buffer) {
            // An END still ends the sequence, with what was observed.
            if frame.is_end() {
                let old = self.streams.remove(&frame.stream_id).expect("present");
                self.finish(frame.stream_id, old, PredictionKind::FinalEnd, out);
            }
            return Err(self.reject(refusal(refused)));
        }
        self.counters.frames_accepted += 1;
        let observed = reader.observed() as u32;
        let due = observed % self.config.predict_every == 0;
        if frame.is_end() || observed >= self.config.max_sequence_frames {
            let kind = if frame.is_end() { PredictionKind::FinalEnd } else { PredictionKind::FinalLengthCap };
            let old = self.streams.remove(&frame.stream_id).expect("present");
            self.finish(frame.stream_id, old, kind, out);
        } else if due && !answer {
            self.counters.partials_shed += 1;
        } else if due {
            let prediction = reader.predict(self.horizon as usize).expect("a frame was accepted");
            let Reading::Marked { onset, .. } = &stream.reading else { unreachable!() };
            let output = wire_output(&self.info, self.config.trace_activity, frame.stream_id, stream, PredictionKind::Partial, marked_activity(self.model, &prediction), Some(prediction), *onset);
            self.published(frame.stream_id, &output);
            out.push(output);
        }
        Ok(())
    }

    /// A frame of a continuous stream: read; a segment that ended publishes its final, and
    /// the stream's answer (an action, unknown, or none) about the frame read
    /// `segment.answer_lag` frames before this one (this one, by default) goes out every
    /// `predict_every` frames counted on that frame, unless this one came too late to
    /// `answer`. The answer names its frame (sequence number and true label) and the segment
    /// it lies in.
    fn read_continuous(&mut self, frame: &SkeletonFrame, answer: bool, out: &mut Vec<Output>) -> Result<(), Rejection> {
        let horizon = self.horizon as usize;
        let lag = self.model.config().segment.answer_lag as u64;
        let stream = self.streams.get_mut(&frame.stream_id).expect("caller checked");
        let Reading::Continuous { reader, recent, onset, onsets, segment_base } = &mut stream.reading else { unreachable!("caller checked") };
        let index = reader.accepted();
        let due = index >= lag && (index - lag + 1) % self.config.predict_every as u64 == 0;
        if due && !answer {
            self.counters.partials_shed += 1;
        }
        let reading = match reader.read_lagged(&self.frame_buffer, horizon, due && answer) {
            Ok(r) => r,
            Err(refused) => return Err(self.refused_continuous(frame, refused, out)),
        };
        self.counters.frames_accepted += 1;
        remember(recent, frame, index);
        if reading.step.began {
            let began = onset_of(reader, recent, *segment_base, frame);
            *onset = Some(began);
            onsets.push_back(began);
            if onsets.len() > RECENT_ONSETS {
                onsets.pop_front();
            }
        }
        // A frame that ended a segment is answered by that final itself.
        let about = reading.answer.filter(|a| a.frame != index || reading.step.ended.is_none()).map(|a| lagged_about(a, recent, onsets, *segment_base));
        if let Some(ended) = reading.step.ended {
            // The segment that ended is the last one begun.
            let mark = onset.unwrap_or_default();
            self.counters.finals_published += 1;
            let o = ended_output(&self.info, self.config.trace_activity, frame.stream_id, stream, PredictionKind::FinalSegment, ended, mark);
            self.published(frame.stream_id, &o);
            out.push(o);
        }
        if let Some((answer, named, mark)) = about {
            let stream = self.streams.get(&frame.stream_id).expect("read above");
            let o = lagged_output(&self.info, self.config.trace_activity, frame.stream_id, stream, answer, named, mark);
            self.published(frame.stream_id, &o);
            out.push(o);
        }
        if frame.is_end() {
            self.close_at_unmatched_end(frame.stream_id, out);
        }
        Ok(())
    }

    /// A continuous stream's frame the preprocessing refused: counted; an END still ends the
    /// stream, with what was observed.
    fn refused_continuous(&mut self, frame: &SkeletonFrame, refused: FrameRejection, out: &mut Vec<Output>) -> Rejection {
        if frame.is_end() {
            self.close_at_unmatched_end(frame.stream_id, out);
        }
        self.reject(refusal(refused))
    }

    /// An END on a stream read as continuous: its START never came (lost on the way, or a
    /// source that marks only ends), so it was read for actions, and the END closes it; the
    /// action open at the END gets its final as `final_end`. Counted, not refused.
    fn close_at_unmatched_end(&mut self, stream_id: u64, out: &mut Vec<Output>) {
        self.counters.unmatched_ends += 1;
        let Some(old) = self.streams.remove(&stream_id) else { return };
        self.finish(stream_id, old, PredictionKind::FinalEnd, out);
    }

    /// Counts a published output and remembers the stream's last asserted action.
    fn published(&mut self, stream_id: u64, output: &Output) {
        self.counters.predictions_published += 1;
        if let Some(stream) = self.streams.get_mut(&stream_id) {
            stream.last_action = (output.prediction.state == ActivityState::Action).then_some(output.prediction.action as usize);
        }
    }

    /// A stream leaving the table: its final recognition (none if it never had a usable
    /// frame, or a continuous one is between actions), then the answers still owed about its
    /// last frames (`segment.answer_lag`).
    fn finish(&mut self, stream_id: u64, mut stream: Stream<'m>, kind: PredictionKind, out: &mut Vec<Output>) {
        if let Some(o) = self.final_of(stream_id, &mut stream, kind) {
            out.push(o);
        }
        self.flush_lagged(stream_id, &mut stream, out);
    }

    /// With `segment.answer_lag`, the answers still owed about a closed continuous stream's
    /// last frames, with what was known at its end (after its final).
    fn flush_lagged(&mut self, stream_id: u64, stream: &mut Stream<'m>, out: &mut Vec<Output>) {
        let Reading::Continuous { reader, recent, onsets, segment_base, .. } = &mut stream.reading else { return };
        let every = self.config.predict_every as u64;
        let owed: Vec<_> = reader.flush().into_iter().filter(|a| (a.frame + 1) % every == 0).map(|a| lagged_about(a, recent, onsets, *segment_base)).collect();
        for (answer, named, mark) in owed {
            let o = lagged_output(&self.info, self.config.trace_activity, stream_id, stream, answer, named, mark);
            self.counters.predictions_published += 1;
            out.push(o);
        }
    }

    /// The final recognition of a stream leaving the table (see [`Engine::finish`]).
    fn final_of(&mut self, stream_id: u64, stream: &mut Stream<'m>, kind: PredictionKind) -> Option<Output> {
        let output = match &mut stream.reading {
            Reading::Marked { reader, onset } => {
                let prediction = reader.finish()?;
                let onset = *onset;
                wire_output(&self.info, self.config.trace_activity, stream_id, stream, kind, marked_activity(self.model, &prediction), Some(prediction), onset)
            }
            Reading::Continuous { reader, onset, .. } => {
                let ended = reader.close()?;
                let mark = onset.take().unwrap_or_default();
                ended_output(&self.info, self.config.trace_activity, stream_id, stream, kind, ended, mark)
            }
        };
        self.counters.predictions_published += 1;
        self.counters.finals_published += 1;
        Some(output)
    }

    /// Whether this engine reads the stream now.
    pub fn has_stream(&self, stream_id: u64) -> bool {
        self.streams.contains_key(&stream_id)
    }

    /// Whether a frame of the stream would begin something new here: a START, or a continuous
    /// stream between actions (no segment open). The point where a hot swap moves a stream
    /// to the new model: what began on the old model ends on it.
    pub fn begins_anew(&self, frame: &SkeletonFrame) -> bool {
        frame.is_start()
            || self.streams.get(&frame.stream_id).is_some_and(|s| match &s.reading {
                Reading::Continuous { reader, .. } => reader.segment().is_none() && !frame.is_end(),
                Reading::Marked { .. } => false,
            })
    }

    /// Lets go of a stream another engine (a newer model's) reads from now on: a marked one
    /// gets its final as a START would give it (`final_expired`); a continuous one, between
    /// actions, has none. Returns the segment ids the stream used, for
    /// [`Engine::continue_segments`].
    pub fn hand_over(&mut self, stream_id: u64, out: &mut Vec<Output>) -> u64 {
        let Some(stream) = self.streams.remove(&stream_id) else { return 0 };
        let used = match &stream.reading {
            Reading::Continuous { onset, segment_base, .. } => onset.map_or(*segment_base, |o| o.id),
            Reading::Marked { .. } => 0,
        };
        if matches!(stream.reading, Reading::Marked { .. }) {
            self.counters.streams_expired += 1;
        }
        self.finish(stream_id, stream, PredictionKind::FinalExpired, out);
        used
    }

    /// The stream, when it opens here as continuous, numbers its segments after `used` (the
    /// ids it had under the engine that handed it over).
    pub fn continue_segments(&mut self, stream_id: u64, used: u64) {
        if used > 0 {
            self.segment_bases.insert(stream_id, used);
        }
    }

    /// Streams of a source that announced it stopped: final recognitions, then forgotten.
    pub fn on_source_stopped(&mut self, source_id: u64, out: &mut Vec<Output>) {
        let ids: Vec<u64> = self.streams.iter().filter(|(_, s)| s.source_id == source_id).map(|(&id, _)| id).collect();
        self.close(ids, PredictionKind::FinalSourceStopped, out);
    }

    /// Streams silent for the timeout: final recognitions, then forgotten. Silence is counted
    /// up to `read_until`, the instant up to which the input has been read (now, unless frames
    /// may still wait unread), and a stream with a frame `waiting` (handed over, not yet read
    /// here) is not silent.
    pub fn expire_idle(&mut self, read_until: Instant, waiting: impl Fn(u64) -> bool, out: &mut Vec<Output>) {
        let timeout = self.config.idle_timeout;
        let ids: Vec<u64> = self
            .streams
            .iter()
            .filter(|&(&id, s)| read_until.saturating_duration_since(s.last_seen) >= timeout && !waiting(id))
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
                self.finish(id, stream, kind, out);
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
                frames_observed: match &s.reading {
                    Reading::Marked { reader, .. } => reader.observed() as u32,
                    Reading::Continuous { reader, .. } => reader.segment().map_or(0, |g| g.frames as u32),
                },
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

/// Why the preprocessing refused a frame, as a counted rejection.
fn refusal(refused: FrameRejection) -> Rejection {
    match refused {
        FrameRejection::Degenerate => Rejection::Degenerate,
        // Joint counts and finiteness were validated before: not expected, but counted.
        other => Rejection::Unusable(other.to_string()),
    }
}

/// A marked sequence always names its best class (as before segmentation existed); the
/// model's confidence (calibrated probability, or margin) goes along.
fn marked_activity(model: &Pipeline, p: &asom_model::Prediction) -> Activity {
    Activity::Action { class: p.recognition.class, confidence: model.confidence(p) }
}

/// Remembers an accepted frame of a continuous stream.
fn remember(recent: &mut VecDeque<Recent>, frame: &SkeletonFrame, index: u64) {
    recent.push_back(Recent { index, sequence: frame.sequence, capture_ns: frame.capture_time_ns, true_label: frame.true_label });
    if recent.len() > RECENT_FRAMES {
        recent.pop_front();
    }
}

/// Where the segment that just began began: its wire id, and its first frame's sequence
/// number and capture time (this frame's if that one is no longer remembered).
fn onset_of(reader: &ContinuousReader<'_>, recent: &VecDeque<Recent>, segment_base: u64, frame: &SkeletonFrame) -> Onset {
    let segment = reader.segment().expect("a segment began");
    let first = recent.iter().find(|r| r.index == segment.onset);
    Onset { id: segment_base + segment.id, sequence: first.map_or(frame.sequence, |r| r.sequence), time_ns: first.map_or(frame.capture_time_ns, |r| r.capture_ns) }
}

/// An answer with the frame it is about and the onset of the segment it belongs to.
fn lagged_about(answer: LaggedAnswer, recent: &VecDeque<Recent>, onsets: &VecDeque<Onset>, segment_base: u64) -> (LaggedAnswer, Option<Recent>, Onset) {
    let named = recent.iter().rev().copied().find(|r| r.index == answer.frame);
    let mark = answer.segment.and_then(|g| onsets.iter().copied().find(|o| o.id == segment_base + g.id)).unwrap_or_default();
    (answer, named, mark)
}

/// The partial answer about a frame (an earlier one with `segment.answer_lag`): named by
/// that frame's sequence number and true label; its capture and receive times stay those of the frame
/// just read, whose arrival made the answer (so latencies measure the service, not the lag).
fn lagged_output(info: &ModelInfo, with_activity: bool, stream_id: u64, stream: &Stream<'_>, answer: LaggedAnswer, named: Option<Recent>, onset: Onset) -> Output {
    let mut out = wire_output(info, with_activity, stream_id, stream, PredictionKind::Partial, answer.activity, answer.prediction, onset);
    if let Some(r) = named {
        out.prediction.frame_sequence = r.sequence;
        out.prediction.true_label = r.true_label;
        if let Some(trace) = &mut out.trace {
            trace.frame_sequence = r.sequence;
        }
    }
    out
}

/// The final of an ended segment: its action, or no action for one too short to be one.
/// It names its segment even when that was no action (too short, or the first steps of a
/// walk), so a consumer can take back what the segment's partials asserted.
fn ended_output(info: &ModelInfo, with_activity: bool, stream_id: u64, stream: &Stream<'_>, kind: PredictionKind, ended: EndedSegment, onset: Onset) -> Output {
    let mut out = wire_output(info, with_activity, stream_id, stream, kind, ended.activity, ended.prediction, onset);
    out.prediction.segment_id = onset.id;
    out.prediction.segment_onset_sequence = onset.sequence;
    out.prediction.segment_onset_time_ns = onset.time_ns;
    out
}

/// The model's answer as the wire's prediction and trace.
#[allow(clippy::too_many_arguments)]
fn wire_output(
    info: &ModelInfo,
    with_activity: bool,
    stream_id: u64,
    stream: &Stream<'_>,
    kind: PredictionKind,
    activity: Activity,
    prediction: Option<asom_model::Prediction>,
    onset: Onset,
) -> Output {
    let mut out = Prediction {
        stream_id,
        body_id: stream.body_id,
        frame_sequence: stream.last_sequence,
        kind,
        frames_observed: 0,
        frames_simulated: 0,
        simulated_fraction: 0.0,
        action: u32::MAX,
        action_name: String::new(),
        scores: Vec::new(),
        true_label: stream.true_label,
        model_id: info.model_id,
        capture_time_ns: stream.last_capture_ns,
        received_time_ns: stream.last_received_ns,
        published_time_ns: 0,
        state: ActivityState::NoAction,
        confidence: 0.0,
        segment_id: 0,
        segment_onset_sequence: 0,
        segment_onset_time_ns: 0,
    };
    let (Some(prediction), Activity::Action { confidence, .. } | Activity::Unknown { confidence, .. }) = (prediction, activity) else {
        return Output { prediction: out, trace: None };
    };
    let asom_model::Prediction { recognition, trajectory, activity: map_activity } = prediction;
    let (winners, observed) = (trajectory.winners, trajectory.observed);
    let simulated = winners.len() - observed;
    out.frames_observed = observed as u32;
    out.frames_simulated = simulated as u32;
    out.simulated_fraction = simulated as f32 / winners.len() as f32;
    out.action = recognition.class as u32;
    out.action_name = info.classes[recognition.class].clone();
    out.scores = recognition.scores;
    out.state = if matches!(activity, Activity::Unknown { .. }) { ActivityState::Unknown } else { ActivityState::Action };
    out.confidence = confidence;
    out.segment_id = onset.id;
    out.segment_onset_sequence = onset.sequence;
    out.segment_onset_time_ns = onset.time_ns;
    let trace = SimulatedTrace {
        stream_id,
        frame_sequence: stream.last_sequence,
        model_id: info.model_id,
        map_rows: info.map_rows,
        map_cols: info.map_cols,
        observed: winners[..observed].iter().map(|&w| w as u32).collect(),
        simulated: winners[observed..].iter().map(|&w| w as u32).collect(),
        activity: map_activity.filter(|_| with_activity),
    };
    Output { prediction: out, trace: Some(trace) }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use asom_data::synth::{self, SynthConfig};
    use asom_model::PipelineConfig;
    use asom_proto::LayoutId;

    pub(crate) fn model() -> (Pipeline, asom_model::Dataset) {
        small_model("", "")
    }

    /// The wire's built-in layout ids (proto, which checks a frame's joint count against
    /// them) and the layout files (the model library) name the same layouts with the same
    /// joint counts, every one of them.
    #[test]
    fn the_wires_layout_ids_are_the_layout_files() {
        let files: Vec<(u32, String, usize)> = builtin_layouts().iter().map(|l| (l.id, l.name.clone(), l.joint_count())).collect();
        let wire: Vec<(u32, String, usize)> = LayoutId::ALL.iter().map(|&l| (l as u32, l.name().to_string(), l.joint_count())).collect();
        assert_eq!(wire, files);
        for (id, name, _) in &files {
            assert_eq!(LayoutId::from_u32(*id).map(LayoutId::name), Some(name.as_str()));
            assert_eq!(LayoutId::from_name(name).map(|l| l as u32), Some(*id));
        }
    }

    /// A 10 x 10 A-SOM and SOM layer fitted briefly on two synthetic subjects, with extra
    /// `[preprocess]` and `[som]` lines.
    fn small_model(preprocess: &str, som: &str) -> (Pipeline, asom_model::Dataset) {
        small_model_of_seed(preprocess, som, 1)
    }

    pub(crate) fn small_model_of_seed(preprocess: &str, som: &str, seed: u64) -> (Pipeline, asom_model::Dataset) {
        let config = PipelineConfig::from_toml(&format!(
            "[preprocess]\nattention = \"all\"\n{preprocess}[asom]\nrows = 10\ncols = 10\nepochs = 3\n[som]\nrows = 10\ncols = 10\nepochs = 20\n{som}"
        ))
        .unwrap();
        let data = synth::dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
        (config.fit(&data, seed, &mut |_| {}).unwrap(), data)
    }

    pub(crate) fn frames_of(sequence: &asom_model::Sequence, stream: u64, source: u64) -> Vec<SkeletonFrame> {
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
            assert_eq!(out[0].trace.as_ref().unwrap().simulated.len(), 49);
            let last = out.last().unwrap();
            assert_eq!(last.prediction.kind, PredictionKind::FinalEnd);
            assert_eq!(last.prediction.frames_simulated, 0);
            let offline = model.recognise(&s.sequence).unwrap();
            assert_eq!(last.prediction.action as usize, offline.class);
            assert_eq!(last.prediction.scores, offline.scores);
            assert_eq!(engine.live_streams(), 0, "END closes the stream");
        }
    }

    /// START ... END with a calibrated model: every partial's and the final's confidence is
    /// the offline reader's probability for the same frames, to the bit.
    #[test]
    fn marked_confidences_of_a_calibrated_model_are_the_offline_readers() {
        let (model, data) = model();
        let readings: Vec<(asom_model::calibration::Evidence, bool)> = data
            .sequences
            .iter()
            .flat_map(|s| asom_model::calibration::marked_answers(&model, s, 40))
            .map(|(p, right)| (model.evidence(&p), right))
            .collect();
        let model = model.with_calibration(asom_model::calibration::Calibration::fit(&readings).unwrap());
        let mut engine = Engine::new(&model, 42, EngineConfig { horizon_frames: Some(40), ..Default::default() }).unwrap();
        let s = &data.sequences[3];
        let mut out = Vec::new();
        for f in &frames_of(&s.sequence, 1, 7) {
            engine.on_frame(f, 0, Instant::now(), &mut out).unwrap();
        }
        let mut reader = model.reader();
        let n = s.sequence.frames.len();
        for (k, (o, f)) in out.iter().zip(&s.sequence.frames).enumerate() {
            reader.push(f).unwrap();
            let offline = if k + 1 == n { reader.finish() } else { reader.predict(40) }.unwrap();
            assert_eq!(o.prediction.confidence.to_bits(), model.confidence(&offline).to_bits(), "frame {k}");
            assert!((0.0..=1.0).contains(&o.prediction.confidence));
        }
    }

    /// Which way round the body is: the sign of (right hip - left hip) x (neck - centre) along
    /// the camera's z. A relabelling without the reflection, or a reflection without the
    /// relabelling, flips it; the true mirror image keeps it.
    fn chirality(layout: &JointLayout, frame: &[Vec3]) -> f32 {
        let across = frame[layout.right_hip] - frame[layout.left_hip];
        let up = layout.neck.at(frame) - layout.centre.at(frame);
        across.cross(up).z.signum()
    }

    #[test]
    fn frames_in_another_order_and_convention_of_the_same_sensor_decide_as_the_models_own() {
        let (model, data) = model();
        let msr = model.preprocessor().layout().clone();
        let sdk = JointLayout::builtin("kinect-v1-sdk").unwrap();
        let to_sdk = JointMapping::between(&msr, &sdk).unwrap();
        assert!(to_sdk.mirror, "MSR's files are mirrored, the SDK's sides are the person's");
        let mut native = Engine::new(&model, 42, EngineConfig { horizon_frames: Some(20), ..Default::default() }).unwrap();
        let mut mapped = Engine::new(&model, 42, EngineConfig { horizon_frames: Some(20), ..Default::default() }).unwrap();
        assert_eq!(
            mapped.readable_layouts(),
            ["kinect-v1", "azure-kinect", "kinect-v1-sdk", "kinect-v2", "zed-34", "zed-38"],
            "the built-ins with every joint by name (Azure's and ZED's necks stand for the shoulder centre)"
        );
        let now = Instant::now();
        for s in &data.sequences[..3] {
            let (mut a, mut b) = (Vec::new(), Vec::new());
            for f in frames_of(&s.sequence, 1, 7) {
                native.on_frame(&f, 0, now, &mut a).unwrap();
                let joints: Vec<Vec3> = f.joints().iter().map(|p| Vec3::from_array(*p)).collect();
                let sdk_joints = to_sdk.apply(&joints);
                assert_eq!(chirality(&sdk, &sdk_joints), chirality(&msr, &joints), "the mapping mirrored the body");
                let mut g = f;
                g.layout_id = LayoutId::KinectV1Sdk as u32;
                for (slot, p) in g.positions.iter_mut().zip(&sdk_joints) {
                    *slot = p.to_array();
                }
                mapped.on_frame(&g, 0, now, &mut b).unwrap();
            }
            let scores = |o: &[Output]| o.iter().map(|o| o.prediction.scores.clone()).collect::<Vec<_>>();
            assert_eq!(scores(&b), scores(&a), "{}", s.sequence.id);
        }
        // A wrong joint count for a known layout is refused by name.
        let mut short = frames_of(&data.sequences[0].sequence, 2, 7)[0];
        short.layout_id = 0x8000_0001;
        short.joint_count = 20;
        assert_eq!(mapped.on_frame(&short, 0, now, &mut Vec::new()).unwrap_err().code(), "layout_mismatch");
    }

    #[test]
    fn joints_sent_with_a_low_confidence_are_filled_as_asom_eval_fills_them() {
        let (model, data) = model();
        let layout = model.preprocessor().layout().clone();
        let mut lossy = data.sequences[..3].to_vec();
        let confidence = asom_data::dropout::lose_joints(&mut lossy, asom_data::dropout::Dropout::Burst(0.3), 5);
        let config = EngineConfig { min_confidence: 0.5, horizon_frames: Some(20), ..Default::default() };
        let mut engine = Engine::new(&model, 42, config).unwrap();
        let mut unfilled = Engine::new(&model, 42, EngineConfig { horizon_frames: Some(20), ..Default::default() }).unwrap();
        for (n, (s, conf)) in lossy.iter().zip(&confidence).enumerate() {
            let (mut out, mut raw) = (Vec::new(), Vec::new());
            for (mut f, c) in frames_of(&s.sequence, n as u64, 7).into_iter().zip(conf) {
                f.confidence[..c.len()].copy_from_slice(c);
                engine.on_frame(&f, 0, Instant::now(), &mut out).unwrap();
                unfilled.on_frame(&f, 0, Instant::now(), &mut raw).unwrap();
            }
            // Offline: the same rule over the same frames.
            let mut fill = JointFill::new(&layout, 0.5);
            let mut filled = s.sequence.clone();
            for (frame, c) in filled.frames.iter_mut().zip(conf) {
                fill.apply(&layout, frame, c);
            }
            assert_ne!(filled.frames, s.sequence.frames, "the rule filled something");
            let final_scores = |o: &[Output]| o.last().unwrap().prediction.scores.clone();
            assert_eq!(final_scores(&out), model.recognise(&filled).unwrap().scores, "{}", s.sequence.id);
            assert_eq!(final_scores(&raw), model.recognise(&s.sequence).unwrap().scores, "without the rule: read as sent");
        }
    }

    #[test]
    fn a_layout_that_lacks_joints_is_read_only_when_accepted_with_its_stand_ins() {
        let (model, data) = model();
        let florence = JointLayout::florence();
        let default = Engine::new(&model, 42, EngineConfig::default()).unwrap();
        assert!(!default.readable_layouts().contains(&"florence"));
        let config = EngineConfig { accept_layouts: vec![florence.clone()], horizon_frames: Some(20), ..Default::default() };
        let mut engine = Engine::new(&model, 42, config).unwrap();
        assert!(engine.readable_layouts().contains(&"florence"));
        let back = JointMapping::between(model.preprocessor().layout(), &florence).unwrap();
        let mut out = Vec::new();
        for f in frames_of(&data.sequences[0].sequence, 1, 7) {
            let joints: Vec<Vec3> = f.joints().iter().map(|p| Vec3::from_array(*p)).collect();
            let mut g = f;
            g.layout_id = LayoutId::Florence as u32;
            g.joint_count = 15;
            g.positions = [[0.0; 3]; asom_proto::MAX_JOINTS];
            for (slot, p) in g.positions.iter_mut().zip(back.apply(&joints)) {
                *slot = p.to_array();
            }
            engine.on_frame(&g, 0, Instant::now(), &mut out).unwrap();
        }
        assert_eq!(out.last().unwrap().prediction.kind, PredictionKind::FinalEnd);
        let mut wrong = florence.clone();
        wrong.joints[wrong.left_hip] = "left haunch".into();
        let config = EngineConfig { accept_layouts: vec![wrong], ..Default::default() };
        assert!(matches!(Engine::new(&model, 42, config), Err(EngineError::CannotMap { .. })));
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

    /// `output.classifier = "softmax"`: every partial (each read by the readout for its
    /// simulated share), every final and a continuous stream's every answer are the offline
    /// pipeline's, and the readout is not the SOM layer's.
    #[test]
    fn with_the_softmax_readout_streams_get_the_answers_the_offline_pipeline_gives() {
        let softmax = "simulated_readouts = [0.5]\n[output]\nclassifier = \"softmax\"\nsoftmax_epochs = 100\n";
        let (model, data) = small_model("", softmax);
        let (paper, _) = small_model("", "simulated_readouts = [0.5]\n");
        let predictions = marked_streams_answer_as_offline(&model, &data);
        for (_, p) in &predictions {
            let sum: f32 = p.scores.iter().sum();
            assert!((sum - 1.0).abs() < 1e-4, "softmax scores are probabilities: {:?}", p.scores);
        }
        assert!(answers_differ(&predictions, &paper, &data), "the softmax readout answered as the SOM layer does");
        continuous_online_equals_offline(&model.with_segment_overrides("[segment]\nunknown_below = 0.05\n").unwrap());
    }

    /// An ensemble model (`ensemble.members`): every partial, every final and a continuous
    /// stream's every answer are the offline pipeline's, which votes; and the vote answers
    /// otherwise than its first member alone would.
    #[test]
    fn with_a_vote_of_seeds_streams_get_the_answers_the_offline_pipeline_gives() {
        let softmax = "simulated_readouts = [0.5]\n[output]\nclassifier = \"softmax\"\nsoftmax_epochs = 100\n";
        let (vote, data) = small_model("", &format!("{softmax}[ensemble]\nmembers = 3\n"));
        let (first, _) = small_model("", softmax);
        assert_eq!(vote.voters().len(), 2);
        let status_model = |m: &Pipeline| Engine::new(m, 42, EngineConfig::default()).unwrap().model_info().members;
        assert_eq!((status_model(&vote), status_model(&first)), (3, 1), "the status names how many models vote");
        let predictions = marked_streams_answer_as_offline(&vote, &data);
        assert!(answers_differ(&predictions, &first, &data), "the vote answered as its first member does");
        continuous_online_equals_offline(&vote);
    }

    /// A reading's first frames named by their departure (`departure.frames`): live streams,
    /// marked and continuous, get what the offline pipeline gives; alone, and with a vote of
    /// canonical-mirror models (both sides read, each member its own departure readout).
    #[test]
    fn with_the_departure_readout_streams_get_the_answers_the_offline_pipeline_gives() {
        let departure = "[departure]\nframes = 12\nunit = \"whole\"\ntiming = \"pooled\"\n";
        let (model, data) = small_model("", departure);
        let (maps_only, _) = small_model("", "");
        assert_eq!(model.departure().map(|d| d.last_frame()), Some(12));
        let predictions = marked_streams_answer_as_offline(&model, &data);
        assert!(predictions.iter().any(|(_, p)| p.frames_observed <= 12), "partials within the departure's frames");
        assert!(answers_differ(&predictions, &maps_only, &data), "the departure readout answered as the maps do");
        assert_ne!(continuous_online_equals_offline(&model), continuous_online_equals_offline(&maps_only), "continuous answers as the maps' alone");
        let (vote, data) = small_model("mirror = \"canonical\"\n", &format!("{departure}[ensemble]\nmembers = 2\n"));
        marked_streams_answer_as_offline(&vote, &data);
        continuous_online_equals_offline(&vote);
    }

    #[test]
    fn with_canonical_bones_streams_get_the_answers_the_offline_pipeline_gives() {
        let (model, data) = small_model("bones = \"canonical\"\n", "");
        let (captured, _) = small_model("", "");
        let predictions = marked_streams_answer_as_offline(&model, &data);
        assert!(answers_differ(&predictions, &captured, &data), "canonical bones answered as the bones as captured do");
        continuous_online_equals_offline(&model);
    }

    /// Layer 3's spectrum of the frames, read with the readout's bound by a canonical-mirror
    /// vote (session 29): marked and continuous streams get the answers the offline pipeline
    /// gives, and the spectrum changes them (else this would test nothing new).
    #[test]
    fn with_the_spectrum_of_the_frames_streams_get_the_answers_the_offline_pipeline_gives() {
        let layer_3 = "[ordered]\nembedding = \"posture\"\nk_max = 6\nsummary = \"path-and-spectrum\"\n";
        let readout = "[output]\nclassifier = \"softmax\"\nsoftmax_epochs = 50\nsoftmax_clip = 2.0\n[ensemble]\nmembers = 2\n";
        let (model, data) = small_model("mirror = \"canonical\"\n", &format!("{layer_3}{readout}"));
        let (path, _) = small_model("mirror = \"canonical\"\n", &format!("{}{readout}", layer_3.replace("summary = \"path-and-spectrum\"\n", "")));
        let predictions = marked_streams_answer_as_offline(&model, &data);
        assert!(answers_differ(&predictions, &path, &data), "the spectrum changed no answer");
        continuous_online_equals_offline(&model);
    }

    /// Streams the first four sequences of `data` marked (START ... END), one stream each,
    /// and checks every partial against the offline pipeline on the same prefix and every
    /// final against its offline recognition; returns the predictions with their sequence.
    fn marked_streams_answer_as_offline(model: &Pipeline, data: &asom_model::Dataset) -> Vec<(usize, Prediction)> {
        let mut engine = Engine::new(model, 42, EngineConfig { horizon_frames: Some(20), ..Default::default() }).unwrap();
        let mut predictions = Vec::new();
        for (stream, s) in data.sequences.iter().enumerate().take(4) {
            let mut out = Vec::new();
            for f in &frames_of(&s.sequence, stream as u64 + 1, 7) {
                engine.on_frame(f, 0, Instant::now(), &mut out).unwrap();
            }
            for o in &out {
                let p = &o.prediction;
                let offline = model.predict_from_prefix(&s.sequence, p.frames_observed as usize, p.frames_simulated as usize).unwrap();
                assert_eq!(p.scores, offline.recognition.scores, "{} observed + {} simulated", p.frames_observed, p.frames_simulated);
            }
            let last = out.last().unwrap();
            assert_eq!(last.prediction.kind, PredictionKind::FinalEnd);
            assert_eq!(last.prediction.action as usize, model.recognise(&s.sequence).unwrap().class);
            predictions.extend(out.into_iter().map(|o| (stream, o.prediction)));
        }
        predictions
    }

    /// Whether `other` scores any of the predictions' prefixes differently.
    fn answers_differ(predictions: &[(usize, Prediction)], other: &Pipeline, data: &asom_model::Dataset) -> bool {
        predictions.iter().any(|(stream, p)| {
            let sequence = &data.sequences[*stream].sequence;
            other.predict_from_prefix(sequence, p.frames_observed as usize, p.frames_simulated as usize).unwrap().recognition.scores != p.scores
        })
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
        // Idle streams expire with their final recognition; silence counts only up to when
        // the input was read, and not while a frame of the stream waits to be read.
        let mut finals = Vec::new();
        let timeout = EngineConfig::default().idle_timeout;
        engine.expire_idle(now + timeout - Duration::from_millis(1), |_| false, &mut finals);
        engine.expire_idle(now + Duration::from_secs(60), |stream| stream != 6, &mut finals);
        assert_eq!(finals.iter().map(|o| o.prediction.stream_id).collect::<Vec<_>>(), [6], "stream 5 has a frame waiting");
        engine.expire_idle(now + timeout, |_| false, &mut finals);
        assert_eq!(finals.len(), 2);
        assert!(finals.iter().all(|o| o.prediction.kind == PredictionKind::FinalExpired));
        assert_eq!(engine.live_streams(), 0);
    }

    /// A continuous stream's frames, numbered by their index, without START / END.
    pub(crate) fn unmarked(frames: &[asom_model::Frame], stream: u64, body: u32) -> Vec<SkeletonFrame> {
        frames
            .iter()
            .enumerate()
            .map(|(i, joints)| {
                let mut f = SkeletonFrame::new(stream, i as u64, LayoutId::KinectV1);
                f.source_id = 7;
                f.body_id = body;
                for (slot, j) in f.positions.iter_mut().zip(joints) {
                    *slot = j.to_array();
                }
                f
            })
            .collect()
    }

    #[test]
    fn a_continuous_stream_gets_the_segments_and_answers_asom_eval_gives_it() {
        let (model, _) = model();
        continuous_online_equals_offline(&model);
    }

    #[test]
    fn with_prefix_answers_a_continuous_stream_gets_the_answers_asom_eval_gives_it() {
        let (model, _) = small_model("", "prefix_readouts = [0.3, 0.6, 0.9]\n");
        let prefix = model.with_segment_overrides("[segment]\nin_progress = \"prefix\"\n").unwrap();
        let simulated = continuous_online_equals_offline(&model);
        let answers = continuous_online_equals_offline(&prefix);
        assert_ne!(answers, simulated, "the prefix readouts answered nothing differently");
    }

    /// The simulation and its prefix twin averaged (`segment.in_progress =
    /// "simulate-and-prefix"`): the engine gives the answers the offline reader does, and
    /// they are neither the simulation's nor the twin's alone.
    #[test]
    fn with_the_simulation_and_its_twin_averaged_a_continuous_stream_gets_the_answers_asom_eval_gives_it() {
        let (model, _) = small_model("", "prefix_readouts = [0.3, 0.6, 0.9]\n");
        let with = |how: &str| model.with_segment_overrides(&format!("[segment]\nunknown_below = 0.05\nin_progress = \"{how}\"\n")).unwrap();
        continuous_online_equals_offline(&with("simulate-and-prefix"));
        // States, classes and confidences, live as offline.
        let averaged = open_set_online_equals_offline(&with("simulate-and-prefix"));
        assert_ne!(averaged, open_set_online_equals_offline(&with("simulate")), "the mean answered as the simulation alone");
        assert_ne!(averaged, open_set_online_equals_offline(&with("prefix")), "the mean answered as the twin alone");
    }

    /// The distance from rest over the joints furthest from it (`segment.rest_joints`): the
    /// engine finds the segments and gives the answers the offline reader does, and the
    /// setting changes them (else this would test nothing new).
    #[test]
    fn with_the_distance_over_the_furthest_joints_a_continuous_stream_gets_the_answers_asom_eval_gives_it() {
        let (model, _) = model();
        let furthest = model.with_segment_overrides("[segment]\nrest_joints = 3\nrest_onset = 0.3\nrest_offset = 0.2\n").unwrap();
        assert_ne!(continuous_online_equals_offline(&furthest), continuous_online_equals_offline(&model), "rest_joints changed no answer");
    }

    /// A segment ended by a pose held still (`segment.still_frames`): the engine finds the
    /// segments and gives the answers the offline reader does, and the setting changes them.
    #[test]
    fn with_a_held_pose_ending_a_segment_a_continuous_stream_gets_the_answers_asom_eval_gives_it() {
        let (model, _) = model();
        let still = model.with_segment_overrides("[segment]\nstill_frames = 3\n").unwrap();
        assert_ne!(continuous_online_equals_offline(&still), continuous_online_equals_offline(&model), "still_frames changed no answer");
    }

    /// Onset hypotheses: more readers per segment, the clearest one answering. Every frame's
    /// state, class and confidence are still the offline reader's, the segments are the
    /// same, and inside them the answer is never less clear than the one reader's, sometimes
    /// clearer.
    #[test]
    fn with_onset_hypotheses_a_continuous_stream_gets_the_answers_asom_eval_gives_it() {
        let (model, _) = model();
        let one = model.with_segment_overrides("[segment]\nunknown_below = 0.05\n").unwrap();
        let several = model.with_segment_overrides("[segment]\nunknown_below = 0.05\nonset_hypotheses = [0, 20]\n").unwrap();
        let (one, several) = (open_set_online_equals_offline(&one), open_set_online_equals_offline(&several));
        assert_eq!(one.len(), several.len());
        let inside: Vec<(f32, f32)> = one.iter().zip(&several).filter(|(a, b)| a.1.is_some() && b.1.is_some()).map(|(a, b)| (a.2, b.2)).collect();
        assert!(inside.iter().all(|(a, b)| b >= a), "the clearest reader answers");
        assert!(inside.iter().any(|(a, b)| b > a), "the other onsets were never clearer");
    }

    /// With an answer lag (`segment.answer_lag`), every frame of a continuous performer is
    /// answered once, that many frames late, named by its own sequence number and true label
    /// and timed by the frame whose arrival made the answer: the answers and finals `asom eval --continuous` gives the same frames,
    /// the last frames' answers after the final at the close, and not the answers without
    /// the lag.
    #[test]
    fn with_an_answer_lag_every_frame_gets_the_answer_asom_eval_gives_it_that_many_frames_late() {
        let (model, _) = model();
        let lagged = model.with_segment_overrides("[segment]\nanswer_lag = 3\n").unwrap();
        let config = SynthConfig { subjects: 10, ..Default::default() };
        let continuous = asom_data::synth::continuous::ContinuousConfig { actions_per_stream: 4, ..Default::default() };
        let stream = asom_data::synth::continuous::stream(&config, &continuous, &synth::Subject::new(config.seed, 9), 0);
        let horizon = lagged.mean_training_frames().round() as usize;
        let offline = asom_model::segment::read_stream(&lagged, &stream, horizon);
        let mut engine = Engine::new(&lagged, 42, EngineConfig::default()).unwrap();
        let frames: Vec<SkeletonFrame> = unmarked(&stream.frames, 3, 1).into_iter().enumerate().map(|(i, mut f)| {
            f.capture_time_ns = 1_000 + 33 * i as u64;
            f.true_label = i as i32 % 5;
            f
        }).collect();
        let (mut partials, mut finals) = (Vec::new(), Vec::new());
        let take = |out: Vec<Output>, partials: &mut Vec<Prediction>, finals: &mut Vec<(usize, Option<usize>)>| {
            for o in out {
                let p = o.prediction;
                assert_eq!(o.trace.is_some(), p.state != ActivityState::NoAction);
                if p.kind == PredictionKind::Partial {
                    partials.push(p);
                } else {
                    finals.push((p.segment_onset_sequence as usize, (p.state == ActivityState::Action).then_some(p.action as usize)));
                }
            }
        };
        for (i, f) in frames.iter().enumerate() {
            let mut out = Vec::new();
            engine.on_frame(f, 0, Instant::now(), &mut out).unwrap();
            let answered: Vec<u64> = out.iter().filter(|o| o.prediction.kind == PredictionKind::Partial).map(|o| o.prediction.frame_sequence).collect();
            assert_eq!(answered, if i >= 3 { vec![i as u64 - 3] } else { vec![] }, "frame {i} answers about the frame three before it");
            take(out, &mut partials, &mut finals);
        }
        let mut out = Vec::new();
        engine.close_all(PredictionKind::FinalSourceStopped, &mut out);
        assert!(out.len() >= 3 && out[..out.len() - 3].iter().all(|o| o.prediction.kind != PredictionKind::Partial), "the close's final first, then the last three frames' answers");
        take(out, &mut partials, &mut finals);
        assert_eq!(partials.iter().map(|p| p.frame_sequence).collect::<Vec<_>>(), (0..frames.len() as u64).collect::<Vec<_>>(), "every frame answered once, in order");
        for p in &partials {
            let (about, read) = (&frames[p.frame_sequence as usize], &frames[(p.frame_sequence as usize + 3).min(frames.len() - 1)]);
            assert_eq!(p.true_label, about.true_label, "an answer names the frame it is about");
            assert_eq!(p.capture_time_ns, read.capture_time_ns, "and is timed by the frame whose arrival made it");
        }
        let answers: Vec<Option<usize>> = partials.iter().map(|p| (p.state == ActivityState::Action).then_some(p.action as usize)).collect();
        assert_eq!(answers, offline.asserted, "every frame's answer as asom eval --continuous gives it");
        let offline_finals: Vec<(usize, Option<usize>)> = offline.segments.iter().map(|s| (s.0, s.2)).collect();
        assert_eq!(finals, offline_finals, "the same segments and finals");
        assert_ne!(answers, continuous_online_equals_offline(&model), "the lag changed no answer");
    }

    /// Every frame's answer and every final the engine gives a continuous performer, checked
    /// against the offline reader; returns the answers.
    fn continuous_online_equals_offline(model: &Pipeline) -> Vec<Option<usize>> {
        let config = SynthConfig { subjects: 10, ..Default::default() };
        let continuous = asom_data::synth::continuous::ContinuousConfig { actions_per_stream: 4, ..Default::default() };
        let stream = asom_data::synth::continuous::stream(&config, &continuous, &synth::Subject::new(config.seed, 9), 0);
        let horizon = model.mean_training_frames().round() as usize;
        let offline = asom_model::segment::read_stream(model, &stream, horizon);
        let mut engine = Engine::new(model, 42, EngineConfig::default()).unwrap();
        let (mut answers, mut finals) = (Vec::new(), Vec::new());
        for f in unmarked(&stream.frames, 3, 1) {
            let mut out = Vec::new();
            engine.on_frame(&f, 0, Instant::now(), &mut out).unwrap();
            assert_eq!(out.len(), 1, "one answer per frame (predict_every 1)");
            let p = &out[0].prediction;
            answers.push((p.state == ActivityState::Action).then_some(p.action as usize));
            assert_eq!(out[0].trace.is_some(), p.state != ActivityState::NoAction);
            if p.kind == PredictionKind::FinalSegment {
                finals.push((p.segment_onset_sequence as usize, (p.state == ActivityState::Action).then_some(p.action as usize)));
            }
        }
        let mut out = Vec::new();
        engine.close_all(PredictionKind::FinalSourceStopped, &mut out);
        for o in &out {
            finals.push((o.prediction.segment_onset_sequence as usize, (o.prediction.state == ActivityState::Action).then_some(o.prediction.action as usize)));
        }
        assert_eq!(answers, offline.asserted, "every frame's answer as asom eval --continuous gives it");
        let offline_finals: Vec<(usize, Option<usize>)> = offline.segments.iter().map(|s| (s.0, s.2)).collect();
        assert_eq!(finals, offline_finals, "the same segments, begun at the same frames, with the same finals");
        assert!(finals.len() >= 3 && answers.iter().any(|a| a.is_some()) && answers.iter().any(|a| a.is_none()), "{finals:?}");
        answers
    }

    /// Frames read late (the recognizer behind) get no partial, and change nothing else: the
    /// other frames' answers and every final are those of a reading with no frame late, for a
    /// marked sequence and a continuous stream alike.
    #[test]
    fn late_frames_get_no_partial_and_change_no_other_answer_nor_any_final() {
        let (model, data) = model();
        let config = SynthConfig { subjects: 10, ..Default::default() };
        let continuous = asom_data::synth::continuous::ContinuousConfig { actions_per_stream: 3, ..Default::default() };
        let performer = asom_data::synth::continuous::stream(&config, &continuous, &synth::Subject::new(config.seed, 9), 0);
        for frames in [frames_of(&data.sequences[0].sequence, 1, 7), unmarked(&performer.frames, 2, 1)] {
            let answered = |late: &dyn Fn(usize) -> bool| {
                let mut engine = Engine::new(&model, 42, EngineConfig::default()).unwrap();
                let mut per_frame = Vec::new();
                for (i, f) in frames.iter().enumerate() {
                    let mut out = Vec::new();
                    if late(i) {
                        engine.on_late_frame(f, 0, Instant::now(), &mut out).unwrap();
                    } else {
                        engine.on_frame(f, 0, Instant::now(), &mut out).unwrap();
                    }
                    per_frame.push(out.into_iter().map(|o| o.prediction).collect::<Vec<_>>());
                }
                (per_frame, engine.counters().clone())
            };
            let (all, all_counters) = answered(&|_| false);
            let (some, counters) = answered(&|i| i % 3 == 1);
            let mut shed = 0;
            for (i, (a, b)) in all.iter().zip(&some).enumerate() {
                if i % 3 == 1 {
                    // A late frame keeps only what is not a partial (a final it brings).
                    let kept: Vec<_> = a.iter().filter(|p| p.kind != PredictionKind::Partial).cloned().collect();
                    shed += a.len() - kept.len();
                    assert_eq!(b, &kept, "frame {i}");
                } else {
                    assert_eq!(a, b, "frame {i}: an answer changed");
                }
            }
            assert!(shed > 0);
            assert_eq!(counters.partials_shed, shed as u64);
            assert_eq!(counters.frames_accepted, all_counters.frames_accepted);
            assert_eq!(counters.predictions_published + shed as u64, all_counters.predictions_published);
        }
    }

    #[test]
    fn unknown_answers_of_an_open_set_stream_are_the_offline_readers_frame_by_frame() {
        let (model, _) = model();
        // A margin that leaves some answers unknown on this small model.
        let model = model.with_segment_overrides("[segment]\nunknown_below = 0.05\n").unwrap();
        open_set_online_equals_offline(&model);
    }

    /// A calibrated model: the confidence on the wire is the offline reader's probability, to
    /// the bit, and "unknown" below `unknown_confidence` falls on the same frames.
    #[test]
    fn calibrated_confidences_and_unknowns_are_the_offline_readers_frame_by_frame() {
        let (model, _) = model();
        // Calibrated on performers of subjects the model was not trained on (it saw 1 and 2).
        let config = SynthConfig { subjects: 8, ..Default::default() };
        let validation: Vec<_> = (3..=8).map(|s| asom_data::synth::continuous::stream(&config, &Default::default(), &synth::Subject::new(config.seed, s), 1)).collect();
        let horizon = model.mean_training_frames().round() as usize;
        let decisions: Vec<_> = validation.iter().map(|s| asom_model::segment::read_stream(&model, s, horizon)).collect();
        let calibration = asom_model::calibration::Calibration::fit(&asom_model::calibration::readings(&decisions)).unwrap();
        let model = model.with_calibration(calibration).with_segment_overrides("[segment]\nunknown_confidence = 0.5\n").unwrap();
        let engine = Engine::new(&model, 44, EngineConfig::default()).unwrap();
        assert_eq!(engine.model_info().confidence, "probability");
        let live = open_set_online_equals_offline(&model);
        assert!(live.iter().all(|&(_, _, c)| (0.0..=1.0).contains(&c)), "probabilities");
    }

    /// A performer who also does actions the model never learned (all ten built-in ones; it
    /// knows eight), streamed without marks: every frame's state, class and confidence as
    /// the offline reader gives them, with some answers unknown and some actions.
    fn open_set_online_equals_offline(model: &Pipeline) -> Vec<(ActivityState, Option<usize>, f32)> {
        let config = SynthConfig { subjects: 10, actions: synth::Action::ALL.to_vec(), ..Default::default() };
        let stream = asom_data::synth::continuous::stream(&config, &Default::default(), &synth::Subject::new(config.seed, 9), 1);
        let horizon = model.mean_training_frames().round() as usize;
        let mut reader = model.continuous_reader();
        let offline: Vec<(ActivityState, Option<usize>, f32)> = stream
            .frames
            .iter()
            .map(|f| match reader.read(f, horizon).unwrap().activity {
                Activity::NoAction => (ActivityState::NoAction, None, 0.0),
                Activity::Unknown { class, confidence } => (ActivityState::Unknown, Some(class), confidence),
                Activity::Action { class, confidence } => (ActivityState::Action, Some(class), confidence),
            })
            .collect();
        let mut engine = Engine::new(model, 43, EngineConfig::default()).unwrap();
        let mut live = Vec::new();
        for f in unmarked(&stream.frames, 5, 1) {
            let mut out = Vec::new();
            engine.on_frame(&f, 0, Instant::now(), &mut out).unwrap();
            let p = &out[0].prediction;
            live.push((p.state, (p.state != ActivityState::NoAction).then_some(p.action as usize), p.confidence));
        }
        assert_eq!(live, offline);
        let states = |s: ActivityState| live.iter().filter(|a| a.0 == s).count();
        assert!(states(ActivityState::Unknown) > 0 && states(ActivityState::Action) > 0, "both answered: {live:?}");
        live
    }

    /// A marked sequence whose START was lost on the way is read as continuous; its END is its
    /// last frame: the action open there ends with `final_end` and the stream closes. No
    /// stream is cut off and no one-frame sequence begins.
    #[test]
    fn a_sequence_whose_start_was_lost_is_read_for_actions_and_closed_by_its_end() {
        let (model, data) = model();
        // Two performances, the second cut mid-action by its END.
        let second = &data.sequences[1].sequence.frames;
        let joints: Vec<asom_model::Frame> = data.sequences[0].sequence.frames.iter().chain(&second[..second.len() / 2]).cloned().collect();
        let mut frames = unmarked(&joints, 4, 1);
        frames.last_mut().unwrap().flags = SkeletonFrame::END;
        let stream = asom_model::sequence::ContinuousStream { id: "lost start".into(), subject: 1, frames: joints.clone(), labels: vec![None; joints.len()] };
        let horizon = model.mean_training_frames().round() as usize;
        let offline = asom_model::segment::read_stream(&model, &stream, horizon);
        let mut engine = Engine::new(&model, 42, EngineConfig::default()).unwrap();
        let mut out = Vec::new();
        for f in &frames {
            engine.on_frame(f, 0, Instant::now(), &mut out).unwrap();
        }
        let finals: Vec<(PredictionKind, u64, Option<usize>)> = out
            .iter()
            .filter(|o| o.prediction.kind != PredictionKind::Partial)
            .map(|o| (o.prediction.kind, o.prediction.segment_onset_sequence, (o.prediction.state == ActivityState::Action).then_some(o.prediction.action as usize)))
            .collect();
        let last = finals.last().expect("a final");
        assert_eq!(last.0, PredictionKind::FinalEnd, "{finals:?}");
        assert!(finals[..finals.len() - 1].iter().all(|f| f.0 == PredictionKind::FinalSegment), "{finals:?}");
        // The same segments and finals as asom eval reading the same frames to their end.
        let offline_finals: Vec<(u64, Option<usize>)> = offline.segments.iter().map(|s| (s.0 as u64, s.2)).collect();
        assert_eq!(finals.iter().map(|f| (f.1, f.2)).collect::<Vec<_>>(), offline_finals);
        assert!(offline.segments.last().unwrap().1 == joints.len(), "the END came mid-action");
        assert_eq!((engine.live_streams(), engine.counters().unmatched_ends, engine.counters().streams_expired), (0, 1, 0));
    }

    #[test]
    fn a_still_person_is_no_action_and_a_new_body_starts_afresh() {
        let (model, data) = model();
        let mut engine = Engine::new(&model, 1, EngineConfig::default()).unwrap();
        // Standing perfectly still for 200 frames: never an action.
        let still = vec![data.sequences[0].sequence.frames[0].clone(); 200];
        let mut out = Vec::new();
        for f in unmarked(&still, 1, 1) {
            engine.on_frame(&f, 0, Instant::now(), &mut out).unwrap();
        }
        assert_eq!(out.len(), 200);
        assert!(out.iter().all(|o| o.prediction.state == ActivityState::NoAction && o.prediction.segment_id == 0 && o.trace.is_none()));
        assert_eq!(out[0].prediction.action, u32::MAX);
        // A performance, then the body vanishes mid-action and another body id appears.
        let action = &data.sequences[1].sequence.frames;
        let mut frames = unmarked(action, 1, 1);
        for (k, f) in frames.iter_mut().enumerate() {
            f.sequence = 200 + k as u64;
        }
        out.clear();
        for f in &frames[..frames.len() / 2] {
            engine.on_frame(f, 0, Instant::now(), &mut out).unwrap();
        }
        let mut other = frames[frames.len() / 2];
        other.body_id = 2;
        other.sequence += 30; // and 29 frames never arrived
        out.clear();
        engine.on_frame(&other, 0, Instant::now(), &mut out).unwrap();
        assert_eq!(out[0].prediction.body_id, 1, "the first person's open segment ends with its own body");
        assert!(out[0].prediction.kind == PredictionKind::FinalExpired && out.len() == 2, "{:?}", out.iter().map(|o| o.prediction.kind).collect::<Vec<_>>());
        assert_eq!(out[1].prediction.state, ActivityState::NoAction, "the new person starts idle");
        assert_eq!(engine.counters().frames_missing, 0, "a new body is a new stream: no gap counted");
    }

    #[test]
    fn frames_that_never_stop_moving_are_cut_into_segments_of_bounded_length() {
        let (model, data) = model();
        let mut engine = Engine::new(&model, 1, EngineConfig { predict_every: 1000, ..Default::default() }).unwrap();
        // Every performance of the data set back to back, no rest between them: 3 x the
        // frames at once, as a source 10x too fast would send them.
        let frames: Vec<asom_model::Frame> = data.sequences.iter().flat_map(|s| s.sequence.frames[2..s.sequence.frames.len() - 2].iter().cloned()).collect();
        let mut out = Vec::new();
        for f in unmarked(&frames, 1, 1) {
            engine.on_frame(&f, 0, Instant::now(), &mut out).unwrap();
        }
        let limit = (model.config().segment.max_length * model.mean_training_frames()).round() as u32;
        assert!(!out.is_empty());
        assert!(out.iter().all(|o| o.prediction.kind == PredictionKind::FinalSegment && o.prediction.frames_observed <= limit + 1));
    }

    #[test]
    fn bad_settings_are_refused() {
        let (model, _) = model();
        assert_eq!(Engine::new(&model, 1, EngineConfig { predict_every: 0, ..Default::default() }).err(), Some(EngineError::PredictEvery));
        assert_eq!(Engine::new(&model, 1, EngineConfig { horizon_frames: Some(0), ..Default::default() }).err(), Some(EngineError::Horizon));
        assert_eq!(Engine::new(&model, 1, EngineConfig { max_streams: 0, ..Default::default() }).err(), Some(EngineError::Limits));
    }
}
