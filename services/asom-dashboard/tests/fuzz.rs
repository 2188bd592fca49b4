//! The dashboard's state under arbitrary (decoded) input from peers: any prediction, trace,
//! token or status in any order never panics, keeps its bounds, and always gives a snapshot
//! the page can parse.

use asom_dashboard::{Dashboard, DashboardConfig};
use asom_proto::{Counters, ModelInfo, Prediction, PredictionKind, RecognizerStatus, SimulatedTrace};
use proptest::prelude::*;

#[derive(Debug, Clone)]
enum Input {
    Prediction(Prediction),
    Trace(SimulatedTrace),
    Token(String, bool),
    Status(Box<RecognizerStatus>),
    Expire,
}

fn kind() -> impl Strategy<Value = PredictionKind> {
    prop_oneof![
        Just(PredictionKind::Partial),
        Just(PredictionKind::FinalEnd),
        Just(PredictionKind::FinalExpired),
        Just(PredictionKind::FinalSourceStopped),
        Just(PredictionKind::FinalLengthCap),
    ]
}

fn prediction() -> impl Strategy<Value = Prediction> {
    (0u64..12, any::<u32>(), kind(), any::<u32>(), prop::collection::vec(any::<f32>(), 0..12), any::<i32>(), any::<u64>(), any::<f32>())
        .prop_map(|(stream_id, frames, kind, action, scores, true_label, model_id, fraction)| Prediction {
            stream_id: if stream_id == 11 { u64::MAX } else { stream_id },
            body_id: 0,
            frame_sequence: frames as u64,
            kind,
            frames_observed: frames,
            frames_simulated: frames.wrapping_mul(3),
            simulated_fraction: fraction,
            action,
            action_name: "x\u{202e}<script>".repeat((action % 3) as usize),
            scores,
            true_label,
            model_id,
            capture_time_ns: 0,
            received_time_ns: 0,
            published_time_ns: 0,
            state: Default::default(),
            confidence: 0.0,
            segment_id: 0,
            segment_onset_sequence: 0,
            segment_onset_time_ns: 0,
        })
}

fn trace() -> impl Strategy<Value = SimulatedTrace> {
    (0u64..12, 0u32..40, 0u32..40, prop::collection::vec(0u32..1700, 0..60), prop::collection::vec(any::<u32>(), 0..20), prop::option::of(prop::collection::vec(any::<f32>(), 0..1700)))
        .prop_map(|(stream_id, map_rows, map_cols, observed, simulated, activity)| SimulatedTrace {
            stream_id,
            frame_sequence: 0,
            model_id: 0,
            map_rows,
            map_cols,
            observed,
            simulated,
            activity,
        })
}

fn status() -> impl Strategy<Value = RecognizerStatus> {
    ("[a-c]", any::<u64>(), any::<u64>(), prop::collection::vec("[a-z]{0,6}", 0..5)).prop_map(|(id, uptime_ms, accepted, classes)| RecognizerStatus {
        recognizer_id: id,
        version: String::new(),
        uptime_ms,
        model: ModelInfo { model_id: uptime_ms % 3, architecture: "asom".into(), layout: String::new(), classes, map_rows: 3, map_cols: 3, horizon_frames: 0, confidence: "margin".into(), members: 1 },
        counters: Counters { frames_accepted: accepted, ..Counters::default() },
        streams: Vec::new(),
    })
}

fn input() -> impl Strategy<Value = Input> {
    prop_oneof![
        4 => prediction().prop_map(Input::Prediction),
        3 => trace().prop_map(Input::Trace),
        1 => ("[a-c]", any::<bool>()).prop_map(|(id, up)| Input::Token(id, up)),
        1 => status().prop_map(|s| Input::Status(Box::new(s))),
        1 => Just(Input::Expire),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    #[test]
    fn any_input_in_any_order_keeps_the_bounds(inputs in prop::collection::vec(input(), 0..80), selected in prop::option::of(0u64..12)) {
        let config = DashboardConfig { max_streams: 5, history_points: 7, forget_after_ms: 50, recent_finals: 4, max_map_neurons: 1000, ..DashboardConfig::default() };
        let mut d = Dashboard::new(config);
        let mut now = 0u64;
        for input in inputs {
            now += 7;
            match input {
                Input::Prediction(p) => d.take_prediction(p, now),
                Input::Trace(t) => {
                    let neurons = t.map_rows as usize * t.map_cols as usize;
                    let inside = neurons > 0 && neurons <= 1000 && t.observed.iter().chain(&t.simulated).all(|&w| (w as usize) < neurons);
                    prop_assert_eq!(d.take_trace(t).is_ok(), inside);
                }
                Input::Token(id, up) => d.recognizer_alive(&id, up, now),
                Input::Status(s) => d.take_status(*s, now),
                Input::Expire => d.expire(now),
            }
            prop_assert!(d.stream_count() <= 5);
        }
        let snapshot = d.snapshot(selected, 3, now);
        prop_assert!(snapshot.streams.len() <= 3);
        prop_assert!(snapshot.recent_finals.len() <= 4);
        if let Some(detail) = &snapshot.selected {
            prop_assert!(detail.history.len() <= 7);
            if let Some(t) = &detail.trace {
                let neurons = (t.map_rows * t.map_cols) as usize;
                prop_assert!(t.observed.iter().chain(&t.simulated).all(|&w| (w as usize) < neurons));
                prop_assert!(t.activity.as_ref().is_none_or(|a| a.len() == neurons));
            }
            // Stream ids travel as exact decimal text as well.
            prop_assert_eq!(detail.stream_key.clone(), detail.prediction.stream_id.to_string());
        }
        let text = serde_json::to_string(&snapshot).expect("a snapshot always encodes");
        let _: serde_json::Value = serde_json::from_str(&text).expect("and parses back");
    }
}
