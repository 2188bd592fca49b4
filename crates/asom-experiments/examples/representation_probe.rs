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
//! `smooth=K` sets `preprocess.smoothing_frames` (a causal mean over K frames). `centre=mean`
//! (or `first`) takes every frame less the sequence's mean (or first) frame, `mean+` /
//! `first+` with that offset kept beside each frame. `path=K fourier=N` together give the
//! path's numbers, then the spectrum's, as `ordered.summary = "path-and-spectrum"` does. `kernel=G`
//! names the action by kernel ridge regression onto the one-hot labels instead of the
//! softmax (a Gaussian kernel `exp(-G / dim ||a - b||^2)` on standardised vectors, ridge
//! `ridge=L`, 0.01 unless given): is a readout that is not linear worth building?
//!
//! ```sh
//! ASOM_DATA_DIR=../shared/data cargo run --profile test -p asom-experiments --example representation_probe -- msr2 validation|validation-all|test [motion] [cut=50] [positions] [fourier=4] [path=10] [pairs|relative] [and-positions] [smooth=3] [centre=mean] [kernel=0.1 ridge=0.1]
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
    if let Some(k) = options.iter().find_map(|a| a.strip_prefix("smooth=")) {
        config.preprocess.smoothing_frames = k.parse().expect("smooth=K takes a frame count");
    }
    let (mut right, mut total) = (0usize, 0usize);
    for held_out in &folds.people {
        let pick = |keep: &dyn Fn(u32) -> bool| data.subset(&(0..data.sequences.len()).filter(|&i| keep(data.sequences[i].subject)).collect::<Vec<_>>());
        let train = pick(&|s| (folds.train)(s) && !held_out.contains(&s));
        let val = pick(&|s| held_out.contains(&s));
        let refs: Vec<&asom_model::Sequence> = train.sequences.iter().map(|s| &s.sequence).collect();
        let pre = Preprocessor::fit(&config.preprocess, &train.layout, &refs).expect("the preprocessing fits");
        let centre = options.iter().find_map(|a| a.strip_prefix("centre="));
        let features = |d: &Dataset| -> Vec<Vec<f32>> { d.sequences.iter().map(|s| pyramid(&centred(per_frame(encoded(&pre, &s.sequence, cut), pairs, relative, with_positions), centre), motion, fourier, path)).collect() };
        let labels: Vec<usize> = train.sequences.iter().map(|s| s.label).collect();
        let mut params = config.output.softmax_params();
        if let Some(l2) = options.iter().find_map(|a| a.strip_prefix("l2=")) {
            params.l2 = l2.parse().expect("l2=X takes a number");
        }
        if let Some(epochs) = options.iter().find_map(|a| a.strip_prefix("epochs=")) {
            params.epochs = epochs.parse().expect("epochs=N takes a number");
        }
        let kernel: Option<f64> = options.iter().find_map(|a| a.strip_prefix("kernel=")).map(|g| g.parse().expect("kernel=G takes a number"));
        let ridge: f64 = options.iter().find_map(|a| a.strip_prefix("ridge=")).map_or(0.01, |l| l.parse().expect("ridge=L takes a number"));
        let classify: Classifier = match kernel {
            Some(gamma) => {
                let readout = KernelRidge::fit(&features(&train), &labels, data.class_names.len(), gamma, ridge);
                Box::new(move |f| readout.classify(f))
            }
            None => {
                let readout = Softmax::fit(&features(&train), &labels, data.class_names.len(), params, &mut |_| {});
                Box::new(move |f| readout.classify(f))
            }
        };
        for (f, s) in features(&val).iter().zip(&val.sequences) {
            right += usize::from(classify(f) == s.label);
            total += 1;
        }
    }
    println!(
        "{which}, {total} {people} sequences, {}{}{}{}{}{}{}{}: {:.2} % named right",
        match (fourier, path) {
            (Some(n), Some(k)) => format!("the path at {k} points and the Fourier pyramid of {n} coefficients"),
            (None, Some(k)) => format!("the path at {k} points"),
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
        options.iter().find_map(|a| a.strip_prefix("centre=")).map_or(String::new(), |c| format!(", frames less the sequence's {c} frame")),
        if config.preprocess.smoothing_frames > 1 { format!(", frames smoothed over {}", config.preprocess.smoothing_frames) } else { String::new() },
        match options.iter().find_map(|a| a.strip_prefix("kernel=")) {
            Some(g) => format!(", kernel ridge (G {g}, ridge {})", options.iter().find_map(|a| a.strip_prefix("ridge=")).unwrap_or("0.01")),
            None => String::new(),
        },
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

/// The frames less the sequence's first frame (`first`) or its mean frame (`mean`); with
/// `first+` / `mean+` that offset also follows the frames, so the posture is kept apart.
fn centred(frames: Vec<Vec<f32>>, centre: Option<&str>) -> Vec<Vec<f32>> {
    let Some(how) = centre else { return frames };
    let dim = frames[0].len();
    let offset: Vec<f32> = match how.trim_end_matches('+') {
        "first" => frames[0].clone(),
        "mean" => (0..dim).map(|d| frames.iter().map(|f| f[d]).sum::<f32>() / frames.len() as f32).collect(),
        other => panic!("centre={other}: first, mean, first+ or mean+"),
    };
    frames
        .iter()
        .map(|f| {
            let mut out: Vec<f32> = f.iter().zip(&offset).map(|(x, o)| x - o).collect();
            if how.ends_with('+') {
                out.extend(&offset);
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
        match (path, fourier) {
            (Some(k), None) => asom_model::ordered::resample_points(&flat, f[0].len(), k),
            // Both: the path's numbers, then the spectrum's, as `path-and-spectrum` does.
            (Some(k), Some(n)) => {
                let mut both = asom_model::ordered::resample_points(&flat, f[0].len(), k);
                both.extend(asom_model::ordered::spectrum(&flat, f[0].len(), n));
                both
            }
            // One coefficient is the pyramid of means.
            (None, n) => asom_model::ordered::spectrum(&flat, f[0].len(), n.unwrap_or(1)),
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

/// A fitted readout: a summary vector in, a class out.
type Classifier = Box<dyn Fn(&[f32]) -> usize>;

/// Kernel ridge regression onto one-hot labels with a Gaussian kernel on standardised
/// features: `exp(-gamma / dim * ||a - b||^2)`.
struct KernelRidge {
    mean: Vec<f64>,
    scale: Vec<f64>,
    support: Vec<Vec<f64>>,
    alpha: Vec<Vec<f64>>,
    gamma: f64,
}

impl KernelRidge {
    fn standardise(&self, v: &[f32]) -> Vec<f64> {
        v.iter().zip(&self.mean).zip(&self.scale).map(|((&x, m), s)| (x as f64 - m) / s).collect()
    }

    fn kernel(&self, a: &[f64], b: &[f64]) -> f64 {
        let d2: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
        (-self.gamma / a.len() as f64 * d2).exp()
    }

    fn fit(vectors: &[Vec<f32>], labels: &[usize], classes: usize, gamma: f64, ridge: f64) -> Self {
        let (n, dim) = (vectors.len(), vectors[0].len());
        let mean: Vec<f64> = (0..dim).map(|d| vectors.iter().map(|v| v[d] as f64).sum::<f64>() / n as f64).collect();
        let scale: Vec<f64> = (0..dim).map(|d| (vectors.iter().map(|v| (v[d] as f64 - mean[d]).powi(2)).sum::<f64>() / n as f64).sqrt().max(1e-9)).collect();
        let mut model = KernelRidge { mean, scale, support: Vec::new(), alpha: Vec::new(), gamma };
        model.support = vectors.iter().map(|v| model.standardise(v)).collect();
        let support = &model.support;
        let k: Vec<Vec<f64>> = support
            .iter()
            .enumerate()
            .map(|(i, a)| support.iter().enumerate().map(|(j, b)| model.kernel(a, b) + if i == j { ridge } else { 0.0 }).collect())
            .collect();
        // Cholesky: k = l l^T.
        let mut l = vec![vec![0.0; n]; n];
        for i in 0..n {
            for j in 0..=i {
                let s: f64 = k[i][j] - (0..j).map(|m| l[i][m] * l[j][m]).sum::<f64>();
                l[i][j] = if i == j { s.max(1e-12).sqrt() } else { s / l[j][j] };
            }
        }
        model.alpha = (0..classes)
            .map(|c| {
                let y: Vec<f64> = labels.iter().map(|&t| if t == c { 1.0 } else { 0.0 }).collect();
                let mut z = vec![0.0; n];
                for i in 0..n {
                    z[i] = (y[i] - (0..i).map(|m| l[i][m] * z[m]).sum::<f64>()) / l[i][i];
                }
                let mut a = vec![0.0; n];
                for i in (0..n).rev() {
                    a[i] = (z[i] - (i + 1..n).map(|m| l[m][i] * a[m]).sum::<f64>()) / l[i][i];
                }
                a
            })
            .collect();
        model
    }

    fn classify(&self, v: &[f32]) -> usize {
        let x = self.standardise(v);
        let k: Vec<f64> = self.support.iter().map(|s| self.kernel(&x, s)).collect();
        let scores: Vec<f64> = self.alpha.iter().map(|a| a.iter().zip(&k).map(|(p, q)| p * q).sum()).collect();
        (0..scores.len()).max_by(|&a, &b| scores[a].total_cmp(&scores[b])).unwrap_or(0)
    }
}
