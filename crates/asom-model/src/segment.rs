//! Continuous streams: finding where actions begin and end in a stream nobody cut into
//! sequences, and reading each action from its own onset (not in the paper, whose test
//! sequences are cut by hand).
//!
//! A [`ContinuousReader`] watches how far the posture is from the person's own rest posture
//! (`RestPosture`, learned from the stream's quiet frames, heading and body size factored
//! out), and the motion energy (how far the joints moved about the centroid over a few frames;
//! [`SegmentConfig`](crate::config::SegmentConfig)). When the posture stays away from rest for
//! `onset_frames` frames while something moves, an action has begun: a fresh
//! [`SequenceReader`] is started on the buffered frames from a little before that run (the
//! look-ahead is `onset_frames`), so that predictions of the action in progress simulate
//! *that* action's continuation. When the posture stays back near rest for `offset_frames`
//! frames, or (with `still_frames`) nothing moves for that many frames wherever the posture
//! is (a seat reached), or the segment grows past `max_length`, the segment ends with its final
//! recognition; a walk (the pelvis covering ground) makes it no action. Between segments the
//! answer is "no action" (after an action's final lingers `linger` frames); inside one whose
//! best class leads the next by less than `unknown_below` (the margin of the readout's scores: eq. 9's activities or probabilities),
//! or, for a calibrated model ([`crate::calibration`]), whose probability of being right is
//! below `unknown_confidence`, it is "unknown", not a forced choice. `onset_hypotheses` reads
//! a segment from other onsets too and answers with the clearest prediction. `detector =
//! "motion"` uses the energy alone; [`read_stream_cut_by_truth`] replaces the segmenter by the
//! labels (the ceiling it is measured against).
//!
//! Everything is causal and deterministic, so the recognizer on a live stream and
//! `asom eval --continuous` on a file of the same frames find the same segments and make the
//! same decisions: both call this code frame by frame.

use std::collections::VecDeque;

use glam::Vec3;

use crate::config::{Detector, InProgress, SegmentConfig};
use crate::layout::JointLayout;
use crate::metrics::{Answer, StreamDecisions};
use crate::pipeline::{Pipeline, Prediction};
use crate::sequence::ContinuousStream;
use crate::preprocess::{FrameEncoder, FrameRejection};
use crate::reader::SequenceReader;

/// What the stream is doing at a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Activity {
    /// Between actions: idle, walking, turning.
    NoAction,
    /// Inside a segment, the best class with a confident margin.
    Action { class: usize, confidence: f32 },
    /// Inside a segment, but no class leads by `unknown_below`: an action the model does not
    /// know, or one too early to tell.
    Unknown { class: usize, confidence: f32 },
}

impl Activity {
    /// The class asserted, if any (`Unknown` asserts none).
    pub fn asserted(self) -> Option<usize> {
        match self {
            Activity::Action { class, .. } => Some(class),
            Activity::NoAction | Activity::Unknown { .. } => None,
        }
    }
}

/// Where a segment is: its number in the stream (from 1) and its first frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SegmentInfo {
    pub id: u64,
    /// Index of its first frame among the stream's accepted frames (from 0).
    pub onset: u64,
    /// Frames it holds so far.
    pub frames: usize,
}

/// A segment that has ended, with its final recognition.
#[derive(Clone, Debug, PartialEq)]
pub struct EndedSegment {
    pub info: SegmentInfo,
    /// The final answer: `NoAction` for a segment too short to be an action.
    pub activity: Activity,
    /// The model's recognition of the whole segment (`None` when it was too short).
    pub prediction: Option<Prediction>,
}

/// What one pushed frame did to the stream.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Step {
    /// The segment that ended before or with this frame (at most one per frame).
    pub ended: Option<EndedSegment>,
    /// True when this frame began a new segment.
    pub began: bool,
}

/// The answer about an earlier frame, given `segment.answer_lag` frames after it was read.
#[derive(Clone, Debug, PartialEq)]
pub struct LaggedAnswer {
    /// Index of the frame the answer is about, among the stream's accepted frames.
    pub frame: u64,
    pub activity: Activity,
    /// The prediction behind it (`None` for no action).
    pub prediction: Option<Prediction>,
    /// The segment it belongs to: the one the frame lies in, or whose final lingers at it.
    pub segment: Option<SegmentInfo>,
}

/// One frame read with an answer lag: what it did to the stream, and the answer about the
/// frame `segment.answer_lag` frames before it, if one was asked for and there is one.
#[derive(Clone, Debug, PartialEq)]
pub struct LaggedReading {
    pub step: Step,
    pub answer: Option<LaggedAnswer>,
}

/// A frame read whose answer is still to be given (`segment.answer_lag`).
#[derive(Clone, Debug)]
struct Waiting {
    frame: u64,
    /// Its answer as it was read, when it lay between segments (no action, or a final
    /// lingering); `None` inside a segment, whose answer is made later.
    between: Option<(Activity, Option<Prediction>, Option<SegmentInfo>)>,
}

/// A segment that ended within the last `segment.answer_lag` frames, with its final.
#[derive(Clone, Debug)]
struct Ended {
    info: SegmentInfo,
    /// The frame that ended it: its last frame is followed by the quiet frames that
    /// confirmed the end, this one the last of them.
    ended_at: u64,
    activity: Activity,
    prediction: Option<Prediction>,
}

