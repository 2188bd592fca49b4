//! Issue 17: how much of an action do the encoded frames tell about people no model saw,
//! before any map quantises them? The maps' cross-subject accuracy (MSR(2) about 65 %,
//! Florence about 80 %) is far below the literature's skeleton-only figures; this probe says
//! whether the loss lies in the frames as the preprocessing encodes them or in the layers
//! after it.
//!
//! Each sequence's encoded frames (the preprocessing of the model's config, fitted on the
//! training people, canonical mirroring applied as a model applies it) are summarised as a
//! temporal pyramid: the mean frame over the whole sequence, its halves and its quarters
//! (7 means), optionally with the same pyramid of frame-to-frame differences (`motion`). The
//! softmax readout the models use (`asom_model::softmax`, the config's `output.softmax_*`)
//! names the action from that vector. `fourier=N` takes the Fourier temporal pyramid of the
//! frames instead (`asom_model::ordered::spectrum`: per part, the mean and the magnitudes of
//! the next N - 1 frequencies), `path=K` the eqs. 16-20 path through the frames at K points.
//! A frame can be made of its joints' pairwise distances (`pairs`) or of the vectors between
//! every two joints (`relative`), either beside its joints (`and-positions`).
//! No map, no seed: the fit is full-batch from zero
//! weights, so the figures are exact. `cut=P` summarises only the first (100 - P) % of
//! every sequence, training and test alike (the fair twin of a prefix readout at P % cut).
//!
//! ```sh
//! ASOM_DATA_DIR=../shared/data cargo run --profile test -p asom-experiments --example representation_probe -- msr2 validation|validation-all|test [motion] [cut=50] [positions] [fourier=4] [path=10] [pairs|relative] [and-positions]
//! ```
//!
//! `validation` holds out training people (MSR(2): subjects 7 and 9 of the odd ones in turn;
//! Florence: actors 5, 6, 7 of 1-7), `validation-all` every training person in turn (MSR:
//! the five odd subjects; Florence: actors 1-7); `test` reads the test people (MSR: even
//! subjects; Florence: leave one actor out, decisions pooled). `positions` encodes with the
//! paper's preprocessing (Table 1: no body frame, bones as captured, no mirroring) instead of
//! the recommended one.

mod common;

use asom_model::preprocess::Preprocessor;
use asom_model::softmax::Softmax;
use asom_model::Dataset;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map_or("msr2", String::as_str);
    let people = args.get(2).map_or("validation", String::as_str);
    let options = &args[3.min(args.len())..];
    let motion = options.iter().any(|a| a == "motion");
    let pairs = options.iter().any(|a| a == "pairs");
    let relative = options.iter().any(|a| a == "relative");
    let with_positions = options.iter().any(|a| a == "and-positions");
    let fourier: Option<usize> = options.iter().find_map(|a| a.strip_prefix("fourier=")).map(|n| n.parse().expect("fourier=N takes a count"));
    let path: Option<usize> = options.iter().find_map(|a| a.strip_prefix("path=")).map(|n| n.parse().expect("path=K takes a count"));
    let cut: f32 = options.iter().find_map(|a| a.strip_prefix("cut=")).map_or(0.0, |p| p.parse::<f32>().expect("cut=P takes a percentage") / 100.0);
    let (data, folds, mut config) = common::setting(which, people);
    if options.iter().any(|a| a == "positions") {
        config.preprocess = asom_model::config::PreprocessConfig::default();
    }
    let (mut right, mut total) = (0usize, 0usize);
    for held_out in &folds.people {
        let pick = |keep: &dyn Fn(u32) -> bool| data.subset(&(0..data.sequences.len()).filter(|&i| keep(data.sequences[i].subject)).collect::<Vec<_>>());
        let train = pick(&|s| (folds.train)(s) && !held_out.contains(&s));
        let val = pick(&|s| held_out.contains(&s));
        let refs: Vec<&asom_model::Sequence> = train.sequences.iter().map(|s| &s.sequence).collect();
        let pre = Preprocessor::fit(&config.preprocess, &train.layout, &refs).expect("the preprocessing fits");
        let features = |d: &Dataset| -> Vec<Vec<f32>> { d.sequences.iter().map(|s| pyramid(&per_frame(encoded(&pre, &s.sequence, cut), pairs, relative, with_positions), motion, fourier, path)).collect() };
        let labels: Vec<usize> = train.sequences.iter().map(|s| s.label).collect();
        let mut params = config.output.softmax_params();
        if let Some(l2) = options.iter().find_map(|a| a.strip_prefix("l2=")) {
            params.l2 = l2.parse().expect("l2=X takes a number");
        }
        if let Some(epochs) = options.iter().find_map(|a| a.strip_prefix("epochs=")) {
            params.epochs = epochs.parse().expect("epochs=N takes a number");
        }
        let readout = Softmax::fit(&features(&train), &labels, data.class_names.len(), params, &mut |_| {});
        for (f, s) in features(&val).iter().zip(&val.sequences) {
            right += usize::from(readout.classify(f) == s.label);
            total += 1;
        }
    }
    println!(
        "{which}, {total} {people} sequences, {}{}{}{}{}: {:.2} % named right",
        match (fourier, path) {
            (_, Some(k)) => format!("the path at {k} points"),
            (Some(n), None) => format!("Fourier pyramid of {n} coefficients"),
            (None, None) => "pyramid of means".to_owned(),
        },
        if motion { " and of differences" } else { "" },
        match (pairs, relative, with_positions) {
            (_, true, false) => ", frames as the vectors between every two joints",
            (_, true, true) => ", frames as their joints and the vectors between every two",
            (true, false, false) => ", frames as their joints' pairwise distances",
            (true, false, true) => ", frames as their joints and their pairwise distances",
            _ => "",
        },
        if cut > 0.0 { format!(", first {:.0} % of each sequence", 100.0 * (1.0 - cut)) } else { String::new() },
        if options.iter().any(|a| a == "positions") { ", Table 1's preprocessing" } else { "" },
        100.0 * right as f64 / total.max(1) as f64
    );
}

