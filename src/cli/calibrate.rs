//! `asom calibrate`: a model's confidences made probabilities of being right, fitted on
//! validation streams of people the model was not trained on.

use std::path::PathBuf;

use anyhow::{Context, Result};
use asom_data::select::DataArgs;
use asom_model::calibration::{readings, reliability, scored, Calibration, Evidence};
use asom_model::segment::margin;
use asom_model::Pipeline;
use clap::Args;
use serde::Serialize;

use super::continuous::{confidence_line, read_streams, with_segment_config, ReadingArgs};

#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// The model file to calibrate.
    #[arg(long, short)]
    pub model: PathBuf,
    /// Where to write the calibrated model (the same model, with its calibration).
    #[arg(long, short)]
    pub out: PathBuf,
    /// Below this probability of being right, an action in progress is answered "unknown"
    /// (`segment.unknown_confidence` of the written model; 0: never).
    #[arg(long, default_value_t = 0.0)]
    pub unknown_confidence: f32,
    #[command(flatten)]
    pub reading: ReadingArgs,
    /// Fit on START ... END sequences (every frame's partial and every final, as the
    /// recognizer publishes them for marked streams) instead of continuous streams:
    /// calibrate in the mode you deploy (docs/results.md run 15).
    #[arg(long)]
    pub marked: bool,
    /// The validation streams: the test side of these flags (as `asom eval --continuous`
    /// reads them), which must hold people the model was not trained on, e.g. `--dataset msr2
    /// --test-subjects 9` for a model trained on subjects 1, 3, 5, 7.
    #[command(flatten)]
    pub data: DataArgs,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

/// What `asom calibrate --json` prints.
#[derive(Serialize)]
struct CalibrationSummary {
    model: String,
    /// Answered frames of the validation streams it was fitted on, and the share right.
    readings: usize,
    accuracy: f64,
    /// Logistic coefficients of margin, its logarithm, best activity, observed share, its
    /// hinges at 0.25, 0.5 and 1.0, then the intercept.
    coefficients: Vec<f32>,
    /// Blocks of the isotonic map from the logistic score to the probability.
    isotonic_steps: usize,
    /// On the validation streams themselves (in-sample): how well the margin alone ranked the
    /// answers, and how well the calibrated probability ranks and matches them.
    margin_auroc: f64,
    auroc: f64,
    calibration_error: f64,
    brier: f64,
    unknown_confidence: f32,
}

pub fn calibrate(args: &CalibrateArgs) -> Result<()> {
    let loaded = Pipeline::load(&args.model).with_context(|| format!("loading {}", args.model.display()))?;
    let tuned = with_segment_config(&loaded, args.reading.segment_config.as_deref())?;
    // Read with the margin as confidence, so that what is fitted does not depend on an
    // earlier calibration.
    let model = tuned.unwrap_or(loaded);
    let uncalibrated = model.without_calibration();
    let (read, fitted_on, margins) = if args.marked { validation_sequences(&uncalibrated, args)? } else { validation_streams(&uncalibrated, args)? };
    let calibration = Calibration::fit(&fitted_on).with_context(|| format!("calibrating on {read}"))?;
    let calibrated = uncalibrated.with_calibration(calibration.clone());
    let calibrated = calibrated
        .with_segment_config(asom_model::config::SegmentConfig { unknown_confidence: args.unknown_confidence, ..calibrated.config().segment.clone() })
        .context("--unknown-confidence")?;
    calibrated.save(&args.out).with_context(|| format!("saving the model to {}", args.out.display()))?;
    // In-sample: the same answers, their margins against their probabilities.
    let margins = reliability(&margins);
    let probabilities = reliability(&fitted_on.iter().map(|(e, right)| (calibration.confidence(e), *right)).collect::<Vec<_>>());
    let summary = CalibrationSummary {
        model: args.out.display().to_string(),
        readings: probabilities.answers,
        accuracy: probabilities.accuracy,
        coefficients: calibration.coefficients().to_vec(),
        isotonic_steps: calibration.steps().len(),
        margin_auroc: margins.auroc,
        auroc: probabilities.auroc,
        calibration_error: probabilities.ece,
        brier: probabilities.brier,
        unknown_confidence: args.unknown_confidence,
    };
    if args.json {
        return super::print_json(&summary);
    }
    println!("{read}");
    println!("fitted on {}", confidence_line(&uncalibrated, &margins));
    println!("calibrated: {}", confidence_line(&calibrated, &probabilities));
    let c: Vec<String> = summary.coefficients.iter().map(|c| format!("{c:.3}")).collect();
    println!("score = logistic coefficients {} (margin, its logarithm, best, observed share, its hinges at 0.25 / 0.5 / 1.0, intercept), mapped to P(right) by {} isotonic steps", c.join(" "), summary.isotonic_steps);
    let unknown = if args.unknown_confidence > 0.0 { format!(", \"unknown\" below {:.2}", args.unknown_confidence) } else { String::new() };
    println!("wrote {}{unknown}", summary.model);
    Ok(())
}

/// What was read, and its answers' calibration readings and margins (with rightness).
type Validation = (String, Vec<(Evidence, bool)>, Vec<(f32, bool)>);

/// The answers on the validation streams, read as the recognizer reads streams without marks.
fn validation_streams(model: &Pipeline, args: &CalibrateArgs) -> Result<Validation> {
    let (data, decisions, horizon) = read_streams(model, &args.data, args.reading.horizon, false)?;
    let read = format!("{}: {} streams read (horizon {horizon} frames)", data.name, data.streams.len());
    Ok((read, readings(&decisions), scored(&decisions)))
}

/// The answers on the validation sequences (the test side of the split), read START ... END.
fn validation_sequences(model: &Pipeline, args: &CalibrateArgs) -> Result<Validation> {
    let (_, validation) = args.data.train_test()?;
    let (validation, mapping) = validation.in_model_terms(model)?;
    if let Some(mapping) = &mapping {
        super::say_mapping(mapping, model.preprocessor().layout());
    }
    let answers = marked_answers(model, &validation.sequences);
    let read = format!("{}: {} sequences read START ... END, every frame's partial and the final", validation.name, validation.sequences.len());
    let fitted_on = answers.iter().map(|(p, right)| (model.evidence(p), *right)).collect();
    let margins = answers.iter().map(|(p, right)| (margin(&p.recognition.scores), *right)).collect();
    Ok((read, fitted_on, margins))
}

/// A model's answers on START ... END sequences, as the recognizer publishes them, with the
/// model's mean training length as the horizon (the recognizer's default).
pub fn marked_answers(model: &Pipeline, sequences: &[asom_model::LabelledSequence]) -> Vec<(asom_model::Prediction, bool)> {
    let horizon = model.mean_training_frames().round().max(1.0) as usize;
    asom_experiments::parallel::map(sequences, |s| asom_model::calibration::marked_answers(model, s, horizon)).concat()
}

/// How a calibrated model's confidences go with its START ... END answers' rightness.
pub fn marked_reliability(model: &Pipeline, sequences: &[asom_model::LabelledSequence]) -> asom_model::calibration::Reliability {
    let scored: Vec<(f32, bool)> = marked_answers(model, sequences).iter().map(|(p, right)| (model.confidence(p), *right)).collect();
    reliability(&scored)
}