/// One frame read, and the stream's answer at it.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameReading {
    pub step: Step,
    pub activity: Activity,
    /// The model's prediction behind the answer (`None` between segments).
    pub prediction: Option<Prediction>,
}

/// Reads a whole continuous stream frame by frame, answering about every frame as the
/// recognizer publishes it (with `segment.answer_lag`, that many frames later, the last ones
/// when the stream is over): what `asom eval --continuous` scores. Frames the preprocessing
/// refuses are left out.
pub fn read_stream(model: &Pipeline, stream: &ContinuousStream, horizon: usize) -> StreamDecisions {
    let mut reader = model.continuous_reader();
    let mut out = StreamDecisions::default();
    let record = |out: &mut StreamDecisions, a: LaggedAnswer| {
        debug_assert_eq!(a.frame as usize, out.asserted.len(), "answers come in the order of the frames");
        out.asserted.push(a.activity.asserted());
        out.answers.push(answer(model, a.activity, a.prediction.as_ref()));
    };
    for (frame, label) in stream.frames.iter().zip(&stream.labels) {
        let Ok(reading) = reader.read_lagged(frame, horizon, true) else { continue };
        if let Some(e) = reading.step.ended {
            out.segments.push(found(e));
        }
        out.truth.push(*label);
        if let Some(a) = reading.answer {
            record(&mut out, a);
        }
    }
    if let Some(e) = reader.close() {
        out.segments.push(found(e));
    }
    for a in reader.flush() {
        record(&mut out, a);
    }
    out
}

/// A found segment as the scores count it: first frame, end, the class its final asserts.
fn found(e: EndedSegment) -> (usize, usize, Option<usize>) {
    let first = e.info.onset as usize;
    (first, first + e.info.frames, e.activity.asserted())
}

/// The stream with its actions cut where its labels say, the segmenter replaced by the truth:
/// each labelled run read from its first frame by its own reader, answered at every frame
/// as [`read_stream`] answers inside a segment (the run's last frame with its final), "no
/// action" outside. Not causal (it knows where actions begin and end): the ceiling a
/// segmenter is measured against, `asom eval --continuous --cut-by-truth`.
pub fn read_stream_cut_by_truth(model: &Pipeline, stream: &ContinuousStream, horizon: usize) -> StreamDecisions {
    let mut out = StreamDecisions::default();
    let mut runs = stream.true_segments().into_iter().peekable();
    // The run being read: its reader, first answered frame and end frame in the stream.
    let mut open: Option<(SequenceReader<'_>, usize, usize)> = None;
    for (t, (frame, label)) in stream.frames.iter().zip(&stream.labels).enumerate() {
        if runs.peek().is_some_and(|r| r.0 == t) {
            let (_, end, _) = runs.next().expect("peeked");
            open = Some((model.reader(), out.truth.len(), end));
        }
        let (activity, prediction) = match open.take() {
            None => (Activity::NoAction, None),
            Some((mut reader, first, end)) => {
                // A frame the preprocessing refuses is left out, as `read_stream` leaves it.
                let accepted = reader.push(frame).is_ok();
                let prediction = if t + 1 < end {
                    let prediction = if accepted { in_progress(model.config().segment.in_progress, &reader, horizon) } else { None };
                    open = Some((reader, first, end));
                    prediction
                } else {
                    // The run's last frame: its final, even when this frame was refused.
                    let last = reader.finish();
                    let asserted = last.as_ref().map_or(Activity::NoAction, |p| judge(model, p)).asserted();
                    out.segments.push((first, out.truth.len() + usize::from(accepted), asserted));
                    last
                };
                if !accepted {
                    continue;
                }
                (prediction.as_ref().map_or(Activity::NoAction, |p| judge(model, p)), prediction)
            }
        };
        out.truth.push(*label);
        out.asserted.push(activity.asserted());
        out.answers.push(answer(model, activity, prediction.as_ref()));
    }
    out
}

/// The class an answer names (asserted or unknown), its confidence and evidence.
fn answer(model: &Pipeline, activity: Activity, prediction: Option<&Prediction>) -> Option<Answer> {
    let (Activity::Action { class, confidence } | Activity::Unknown { class, confidence }, Some(p)) = (activity, prediction) else {
        return None;
    };
    Some(Answer { class, confidence, evidence: model.evidence(p) })
}

/// An ended segment's answer, still given for `frames` more frames.
#[derive(Clone, Debug)]
struct Linger {
    activity: Activity,
    prediction: Option<Prediction>,
    frames: usize,
    /// The segment whose final it is.
    segment: SegmentInfo,
}

/// Why a segment ends.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Ending {
    /// The motion stopped, the segment grew too long, or the stream ended.
    Stopped,
    /// The person walked off: the segment was the first steps, no action.
    Walked,
}

/// A segment being read: by its reader from the segment's onset, and by one more reader per
/// other onset hypothesis (`segment.onset_hypotheses`).
struct Open<'m> {
    info: SegmentInfo,
    reader: SequenceReader<'m>,
    alternatives: Vec<SequenceReader<'m>>,
}

