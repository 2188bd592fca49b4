//! Layer 4: the self-organizing map (section 2.4): eqs. 2-3 for the activity, eq. 6 for the
//! winner, eq. 7 for learning. It is also the first layer of the SOM baseline architecture.

use serde::{Deserialize, Serialize};

use crate::config::SomDistance;
use crate::map::{argmin, contrast_activity, pull_towards_each, squared_distance, ByDimension, Grid, Neighbourhood};
use crate::rng::Rng;
use crate::two_threads::Chooser;

mod split;
mod split_by_dim;

/// A SOM's weights and the settings its activity depends on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Som {
    grid: Grid,
    dim: usize,
    sigma: f32,
    s_exp: f32,
    distance: SomDistance,
    /// Neuron-major: `weights[n * dim + d]`.
    weights: Vec<f32>,
    #[serde(skip)]
    by_dim: ByDimension,
}

/// One step of a training loop: which input, at which rates of eq. 7.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainingStep {
    pub input: usize,
    pub alpha: f32,
    pub rho: f32,
}

/// Reusable buffers for a SOM's steps.
#[derive(Clone, Debug, Default)]
pub struct SomScratch {
    net_input: Vec<f32>,
    neighbourhood: Neighbourhood,
}

impl Som {
    /// A map with weights drawn uniformly from [0, 1).
    pub fn new(grid: Grid, dim: usize, sigma: f32, s_exp: f32, distance: SomDistance, rng: &mut Rng) -> Self {
        let weights: Vec<f32> = (0..grid.neurons() * dim).map(|_| rng.next_f32()).collect();
        let by_dim = ByDimension::of(&weights, dim);
        Som { grid, dim, sigma, s_exp, distance, weights, by_dim }
    }

    pub fn grid(&self) -> Grid {
        self.grid
    }

    pub fn dim(&self) -> usize {
        self.dim
    }

    pub fn weights(&self) -> &[f32] {
        &self.weights
    }

    /// Checks that a decoded map's weights fit its sizes, then rebuilds derived data.
    pub(crate) fn check_and_refresh(&mut self, what: &str) -> Result<(), String> {
        if self.grid.neurons() == 0 || self.dim == 0 {
            return Err(format!("{what}: empty grid or zero input dimension"));
        }
        if self.weights.len() != self.grid.neurons() * self.dim {
            return Err(format!("{what}: {} weights for {} x {}", self.weights.len(), self.grid.neurons(), self.dim));
        }
        if self.weights.iter().any(|w| !w.is_finite()) {
            return Err(format!("{what}: weights contain NaN or infinity"));
        }
        self.by_dim = ByDimension::of(&self.weights, self.dim);
        Ok(())
    }

    /// The net input z of every neuron: `||x - w||` as the SOM layer's text says, or its
    /// square as in eq. 2.
    fn net_input(&self, x: &[f32], out: &mut Vec<f32>) {
        out.resize(self.grid.neurons(), 0.0);
        self.by_dim.squared_distances(&self.weights, x, out);
        self.distance.to_net_inputs(out);
    }

    /// Eq. 3: the activity of every neuron.
    pub fn activity(&self, x: &[f32], scratch: &mut SomScratch, out: &mut [f32]) {
        self.net_input(x, &mut scratch.net_input);
        contrast_activity(&scratch.net_input, self.sigma, self.s_exp, out);
    }

    /// Eq. 6: the neuron with the largest activity, i.e. the nearest weight vector.
    pub fn winner(&self, x: &[f32], scratch: &mut SomScratch) -> usize {
        self.net_input(x, &mut scratch.net_input);
        argmin(&scratch.net_input)
    }

    /// One step of eq. 7; returns the winner.
    pub fn train_step(&mut self, x: &[f32], alpha: f32, rho: f32, scratch: &mut SomScratch) -> usize {
        let winner = self.winner(x, scratch);
        self.grid.neighbourhood_into(winner, rho, &mut scratch.neighbourhood);
        let (by_dim, g) = (&mut self.by_dim, &scratch.neighbourhood);
        pull_towards_each(&mut self.weights, x, alpha, &g.rows, &g.cols, |n, w| by_dim.moved(n, w));
        winner
    }

    /// One step of eq. 7, then eq. 3's activity of the updated map in `out`; returns the
    /// winner. The same as [`Som::train_step`] followed by [`Som::activity`], with one pass
    /// over the weights instead of two: a neuron eq. 7 leaves alone keeps its distance, and
    /// a moved one is measured again while its weights are in cache.
    pub fn train_step_with_activity(&mut self, x: &[f32], alpha: f32, rho: f32, scratch: &mut SomScratch, out: &mut [f32]) -> usize {
        self.net_input(x, &mut scratch.net_input);
        let winner = argmin(&scratch.net_input);
        let (net_input, distance) = (&mut scratch.net_input, self.distance);
        self.grid.neighbourhood_into(winner, rho, &mut scratch.neighbourhood);
        let (by_dim, g) = (&mut self.by_dim, &scratch.neighbourhood);
        pull_towards_each(&mut self.weights, x, alpha, &g.rows, &g.cols, |n, w| {
            by_dim.moved(n, w);
            net_input[n] = distance.net_input(squared_distance(w, x));
        });
        contrast_activity(net_input, self.sigma, self.s_exp, out);
        winner
    }

