//! Training is deterministic to the bit, and speed work must keep it so (issue 21): these
//! models, trained on synthetic actions, hash to the values the code gave before any of the
//! training loops were made faster. A change that alters a model on purpose updates them and
//! says why in its commit. The hashes hold on this project's machines (x86-64 with AVX2 and
//! glibc's `expf`); another libm may round an exponential differently and fail them all.

use asom_model::config::{Architecture, Attention, Bones, Classifier, Embedding, ExternalActivity, Summary};
use asom_model::pipeline::Phase;
use asom_model::PipelineConfig;
use asom_synth::{dataset, SynthConfig};

mod common;
use common::small_config;

/// The configs fingerprinted: both architectures, both external activities, both
/// embeddings, the path alone and with the spectrum, every kind of readout, Table 1's four attention joints and all
/// joints, both bone modes.
fn configs() -> Vec<(&'static str, PipelineConfig)> {
    let mut asom = small_config();
    asom.asom.rows = 12;
    asom.asom.cols = 12;
    asom.som.simulated_readouts = vec![0.3];
    asom.som.prefix_readouts = vec![0.2];
    asom.som.simulated_training = vec![0.5];
    let mut som = small_config();
    som.architecture = Architecture::Som;
    som.som.rows = 9;
    som.som.cols = 7;
    let mut euclidean = small_config();
    euclidean.asom.external = ExternalActivity::Euclidean;
    let mut posture = small_config();
    posture.preprocess.attention = Attention::All;
    posture.ordered.embedding = Embedding::Posture;
    posture.ordered.k_max = Some(6);
    posture.som.sigma = 1e6;
    let mut softmax = posture.clone();
    softmax.output.classifier = Classifier::Softmax;
    softmax.output.softmax_epochs = 50;
    softmax.som.prefix_readouts = vec![0.2];
    let mut bones = softmax.clone();
    bones.preprocess.bones = Bones::Canonical;
    let mut spectrum = softmax.clone();
    spectrum.ordered.summary = Summary::PathAndSpectrum;
    spectrum.som.simulated_readouts = vec![0.3];
    vec![("asom", asom), ("som", som), ("euclidean", euclidean), ("posture", posture), ("softmax", softmax), ("bones", bones), ("spectrum", spectrum)]
}

#[test]
fn trained_models_are_the_bits_they_always_were() {
    let data = dataset(&SynthConfig { subjects: 3, repetitions: 1, ..Default::default() });
    // Model format 9 stores the confidence calibration (none here), `segment.unknown_confidence`
    // and `segment.onset_hypotheses`;
    // the weights are the same (a demo model's segmented and continuous decisions, frame by
    // frame, identical to format 8's; format 8 had stored more of the joint layout, issue 16).
    // Session 16 added `segment.rest_joints = 0` to the stored segment settings (older files
    // read it as 0; the same decisions: run 15's continuous figures reproduced to the digit).
    // Format 10 (session 17) tags each readout's layers as the SOM layer and output layer or
    // the softmax readout (`output.classifier`, new) and stores the `output.softmax_*`
    // settings: every byte after the config moved, the weights did not (the demo model's
    // evaluations from the binaries before and after, decision for decision, identical).
    // Format 11 (session 18) stores `preprocess.bones` and, with `bones = "canonical"`, the
    // training frames' mean bone lengths: three bytes more in a file whose bones are as
    // captured, the weights the same (the demo model's and a reproduce.toml model's
    // evaluations, segmented and continuous frame by frame, identical between the binaries).
    // Session 23 added `segment.still_frames = 0` to the stored segment settings: 17 bytes of
    // the config text and the lengths and checksum that cover it, nothing else (a Florence
    // model of each binary compared byte by byte; older files read it as 0).
    // Format 12 (session 24) stores `ensemble.members` (1) at the end of the config and the
    // vote's other members (none) at the end of the pipeline: a Florence model of each binary
    // compared byte by byte is the old payload with one byte (1) inserted after the config and
    // one (0) appended, nothing else.
    // Format 13 (session 26) stores `departure.frames` (0), `.unit` and `.timing` (0, 0) at the
    // end of the config and the departure readout (none) before the vote's members: a demo
    // model of each binary compared byte by byte is the old payload with three zero bytes
    // inserted after the config and one appended, nothing else.
    // Format 14 (session 27) stores `augment.copies` (0), `.amplitude` and `.turn_degrees` (0.0,
    // 0.0) at the end of the config: a demo model of each binary compared byte by byte is the
    // old payload with nine zero bytes inserted after the departure settings, nothing else.
    // Format 15 (session 29) stores `ordered.summary` (0, the path),
    // `ordered.spectrum_coefficients` (4) and `ordered.spectrum_steps` (1, frames) after
    // `ordered.embedding`: a demo model of each binary compared byte by byte is the old payload
    // with the three bytes 00 04 01 inserted there, and `output.softmax_clip` (0.0: four zero
    // bytes) after `output.softmax_l2`, nothing else. "spectrum" (the path and a Fourier
    // pyramid of the frames) is new in that session.
    let expected: [(&str, u32); 7] = [
        ("asom", 654090317),
        ("som", 2828397435),
        ("euclidean", 747163401),
        ("posture", 1534260874),
        ("softmax", 3062471814),
        ("bones", 3346511866),
        ("spectrum", 2003161408),
    ];
    let got: Vec<(&str, u32)> = configs()
        .into_iter()
        .map(|(name, config)| (name, crc32fast::hash(&config.fit(&data, 3, &mut |_| {}).expect("fits").to_bytes().expect("encodes"))))
        .collect();
    assert_eq!(got, expected, "a model's bytes changed");
}

