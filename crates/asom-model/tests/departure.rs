//! The departure readout (`departure.frames`, issue 15): an action in progress read for at
//! most that many frames is named by the direction of its first movement, through every door
//! a model has (a prefix's prediction, its prefix twin, a vote), and the maps name the rest and
//! every final; a model file keeps the readout.

use asom_model::config::{Classifier, DepartureTiming, DepartureUnit};
use asom_model::{Pipeline, PipelineConfig};
use asom_synth::{dataset, SynthConfig};

mod common;
use common::small_config;

fn config(frames: usize, timing: DepartureTiming) -> PipelineConfig {
    let mut c = small_config();
    c.output.classifier = Classifier::Softmax;
    c.output.softmax_epochs = 50;
    c.som.prefix_readouts = vec![0.3];
    c.departure.frames = frames;
    c.departure.unit = DepartureUnit::Whole;
    c.departure.timing = timing;
    c
}

#[test]
fn the_first_frames_are_named_by_their_departure_and_the_rest_by_the_maps() {
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    let maps = config(0, DepartureTiming::PerFrame).fit(&data, 5, &mut |_| {}).expect("fits");
    for timing in [DepartureTiming::PerFrame, DepartureTiming::Pooled] {
        let model = config(8, timing).fit(&data, 5, &mut |_| {}).expect("fits");
        let departure = model.departure().expect("departure.frames = 8 fits a readout");
        assert_eq!(departure.last_frame(), 8);
        let mut named_alike = 0;
        for s in &data.sequences {
            let encoded = model.preprocessor().encode(&s.sequence).expect("encodes");
            for observed in 1..=12 {
                // Something left to simulate: an action in progress.
                let got = model.predict_from_prefix(&s.sequence, observed, 5).expect("predicts");
                let by_maps = maps.predict_from_prefix(&s.sequence, observed, 5).expect("predicts");
                assert_eq!(got.trajectory, by_maps.trajectory, "the maps read and simulate as before");
                match departure.recognise(observed, &encoded[0], &encoded[observed - 1]) {
                    Some(named) => {
                        assert!((2..=8).contains(&observed));
                        assert_eq!(got.recognition, named, "{timing:?}: {} frames of {}", observed, s.sequence.id);
                        named_alike += usize::from(named.class == by_maps.recognition.class);
                    }
                    None => {
                        assert!(observed == 1 || observed > 8);
                        assert_eq!(got.recognition, by_maps.recognition, "{observed} frames: the maps name it");
                    }
                }
            }
            let short = asom_model::Sequence { id: "short".into(), frames: s.sequence.frames[..5].to_vec() };
            assert_eq!(model.recognise(&short).unwrap(), maps.recognise(&short).unwrap(), "a final of five frames is the maps'");
            let whole = model.predict_with_simulated_fraction(&short, 0.0).unwrap().recognition;
            assert_eq!(whole, maps.recognise(&short).unwrap(), "nothing simulated: the maps'");
            let nothing_left = model.predict_from_prefix(&s.sequence, 5, 0).unwrap().recognition;
            assert_eq!(nothing_left, maps.predict_from_prefix(&s.sequence, 5, 0).unwrap().recognition, "nothing left to simulate: the maps'");
            let twin = model.predict_prefix_only(&short, 0.3).expect("predicts");
            let observed = twin.trajectory.observed;
            assert!(observed < 5);
            assert_eq!(Some(twin.recognition), departure.recognise(observed, &encoded[0], &encoded[observed - 1]), "the prefix twin");
        }
        assert!(named_alike < data.sequences.len() * 7, "{timing:?}: the departure named every early reading as the maps do");
    }
}

#[test]
fn a_vote_averages_its_members_departures_and_a_file_keeps_them() {
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    let mut c = config(6, DepartureTiming::Pooled);
    c.ensemble.members = 2;
    let vote = c.fit(&data, 3, &mut |_| {}).expect("fits");
    let bytes = vote.to_bytes().expect("encodes");
    let back = Pipeline::from_bytes(&bytes).expect("decodes");
    assert_eq!(back, vote);
    assert_eq!(back.to_bytes().expect("encodes"), bytes);
    let s = &data.sequences[0].sequence;
    let encoded = vote.preprocessor().encode(s).expect("encodes");
    let each: Vec<Vec<f32>> = std::iter::once(&vote)
        .chain(vote.voters())
        .map(|m| m.departure().unwrap().recognise(4, &encoded[0], &encoded[3]).unwrap().scores)
        .collect();
    let mean: Vec<f32> = (0..each[0].len()).map(|k| (each[0][k] + each[1][k]) / 2.0).collect();
    assert_eq!(back.predict_from_prefix(s, 4, 3).unwrap().recognition.scores, mean);
}

#[test]
fn a_departure_setting_that_names_no_frame_is_refused() {
    let refused = PipelineConfig::from_toml("[departure]\nframes = 1\n").unwrap_err().to_string();
    assert!(refused.contains("departure.frames") && refused.contains("a first frame has no departure"), "{refused}");
    assert!(PipelineConfig::from_toml("[departure]\nframes = 61\n").is_err());
    assert!(PipelineConfig::from_toml("[departure]\nframes = 2\nunit = \"hand\"\n").is_err());
    let ok = PipelineConfig::from_toml("[departure]\nframes = 60\nunit = \"joint\"\ntiming = \"per-frame\"\n").unwrap();
    assert_eq!(ok.departure.frames, 60);
}
