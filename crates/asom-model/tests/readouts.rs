//! `som.simulated_readouts`: extra readouts for partly simulated trajectories, and which one
//! reads a trajectory.

use asom_synth::{dataset, SynthConfig};
use asom_model::{Pipeline, PipelineConfig};

mod common;

fn config(readouts: &[f32]) -> PipelineConfig {
    let mut c = common::small_config();
    c.som.simulated_readouts = readouts.to_vec();
    c
}

fn fit(readouts: &[f32]) -> (Pipeline, asom_model::Dataset) {
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    (config(readouts).fit(&data, 1, &mut |_| {}).expect("fits"), data)
}

#[test]
fn observed_trajectories_are_read_by_the_papers_layers_and_imagined_ones_by_a_simulated_readout() {
    let (plain, data) = fit(&[]);
    let (with, _) = fit(&[0.25, 0.5]);
    assert_eq!(with.readout_shares(), vec![0.0, 0.25, 0.5]);
    assert_eq!(plain.readout_shares(), vec![0.0]);
    let mut differed = [false; 2];
    for s in &data.sequences {
        // Same seed, same A-SOM, same first readout: identical scores with nothing simulated,
        // and while the simulated share stays below 0.25.
        for fraction in [0.0, 0.1, 0.2] {
            let a = plain.predict_with_simulated_fraction(&s.sequence, fraction).unwrap();
            let b = with.predict_with_simulated_fraction(&s.sequence, fraction).unwrap();
            assert_eq!(a.trajectory, b.trajectory);
            assert_eq!(a.recognition, b.recognition, "{} at {fraction}", s.sequence.id);
        }
        // A quarter or half simulated: the same trajectory, read by another readout.
        for (k, fraction) in [0.3f32, 0.5].into_iter().enumerate() {
            let a = plain.predict_with_simulated_fraction(&s.sequence, fraction).unwrap();
            let b = with.predict_with_simulated_fraction(&s.sequence, fraction).unwrap();
            assert_eq!(a.trajectory, b.trajectory);
            differed[k] |= a.recognition.scores != b.recognition.scores;
        }
    }
    assert_eq!(differed, [true, true], "the simulated readouts were never used");
}

#[test]
fn the_readout_is_chosen_by_the_share_of_the_trajectory_that_was_simulated() {
    let (with, data) = fit(&[0.5]);
    let asom = with.asom().unwrap();
    let frames = with.preprocessor().encode(&data.sequences[0].sequence).unwrap();
    let trajectory = asom.run(&frames[..10], 10, false);
    // The same winners read as observed or as half imagined give different scores.
    let as_observed = with.classify_trajectory(&trajectory.winners, trajectory.winners.len());
    let as_imagined = with.classify_trajectory(&trajectory.winners, trajectory.observed);
    assert_ne!(as_observed.scores, as_imagined.scores);
    // Below the readout's share the paper's layers read it; from exactly 0.5 on, the readout.
    let below = with.classify_trajectory(&trajectory.winners[..19], 10);
    assert_eq!(below, with.classify_trajectory(&trajectory.winners[..19], 19));
    let at = with.classify_trajectory(&trajectory.winners[..20], 10);
    assert_eq!(at, as_imagined);
    let beyond = with.classify_trajectory(&trajectory.winners[..20], 2);
    assert_ne!(beyond, with.classify_trajectory(&trajectory.winners[..20], 20));
}

#[test]
fn a_model_with_readouts_round_trips_and_the_som_baseline_has_none() {
    let (with, data) = fit(&[0.5]);
    let loaded = Pipeline::from_bytes(&with.to_bytes().unwrap()).expect("loads");
    assert!(loaded == with, "the loaded model differs from the saved one");
    for s in &data.sequences {
        let a = loaded.predict_with_simulated_fraction(&s.sequence, 0.5).unwrap();
        assert_eq!(a, with.predict_with_simulated_fraction(&s.sequence, 0.5).unwrap());
    }
    let mut som = config(&[0.5]);
    som.architecture = asom_model::config::Architecture::Som;
    let baseline = som.fit(&data, 1, &mut |_| {}).expect("fits");
    assert_eq!(baseline.readout_shares(), vec![0.0]);
    let loaded = Pipeline::from_bytes(&baseline.to_bytes().unwrap()).expect("loads");
    assert!(loaded == baseline);
}