impl<'m> Open<'m> {
    fn readers(&self) -> impl Iterator<Item = &SequenceReader<'m>> {
        std::iter::once(&self.reader).chain(&self.alternatives)
    }

    /// The prediction to answer with: the readers' whose two best output activities lie
    /// furthest apart (the segment's own reader on a tie). The margin, not a calibrated
    /// confidence: the calibration also weighs the share observed, which differs between the
    /// readers by their pre-rolls alone. Judged on the predictions themselves (simulated to
    /// the horizon), not on the observed parts alone, which picked worse on validation streams
    /// (docs/results.md run 15): each hypothesis costs a prediction.
    fn most_confident(&self, predict: impl Fn(&SequenceReader<'m>) -> Option<Prediction>) -> Option<Prediction> {
        let mut best: Option<(f32, Prediction)> = None;
        for p in self.readers().filter_map(predict) {
            let clarity = margin(&p.recognition.scores);
            if best.as_ref().is_none_or(|(c, _)| clarity > *c) {
                best = Some((clarity, p));
            }
        }
        best.map(|(_, p)| p)
    }
}

/// One continuous stream being segmented and read by a fitted [`Pipeline`].
pub struct ContinuousReader<'m> {
    model: &'m Pipeline,
    config: &'m SegmentConfig,
    /// Energy thresholds in body lengths per frame.
    onset_energy: f32,
    offset_energy: f32,
    max_frames: usize,
    min_frames: usize,
    /// The stream's own encoder: it accepts or refuses frames as a segment's reader would
    /// (a segment's reader starts afresh at its onset).
    encoder: FrameEncoder<'m>,
    meter: MotionMeter<'m>,
    track: WalkTrack,
    rest: RestPosture,
    /// The last raw frames since the previous segment ended: a new segment starts on them.
    recent: VecDeque<Vec<Vec3>>,
    /// Consecutive quiet frames between segments.
    still: usize,
    /// Consecutive frames above the onset threshold (idle) or below the offset one (in a segment).
    run: usize,
    /// Consecutive frames of a segment in which nothing moved (`segment.still_frames`).
    held: usize,
    open: Option<Open<'m>>,
    /// The last segment's final answer, held for `segment.linger` frames after it ended.
    linger: Option<Linger>,
    /// `segment.answer_lag`: the frames whose answers are still to be given, oldest first,
    /// and the segments that ended while they waited.
    waiting: VecDeque<Waiting>,
    ended: VecDeque<Ended>,
    segments: u64,
    accepted: u64,
}

impl<'m> ContinuousReader<'m> {
    pub(crate) fn new(model: &'m Pipeline) -> Self {
        let config = &model.config().segment;
        let scale = model.motion_median();
        let mean = model.mean_training_frames();
        ContinuousReader {
            model,
            config,
            onset_energy: config.onset * scale,
            offset_energy: config.offset * scale,
            max_frames: ((config.max_length * mean).round() as usize).max(2),
            min_frames: (config.min_length * mean).round() as usize,
            encoder: model.preprocessor().encoder(),
            meter: MotionMeter::new(config.energy_frames, model.preprocessor().layout()),
            track: WalkTrack::new(config.walking_frames),
            rest: RestPosture::new(config.rest_rate, config.rest_joints),
            recent: VecDeque::with_capacity(longest_pre_roll(config) + config.onset_frames + 1),
            run: 0,
            held: 0,
            still: 0,
            open: None,
            linger: None,
            waiting: VecDeque::with_capacity(config.answer_lag + 1),
            ended: VecDeque::new(),
            segments: 0,
            accepted: 0,
        }
    }

