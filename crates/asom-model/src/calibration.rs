//! A calibrated confidence (not in the paper): the probability that the action a prediction
//! names is the one being performed, so that "unknown action" is a threshold with a meaning
//! (answer only when at least this likely to be right) rather than a margin of cosines.
//!
//! The evidence is what every prediction already carries: the margin between the two best
//! output activities (eq. 9), the best activity itself, and the share of an action observed
//! so far (frames observed over the mean training length: early answers are less often
//! right at the same margin, and a segment far longer than an action is often not one). A
//! logistic model of those ([`Calibration::fit`]: the share enters piecewise linearly, hinges
//! at [`SHARE_KNOTS`]; Newton's method with a small ridge, deterministic) ranks the answers;
//! a monotone step (isotonic regression, pool-adjacent-violators) then maps its score to the
//! share of answers right at that score. Both are fitted on the answers a model gave on
//! *validation* streams, people it was not trained on (`asom calibrate`), every answered frame
//! one reading: right when it names the frame's true action, wrong when it names another or
//! an action where there was none. [`reliability`] says how well a confidence ranks and
//! matches the answers' accuracy on other streams (AUROC, expected calibration error, Brier).

use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::metrics::{Answer, StreamDecisions};
use crate::pipeline::{Pipeline, Prediction};
use crate::sequence::LabelledSequence;
use crate::segment::margin;

/// What a confidence is computed from, for one prediction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evidence {
    /// Best minus second-best output activity (eq. 9).
    pub margin: f32,
    /// The best output activity (a cosine, eq. 9).
    pub best: f32,
    /// Frames observed over the model's mean training length, at most [`MAX_SHARE`].
    pub observed_share: f32,
}

/// Observed shares above this are read as this (a segment twice an action's mean length is
/// as long as the evidence gets).
pub const MAX_SHARE: f32 = 2.0;

/// Readings below this many, or without both right and wrong answers among them, fit nothing.
pub const MIN_READINGS: usize = 50;

/// The ridge on the coefficients: keeps them finite when the readings separate perfectly.
const RIDGE: f64 = 1e-3;

/// Observed shares where the logistic model's slope in the share may change.
pub const SHARE_KNOTS: [f32; 3] = [0.25, 0.5, 1.0];

/// Margins below this are read as this in the margin's logarithm.
const LEAST_MARGIN: f64 = 1e-4;

/// The logistic model's inputs: margin, its logarithm, best activity, share, one hinge per
/// knot, intercept.
pub const INPUTS: usize = 5 + SHARE_KNOTS.len();

impl Evidence {
    /// The evidence of a prediction by a model whose training sequences were
    /// `mean_training_frames` long on average.
    pub fn of(prediction: &Prediction, mean_training_frames: f32) -> Self {
        let scores = &prediction.recognition.scores;
        let best = scores.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let observed = prediction.trajectory.observed as f32 / mean_training_frames.max(1.0);
        Evidence { margin: margin(scores), best: if best.is_finite() { best } else { 0.0 }, observed_share: observed.min(MAX_SHARE) }
    }

    /// The logistic model's inputs, the intercept's 1 last.
    fn inputs(&self) -> [f64; INPUTS] {
        let share = self.observed_share as f64;
        let mut x = [0.0; INPUTS];
        x[0] = self.margin as f64;
        // Near-exact ties are what trajectories unlike any training one give.
        x[1] = (self.margin as f64).max(LEAST_MARGIN).ln();
        x[2] = self.best as f64;
        x[3] = share;
        for (k, knot) in SHARE_KNOTS.iter().enumerate() {
            x[4 + k] = (share - *knot as f64).max(0.0);
        }
        x[INPUTS - 1] = 1.0;
        x
    }
}

