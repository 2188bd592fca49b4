//! What the recognizer publishes. Field order is the bincode byte order: append new fields
//! only at the end of a new `.vN` schema, never reorder.

use serde::{Deserialize, Serialize};

/// Why a prediction was made.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PredictionKind {
    /// From the prefix seen so far, the rest simulated.
    Partial,
    /// The sequence ended (its END flag): the final recognition.
    FinalEnd,
    /// The stream went idle and was expired, or restarted (a START on an open sequence):
    /// the final recognition from what was seen.
    FinalExpired,
    /// The capture source announced it stopped.
    FinalSourceStopped,
    /// The sequence reached the recognizer's length cap without an END (continuous capture):
    /// it is recognised, and the stream goes on as a new sequence.
    FinalLengthCap,
    /// v2: an action found in a continuous stream (no START / END) ended: its final
    /// recognition; the stream goes on.
    FinalSegment,
}

/// v2: what a stream is doing at a prediction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ActivityState {
    /// An action of the model's classes (`action` names it).
    #[default]
    Action,
    /// Inside an action, but no class leads by the model's `segment.unknown_below`: an
    /// action the model does not know, or one too early to tell (`action` is the best guess).
    Unknown,
    /// No action (between the actions of a continuous stream): `action` is `u32::MAX`,
    /// `action_name` empty, `scores` empty.
    NoAction,
}

impl PredictionKind {
    pub fn is_final(self) -> bool {
        self != PredictionKind::Partial
    }
}

/// The intended action of one stream, predicted from the frames observed so far with the rest
/// of the action internally simulated by the A-SOM.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    pub stream_id: u64,
    pub body_id: u32,
    /// The sequence number of the last frame this prediction used.
    pub frame_sequence: u64,
    pub kind: PredictionKind,
    /// Frames of the current sequence observed (accepted) so far.
    pub frames_observed: u32,
    /// Steps simulated past the last observed frame: how far ahead the map looked.
    pub frames_simulated: u32,
    /// frames_simulated / (frames_observed + frames_simulated).
    pub simulated_fraction: f32,
    /// Index of the predicted action in the model's class list.
    pub action: u32,
    pub action_name: String,
    /// Output-layer activity per class (eq. 9), in class order.
    pub scores: Vec<f32>,
    /// The frame's ground truth when the source knew it, else -1.
    pub true_label: i32,
    /// Identifies the model file (its CRC-32 and size, see `asom info`). In JSON a decimal
    /// string: the value passes 2^53, where JavaScript's numbers round.
    #[serde(with = "crate::wide_id")]
    pub model_id: u64,
    /// Timestamps (ns since the Unix epoch): the frame's capture, its arrival at the
    /// recognizer, and this message's publication.
    pub capture_time_ns: u64,
    pub received_time_ns: u64,
    pub published_time_ns: u64,
    /// v2: an action, an unknown action, or none.
    pub state: ActivityState,
    /// v2: how far the best class's score leads the second best (0 for no action).
    pub confidence: f32,
    /// v2: the action segment (continuous streams) or sequence (START ... END) this belongs
    /// to, numbered from 1 per stream; 0: none (no action).
    pub segment_id: u64,
    /// v2: the sequence number and capture time of the segment's first frame (0 for none).
    pub segment_onset_sequence: u64,
    pub segment_onset_time_ns: u64,
}

/// The winner trajectory behind a prediction: where on the A-SOM the observed frames went,
/// and where the internal simulation took it next.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimulatedTrace {
    pub stream_id: u64,
    pub frame_sequence: u64,
    #[serde(with = "crate::wide_id")]
    pub model_id: u64,
    pub map_rows: u32,
    pub map_cols: u32,
    /// Winner neuron (row-major index) of every observed frame, in order.
    pub observed: Vec<u32>,
    /// Winner neuron of every simulated step after the last observed frame.
    pub simulated: Vec<u32>,
    /// The total activity map (rows x cols, row-major) at the last simulated step, when the
    /// recognizer was asked to include it.
    pub activity: Option<Vec<f32>>,
}

