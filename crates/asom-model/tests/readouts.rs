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
    let as_observed = with.classify_trajectory(&trajectory.winners, trajectory.winners.len(), &[]);
    let as_imagined = with.classify_trajectory(&trajectory.winners, trajectory.observed, &[]);
    assert_ne!(as_observed.scores, as_imagined.scores);
    // Below the readout's share the paper's layers read it; from exactly 0.5 on, the readout.
    let below = with.classify_trajectory(&trajectory.winners[..19], 10, &[]);
    assert_eq!(below, with.classify_trajectory(&trajectory.winners[..19], 19, &[]));
    let at = with.classify_trajectory(&trajectory.winners[..20], 10, &[]);
    assert_eq!(at, as_imagined);
    let beyond = with.classify_trajectory(&trajectory.winners[..20], 2, &[]);
    assert_ne!(beyond, with.classify_trajectory(&trajectory.winners[..20], 20, &[]));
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

fn fit_prefix(prefix: &[f32], architecture: asom_model::config::Architecture) -> (Pipeline, asom_model::Dataset) {
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    let mut c = common::small_config();
    c.architecture = architecture;
    c.som.prefix_readouts = prefix.to_vec();
    (c.fit(&data, 1, &mut |_| {}).expect("fits"), data)
}

#[test]
fn the_simulation_read_with_its_prefix_twin_decides_by_the_mean_of_their_scores() {
    use asom_model::config::Architecture;
    let (model, data) = fit_prefix(&[0.3, 0.6], Architecture::Asom);
    let mut differed = false;
    for s in &data.sequences {
        for fraction in [0.0f32, 0.3, 0.5] {
            let simulated = model.predict_with_simulated_fraction(&s.sequence, fraction).unwrap();
            let twin = model.predict_prefix_only(&s.sequence, fraction).unwrap();
            let together = model.predict_simulated_with_prefix(&s.sequence, fraction).unwrap();
            let mean: Vec<f32> = simulated.recognition.scores.iter().zip(&twin.recognition.scores).map(|(a, b)| (a + b) / 2.0).collect();
            assert_eq!(together.recognition.scores, mean, "{} at {fraction}", s.sequence.id);
            assert_eq!(together.recognition.class, asom_model::map::argmax(&mean));
            assert_eq!(together.recognition, asom_model::Recognition::mean_of(&simulated.recognition, &twin.recognition));
            // The trajectory and the map's activity stay the simulation's.
            assert_eq!((&together.trajectory, &together.activity), (&simulated.trajectory, &simulated.activity));
            if fraction == 0.0 {
                assert_eq!(together.recognition, simulated.recognition, "nothing cut off: both read the whole sequence");
            } else {
                differed |= together.recognition.scores != simulated.recognition.scores;
            }
        }
    }
    assert!(differed, "the prefix twin never moved a score");
    // The three readings of one pass are those of the three calls alone, also with nothing
    // cut off, where the pass reads each sequence once.
    for fraction in [0.0f32, 0.5] {
        let three = model.decide_simulated_and_twin(&data.sequences, fraction).unwrap();
        let (simulated, twin) = (model.decide(&data.sequences, fraction).unwrap(), model.decide_prefix_only(&data.sequences, fraction).unwrap());
        for (i, s) in data.sequences.iter().enumerate() {
            let together = (s.label, model.predict_simulated_with_prefix(&s.sequence, fraction).unwrap().recognition.class);
            assert_eq!(three[i], [simulated[i], twin[i], together], "{} at {fraction}", s.sequence.id);
        }
    }
    // The SOM baseline cannot simulate.
    let (baseline, _) = fit_prefix(&[0.3], Architecture::Som);
    assert!(baseline.predict_simulated_with_prefix(&data.sequences[0].sequence, 0.3).is_err());
}

