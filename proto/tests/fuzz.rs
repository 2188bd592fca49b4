//! Fuzzing of everything a peer can send us, bounded so it runs in CI: frame bytes (both
//! transports carry the same 1,176-byte record; Zenoh may also bring version 1's 584 bytes) and
//! the Zenoh payloads of every message type.
//! The property: hostile bytes give an error or a value, never a panic, and the frame codec is
//! lossless.

use asom_proto::{FRAME_BYTES, FRAME_V1_BYTES, V1_MAX_JOINTS};
use asom_proto::{decode, encode, Prediction, PredictionKind, RecognizerStatus, SimulatedTrace, SkeletonFrame, WireFormat};
use proptest::prelude::*;

fn prediction() -> Prediction {
    Prediction {
        stream_id: 3,
        body_id: 1,
        frame_sequence: 9,
        kind: PredictionKind::Partial,
        frames_observed: 10,
        frames_simulated: 30,
        simulated_fraction: 0.75,
        action: 2,
        action_name: "clap".into(),
        scores: vec![0.1, 0.2, 0.7],
        true_label: -1,
        model_id: 77,
        capture_time_ns: 1,
        received_time_ns: 2,
        published_time_ns: 3,
        state: Default::default(),
        confidence: 0.0,
        segment_id: 0,
        segment_onset_sequence: 0,
        segment_onset_time_ns: 0,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn any_bytes_parse_or_fail_as_a_frame_and_round_trip_bit_exactly(bytes in prop::collection::vec(any::<u8>(), 0..1300)) {
        match SkeletonFrame::from_bytes(&bytes) {
            Ok(frame) if bytes.len() == FRAME_BYTES => {
                prop_assert_eq!(&frame.to_bytes()[..], &bytes[..]);
                let _ = frame.validate(); // any outcome, no panic
            }
            Ok(frame) => {
                // Version 1: the same header and the same values in its 33 slots.
                prop_assert_eq!(bytes.len(), FRAME_V1_BYTES);
                let v2 = frame.to_bytes();
                prop_assert_eq!(&v2[..56 + 12 * V1_MAX_JOINTS], &bytes[..56 + 12 * V1_MAX_JOINTS]);
                prop_assert_eq!(&v2[FRAME_BYTES - 4 * asom_proto::MAX_JOINTS..][..4 * V1_MAX_JOINTS], &bytes[56 + 12 * V1_MAX_JOINTS..]);
                prop_assert!(frame.joint_count as usize <= V1_MAX_JOINTS);
                let _ = frame.validate();
            }
            Err(_) => prop_assert!(bytes.len() != FRAME_BYTES),
        }
    }

    #[test]
    fn frames_of_exactly_the_right_size_validate_without_panicking(bytes in prop::collection::vec(any::<u8>(), FRAME_BYTES..=FRAME_BYTES)) {
        let frame = SkeletonFrame::from_bytes(&bytes).unwrap();
        if let Ok(layout) = frame.validate() {
            prop_assert!(frame.joints().iter().flatten().all(|v| v.is_finite()));
            prop_assert!((1..=asom_proto::MAX_JOINTS).contains(&(frame.joint_count as usize)));
            if let Some(builtin) = asom_proto::LayoutId::from_u32(layout) {
                prop_assert_eq!(frame.joint_count as usize, builtin.joint_count());
            }
        }
    }

    #[test]
    fn version_1_records_read_or_fail_by_their_joint_count(bytes in prop::collection::vec(any::<u8>(), FRAME_V1_BYTES..=FRAME_V1_BYTES)) {
        let joint_count = u32::from_le_bytes([bytes[40], bytes[41], bytes[42], bytes[43]]);
        match SkeletonFrame::from_bytes(&bytes) {
            Ok(frame) => {
                prop_assert!(joint_count as usize <= V1_MAX_JOINTS);
                prop_assert_eq!(&frame.to_bytes()[..56 + 12 * V1_MAX_JOINTS], &bytes[..56 + 12 * V1_MAX_JOINTS]);
                let _ = frame.validate();
            }
            Err(e) => prop_assert_eq!(e, asom_proto::FrameError::JointCapacity(joint_count)),
        }
    }

    #[test]
    fn random_payloads_never_panic_any_decoder(bytes in prop::collection::vec(any::<u8>(), 0..2048)) {
        for format in [WireFormat::Bincode, WireFormat::Json] {
            let _ = decode::<Prediction>(&bytes, format);
            let _ = decode::<SimulatedTrace>(&bytes, format);
            let _ = decode::<RecognizerStatus>(&bytes, format);
        }
    }

    #[test]
    fn mutated_predictions_decode_or_fail_cleanly(flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8), cut in any::<prop::sample::Index>()) {
        let mut bytes = encode(&prediction(), WireFormat::Bincode);
        for (at, value) in flips {
            let i = at.index(bytes.len());
            bytes[i] ^= value;
        }
        let _ = decode::<Prediction>(&bytes, WireFormat::Bincode);
        let len = cut.index(bytes.len());
        prop_assert!(decode::<Prediction>(&bytes[..len], WireFormat::Bincode).is_err() || len == bytes.len());
    }
}