/// The fitted map from [`Evidence`] to the probability that the named action is right.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Logistic coefficients of margin, its logarithm, best activity, observed share and its hinges at
    /// [`SHARE_KNOTS`], then the intercept.
    coefficients: [f32; INPUTS],
    /// The isotonic map from the logistic score to the probability: (mean score, share right)
    /// of each pooled block, scores rising and probabilities not falling; read by linear
    /// interpolation, flat beyond the ends.
    steps: Vec<(f32, f32)>,
    /// Validation readings it was fitted on, and how many of them were right.
    readings: u32,
    right: u32,
}

impl Calibration {
    /// Fits the logistic model to `readings` (evidence, was the answer right) by Newton's
    /// method on the ridge-penalised log-likelihood.
    pub fn fit(readings: &[(Evidence, bool)]) -> Result<Calibration> {
        let right = readings.iter().filter(|(_, r)| *r).count();
        if readings.len() < MIN_READINGS || right == 0 || right == readings.len() {
            return Err(ModelError::Calibration(format!(
                "{} answers, {right} of them right: calibration needs at least {MIN_READINGS} answers, both right and wrong ones (validation streams of people the model was not trained on)",
                readings.len()
            )));
        }
        let mut beta = [0.0f64; INPUTS];
        for _ in 0..100 {
            let (gradient, hessian) = log_likelihood_derivatives(readings, &beta);
            let step = solve(hessian, gradient).ok_or_else(|| ModelError::Calibration("the readings' evidence is degenerate (every answer has the same margin, activity and share)".into()))?;
            for (b, s) in beta.iter_mut().zip(step) {
                *b += s;
            }
            if step.iter().all(|s| s.abs() < 1e-9) {
                break;
            }
        }
        let coefficients = beta.map(|b| b as f32);
        let scored: Vec<(f32, bool)> = readings.iter().map(|(e, r)| (score(&coefficients, e), *r)).collect();
        let calibration = Calibration { coefficients, steps: isotonic(&scored), readings: readings.len() as u32, right: right as u32 };
        calibration.check().map_err(ModelError::Calibration)?;
        Ok(calibration)
    }

    /// The probability that the prediction with this evidence names the right action.
    pub fn confidence(&self, evidence: &Evidence) -> f32 {
        let z = score(&self.coefficients, evidence);
        let after = self.steps.partition_point(|&(s, _)| s < z);
        match (after.checked_sub(1).map(|i| self.steps[i]), self.steps.get(after)) {
            (Some((z0, p0)), Some(&(z1, p1))) => p0 + (p1 - p0) * (z - z0) / (z1 - z0),
            (Some((_, p)), None) | (None, Some(&(_, p))) => p,
            (None, None) => sigmoid(z as f64) as f32,
        }
    }

    /// Coefficients of margin, its logarithm, best activity, observed share, its hinges at [`SHARE_KNOTS`],
    /// and the intercept.
    pub fn coefficients(&self) -> [f32; INPUTS] {
        self.coefficients
    }

    /// Blocks of the isotonic map: (mean logistic score, share right).
    pub fn steps(&self) -> &[(f32, f32)] {
        &self.steps
    }

    /// (readings fitted on, of which right).
    pub fn fitted_on(&self) -> (u32, u32) {
        (self.readings, self.right)
    }

    pub(crate) fn check(&self) -> Result<(), String> {
        if self.coefficients.iter().any(|c| !c.is_finite()) {
            return Err(format!("calibration coefficients {:?} are not finite", self.coefficients));
        }
        let ordered = self.steps.windows(2).all(|w| w[0].0 < w[1].0 && w[0].1 <= w[1].1);
        if self.steps.is_empty() || !ordered || self.steps.iter().any(|&(z, p)| !z.is_finite() || !(0.0..=1.0).contains(&p)) {
            return Err("calibration steps are not a monotone map into [0, 1]".into());
        }
        if self.right > self.readings {
            return Err(format!("calibration: {} right of {} readings", self.right, self.readings));
        }
        Ok(())
    }
}

fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

/// The logistic model's linear score (log-odds) of some evidence.
fn score(coefficients: &[f32; INPUTS], evidence: &Evidence) -> f32 {
    coefficients.iter().zip(evidence.inputs()).map(|(&c, x)| c as f64 * x).sum::<f64>() as f32
}

