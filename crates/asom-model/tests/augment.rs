//! More training performers (`[augment]`, issue 17): copies of the training sequences with
//! another amplitude and heading train every layer, the same copies for the same seed; without
//! copies a model is the paper's (the fingerprints hold that); bad settings are named.

use asom_model::{Pipeline, PipelineConfig};
use asom_synth::{dataset, SynthConfig};

mod common;
use common::small_config;

fn with_copies(copies: usize) -> PipelineConfig {
    let mut c = small_config();
    c.augment.copies = copies;
    c.augment.amplitude = 0.2;
    c.augment.turn_degrees = 15.0;
    c
}

#[test]
fn copies_train_another_model_the_same_for_the_same_seed() {
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    let bytes = |config: &PipelineConfig, seed| config.fit(&data, seed, &mut |_| {}).expect("fits").to_bytes().expect("encodes");
    let augmented = bytes(&with_copies(2), 4);
    assert_eq!(augmented, bytes(&with_copies(2), 4), "the same seed makes the same copies and the same model");
    let plain = with_copies(0).fit(&data, 4, &mut |_| {}).expect("fits");
    let model = Pipeline::from_bytes(&augmented).expect("a model with copies reads back");
    assert_eq!(model.config().augment.copies, 2);
    assert_ne!(model.neuron_postures().positions, plain.neuron_postures().positions, "the copies train the first layer");
}

#[test]
fn a_copy_that_changes_nothing_trains_as_the_sequence_recorded_twice() {
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    let mut twice = data.clone();
    twice.sequences.extend(data.sequences.clone());
    let mut copying = small_config();
    copying.augment.copies = 1;
    let copied = copying.fit(&data, 6, &mut |_| {}).expect("fits");
    let recorded_twice = small_config().fit(&twice, 6, &mut |_| {}).expect("fits");
    assert_eq!(copied.neuron_postures().positions, recorded_twice.neuron_postures().positions, "the same first layer");
    for s in &data.sequences {
        let (a, b) = (copied.recognise(&s.sequence).expect("recognises"), recorded_twice.recognise(&s.sequence).expect("recognises"));
        assert_eq!(a, b, "{}", s.sequence.id);
    }
}

#[test]
fn bad_augment_settings_are_refused_by_name() {
    for (edit, field) in [
        (Box::new(|c: &mut PipelineConfig| c.augment.copies = 21) as Box<dyn Fn(&mut PipelineConfig)>, "augment.copies"),
        (Box::new(|c: &mut PipelineConfig| c.augment.amplitude = 1.0), "augment.amplitude"),
        (Box::new(|c: &mut PipelineConfig| c.augment.amplitude = f32::NAN), "augment.amplitude"),
        (Box::new(|c: &mut PipelineConfig| c.augment.turn_degrees = -1.0), "augment.turn_degrees"),
        (Box::new(|c: &mut PipelineConfig| c.augment.turn_degrees = 181.0), "augment.turn_degrees"),
    ] {
        let mut c = with_copies(1);
        edit(&mut c);
        let e = c.validate().expect_err("refused").to_string();
        assert!(e.contains(field), "{e}");
    }
    let parsed = PipelineConfig::from_toml("[augment]\ncopies = 3\namplitude = 0.25\nturn_degrees = 10.0\n").expect("parses");
    assert_eq!((parsed.augment.copies, parsed.augment.amplitude, parsed.augment.turn_degrees), (3, 0.25, 10.0));
    assert!(PipelineConfig::from_toml("[augment]\ncopy = 3\n").is_err(), "unknown fields are refused");
}