    /// Phase II's loop: for every step, [`Som::train_step_with_activity`] on
    /// `inputs[step.input]`, then `after(step number, the activity)` on this thread (where the
    /// output layer learns from it). With `threads` >= 2 the map's grid rows may be split
    /// between this thread and a second one within each step ([`split`]), chunk by chunk,
    /// whenever that is faster on the machine as it is loaded now ([`Chooser`]); the
    /// same bits whichever runs.
    pub fn train_with_activity(&mut self, inputs: &[Vec<f32>], steps: &[TrainingStep], threads: usize, after: impl FnMut(usize, &mut [f32])) {
        let splittable = threads >= 2 && self.grid.rows >= 2 && !self.by_dim.is_kept();
        self.train_in_chunks(inputs, steps, splittable.then_some(split::CHUNK), after);
    }

    /// [`Som::train_with_activity`] in chunks of `chunk` steps, each on one thread or split
    /// between two as the chooser says; without a chunk size, on one thread throughout.
    fn train_in_chunks(&mut self, inputs: &[Vec<f32>], steps: &[TrainingStep], chunk: Option<usize>, mut after: impl FnMut(usize, &mut [f32])) {
        let mut scratch = SomScratch::default();
        let mut activity = vec![0.0; self.grid.neurons()];
        Chooser::default().run_in_chunks(steps, chunk, |first, part, split| {
            if split {
                split::train_with_activity(self, inputs, part, |t, a| after(first + t, a));
            } else {
                for (t, step) in part.iter().enumerate() {
                    self.train_step_with_activity(&inputs[step.input], step.alpha, step.rho, &mut scratch, &mut activity);
                    after(first + t, &mut activity);
                }
            }
        });
    }

    /// This map, ready for a loop of training steps ([`SomTraining`]).
    pub fn training(self) -> SomTraining {
        SomTraining { som: self, scratch: SomScratch::default(), rates: Vec::new(), chooser: Chooser::default() }
    }

    /// Mean distance of each input to its nearest weight vector.
    pub fn quantization_error(&self, inputs: &[Vec<f32>]) -> f32 {
        crate::map::quantization_error(&self.weights, inputs)
    }
}

/// A SOM in a loop of training steps. Rows short enough for [`ByDimension`] train on the
/// dimension-major copy alone (eq. 2 and eq. 7 eight neurons per vector, the row-major
/// weights written back once by [`SomTraining::finish`]); longer rows train as
/// [`Som::train_step`] does. Either way the same bits as that many `train_step` calls.
pub struct SomTraining {
    som: Som,
    scratch: SomScratch,
    rates: Vec<f32>,
    /// One thread or two for [`SomTraining::train_steps`]' next chunk.
    chooser: Chooser,
}

impl SomTraining {
    /// One step of eq. 7; returns the winner.
    pub fn train_step(&mut self, x: &[f32], alpha: f32, rho: f32) -> usize {
        let som = &mut self.som;
        if !som.by_dim.is_kept() {
            return som.train_step(x, alpha, rho, &mut self.scratch);
        }
        let winner = som.winner(x, &mut self.scratch);
        let s = &mut self.scratch;
        som.grid.neighbourhood_into(winner, rho, &mut s.neighbourhood);
        som.by_dim.pull_towards(x, alpha, &s.neighbourhood.rows, &s.neighbourhood.cols, &mut self.rates);
        winner
    }

    /// [`SomTraining::train_step`] for every step, `inputs[step.input]` at the step's rates.
    /// With `threads` >= 2 a map trained on its dimension-major copy may be split between
    /// this thread and a second one ([`split_by_dim`]), chunk by chunk, whenever that is faster
    /// on the machine as it is loaded now ([`Chooser`]); the same bits whichever runs.
    pub fn train_steps<I: AsRef<[f32]> + Sync>(&mut self, inputs: &[I], steps: &[TrainingStep], threads: usize) {
        let splittable = threads >= 2 && self.som.grid.rows >= 2 && self.som.by_dim.is_kept();
        self.train_steps_in_chunks(inputs, steps, splittable.then_some(split_by_dim::CHUNK));
    }