    /// Reads the next frame of the stream (joints in the model's layout order). A rejected
    /// frame changes nothing.
    pub fn push(&mut self, frame: &[Vec3]) -> Result<Step, FrameRejection> {
        self.encoder.push(frame)?;
        let motion = self.meter.push(frame);
        // A body stepping over the ground (pelvis travel over the energy window) begins no
        // action.
        let walking_metres = self.config.walking_metres;
        let stepping = walking_metres > 0.0 && motion.travel > walking_metres;
        let (active, quiet, walked) = match self.config.detector {
            // Session 7's: while stepping there is no energy, so what was going on ends.
            Detector::Motion => {
                let energy = if stepping { 0.0 } else { motion.energy };
                (energy > self.onset_energy, energy < self.offset_energy, false)
            }
            // Sitting down or stepping aside moves the pelvis too; only a walk covers
            // `walking_distance` within `walking_frames`, and it cancels the segment it
            // interrupts (its first steps looked like a gesture).
            Detector::Posture => {
                let walked = walking_metres > 0.0 && self.track.push(motion.pelvis) > self.config.walking_distance;
                let (active, quiet) = self.posture_state(frame, stepping || walked, motion.energy);
                (active && !stepping && !walked, quiet, walked)
            }
        };
        let index = self.accepted;
        self.accepted += 1;
        self.linger = self.linger.take().filter(|l| l.frames > 0 && !walked).map(|l| Linger { frames: l.frames - 1, ..l });
        let mut step = Step::default();
        match self.open.as_mut() {
            None => {
                // The oldest buffered frame's storage takes the new one once the buffer is full.
                let mut slot = if self.recent.len() >= longest_pre_roll(self.config) + self.config.onset_frames {
                    self.recent.pop_front().unwrap_or_default()
                } else {
                    Vec::with_capacity(frame.len())
                };
                slot.clear();
                slot.extend_from_slice(frame);
                self.recent.push_back(slot);
                // Nothing begins before the meter has a full window (its first readings see too
                // few frames to tell a step from a gesture).
                let measured = self.accepted > self.meter.span() as u64;
                self.run = if active && measured { self.run + 1 } else { 0 };
                if self.run >= self.config.onset_frames {
                    step.began = true;
                    self.begin(index);
                }
            }
            Some(open) => {
                // The stream's encoder took the frame, so the segment's takes it too (the same
                // checks); were it refused, the segment would only be a frame shorter.
                let _ = open.reader.push(frame);
                for r in &mut open.alternatives {
                    let _ = r.push(frame);
                }
                open.info.frames += 1;
                let long = open.info.frames >= self.max_frames;
                self.run = if quiet { self.run + 1 } else { 0 };
                self.held = if motion.energy < self.offset_energy { self.held + 1 } else { 0 };
                let held_still = self.config.detector == Detector::Posture && self.config.still_frames > 0 && self.held >= self.config.still_frames;
                // A stride passes through the rest posture too: a segment that ends while the
                // pelvis still travels was steps, not an action (one followed by a walk ends at
                // rest first).
                let stepped = stepping && self.config.detector == Detector::Posture;
                if walked {
                    step.ended = self.end(Ending::Walked);
                } else if self.run >= self.config.offset_frames || long {
                    step.ended = self.end(if stepped { Ending::Walked } else { Ending::Stopped });
                } else if held_still {
                    // The still frames are not counted in the action, as quiet ones are not.
                    self.run = self.held;
                    step.ended = self.end(Ending::Stopped);
                }
            }
        }
        Ok(step)
    }

    /// The posture detector's reading of a frame: (away from rest while something moves,
    /// back at rest). Between segments, quiet frames teach it the rest posture (not while the
    /// body travels); until it has seen one, nothing begins.
    fn posture_state(&mut self, frame: &[Vec3], travelling: bool, energy: f32) -> (bool, bool) {
        let deviation = self.rest.deviation(frame);
        let moving = energy >= self.offset_energy || travelling;
        self.still = if moving || self.open.is_some() { 0 } else { self.still + 1 };
        // Quiet frames near rest refine it; a pose away from it becomes the new rest only once
        // held still for `rest_hold` frames (a slow start of an action is not learned away).
        let near = deviation.is_none_or(|d| d < self.config.rest_onset);
        if self.still > 0 && (near || self.still >= self.config.rest_hold) {
            self.rest.learn();
        }
        match deviation {
            Some(d) => (d > self.config.rest_onset && moving, d < self.config.rest_offset),
            None => (false, true),
        }
    }

    /// Reads the next frame and answers at it: [`push`](Self::push), then
    /// [`current`](Self::current), except on a frame that ended a segment, whose answer is
    /// that segment's final one.
    pub fn read(&mut self, frame: &[Vec3], horizon: usize) -> Result<FrameReading, FrameRejection> {
        let step = self.push(frame)?;
        let (activity, prediction) = match &step.ended {
            Some(ended) => (ended.activity, ended.prediction.clone()),
            None => self.current(horizon),
        };
        Ok(FrameReading { step, activity, prediction })
    }

    /// Reads the next frame and, with `segment.answer_lag = L`, gives the answer about the
    /// frame read L frames before it, made with what is known now (when `answer`; a frame
    /// whose answer is not asked for costs no prediction). A frame inside a segment whose
    /// onset has been confirmed by now is answered as this frame would be (the prediction of
    /// the segment read so far), or with the segment's final if it has ended by now (the
    /// quiet frames that confirmed the end included); any other frame keeps the answer it had
    /// when it was read (no action, or a final lingering). With L = 0 this is [`read`](Self::read)
    /// (or [`push`](Self::push) when no answer is asked for).
    pub fn read_lagged(&mut self, frame: &[Vec3], horizon: usize, answer: bool) -> Result<LaggedReading, FrameRejection> {
        let lag = self.config.answer_lag as u64;
        if lag == 0 {
            let index = self.accepted;
            return Ok(if answer {
                let r = self.read(frame, horizon)?;
                let segment = match (&r.step.ended, &self.open, &self.linger) {
                    (Some(e), _, _) => Some(e.info),
                    (None, Some(open), _) => Some(open.info),
                    (None, None, Some(l)) => Some(l.segment),
                    (None, None, None) => None,
                };
                LaggedReading { step: r.step, answer: Some(LaggedAnswer { frame: index, activity: r.activity, prediction: r.prediction, segment }) }
            } else {
                LaggedReading { step: self.push(frame)?, answer: None }
            });
        }
        let step = self.push(frame)?;
        let now = self.accepted - 1;
        let between = match (&step.ended, &self.open) {
            (None, None) => Some(self.between_answer()),
            _ => None,
        };
        self.waiting.push_back(Waiting { frame: now, between });
        if self.waiting.len() as u64 <= lag {
            return Ok(LaggedReading { step, answer: None });
        }
        let due = self.waiting.pop_front().expect("more than the lag waits");
        // A segment that ended before the frame now answered about is no longer needed.
        while self.ended.front().is_some_and(|e| e.ended_at < due.frame) {
            self.ended.pop_front();
        }
        let answer = answer.then(|| self.answer_about(due, horizon));
        Ok(LaggedReading { step, answer })
    }

