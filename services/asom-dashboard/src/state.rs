//! What the dashboard knows: every live stream's latest prediction, a short history of its
//! class scores, its latest simulated trace, and every recognizer's health. No transport and
//! no clock of its own (times are passed in), so it is tested directly.
//!
//! Everything is bounded: streams idle past `forget_after_ms` are forgotten, at most
//! `max_streams` are kept (the least recently updated goes first), histories are ring buffers
//! sampled at most every `history_spacing_ms`, and traces are checked against their map size
//! before they are kept. A hostile or broken publisher can fill none of it.

use std::collections::{BTreeMap, VecDeque};

use asom_proto::{Counters, ModelInfo, ModelPostures, Prediction, PredictionKind, RecognizerStatus, SimulatedTrace};
use serde::Serialize;

/// Bounds of what is kept.
#[derive(Clone, Debug)]
pub struct DashboardConfig {
    /// History points kept per stream.
    pub history_points: usize,
    /// Minimum time between two history points of a stream (finals are always kept).
    pub history_spacing_ms: u64,
    /// A stream with no prediction for this long is forgotten.
    pub forget_after_ms: u64,
    /// Most streams kept at once.
    pub max_streams: usize,
    /// Final recognitions listed.
    pub recent_finals: usize,
    /// Largest map a trace may describe (rows x cols).
    pub max_map_neurons: usize,
}

impl Default for DashboardConfig {
    fn default() -> Self {
        DashboardConfig {
            history_points: 300,
            history_spacing_ms: 100,
            forget_after_ms: 60_000,
            max_streams: 5_000,
            recent_finals: 40,
            max_map_neurons: 1 << 20,
        }
    }
}

/// Why a message was not taken as it came.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refusal {
    /// A trace whose winner indices fall outside its own map.
    TraceOutsideMap,
    /// A trace whose map is empty or larger than `max_map_neurons`.
    TraceMapSize,
    /// Postures whose parts disagree ([`ModelPostures::check`]), of a map larger than
    /// `max_map_neurons` or with more joints than a frame carries.
    Postures,
}

/// Models whose postures are kept at once (streams of an older model may still be shown).
const POSTURE_MODELS: usize = 4;
/// Models remembered as asked for: a hostile publisher's traces may name any model id.
const POSTURE_ASKS: usize = 64;
/// A model whose postures did not come is asked for again after this long.
const POSTURES_ASK_AGAIN_MS: u64 = 5_000;

#[derive(Clone, Debug, Serialize)]
pub struct HistoryPoint {
    pub t_ms: u64,
    pub scores: Vec<f32>,
    pub action: u32,
    pub simulated_fraction: f32,
    #[serde(rename = "final")]
    pub is_final: bool,
}

/// One stretch of a stream's timeline: consecutive predictions that agree on what the stream
/// is doing (state and action) and on the truth the frames carry.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TimelineSpan {
    pub start_ms: u64,
    pub end_ms: u64,
    pub state: asom_proto::ActivityState,
    /// The action named (`u32::MAX` for no action).
    pub action: u32,
    /// The highest confidence seen in the span (a probability for a calibrated model, a
    /// score margin otherwise).
    pub confidence: f32,
    /// The frames' ground truth, -1 when they carry none.
    pub truth: i32,
    /// The span ended with its segment's or sequence's final recognition.
    #[serde(rename = "final")]
    pub is_final: bool,
}

/// How long a stream's timeline reaches back.
pub const TIMELINE_MS: u64 = 60_000;
/// At most this many spans a stream (a flickering answer cannot grow it without bound).
const TIMELINE_SPANS: usize = 600;

struct StreamState {
    last: Prediction,
    updated_ms: u64,
    history: VecDeque<HistoryPoint>,
    timeline: VecDeque<TimelineSpan>,
    trace: Option<SimulatedTrace>,
    finals: u64,
    finals_labelled: u64,
    finals_correct: u64,
}

struct RecognizerView {
    alive: bool,
    changed_ms: u64,
    status: Option<RecognizerStatus>,
    status_ms: u64,
    /// Frames accepted per second between the last two statuses.
    frames_per_second: Option<f64>,
}

impl RecognizerView {
    fn new(alive: bool, now_ms: u64) -> Self {
        RecognizerView { alive, changed_ms: now_ms, status: None, status_ms: 0, frames_per_second: None }
    }
}

