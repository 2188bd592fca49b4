//! Layer 3 with a Fourier temporal pyramid of the observed frames (`ordered.summary =
//! "path-and-spectrum"`, `ordered.spectrum_steps = "frames"`, issue 17): the frames are what
//! it reads, a live reader keeps them and answers as the offline reading of the same frames
//! does (both sides of a canonical-mirror model included, and the spectrum of the winners'
//! postures alike), and a vote hands them to every member.

use asom_model::config::{Attention, Embedding, Mirror, SpectrumSteps, Summary};
use asom_model::{Pipeline, PipelineConfig};
use asom_synth::{dataset, SynthConfig};

mod common;
use common::small_vote_config;

fn config(members: usize, mirror: Mirror) -> PipelineConfig {
    let mut c = small_vote_config(members);
    c.preprocess.attention = Attention::All;
    c.preprocess.mirror = mirror;
    c.ordered.embedding = Embedding::Posture;
    c.ordered.k_max = Some(6);
    c.ordered.summary = Summary::PathAndSpectrum;
    c.ordered.spectrum_coefficients = 3;
    c
}

#[test]
fn the_observed_frames_are_what_layer_three_reads() {
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    let model = config(1, Mirror::Off).fit(&data, 5, &mut |_| {}).expect("fits");
    let mut differs = false;
    for s in &data.sequences {
        let frames = model.preprocessor().encode(&s.sequence).expect("encodes");
        let got = model.predict_with_simulated_fraction(&s.sequence, 0.0).expect("predicts");
        let winners = &got.trajectory.winners;
        assert_eq!(got.recognition, model.classify_trajectory(winners, winners.len(), &frames), "{}", s.sequence.id);
        // Without the frames the spectrum takes every step at its winner's posture.
        differs |= got.recognition.scores != model.classify_trajectory(winners, winners.len(), &[]).scores;
    }
    assert!(differs, "the frames never changed an answer");
}

#[test]
fn a_live_reader_answers_as_the_offline_reading_of_the_same_frames() {
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    for (mirror, steps) in [(Mirror::Off, SpectrumSteps::Frames), (Mirror::Canonical, SpectrumSteps::Frames), (Mirror::Canonical, SpectrumSteps::Placed)] {
        let mut config = config(2, mirror);
        config.ordered.spectrum_steps = steps;
        let vote = config.fit(&data, 3, &mut |_| {}).expect("fits");
        for s in data.sequences.iter().step_by(3) {
            let frames = s.sequence.frames.len();
            for fraction in [0.0, 0.3, 0.5] {
                let offline = vote.predict_with_simulated_fraction(&s.sequence, fraction).expect("predicts");
                let mut reader = vote.reader();
                for frame in &s.sequence.frames[..offline.trajectory.observed] {
                    reader.push(frame).expect("a synthetic frame is valid");
                }
                let live = reader.predict(frames).expect("a frame was read");
                assert_eq!(live.recognition, offline.recognition, "{mirror:?}, {steps:?}, {} at {fraction}", s.sequence.id);
                assert_eq!(live.trajectory, offline.trajectory);
            }
        }
    }
}

#[test]
fn every_member_of_a_vote_reads_the_frames() {
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    let vote = config(3, Mirror::Canonical).fit(&data, 8, &mut |_| {}).expect("fits");
    let alone: Vec<Pipeline> = (0..3).map(|k| config(1, Mirror::Canonical).fit(&data, 8 + k, &mut |_| {}).expect("fits")).collect();
    for s in data.sequences.iter().step_by(2) {
        for fraction in [0.0, 0.5] {
            let got = vote.predict_with_simulated_fraction(&s.sequence, fraction).expect("predicts").recognition.scores;
            let each: Vec<Vec<f32>> =
                alone.iter().map(|m| m.predict_with_simulated_fraction(&s.sequence, fraction).expect("predicts").recognition.scores).collect();
            let mean: Vec<f32> = (0..got.len()).map(|c| (each[0][c] + each[1][c] + each[2][c]) / 3.0).collect();
            assert_eq!(got, mean, "{} at {fraction}", s.sequence.id);
        }
        let prefix = vote.predict_prefix_only(&s.sequence, 0.3).expect("predicts").recognition.scores;
        let each: Vec<Vec<f32>> = alone.iter().map(|m| m.predict_prefix_only(&s.sequence, 0.3).expect("predicts").recognition.scores).collect();
        let mean: Vec<f32> = (0..prefix.len()).map(|c| (each[0][c] + each[1][c] + each[2][c]) / 3.0).collect();
        assert_eq!(prefix, mean, "{}: the prefix twin", s.sequence.id);
    }
    let loaded = Pipeline::from_bytes(&vote.to_bytes().expect("encodes")).expect("loads");
    assert!(loaded == vote, "the loaded model differs from the saved one");
}
