//! Issue 18 experiment: does a recurrence that knows the action continue it, and does asking
//! each action's recurrence how well it foresaw the observed frames name the action early?
//!
//! The shipped model is trained as usual. Then, per class, a copy of its A-SOM has eq. 8
//! (the external weights) taught further on that class's training sequences only, the native
//! map frozen. Measured on held-out *training* people (validation):
//! 1. simulation quality (aligned posture error over hold-last-posture's) at 30 / 50 %
//!    simulated: the shared map, and the true class's map (an oracle: the upper bound of
//!    class-conditioned simulation);
//! 2. early naming at 10-100 % observed: the class whose map's one-step-ahead guesses
//!    (eq. 4's largest external activity, before each frame is seen) lay nearest the frames
//!    that came, against the model's own answer with the rest simulated and its prefix twin.
//!
//! ```sh
//! ASOM_DATA_DIR=../shared/data cargo run --profile test -p asom-experiments --example class_recurrence -- msr2 1
//! ```

use asom_data::msr::{self, Coordinates, Subset};
use asom_model::asom::Asom;
use asom_model::rng::Rng;
use asom_model::simulation_quality::{Continuation, SimulationQuality};
use asom_model::{Dataset, Pipeline, PipelineConfig};

const DEMO: &str = include_str!("../../../configs/demo.toml");
const RECOMMENDED: &str = include_str!("../../../configs/recommended.toml");
/// Epochs of eq. 8 per class map (`CLASS_EPOCHS` overrides).
const EPOCHS: usize = 20;
const BETA: f32 = 0.35;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map_or("synthetic", String::as_str);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let (train, val, config) = data(which);
    let model = config.fit(&train, seed, &mut |_| {}).expect("fits");
    let asom = model.asom().expect("an A-SOM model").clone();
    let classes = model.class_names().len();
    let encode = |d: &Dataset| -> Vec<(usize, Vec<Vec<f32>>)> {
        d.sequences.iter().map(|s| (s.label, model.preprocessor().encode(&s.sequence).expect("encodes"))).collect()
    };
    let (train_frames, val_frames) = (encode(&train), encode(&val));
    let maps: Vec<Asom> = (0..classes).map(|k| class_map(&asom, &train_frames, k, seed)).collect();
    println!("{which}, seed {seed}: {} training, {} validation sequences, {classes} classes", train_frames.len(), val_frames.len());
    simulation_quality(&asom, &maps, &val_frames);
    early_naming(&model, &maps, &val, &val_frames);
}

/// (training, validation, config): validation people are held out of training.
fn data(which: &str) -> (Dataset, Dataset, PipelineConfig) {
    match which {
        "synthetic" => {
            let data = asom_data::synth::dataset(&asom_data::synth::SynthConfig { subjects: 20, ..Default::default() });
            let split = |keep: fn(u32) -> bool| data.subset(&(0..data.sequences.len()).filter(|&i| keep(data.sequences[i].subject)).collect::<Vec<_>>());
            (split(|s| s <= 7), split(|s| s >= 11), PipelineConfig::from_toml(DEMO).expect("valid"))
        }
        "msr2" => {
            let root = asom_data::data_dir(None).expect("ASOM_DATA_DIR").join("msr-action3d");
            let (data, _) = msr::load(&root, Subset::Msr2, Coordinates::Real3d).expect("loads");
            let split = |keep: fn(u32) -> bool| data.subset(&(0..data.sequences.len()).filter(|&i| keep(data.sequences[i].subject)).collect::<Vec<_>>());
            // Run 23's model: configs/recommended.toml as one 30 x 30 map (the config votes five
            // 15 x 15 maps since session 25; the class maps here copy one shared map).
            let mut config = PipelineConfig::from_toml(RECOMMENDED).expect("valid");
            config.ensemble.members = 1;
            (config.asom.rows, config.asom.cols, config.asom.rho.initial) = (30, 30, 30.0);
            (split(|s| s % 2 == 1 && s != 7 && s != 9), split(|s| s == 7 || s == 9), config)
        }
        other => panic!("unknown data set {other}"),
    }
}

