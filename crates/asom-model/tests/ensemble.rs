//! A vote of seeds (`ensemble.members`): the models trained on the seeds after the given one
//! are the models those seeds train alone, every answer is the mean of their scores, and a
//! model file keeps them all.

use asom_model::{Pipeline, PipelineConfig};
use asom_synth::{dataset, SynthConfig};

mod common;
use common::small_vote_config;

fn config(members: usize) -> PipelineConfig {
    small_vote_config(members)
}

#[test]
fn a_vote_answers_with_the_mean_of_the_scores_its_seeds_give_alone() {
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    let seed = 11;
    let vote = config(3).fit(&data, seed, &mut |_| {}).expect("fits");
    let alone: Vec<Pipeline> = (0..3).map(|k| config(1).fit(&data, seed + k, &mut |_| {}).expect("fits")).collect();
    assert_eq!(vote.voters(), &alone[1..], "the members after the first are the later seeds' models");
    let mut differs = false;
    for s in &data.sequences {
        for fraction in [0.0, 0.3, 0.5] {
            let got = vote.predict_with_simulated_fraction(&s.sequence, fraction).unwrap();
            let each: Vec<Vec<f32>> = alone.iter().map(|m| m.predict_with_simulated_fraction(&s.sequence, fraction).unwrap().recognition.scores).collect();
            let mean: Vec<f32> = (0..each[0].len()).map(|c| (each[0][c] + each[1][c] + each[2][c]) / 3.0).collect();
            assert_eq!(got.recognition.scores, mean, "{} at {fraction}", s.sequence.id);
            assert_eq!(got.recognition.class, asom_model::map::argmax(&mean));
            let own = alone[0].predict_with_simulated_fraction(&s.sequence, fraction).unwrap();
            assert_eq!(got.trajectory, own.trajectory, "the trajectory shown is the first member's");
            differs |= got.recognition.scores != own.recognition.scores;
        }
        let prefix = vote.predict_prefix_only(&s.sequence, 0.3).unwrap().recognition.scores;
        let each: Vec<Vec<f32>> = alone.iter().map(|m| m.predict_prefix_only(&s.sequence, 0.3).unwrap().recognition.scores).collect();
        assert_eq!(prefix, (0..each[0].len()).map(|c| (each[0][c] + each[1][c] + each[2][c]) / 3.0).collect::<Vec<_>>(), "the prefix twin votes too");
    }
    assert!(differs, "the vote never answered otherwise than its first member");
}

#[test]
fn members_trained_side_by_side_are_the_members_trained_one_after_the_other() {
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    // Three members on two threads: two side by side, then the third alone on both.
    let one = config(3).fit_on_threads(&data, 5, 1, &mut |_| {}).expect("fits");
    let mut heard = std::collections::BTreeMap::new();
    let two = config(3)
        .fit_on_threads(&data, 5, 2, &mut |p| {
            assert_eq!(p.members, 3);
            *heard.entry((p.member, p.phase == asom_model::pipeline::Phase::FirstLayer)).or_insert(0) += 1;
        })
        .expect("fits");
    assert_eq!(two.to_bytes().unwrap(), one.to_bytes().unwrap(), "the same model, bit for bit");
    let first_layer = |k: usize| heard.get(&(k, true)).copied().unwrap_or(0);
    assert!((0..3).all(|k| first_layer(k) == config(1).asom.epochs), "every member's first-layer epochs heard once: {heard:?}");
    assert!((0..3).all(|k| heard.contains_key(&(k, false))), "every member's readout epochs heard: {heard:?}");
}

#[test]
fn a_model_file_keeps_every_member_and_a_vote_outside_its_bounds_is_refused() {
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    let vote = config(2).fit(&data, 3, &mut |_| {}).expect("fits");
    let bytes = vote.to_bytes().unwrap();
    let back = Pipeline::from_bytes(&bytes).expect("reads");
    assert_eq!(back, vote);
    assert_eq!(back.to_bytes().unwrap(), bytes);
    for members in [0, asom_model::config::MAX_ENSEMBLE_MEMBERS + 1] {
        let e = config(members).fit(&data, 3, &mut |_| {}).unwrap_err().to_string();
        assert!(e.contains("ensemble.members"), "{e}");
    }
}