    /// The answers still owed when the stream is over (after [`close`](Self::close)): each
    /// waiting frame's, with what is known at the end.
    pub fn flush(&mut self) -> Vec<LaggedAnswer> {
        let answers = std::mem::take(&mut self.waiting).into_iter().map(|w| self.answer_about(w, 0)).collect();
        self.ended.clear();
        answers
    }

    /// The answer about a waiting frame now.
    fn answer_about(&self, waiting: Waiting, horizon: usize) -> LaggedAnswer {
        let frame = waiting.frame;
        if let Some(open) = self.open.as_ref().filter(|o| o.info.onset <= frame) {
            let (activity, prediction) = self.current(horizon);
            return LaggedAnswer { frame, activity, prediction, segment: Some(open.info) };
        }
        if let Some(e) = self.ended.iter().find(|e| e.info.onset <= frame && frame <= e.ended_at) {
            return LaggedAnswer { frame, activity: e.activity, prediction: e.prediction.clone(), segment: Some(e.info) };
        }
        let (activity, prediction, segment) = waiting.between.unwrap_or((Activity::NoAction, None, None));
        LaggedAnswer { frame, activity, prediction, segment }
    }

    /// The answer between segments: a final lingering, or no action.
    fn between_answer(&self) -> (Activity, Option<Prediction>, Option<SegmentInfo>) {
        match &self.linger {
            Some(l) => (l.activity, l.prediction.clone(), Some(l.segment)),
            None => (Activity::NoAction, None, None),
        }
    }

    /// The stream's answer now: no action between segments; inside one, the action predicted
    /// with the rest simulated up to `horizon` frames, or "unknown" when its margin is small.
    /// The prediction is the model's (for traces); `None` between segments.
    pub fn current(&self, horizon: usize) -> (Activity, Option<Prediction>) {
        match &self.open {
            None => match &self.linger {
                Some(l) => (l.activity, l.prediction.clone()),
                None => (Activity::NoAction, None),
            },
            Some(open) => match open.most_confident(|r| self.predict_in_progress(r, horizon)) {
                Some(p) => (self.activity_of(&p), Some(p)),
                None => (Activity::NoAction, None),
            },
        }
    }

    /// An action in progress, as `segment.in_progress` says.
    fn predict_in_progress(&self, reader: &SequenceReader<'m>, horizon: usize) -> Option<Prediction> {
        in_progress(self.config.in_progress, reader, horizon)
    }

    /// The segment being read, if any.
    pub fn segment(&self) -> Option<SegmentInfo> {
        self.open.as_ref().map(|o| o.info)
    }

    /// Ends the open segment (the stream stopped or restarted): its final recognition.
    pub fn close(&mut self) -> Option<EndedSegment> {
        self.end(Ending::Stopped)
    }

    /// Frames accepted so far.
    pub fn accepted(&self) -> u64 {
        self.accepted
    }

    /// A new segment on the buffered frames; the last of them is frame `index`.
    fn begin(&mut self, index: u64) {
        // Each reader starts on the last `pre roll + onset_frames` buffered frames.
        let held = self.recent.len();
        let start = |pre_roll: usize| -> SequenceReader<'m> {
            let mut reader = self.model.reader();
            for f in self.recent.iter().skip(held.saturating_sub(pre_roll + self.config.onset_frames)) {
                let _ = reader.push(f);
            }
            reader
        };
        let reader = start(self.config.pre_roll);
        let alternatives = self.config.onset_hypotheses.iter().map(|&h| start(h)).collect();
        let frames = held.min(self.config.pre_roll + self.config.onset_frames);
        self.recent.clear();
        self.segments += 1;
        let info = SegmentInfo { id: self.segments, onset: index + 1 - frames as u64, frames };
        self.open = Some(Open { info, reader, alternatives });
        self.linger = None;
        self.run = 0;
        self.held = 0;
    }

    fn end(&mut self, ending: Ending) -> Option<EndedSegment> {
        let mut open = self.open.take()?;
        // The action ended where the motion stopped: the quiet frames that confirmed it are
        // not counted in it (its reader saw them, as training sequences end at rest).
        let quiet = self.run.min(open.info.frames.saturating_sub(1));
        open.info.frames -= quiet;
        self.run = 0;
        self.recent.clear();
        if open.info.frames < self.min_frames || ending == Ending::Walked {
            self.remember_end(open.info, Activity::NoAction, None);
            return Some(EndedSegment { info: open.info, activity: Activity::NoAction, prediction: None });
        }
        let prediction = open.most_confident(SequenceReader::finish);
        let activity = prediction.as_ref().map_or(Activity::NoAction, |p| self.activity_of(p));
        self.remember_end(open.info, activity, prediction.as_ref());
        if self.config.linger > 0 && activity != Activity::NoAction {
            self.linger = Some(Linger { activity, prediction: prediction.clone(), frames: self.config.linger, segment: open.info });
        }
        Some(EndedSegment { info: open.info, activity, prediction })
    }

    /// With an answer lag, the frames of a segment that ended are answered with its final.
    fn remember_end(&mut self, info: SegmentInfo, activity: Activity, prediction: Option<&Prediction>) {
        if self.config.answer_lag > 0 {
            self.ended.push_back(Ended { info, ended_at: self.accepted.saturating_sub(1), activity, prediction: prediction.cloned() });
        }
    }

    fn activity_of(&self, p: &Prediction) -> Activity {
        judge(self.model, p)
    }
}