/// One final recognition, for the list of recent ones.
#[derive(Clone, Debug, Serialize)]
pub struct FinalView {
    pub stream_id: u64,
    pub action_name: String,
    pub kind: PredictionKind,
    pub frames_observed: u32,
    pub true_label: i32,
    pub correct: Option<bool>,
    pub t_ms: u64,
}

/// Counts of what the dashboard itself received.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Received {
    pub predictions: u64,
    pub traces: u64,
    /// Payloads that did not decode (by the wire format of their encoding).
    pub undecodable: u64,
    /// Traces refused by [`Refusal`].
    pub traces_refused: u64,
    /// Models' postures taken, and refused by [`Refusal::Postures`].
    pub postures: u64,
    pub postures_refused: u64,
    /// Status replies that did not decode.
    pub bad_status_replies: u64,
    pub streams_forgotten: u64,
    pub finals: u64,
    pub finals_labelled: u64,
    pub finals_correct: u64,
}

pub struct Dashboard {
    config: DashboardConfig,
    streams: BTreeMap<u64, StreamState>,
    recognizers: BTreeMap<String, RecognizerView>,
    models: BTreeMap<u64, ModelInfo>,
    recent_finals: VecDeque<FinalView>,
    received: Received,
    /// Each model's postures as the page reads them (JSON), the newest last.
    postures: VecDeque<(u64, std::sync::Arc<String>)>,
    /// When each model's postures were last asked for, the newest last.
    postures_asked: VecDeque<(u64, u64)>,
}

/// A stream in the list.
#[derive(Debug, Serialize)]
pub struct StreamRow {
    pub stream_id: u64,
    /// The id in decimal: a browser reads JSON numbers as doubles, exact only below 2^53.
    pub stream_key: String,
    pub action: u32,
    pub action_name: String,
    /// Action, unknown, or no action (continuous streams between actions).
    pub state: asom_proto::ActivityState,
    pub score: Option<f32>,
    pub kind: PredictionKind,
    pub frames_observed: u32,
    pub frames_simulated: u32,
    pub simulated_fraction: f32,
    pub true_label: i32,
    pub age_ms: u64,
    pub finals: u64,
    pub finals_correct: u64,
    pub finals_labelled: u64,
}

/// The trace of the selected stream, checked against its map.
#[derive(Debug, Serialize)]
pub struct TraceView {
    pub frame_sequence: u64,
    /// The model's id in decimal, for `/api/postures?model=` (see [`StreamRow::stream_key`]).
    pub model_key: String,
    pub map_rows: u32,
    pub map_cols: u32,
    pub observed: Vec<u32>,
    pub simulated: Vec<u32>,
    pub activity: Option<Vec<f32>>,
}

/// Everything about the selected stream.
#[derive(Debug, Serialize)]
pub struct StreamDetail {
    /// The stream id in decimal (see [`StreamRow::stream_key`]).
    pub stream_key: String,
    pub prediction: Prediction,
    /// The class names of the model that made the prediction (empty until a recognizer's
    /// status named them).
    pub classes: Vec<String>,
    /// What the model's confidences are: "probability" (calibrated) or "margin" (also until
    /// a status named the model).
    pub confidence: String,
    pub history: Vec<HistoryPoint>,
    /// The last minute: predicted states and actions, and the truth where frames carry it.
    pub timeline: Vec<TimelineSpan>,
    pub trace: Option<TraceView>,
}

#[derive(Debug, Serialize)]
pub struct RecognizerRow {
    pub recognizer_id: String,
    pub alive: bool,
    /// Since the token last came or went.
    pub for_ms: u64,
    pub status_age_ms: Option<u64>,
    pub uptime_ms: Option<u64>,
    pub version: Option<String>,
    pub model: Option<ModelInfo>,
    pub counters: Option<Counters>,
    pub open_streams: Option<usize>,
    pub frames_per_second: Option<f64>,
}

/// What the page draws, at one moment.
#[derive(Debug, Serialize)]
pub struct Snapshot {
    pub time_ms: u64,
    pub recognizers: Vec<RecognizerRow>,
    /// At most `max_rows` streams, the most recently updated, in stream-id order.
    pub streams: Vec<StreamRow>,
    /// Streams known, listed or not.
    pub stream_count: usize,
    /// The stream asked for, or else the most recently updated one.
    pub selected: Option<StreamDetail>,
    pub recent_finals: Vec<FinalView>,
    pub received: Received,
}