/// Pool-adjacent-violators: the non-decreasing step map from score to share right that fits
/// the readings best in squared error, as (mean score, share right) per block. Readings of
/// equal score form one block.
fn isotonic(scored: &[(f32, bool)]) -> Vec<(f32, f32)> {
    let mut sorted = scored.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    // (sum of scores, sum of rightness, count)
    let mut blocks: Vec<(f64, f64, f64)> = Vec::new();
    let mut i = 0;
    while i < sorted.len() {
        let mut block = (0.0, 0.0, 0.0);
        let first = sorted[i].0;
        while i < sorted.len() && sorted[i].0 == first {
            block.0 += sorted[i].0 as f64;
            block.1 += if sorted[i].1 { 1.0 } else { 0.0 };
            block.2 += 1.0;
            i += 1;
        }
        blocks.push(block);
        while blocks.len() >= 2 {
            let (b, a) = (blocks[blocks.len() - 1], blocks[blocks.len() - 2]);
            if a.1 / a.2 < b.1 / b.2 {
                break;
            }
            blocks.pop();
            *blocks.last_mut().expect("two blocks") = (a.0 + b.0, a.1 + b.1, a.2 + b.2);
        }
    }
    let mut steps: Vec<(f32, f32)> = blocks.iter().map(|&(z, y, n)| ((z / n) as f32, (y / n) as f32)).collect();
    // Mean scores rounded to f32 could tie: keep each score once.
    steps.dedup_by(|b, a| b.0 <= a.0);
    steps
}

/// Gradient and Hessian of the negative penalised log-likelihood's Newton step: (X'(y - p) -
/// ridge beta, X'WX + ridge I).
fn log_likelihood_derivatives(readings: &[(Evidence, bool)], beta: &[f64; INPUTS]) -> ([f64; INPUTS], [[f64; INPUTS]; INPUTS]) {
    let mut gradient = [0.0f64; INPUTS];
    let mut hessian = [[0.0f64; INPUTS]; INPUTS];
    for (evidence, right) in readings {
        let x = evidence.inputs();
        let p = sigmoid(x.iter().zip(beta).map(|(a, b)| a * b).sum());
        let y = if *right { 1.0 } else { 0.0 };
        let w = p * (1.0 - p);
        for i in 0..INPUTS {
            gradient[i] += x[i] * (y - p);
            for j in 0..INPUTS {
                hessian[i][j] += w * x[i] * x[j];
            }
        }
    }
    for i in 0..INPUTS {
        gradient[i] -= RIDGE * beta[i];
        hessian[i][i] += RIDGE;
    }
    (gradient, hessian)
}

