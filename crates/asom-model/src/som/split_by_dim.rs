//! A map of short rows trained on its dimension-major copy (the SOM architecture's first
//! layer in phase I) on two threads (issue 21). The grid rows alternate between the calling
//! thread (even rows) and a helper (odd rows, so both hold half of eq. 7's neighbourhood
//! wherever the winner falls); each part keeps its rows as a dimension-major matrix of its own.
//! Every step each part measures its neurons (eq. 2), the parts swap their nearest neurons
//! (eq. 6: the winner), and each part moves its own neurons (eq. 7). That is one meeting a
//! step: a part's next measurement needs only its own neurons. Every value is computed by the
//! same kernels, neuron for neuron, as on one thread ([`super::SomTraining::train_step`]), so
//! the map is the same bits (tested below).

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};

use crate::two_threads::{nearer, packed, unpacked, wait_until, Abandoned, Leaving};
use super::TrainingStep;
use crate::config::SomDistance;
use crate::map::{argmin_with_value, pull_towards_by_dim, squared_distances_by_dim, Grid, Neighbourhood};

/// Steps per chunk between two choices of one thread or two: a first-layer step takes a few
/// microseconds, so a chunk lasts a few milliseconds, against tens of microseconds to start
/// the helper.
pub(super) const CHUNK: usize = 2048;

/// Eq. 7 for `steps` on the dimension-major weights `by_dim` of a `grid` map (`dim` values per
/// neuron), on this thread and a helper; the caller checked that the grid has two rows or more.
pub(super) fn train<I: AsRef<[f32]> + Sync>(by_dim: &mut [f32], grid: Grid, distance: SomDistance, inputs: &[I], steps: &[TrainingStep]) {
    let dim = by_dim.len() / grid.neurons();
    let mut parts = [0, 1].map(|side| Part::gather(by_dim, grid, dim, (side..grid.rows).step_by(2).collect()));
    let exchange = Exchange::default();
    let [near, far] = &mut parts;
    std::thread::scope(|scope| {
        let exchange = &exchange;
        scope.spawn(move || {
            let _leaving = Leaving(&exchange.abandoned);
            // Abandoned: the other side panicked, and the scope passes its panic on.
            let _ = far.run(1, grid, distance, inputs, steps, exchange);
        });
        let _leaving = Leaving(&exchange.abandoned);
        let _ = near.run(0, grid, distance, inputs, steps, exchange);
    });
    for part in &parts {
        part.scatter(by_dim, grid, dim);
    }
}

/// One thread's grid rows of the map (in increasing order) as a dimension-major matrix, and
/// its buffers.
struct Part {
    rows: Vec<usize>,
    by_dim: Vec<f32>,
    net_input: Vec<f32>,
    row_factor: Vec<f32>,
    rates: Vec<f32>,
    neighbourhood: Neighbourhood,
}

impl Part {
    /// The part of `by_dim` (the whole map's copy) that holds grid rows `rows`.
    fn gather(by_dim: &[f32], grid: Grid, dim: usize, rows: Vec<usize>) -> Self {
        let (neurons, cols) = (grid.neurons(), grid.cols);
        let mut own = Vec::with_capacity(rows.len() * cols * dim);
        for d in 0..dim {
            for &row in &rows {
                own.extend_from_slice(&by_dim[d * neurons + row * cols..][..cols]);
            }
        }
        let net_input = vec![0.0; rows.len() * cols];
        Part { rows, by_dim: own, net_input, row_factor: Vec::new(), rates: Vec::new(), neighbourhood: Neighbourhood::default() }
    }

    /// Writes this part's rows back into the whole map's copy.
    fn scatter(&self, by_dim: &mut [f32], grid: Grid, dim: usize) {
        let (neurons, cols) = (grid.neurons(), grid.cols);
        let own_neurons = self.rows.len() * cols;
        for d in 0..dim {
            for (k, &row) in self.rows.iter().enumerate() {
                by_dim[d * neurons + row * cols..][..cols].copy_from_slice(&self.by_dim[d * own_neurons + k * cols..][..cols]);
            }
        }
    }

    /// Every step on this part, meeting the other side once a step.
    fn run<I: AsRef<[f32]>>(&mut self, side: usize, grid: Grid, distance: SomDistance, inputs: &[I], steps: &[TrainingStep], exchange: &Exchange) -> Result<(), Abandoned> {
        for (t, step) in steps.iter().enumerate() {
            let x = inputs[step.input].as_ref();
            let mine = self.measure(grid, distance, x);
            let winner = nearer(mine, exchange.swap(side, t, mine)?);
            self.pull(grid, x, step, winner);
        }
        Ok(())
    }

