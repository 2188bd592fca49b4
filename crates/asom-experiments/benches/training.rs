//! The cost of one training step of each layer against the arithmetic it needs (issue 21).
//!
//! For every layer the table gives the multiply-adds a step needs (a distance term
//! `(w - x)^2` added to a sum, or an update `w += r (x - w)`, counts as one), the time a step
//! takes, and the time those multiply-adds take at this machine's own rate, measured first on
//! the same distance kernel over weights that stay in the L1 cache. Sizes are the issue's
//! benchmark: a 30 x 30 first-layer map on 12-value postures (Table 1's four joints), the
//! paper's A-SOM at the same size, a 35 x 35 phase II map on 278-value ordered vectors
//! (K_max 139 on MSR(1)), an output layer of 8 classes; radius at its floor of 1 and
//! alpha at 0.01, where training spends nearly all its steps; then one epoch of the softmax
//! readout (configs/recommended.toml's layers 4-5) at MSR(2)'s size; the last two rows are a whole
//! phase II step on one thread and on two, the map split where that is faster (its ratio is
//! still against one core's rate), and the second row is the first layer's step on two. Figures go to
//! docs/performance.md; rerun with `cargo bench -p asom-experiments --bench training`.

use std::hint::black_box;
use std::time::Instant;

use asom_model::asom::AsomTrainingStep;
use asom_model::config::{PipelineConfig, SomDistance};
use asom_model::map::{pull_towards_each, squared_distances, Grid};
use asom_model::output::OutputLayer;
use asom_model::rng::Rng;
use asom_model::softmax::{Softmax, SoftmaxParams};
use asom_model::som::{Som, SomScratch, TrainingStep};
use asom_synth::{dataset, SynthConfig};

/// Mean seconds per call of `step`, the best of five runs of about 0.3 s each.
fn seconds_per_step(mut step: impl FnMut(usize)) -> f64 {
    let mut calls = 1usize;
    loop {
        let start = Instant::now();
        for i in 0..calls {
            step(i);
        }
        if start.elapsed().as_secs_f64() > 0.05 {
            break;
        }
        calls *= 2;
    }
    let calls = calls * 6;
    (0..5)
        .map(|_| {
            let start = Instant::now();
            for i in 0..calls {
                step(i);
            }
            start.elapsed().as_secs_f64() / calls as f64
        })
        .fold(f64::INFINITY, f64::min)
}

fn random(n: usize, rng: &mut Rng) -> Vec<f32> {
    (0..n).map(|_| rng.next_f32()).collect()
}

/// The neurons eq. 7 moves around a central winner at radius `rho` and rate `alpha`.
fn moved_neurons(grid: Grid, dim: usize, alpha: f32, rho: f32) -> usize {
    let (mut rows, mut cols) = (Vec::new(), Vec::new());
    grid.neighbourhood(grid.neurons() / 2 + grid.cols / 2, rho, &mut rows, &mut cols);
    let mut weights = vec![0.0; grid.neurons() * dim];
    let mut moved = 0;
    pull_towards_each(&mut weights, &vec![1.0; dim], alpha, &rows, &cols, |_, _| moved += 1);
    moved
}

/// Phase II's loop as `asom train` runs it, on `threads` threads.
fn layer_and_output(layer: &mut Som, output: &mut OutputLayer, vectors: &[Vec<f32>], labels: &[usize], steps: &[TrainingStep], threads: usize) {
    layer.train_with_activity(vectors, steps, threads, |t, activity| {
        let norm = activity.iter().map(|a| a * a).sum::<f32>().sqrt();
        activity.iter_mut().for_each(|a| *a /= norm);
        output.train_step(activity, labels[steps[t].input], 0.35);
    });
}

struct Row {
    layer: &'static str,
    multiply_adds: f64,
    seconds: f64,
}

