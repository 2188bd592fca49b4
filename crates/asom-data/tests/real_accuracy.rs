//! A reduced real-data run: the A-SOM pipeline, trained briefly, recognises the held-out
//! subjects of every dataset far above chance. The thresholds sit well below the figures
//! measured with exactly this config (see each test); the full runs are `asom reproduce`'s,
//! in docs/results.md. Without `ASOM_DATA_DIR` the tests say they were skipped and pass.

mod common;

use asom_data::msr::{self, Coordinates, Subset};
use asom_data::{florence, protocol};
use asom_model::{Dataset, PipelineConfig};

/// Table 1 with all joints, few epochs.
fn reduced() -> PipelineConfig {
    PipelineConfig::from_toml("[preprocess]\nattention = \"all\"\n[asom]\nepochs = 5\n[som]\nepochs = 60\n").unwrap()
}

/// `reduced()` with `asom reproduce`'s layer 3: activations at their neurons' postures.
fn reduced_posture() -> PipelineConfig {
    let mut config = reduced();
    config.ordered.embedding = asom_model::config::Embedding::Posture;
    config.ordered.k_max = Some(10);
    config.som.sigma = 1e6;
    config
}

/// (accuracy on held-out subjects with each share of the end simulated, chance level = the
/// largest class share of the test set), from one fitted model.
fn held_out_accuracy(config: &PipelineConfig, data: &Dataset, split: &protocol::Split, shares: &[f32]) -> (Vec<f64>, f64) {
    let (train, test) = (data.subset(&split.train), data.subset(&split.test));
    let model = config.fit(&train, 1, &mut |_| {}).unwrap();
    let accuracies = shares.iter().map(|&share| model.evaluate(&test.sequences, share).unwrap().accuracy).collect();
    let largest = (0..data.class_names.len()).map(|c| test.sequences.iter().filter(|s| s.label == c).count()).max().unwrap();
    (accuracies, largest as f64 / test.sequences.len() as f64)
}

#[test]
fn msr1_cross_subject_far_above_chance() {
    let root = require_data!();
    let (data, _) = msr::load(&root.join("msr-action3d"), Subset::Msr1, Coordinates::Real3d).unwrap();
    let (accuracy, chance) = held_out_accuracy(&reduced(), &data, &protocol::odd_even_subjects(&data), &[0.0]);
    let accuracy = accuracy[0];
    eprintln!("msr1 cross-subject: {accuracy:.3} (chance {chance:.3})");
    assert!(accuracy >= THRESHOLD_MSR1, "{accuracy}");
}

#[test]
fn msr1_paper_split_with_the_posture_embedding() {
    let root = require_data!();
    let (data, _) = msr::load(&root.join("msr-action3d"), Subset::Msr1, Coordinates::Real3d).unwrap();
    let split = protocol::stratified_holdout(&data, 0.25, 11);
    let (accuracies, chance) = held_out_accuracy(&reduced_posture(), &data, &split, &[0.0, 0.3]);
    let (accuracy, simulated) = (accuracies[0], accuracies[1]);
    eprintln!("msr1 paper split 11, posture: {accuracy:.3} (chance {chance:.3})");
    assert!(accuracy >= THRESHOLD_MSR1_POSTURE, "{accuracy}");
    eprintln!("msr1 paper split 11, posture, 30 % simulated: {simulated:.3}");
    assert!(simulated >= THRESHOLD_MSR1_POSTURE_SIMULATED, "{simulated}");
}

#[test]
fn msr2_cross_subject_far_above_chance() {
    let root = require_data!();
    let (data, _) = msr::load(&root.join("msr-action3d"), Subset::Msr2, Coordinates::Real3d).unwrap();
    let (accuracy, chance) = held_out_accuracy(&reduced(), &data, &protocol::odd_even_subjects(&data), &[0.0]);
    let accuracy = accuracy[0];
    eprintln!("msr2 cross-subject: {accuracy:.3} (chance {chance:.3})");
    assert!(accuracy >= THRESHOLD_MSR2, "{accuracy}");
}