impl Dashboard {
    pub fn new(config: DashboardConfig) -> Self {
        Dashboard {
            config,
            streams: BTreeMap::new(),
            recognizers: BTreeMap::new(),
            models: BTreeMap::new(),
            recent_finals: VecDeque::new(),
            received: Received::default(),
            postures: VecDeque::new(),
            postures_asked: VecDeque::new(),
        }
    }

    /// Whether to ask for `model_id`'s postures now: not held, and not asked for in the last
    /// [`POSTURES_ASK_AGAIN_MS`]. Saying yes records the ask.
    pub fn wants_postures(&mut self, model_id: u64, now_ms: u64) -> bool {
        if self.postures.iter().any(|(id, _)| *id == model_id) {
            return false;
        }
        if self.postures_asked.iter().any(|&(id, at)| id == model_id && now_ms.saturating_sub(at) < POSTURES_ASK_AGAIN_MS) {
            return false;
        }
        self.postures_asked.retain(|(id, _)| *id != model_id);
        self.postures_asked.push_back((model_id, now_ms));
        while self.postures_asked.len() > POSTURE_ASKS {
            self.postures_asked.pop_front();
        }
        true
    }

    /// Keeps a model's postures for the page if they are consistent and within bounds.
    pub fn take_postures(&mut self, postures: ModelPostures) -> Result<(), Refusal> {
        let neurons = (postures.map_rows as usize).saturating_mul(postures.map_cols as usize);
        let fits = neurons > 0 && neurons <= self.config.max_map_neurons && postures.joints.len() <= asom_proto::MAX_JOINTS;
        let json = if fits && postures.check().is_ok() { serde_json::to_string(&postures).ok() } else { None };
        let Some(json) = json else {
            self.received.postures_refused += 1;
            return Err(Refusal::Postures);
        };
        self.received.postures += 1;
        self.postures.retain(|(id, _)| *id != postures.model_id);
        self.postures.push_back((postures.model_id, std::sync::Arc::new(json)));
        while self.postures.len() > POSTURE_MODELS {
            self.postures.pop_front();
        }
        Ok(())
    }

    /// A model's postures as JSON (`ModelPostures`), when held.
    pub fn postures_json(&self, model_id: u64) -> Option<std::sync::Arc<String>> {
        self.postures.iter().find(|(id, _)| *id == model_id).map(|(_, json)| json.clone())
    }

    /// Counts a payload that did not decode; returns the count so far.
    pub fn count_undecodable(&mut self) -> u64 {
        self.received.undecodable += 1;
        self.received.undecodable
    }

    pub fn count_bad_status(&mut self, n: usize) {
        self.received.bad_status_replies += n as u64;
    }

    pub fn take_prediction(&mut self, prediction: Prediction, now_ms: u64) {
        self.received.predictions += 1;
        let config = &self.config;
        if !self.streams.contains_key(&prediction.stream_id) && self.streams.len() >= config.max_streams {
            // Full: the stream updated longest ago makes room.
            if let Some((&oldest, _)) = self.streams.iter().min_by_key(|(_, s)| s.updated_ms) {
                self.streams.remove(&oldest);
                self.received.streams_forgotten += 1;
            }
        }
        let stream = self.streams.entry(prediction.stream_id).or_insert_with(|| StreamState {
            last: prediction.clone(),
            updated_ms: now_ms,
            history: VecDeque::new(),
            timeline: VecDeque::new(),
            trace: None,
            finals: 0,
            finals_labelled: 0,
            finals_correct: 0,
        });
        let is_final = prediction.kind.is_final();
        extend_timeline(&mut stream.timeline, &prediction, now_ms);
        let due = stream.history.back().is_none_or(|p| now_ms.saturating_sub(p.t_ms) >= config.history_spacing_ms);
        if is_final || due {
            if stream.history.len() >= config.history_points {
                stream.history.pop_front();
            }
            stream.history.push_back(HistoryPoint {
                t_ms: now_ms,
                scores: prediction.scores.clone(),
                action: prediction.action,
                simulated_fraction: prediction.simulated_fraction,
                is_final,
            });
        }
        if is_final {
            let correct = (prediction.kind == PredictionKind::FinalEnd && prediction.true_label >= 0)
                .then_some(prediction.true_label as u32 == prediction.action);
            stream.finals += 1;
            self.received.finals += 1;
            if let Some(ok) = correct {
                stream.finals_labelled += 1;
                self.received.finals_labelled += 1;
                if ok {
                    stream.finals_correct += 1;
                    self.received.finals_correct += 1;
                }
            }
            if self.recent_finals.len() >= config.recent_finals {
                self.recent_finals.pop_back();
            }
            self.recent_finals.push_front(FinalView {
                stream_id: prediction.stream_id,
                action_name: prediction.action_name.clone(),
                kind: prediction.kind,
                frames_observed: prediction.frames_observed,
                true_label: prediction.true_label,
                correct,
                t_ms: now_ms,
            });
        }
        stream.last = prediction;
        stream.updated_ms = now_ms;
    }

