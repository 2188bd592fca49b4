//! `asom calibrate`: a model's confidences made probabilities of being right, fitted on
//! validation streams of people the model was not trained on.

use std::path::PathBuf;

use anyhow::{Context, Result};
use asom_data::select::DataArgs;
use asom_model::calibration::{readings, reliability, scored, Calibration};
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
    let (data, decisions, horizon) = read_streams(&uncalibrated, &args.data, args.reading.horizon, false)?;
    let fitted_on = readings(&decisions);
    let calibration = Calibration::fit(&fitted_on).with_context(|| format!("calibrating on {}", data.name))?;
    let calibrated = uncalibrated.with_calibration(calibration.clone());
    let calibrated = calibrated
        .with_segment_config(asom_model::config::SegmentConfig { unknown_confidence: args.unknown_confidence, ..calibrated.config().segment.clone() })
        .context("--unknown-confidence")?;
    calibrated.save(&args.out).with_context(|| format!("saving the model to {}", args.out.display()))?;
    // In-sample: the same answers, their margins against their probabilities.
    let margins = reliability(&scored(&decisions));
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
    println!("{}: {} streams read (horizon {horizon} frames)", data.name, data.streams.len());
    println!("fitted on {}", confidence_line(&uncalibrated, &margins));
    println!("calibrated: {}", confidence_line(&calibrated, &probabilities));
    let c: Vec<String> = summary.coefficients.iter().map(|c| format!("{c:.3}")).collect();
    println!("score = logistic coefficients {} (margin, its logarithm, best, observed share, its hinges at 0.25 / 0.5 / 1.0, intercept), mapped to P(right) by {} isotonic steps", c.join(" "), summary.isotonic_steps);
    let unknown = if args.unknown_confidence > 0.0 { format!(", \"unknown\" below {:.2}", args.unknown_confidence) } else { String::new() };
    println!("wrote {}{unknown}", summary.model);
    Ok(())
}
