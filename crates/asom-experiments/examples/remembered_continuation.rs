//! Issue 18: would a simulation that follows one remembered performance continue the action?
//! Run 31 found that continuing as the training sequence with the nearest observed prefix
//! (`simulation_error_ratio_nearest`'s baseline, on the raw frames) lies nearer the real
//! continuation than the A-SOM's imagination. This asks the same of the map's own terms, as a
//! simulation inside the model would have them: the winners the map gives each training
//! sequence are its memory; a reading's observed winners are matched (dynamic time warping of
//! the winners' postures) against every training sequence's winners up to the same share, and
//! the imagined winners are the best match's winners after it, stretched or shrunk to the
//! steps to imagine. Scored as `asom eval` scores the simulation (`SimulationQuality`), beside
//! the model's own imagination, on the first member of each given model.
//!
//! ```sh
//! ASOM_DATA_DIR=../shared/data cargo run --profile test -p asom-experiments --example remembered_continuation -- msr2 7 MODEL [MODEL ...]
//! ```
//!
//! Each model must have been trained with the data set's training people less the held-out
//! person given (MSR(2): odd subjects; Florence: actors 1-7), as in docs/results.md run 31.

mod common;

use asom_model::simulation_quality::{dtw, Continuation, SimulationQuality};
use asom_model::Pipeline;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map_or("msr2", String::as_str);
    let held_out: u32 = args.get(2).and_then(|s| s.parse().ok()).expect("the held-out person");
    let (data, folds, _) = common::setting(which, "validation-all");
    assert!(folds.people.contains(&vec![held_out]), "{held_out} is not a training person of {which}");
    let pick = |keep: &dyn Fn(u32) -> bool| data.subset(&(0..data.sequences.len()).filter(|&i| keep(data.sequences[i].subject)).collect::<Vec<_>>());
    let train = pick(&|s| (folds.train)(s) && s != held_out);
    let val = pick(&|s| s == held_out);
    for path in &args[3..] {
        let model = Pipeline::load(std::path::Path::new(path)).expect("a model file");
        for fraction in [0.3f32, 0.5] {
            let cut = |d: &asom_model::Dataset| -> Vec<Continuation> { d.sequences.iter().map(|s| model.continuation(s, fraction).expect("an A-SOM model")).collect() };
            let (training, test) = (cut(&train), cut(&val));
            let remembered: Vec<Continuation> = test.iter().map(|c| remembered(&model, c, &training)).collect();
            let asom = model.asom().expect("an A-SOM model");
            let score = |cs: &[Continuation]| SimulationQuality::measure(cs, &training, asom.native_weights(), asom.native_dim(), fraction);
            let (own, memory) = (score(&test), score(&remembered));
            println!(
                "{which} {held_out} {path} {:.0} %: error over hold-last: imagined {:.3}, remembered {:.3}, nearest training frames {:.3}",
                100.0 * fraction,
                own.simulation_error_ratio,
                memory.simulation_error_ratio,
                own.nearest_prefix_error.map_or(f64::NAN, |n| n / own.hold_last_error),
            );
        }
    }
}

/// `test` with its imagined winners replaced by the continuation of the training sequence
/// whose observed winners' postures lie nearest its own (by [`dtw`]).
fn remembered(model: &Pipeline, test: &Continuation, training: &[Continuation]) -> Continuation {
    let asom = model.asom().expect("an A-SOM model");
    let (weights, dim) = (asom.native_weights(), asom.native_dim());
    let postures = |winners: &[usize]| -> Vec<&[f32]> { winners.iter().map(|&w| &weights[w * dim..(w + 1) * dim]).collect() };
    let observed_winners = |c: &Continuation| asom.run(&c.frames[..c.observed], 0, false).winners;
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
    Continuation { simulated_winners, ..test.clone() }
}