/// The prediction of an action in progress read so far by `reader`, made as `how` says.
fn in_progress(how: InProgress, reader: &SequenceReader<'_>, horizon: usize) -> Option<Prediction> {
    match how {
        InProgress::Simulate => reader.predict(horizon),
        InProgress::Prefix => reader.predict_prefix(horizon),
        InProgress::SimulateAndPrefix => {
            let mut simulated = reader.predict(horizon)?;
            let twin = reader.predict_prefix(horizon)?;
            simulated.recognition = crate::Recognition::mean_of(&simulated.recognition, &twin.recognition);
            Some(simulated)
        }
    }
}

/// The answer a prediction inside a segment gives: its class, unless its margin is below
/// `segment.unknown_below` or its (calibrated) confidence below `segment.unknown_confidence`.
fn judge(model: &Pipeline, p: &Prediction) -> Activity {
    let config = &model.config().segment;
    let class = p.recognition.class;
    let confidence = model.confidence(p);
    let unsure = margin(&p.recognition.scores) < config.unknown_below || (model.calibration().is_some() && confidence < config.unknown_confidence);
    if unsure {
        Activity::Unknown { class, confidence }
    } else {
        Activity::Action { class, confidence }
    }
}

/// The longest pre-roll any onset hypothesis needs buffered.
fn longest_pre_roll(config: &crate::config::SegmentConfig) -> usize {
    config.onset_hypotheses.iter().copied().fold(config.pre_roll, usize::max)
}

/// How far the best output activity leads the second best (the whole best one when there is
/// a single class): the confidence a segment's action is judged by.
pub fn margin(scores: &[f32]) -> f32 {
    let mut best = f32::NEG_INFINITY;
    let mut second = f32::NEG_INFINITY;
    for &s in scores {
        if s > best {
            second = best;
            best = s;
        } else if s > second {
            second = s;
        }
    }
    if second.is_finite() { best - second } else { best.max(0.0) }
}

/// The person's rest posture, learned from the quiet frames between actions, and how far a
/// frame's posture is from it: the mean distance of the joints about the centroid, after the
/// frame is turned about the vertical (y) axis to the rest's heading (so turning on the spot
/// is not an action), in units of the rest posture's mean joint distance from its centroid
/// (so the thresholds fit a child and an adult alike).
#[derive(Clone, Debug)]
pub(crate) struct RestPosture {
    rate: f32,
    /// The distance is the mean over this many joints furthest from rest (0: all).
    joints: usize,
    /// Centroid-relative joints of the rest posture; empty until a quiet frame was seen.
    rest: Vec<Vec3>,
    /// Its mean distance from the centroid.
    size: f32,
    /// Quiet frames averaged so far (the first 1 / rate are weighed equally).
    seen: u32,
    /// The last frame, centred and turned to the rest's heading.
    aligned: Vec<Vec3>,
    /// Its joints' distances from rest (kept to spare an allocation a frame).
    distances: Vec<f32>,
}

impl RestPosture {
    pub(crate) fn new(rate: f32, joints: usize) -> Self {
        RestPosture { rate, joints, rest: Vec::new(), size: 0.0, seen: 0, aligned: Vec::new(), distances: Vec::new() }
    }

    /// How far `frame` is from the rest posture (`None` before one is known).
    pub(crate) fn deviation(&mut self, frame: &[Vec3]) -> Option<f32> {
        let centroid = frame.iter().copied().sum::<Vec3>() / frame.len().max(1) as f32;
        self.aligned.clear();
        self.aligned.extend(frame.iter().map(|p| *p - centroid));
        if self.rest.len() != frame.len() || self.size <= 0.0 {
            return None;
        }
        turn_to(&mut self.aligned, &self.rest);
        let apart = |(p, r): (&Vec3, &Vec3)| (*p - *r).length();
        let joints = self.joints;
        if joints == 0 || joints >= frame.len() {
            let distance = self.aligned.iter().zip(&self.rest).map(apart).sum::<f32>();
            return Some(distance / frame.len() as f32 / self.size);
        }
        self.distances.clear();
        self.distances.extend(self.aligned.iter().zip(&self.rest).map(apart));
        let (_, _, furthest) = self.distances.select_nth_unstable_by(frame.len() - joints - 1, f32::total_cmp);
        let distance = furthest.iter().sum::<f32>();
        Some(distance / joints as f32 / self.size)
    }

