//! Issue 18: would a simulation that follows one remembered performance continue the action?
//! Run 31 found that continuing as the training sequence with the nearest observed prefix
//! (`simulation_error_ratio_nearest`'s baseline, on the raw frames) lies nearer the real
//! continuation than the A-SOM's imagination. This asks the same of the map's own terms, as a
//! simulation inside the model would have them: the winners the map gives each training
//! sequence are its memory; a reading's observed winners are matched (dynamic time warping of
//! the winners' postures) against every training sequence's winners up to the same share, and
//! the imagined winners are the best match's winners after it, stretched or shrunk to the
//! steps to imagine. Scored as `asom eval` scores the simulation (`SimulationQuality`), beside
//! the model's own imagination, on the first member of each given model; and by what layers
//! 3-5 of that member decide on each trajectory (the readout for the simulated share, as for
//! the imagined one), beside the prefix twin, the mean of the imagined trajectory's scores
//! and the twin's, the remembered sequence's own label and the real continuation observed.
//!
//! ```sh
//! ASOM_DATA_DIR=../shared/data cargo run --profile test -p asom-experiments --example remembered_continuation -- msr2 7 MODEL [MODEL ...]
//! ASOM_DATA_DIR=../shared/data cargo run --profile test -p asom-experiments --example remembered_continuation -- msr2 test even MODEL [MODEL ...]
//! ```
//!
//! With a person, each model must have been trained with the data set's training people less
//! that person (MSR(2): odd subjects; Florence: actors 1-7), as in docs/results.md run 31.
//! With `test`, on everyone but the test people named (MSR(2): `even`, the models trained on
//! the odd subjects; Florence: one actor, the models trained on the other nine).

mod common;

use asom_model::simulation_quality::{dtw, Continuation, SimulationQuality};
use asom_model::Pipeline;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let common::HeldOut { which, held_out, data, folds, first_model, .. } = common::held_out(&args);
    let pick = |keep: &dyn Fn(u32) -> bool| data.subset(&(0..data.sequences.len()).filter(|&i| keep(data.sequences[i].subject)).collect::<Vec<_>>());
    let train = pick(&|s| (folds.train)(s) && !held_out.contains(&s));
    let val = pick(&|s| held_out.contains(&s));
    let held_out = held_out.iter().map(u32::to_string).collect::<Vec<_>>().join(",");
    for path in &args[first_model..] {
        let model = Pipeline::load(std::path::Path::new(path)).expect("a model file");
        // Each training sequence's winners from its first frame to its last, as a live reader
        // that does not know how far an action has gone would remember them.
        let whole_training: Vec<Vec<usize>> = train.sequences.iter().map(|s| {
            let c = model.continuation(s, 0.0).expect("an A-SOM model");
            observed_winners(&model, &c)
        }).collect();
        for fraction in [0.3f32, 0.5] {
            let cut = |d: &asom_model::Dataset| -> Vec<Continuation> { d.sequences.iter().map(|s| model.continuation(s, fraction).expect("an A-SOM model")).collect() };
            let (training, test) = (cut(&train), cut(&val));
            let (remembered, memory_labels): (Vec<Continuation>, Vec<usize>) = test.iter().map(|c| remembered(&model, c, &training)).unzip();
            let open: Vec<Continuation> = test.iter().map(|c| remembered_open_end(&model, c, &whole_training)).collect();
            let asom = model.asom().expect("an A-SOM model");
            let score = |cs: &[Continuation]| SimulationQuality::measure(cs, &training, asom.native_weights(), asom.native_dim(), fraction);
            let (own, memory, memory_open) = (score(&test), score(&remembered), score(&open));
            let share_right = |right: &dyn Fn(usize) -> bool| 100.0 * (0..test.len()).filter(|&i| right(i)).count() as f64 / test.len().max(1) as f64;
            let decided = |c: &Continuation| model.classify_trajectory(&trajectory(&model, c), c.observed, &c.frames[..c.observed]).class;
            // The readout of whole observed sequences, on frames as far as they were observed.
            let as_observed = |c: &Continuation| {
                let winners = trajectory(&model, c);
                model.classify_trajectory(&winners, winners.len(), &c.frames[..c.observed]).class
            };
            let prefix = |c: &Continuation| model.classify_prefix(&observed_winners(&model, c), fraction, &c.frames[..c.observed]).class;
            // The imagined trajectory's scores and the prefix twin's, averaged: does the
            // imagination add anything to what the observed part alone tells?
            let together = |c: &Continuation| {
                let imagined = model.classify_trajectory(&trajectory(&model, c), c.observed, &c.frames[..c.observed]);
                let twin = model.classify_prefix(&observed_winners(&model, c), fraction, &c.frames[..c.observed]);
                asom_model::Recognition::mean_of(&imagined, &twin).class
            };
            let whole = |c: &Continuation| {
                let winners = [observed_winners(&model, c), c.real_winners.clone()].concat();
                model.classify_trajectory(&winners, winners.len(), &c.frames).class
            };
            println!(
                "{which} {held_out} {path} {:.0} %: error over hold-last: imagined {:.3}, remembered {:.3} (open end {:.3}), nearest training frames {:.3}; \
                 accuracy (first member): imagined {:.2}, remembered {:.2} (by the whole-sequence readout {:.2}; open end {:.2}, {:.2}), prefix twin {:.2}, imagined and twin averaged {:.2}, remembered label {:.2}, real continuation observed {:.2}",
                100.0 * fraction,
                own.simulation_error_ratio,
                memory.simulation_error_ratio,
                memory_open.simulation_error_ratio,
                own.nearest_prefix_error.map_or(f64::NAN, |n| n / own.hold_last_error),
                share_right(&|i| decided(&test[i]) == test[i].label),
                share_right(&|i| decided(&remembered[i]) == test[i].label),
                share_right(&|i| as_observed(&remembered[i]) == test[i].label),
                share_right(&|i| decided(&open[i]) == test[i].label),
                share_right(&|i| as_observed(&open[i]) == test[i].label),
                share_right(&|i| prefix(&test[i]) == test[i].label),
                share_right(&|i| together(&test[i]) == test[i].label),
                share_right(&|i| memory_labels[i] == test[i].label),
                share_right(&|i| whole(&test[i]) == test[i].label),
            );
        }
    }
}

