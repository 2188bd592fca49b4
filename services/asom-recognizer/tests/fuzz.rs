//! The engine under arbitrary frame streams (bounded, in CI): random stream ids, sources,
//! sequence numbers, flags, layouts, joint counts and coordinates, NaN and infinity included.
//! Whatever arrives, the engine does not panic, every frame is either accepted or counted
//! under a reason, and the stream table stays within its bound.

use std::sync::OnceLock;
use std::time::{Duration, Instant};

use asom_data::synth::{self, SynthConfig};
use asom_model::{Pipeline, PipelineConfig};
use asom_proto::{SkeletonFrame, MAX_JOINTS};
use asom_recognizer::{Engine, EngineConfig};
use proptest::prelude::*;

fn model() -> &'static Pipeline {
    static MODEL: OnceLock<Pipeline> = OnceLock::new();
    MODEL.get_or_init(|| {
        let config = PipelineConfig::from_toml(
            "[preprocess]\nattention = \"all\"\n[asom]\nrows = 8\ncols = 8\nepochs = 2\n[som]\nrows = 8\ncols = 8\nepochs = 10\n",
        )
        .unwrap();
        let data = synth::dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
        config.fit(&data, 1, &mut |_| {}).unwrap()
    })
}

fn coordinate() -> impl Strategy<Value = f32> {
    prop_oneof![
        8 => -3.0f32..3.0,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(0.0f32),
        1 => any::<f32>(),
    ]
}

prop_compose! {
    fn frame()(
        stream in 0u64..4,
        source in 0u64..2,
        sequence in 0u64..12,
        flags in prop_oneof![6 => Just(0u32), 1 => Just(1u32), 1 => Just(2u32), 1 => Just(3u32), 1 => 0u32..16],
        layout in prop_oneof![8 => Just(1u32), 1 => 0u32..8],
        joint_count in prop_oneof![8 => Just(20u32), 1 => 0u32..40],
        positions in prop::collection::vec(prop::array::uniform3(coordinate()), MAX_JOINTS),
        confidence in prop_oneof![8 => Just(1.0f32), 1 => -1.0f32..2.0],
        reserved in prop_oneof![9 => Just(0u32), 1 => any::<u32>()],
    ) -> SkeletonFrame {
        let mut f = SkeletonFrame::new(stream, sequence, asom_proto::LayoutId::KinectV1);
        f.source_id = source;
        f.flags = flags;
        f.layout_id = layout;
        f.joint_count = joint_count;
        f.positions.copy_from_slice(&positions);
        f.confidence[3] = confidence;
        f.reserved = reserved;
        f
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn arbitrary_frame_streams_are_accepted_or_counted_never_a_panic(frames in prop::collection::vec(frame(), 1..120)) {
        let config = EngineConfig { max_streams: 3, max_sequence_frames: 25, horizon_frames: Some(20), ..Default::default() };
        let mut engine = Engine::new(model(), 1, config).unwrap();
        let start = Instant::now();
        let mut out = Vec::new();
        for (i, f) in frames.iter().enumerate() {
            let _ = engine.on_frame(f, 0, start + Duration::from_millis(i as u64), &mut out);
            prop_assert!(engine.live_streams() <= 3);
        }
        let c = engine.counters().clone();
        prop_assert_eq!(c.frames_received, frames.len() as u64);
        prop_assert_eq!(c.frames_accepted + c.frames_rejected.values().sum::<u64>(), c.frames_received);
        for o in &out {
            prop_assert!(o.prediction.scores.iter().all(|s| s.is_finite()));
            if o.prediction.state == asom_proto::ActivityState::NoAction {
                // Between the actions of a continuous stream: no class, no scores, no trace.
                prop_assert_eq!(o.prediction.action, u32::MAX);
                prop_assert!(o.prediction.scores.is_empty() && o.trace.is_none());
            } else {
                prop_assert!((o.prediction.action as usize) < model().class_names().len());
                prop_assert!(o.trace.is_some());
            }
        }
        engine.expire_idle(start + Duration::from_secs(3600), |_| false, &mut out);
        prop_assert_eq!(engine.live_streams(), 0);
    }
}