    /// Keeps a stream's latest trace if it is consistent with its own map.
    pub fn take_trace(&mut self, mut trace: SimulatedTrace) -> Result<(), Refusal> {
        self.received.traces += 1;
        let neurons = (trace.map_rows as usize).saturating_mul(trace.map_cols as usize);
        let refusal = if neurons == 0 || neurons > self.config.max_map_neurons {
            Some(Refusal::TraceMapSize)
        } else if trace.observed.iter().chain(&trace.simulated).any(|&w| w as usize >= neurons) {
            Some(Refusal::TraceOutsideMap)
        } else {
            None
        };
        if let Some(r) = refusal {
            self.received.traces_refused += 1;
            return Err(r);
        }
        if trace.activity.as_ref().is_some_and(|a| a.len() != neurons) {
            // The trajectory is good; an activity map of the wrong size is not drawn.
            trace.activity = None;
        }
        // Only streams with a prediction are shown: a trace alone does not create one.
        if let Some(stream) = self.streams.get_mut(&trace.stream_id) {
            stream.trace = Some(trace);
        }
        Ok(())
    }

    pub fn recognizer_alive(&mut self, id: &str, alive: bool, now_ms: u64) {
        let view = self.recognizers.entry(id.to_string()).or_insert_with(|| RecognizerView::new(alive, now_ms));
        if view.alive != alive {
            view.alive = alive;
            view.changed_ms = now_ms;
        }
    }

    pub fn take_status(&mut self, status: RecognizerStatus, now_ms: u64) {
        self.models.insert(status.model.model_id, status.model.clone());
        // A status answer means it is up, even if its token has not reached us yet.
        let view = self.recognizers.entry(status.recognizer_id.clone()).or_insert_with(|| RecognizerView::new(true, now_ms));
        if let Some(previous) = &view.status {
            let seconds = status.uptime_ms.saturating_sub(previous.uptime_ms) as f64 / 1000.0;
            let frames = status.counters.frames_accepted.saturating_sub(previous.counters.frames_accepted) as f64;
            // The same process (uptime went on), not a restart under the same id.
            if status.uptime_ms > previous.uptime_ms && seconds >= 0.2 {
                view.frames_per_second = Some(frames / seconds);
            } else if status.uptime_ms < previous.uptime_ms {
                view.frames_per_second = None;
            }
        }
        view.status = Some(status);
        view.status_ms = now_ms;
    }

    /// Forgets streams idle past `forget_after_ms`.
    pub fn expire(&mut self, now_ms: u64) {
        let limit = self.config.forget_after_ms;
        let before = self.streams.len();
        self.streams.retain(|_, s| now_ms.saturating_sub(s.updated_ms) < limit);
        self.received.streams_forgotten += (before - self.streams.len()) as u64;
    }

    pub fn stream_count(&self) -> usize {
        self.streams.len()
    }

