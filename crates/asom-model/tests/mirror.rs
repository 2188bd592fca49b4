//! `preprocess.mirror` on synthetic actions: a model that saw right-handed performers
//! recognises the same actions done with the other hand.

mod common;

use asom_synth::{dataset, SynthConfig};
use asom_model::config::{Attention, Embedding, Mirror};
use asom_model::{Dataset, LabelledSequence, Pipeline, PipelineConfig, Sequence};

fn config(mirror: Mirror) -> PipelineConfig {
    let mut c = common::small_config();
    c.asom.rows = 12;
    c.asom.cols = 12;
    c.asom.epochs = 4;
    c.som.epochs = 40;
    c.som.sigma = 1e6;
    c.ordered.embedding = Embedding::Posture;
    c.ordered.k_max = Some(10);
    c.preprocess.attention = Attention::All;
    c.preprocess.mirror = mirror;
    c
}

/// Subjects 1-4 train, 5-6 test; the test set also mirrored.
fn data() -> (Dataset, Vec<LabelledSequence>, Vec<LabelledSequence>) {
    let all = dataset(&SynthConfig { subjects: 6, repetitions: 2, ..Default::default() });
    let (train, test): (Vec<usize>, Vec<usize>) = (0..all.sequences.len()).partition(|&i| all.sequences[i].subject <= 4);
    let test = all.subset(&test).sequences;
    let mirrored = test
        .iter()
        .map(|s| LabelledSequence {
            sequence: Sequence {
                id: format!("{} mirrored", s.sequence.id),
                frames: s.sequence.frames.iter().map(|f| all.layout.mirror_image(f).expect("kinect v1 mirrors")).collect(),
            },
            ..s.clone()
        })
        .collect();
    (all.subset(&train), test, mirrored)
}

fn accuracy(model: &Pipeline, sequences: &[LabelledSequence], fraction: f32) -> f64 {
    model.evaluate(sequences, fraction).unwrap().accuracy
}

/// How many test sequences get the same class as their mirror image.
fn agreement(model: &Pipeline, test: &[LabelledSequence], mirrored: &[LabelledSequence]) -> usize {
    test.iter().zip(mirrored).filter(|(a, b)| model.recognise(&a.sequence).unwrap().class == model.recognise(&b.sequence).unwrap().class).count()
}

#[test]
fn a_canonical_model_reads_a_mirrored_performance_as_the_original_and_a_plain_one_does_not() {
    let (train, test, mirrored) = data();
    let plain = config(Mirror::Off).fit(&train, 1, &mut |_| {}).unwrap();
    let canonical = config(Mirror::Canonical).fit(&train, 1, &mut |_| {}).unwrap();
    // Measured: the plain model changes 6 of 32 decisions when the performers use the other
    // side, so the invariance below is not a property of the data.
    assert!(agreement(&plain, &test, &mirrored) < test.len());
    assert_eq!(agreement(&canonical, &test, &mirrored), test.len());
    for fraction in [0.0, 0.4] {
        assert_eq!(accuracy(&canonical, &test, fraction), accuracy(&canonical, &mirrored, fraction), "{fraction}");
    }
    // The decision survives the model file.
    let loaded = Pipeline::from_bytes(&canonical.to_bytes().unwrap()).unwrap();
    for s in &mirrored {
        assert_eq!(loaded.recognise(&s.sequence).unwrap(), canonical.recognise(&s.sequence).unwrap());
    }
}

#[test]
fn an_augmented_model_learns_both_sides() {
    let (train, test, mirrored) = data();
    let plain = config(Mirror::Off).fit(&train, 1, &mut |_| {}).unwrap();
    let augmented = config(Mirror::Augment).fit(&train, 1, &mut |_| {}).unwrap();
    // Measured: 31 of 32 against the plain model's 26; mirrored accuracy 78 % against 59 %.
    assert!(agreement(&augmented, &test, &mirrored) > agreement(&plain, &test, &mirrored));
    assert!(accuracy(&augmented, &mirrored, 0.0) > accuracy(&plain, &mirrored, 0.0));
    // Recognition itself does not mirror: the training set did.
    assert_eq!(augmented.mean_training_frames(), plain.mean_training_frames());
}