    /// Folds the last frame given to [`deviation`](Self::deviation) into the rest posture.
    pub(crate) fn learn(&mut self) {
        if self.aligned.is_empty() {
            return;
        }
        if self.rest.len() != self.aligned.len() {
            self.rest.clone_from(&self.aligned);
            self.seen = 1;
        } else {
            self.seen = self.seen.saturating_add(1);
            let weight = (1.0 / self.seen as f32).max(self.rate);
            for (r, p) in self.rest.iter_mut().zip(&self.aligned) {
                *r += (*p - *r) * weight;
            }
        }
        self.size = self.rest.iter().map(|r| r.length()).sum::<f32>() / self.rest.len() as f32;
    }
}

/// Turns centred joints about the vertical axis to the heading that brings them closest to
/// `target` (least squares: the angle is atan2 of the summed cross and dot products of their
/// ground-plane (x, z) parts).
fn turn_to(joints: &mut [Vec3], target: &[Vec3]) {
    let (mut dot, mut cross) = (0.0f32, 0.0f32);
    for (p, r) in joints.iter().zip(target) {
        dot += p.x * r.x + p.z * r.z;
        cross += p.z * r.x - p.x * r.z;
    }
    let (sin, cos) = cross.atan2(dot).sin_cos();
    for p in joints.iter_mut() {
        *p = Vec3::new(cos * p.x + sin * p.z, p.y, -sin * p.x + cos * p.z);
    }
}

/// Frames averaged at each end of the motion window, against tracking noise.
const MOTION_SMOOTHING: usize = 3;

/// The motion of a stream at a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motion {
    /// Mean displacement of the joints about the body's centroid over the window, metres:
    /// posture change, whatever the body's place and heading.
    pub energy: f32,
    /// Ground-plane (x, z) displacement of the pelvis over the window, metres.
    pub travel: f32,
    /// Where the pelvis is now.
    pub pelvis: Vec3,
}

/// Where the pelvis was over the last frames: how far a walk has gone.
#[derive(Clone, Debug)]
pub(crate) struct WalkTrack {
    frames: usize,
    recent: VecDeque<Vec3>,
}

impl WalkTrack {
    pub(crate) fn new(frames: usize) -> Self {
        WalkTrack { frames, recent: VecDeque::with_capacity(frames + 1) }
    }

    /// Records where the pelvis is; returns its ground-plane (x, z) distance from where it was
    /// `frames` frames ago (or at the first frame, before then), metres.
    pub(crate) fn push(&mut self, pelvis: Vec3) -> f32 {
        if self.recent.len() > self.frames {
            self.recent.pop_front();
        }
        self.recent.push_back(pelvis);
        let d = pelvis - self.recent.front().copied().unwrap_or(pelvis);
        (d.x * d.x + d.z * d.z).sqrt()
    }
}

/// Measures motion in camera space over a window of frames: the centroid-relative posture and
/// the centroid, each averaged over [`MOTION_SMOOTHING`] frames, now against `window` frames
/// ago. Tracking noise stays the same size over a longer window while real motion grows with
/// it; subtracting the centroid keeps walking and the body's own sway out of the energy.
#[derive(Clone, Debug)]
pub(crate) struct MotionMeter<'l> {
    window: usize,
    /// Where the pelvis is in a frame (the travel is measured there, not at the centroid,
    /// which a punch or a side kick moves by a tenth of a metre).
    layout: &'l JointLayout,
    /// (centroid-relative joints, pelvis) of the last window + smoothing frames.
    recent: VecDeque<(Vec<Vec3>, Vec3)>,
    /// Sums of the oldest and the newest frames' joints, kept to spare an allocation a frame.
    old_sum: Vec<Vec3>,
    new_sum: Vec<Vec3>,
}

impl<'l> MotionMeter<'l> {
    pub(crate) fn new(window: usize, layout: &'l JointLayout) -> Self {
        MotionMeter { window, layout, recent: VecDeque::with_capacity(window + MOTION_SMOOTHING + 1), old_sum: Vec::new(), new_sum: Vec::new() }
    }

    /// Frames a full reading spans: the window and the smoothing at its far end.
    pub(crate) fn span(&self) -> usize {
        self.window + MOTION_SMOOTHING - 1
    }

    pub(crate) fn push(&mut self, frame: &[Vec3]) -> Motion {
        let centroid = frame.iter().copied().sum::<Vec3>() / frame.len().max(1) as f32;
        // Once the window is full, the oldest frame's storage takes the new one.
        let mut rel = if self.recent.len() >= self.window + MOTION_SMOOTHING {
            self.recent.pop_front().map(|(r, _)| r).unwrap_or_default()
        } else {
            Vec::with_capacity(frame.len())
        };
        rel.clear();
        rel.extend(frame.iter().map(|p| *p - centroid));
        self.recent.push_back((rel, self.layout.pelvis(frame)));
        let n = self.recent.len();
        let m = MOTION_SMOOTHING.min(n);
        // The newest m frames against the oldest m (the window ago once it is full).
        let sum = |frames: std::collections::vec_deque::Iter<'_, (Vec<Vec3>, Vec3)>, joints: &mut Vec<Vec3>| {
            joints.clear();
            joints.resize(frame.len(), Vec3::ZERO);
            let mut centre = Vec3::ZERO;
            for (rel, c) in frames {
                for (j, p) in joints.iter_mut().zip(rel) {
                    *j += *p;
                }
                centre += *c;
            }
            centre
        };
        let ca = sum(self.recent.range(..m), &mut self.old_sum);
        let cb = sum(self.recent.range(n - m..), &mut self.new_sum);
        let (a, b) = (&self.old_sum, &self.new_sum);
        let scale = 1.0 / m as f32;
        let energy = a.iter().zip(b).map(|(x, y)| ((*y - *x) * scale).length()).sum::<f32>() / frame.len().max(1) as f32;
        let d = (cb - ca) * scale;
        Motion { energy, travel: (d.x * d.x + d.z * d.z).sqrt(), pelvis: self.layout.pelvis(frame) }
    }
}