    /// The view at `now_ms`: up to `max_rows` streams, and `selected` (or the most recently
    /// updated stream) in detail.
    pub fn snapshot(&self, selected: Option<u64>, max_rows: usize, now_ms: u64) -> Snapshot {
        let mut streams: Vec<StreamRow> = self
            .streams
            .values()
            .map(|s| {
                let p = &s.last;
                StreamRow {
                    stream_id: p.stream_id,
                    stream_key: p.stream_id.to_string(),
                    action: p.action,
                    action_name: p.action_name.clone(),
                    state: p.state,
                    score: p.scores.get(p.action as usize).copied(),
                    kind: p.kind,
                    frames_observed: p.frames_observed,
                    frames_simulated: p.frames_simulated,
                    simulated_fraction: p.simulated_fraction,
                    true_label: p.true_label,
                    age_ms: now_ms.saturating_sub(s.updated_ms),
                    finals: s.finals,
                    finals_correct: s.finals_correct,
                    finals_labelled: s.finals_labelled,
                }
            })
            .collect();
        if streams.len() > max_rows {
            streams.sort_by_key(|s| (s.age_ms, s.stream_id));
            streams.truncate(max_rows);
        }
        streams.sort_by_key(|s| s.stream_id);
        let chosen = selected
            .and_then(|id| self.streams.get(&id))
            .or_else(|| self.streams.values().max_by_key(|s| (s.updated_ms, std::cmp::Reverse(s.last.stream_id))));
        let selected = chosen.map(|s| {
            let model = self.models.get(&s.last.model_id).or_else(|| self.models.values().next());
            StreamDetail {
                stream_key: s.last.stream_id.to_string(),
                prediction: s.last.clone(),
                classes: model.map(|m| m.classes.clone()).unwrap_or_default(),
                confidence: model.map_or_else(|| "margin".into(), |m| m.confidence.clone()),
                history: s.history.iter().cloned().collect(),
                timeline: s.timeline.iter().cloned().collect(),
                trace: s.trace.as_ref().map(|t| TraceView {
                    frame_sequence: t.frame_sequence,
                    model_key: t.model_id.to_string(),
                    map_rows: t.map_rows,
                    map_cols: t.map_cols,
                    observed: t.observed.clone(),
                    simulated: t.simulated.clone(),
                    activity: t.activity.clone(),
                }),
            }
        });
        let recognizers = self
            .recognizers
            .iter()
            .map(|(id, r)| RecognizerRow {
                recognizer_id: id.clone(),
                alive: r.alive,
                for_ms: now_ms.saturating_sub(r.changed_ms),
                status_age_ms: r.status.as_ref().map(|_| now_ms.saturating_sub(r.status_ms)),
                uptime_ms: r.status.as_ref().map(|s| s.uptime_ms),
                version: r.status.as_ref().map(|s| s.version.clone()),
                model: r.status.as_ref().map(|s| s.model.clone()),
                counters: r.status.as_ref().map(|s| s.counters.clone()),
                open_streams: r.status.as_ref().map(|s| s.streams.len()),
                frames_per_second: r.frames_per_second,
            })
            .collect();
        Snapshot {
            time_ms: now_ms,
            recognizers,
            streams,
            stream_count: self.streams.len(),
            selected,
            recent_finals: self.recent_finals.iter().cloned().collect(),
            received: self.received.clone(),
        }
    }
}