#[test]
fn readouts_trained_side_by_side_are_the_same_model() {
    let data = dataset(&SynthConfig { subjects: 3, repetitions: 1, ..Default::default() });
    let (_, config) = configs().into_iter().next().expect("the A-SOM config, with three readouts");
    let alone = config.fit(&data, 3, &mut |_| {}).expect("fits").to_bytes().expect("encodes");
    let mut epochs_heard = Vec::new();
    let together = config.fit_on_threads(&data, 3, 3, &mut |p| epochs_heard.push((p.epoch, p.epochs))).expect("fits");
    assert_eq!(together.to_bytes().expect("encodes"), alone);
    let phase_two: Vec<(usize, usize)> = epochs_heard.into_iter().filter(|&(_, total)| total == 3 * config.som.epochs).collect();
    assert_eq!(phase_two, (1..=3 * config.som.epochs).map(|e| (e, 3 * config.som.epochs)).collect::<Vec<_>>(), "every epoch of every readout, counted once, in order");
}

#[test]
fn a_lone_readout_split_between_two_threads_is_the_same_model() {
    // Two repetitions: an epoch long enough for phase I's chooser to time it (below).
    let data = dataset(&SynthConfig { subjects: 3, repetitions: 2, ..Default::default() });
    for (name, mut config) in configs().into_iter().filter(|(name, _)| ["som", "euclidean", "posture"].contains(name)) {
        // 600 phase II steps: training chooses between one thread and the split every 256
        // (timing one chunk each way first), so the split runs at least one chunk.
        config.som.epochs = 25;
        // Phase I (the first-layer SOM, or an A-SOM on short postures) chooses the same way
        // every 2,048 steps, timing an epoch's last chunk only if it has 1,024 steps or more,
        // so with three epochs or more of that many frames the split of the first layer's
        // rows runs at least one chunk too.
        let frames: usize = data.sequences.iter().map(|s| s.sequence.frames.len()).sum();
        assert!(frames >= 1024, "{name}: {frames} frames an epoch");
        config.asom.epochs = config.asom.epochs.max(3 * 2048 / frames + 1);
        assert!(config.som.simulated_readouts.is_empty() && config.som.prefix_readouts.is_empty(), "{name}: one readout");
        let alone = config.fit(&data, 3, &mut |_| {}).expect("fits").to_bytes().expect("encodes");
        let mut epochs_heard = Vec::new();
        let split = config
            .fit_on_threads(&data, 3, 2, &mut |p| if p.phase == Phase::SomAndOutput { epochs_heard.push(p.epoch) })
            .expect("fits");
        assert_eq!(split.to_bytes().expect("encodes"), alone, "{name}");
        assert_eq!(epochs_heard, (1..=config.som.epochs).collect::<Vec<_>>(), "{name}: every phase II epoch heard once, in order");
    }
}

#[test]
fn every_shipped_pipeline_config_parses_and_validates() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).expect("configs/ exists") {
        let path = entry.expect("a directory entry").path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_owned();
        // segment-*.toml hold `[segment]` overrides for a trained model, not whole configs.
        if !name.ends_with(".toml") || name.starts_with("segment-") {
            continue;
        }
        let text = std::fs::read_to_string(&path).expect("readable");
        PipelineConfig::from_toml(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        checked += 1;
    }
    assert!(checked >= 6, "found only {checked} pipeline configs in {}", dir.display());
}
