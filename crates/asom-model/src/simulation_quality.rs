//! How well the A-SOM's internal simulation continues an action (issue 18's measure).
//!
//! The simulated winners' native weights are postures in the preprocessed frame space: the
//! map's picture of how the body goes on. A [`Continuation`] holds, for one sequence cut at
//! a share, the frames the model read (mirrored when it read them mirrored), the winners the
//! simulation produced for the cut-off part and the winners observing that part would have
//! produced. [`SimulationQuality::measure`] compares the imagined postures with the frames
//! that really followed, aligned in time by dynamic time warping (an action imagined a little
//! faster or slower than performed is not wrong), against two baselines on the same cut:
//! holding the last observed posture, and continuing as the training sequence whose observed
//! prefix is nearest (by the same alignment) continued.

use serde::{Deserialize, Serialize};

/// One sequence cut at a share: what was read, what was imagined, what really followed.
#[derive(Clone, Debug, PartialEq)]
pub struct Continuation {
    pub label: usize,
    /// The encoded frames as the model read them (the mirror image for a sequence a
    /// canonical-mirror model reads mirrored).
    pub frames: Vec<Vec<f32>>,
    /// How many of `frames` were observed; the rest were simulated.
    pub observed: usize,
    /// The winners internal simulation produced for `frames[observed..]`.
    pub simulated_winners: Vec<usize>,
    /// The winners the A-SOM gave observing `frames[observed..]`.
    pub real_winners: Vec<usize>,
}

impl Continuation {
    fn observed_frames(&self) -> Vec<&[f32]> {
        self.frames[..self.observed].iter().map(Vec::as_slice).collect()
    }

    fn following_frames(&self) -> Vec<&[f32]> {
        self.frames[self.observed..].iter().map(Vec::as_slice).collect()
    }
}

/// Simulation quality on a set of sequences cut at one share.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimulationQuality {
    /// The share of each sequence simulated.
    pub simulated_fraction: f32,
    /// Sequences with at least one simulated step (the others have nothing to compare).
    pub sequences: usize,
    /// Mean aligned posture error (Euclidean distance in the preprocessed frame space) of the
    /// simulated continuation against the frames that followed.
    pub simulated_error: f64,
    /// The same for holding the last observed frame.
    pub hold_last_error: f64,
    /// The same for the continuation of the training sequence with the nearest observed
    /// prefix (`None` without training continuations).
    pub nearest_prefix_error: Option<f64>,
    /// `simulated_error / hold_last_error`: below 1 the simulation continues the action
    /// better than standing still.
    pub simulation_error_ratio: f64,
    /// `simulated_error / nearest_prefix_error`.
    pub simulation_error_ratio_nearest: Option<f64>,
    /// Mean number of distinct consecutive winners in the simulated part, and in the
    /// observed real part over the same frames.
    pub distinct_simulated_winners: f64,
    pub distinct_real_winners: f64,
    /// Of the pairs of sequences of different actions, the share whose simulations end in
    /// the same neuron, and the share whose observed real parts do.
    pub shared_end_simulated: f64,
    pub shared_end_real: f64,
    /// Mean unaligned error `k + 1` steps ahead (index `k`), simulation and hold-last, over
    /// the sequences that reach that far: the error against steps ahead.
    pub error_by_step_simulated: Vec<f64>,
    pub error_by_step_hold_last: Vec<f64>,
}

/// A run of postures (frames or native weights), borrowed.
type Postures<'a> = Vec<&'a [f32]>;

/// Steps ahead `error_by_step_*` reports.
pub const STEPS_AHEAD: usize = 30;