/// `a x = b` by Gaussian elimination with partial pivoting; `None` when `a` is singular.
fn solve(mut a: [[f64; INPUTS]; INPUTS], mut b: [f64; INPUTS]) -> Option<[f64; INPUTS]> {
    const N: usize = INPUTS;
    for col in 0..N {
        let pivot = (col..N).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() < 1e-12 {
            return None;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        let pivot_row = a[col];
        for row in col + 1..N {
            let f = a[row][col] / pivot_row[col];
            for (x, p) in a[row][col..].iter_mut().zip(&pivot_row[col..]) {
                *x -= f * p;
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = [0.0f64; N];
    for row in (0..N).rev() {
        let tail: f64 = (row + 1..N).map(|k| a[row][k] * x[k]).sum();
        x[row] = (b[row] - tail) / a[row][row];
    }
    Some(x)
}

/// One START ... END sequence read as the recognizer reads a marked stream: every frame's
/// partial (simulated up to `horizon` frames) and the final, each with whether it named the
/// sequence's action. What `asom calibrate --marked` fits on.
pub fn marked_answers(model: &Pipeline, sequence: &LabelledSequence, horizon: usize) -> Vec<(Prediction, bool)> {
    let mut reader = model.reader();
    let mut answers = Vec::new();
    for frame in &sequence.sequence.frames {
        if reader.push(frame).is_ok() {
            answers.extend(reader.predict(horizon));
        }
    }
    answers.extend(reader.finish());
    answers
        .into_iter()
        .map(|p| {
            let right = p.recognition.class == sequence.label;
            (p, right)
        })
        .collect()
}

/// Every answered frame of `decisions` as a calibration reading: its evidence, and whether
/// the class it named is the frame's true action (naming one where there is none is wrong).
pub fn readings(decisions: &[StreamDecisions]) -> Vec<(Evidence, bool)> {
    answered(decisions, |a| a.evidence)
}

/// Every answered frame of `decisions` as (confidence given, was it right).
pub fn scored(decisions: &[StreamDecisions]) -> Vec<(f32, bool)> {
    answered(decisions, |a| a.confidence)
}

/// Something of every answered frame, and whether its answer named the frame's true action.
fn answered<T>(decisions: &[StreamDecisions], of: impl Fn(&Answer) -> T) -> Vec<(T, bool)> {
    decisions
        .iter()
        .flat_map(|d| d.truth.iter().zip(&d.answers))
        .filter_map(|(truth, answer)| answer.as_ref().map(|a| (of(a), *truth == Some(a.class))))
        .collect()
}

/// One bin of a reliability table: answers whose confidence fell in `[low, high)`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReliabilityBin {
    pub low: f32,
    pub high: f32,
    pub answers: usize,
    pub mean_confidence: f64,
    pub accuracy: f64,
}

/// How well confidences match the answers they go with.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Reliability {
    pub answers: usize,
    /// Share of the answers that were right.
    pub accuracy: f64,
    /// Probability that a right answer has a higher confidence than a wrong one (ties count
    /// half): how well the confidence ranks, whatever its scale.
    pub auroc: f64,
    /// Expected calibration error over ten equal-width bins of [0, 1]: the answers' mean
    /// |accuracy - confidence|, bin by bin. Meaningful for probabilities only.
    pub ece: f64,
    /// Mean squared difference between confidence and rightness (1 or 0).
    pub brier: f64,
    pub bins: Vec<ReliabilityBin>,
}

/// The reliability of (confidence, right) pairs. Confidences outside [0, 1] fall in the end
/// bins.
pub fn reliability(scored: &[(f32, bool)]) -> Reliability {
    let n = scored.len();
    let right = scored.iter().filter(|(_, r)| *r).count();
    let mut bins: Vec<ReliabilityBin> = (0..10)
        .map(|b| ReliabilityBin { low: b as f32 / 10.0, high: (b + 1) as f32 / 10.0, answers: 0, mean_confidence: 0.0, accuracy: 0.0 })
        .collect();
    let mut brier = 0.0;
    for &(c, r) in scored {
        let y = if r { 1.0 } else { 0.0 };
        brier += (c as f64 - y).powi(2);
        let bin = &mut bins[((c * 10.0).floor().max(0.0) as usize).min(9)];
        bin.answers += 1;
        bin.mean_confidence += c as f64;
        bin.accuracy += y;
    }
    let mut ece = 0.0;
    for bin in &mut bins {
        if bin.answers > 0 {
            bin.mean_confidence /= bin.answers as f64;
            bin.accuracy /= bin.answers as f64;
            ece += bin.answers as f64 / n as f64 * (bin.accuracy - bin.mean_confidence).abs();
        }
    }
    let share = |k: usize| if n > 0 { k as f64 / n as f64 } else { 0.0 };
    Reliability { answers: n, accuracy: share(right), auroc: auroc(scored), ece, brier: if n > 0 { brier / n as f64 } else { 0.0 }, bins }
}

/// Mann-Whitney's estimate of P(confidence of a right answer > that of a wrong one), ties
/// half; 0.5 when either kind is missing.
fn auroc(scored: &[(f32, bool)]) -> f64 {
    let mut sorted: Vec<(f32, bool)> = scored.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut rank_sum, mut i) = (0.0f64, 0);
    while i < sorted.len() {
        let mut j = i;
        while j < sorted.len() && sorted[j].0.total_cmp(&sorted[i].0).is_eq() {
            j += 1;
        }
        // Ranks i+1 ..= j share their mean.
        let mean_rank = (i + 1 + j) as f64 / 2.0;
        rank_sum += mean_rank * sorted[i..j].iter().filter(|(_, r)| *r).count() as f64;
        i = j;
    }
    let positives = sorted.iter().filter(|(_, r)| *r).count() as f64;
    let negatives = sorted.len() as f64 - positives;
    if positives == 0.0 || negatives == 0.0 {
        return 0.5;
    }
    (rank_sum - positives * (positives + 1.0) / 2.0) / (positives * negatives)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn evidence(margin: f32, share: f32) -> Evidence {
        Evidence { margin, best: 0.5 + margin, observed_share: share }
    }

    /// Readings drawn from a known logistic law: the fit finds it and its confidences match
    /// the readings' accuracy bin by bin.
    #[test]
    fn the_fit_recovers_a_logistic_law_and_is_calibrated() {
        let mut rng = Rng::new(3);
        let truth = |e: &Evidence| sigmoid(-2.0 + 20.0 * e.margin as f64 + 1.5 * e.observed_share as f64);
        let draw = |rng: &mut Rng, n: usize| -> Vec<(Evidence, bool)> {
            (0..n)
                .map(|_| {
                    let e = Evidence { margin: 0.3 * rng.next_f32(), best: 0.2 + 0.7 * rng.next_f32(), observed_share: 1.5 * rng.next_f32() };
                    (e, (rng.next_f32() as f64) < truth(&e))
                })
                .collect()
        };
        let calibration = Calibration::fit(&draw(&mut rng, 20_000)).expect("fits");
        let [m, lm, b, s, h1, h2, h3, i] = calibration.coefficients();
        // The share's slope on each piece between the knots.
        let slopes = [s, s + h1, s + h1 + h2, s + h1 + h2 + h3];
        assert!((m - 20.0).abs() < 3.0 && lm.abs() < 0.3 && b.abs() < 0.6 && slopes.iter().all(|k| (k - 1.5).abs() < 0.8) && (i + 2.0).abs() < 0.5, "{:?}", calibration.coefficients());
        let test = draw(&mut rng, 20_000);
        let scored: Vec<(f32, bool)> = test.iter().map(|(e, r)| (calibration.confidence(e), *r)).collect();
        let r = reliability(&scored);
        assert!(r.ece < 0.02, "ece {}", r.ece);
        // The margin alone ranks worse than the law that also knows the share.
        let by_margin: Vec<(f32, bool)> = test.iter().map(|(e, r)| (e.margin, *r)).collect();
        assert!(r.auroc > reliability(&by_margin).auroc);
    }

    /// Right answers only in the middle of the observed shares (early ones too early to tell,
    /// late ones past the action): the hinges let the score rise and fall again, and the
    /// isotonic step matches the shares right.
    #[test]
    fn a_share_that_helps_then_hurts_is_fitted() {
        let mut rng = Rng::new(8);
        let law = |share: f32| if (0.3..1.1).contains(&share) { 0.9 } else { 0.2 };
        let draw = |rng: &mut Rng, n: usize| -> Vec<(Evidence, bool)> {
            (0..n)
                .map(|_| {
                    let e = evidence(0.1, 2.0 * rng.next_f32());
                    (e, rng.next_f32() < law(e.observed_share))
                })
                .collect()
        };
        let calibration = Calibration::fit(&draw(&mut rng, 20_000)).expect("fits");
        assert!(calibration.confidence(&evidence(0.1, 0.7)) > 0.75, "{}", calibration.confidence(&evidence(0.1, 0.7)));
        assert!(calibration.confidence(&evidence(0.1, 0.1)) < 0.35 && calibration.confidence(&evidence(0.1, 1.8)) < 0.35);
        let test = draw(&mut rng, 20_000);
        let r = reliability(&test.iter().map(|(e, right)| (calibration.confidence(e), *right)).collect::<Vec<_>>());
        assert!(r.ece < 0.03, "ece {}", r.ece);
        assert!(calibration.check().is_ok());
    }

    #[test]
    fn isotonic_pools_violators() {
        let steps = isotonic(&[(0.0, true), (1.0, false), (2.0, false), (3.0, true), (4.0, true)]);
        // 1, 0, 0 pool to 1/3 at mean score 1; then 1 and 1 stay (equal rates pool too).
        assert_eq!(steps.len(), 2, "{steps:?}");
        assert!((steps[0].0 - 1.0).abs() < 1e-6 && (steps[0].1 - 1.0 / 3.0).abs() < 1e-6);
        assert!((steps[1].0 - 3.5).abs() < 1e-6 && (steps[1].1 - 1.0).abs() < 1e-6);
    }

    #[test]
    fn too_few_or_one_sided_readings_fit_nothing() {
        let all_right: Vec<(Evidence, bool)> = (0..100).map(|k| (evidence(k as f32 / 100.0, 0.5), true)).collect();
        assert!(matches!(Calibration::fit(&all_right), Err(ModelError::Calibration(_))));
        let few: Vec<(Evidence, bool)> = (0..10).map(|k| (evidence(0.1, 0.5), k % 2 == 0)).collect();
        let err = Calibration::fit(&few).unwrap_err().to_string();
        assert!(err.contains("10 answers") && err.contains("validation"), "{err}");
        // Evidence that never varies says only how often the answers are right.
        let one = Evidence { margin: 0.1, best: 0.6, observed_share: 0.5 };
        let same: Vec<(Evidence, bool)> = (0..300).map(|k| (one, k % 3 == 0)).collect();
        assert!((Calibration::fit(&same).expect("fits").confidence(&one) - 1.0 / 3.0).abs() < 1e-3);
    }

    /// Perfectly separated readings stay finite (the ridge) and rank perfectly.
    #[test]
    fn separable_readings_give_finite_coefficients() {
        let readings: Vec<(Evidence, bool)> = (0..200).map(|k| (evidence(k as f32 / 1000.0, 1.0), k >= 100)).collect();
        let c = Calibration::fit(&readings).expect("fits");
        assert!(c.check().is_ok());
        assert!(c.confidence(&evidence(0.19, 1.0)) > 0.9 && c.confidence(&evidence(0.01, 1.0)) < 0.1);
    }

    #[test]
    fn reliability_by_hand() {
        let scored = [(0.95, true), (0.9, true), (0.85, false), (0.2, false), (0.1, true)];
        let r = reliability(&scored);
        assert_eq!(r.answers, 5);
        assert!((r.accuracy - 0.6).abs() < 1e-12);
        // Right answers 0.95, 0.9, 0.1 against wrong 0.85, 0.2: 2 + 2 + 0 of 6 pairs.
        assert!((r.auroc - 4.0 / 6.0).abs() < 1e-12);
        let brier = (0.05f64.powi(2) + 0.1f64.powi(2) + 0.85f64.powi(2) + 0.2f64.powi(2) + 0.9f64.powi(2)) / 5.0;
        assert!((r.brier - brier).abs() < 1e-6);
        // Bins: [0.1, 0.2): (0.1, right); [0.2, 0.3): (0.2, wrong); [0.8, 0.9): 0.85 wrong; [0.9, 1): 0.9 and 0.95 right.
        let ece = (0.9 + 0.2 + 0.85 + 2.0 * 0.075) / 5.0;
        assert!((r.ece - ece).abs() < 1e-6, "{} vs {ece}", r.ece);
        assert_eq!(reliability(&[(0.4, true), (0.4, false)]).auroc, 0.5, "a tie counts half");
    }
}