/// The posture each first-layer neuron of a model pictures (`asom.ModelPostures.v1`): with it
/// a consumer draws what a trace's winners imagine, as a moving stick figure. Fetched once per
/// model ([`crate::Keys::model_postures`]); a trace's `model_id` says which.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelPostures {
    #[serde(with = "crate::wide_id")]
    pub model_id: u64,
    /// The layout the model reads (its joint names below).
    pub layout: String,
    pub map_rows: u32,
    pub map_cols: u32,
    /// The joints drawn, in the layout's order: those the model attends to, and the body
    /// centre when it is one joint (always at the origin).
    pub joints: Vec<String>,
    /// Bones as (child, parent) indices into `joints`.
    pub bones: Vec<[u32; 2]>,
    /// The joints (indices into `joints`) whose mean is the neck: to draw a posture upright,
    /// turn it about the y axis until that point is straight above the origin (the body
    /// frame's "up" is unsteady for trackers whose body centre lies between the hips).
    pub neck: Vec<u32>,
    /// `map_rows * map_cols * joints.len()` points, neuron-major (the row-major neuron index a
    /// trace's winner is), then `joints`' order: x, y, z in the body frame (origin the body
    /// centre, x forward, y towards the left hip, z up), in the model's preprocessing units
    /// (the body centre to the neck is `scale_units`, 1000 by default).
    pub positions: Vec<[f32; 3]>,
}

impl ModelPostures {
    /// Whether the parts agree (sizes, bone indices, finite points): what a consumer checks
    /// before it draws from a payload it did not make.
    pub fn check(&self) -> Result<(), String> {
        let neurons = self.map_rows as usize * self.map_cols as usize;
        let expected = neurons.checked_mul(self.joints.len()).ok_or("map size overflows")?;
        if self.positions.len() != expected {
            return Err(format!("{} points for a {}x{} map of {} joints ({expected} expected)", self.positions.len(), self.map_rows, self.map_cols, self.joints.len()));
        }
        if let Some(b) = self.bones.iter().find(|b| b.iter().any(|&j| j as usize >= self.joints.len())) {
            return Err(format!("bone {b:?} names a joint beyond the {} drawn", self.joints.len()));
        }
        if let Some(j) = self.neck.iter().find(|&&j| j as usize >= self.joints.len()) {
            return Err(format!("neck joint {j} is beyond the {} drawn", self.joints.len()));
        }
        if self.positions.iter().flatten().any(|v| !v.is_finite()) {
            return Err("a point is not finite".into());
        }
        Ok(())
    }
}

/// The model a recognizer holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    #[serde(with = "crate::wide_id")]
    pub model_id: u64,
    pub architecture: String,
    pub layout: String,
    pub classes: Vec<String>,
    pub map_rows: u32,
    pub map_cols: u32,
    /// Frames the recognizer assumes an action lasts: predictions simulate up to this length.
    pub horizon_frames: u32,
    /// What a prediction's `confidence` is: `"probability"` (the model is calibrated: the
    /// probability that the named action is right) or `"margin"` (best minus second-best
    /// score). Statuses from before it was added read as `"margin"`.
    #[serde(default = "margin_confidence")]
    pub confidence: String,
    /// Models that vote on every answer (`[ensemble] members`): each reads every frame, so
    /// a recognizer's cost per frame grows with it. Statuses from before it was added read
    /// as 1.
    #[serde(default = "one_member")]
    pub members: u32,
}

fn margin_confidence() -> String {
    "margin".into()
}

fn one_member() -> u32 {
    1
}

