//! `asom eval --continuous` and `asom streams`: continuous test streams, scored or written.

use std::path::PathBuf;

use anyhow::{Context, Result};
use asom_data::select::DataArgs;
use asom_model::metrics::{ContinuousEvaluation, StreamDecisions};
use asom_model::{ContinuousDataset, Pipeline};
use clap::Args;

use super::train::EvalArgs;

/// How continuous streams are read: `asom eval --continuous` and `asom calibrate`.
#[derive(Args, Clone, Debug)]
pub struct ReadingArgs {
    /// Continuous streams: frames an action is assumed to last, as the recognizer's --horizon
    /// (default: the model's mean training length).
    #[arg(long)]
    pub horizon: Option<u32>,
    /// Continuous streams: a TOML file with a [segment] table changing the model's
    /// continuous-stream settings (e.g. `onset = 0.7`), to choose them on validation streams
    /// without refitting; the recognizer takes the same file (`asom calibrate` keeps them in
    /// the model it writes).
    #[arg(long, value_name = "FILE")]
    pub segment_config: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct StreamsArgs {
    /// Where to write the streams (JSON Lines, docs/data-formats.md).
    #[arg(long, short)]
    pub out: PathBuf,
    #[command(flatten)]
    pub data: DataArgs,
}

/// Writes the continuous test streams the data flags select, so that anyone can regenerate
/// them from the datasets and score or replay them.
pub fn streams(args: &StreamsArgs) -> Result<()> {
    let data = args.data.continuous_test()?;
    let file = std::fs::File::create(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let mut out = std::io::BufWriter::new(file);
    asom_data::generic::write_continuous_jsonl(&data, &mut out).with_context(|| format!("writing {}", args.out.display()))?;
    std::io::Write::flush(&mut out).with_context(|| format!("writing {}", args.out.display()))?;
    let frames: usize = data.streams.iter().map(|s| s.frames.len()).sum();
    let actions: usize = data.streams.iter().map(|s| s.true_segments().len()).sum();
    println!("wrote {} ({} streams, {frames} frames, {actions} actions)", args.out.display(), data.streams.len());
    Ok(())
}

/// The streams' labels as indices of the model's classes; actions the model does not know get
/// indices past its classes, so that no answer can be right for them.
fn in_model_classes(mut data: ContinuousDataset, model: &Pipeline) -> ContinuousDataset {
    let known = model.class_names();
    let mut unknown: Vec<String> = Vec::new();
    let map: Vec<usize> = data
        .class_names
        .iter()
        .map(|name| match known.iter().position(|k| k == name) {
            Some(i) => i,
            None => {
                unknown.push(name.clone());
                known.len() + unknown.len() - 1
            }
        })
        .collect();
    if !unknown.is_empty() {
        tracing::warn!(actions = ?unknown, "the streams hold actions the model was not trained on: they can only be answered \"unknown\" or \"no action\"");
    }
    for stream in &mut data.streams {
        for label in stream.labels.iter_mut().flatten() {
            *label = map[*label];
        }
    }
    data.class_names = known.iter().cloned().chain(unknown).collect();
    data
}

/// The model with the continuous-stream settings of a `--segment-config` file, if one is given.
pub fn with_segment_config(model: &Pipeline, file: Option<&std::path::Path>) -> Result<Option<Pipeline>> {
    let Some(path) = file else { return Ok(None) };
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(Some(model.with_segment_overrides(&text).with_context(|| format!("in {}", path.display()))?))
}

/// The continuous streams the data flags select, in the model's classes and layout, each read
/// frame by frame as the recognizer reads a stream without marks; and the horizon used.
pub(super) fn read_streams(model: &Pipeline, data: &DataArgs, horizon: Option<u32>, cut_by_truth: bool) -> Result<(ContinuousDataset, Vec<StreamDecisions>, usize)> {
    anyhow::ensure!(horizon != Some(0), "--horizon must be at least 1");
    let (data, mapping) = in_model_classes(data.continuous_test()?, model).in_layout_of(model)?;
    if let Some(mapping) = &mapping {
        super::say_mapping(mapping, model.preprocessor().layout());
    }
    let horizon = horizon.map_or_else(|| model.mean_training_frames().round().max(1.0) as usize, |h| h as usize);
    let read = if cut_by_truth { asom_model::segment::read_stream_cut_by_truth } else { asom_model::segment::read_stream };
    let decisions = asom_experiments::parallel::map(&data.streams, |s| read(model, s, horizon));
    Ok((data, decisions, horizon))
}

pub fn eval(args: &EvalArgs, model: &Pipeline) -> Result<()> {
    let tuned = with_segment_config(model, args.reading.segment_config.as_deref())?;
    let model = tuned.as_ref().unwrap_or(model);
    anyhow::ensure!(args.simulated == [0], "--simulated does not apply to --continuous: predictions simulate up to --horizon");
    let (data, decisions, horizon) = read_streams(model, &args.data, args.reading.horizon, args.cut_by_truth)?;
    if let Some(path) = &args.decisions {
        write_decisions(path, &data, &decisions)?;
    }
    let (evaluation, counts) = ContinuousEvaluation::from_streams(&decisions);
    if args.json {
        return super::print_json(&evaluation);
    }
    println!(
        "{}: {} streams, {} frames ({} inside actions), {} true actions, {} found ({} matched), horizon {horizon} frames",
        data.name, counts.streams, counts.frames, counts.action_frames, counts.true_segments, counts.found_segments, counts.matched_segments
    );
    println!("frame accuracy          {:6.2} %", 100.0 * evaluation.frame_accuracy);
    println!("background false alarm  {:6.2} %", 100.0 * evaluation.background_false_alarm);
    println!("segment F1              {:6.3}", evaluation.segment_f1);
    println!("observed at first right {:6.1} % of the action (mean)", 100.0 * evaluation.observed_at_first_correct);
    let early: Vec<String> = evaluation.early_accuracy.iter().map(|(p, a)| format!("{p} %: {:.1}", 100.0 * a)).collect();
    println!("early accuracy          {}", early.join(", "));
    if let Some(line) = open_set_line(&decisions, model.class_names().len()) {
        println!("{line}");
    }
    println!("{}", confidence_line(model, &asom_model::calibration::reliability(&asom_model::calibration::scored(&decisions))));
    Ok(())
}

/// How the answers' confidences went with their rightness (not among the five scores).
pub(super) fn confidence_line(model: &Pipeline, r: &asom_model::calibration::Reliability) -> String {
    let head = format!("confidence of {} answers ({:.1} % right): AUROC {:.3}", r.answers, 100.0 * r.accuracy, r.auroc);
    match model.calibration() {
        Some(_) => format!("{head}, calibration error {:.3}, Brier {:.3} (calibrated probabilities)", r.ece, r.brier),
        None => format!("{head} (margins: calibrate the model for probabilities, asom calibrate)"),
    }
}

/// For streams holding actions the model was not trained on (labels from `known` on): how
/// often it asserted one of its own actions on their frames (not among the five scores,
/// which are defined on the labelled actions).
fn open_set_line(decisions: &[StreamDecisions], known: usize) -> Option<String> {
    let (mut frames, mut asserted) = (0usize, 0usize);
    for d in decisions {
        for (truth, answer) in d.truth.iter().zip(&d.asserted) {
            if truth.is_some_and(|t| t >= known) {
                frames += 1;
                asserted += usize::from(answer.is_some());
            }
        }
    }
    (frames > 0).then(|| format!("actions it does not know: {frames} frames, one of its own asserted on {:.1} %", 100.0 * asserted as f64 / frames as f64))
}

/// Every frame's answer (`asserted`: class index or null; `named`: the class even when it
/// was unknown; its `confidence`) and every segment found, as JSON Lines: what the
/// recognizer must decide on the same frames.
fn write_decisions(path: &std::path::Path, data: &ContinuousDataset, decisions: &[StreamDecisions]) -> Result<()> {
    let mut text = String::new();
    for (stream, d) in data.streams.iter().zip(decisions) {
        for (frame, ((truth, asserted), answer)) in d.truth.iter().zip(&d.asserted).zip(&d.answers).enumerate() {
            // `named`: the class answered, asserted or unknown; `confidence` the model's.
            let (named, confidence) = answer.map_or((None, None), |a| (Some(a.class), Some(a.confidence)));
            let line = serde_json::json!({ "stream": stream.id, "frame": frame, "truth": truth, "asserted": asserted, "named": named, "confidence": confidence });
            text.push_str(&line.to_string());
            text.push('\n');
        }
        for &(first, end, asserted) in &d.segments {
            text.push_str(&serde_json::json!({ "stream": stream.id, "segment": [first, end], "final": asserted }).to_string());
            text.push('\n');
        }
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}