/// The median motion energy of the training sequences' frames (each sequence measured from
/// its own start): the scale `segment.onset` and `segment.offset` multiply.
pub(crate) fn median_energy(sequences: &[&crate::sequence::Sequence], window: usize, layout: &JointLayout) -> f32 {
    let mut energies: Vec<f32> = Vec::new();
    for s in sequences {
        let mut meter = MotionMeter::new(window, layout);
        for (t, f) in s.frames.iter().enumerate() {
            let e = meter.push(f).energy;
            if t >= window + MOTION_SMOOTHING - 1 {
                energies.push(e);
            }
        }
    }
    if energies.is_empty() {
        return 1e-6;
    }
    let middle = energies.len() / 2;
    let (_, median, _) = energies.select_nth_unstable_by(middle, f32::total_cmp);
    median.max(1e-6)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    fn body(scale: f32) -> Vec<Vec3> {
        [[0.0, 1.5, 0.0], [0.2, 1.3, 0.05], [-0.2, 1.3, 0.0], [0.25, 0.9, 0.1], [-0.25, 0.9, 0.0], [0.1, 0.0, 0.0], [-0.1, 0.0, 0.02]]
            .iter()
            .map(|p| Vec3::from_array(*p) * scale)
            .collect()
    }

    #[test]
    fn the_rest_posture_is_the_same_wherever_the_person_stands_and_whichever_way_they_face() {
        let mut rest = RestPosture::new(0.1, 0);
        assert_eq!(rest.deviation(&body(1.0)), None, "no rest posture before a quiet frame");
        rest.learn();
        let moved: Vec<Vec3> = body(1.0).iter().map(|p| Quat::from_rotation_y(1.1) * *p + Vec3::new(2.0, 0.0, -1.0)).collect();
        assert!(rest.deviation(&moved).unwrap() < 1e-5);
        // A raised hand is away from rest by the same share on a child as on an adult.
        let raised = |scale: f32| {
            let mut b = body(scale);
            b[3] = Vec3::new(0.25, 1.8, 0.1) * scale;
            b
        };
        let adult = rest.deviation(&raised(1.0)).unwrap();
        let mut child_rest = RestPosture::new(0.1, 0);
        child_rest.deviation(&body(0.6));
        child_rest.learn();
        let child = child_rest.deviation(&raised(0.6)).unwrap();
        assert!(adult > 0.1 && (adult - child).abs() < 1e-5, "{adult} {child}");
    }

    #[test]
    fn the_distance_from_rest_can_be_the_mean_over_the_joints_furthest_from_it() {
        let mut raised = body(1.0);
        raised[3] = Vec3::new(0.25, 1.8, 0.1);
        let deviation = |joints: usize| {
            let mut rest = RestPosture::new(0.1, joints);
            rest.deviation(&body(1.0));
            rest.learn();
            rest.deviation(&raised).unwrap()
        };
        // By hand: each joint's distance from rest once both are centred (the raised hand moves
        // the centroid, so every joint is a little away), the two largest averaged.
        let centred = |f: &[Vec3]| {
            let c = f.iter().copied().sum::<Vec3>() / f.len() as f32;
            f.iter().map(|p| *p - c).collect::<Vec<_>>()
        };
        let (rest, now) = (centred(&body(1.0)), centred(&raised));
        let size = rest.iter().map(|r| r.length()).sum::<f32>() / rest.len() as f32;
        let mut apart: Vec<f32> = rest.iter().zip(&now).map(|(r, p)| (*p - *r).length()).collect();
        apart.sort_by(|a, b| b.total_cmp(a));
        let two = (apart[0] + apart[1]) / 2.0 / size;
        assert!((deviation(2) - two).abs() < 1e-4, "{} {two}", deviation(2));
        // All joints (0, or as many as the body has): the mean over every one.
        let all = apart.iter().sum::<f32>() / apart.len() as f32 / size;
        assert!((deviation(0) - all).abs() < 1e-4 && deviation(0) == deviation(body(1.0).len()));
        // One hand raised: over the two joints furthest from rest, twice as far as over all.
        assert!(deviation(2) > 2.0 * deviation(0), "{} {}", deviation(2), deviation(0));
    }

    #[test]
    fn the_rest_posture_follows_the_quiet_frames() {
        let mut rest = RestPosture::new(0.5, 0);
        rest.deviation(&body(1.0));
        rest.learn();
        let mut lowered = body(1.0);
        lowered[0].y -= 0.2;
        let before = rest.deviation(&lowered).unwrap();
        rest.learn();
        let after = rest.deviation(&lowered).unwrap();
        // Two frames averaged equally, then the new one weighed by the rate.
        assert!(after < before * 0.6 && after > 0.0, "{before} {after}");
    }
}