#[test]
fn a_prefix_is_read_by_the_prefix_readout_nearest_its_cut_and_nothing_is_simulated() {
    use asom_model::config::Architecture;
    let (plain, data) = fit_prefix(&[], Architecture::Asom);
    let (with, _) = fit_prefix(&[0.3, 0.6], Architecture::Asom);
    assert_eq!(with.prefix_readout_shares(), vec![0.3, 0.6]);
    assert!(plain.prefix_readout_shares().is_empty());
    let mut differed = false;
    for s in &data.sequences {
        let frames = with.preprocessor().encode(&s.sequence).unwrap();
        for fraction in [0.0f32, 0.1, 0.3, 0.5] {
            let cut = with.predict_prefix_only(&s.sequence, fraction).unwrap();
            // Only the observed part: no step imagined.
            let observed = frames.len() - ((fraction * frames.len() as f32).round() as usize).min(frames.len() - 1);
            assert_eq!((cut.trajectory.observed, cut.trajectory.winners.len()), (observed, observed), "{fraction}");
            // Without prefix readouts the paper's layers read the prefix; so do they with
            // them while the cut is nearer 0 than 0.3.
            let bare = plain.predict_prefix_only(&s.sequence, fraction).unwrap();
            assert_eq!(bare.trajectory, cut.trajectory);
            if fraction < 0.15 {
                assert_eq!(bare.recognition, cut.recognition, "{} at {fraction}", s.sequence.id);
            } else {
                differed |= bare.recognition.scores != cut.recognition.scores;
            }
        }
        // The nearest share reads: 0.5 is nearer 0.6 than 0.3.
        let winners = &with.predict_prefix_only(&s.sequence, 0.5).unwrap().trajectory.winners;
        assert_eq!(with.classify_prefix(winners, 0.5, &[]), with.classify_prefix(winners, 0.6, &[]));
        assert_ne!(with.classify_prefix(winners, 0.5, &[]).scores, with.classify_prefix(winners, 0.3, &[]).scores);
    }
    assert!(differed, "the prefix readouts were never used");
    let loaded = Pipeline::from_bytes(&with.to_bytes().unwrap()).expect("loads");
    assert!(loaded == with, "the loaded model differs from the saved one");
    // The SOM baseline has prefix readouts too: the SOM on the same prefix, trained alike.
    let (baseline, _) = fit_prefix(&[0.3], Architecture::Som);
    assert_eq!(baseline.prefix_readout_shares(), vec![0.3]);
    assert!(baseline.predict_prefix_only(&data.sequences[0].sequence, 0.3).is_ok());
}

#[test]
fn a_live_readers_prefix_prediction_is_the_offline_one_on_the_same_frames() {
    use asom_model::config::Architecture;
    let (with, data) = fit_prefix(&[0.25, 0.5, 0.75], Architecture::Asom);
    let s = &data.sequences[0].sequence;
    let frames = with.preprocessor().encode(s).unwrap().len();
    let mut reader = with.reader();
    for (i, frame) in s.frames.iter().enumerate() {
        reader.push(frame).expect("a synthetic frame is valid");
        // A horizon of the whole sequence: the prefix of i + 1 frames misses the rest.
        let live = reader.predict_prefix(frames).unwrap();
        let cut = 1.0 - (i + 1) as f32 / frames as f32;
        assert_eq!(live.recognition, with.classify_prefix(&live.trajectory.winners, cut, &[]));
    }
    assert_eq!(reader.predict_prefix(frames).unwrap().recognition, with.recognise(s).unwrap());
}

#[test]
fn an_action_in_progress_read_by_the_simulation_and_its_twin_averaged_is_the_mean_of_their_answers() {
    use asom_model::config::Architecture;
    use asom_synth::continuous::{stream, ContinuousConfig};
    let (model, _) = fit_prefix(&[0.3, 0.6, 0.9], Architecture::Asom);
    let with = |how: &str| model.with_segment_overrides(&format!("[segment]\nin_progress = \"{how}\"\n")).unwrap();
    let (simulated, twin, averaged) = (with("simulate"), with("prefix"), with("simulate-and-prefix"));
    let config = SynthConfig { subjects: 10, ..Default::default() };
    let performer = stream(&config, &ContinuousConfig { actions_per_stream: 4, ..Default::default() }, &asom_synth::Subject::new(config.seed, 9), 0);
    let horizon = model.mean_training_frames().round() as usize;
    let mut readers = [simulated.continuous_reader(), twin.continuous_reader(), averaged.continuous_reader()];
    let (mut inside, mut moved) = (0, false);
    for frame in &performer.frames {
        let steps: Vec<_> = readers.iter_mut().map(|r| r.push(frame).expect("a synthetic frame is valid")).collect();
        // How an action in progress is read changes neither where segments are nor their finals.
        assert!(steps.windows(2).all(|w| w[0] == w[1]));
        let [(_, s), (_, t), (_, m)] = [0, 1, 2].map(|k| readers[k].current(horizon));
        if let (Some(s), Some(t), Some(m)) = (s, t, m) {
            assert_eq!(m.recognition, asom_model::Recognition::mean_of(&s.recognition, &t.recognition));
            assert_eq!((&m.trajectory, &m.activity), (&s.trajectory, &s.activity), "the simulation's trajectory and activity");
            inside += 1;
            moved |= m.recognition.scores != s.recognition.scores && m.recognition.scores != t.recognition.scores;
        }
    }
    assert!(inside > 20 && moved, "{inside} frames inside actions; the mean never differed from both readings");
    // Cut by the truth, an action in progress is read the same way.
    let cut = |m: &Pipeline| asom_model::segment::read_stream_cut_by_truth(m, &performer, horizon).answers;
    assert_ne!(cut(&averaged), cut(&simulated));
}