impl SimulationQuality {
    /// Measures the simulated continuations of `test` against the frames that followed;
    /// `training` (the same share, cut on training sequences) gives the nearest-prefix
    /// baseline, and may be empty.
    pub fn measure(test: &[Continuation], training: &[Continuation], weights: &[f32], dim: usize, fraction: f32) -> Self {
        let posture = |w: usize| &weights[w * dim..(w + 1) * dim];
        let cut: Vec<&Continuation> = test.iter().filter(|c| !c.simulated_winners.is_empty()).collect();
        let (mut simulated, mut hold, mut nearest) = (0.0, 0.0, 0.0);
        let mut by_step = vec![(0.0, 0.0, 0usize); STEPS_AHEAD];
        let training_prefixes: Vec<(Postures, Postures)> =
            training.iter().filter(|c| c.observed < c.frames.len()).map(|c| (c.observed_frames(), c.following_frames())).collect();
        for c in &cut {
            let following = c.following_frames();
            let imagined: Vec<&[f32]> = c.simulated_winners.iter().map(|&w| posture(w)).collect();
            let last = c.frames[c.observed - 1].as_slice();
            let held = vec![last; following.len()];
            simulated += dtw(&imagined, &following);
            hold += dtw(&held, &following);
            if !training_prefixes.is_empty() {
                let observed = c.observed_frames();
                let best = training_prefixes
                    .iter()
                    .map(|(prefix, rest)| (dtw(prefix, &observed), rest))
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .map(|(_, rest)| rest)
                    .expect("training continuations are not empty");
                nearest += dtw(best, &following);
            }
            for (k, slot) in by_step.iter_mut().enumerate().take(following.len()) {
                slot.0 += distance(imagined[k], following[k]);
                slot.1 += distance(last, following[k]);
                slot.2 += 1;
            }
        }
        let n = cut.len().max(1) as f64;
        let nearest_prefix_error = (!training_prefixes.is_empty()).then_some(nearest / n);
        let distinct = |winners: &[usize]| crate::ordered::activation_count(winners) as f64;
        let reached: Vec<_> = by_step.iter().take_while(|s| s.2 > 0).collect();
        SimulationQuality {
            simulated_fraction: fraction,
            sequences: cut.len(),
            simulated_error: simulated / n,
            hold_last_error: hold / n,
            nearest_prefix_error,
            simulation_error_ratio: ratio(simulated, hold),
            simulation_error_ratio_nearest: nearest_prefix_error.map(|_| ratio(simulated, nearest)),
            distinct_simulated_winners: cut.iter().map(|c| distinct(&c.simulated_winners)).sum::<f64>() / n,
            distinct_real_winners: cut.iter().map(|c| distinct(&c.real_winners)).sum::<f64>() / n,
            shared_end_simulated: shared_ends(&cut, |c| &c.simulated_winners),
            shared_end_real: shared_ends(&cut, |c| &c.real_winners),
            error_by_step_simulated: reached.iter().map(|s| s.0 / s.2 as f64).collect(),
            error_by_step_hold_last: reached.iter().map(|s| s.1 / s.2 as f64).collect(),
        }
    }
}

fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 {
        a / b
    } else {
        f64::NAN
    }
}

/// Of the pairs of sequences with different labels, the share whose `winners` end alike.
fn shared_ends(cut: &[&Continuation], winners: impl Fn(&Continuation) -> &[usize]) -> f64 {
    let (mut pairs, mut shared) = (0u64, 0u64);
    for (i, a) in cut.iter().enumerate() {
        for b in &cut[i + 1..] {
            if a.label != b.label {
                pairs += 1;
                shared += u64::from(winners(a).last() == winners(b).last());
            }
        }
    }
    if pairs == 0 {
        0.0
    } else {
        shared as f64 / pairs as f64
    }
}

fn distance(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(&x, &y)| ((x - y) as f64).powi(2)).sum::<f64>().sqrt()
}