/// Adds a prediction to a stream's timeline: it lengthens the last span when it agrees with
/// it, else starts a new one; spans older than [`TIMELINE_MS`] fall off.
fn extend_timeline(timeline: &mut VecDeque<TimelineSpan>, p: &Prediction, now_ms: u64) {
    let action = if p.state == asom_proto::ActivityState::NoAction { u32::MAX } else { p.action };
    let confidence = if p.confidence.is_finite() { p.confidence } else { 0.0 };
    match timeline.back_mut() {
        Some(last) if !last.is_final && last.state == p.state && last.action == action && last.truth == p.true_label => {
            last.end_ms = now_ms.max(last.end_ms);
            last.confidence = last.confidence.max(confidence);
            last.is_final = p.kind.is_final();
        }
        _ => {
            if timeline.len() >= TIMELINE_SPANS {
                timeline.pop_front();
            }
            timeline.push_back(TimelineSpan {
                start_ms: now_ms,
                end_ms: now_ms,
                state: p.state,
                action,
                confidence,
                truth: p.true_label,
                is_final: p.kind.is_final(),
            });
        }
    }
    while timeline.front().is_some_and(|s| now_ms.saturating_sub(s.end_ms) > TIMELINE_MS) {
        timeline.pop_front();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prediction(stream_id: u64, sequence: u64, kind: PredictionKind, action: u32, truth: i32) -> Prediction {
        Prediction {
            stream_id,
            body_id: 0,
            frame_sequence: sequence,
            kind,
            frames_observed: sequence as u32 + 1,
            frames_simulated: 10,
            simulated_fraction: 0.5,
            action,
            action_name: format!("action{action}"),
            scores: vec![0.1, 0.9, 0.3],
            true_label: truth,
            model_id: 42,
            capture_time_ns: 0,
            received_time_ns: 0,
            published_time_ns: 0,
            state: Default::default(),
            confidence: 0.0,
            segment_id: 0,
            segment_onset_sequence: 0,
            segment_onset_time_ns: 0,
        }
    }

    fn trace(stream_id: u64, observed: Vec<u32>, simulated: Vec<u32>) -> SimulatedTrace {
        SimulatedTrace { stream_id, frame_sequence: 1, model_id: 42, map_rows: 4, map_cols: 5, observed, simulated, activity: None }
    }

    fn status(id: &str, uptime_ms: u64, accepted: u64) -> RecognizerStatus {
        RecognizerStatus {
            recognizer_id: id.into(),
            version: "0.1.0".into(),
            uptime_ms,
            model: ModelInfo {
                model_id: 42,
                architecture: "asom".into(),
                layout: "kinect-v1".into(),
                classes: vec!["wave".into(), "clap".into(), "kick".into()],
                map_rows: 4,
                map_cols: 5,
                horizon_frames: 40,
                confidence: "margin".into(),
                members: 1,
            },
            counters: Counters { frames_accepted: accepted, ..Counters::default() },
            streams: Vec::new(),
        }
    }

    #[test]
    fn the_latest_prediction_of_every_stream_is_listed_and_the_newest_is_selected() {
        let mut d = Dashboard::new(DashboardConfig::default());
        d.take_prediction(prediction(2, 0, PredictionKind::Partial, 1, -1), 10);
        d.take_prediction(prediction(1, 0, PredictionKind::Partial, 0, -1), 20);
        d.take_prediction(prediction(1, 1, PredictionKind::Partial, 2, -1), 30);
        let s = d.snapshot(None, 100, 40);
        assert_eq!(s.streams.iter().map(|r| r.stream_id).collect::<Vec<_>>(), vec![1, 2]);
        assert_eq!(s.streams[0].action, 2);
        assert_eq!(s.streams[0].score, Some(0.3));
        assert_eq!(s.streams[0].age_ms, 10);
        assert_eq!(s.selected.as_ref().unwrap().prediction.stream_id, 1);
        // Asked for, the other one.
        assert_eq!(d.snapshot(Some(2), 100, 40).selected.unwrap().prediction.stream_id, 2);
        // Asked for one that is not there: the newest.
        assert_eq!(d.snapshot(Some(99), 100, 40).selected.unwrap().prediction.stream_id, 1);
        assert_eq!(s.received.predictions, 3);
        // A short list keeps the most recently updated.
        let short = d.snapshot(None, 1, 40);
        assert_eq!((short.streams.len(), short.stream_count, short.streams[0].stream_id), (1, 2, 1));
    }

    #[test]
    fn history_is_sampled_at_display_rate_and_bounded_but_keeps_every_final() {
        let config = DashboardConfig { history_points: 5, history_spacing_ms: 100, ..DashboardConfig::default() };
        let mut d = Dashboard::new(config);
        // 30 fps for a second: one point per 100 ms, not one per frame.
        for i in 0..30u64 {
            d.take_prediction(prediction(1, i, PredictionKind::Partial, 1, -1), i * 33);
        }
        let history = d.snapshot(None, 100, 1000).selected.unwrap().history;
        assert_eq!(history.len(), 5, "bounded");
        let spacing: Vec<u64> = history.windows(2).map(|w| w[1].t_ms - w[0].t_ms).collect();
        assert!(spacing.iter().all(|&g| g >= 100), "{spacing:?}");
        // A final 1 ms after the last point is still kept.
        d.take_prediction(prediction(1, 30, PredictionKind::FinalEnd, 1, 1), 958);
        let history = d.snapshot(None, 100, 1000).selected.unwrap().history;
        assert!(history.last().unwrap().is_final);
    }

    #[test]
    fn finals_are_scored_only_when_complete_and_labelled() {
        let mut d = Dashboard::new(DashboardConfig::default());
        d.take_prediction(prediction(1, 5, PredictionKind::FinalEnd, 1, 1), 0);
        d.take_prediction(prediction(1, 9, PredictionKind::FinalEnd, 1, 2), 1);
        d.take_prediction(prediction(2, 9, PredictionKind::FinalExpired, 1, 1), 2);
        d.take_prediction(prediction(3, 9, PredictionKind::FinalEnd, 1, -1), 3);
        let s = d.snapshot(None, 100, 4);
        assert_eq!((s.received.finals, s.received.finals_labelled, s.received.finals_correct), (4, 2, 1));
        let correct: Vec<Option<bool>> = s.recent_finals.iter().map(|f| f.correct).collect();
        assert_eq!(correct, vec![None, None, Some(false), Some(true)], "newest first");
        let one = s.streams.iter().find(|r| r.stream_id == 1).unwrap();
        assert_eq!((one.finals, one.finals_labelled, one.finals_correct), (2, 2, 1));
    }

    #[test]
    fn idle_streams_are_forgotten_and_the_count_is_bounded() {
        let config = DashboardConfig { max_streams: 3, forget_after_ms: 1000, ..DashboardConfig::default() };
        let mut d = Dashboard::new(config);
        for id in 0..5u64 {
            d.take_prediction(prediction(id, 0, PredictionKind::Partial, 0, -1), id * 10);
        }
        // Streams 0 and 1 (the least recently updated) made room for 3 and 4.
        let ids: Vec<u64> = d.snapshot(None, 100, 50).streams.iter().map(|r| r.stream_id).collect();
        assert_eq!(ids, vec![2, 3, 4]);
        d.take_prediction(prediction(2, 1, PredictionKind::Partial, 0, -1), 1500);
        d.expire(1600);
        let s = d.snapshot(None, 100, 1600);
        assert_eq!(s.streams.iter().map(|r| r.stream_id).collect::<Vec<_>>(), vec![2]);
        assert_eq!(s.received.streams_forgotten, 4);
    }

    fn postures(model_id: u64) -> ModelPostures {
        ModelPostures {
            model_id,
            layout: "kinect-v1".into(),
            map_rows: 2,
            map_cols: 2,
            joints: vec!["hip centre".into(), "hand right".into()],
            bones: vec![[1, 0]],
            neck: vec![1],
            positions: [[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]].repeat(4),
        }
    }

    /// A model's postures are asked for once (again after a while if they do not come), kept
    /// for the last four models, and refused when inconsistent or too large.
    #[test]
    fn postures_are_asked_for_once_kept_bounded_and_checked() {
        let mut d = Dashboard::new(DashboardConfig::default());
        assert!(d.wants_postures(7, 0));
        assert!(!d.wants_postures(7, 1000), "asked already");
        assert!(d.wants_postures(7, POSTURES_ASK_AGAIN_MS), "they did not come: ask again");
        d.take_postures(postures(7)).unwrap();
        assert!(!d.wants_postures(7, 100_000), "held");
        let json: serde_json::Value = serde_json::from_str(&d.postures_json(7).unwrap()).unwrap();
        assert_eq!(json["model_id"], "7");
        assert_eq!(json["positions"][1], serde_json::json!([1.0, 2.0, 3.0]));
        for id in 8..12 {
            d.take_postures(postures(id)).unwrap();
        }
        assert!(d.postures_json(7).is_none() && d.postures_json(11).is_some(), "the last four models");
        for id in 0..1000 {
            d.wants_postures(1000 + id, 0);
        }
        assert!(d.postures_asked.len() <= POSTURE_ASKS);

        let mut short = postures(20);
        short.positions.pop();
        let mut huge = postures(21);
        (huge.map_rows, huge.map_cols) = (1 << 11, 1 << 10);
        huge.positions = vec![[0.0; 3]; (1 << 21) * 2];
        let mut many_joints = postures(22);
        many_joints.joints = vec!["j".into(); asom_proto::MAX_JOINTS + 1];
        for bad in [short, huge, many_joints] {
            assert_eq!(d.take_postures(bad), Err(Refusal::Postures));
        }
        assert_eq!((d.received.postures, d.received.postures_refused), (5, 3));
    }

    #[test]
    fn traces_outside_their_map_are_refused_and_bad_activity_is_dropped() {
        let mut d = Dashboard::new(DashboardConfig::default());
        d.take_prediction(prediction(1, 0, PredictionKind::Partial, 0, -1), 0);
        assert_eq!(d.take_trace(trace(1, vec![0, 20], vec![])), Err(Refusal::TraceOutsideMap));
        assert_eq!(
            d.take_trace(SimulatedTrace { map_rows: 0, ..trace(1, vec![], vec![]) }),
            Err(Refusal::TraceMapSize)
        );
        assert_eq!(
            d.take_trace(SimulatedTrace { map_rows: u32::MAX, map_cols: u32::MAX, ..trace(1, vec![], vec![]) }),
            Err(Refusal::TraceMapSize)
        );
        assert!(d.snapshot(None, 100, 1).selected.unwrap().trace.is_none());
        let mut good = trace(1, vec![0, 1, 6], vec![7, 19]);
        good.activity = Some(vec![1.0; 3]);
        d.take_trace(good).unwrap();
        let s = d.snapshot(None, 100, 1);
        let t = s.selected.unwrap().trace.unwrap();
        assert_eq!((t.observed, t.simulated), (vec![0, 1, 6], vec![7, 19]));
        assert!(t.activity.is_none(), "an activity map of the wrong size is not drawn");
        assert_eq!((s.received.traces, s.received.traces_refused), (4, 3));
        // A trace of a stream with no prediction creates nothing.
        d.take_trace(trace(9, vec![0], vec![])).unwrap();
        assert_eq!(d.stream_count(), 1);
    }

    #[test]
    fn recognizer_health_follows_tokens_and_statuses() {
        let mut d = Dashboard::new(DashboardConfig::default());
        d.recognizer_alive("r1", true, 0);
        d.take_status(status("r1", 1000, 100), 0);
        d.take_status(status("r1", 2000, 400), 1000);
        d.take_prediction(prediction(1, 0, PredictionKind::Partial, 0, -1), 1000);
        let s = d.snapshot(None, 100, 1500);
        let r = &s.recognizers[0];
        assert!(r.alive);
        assert_eq!(r.frames_per_second, Some(300.0));
        assert_eq!(r.status_age_ms, Some(500));
        assert_eq!(s.selected.unwrap().classes, vec!["wave", "clap", "kick"]);
        d.recognizer_alive("r1", false, 2000);
        let s = d.snapshot(None, 100, 2500);
        assert!(!s.recognizers[0].alive);
        assert_eq!(s.recognizers[0].for_ms, 500);
        // Restarted under the same id: the rate starts over.
        d.recognizer_alive("r1", true, 3000);
        d.take_status(status("r1", 100, 5), 3000);
        assert_eq!(d.snapshot(None, 100, 3000).recognizers[0].frames_per_second, None);
    }

    #[test]
    fn the_snapshot_is_json_the_page_can_read() {
        let mut d = Dashboard::new(DashboardConfig::default());
        let mut p = prediction(1, 0, PredictionKind::FinalEnd, 0, 0);
        p.scores = vec![f32::NAN, 1.0, f32::INFINITY];
        d.take_prediction(p, 0);
        let text = serde_json::to_string(&d.snapshot(None, 100, 0)).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        // Non-finite scores become null, which the page draws as missing.
        assert_eq!(v["selected"]["prediction"]["scores"][0], serde_json::Value::Null);
        assert_eq!(v["selected"]["prediction"]["kind"], "final_end");
        assert_eq!(v["selected"]["history"][0]["final"], true);
    }

    #[test]
    fn the_timeline_merges_agreeing_predictions_and_forgets_what_is_older_than_a_minute() {
        let mut d = Dashboard::new(DashboardConfig::default());
        let mut p = prediction(1, 0, PredictionKind::Partial, 2, -1);
        p.state = asom_proto::ActivityState::NoAction;
        for t in 0..5 {
            d.take_prediction(p.clone(), 1000 + 100 * t);
        }
        p.state = asom_proto::ActivityState::Action;
        p.true_label = 2;
        for t in 5..10 {
            d.take_prediction(p.clone(), 1000 + 100 * t);
        }
        p.kind = PredictionKind::FinalSegment;
        d.take_prediction(p.clone(), 2000);
        p.kind = PredictionKind::Partial;
        d.take_prediction(p.clone(), 2100);
        let spans = d.snapshot(Some(1), 10, 2100).selected.unwrap().timeline;
        let summary: Vec<(u64, u64, u32, bool)> = spans.iter().map(|s| (s.start_ms, s.end_ms, s.action, s.is_final)).collect();
        assert_eq!(summary, vec![(1000, 1400, u32::MAX, false), (1500, 2000, 2, true), (2100, 2100, 2, false)], "a final closes its span");
        d.take_prediction(p.clone(), 2100 + TIMELINE_MS + 1);
        let spans = d.snapshot(Some(1), 10, 2100 + TIMELINE_MS + 1).selected.unwrap().timeline;
        assert_eq!(spans.len(), 1, "older than a minute: gone");
    }
}
