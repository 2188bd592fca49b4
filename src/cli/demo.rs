//! `asom demo`: the main job on an embedded default. Trains (or reuses) the A-SOM architecture
//! and the SOM baseline on the built-in synthetic actions, scores both on held-out subjects,
//! predicts the intended action with part of each test sequence internally simulated, and
//! checks that the saved model file reloads to the same decisions. Then the live part: the
//! recognizer, a synthetic capture ingest and a watch start as real processes on loopback
//! (iceoryx2 between ingest and recognizer, Zenoh to the watch), stream new subjects'
//! actions, show the predictions as they come, and shut down cleanly. With `--dashboard` the
//! streams go on, watched in the web dashboard, until interrupted.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{ensure, Context, Result};
use asom_model::config::Architecture;
use asom_model::metrics::Evaluation;
use asom_model::Pipeline;
use clap::Args;
use indicatif::MultiProgress;
use serde::Serialize;
use tracing::info;

use asom_data::protocol;

use asom_data::select::SyntheticArgs;
use super::train::{evaluate_parallel, fit_with_progress};

/// The demo's built-in pipeline config.
pub const DEMO_CONFIG: &str = include_str!("../../configs/demo.toml");

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Pipeline config (TOML) instead of the built-in configs/demo.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seed of the weight initialisation and the training order.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Folder for the trained model file.
    #[arg(long, default_value = "out/demo")]
    pub out_dir: PathBuf,
    #[command(flatten)]
    pub synthetic: SyntheticArgs,
    /// Subjects with an id above this are held out for testing.
    #[arg(long, default_value_t = 7)]
    pub train_subjects: u32,
    /// Print the results as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Train again even if the out-dir holds models trained with the same config.
    #[arg(long)]
    pub retrain: bool,
    /// Offline part only: do not start the streaming processes.
    #[arg(long)]
    pub no_live: bool,
    /// Live part: concurrent synthetic streams.
    #[arg(long, default_value_t = 4)]
    pub streams: usize,
    /// Live part: seconds of streaming.
    #[arg(long, default_value_t = 8.0)]
    pub live_seconds: f64,
    /// Live part: the loopback TCP port of the recognizer's Zenoh endpoint.
    #[arg(long, default_value_t = 7447)]
    pub port: u16,
    /// Live part: serve the web dashboard on this address and stream until interrupted
    /// (Ctrl-C), instead of the terminal watch for --live-seconds.
    #[arg(long, value_name = "ADDRESS", num_args = 0..=1, default_missing_value = "127.0.0.1:7480")]
    pub dashboard: Option<String>,
}

#[derive(Serialize)]
struct DemoResult {
    /// Answers of the validation performers the A-SOM's confidence was calibrated on.
    calibrated_on: u32,
    training_sequences: usize,
    test_sequences: usize,
    classes: Vec<String>,
    asom: Vec<Evaluation>,
    som_baseline: Evaluation,
    model_file: String,
    model_bytes: u64,
    seconds: f64,
}

const SIMULATED_PERCENT: [u32; 6] = [0, 10, 20, 30, 40, 50];