    /// Eq. 2 for this part's neurons: its nearest neuron (numbered in the whole map) and its
    /// net input.
    fn measure(&mut self, grid: Grid, distance: SomDistance, x: &[f32]) -> (usize, f32) {
        squared_distances_by_dim(&self.by_dim, x, &mut self.net_input);
        distance.to_net_inputs(&mut self.net_input);
        let (nearest, z) = argmin_with_value(&self.net_input);
        (self.rows[nearest / grid.cols] * grid.cols + nearest % grid.cols, z)
    }

    /// Eq. 7 on this part's rows around the map's winner.
    fn pull(&mut self, grid: Grid, x: &[f32], step: &TrainingStep, winner: usize) {
        grid.neighbourhood_into(winner, step.rho, &mut self.neighbourhood);
        self.row_factor.clear();
        self.row_factor.extend(self.rows.iter().map(|&row| self.neighbourhood.rows[row]));
        pull_towards_by_dim(&mut self.by_dim, x, step.alpha, &self.row_factor, &self.neighbourhood.cols, &mut self.rates);
    }
}

/// Where the two sides meet once a step: each side's progress (t + 1 after step t's nearest
/// neuron) and its nearest neuron of step t in slot t % 2. A side writes slot t % 2 again only
/// at step t + 2, after it saw the other side reach step t + 1, which the other side does only
/// after reading step t's slot.
#[derive(Default)]
struct Exchange {
    progress: [AtomicUsize; 2],
    nearest: [[AtomicU64; 2]; 2],
    abandoned: AtomicBool,
}

impl Exchange {
    fn swap(&self, side: usize, t: usize, nearest: (usize, f32)) -> Result<(usize, f32), Abandoned> {
        self.nearest[side][t % 2].store(packed(nearest), Ordering::Relaxed);
        self.progress[side].store(t + 1, Ordering::Release);
        wait_until(&self.progress[1 - side], &self.abandoned, t + 1)?;
        Ok(unpacked(self.nearest[1 - side][t % 2].load(Ordering::Relaxed)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::som::split::tests::steps;
    use crate::som::Som;

    #[test]
    fn two_threads_train_the_first_layer_bits_of_one() {
        // Odd and even row counts, rows shorter than a vector, a lone odd row, ties.
        for (rows, cols, dim, distance) in [(30, 30, 12, SomDistance::SquaredEuclidean), (9, 7, 5, SomDistance::Euclidean), (2, 5, 15, SomDistance::Euclidean), (3, 1, 3, SomDistance::SquaredEuclidean), (6, 11, 12, SomDistance::SquaredEuclidean)] {
            let mut rng = Rng::new(rows as u64 * 100 + cols as u64);
            let mut start = Som::new(Grid::new(rows, cols), dim, 2.0, 10.0, distance, &mut rng);
            if rows == 9 {
                // Every neuron alike: ties everywhere, which the first neuron must win.
                start.weights.iter_mut().for_each(|w| *w = 0.5);
                start.by_dim = crate::map::ByDimension::of(&start.weights, dim);
            }
            assert!(start.by_dim.is_kept(), "{rows} x {cols} x {dim} trains on its copy");
            let inputs: Vec<Vec<f32>> = (0..13).map(|_| (0..dim).map(|_| rng.next_f32() * 1.5).collect()).collect();
            let steps = steps(inputs.len(), 300, rows, &mut rng);
            let mut one = start.clone().training();
            for step in &steps {
                one.train_step(&inputs[step.input], step.alpha, step.rho);
            }
            let mut two = start.clone().training();
            train(two.som.by_dim.copy_mut(), two.som.grid, distance, &inputs, &steps);
            let (one, two) = (one.finish(), two.finish());
            assert_eq!(one, two, "{rows} x {cols}: the trained map");
            assert_ne!(one, start, "the map learned");
        }
    }

    #[test]
    fn switching_between_one_thread_and_two_chunk_by_chunk_keeps_the_first_layer_bits() {
        let mut rng = Rng::new(5);
        let start = Som::new(Grid::new(8, 6), 12, 2.0, 10.0, SomDistance::SquaredEuclidean, &mut rng);
        let inputs: Vec<Vec<f32>> = (0..9).map(|_| (0..12).map(|_| rng.next_f32()).collect()).collect();
        let steps = steps(inputs.len(), 500, 8, &mut rng);
        // One thread throughout; chunks of 7 and 64 steps, so the chooser tries both ways and
        // switches; and the public loop, whose chunks are longer than these steps.
        let mut runs = Vec::new();
        for chunk in [None, Some(7), Some(64)] {
            let mut som = start.clone().training();
            som.train_steps_in_chunks(&inputs, &steps, chunk);
            runs.push(som.finish());
        }
        let mut som = start.clone().training();
        som.train_steps(&inputs, &steps, 2);
        runs.push(som.finish());
        for run in &runs[1..] {
            assert_eq!(*run, runs[0]);
        }
    }
}