fn main() {
    // Criterion's harness flags (`--bench`) are accepted and ignored.
    let mut rng = Rng::new(1);
    let (alpha, rho) = (0.01f32, 1.0f32);

    // The machine's rate: the distance kernel on weights that stay in L1.
    let (l1_neurons, l1_dim) = (64, 48);
    let (w, x) = (random(l1_neurons * l1_dim, &mut rng), random(l1_dim, &mut rng));
    let mut out = vec![0.0; l1_neurons];
    let kernel = seconds_per_step(|_| {
        squared_distances(black_box(&w), black_box(&x), &mut out);
        black_box(out[0]);
    });
    let rate = (l1_neurons * l1_dim) as f64 / kernel;
    println!("machine rate: {:.2} multiply-adds per ns (distance kernel, {l1_neurons} x {l1_dim} weights in L1)", rate / 1e9);

    let mut rows = Vec::new();

    // Phase I of the SOM architecture: the first-layer SOM.
    let grid = Grid::new(30, 30);
    let mut first = Som::new(grid, 12, 1e6, 10.0, SomDistance::SquaredEuclidean, &mut rng).training();
    let inputs: Vec<Vec<f32>> = (0..512).map(|_| random(12, &mut rng)).collect();
    let seconds = seconds_per_step(|i| {
        black_box(first.train_step(&inputs[i % inputs.len()], alpha, rho));
    });
    let moved = moved_neurons(grid, 12, alpha, rho);
    let first_multiply_adds = (900 * 12 + moved * 12) as f64;
    rows.push(Row { layer: "first-layer SOM 30 x 30, 12 values (SOM architecture, phase I)", multiply_adds: first_multiply_adds, seconds });
    // The same steps as `asom train` runs them on two cores (`SomTraining::train_steps`:
    // chunks of 2,048 steps, the rows split unless one thread was faster; 65,536 steps = 32
    // chunks, one of them timed on one thread).
    let steps: Vec<TrainingStep> = (0..65_536).map(|i| TrainingStep { input: i % inputs.len(), alpha, rho }).collect();
    let seconds = (0..5)
        .map(|_| {
            let start = Instant::now();
            first.train_steps(&inputs, &steps, 2);
            start.elapsed().as_secs_f64() / steps.len() as f64
        })
        .fold(f64::INFINITY, f64::min);
    rows.push(Row { layer: "first-layer SOM, two threads (the rows split where faster)", multiply_adds: first_multiply_adds, seconds });

    // Phase I of the A-SOM architecture: Table 1's A-SOM, trained briefly on synthetic actions
    // so that its fed-back activity is as sparse as a trained map's.
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    let mut config = PipelineConfig::default();
    config.asom.epochs = 4;
    config.som.epochs = 2;
    let pipeline = config.fit(&data, 1, &mut |_| {}).expect("synthetic actions fit");
    let mut asom = pipeline.asom().expect("A-SOM architecture").clone();
    let frames: Vec<Vec<f32>> = data.sequences.iter().flat_map(|s| pipeline.preprocessor().encode(&s.sequence).expect("encodes")).collect();
    let mut state = asom.start();
    let seconds = seconds_per_step(|i| {
        if i % 40 == 0 {
            state.reset();
        }
        black_box(asom.train_step(&mut state, &frames[i % frames.len()], alpha, rho, 0.35));
    });
    // How many entries a step feeds back, over one pass of the frames.
    let mut state = asom.start();
    let mut entries = 0usize;
    for (i, f) in frames.iter().enumerate() {
        if i % 40 == 0 {
            state.reset();
        }
        entries += state.feedback.len();
        asom.train_step(&mut state, f, alpha, rho, 0.35);
    }
    let k = entries as f64 / frames.len() as f64;
    println!("A-SOM: {k:.1} fed-back entries per training step");
    let asom_multiply_adds = (900 * 12 + moved * 12) as f64 + 2.0 * k * 900.0;
    rows.push(Row { layer: "A-SOM 30 x 30, 12 native values + feedback (eqs. 2-8)", multiply_adds: asom_multiply_adds, seconds });
    // The same steps as `asom train` runs them on two cores (`AsomTraining::train_steps`:
    // chunks of 2,048 steps, the rows split unless one thread was faster; 65,536 steps = 32
    // chunks, one of them timed on one thread), in sequences of 40 frames.
    let steps: Vec<AsomTrainingStep> = (0..65_536)
        .map(|i| AsomTrainingStep { input: i % frames.len(), alpha, rho, beta: 0.35, starts_sequence: i % 40 == 0, ends_sequence: i % 40 == 39 })
        .collect();
    let mut training = asom.clone().training();
    let seconds = (0..5)
        .map(|_| {
            let start = Instant::now();
            training.train_steps(&frames, &steps, 2);
            start.elapsed().as_secs_f64() / steps.len() as f64
        })
        .fold(f64::INFINITY, f64::min);
    rows.push(Row { layer: "A-SOM, two threads (the rows split where faster)", multiply_adds: asom_multiply_adds, seconds });

    // Phase II: the SOM layer, one pass over its weights per step.
    let grid = Grid::new(35, 35);
    let mut layer = Som::new(grid, 278, 1e3, 10.0, SomDistance::SquaredEuclidean, &mut rng);
    let vectors: Vec<Vec<f32>> = (0..213).map(|_| random(278, &mut rng)).collect();
    let mut activity = vec![0.0; grid.neurons()];
    let mut scratch = SomScratch::default();
    let seconds = seconds_per_step(|i| {
        black_box(layer.train_step_with_activity(&vectors[i % vectors.len()], alpha, rho, &mut scratch, &mut activity));
    });
    let moved = moved_neurons(grid, 278, alpha, rho);
    let som_layer_multiply_adds = (1225 * 278 + 2 * moved * 278) as f64;
    rows.push(Row { layer: "SOM layer 35 x 35, 278 values, with its activity (phase II)", multiply_adds: som_layer_multiply_adds, seconds });

    // Phase II: the output layer (eqs. 9-10 and the renormalisation).
    let mut output = OutputLayer::new(8, 1225, &mut rng);
    let activities: Vec<Vec<f32>> = (0..64).map(|_| random(1225, &mut rng)).collect();
    let seconds = seconds_per_step(|i| output.train_step(&activities[i % activities.len()], i % 8, 0.35));
    let output_multiply_adds = (5 * 8 * 1225 + 1225) as f64;
    rows.push(Row { layer: "output layer, 8 classes x 1,225 inputs (phase II)", multiply_adds: output_multiply_adds, seconds });

    // The softmax readout of configs/recommended.toml (`output.classifier = "softmax"`): one
    // epoch of its full-batch gradient descent, at MSR(2)'s size (291 training sequences, 20
    // classes, 2,166-number ordered vectors: a path of 10 postures of 57 values and a
    // spectrum of 7 parts x 4 coefficients x 57). An epoch computes one loss and gradient:
    // 2 x 291 x 20 x 2,166 multiply-adds (the logits and the gradient).
    let (n, classes, dim) = (291, 20, 2166);
    let ordered: Vec<Vec<f32>> = (0..n).map(|_| random(dim, &mut rng)).collect();
    let actions: Vec<usize> = (0..n).map(|i| i % classes).collect();
    // A fit's standardisation and first loss cost as much as an epoch or two: the epoch's
    // cost is the difference between fits of 10 and of 40 epochs.
    let fit_seconds = |epochs: usize| {
        (0..3)
            .map(|_| {
                let start = Instant::now();
                black_box(Softmax::fit(&ordered, &actions, classes, SoftmaxParams { epochs, rate: 0.5, l2: 1e-2 }, &mut |_| {}));
                start.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let seconds = (fit_seconds(40) - fit_seconds(10)) / 30.0;
    let per_epoch = (2 * n * classes * dim) as f64;
    rows.push(Row { layer: "softmax readout, one epoch, 291 vectors x 20 classes x 2,166 inputs", multiply_adds: per_epoch, seconds });

    // A whole phase II step (the SOM layer, then the output layer on its activity) on one
    // thread, and on two as `asom train` runs it (`Som::train_with_activity`: chunks of 256
    // steps, split unless one thread was faster; 8,192 steps = 32 chunks, one of them timed
    // on one thread).
    let multiply_adds = som_layer_multiply_adds + output_multiply_adds;
    let labels: Vec<usize> = (0..vectors.len()).map(|i| i % 8).collect();
    let steps: Vec<TrainingStep> = (0..8192).map(|i| TrainingStep { input: (i * 37) % vectors.len(), alpha, rho }).collect();
    for (threads, name) in [(1, "phase II step, SOM layer + output layer, one thread"), (2, "phase II step, two threads (the map split where faster)")] {
        let seconds = (0..5)
            .map(|_| {
                let start = Instant::now();
                layer_and_output(&mut layer, &mut output, &vectors, &labels, &steps, threads);
                start.elapsed().as_secs_f64() / steps.len() as f64
            })
            .fold(f64::INFINITY, f64::min);
        rows.push(Row { layer: name, multiply_adds, seconds });
    }

    println!("| layer, one training step | multiply-adds | us per step | us at the machine rate | ratio |");
    println!("|---|---|---|---|---|");
    for row in &rows {
        let bound = row.multiply_adds / rate;
        println!(
            "| {} | {:.0} | {:.2} | {:.2} | {:.1} |",
            row.layer,
            row.multiply_adds,
            row.seconds * 1e6,
            bound * 1e6,
            row.seconds / bound
        );
    }
}
