//! Model files: round trips, determinism, and every way a file can be wrong.

use asom_synth::{dataset, SynthConfig};
use asom_model::model_file::{FORMAT_VERSION, HEADER_LEN, MAX_PAYLOAD};
use asom_model::{ModelFileError, Pipeline};
use proptest::prelude::*;
use std::sync::OnceLock;

mod common;
use common::small_config;

fn fit(seed: u64) -> Pipeline {
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    small_config().fit(&data, seed, &mut |_| {}).expect("fits")
}

fn model_bytes() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| fit(1).to_bytes().expect("encodes"))
}

fn with_checksum(mut bytes: Vec<u8>) -> Vec<u8> {
    let crc = crc32fast::hash(&bytes[HEADER_LEN..]);
    bytes[20..24].copy_from_slice(&crc.to_le_bytes());
    bytes
}

#[test]
fn a_model_round_trips_and_predicts_the_same() {
    let model = fit(1);
    let loaded = Pipeline::from_bytes(model_bytes()).expect("loads");
    assert!(loaded == model, "the loaded model differs from the saved one");
    let data = dataset(&SynthConfig { subjects: 1, repetitions: 1, seed: 99, ..Default::default() });
    for s in &data.sequences {
        assert_eq!(loaded.recognise(&s.sequence).unwrap(), model.recognise(&s.sequence).unwrap());
    }
}

#[test]
fn a_posture_embedding_model_round_trips_and_predicts_the_same() {
    let mut config = small_config();
    config.ordered.embedding = asom_model::config::Embedding::Posture;
    config.ordered.k_max = Some(6);
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    let model = config.fit(&data, 1, &mut |_| {}).expect("fits");
    let loaded = Pipeline::from_bytes(&model.to_bytes().unwrap()).expect("loads");
    assert!(loaded == model, "the loaded model differs from the saved one");
    for s in &data.sequences {
        assert_eq!(loaded.recognise(&s.sequence).unwrap(), model.recognise(&s.sequence).unwrap());
    }
}

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    assert_eq!(fit(1).to_bytes().unwrap(), model_bytes());
    assert_ne!(fit(2).to_bytes().unwrap(), model_bytes());
}