/// What the recognizer has counted since it started.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    pub frames_received: u64,
    pub frames_accepted: u64,
    /// Rejected frames by reason code (`FrameError::code`, plus `layout_mismatch`,
    /// `out_of_order`, `duplicate`, `degenerate`, `stream_owned_by_other_source`).
    pub frames_rejected: std::collections::BTreeMap<String, u64>,
    /// Zenoh payloads that did not decode (frames arriving over Zenoh).
    pub payloads_rejected: u64,
    /// Frames that never arrived: gaps in a stream's sequence numbers (lost upstream, or
    /// dropped oldest-first by a full shared-memory queue when the recognizer was behind).
    pub frames_missing: u64,
    pub predictions_published: u64,
    pub finals_published: u64,
    /// Traces put on Zenoh: only while some subscriber's key meets the trace keys (absent
    /// from older recognizers: 0).
    #[serde(default)]
    pub traces_published: u64,
    pub streams_started: u64,
    pub streams_expired: u64,
    /// Nanoseconds the workers spent inside the engine (frames in, predictions out), and
    /// publishing its outputs on Zenoh: where a frame's time goes (absent from older
    /// recognizers: 0).
    #[serde(default)]
    pub engine_ns: u64,
    #[serde(default)]
    pub publish_ns: u64,
    /// Partial predictions not made because their frame waited longer than the recognizer's
    /// `--shed-partials-after-ms` (absent from older recognizers: 0).
    #[serde(default)]
    pub partials_shed: u64,
    /// Models this recognizer took without stopping (`asom swap-model`, SIGHUP), and swaps it
    /// refused because the new model did not load or could not serve (absent from older
    /// recognizers: 0).
    #[serde(default)]
    pub models_swapped: u64,
    #[serde(default)]
    pub model_swaps_refused: u64,
    /// Frames dropped before the engine: their worker's queue was full (the recognizer was
    /// behind), or their stream held three quarters of it while the worker had other streams
    /// (a flooding stream; docs/performance.md, "Limits that hold"). Their gaps count in
    /// `frames_missing` too once the stream goes on (absent from older recognizers: 0).
    #[serde(default)]
    pub frames_shed: u64,
    /// Status queries dropped unanswered: more than the recognizer answers a second (500;
    /// docs/deploy.md, "Limits that hold"). Queries dropped while waiting in its ring (the
    /// oldest of more than 64) are not seen and not counted (absent from older recognizers: 0).
    #[serde(default)]
    pub status_queries_dropped: u64,
    /// END frames on streams read as continuous: a marked sequence whose START was lost on
    /// the way (or a source that marks only ends). The END closes the stream, its open
    /// action's final going out as `final_end` (absent from older recognizers: 0).
    #[serde(default)]
    pub unmatched_ends: u64,
}

impl Counters {
    /// Adds another shard's counts to these.
    pub fn add(&mut self, other: &Counters) {
        self.frames_received += other.frames_received;
        self.frames_accepted += other.frames_accepted;
        for (reason, n) in &other.frames_rejected {
            *self.frames_rejected.entry(reason.clone()).or_default() += n;
        }
        self.payloads_rejected += other.payloads_rejected;
        self.frames_missing += other.frames_missing;
        self.predictions_published += other.predictions_published;
        self.finals_published += other.finals_published;
        self.traces_published += other.traces_published;
        self.streams_started += other.streams_started;
        self.streams_expired += other.streams_expired;
        self.engine_ns += other.engine_ns;
        self.publish_ns += other.publish_ns;
        self.partials_shed += other.partials_shed;
        self.models_swapped += other.models_swapped;
        self.model_swaps_refused += other.model_swaps_refused;
        self.frames_shed += other.frames_shed;
        self.status_queries_dropped += other.status_queries_dropped;
        self.unmatched_ends += other.unmatched_ends;
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StreamStatus {
    pub stream_id: u64,
    pub body_id: u32,
    /// Random per capture run: a decimal string in JSON, as `model_id`.
    #[serde(with = "crate::wide_id")]
    pub source_id: u64,
    pub frames_observed: u32,
    pub last_sequence: u64,
    /// Frames of this stream that never arrived (sequence-number gaps): where overload or a
    /// lossy link hit.
    pub frames_missing: u64,
    pub last_action: Option<String>,
    pub idle_ms: u64,
}

/// The reply of a recognizer's swap-model queryable (JSON) when the new model serves: new
/// sequences are read by it from now on, open ones finish on the model they began on. A
/// refused swap is an error reply whose payload is the reason, as UTF-8 text.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelSwap {
    pub recognizer_id: String,
    #[serde(with = "crate::wide_id")]
    pub previous_model_id: u64,
    /// The model now served.
    pub model: ModelInfo,
}

/// The reply of a recognizer's status queryable (JSON).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecognizerStatus {
    pub recognizer_id: String,
    pub version: String,
    pub uptime_ms: u64,
    pub model: ModelInfo,
    pub counters: Counters,
    pub streams: Vec<StreamStatus>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::{decode, encode, DecodeError, WireFormat};

    fn prediction() -> Prediction {
        Prediction {
            stream_id: 1,
            body_id: 2,
            frame_sequence: 3,
            kind: PredictionKind::FinalEnd,
            frames_observed: 4,
            frames_simulated: 5,
            simulated_fraction: 0.5,
            action: 6,
            action_name: "wave".into(),
            scores: vec![0.25, -1.0],
            true_label: -1,
            model_id: 7,
            capture_time_ns: 8,
            received_time_ns: 9,
            published_time_ns: 10,
            state: Default::default(),
            confidence: 0.0,
            segment_id: 0,
            segment_onset_sequence: 0,
            segment_onset_time_ns: 0,
        }
    }