    /// [`SomTraining::train_steps`] in chunks of `chunk` steps, each on one thread or split
    /// between two as the chooser says; without a chunk size, on one thread throughout.
    fn train_steps_in_chunks<I: AsRef<[f32]> + Sync>(&mut self, inputs: &[I], steps: &[TrainingStep], chunk: Option<usize>) {
        // The chooser lives on from call to call (an epoch each), so it is taken out for this one.
        let mut chooser = std::mem::take(&mut self.chooser);
        chooser.run_in_chunks(steps, chunk, |_, part, split| {
            if split {
                let som = &mut self.som;
                split_by_dim::train(som.by_dim.copy_mut(), som.grid, som.distance, inputs, part);
            } else {
                for step in part {
                    self.train_step(inputs[step.input].as_ref(), step.alpha, step.rho);
                }
            }
        });
        self.chooser = chooser;
    }

    /// The trained map.
    pub fn finish(mut self) -> Som {
        if self.som.by_dim.is_kept() {
            self.som.weights = self.som.by_dim.rows();
        }
        self.som
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn winner_is_the_nearest_weight_vector() {
        let mut som = Som::new(Grid::new(1, 3), 2, 10.0, 1.0, SomDistance::Euclidean, &mut Rng::new(0));
        som.weights = vec![0.0, 0.0, 5.0, 5.0, 10.0, 0.0];
        som.by_dim = ByDimension::of(&som.weights, 2);
        let mut s = SomScratch::default();
        assert_eq!(som.winner(&[4.0, 4.0], &mut s), 1);
        assert_eq!(som.winner(&[9.0, 1.0], &mut s), 2);
    }

    #[test]
    fn one_pass_step_is_the_bits_of_a_step_then_an_activity() {
        for distance in [SomDistance::Euclidean, SomDistance::SquaredEuclidean] {
            let mut rng = Rng::new(11);
            let mut one_pass = Som::new(Grid::new(9, 7), 13, 50.0, 10.0, distance, &mut rng);
            let mut two_pass = one_pass.clone();
            let (mut s1, mut s2) = (SomScratch::default(), SomScratch::default());
            let (mut a1, mut a2) = (vec![0.0; 63], vec![0.0; 63]);
            for step in 0..200 {
                let x: Vec<f32> = (0..13).map(|_| rng.next_f32() * 3.0).collect();
                let (alpha, rho) = (0.1 * 0.99f32.powi(step), (9.0 * 0.97f32.powi(step)).max(1.0));
                let w1 = one_pass.train_step_with_activity(&x, alpha, rho, &mut s1, &mut a1);
                let w2 = two_pass.train_step(&x, alpha, rho, &mut s2);
                two_pass.activity(&x, &mut s2, &mut a2);
                assert_eq!(w1, w2);
                assert!(a1.iter().zip(&a2).all(|(a, b)| a.to_bits() == b.to_bits()), "{distance:?} step {step}");
            }
            assert_eq!(one_pass, two_pass);
        }
    }

    #[test]
    fn a_training_loop_is_the_bits_of_its_steps() {
        for dim in [12, 20] {
            let mut rng = Rng::new(2);
            let mut stepped = Som::new(Grid::new(10, 12), dim, 1e6, 10.0, SomDistance::SquaredEuclidean, &mut rng);
            let mut looped = stepped.clone().training();
            let mut scratch = SomScratch::default();
            for step in 0..300 {
                let x: Vec<f32> = (0..dim).map(|_| rng.next_f32()).collect();
                let (alpha, rho) = (0.1 * 0.99f32.powi(step), (10.0 * 0.98f32.powi(step)).max(1.0));
                assert_eq!(looped.train_step(&x, alpha, rho), stepped.train_step(&x, alpha, rho, &mut scratch), "dim {dim} step {step}");
            }
            assert_eq!(looped.finish(), stepped, "dim {dim}");
        }
    }

    #[test]
    fn activity_uses_the_unsquared_distance_by_default() {
        let mut som = Som::new(Grid::new(1, 2), 1, 2.0, 1.0, SomDistance::Euclidean, &mut Rng::new(0));
        som.weights = vec![0.0, 3.0];
        som.by_dim = ByDimension::of(&som.weights, 1);
        let mut out = [0.0; 2];
        som.activity(&[1.0], &mut SomScratch::default(), &mut out);
        // z = [1, 2]: y = exp(-(z - 1) / 2).
        assert!((out[0] - 1.0).abs() < 1e-7 && (out[1] - (-0.5f32).exp()).abs() < 1e-6);
        som.distance = SomDistance::SquaredEuclidean;
        som.activity(&[1.0], &mut SomScratch::default(), &mut out);
        // z = [1, 4]: y = exp(-(z - 1) / 2).
        assert!((out[1] - (-1.5f32).exp()).abs() < 1e-6);
    }
}