/// The shared map with eq. 8 taught further on class `k`'s sequences alone.
fn class_map(shared: &Asom, train: &[(usize, Vec<Vec<f32>>)], k: usize, seed: u64) -> Asom {
    let mut map = shared.clone();
    let mut order: Vec<usize> = (0..train.len()).filter(|&i| train[i].0 == k).collect();
    let mut rng = Rng::derive(seed, 0xC1A55 + k as u64);
    let mut state = map.start();
    let epochs = std::env::var("CLASS_EPOCHS").ok().and_then(|e| e.parse().ok()).unwrap_or(EPOCHS);
    for _ in 0..epochs {
        rng.shuffle(&mut order);
        for &i in &order {
            state.reset();
            for x in &train[i].1 {
                map.train_recurrence_step(&mut state, x, BETA);
            }
        }
    }
    map
}

/// Observes `frames[..observed]`, then imagines the rest: the continuation measured.
fn continuation(map: &Asom, observer: &Asom, label: usize, frames: &[Vec<f32>], observed: usize) -> Continuation {
    let mut state = map.start();
    for f in &frames[..observed] {
        map.observe(&mut state, f);
    }
    let simulated_winners = (observed..frames.len()).map(|_| map.imagine(&mut state)).collect();
    let mut real = observer.start();
    for f in &frames[..observed] {
        observer.observe(&mut real, f);
    }
    let real_winners = frames[observed..].iter().map(|f| observer.observe(&mut real, f)).collect();
    Continuation { label, frames: frames.to_vec(), observed, simulated_winners, real_winners }
}

fn simulation_quality(shared: &Asom, maps: &[Asom], val: &[(usize, Vec<Vec<f32>>)]) {
    for fraction in [0.3f32, 0.5] {
        let cut = |n: usize| n - ((n as f32 * fraction).round() as usize).min(n - 1);
        let of = |by_class: Option<&[Asom]>| -> SimulationQuality {
            let test: Vec<Continuation> = val.iter().map(|(l, f)| continuation(by_class.map_or(shared, |m| &m[*l]), shared, *l, f, cut(f.len()))).collect();
            SimulationQuality::measure(&test, &[], shared.native_weights(), shared.native_dim(), fraction)
        };
        let (s, o) = (of(None), of(Some(maps)));
        println!(
            "{:.0} % simulated: error ratio shared {:.3}, true class's map {:.3}; distinct winners imagined {:.2} / {:.2} (real {:.2}); different actions ending alike {:.3} / {:.3}",
            100.0 * fraction, s.simulation_error_ratio, o.simulation_error_ratio, s.distinct_simulated_winners, o.distinct_simulated_winners,
            s.distinct_real_winners, s.shared_end_simulated, o.shared_end_simulated
        );
    }
}

/// Mean squared distance between each map's one-step-ahead guesses and the frames that came.
fn foresight_error(map: &Asom, frames: &[Vec<f32>]) -> f64 {
    let dim = map.native_dim();
    let mut state = map.start();
    let mut error = 0.0;
    for (t, f) in frames.iter().enumerate() {
        if t > 0 {
            let w = map.expected_winner(&mut state);
            let guess = &map.native_weights()[w * dim..(w + 1) * dim];
            error += guess.iter().zip(f).map(|(g, x)| ((g - x) as f64).powi(2)).sum::<f64>();
        }
        map.observe(&mut state, f);
    }
    error / (frames.len().max(2) - 1) as f64
}

fn early_naming(model: &Pipeline, maps: &[Asom], val: &Dataset, frames: &[(usize, Vec<Vec<f32>>)]) {
    println!("| observed | class whose map foresaw best | model, rest simulated | prefix twin |");
    println!("|---|---|---|---|");
    for observed_share in [0.1f32, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0] {
        let right = frames
            .iter()
            .filter(|(label, f)| {
                let n = ((f.len() as f32 * observed_share).round() as usize).clamp(2, f.len());
                let best = (0..maps.len()).map(|k| (k, foresight_error(&maps[k], &f[..n]))).min_by(|a, b| a.1.total_cmp(&b.1)).expect("classes");
                best.0 == *label
            })
            .count();
        let fraction = 1.0 - observed_share;
        let accuracy = |d: Vec<(usize, usize)>| 100.0 * d.iter().filter(|(t, p)| t == p).count() as f64 / d.len() as f64;
        let simulated = accuracy(model.decide(&val.sequences, fraction).expect("decides"));
        let prefix = if fraction > 0.0 && model.prefix_readout_shares().iter().any(|&s| (s - fraction).abs() < 1e-3) {
            format!("{:.1}", accuracy(model.decide_prefix_only(&val.sequences, fraction).expect("decides")))
        } else {
            "-".into()
        };
        println!("| {:.0} % | {:.1} | {simulated:.1} | {prefix} |", 100.0 * observed_share, 100.0 * right as f64 / frames.len() as f64);
    }
}