/// A sequence's frames as the model encodes them (mirrored to canonical as a model reads the
/// whole), the first `(1 - cut)` of them (at least two).
fn encoded(pre: &Preprocessor, sequence: &asom_model::Sequence, cut: f32) -> Vec<Vec<f32>> {
    let mut frames = pre.encode(sequence).expect("a dataset sequence encodes");
    let keep = ((frames.len() as f32 * (1.0 - cut)).round() as usize).clamp(2.min(frames.len()), frames.len());
    frames.truncate(keep);
    let whole = frames.len();
    pre.orient(&mut frames, whole).expect("mirroring works on encoded frames");
    frames
}

/// Each encoded frame as it is, or (`pairs`) as the distances between every two of its joints,
/// or (`relative`) as the vectors between them, after its own joints with `and-positions` (an
/// encoded frame holds x, y, z per selected joint).
fn per_frame(frames: Vec<Vec<f32>>, pairs: bool, relative: bool, with_positions: bool) -> Vec<Vec<f32>> {
    if !pairs && !relative {
        return frames;
    }
    frames
        .iter()
        .map(|f| {
            let joints: Vec<&[f32]> = f.chunks_exact(3).collect();
            let mut out = if with_positions { f.clone() } else { Vec::new() };
            for a in 0..joints.len() {
                for b in a + 1..joints.len() {
                    if relative {
                        out.extend(joints[a].iter().zip(joints[b]).map(|(x, y)| x - y));
                    } else {
                        out.push(joints[a].iter().zip(joints[b]).map(|(x, y)| (x - y) * (x - y)).sum::<f32>().sqrt());
                    }
                }
            }
            out
        })
        .collect()
}

/// Each frame summarised: the mean frame over each part of every pyramid level (or the
/// Fourier pyramid, or the path), then (with `motion`) the same of the frame-to-frame
/// differences.
fn pyramid(frames: &[Vec<f32>], motion: bool, fourier: Option<usize>, path: Option<usize>) -> Vec<f32> {
    let summary = |f: &[Vec<f32>]| {
        let flat: Vec<f32> = f.iter().flatten().copied().collect();
        match path {
            Some(k) => asom_model::ordered::resample_points(&flat, f[0].len(), k),
            // One coefficient is the pyramid of means.
            None => asom_model::ordered::spectrum(&flat, f[0].len(), fourier.unwrap_or(1)),
        }
    };
    let mut out = summary(frames);
    if motion {
        let differences: Vec<Vec<f32>> = frames.windows(2).map(|w| w[1].iter().zip(&w[0]).map(|(b, a)| b - a).collect()).collect();
        let differences = if differences.is_empty() { vec![vec![0.0; frames[0].len()]] } else { differences };
        out.extend(summary(&differences));
    }
    out
}