    #[test]
    fn prediction_bytes_are_the_documented_layout() {
        let bytes = encode(&prediction(), WireFormat::Bincode);
        let mut expected = Vec::new();
        expected.extend(1u64.to_le_bytes());
        expected.extend(2u32.to_le_bytes());
        expected.extend(3u64.to_le_bytes());
        expected.extend(1u32.to_le_bytes()); // kind: FinalEnd is variant 1
        expected.extend(4u32.to_le_bytes());
        expected.extend(5u32.to_le_bytes());
        expected.extend(0.5f32.to_le_bytes());
        expected.extend(6u32.to_le_bytes());
        expected.extend(4u64.to_le_bytes());
        expected.extend(b"wave");
        expected.extend(2u64.to_le_bytes());
        expected.extend(0.25f32.to_le_bytes());
        expected.extend((-1.0f32).to_le_bytes());
        expected.extend((-1i32).to_le_bytes());
        for v in [7u64, 8, 9, 10] {
            expected.extend(v.to_le_bytes());
        }
        // v2: state (Action is variant 0), confidence, segment id, onset sequence and time.
        expected.extend(0u32.to_le_bytes());
        expected.extend(0.0f32.to_le_bytes());
        for v in [0u64, 0, 0] {
            expected.extend(v.to_le_bytes());
        }
        assert_eq!(bytes, expected);
        assert_eq!(decode::<Prediction>(&bytes, WireFormat::Bincode).unwrap(), prediction());
    }

