//! `asom train`, `asom eval`, `asom info`: fit a model, score it, describe it.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use asom_model::config::{Architecture, SpectrumSteps, Summary};
use asom_model::metrics::Evaluation;
use asom_model::simulation_quality::{Continuation, SimulationQuality};
use asom_model::{Dataset, LabelledSequence, Pipeline, PipelineConfig};
use clap::{Args, ValueEnum};
use indicatif::MultiProgress;
use serde::Serialize;
use tracing::info;

use super::progress::TrainingBars;
use asom_data::select::DataArgs;

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ArchitectureArg {
    Asom,
    Som,
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Where to write the model file.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Pipeline config (TOML); missing keys take Table 1's values. `asom config` prints one.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Overrides the config's architecture.
    #[arg(long, value_enum)]
    pub architecture: Option<ArchitectureArg>,
    /// Seed of the weight initialisation and the training order.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[command(flatten)]
    pub data: DataArgs,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// The model file to score.
    #[arg(long, short)]
    pub model: PathBuf,
    /// Percentages of each test sequence to simulate internally (A-SOM models only). The
    /// simulation's nearest-prefix baseline (`simulation_error_ratio_nearest`) continues as the
    /// nearest sequence of this split's training part: with a split other than the model's
    /// own (a validation person held out with --test-subjects alone), that part holds people
    /// the model never saw. Beside each share's accuracy: the prefix twin
    /// (`prefix_only_accuracy`, that share cut off and the rest classified alone) and the two
    /// readings' scores averaged (`simulated_with_prefix_accuracy`).
    #[arg(long, value_delimiter = ',', default_value = "0")]
    pub simulated: Vec<u32>,
    #[command(flatten)]
    pub data: DataArgs,
    /// Write every test sequence's decision as JSON Lines (sequence index, id, truth,
    /// prediction per simulated percentage, the prefix twin's and the two averaged): what a
    /// replay through the recognizer must match. With --continuous: every frame's answer and
    /// every segment found.
    #[arg(long)]
    pub decisions: Option<PathBuf>,
    /// Score continuous test streams nobody cut into sequences (a file of streams, see
    /// docs/data-formats.md; or the test subjects of a dataset played back to back): actions
    /// are found online, each predicted from its own onset, "no action" between them.
    #[arg(long)]
    pub continuous: bool,
    /// With --continuous: cut the streams where their labels say instead of finding the
    /// actions (not causal): the ceiling the segmenter is measured against.
    #[arg(long, requires = "continuous")]
    pub cut_by_truth: bool,
    #[command(flatten)]
    pub reading: super::continuous::ReadingArgs,
    /// Lose joints of the test sequences on purpose, `random:SHARE` (each joint of each frame)
    /// or `burst:SHARE` (half-second runs), as a tracker does: sent at the origin with
    /// confidence 0 (docs/results.md run 14).
    #[arg(long)]
    pub dropout: Option<asom_data::dropout::Dropout>,
    /// Seed of the joints --dropout loses.
    #[arg(long, default_value_t = 1)]
    pub dropout_seed: u64,
    /// Joints with a confidence below this are filled as the recognizer's --min-confidence
    /// fills them (0: read as sent).
    #[arg(long, default_value_t = 0.0)]
    pub min_confidence: f32,
    /// Print the evaluations as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `--dropout` and `--min-confidence`: the test sequences with joints lost, then filled.
fn lose_and_fill(args: &EvalArgs, pipeline: &Pipeline, test: &mut asom_model::Dataset) -> Result<()> {
    anyhow::ensure!((0.0..=1.0).contains(&args.min_confidence), "--min-confidence {}: give a confidence in [0, 1]", args.min_confidence);
    let Some(dropout) = args.dropout else { return Ok(()) };
    let confidence = asom_data::dropout::lose_joints(&mut test.sequences, dropout, args.dropout_seed);
    let layout = pipeline.preprocessor().layout();
    let mut filled = 0;
    for (s, conf) in test.sequences.iter_mut().zip(&confidence) {
        let mut fill = asom_model::tracking::JointFill::new(layout, args.min_confidence);
        for (frame, c) in s.sequence.frames.iter_mut().zip(conf) {
            filled += fill.apply(layout, frame, c);
        }
    }
    let lost = confidence.iter().flatten().flatten().filter(|&&c| c == 0.0).count();
    eprintln!("{dropout:?}: {lost} joint positions lost, {filled} filled (--min-confidence {})", args.min_confidence);
    Ok(())
}

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// The model file to describe.
    #[arg(value_name = "MODEL", required_unless_present = "model_flag")]
    pub model: Option<PathBuf>,
    /// The same, as a flag (as every other command takes its model).
    #[arg(long = "model", value_name = "MODEL", conflicts_with = "model")]
    pub model_flag: Option<PathBuf>,
    /// Print as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Fits a pipeline with a progress bar and a log line.
pub fn fit_with_progress(config: &PipelineConfig, data: &Dataset, seed: u64, label: &str, bars: &MultiProgress) -> Result<Pipeline> {
    let started = Instant::now();
    let mut bars = TrainingBars::new(label, bars);
    // Phase II's readouts train side by side on every core (the same model on any number).
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let pipeline = config.fit_on_threads(data, seed, threads, &mut |p| bars.update(p)).with_context(|| format!("training {label}"))?;
    drop(bars);
    info!(
        model = label,
        sequences = data.sequences.len(),
        frames = data.frame_count(),
        k_max = pipeline.k_max(),
        seconds = started.elapsed().as_secs_f64(),
        "trained"
    );
    Ok(pipeline)
}

/// Scores a pipeline on every sequence, spread over the machine's cores.
pub fn evaluate_parallel(pipeline: &Pipeline, sequences: &[LabelledSequence], fraction: f32) -> Result<Evaluation> {
    Ok(asom_experiments::parallel::evaluate(pipeline, sequences, fraction)?)
}

#[derive(Serialize)]
struct TrainSummary {
    model: String,
    architecture: String,
    seed: u64,
    training_sequences: usize,
    k_max: usize,
    training_accuracy: f64,
    seconds: f64,
}

pub fn train(args: &TrainArgs) -> Result<()> {
    let mut config = super::read_config(args.config.as_deref(), "")?;
    if let Some(a) = args.architecture {
        config.architecture = match a {
            ArchitectureArg::Asom => Architecture::Asom,
            ArchitectureArg::Som => Architecture::Som,
        };
    }
    let (training, _) = args.data.train_test()?;
    let started = Instant::now();
    let pipeline = fit_with_progress(&config, &training, args.seed, "model", &MultiProgress::new())?;
    pipeline.save(&args.out).with_context(|| format!("saving the model to {}", args.out.display()))?;
    let accuracy = evaluate_parallel(&pipeline, &training.sequences, 0.0)?.accuracy;
    let summary = TrainSummary {
        model: args.out.display().to_string(),
        architecture: format!("{:?}", config.architecture).to_lowercase(),
        seed: args.seed,
        training_sequences: training.sequences.len(),
        k_max: pipeline.k_max(),
        training_accuracy: accuracy,
        seconds: started.elapsed().as_secs_f64(),
    };
    if args.json {
        super::print_json(&summary)
    } else {
        println!(
            "wrote {} ({} architecture, seed {}, {} training sequences, K_max {}, training accuracy {:.2} %, {:.1} s)",
            summary.model, summary.architecture, summary.seed, summary.training_sequences, summary.k_max,
            100.0 * accuracy, summary.seconds
        );
        Ok(())
    }
}

pub fn eval(args: &EvalArgs) -> Result<()> {
    let pipeline = Pipeline::load(&args.model).with_context(|| format!("loading {}", args.model.display()))?;
    if args.continuous {
        return super::continuous::eval(args, &pipeline);
    }
    let (training, test) = args.data.train_test()?;
    anyhow::ensure!(!test.sequences.is_empty(), "the split leaves no test sequence");
    let (mut test, mapping) = test.in_model_terms(&pipeline)?;
    if let Some(mapping) = &mapping {
        super::say_mapping(mapping, pipeline.preprocessor().layout());
    }
    lose_and_fill(args, &pipeline, &mut test)?;
    // The training part is only the simulation-quality baseline's (its nearest prefixes).
    let (training, _) = training.in_layout_of(&pipeline)?;
    let (results, per_share) = evaluate_shares(&pipeline, &args.simulated, &training.sequences, &test.sequences)?;
    if let Some(path) = &args.decisions {
        write_decisions(path, &test.sequences, &per_share)?;
    }
    if args.json {
        return super::print_json(&results);
    }
    println!("{} test sequences from {}", test.sequences.len(), test.name);
    print_evaluation(&pipeline, &results);
    if pipeline.calibration().is_some() {
        let r = super::calibrate::marked_reliability(&pipeline, &test.sequences);
        println!("START ... END partials and finals, as published: {}", super::continuous::confidence_line(&pipeline, &r));
    }
    Ok(())
}

/// One `--simulated` share's decisions, (true, predicted) per test sequence: the simulation,
/// its prefix twin, and both readings averaged.
struct ShareDecisions {
    percent: u32,
    simulated: Vec<(usize, usize)>,
    prefix_only: Vec<(usize, usize)>,
    together: Vec<(usize, usize)>,
}

/// Every `--simulated` share evaluated on the test sequences.
fn evaluate_shares(
    pipeline: &Pipeline,
    percents: &[u32],
    training: &[LabelledSequence],
    test: &[LabelledSequence],
) -> Result<(Vec<EvalEntry>, Vec<ShareDecisions>)> {
    let mut results = Vec::new();
    let mut per_share = Vec::new();
    for &percent in percents {
        anyhow::ensure!(percent <= 100, "--simulated {percent}: a percentage is at most 100");
        let fraction = percent as f32 / 100.0;
        let [simulated, prefix_only, together] = asom_experiments::parallel::decide_simulated_and_twin(pipeline, test, fraction)?;
        let accuracy_of = |d: &[(usize, usize)]| Evaluation::from_decisions(pipeline.class_names(), d, fraction).accuracy;
        let simulation = simulation_quality(pipeline, training, test, fraction)?;
        results.push(EvalEntry {
            evaluation: Evaluation::from_decisions(pipeline.class_names(), &simulated, fraction),
            prefix_only_accuracy: accuracy_of(&prefix_only),
            simulated_with_prefix_accuracy: accuracy_of(&together),
            simulation_error_ratio: simulation.as_ref().map(|q| q.simulation_error_ratio),
            simulation_error_ratio_nearest: simulation.as_ref().and_then(|q| q.simulation_error_ratio_nearest),
            simulation,
        });
        per_share.push(ShareDecisions { percent, simulated, prefix_only, together });
    }
    Ok((results, per_share))
}

/// `--decisions`: one JSON line per test sequence, its predicted class at every share.
fn write_decisions(path: &std::path::Path, test: &[LabelledSequence], per_share: &[ShareDecisions]) -> Result<()> {
    let by_share = |index: usize, pick: fn(&ShareDecisions) -> &[(usize, usize)]| -> serde_json::Map<String, serde_json::Value> {
        per_share.iter().map(|d| (d.percent.to_string(), pick(d)[index].1.into())).collect()
    };
    let mut text = String::new();
    for (index, s) in test.iter().enumerate() {
        let line = serde_json::json!({
            "index": index, "sequence": s.sequence.id, "label": s.label,
            "predicted": by_share(index, |d| &d.simulated),
            "prefix_only": by_share(index, |d| &d.prefix_only),
            "simulated_with_prefix": by_share(index, |d| &d.together),
        });
        text.push_str(&line.to_string());
        text.push('\n');
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// The human-readable report of `asom eval`: a line per share, and what was imagined.
fn print_evaluation(pipeline: &Pipeline, results: &[EvalEntry]) {
    for entry in results {
        let e = &entry.evaluation;
        let percent = (e.simulated_fraction * 100.0).round();
        print!("simulated {percent:>3} %: accuracy {:6.2} % ({} of {})", 100.0 * e.accuracy, e.correct, e.sequences);
        if percent > 0.0 {
            print!("; that share cut off, the rest alone: {:6.2} %", 100.0 * entry.prefix_only_accuracy);
            print!("; both readings averaged: {:6.2} %", 100.0 * entry.simulated_with_prefix_accuracy);
        }
        println!();
        if let Some(q) = &entry.simulation {
            let nearest = q.simulation_error_ratio_nearest.map_or(String::new(), |r| format!(", {r:.2} of the nearest training prefix's continuation"));
            println!(
                "    simulated postures: aligned error {:.3}, {:.2} of holding the last posture's{nearest}; {:.1} distinct winners imagined, {:.1} observed",
                q.simulated_error, q.simulation_error_ratio, q.distinct_simulated_winners, q.distinct_real_winners
            );
        }
    }
    if pipeline.prefix_readout_shares().is_empty() && results.iter().any(|e| e.evaluation.simulated_fraction > 0.0) {
        println!("(the model has no prefix readouts, som.prefix_readouts: its whole-sequence readout read the prefixes)");
    }
}

/// One `--simulated` share's evaluation, with its prefix twin.
#[derive(Serialize)]
struct EvalEntry {
    #[serde(flatten)]
    evaluation: Evaluation,
    /// The same share cut off instead of simulated, the observed part classified by the
    /// prefix readouts (`som.prefix_readouts`; the whole-sequence readout when there are none).
    prefix_only_accuracy: f64,
    /// The scores of the simulation and of its prefix twin averaged
    /// (`Pipeline::predict_simulated_with_prefix`): what imagining adds to the observed part.
    /// The accuracy itself with nothing simulated.
    simulated_with_prefix_accuracy: f64,
    /// Aligned posture error of the simulated continuation over holding the last posture's
    /// (A-SOM models, a share above 0).
    simulation_error_ratio: Option<f64>,
    /// ... over the continuation of the nearest training prefix (when there is a training
    /// split).
    simulation_error_ratio_nearest: Option<f64>,
    /// Everything measured about the simulated continuations.
    simulation: Option<SimulationQuality>,
}

/// How well the A-SOM imagines the cut-off part of each test sequence (None for the SOM
/// baseline and for nothing simulated). The training sequences, cut alike, are the
/// nearest-prefix baseline.
fn simulation_quality(pipeline: &Pipeline, training: &[LabelledSequence], test: &[LabelledSequence], fraction: f32) -> Result<Option<SimulationQuality>> {
    let Some(asom) = pipeline.asom() else { return Ok(None) };
    if fraction == 0.0 {
        return Ok(None);
    }
    let cut = |sequences: &[LabelledSequence]| -> Result<Vec<Continuation>> {
        asom_experiments::parallel::map(sequences, |s| pipeline.continuation(s, fraction).with_context(|| format!("simulating {}", s.sequence.id)))
            .into_iter()
            .collect()
    };
    let (test, training) = (cut(test)?, cut(training)?);
    Ok(Some(SimulationQuality::measure(&test, &training, asom.native_weights(), asom.native_dim(), fraction)))
}

#[derive(Serialize)]
struct ModelInfo {
    architecture: String,
    layout: String,
    joints: usize,
    selected_joints: Vec<String>,
    classes: Vec<String>,
    first_layer: String,
    k_max: usize,
    /// Where layer 3's path places an activation: "grid" or "posture".
    embedding: String,
    /// How layer 3 summarises the placed trajectory: "path" (eqs. 16-20), "spectrum" or
    /// "path-and-spectrum".
    summary: String,
    /// Fourier coefficients per part of the spectrum (0 with the path alone).
    spectrum_coefficients: usize,
    /// What the spectrum is taken of: "frames" or "placed" ("" with the path alone).
    spectrum_steps: String,
    /// The simulated share each readout (SOM layer + output layer) was trained on; 0 is the
    /// paper's, trained on observed trajectories.
    readout_shares: Vec<f32>,
    /// The share each prefix readout was trained with cut off (`som.prefix_readouts`).
    prefix_readout_shares: Vec<f32>,
    /// What a prediction's confidence is: "probability" (calibrated) or "margin".
    confidence: String,
    /// How many models vote (`ensemble.members`; 1: one model).
    members: usize,
    /// Up to how many observed frames a reading is named by its departure (`departure.frames`;
    /// 0: the maps name every reading).
    departure_frames: usize,
    /// Copies of each training sequence the model was also trained on (`augment.copies`).
    augment_copies: usize,
    /// Validation answers the calibration was fitted on, and how many were right.
    calibrated_on: Option<(u32, u32)>,
    config_toml: String,
}

/// A config setting's value as a config file spells it (its serde name).
fn setting_name(value: &impl Serialize) -> String {
    serde_json::to_value(value).ok().and_then(|v| v.as_str().map(str::to_owned)).unwrap_or_default()
}

pub fn info(args: &InfoArgs) -> Result<()> {
    let path = args.model.as_ref().or(args.model_flag.as_ref()).context("name the model file: asom info MODEL")?;
    let p = Pipeline::load(path).with_context(|| format!("loading {}", path.display()))?;
    let info = ModelInfo::of(&p);
    if args.json {
        return super::print_json(&info);
    }
    info.print(p.config());
    Ok(())
}

impl ModelInfo {
    fn of(p: &Pipeline) -> Self {
        let layout = p.preprocessor().layout();
        let grid = p.first_layer_grid();
        let first_layer = match p.config().architecture {
            Architecture::Asom => format!("A-SOM {} x {}, {} native dims", grid.rows, grid.cols, p.first_layer_dim()),
            Architecture::Som => format!("SOM {} x {}, {} dims", grid.rows, grid.cols, p.first_layer_dim()),
        };
        let ordered = &p.config().ordered;
        let has_spectrum = ordered.summary != Summary::Path;
        ModelInfo {
            architecture: setting_name(&p.config().architecture),
            layout: layout.name.clone(),
            joints: layout.joint_count(),
            selected_joints: p.preprocessor().selected_joints().iter().map(|&j| layout.joints[j].clone()).collect(),
            classes: p.class_names().to_vec(),
            first_layer,
            k_max: p.k_max(),
            embedding: setting_name(&ordered.embedding),
            summary: setting_name(&ordered.summary),
            spectrum_coefficients: if has_spectrum { ordered.spectrum_coefficients } else { 0 },
            spectrum_steps: if has_spectrum { setting_name(&ordered.spectrum_steps) } else { String::new() },
            readout_shares: p.readout_shares(),
            prefix_readout_shares: p.prefix_readout_shares(),
            confidence: if p.calibration().is_some() { "probability" } else { "margin" }.into(),
            members: p.voters().len() + 1,
            departure_frames: p.departure().map_or(0, |d| d.last_frame()),
            augment_copies: p.config().augment.copies,
            calibrated_on: p.calibration().map(|c| c.fitted_on()),
            config_toml: p.config().to_toml(),
        }
    }

    /// The human-readable `asom info`: a line per layer and setting, then the config.
    fn print(&self, config: &PipelineConfig) {
        println!("architecture  {}", self.architecture);
        println!("layout        {} ({} joints)", self.layout, self.joints);
        println!("attention     {}", self.selected_joints.join(", "));
        println!("classes       {}", self.classes.join(", "));
        println!("first layer   {}", self.first_layer);
        let path = format!("the path through K_max = {} activations placed by {}", self.k_max, self.embedding);
        let of = match config.ordered.spectrum_steps {
            SpectrumSteps::Frames => "the observed frames (simulated steps at their postures)".to_owned(),
            SpectrumSteps::Placed => format!("every step placed by {}", self.embedding),
        };
        let spectrum = format!("a Fourier pyramid, {} coefficients per part, of {of}", self.spectrum_coefficients);
        let summary = match config.ordered.summary {
            Summary::Path => path,
            Summary::Spectrum => spectrum,
            Summary::PathAndSpectrum => format!("{path}, then {spectrum}"),
        };
        println!("layer 3       {summary}");
        let shares: Vec<String> = self.readout_shares.iter().map(|s| format!("{:.0} %", s * 100.0)).collect();
        println!("readouts      {} (trained with this share simulated)", shares.join(", "));
        if !self.prefix_readout_shares.is_empty() {
            let shares: Vec<String> = self.prefix_readout_shares.iter().map(|s| format!("{:.0} %", s * 100.0)).collect();
            println!("prefix        {} (trained on prefixes with this share cut off)", shares.join(", "));
        }
        if self.members > 1 {
            println!("ensemble      {} models vote, trained alike on consecutive seeds (each answer averages their scores)", self.members);
        }
        if self.departure_frames > 0 {
            println!("departure     readings of 2 to {} frames are named by the direction of their first movement", self.departure_frames);
        }
        if self.augment_copies > 0 {
            let a = &config.augment;
            println!(
                "augment       trained on {} {} of each training sequence besides it (amplitude 1 ± {}, turned by up to {} degrees)",
                self.augment_copies,
                if self.augment_copies == 1 { "copy" } else { "copies" },
                a.amplitude,
                a.turn_degrees
            );
        }
        match self.calibrated_on {
            Some((answers, right)) => println!(
                "confidence    probability of being right (calibrated on {answers} answers of validation streams, {:.1} % of them right)",
                100.0 * right as f64 / answers.max(1) as f64
            ),
            None => println!("confidence    margin of the two best outputs (not calibrated: asom calibrate)"),
        }
        println!("\n{}", self.config_toml);
    }
}