#[test]
fn save_and_load_through_a_file() {
    let dir = std::env::temp_dir().join(format!("asom-model-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("m.asom");
    let model = fit(1);
    model.save(&path).unwrap();
    assert!(Pipeline::load(&path).unwrap() == model);
    let missing = Pipeline::load(&dir.join("missing.asom")).unwrap_err().to_string();
    assert!(missing.contains("missing.asom"), "{missing}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_foreign_file_is_named_as_such() {
    let e = Pipeline::from_bytes(b"PK\x03\x04 a zip file, not a model").unwrap_err();
    assert!(matches!(e, ModelFileError::BadMagic { .. }), "{e}");
    assert!(matches!(Pipeline::from_bytes(b"").unwrap_err(), ModelFileError::BadMagic { .. }));
}

#[test]
fn every_truncation_is_an_error() {
    let bytes = model_bytes();
    for cut in (8..bytes.len()).step_by(997).chain([8, 12, 20, 23, 24, bytes.len() - 1]) {
        let e = Pipeline::from_bytes(&bytes[..cut]).unwrap_err();
        assert!(matches!(e, ModelFileError::Truncated { .. }), "cut at {cut}: {e}");
    }
}

#[test]
fn trailing_bytes_are_an_error() {
    let mut bytes = model_bytes().to_vec();
    bytes.extend_from_slice(b"extra");
    assert!(matches!(Pipeline::from_bytes(&bytes).unwrap_err(), ModelFileError::TrailingBytes { extra: 5 }));
}

#[test]
fn a_flipped_bit_is_a_checksum_error() {
    let bytes = model_bytes();
    for at in [HEADER_LEN, HEADER_LEN + 100, bytes.len() / 2, bytes.len() - 1] {
        let mut corrupt = bytes.to_vec();
        corrupt[at] ^= 0x10;
        let e = Pipeline::from_bytes(&corrupt).unwrap_err();
        assert!(matches!(e, ModelFileError::ChecksumMismatch { .. }), "byte {at}: {e}");
    }
}

#[test]
fn newer_and_older_versions_are_refused_with_their_number() {
    let mut bytes = model_bytes().to_vec();
    bytes[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    let e = Pipeline::from_bytes(&bytes).unwrap_err();
    assert!(matches!(e, ModelFileError::NewerVersion { .. }), "{e}");
    assert!(e.to_string().contains(&(FORMAT_VERSION + 1).to_string()));
    bytes[8..12].copy_from_slice(&0u32.to_le_bytes());
    assert!(matches!(Pipeline::from_bytes(&bytes).unwrap_err(), ModelFileError::UnsupportedVersion { .. }));
}

#[test]
fn an_oversized_length_is_refused_before_allocating() {
    let mut bytes = model_bytes().to_vec();
    bytes[12..20].copy_from_slice(&(MAX_PAYLOAD + 1).to_le_bytes());
    assert!(matches!(Pipeline::from_bytes(&bytes).unwrap_err(), ModelFileError::TooLarge { .. }));
}

#[test]
fn a_valid_checksum_over_inconsistent_content_is_still_refused() {
    // Garbage with a correct checksum: must fail to decode or to validate, never panic.
    let bytes = model_bytes();
    for at in [HEADER_LEN, HEADER_LEN + 3, HEADER_LEN + 40, bytes.len() - 9] {
        let mut corrupt = bytes.to_vec();
        corrupt[at] = corrupt[at].wrapping_add(0x7f);
        let e = Pipeline::from_bytes(&with_checksum(corrupt));
        if let Err(e) = e {
            assert!(matches!(e, ModelFileError::Decode(_) | ModelFileError::Inconsistent(_)), "byte {at}: {e}");
        }
    }
    // A weight set to NaN decodes but fails validation. The payload ends with the output
    // layer's weights, the empty lists of simulated and prefix readouts (one byte each), the
    // mean training length and the training motion median (four bytes each), the absent
    // calibration, the absent departure readout and the empty list of the vote's other
    // members (one byte each): the 9th weight from the end of the output layer.
    let mut corrupt = bytes.to_vec();
    let weights_end = corrupt.len() - 13;
    corrupt[weights_end - 36..weights_end - 32].copy_from_slice(&f32::NAN.to_le_bytes());
    let result = Pipeline::from_bytes(&with_checksum(corrupt));
    assert!(result.is_err(), "a NaN weight was accepted");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    #[test]
    fn random_payloads_with_valid_headers_never_panic(payload in prop::collection::vec(any::<u8>(), 0..4096)) {
        let mut bytes = model_bytes()[..HEADER_LEN].to_vec();
        bytes[12..20].copy_from_slice(&(payload.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&payload);
        prop_assert!(Pipeline::from_bytes(&with_checksum(bytes)).is_err());
    }

    #[test]
    fn random_edits_of_a_real_model_never_panic(edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8)) {
        let mut bytes = model_bytes().to_vec();
        for (index, value) in edits {
            let at = HEADER_LEN + index.index(bytes.len() - HEADER_LEN);
            bytes[at] = value;
        }
        // Whatever it returns, it returns.
        let _ = Pipeline::from_bytes(&with_checksum(bytes));
    }
}

/// The model file with its `[segment]` text edited by `edit` (length prefix, payload length
/// and checksum made to fit).
fn with_segment_text(model: &Pipeline, edit: impl Fn(&str) -> String) -> Vec<u8> {
    let bytes = model.to_bytes().unwrap();
    let start = bytes.windows(11).position(|w| w == b"detector = ").expect("the segment settings are stored as text");
    // bincode's standard length prefix of a string of 251 to 65535 bytes: 251, then u16 LE.
    assert_eq!(bytes[start - 3], 251, "a length prefix of three bytes");
    let len = u16::from_le_bytes([bytes[start - 2], bytes[start - 1]]) as usize;
    let text = std::str::from_utf8(&bytes[start..start + len]).unwrap();
    let edited = edit(text);
    let mut out = bytes[..start - 2].to_vec();
    out.extend_from_slice(&(edited.len() as u16).to_le_bytes());
    out.extend_from_slice(edited.as_bytes());
    out.extend_from_slice(&bytes[start + len..]);
    let payload = (out.len() - HEADER_LEN) as u64;
    out[12..20].copy_from_slice(&payload.to_le_bytes());
    with_checksum(out)
}

#[test]
fn segment_settings_are_stored_as_text_so_a_file_without_a_newer_setting_takes_its_default() {
    let model = fit(1).with_segment_overrides("[segment]\nlinger = 7\nrest_onset = 0.2\n").unwrap();
    let back = Pipeline::from_bytes(&model.to_bytes().unwrap()).unwrap();
    assert_eq!(back.config().segment, model.config().segment);
    // A file written before `linger` existed.
    let older = with_segment_text(&model, |t| t.lines().filter(|l| !l.starts_with("linger")).map(|l| format!("{l}\n")).collect());
    let read = Pipeline::from_bytes(&older).unwrap();
    assert_eq!(read.config().segment.linger, asom_model::config::SegmentConfig::default().linger);
    assert_eq!(read.config().segment.rest_onset, 0.2);
    // A setting this version does not know, or a bad value, is refused by name.
    let newer = with_segment_text(&model, |t| format!("{t}future_setting = 1\n"));
    let e = Pipeline::from_bytes(&newer).unwrap_err().to_string();
    assert!(e.contains("segment settings") && e.contains("future_setting"), "{e}");
    let bad = with_segment_text(&model, |t| t.replace("rest_onset = 0.2", "rest_onset = -1.0"));
    let e = Pipeline::from_bytes(&bad).unwrap_err().to_string();
    assert!(e.contains("segment.rest_onset"), "{e}");
}

/// A calibrated model keeps its calibration through its file; one whose calibration is
/// inconsistent (more answers right than it was fitted on) is refused.
#[test]
fn a_calibration_survives_the_file_and_a_bad_one_is_refused() {
    use asom_model::calibration::{Calibration, Evidence};
    let readings: Vec<(Evidence, bool)> =
        (0..200).map(|k| (Evidence { margin: (k % 20) as f32 / 100.0, best: 0.5, observed_share: (k % 7) as f32 / 5.0 }, k % 20 > 6 || k % 3 == 0)).collect();
    let calibration = Calibration::fit(&readings).expect("fits");
    let (fitted, right) = calibration.fitted_on();
    assert_eq!((fitted, right), (200, readings.iter().filter(|r| r.1).count() as u32));
    let model = fit(1).with_calibration(calibration.clone());
    let bytes = model.to_bytes().unwrap();
    let back = Pipeline::from_bytes(&bytes).unwrap();
    assert_eq!(back.calibration(), Some(&calibration));
    assert_eq!(back, model);
    // The payload ends with the calibration's counts, right last (a one-byte varint below 251),
    // then the absent departure readout and the empty list of the vote's other members (one
    // byte each).
    let right_at = bytes.len() - 3;
    assert!(right < 251 && bytes[right_at] == right as u8 && bytes[bytes.len() - 2..] == [0, 0]);
    let mut corrupt = bytes.clone();
    corrupt[right_at] = 250;
    let e = Pipeline::from_bytes(&with_checksum(corrupt)).unwrap_err();
    assert!(matches!(e, ModelFileError::Inconsistent(ref why) if why.contains("calibration")), "{e}");
}