    fn postures() -> ModelPostures {
        ModelPostures {
            model_id: 0x0102030405060708,
            layout: "kinect-v1".into(),
            map_rows: 1,
            map_cols: 2,
            joints: vec!["hip".into(), "knee".into()],
            bones: vec![[1, 0]],
            neck: vec![1],
            positions: vec![[0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [0.0, 0.0, 0.0], [4.0, 5.0, 6.0]],
        }
    }

    /// Fixed-size arrays have no length: a bone is two u32s, a point three f32s.
    #[test]
    fn postures_bytes_are_the_documented_layout_and_are_checked() {
        let bytes = encode(&postures(), WireFormat::Bincode);
        let mut expected = Vec::new();
        expected.extend(0x0102030405060708u64.to_le_bytes());
        expected.extend(9u64.to_le_bytes());
        expected.extend(b"kinect-v1");
        expected.extend(1u32.to_le_bytes());
        expected.extend(2u32.to_le_bytes());
        expected.extend(2u64.to_le_bytes());
        for name in ["hip", "knee"] {
            expected.extend((name.len() as u64).to_le_bytes());
            expected.extend(name.as_bytes());
        }
        expected.extend(1u64.to_le_bytes());
        expected.extend(1u32.to_le_bytes());
        expected.extend(0u32.to_le_bytes());
        expected.extend(1u64.to_le_bytes()); // neck: one joint, the knee here
        expected.extend(1u32.to_le_bytes());
        expected.extend(4u64.to_le_bytes());
        for v in [0.0f32, 0.0, 0.0, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 4.0, 5.0, 6.0] {
            expected.extend(v.to_le_bytes());
        }
        assert_eq!(bytes, expected);
        let back = decode::<ModelPostures>(&bytes, WireFormat::Bincode).unwrap();
        assert_eq!(back, postures());
        assert!(back.check().is_ok());
        let json = String::from_utf8(encode(&postures(), WireFormat::Json)).unwrap();
        assert!(json.contains("\"model_id\":\"72623859790382856\"") && json.contains("\"bones\":[[1,0]]"), "{json}");

        let mut short = postures();
        short.positions.pop();
        assert!(short.check().unwrap_err().contains("3 points"));
        let mut bad_bone = postures();
        bad_bone.bones.push([2, 0]);
        assert!(bad_bone.check().unwrap_err().contains("bone [2, 0]"));
        let mut bad_neck = postures();
        bad_neck.neck = vec![5];
        assert!(bad_neck.check().unwrap_err().contains("neck joint 5"));
        let mut huge = postures();
        huge.map_rows = u32::MAX;
        huge.map_cols = u32::MAX;
        assert!(huge.check().is_err());
    }

    #[test]
    fn trace_bytes_are_the_documented_layout() {
        let trace = SimulatedTrace {
            stream_id: 1,
            frame_sequence: 2,
            model_id: 3,
            map_rows: 30,
            map_cols: 30,
            observed: vec![10, 11],
            simulated: vec![12],
            activity: Some(vec![1.0]),
        };
        let bytes = encode(&trace, WireFormat::Bincode);
        let mut expected = Vec::new();
        for v in [1u64, 2, 3] {
            expected.extend(v.to_le_bytes());
        }
        expected.extend(30u32.to_le_bytes());
        expected.extend(30u32.to_le_bytes());
        expected.extend(2u64.to_le_bytes());
        expected.extend(10u32.to_le_bytes());
        expected.extend(11u32.to_le_bytes());
        expected.extend(1u64.to_le_bytes());
        expected.extend(12u32.to_le_bytes());
        expected.push(1);
        expected.extend(1u64.to_le_bytes());
        expected.extend(1.0f32.to_le_bytes());
        assert_eq!(bytes, expected);
        let none = SimulatedTrace { activity: None, ..trace };
        let b = encode(&none, WireFormat::Bincode);
        assert_eq!(*b.last().unwrap(), 0);
        assert_eq!(decode::<SimulatedTrace>(&b, WireFormat::Bincode).unwrap(), none);
    }

    #[test]
    fn json_round_trips_with_readable_names() {
        let text = String::from_utf8(encode(&prediction(), WireFormat::Json)).unwrap();
        assert!(text.contains("\"kind\":\"final_end\""), "{text}");
        assert!(text.contains("\"action_name\":\"wave\""));
        assert_eq!(decode::<Prediction>(text.as_bytes(), WireFormat::Json).unwrap(), prediction());
    }

    #[test]
    fn hostile_bytes_are_errors_not_panics_or_huge_allocations() {
        let good = encode(&prediction(), WireFormat::Bincode);
        // Every truncation fails.
        for len in 0..good.len() {
            assert!(decode::<Prediction>(&good[..len], WireFormat::Bincode).is_err(), "length {len}");
        }
        // Trailing bytes fail.
        let mut long = good.clone();
        long.push(0);
        assert!(matches!(decode::<Prediction>(&long, WireFormat::Bincode), Err(DecodeError::Trailing(1))));
        // A string length claiming 2^60 bytes is refused without allocating it.
        let mut huge = good[..40].to_vec();
        huge.extend((1u64 << 60).to_le_bytes());
        assert!(decode::<Prediction>(&huge, WireFormat::Bincode).is_err());
        // An unknown enum variant fails.
        let mut bad_kind = good.clone();
        bad_kind[20..24].copy_from_slice(&9u32.to_le_bytes());
        assert!(decode::<Prediction>(&bad_kind, WireFormat::Bincode).is_err());
        assert!(decode::<Prediction>(b"{not json", WireFormat::Json).is_err());
        let big = vec![0u8; crate::codec::MAX_PAYLOAD_BYTES + 1];
        assert!(matches!(decode::<Prediction>(&big, WireFormat::Bincode), Err(DecodeError::TooLarge(_))));
    }

    #[test]
    fn the_worked_example_in_the_wire_docs_is_what_bincode_writes() {
        let p = Prediction {
            stream_id: 3,
            body_id: 1,
            frame_sequence: 42,
            kind: PredictionKind::FinalSegment,
            frames_observed: 20,
            frames_simulated: 0,
            simulated_fraction: 0.0,
            action: 2,
            action_name: "clap".into(),
            scores: vec![0.75, 0.25],
            true_label: -1,
            model_id: 7,
            capture_time_ns: 1000,
            received_time_ns: 2000,
            published_time_ns: 3000,
            state: ActivityState::Action,
            confidence: 0.5,
            segment_id: 2,
            segment_onset_sequence: 30,
            segment_onset_time_ns: 900,
        };
        let bytes = crate::encode(&p, crate::WireFormat::Bincode);
        let hex: Vec<String> = bytes.chunks(16).map(|line| line.iter().map(|b| format!("{b:02x}")).collect::<Vec<_>>().join(" ")).collect();
        let docs = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/wire-format.md")).unwrap();
        assert!(docs.contains(&hex.join("\n")), "docs/wire-format.md's worked example should read:\n{}", hex.join("\n"));
        assert_eq!(crate::decode::<Prediction>(&bytes, crate::WireFormat::Bincode).unwrap(), p);
    }
}