/// The winners observing `c`'s observed frames gives.
fn observed_winners(model: &Pipeline, c: &Continuation) -> Vec<usize> {
    model.asom().expect("an A-SOM model").run(&c.frames[..c.observed], 0, false).winners
}

/// `c`'s observed winners followed by its simulated ones.
fn trajectory(model: &Pipeline, c: &Continuation) -> Vec<usize> {
    [observed_winners(model, c), c.simulated_winners.clone()].concat()
}

/// `test` with its imagined winners replaced by the continuation of the training sequence
/// whose observed winners' postures lie nearest its own (by [`dtw`]), and that sequence's label.
fn remembered(model: &Pipeline, test: &Continuation, training: &[Continuation]) -> (Continuation, usize) {
    let asom = model.asom().expect("an A-SOM model");
    let (weights, dim) = (asom.native_weights(), asom.native_dim());
    let postures = |winners: &[usize]| -> Vec<&[f32]> { winners.iter().map(|&w| &weights[w * dim..(w + 1) * dim]).collect() };
    let observed_winners = |c: &Continuation| observed_winners(model, c);
    let mine = observed_winners(test);
    let best = training
        .iter()
        .filter(|t| !t.real_winners.is_empty())
        .map(|t| (dtw(&postures(&observed_winners(t)), &postures(&mine)), t))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, t)| t)
        .expect("training sequences with a continuation");
    let steps = test.simulated_winners.len();
    let follows = &best.real_winners;
    let simulated_winners = (0..steps).map(|k| follows[(k * follows.len() / steps.max(1)).min(follows.len() - 1)]).collect();
    (Continuation { simulated_winners, ..test.clone() }, best.label)
}

/// `test` with its imagined winners replaced by what followed in the training sequence whose
/// beginning lies nearest its observed winners' postures: open-end dynamic time warping, in
/// which the observed winners align with any first part of a training sequence (the mean
/// distance along the path, as [`dtw`]); the winners after that part, stretched or shrunk to
/// the steps to imagine, or its last winner held where nothing follows.
fn remembered_open_end(model: &Pipeline, test: &Continuation, training: &[Vec<usize>]) -> Continuation {
    let asom = model.asom().expect("an A-SOM model");
    let (weights, dim) = (asom.native_weights(), asom.native_dim());
    let posture = |w: usize| &weights[w * dim..(w + 1) * dim];
    let mine = observed_winners(model, test);
    let (_, best, end) = training
        .iter()
        .filter(|t| !t.is_empty())
        .map(|t| {
            let (cost, end) = open_end_dtw(&mine, t, &posture);
            (cost, t, end)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .expect("training sequences");
    let follows = if end + 1 < best.len() { &best[end + 1..] } else { &best[best.len() - 1..] };
    let steps = test.simulated_winners.len();
    let simulated_winners = (0..steps).map(|k| follows[(k * follows.len() / steps.max(1)).min(follows.len() - 1)]).collect();
    Continuation { simulated_winners, ..test.clone() }
}

/// The cheapest alignment of all of `a` with a first part of `b` (steps as in [`dtw`]): its
/// mean distance and the index in `b` where it ends.
fn open_end_dtw<'w>(a: &[usize], b: &[usize], posture: &dyn Fn(usize) -> &'w [f32]) -> (f64, usize) {
    let distance = |x: usize, y: usize| posture(x).iter().zip(posture(y)).map(|(p, q)| f64::from(p - q).powi(2)).sum::<f64>().sqrt();
    let m = b.len();
    let mut previous = vec![(f64::INFINITY, 0usize); m];
    let mut current = vec![(f64::INFINITY, 0usize); m];
    for (i, &x) in a.iter().enumerate() {
        for j in 0..m {
            let best = match (i, j) {
                (0, 0) => (0.0, 0),
                (0, _) => current[j - 1],
                (_, 0) => previous[0],
                _ => [previous[j - 1], previous[j], current[j - 1]].into_iter().min_by(|p, q| p.0.total_cmp(&q.0)).expect("three"),
            };
            current[j] = (best.0 + distance(x, b[j]), best.1 + 1);
        }
        std::mem::swap(&mut previous, &mut current);
    }
    previous.iter().enumerate().map(|(j, &(total, length))| (total / length as f64, j)).min_by(|p, q| p.0.total_cmp(&q.0)).expect("a non-empty b")
}