#[test]
fn florence_held_out_actors_far_above_chance_also_when_simulating() {
    let root = require_data!();
    let (data, _) = florence::load(&root.join("florence3d")).unwrap();
    let split = protocol::subjects_up_to(&data, 7);
    let (accuracies, chance) = held_out_accuracy(&reduced(), &data, &split, &[0.0, 0.3]);
    let (accuracy, simulated) = (accuracies[0], accuracies[1]);
    eprintln!("florence actors 8-10: {accuracy:.3} (chance {chance:.3})");
    assert!(accuracy >= THRESHOLD_FLORENCE, "{accuracy}");
    eprintln!("florence actors 8-10, 30 % simulated: {simulated:.3}");
    assert!(simulated >= THRESHOLD_FLORENCE_SIMULATED, "{simulated}");
}

#[test]
fn florence_read_with_the_canonical_mirror_treats_both_hands_alike() {
    let root = require_data!();
    let (data, _) = florence::load(&root.join("florence3d")).unwrap();
    let split = protocol::subjects_up_to(&data, 7);
    let mut config = reduced_posture();
    config.preprocess.mirror = asom_model::config::Mirror::Canonical;
    let model = config.fit(&data.subset(&split.train), 1, &mut |_| {}).unwrap();
    let test = data.subset(&split.test).sequences;
    let accuracy = model.evaluate(&test, 0.0).unwrap().accuracy;
    eprintln!("florence actors 8-10, posture, canonical mirror: {accuracy:.3}");
    assert!(accuracy >= THRESHOLD_FLORENCE_CANONICAL, "{accuracy}");
    // The same performances done with the other hand are recognised as the originals.
    let mirrored: Vec<asom_model::Sequence> = test
        .iter()
        .map(|s| asom_model::Sequence { id: s.sequence.id.clone(), frames: s.sequence.frames.iter().map(|f| data.layout.mirror_image(f).unwrap()).collect() })
        .collect();
    let agree = test.iter().zip(&mirrored).filter(|(a, b)| model.recognise(&a.sequence).unwrap().class == model.recognise(b).unwrap().class).count();
    eprintln!("florence actors 8-10, canonical mirror: {agree} of {} decisions unchanged by mirroring", test.len());
    assert!(agree as f64 >= 0.95 * test.len() as f64, "{agree} of {}", test.len());
}

// Measured with `reduced()` and seed 1 (2026-12-13): MSR(1) 0.500 (chance 0.103), MSR(2)
// 0.240 (0.055), Florence actors 8-10 0.552 (0.194) and 0.328 with 30 % simulated. The
// thresholds are about three times chance and leave room below the measured figures.
const THRESHOLD_MSR1: f64 = 0.35;
const THRESHOLD_MSR2: f64 = 0.15;
const THRESHOLD_FLORENCE: f64 = 0.40;
const THRESHOLD_FLORENCE_SIMULATED: f64 = 0.25;
// `reduced_posture()`, MSR(1) paper split 11, seed 1 (2026-12-14): 0.868 and 0.882 with 30 %
// simulated (chance 0.105; the full grid config scores 0.697 on this split). The thresholds
// leave room below that and still sit at the grid config's level.
const THRESHOLD_MSR1_POSTURE: f64 = 0.70;
const THRESHOLD_MSR1_POSTURE_SIMULATED: f64 = 0.65;
// `reduced_posture()` with `mirror = "canonical"`, Florence actors 8-10, seed 1 (2026-12-14):
// 0.672 (chance 0.194), and all 67 decisions unchanged when the test actors are mirrored; the
// same config without the mirror scores 0.657 and changes 20 of 67 decisions, so the 95 %
// agreement asserted above fails for a model that does not mirror.
const THRESHOLD_FLORENCE_CANONICAL: f64 = 0.50;