/// Dynamic time warping of two posture sequences: the mean Euclidean distance over the
/// cheapest monotone alignment (each step matching one posture of `a` with one of `b`, both
/// advancing by at most one; on equal cost the diagonal step), the total divided by the
/// alignment's length. 0 for an empty sequence.
pub fn dtw(a: &[&[f32]], b: &[&[f32]]) -> f64 {
    if a.is_empty() || b.is_empty() {
        return 0.0;
    }
    let m = b.len();
    // (total cost, alignment length) of the best path to each cell of the previous and
    // current row.
    let mut previous = vec![(f64::INFINITY, 0usize); m];
    let mut current = vec![(f64::INFINITY, 0usize); m];
    for (i, x) in a.iter().enumerate() {
        for j in 0..m {
            let d = distance(x, b[j]);
            let best = match (i, j) {
                (0, 0) => (0.0, 0),
                (0, _) => current[j - 1],
                (_, 0) => previous[0],
                _ => [previous[j - 1], previous[j], current[j - 1]].into_iter().min_by(|p, q| p.0.total_cmp(&q.0)).expect("three"),
            };
            current[j] = (best.0 + d, best.1 + 1);
        }
        std::mem::swap(&mut previous, &mut current);
    }
    let (total, length) = previous[m - 1];
    total / length as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seq(values: &[f32]) -> Vec<Vec<f32>> {
        values.iter().map(|&v| vec![v, 0.0]).collect()
    }

    fn refs(s: &[Vec<f32>]) -> Vec<&[f32]> {
        s.iter().map(Vec::as_slice).collect()
    }

    #[test]
    fn time_warping_forgives_speed_but_not_shape() {
        let a = seq(&[0.0, 1.0, 2.0, 3.0]);
        let slow = seq(&[0.0, 0.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0]);
        assert_eq!(dtw(&refs(&a), &refs(&slow)), 0.0);
        assert_eq!(dtw(&refs(&a), &refs(&a)), 0.0);
        // A constant offset of 1 costs 1 per aligned pair, whatever the alignment.
        let shifted = seq(&[1.0, 2.0, 3.0, 4.0]);
        let d = dtw(&refs(&a), &refs(&shifted));
        assert!(d > 0.0 && d <= 1.0, "{d}");
        let held = seq(&[0.0, 0.0, 0.0, 0.0]);
        assert!((dtw(&refs(&held), &refs(&a)) - 1.5).abs() < 1e-9);
        assert_eq!(dtw(&refs(&a), &[]), 0.0);
    }

    #[test]
    fn a_simulation_that_replays_the_truth_beats_holding_still_and_one_that_stands_still_ties() {
        // Three neurons whose postures are 0, 1, 2 on the first axis.
        let weights = [0.0, 0.0, 1.0, 0.0, 2.0, 0.0];
        let frames = seq(&[0.0, 0.0, 1.0, 2.0]);
        let truthful = Continuation { label: 0, frames: frames.clone(), observed: 2, simulated_winners: vec![1, 2], real_winners: vec![1, 2] };
        let still = Continuation { label: 1, frames, observed: 2, simulated_winners: vec![0, 0], real_winners: vec![1, 2] };
        let q = SimulationQuality::measure(std::slice::from_ref(&truthful), &[], &weights, 2, 0.5);
        assert_eq!((q.sequences, q.simulated_error, q.simulation_error_ratio), (1, 0.0, 0.0));
        assert!(q.hold_last_error > 0.0 && q.nearest_prefix_error.is_none());
        assert_eq!(q.error_by_step_simulated, vec![0.0, 0.0]);
        assert_eq!(q.error_by_step_hold_last, vec![1.0, 2.0]);
        let q = SimulationQuality::measure(&[truthful.clone(), still.clone()], std::slice::from_ref(&truthful), &weights, 2, 0.5);
        assert!((q.simulation_error_ratio - 0.5).abs() < 1e-9, "{}", q.simulation_error_ratio);
        // The nearest training prefix continued is the truth here.
        assert_eq!(q.nearest_prefix_error, Some(0.0));
        assert_eq!((q.distinct_simulated_winners, q.distinct_real_winners), (1.5, 2.0));
        // The two actions' simulations end in different neurons; their real parts alike.
        assert_eq!((q.shared_end_simulated, q.shared_end_real), (0.0, 1.0));
    }
}