pub fn run(args: &DemoArgs) -> Result<()> {
    let started = Instant::now();
    let config = super::read_config(args.config.as_deref(), DEMO_CONFIG)?;
    let data = asom_data::synth::dataset(&args.synthetic.config());
    let split = protocol::subjects_up_to(&data, args.train_subjects);
    let (training, test) = (data.subset(&split.train), data.subset(&split.test));
    ensure!(!training.sequences.is_empty() && !test.sequences.is_empty(), "the split leaves no training or no test subjects");
    info!(training = training.sequences.len(), test = test.sequences.len(), "synthetic actions generated");

    std::fs::create_dir_all(&args.out_dir).with_context(|| format!("creating {}", args.out_dir.display()))?;
    let model_path = args.out_dir.join("asom-synthetic.asom");
    let som_path = args.out_dir.join("som-synthetic.asom");
    let asom_config = with_architecture(&config, Architecture::Asom);
    let som_config = with_architecture(&config, Architecture::Som);
    let reusable = |path: &std::path::Path, wanted: &asom_model::PipelineConfig| -> Option<Pipeline> {
        let p = Pipeline::load(path).ok()?;
        (p.config() == wanted && p.class_names() == training.class_names.as_slice()).then_some(p)
    };
    let calibrated_before = |p: Pipeline| p.calibration().is_some().then_some(p);
    let (asom, som) = match (args.retrain, reusable(&model_path, &asom_config).and_then(calibrated_before), reusable(&som_path, &som_config)) {
        (false, Some(a), Some(s)) => {
            info!(model = %model_path.display(), "reusing the models trained with this config (--retrain to train again)");
            (a, s)
        }
        _ => {
            // The two architectures train side by side, one per core.
            let bars = MultiProgress::new();
            let (asom, som) = std::thread::scope(|scope| {
                let som = scope.spawn(|| fit_with_progress(&som_config, &training, args.seed, "SOM baseline", &bars));
                let asom = fit_with_progress(&asom_config, &training, args.seed, "A-SOM", &bars);
                (asom, som.join().expect("SOM training thread panicked"))
            });
            let (asom, som) = (asom?, som?);
            som.save(&som_path).with_context(|| format!("saving {}", som_path.display()))?;
            (calibrate(asom, &args.synthetic)?, som)
        }
    };

    let mut asom_results = Vec::new();
    for percent in SIMULATED_PERCENT {
        asom_results.push(evaluate_parallel(&asom, &test.sequences, percent as f32 / 100.0)?);
    }
    let som_result = evaluate_parallel(&som, &test.sequences, 0.0)?;

    asom.save(&model_path).with_context(|| format!("saving {}", model_path.display()))?;
    let reloaded = Pipeline::load(&model_path).with_context(|| format!("reloading {}", model_path.display()))?;
    let again = evaluate_parallel(&reloaded, &test.sequences, 0.0)?;
    ensure!(again == asom_results[0], "the reloaded model decides differently from the trained one");
    let model_bytes = std::fs::metadata(&model_path)?.len();

    let result = DemoResult {
        calibrated_on: asom.calibration().map_or(0, |c| c.fitted_on().0),
        training_sequences: training.sequences.len(),
        test_sequences: test.sequences.len(),
        classes: training.class_names.clone(),
        asom: asom_results,
        som_baseline: som_result,
        model_file: model_path.display().to_string(),
        model_bytes,
        seconds: started.elapsed().as_secs_f64(),
    };
    if args.json {
        super::print_json(&result)?;
    } else {
        print_report(&result);
    }
    if args.no_live {
        return Ok(());
    }
    super::live::run(&super::live::LivePlan {
        model: model_path,
        out_dir: args.out_dir.clone(),
        streams: args.streams,
        seconds: args.live_seconds,
        port: args.port,
        synthetic: args.synthetic.clone(),
        quiet: args.json,
        dashboard: args.dashboard.clone(),
    })
}

/// The A-SOM model with its confidence calibrated on continuous performers of three subjects
/// past the dataset's (validation people: neither trained on nor streamed live), so the
/// live part's confidences are probabilities.
fn calibrate(model: Pipeline, synthetic: &SyntheticArgs) -> Result<Pipeline> {
    let config = synthetic.config();
    let subjects: Vec<u32> = (config.subjects + 1..=config.subjects + VALIDATION_SUBJECTS).collect();
    let config = asom_data::synth::SynthConfig { subjects: config.subjects + VALIDATION_SUBJECTS, ..config };
    let streams = asom_data::synth::continuous::dataset(&config, &Default::default(), &subjects, 2);
    ensure!(streams.class_names == model.class_names(), "the validation performers' actions are not the model's");
    let horizon = model.mean_training_frames().round().max(1.0) as usize;
    let decisions = asom_experiments::parallel::map(&streams.streams, |s| asom_model::segment::read_stream(&model, s, horizon));
    let calibration = asom_model::calibration::Calibration::fit(&asom_model::calibration::readings(&decisions)).context("calibrating the demo model")?;
    info!(subjects = ?subjects, answers = calibration.fitted_on().0, "confidence calibrated on validation performers");
    Ok(model.with_calibration(calibration))
}

/// Validation subjects the demo calibrates on.
const VALIDATION_SUBJECTS: u32 = 3;

fn with_architecture(base: &asom_model::PipelineConfig, architecture: Architecture) -> asom_model::PipelineConfig {
    asom_model::PipelineConfig { architecture, ..base.clone() }
}

fn print_report(r: &DemoResult) {
    println!("asom demo: {} synthetic actions ({})", r.classes.len(), r.classes.join(", "));
    println!(
        "trained on {} sequences of subjects seen in training, tested on {} sequences of new subjects\n",
        r.training_sequences, r.test_sequences
    );
    println!("recognition of whole test sequences");
    println!("  A-SOM architecture  {:6.2} %", 100.0 * r.asom[0].accuracy);
    println!("  SOM baseline        {:6.2} %\n", 100.0 * r.som_baseline.accuracy);
    println!("intended action predicted with the end of each sequence internally simulated (A-SOM)");
    for e in &r.asom {
        println!(
            "  {:>3} % simulated     {:6.2} %  ({} of {})",
            (e.simulated_fraction * 100.0).round(),
            100.0 * e.accuracy,
            e.correct,
            e.sequences
        );
    }
    println!("\nper-class recall, whole sequences (A-SOM)");
    for c in &r.asom[0].per_class {
        println!("  {:<16} {:6.2} %  ({} of {})", c.name, 100.0 * c.recall, c.correct, c.support);
    }
    if r.calibrated_on > 0 {
        println!("\nconfidence calibrated on {} answers to performers of three validation subjects: live confidences are probabilities", r.calibrated_on);
    }
    println!("\nmodel file {} ({} bytes) reloads to the same decisions; {:.1} s in all", r.model_file, r.model_bytes, r.seconds);
}
