//! Issue 17 experiment: does a vote of maps trained on different seeds name new people's
//! actions better than one map? Each held-out *training* person (`validation`, where the
//! choice is made; `validation-all`: every training person in turn) or test person (`test`,
//! to confirm it: MSR's even subjects; Florence leave one actor out) is read by models
//! trained on seeds F..F+N-1 without them; the ensemble averages the readout's scores (the
//! softmax readout's probabilities) of its members.
//! Prints, per simulated share, the mean and spread of the single models and the ensembles
//! of the first 3 and all N seeds.
//!
//! ```sh
//! ASOM_DATA_DIR=../shared/data cargo run --profile test -p asom-experiments --example seed_ensemble -- msr2 5 1 validation [som] [side=S]
//! ```
//!
//! `som` votes the SOM baseline instead (whole sequences only: it cannot simulate).
//! The members are configs/recommended.toml's single model (its `[ensemble]` set aside);
//! run 23 (docs/results.md), before that config's maps became 15 x 15, is `side=30`.
//! `side=S` gives every member an S x S A-SOM (its neighbourhood radius starting at S, as the
//! paper's 30 does on its 30 x 30 map): smaller members make a cheaper vote, since a
//! simulated step costs about the square of the neurons (the fed-back activity's weights).

mod common;

const FRACTIONS: [f32; 3] = [0.0, 0.3, 0.5];

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map_or("msr2", String::as_str);
    let seeds: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    let first: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    let people = args.get(4).map_or("validation", String::as_str);
    let (data, validation, mut config) = common::setting(which, people);
    // The example votes itself: each member is the config's single model.
    config.ensemble.members = 1;
    let options = &args[5.min(args.len())..];
    if let Some(side) = options.iter().find_map(|a| a.strip_prefix("side=")) {
        let side: usize = side.parse().expect("side=S takes a number of rows");
        config.asom.rows = side;
        config.asom.cols = side;
        config.asom.rho.initial = side as f32;
    }
    let fractions: &[f32] = if options.iter().any(|a| a == "som") {
        config.architecture = asom_model::config::Architecture::Som;
        &FRACTIONS[..1]
    } else {
        &FRACTIONS
    };
    // scores[seed][fraction][sequence], labels[sequence], pooled over the validation folds.
    let mut scores = vec![vec![Vec::new(); fractions.len()]; seeds as usize];
    let mut labels = Vec::new();
    for held_out in validation.people {
        let keep = |pick: &dyn Fn(u32) -> bool| data.subset(&(0..data.sequences.len()).filter(|&i| pick(data.sequences[i].subject)).collect::<Vec<_>>());
        let train = keep(&|s| (validation.train)(s) && !held_out.contains(&s));
        let val = keep(&|s| held_out.contains(&s));
        labels.extend(val.sequences.iter().map(|s| s.label));
        for member in 0..seeds {
            let model = config.fit(&train, first + member, &mut |_| {}).expect("fits");
            for (k, &fraction) in fractions.iter().enumerate() {
                for s in &val.sequences {
                    scores[member as usize][k].push(model.predict_with_simulated_fraction(&s.sequence, fraction).expect("predicts").recognition.scores);
                }
            }
        }
    }
    let last = first + seeds - 1;
    println!("{which}: {} {} sequences, seeds {first}-{last}, {} x {} A-SOM", labels.len(), people, config.asom.rows, config.asom.cols);
    println!("| simulated | single models, mean ± sd | ensemble of the first 3 | ensemble of all {seeds} |");
    println!("|---|---|---|---|");
    for (k, fraction) in fractions.iter().enumerate() {
        let singles: Vec<f64> = (0..seeds as usize).map(|m| accuracy(&[&scores[m][k]], &labels)).collect();
        let mean = singles.iter().sum::<f64>() / singles.len() as f64;
        let sd = (singles.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (singles.len() as f64 - 1.0).max(1.0)).sqrt();
        let of = |n: usize| accuracy(&scores[..n.min(seeds as usize)].iter().map(|m| &m[k]).collect::<Vec<_>>(), &labels);
        println!("| {:.0} % | {mean:.2} ± {sd:.2} | {:.2} | {:.2} |", 100.0 * fraction, of(3), of(seeds as usize));
    }
}

/// Accuracy of the members' averaged scores.
fn accuracy(members: &[&Vec<Vec<f32>>], labels: &[usize]) -> f64 {
    let right = (0..labels.len())
        .filter(|&i| {
            let classes = members[0][i].len();
            let mean: Vec<f32> = (0..classes).map(|c| members.iter().map(|m| m[i][c]).sum::<f32>()).collect();
            asom_model::map::argmax(&mean) == labels[i]
        })
        .count();
    100.0 * right as f64 / labels.len() as f64
}
