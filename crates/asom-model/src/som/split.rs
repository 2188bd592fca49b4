//! Phase II's SOM-layer loop on two threads (issue 21). Within every step the map's grid rows
//! are split between the calling thread (the near part, three rows in eight) and a helper
//! (the far part, the rest). Each part measures its neurons (eq. 2); the parts' nearest neurons
//! give the winner (eq. 6); each part moves its own neurons (eq. 7) and measures them again;
//! the parts' smallest net inputs give eq. 3's reference; each part writes its activity.
//! Every value is computed by the same operations in the same order as on one thread
//! ([`Som::train_step_with_activity`]), so the map and the activities are the same bits
//! (tested below): only which thread computes which neuron changes.
//!
//! The threads meet three times a step by spinning on counters: a step takes tens of
//! microseconds, and waking a sleeping thread would cost as much. The calling thread also
//! runs `after` (the output layer) while the helper already measures its part for the next
//! step, so the calling thread gets the smaller part.

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;

use super::{Som, TrainingStep};
use crate::two_threads::{nearer, packed, unpacked, wait_until, Abandoned, Leaving};
use crate::config::SomDistance;
use crate::map::{argmin_with_value, contrast_activity_from, pull_towards_each, smallest, squared_distance, squared_distances, Grid, Neighbourhood};

/// Steps per chunk between two choices of one thread or two (about 10-15 ms of phase II).
pub(super) const CHUNK: usize = 256;

const NEAR: usize = 0;
const FAR: usize = 1;

/// [`Som::train_with_activity`] on two threads; the caller checked that the map has two grid
/// rows or more and keeps no dimension-major copy.
pub(super) fn train_with_activity(som: &mut Som, inputs: &[Vec<f32>], steps: &[TrainingStep], mut after: impl FnMut(usize, &mut [f32])) {
    let shape = Shape { grid: som.grid, sigma: som.sigma, s_exp: som.s_exp, distance: som.distance };
    let (cols, dim) = (som.grid.cols, som.dim);
    let (mut near, mut far) = (Part::default(), Part::default());
    for (row, weights) in som.weights.chunks_exact_mut(cols * dim).enumerate() {
        let part = if is_near_row(row) { &mut near } else { &mut far };
        part.rows.push(row);
        part.weights.push(weights);
    }
    near.ready(cols);
    far.ready(cols);
    let meeting = Meeting::new(far.net_input.len());
    let far_rows = far.rows.clone();
    let mut steps_done = 0;
    std::thread::scope(|scope| {
        let meeting = &meeting;
        scope.spawn(move || {
            let _leaving = Leaving(&meeting.abandoned);
            far_side(&mut far, &shape, inputs, steps, meeting);
        });
        let _leaving = Leaving(&meeting.abandoned);
        let (mut own, mut activity) = (vec![0.0; near.net_input.len()], vec![0.0; shape.grid.neurons()]);
        for (t, step) in steps.iter().enumerate() {
            // Abandoned: the helper panicked, and the scope passes its panic on.
            let Ok(()) = near_step(&mut near, &far_rows, &shape, (&inputs[step.input], step, t), meeting, &mut own, &mut activity) else { return };
            after(t, &mut activity);
            steps_done += 1;
        }
    });
    assert_eq!(steps_done, steps.len(), "the helper left before the last step without a panic");
}

/// Whether grid row `row` is the near part's: three rows in eight, spread evenly, so that
/// both parts hold their share of eq. 7's neighbourhood wherever the winner is, and the near
/// part, whose thread also runs the output layer, the smaller share of the map.
fn is_near_row(row: usize) -> bool {
    (row * 3) % 8 < 3
}

/// What both parts need of the map besides their weights.
#[derive(Clone, Copy)]
struct Shape {
    grid: Grid,
    sigma: f32,
    s_exp: f32,
    distance: SomDistance,
}

/// One thread's grid rows of the map (in increasing order), their weights and net inputs
/// (the rows' neurons one after the other).
#[derive(Default)]
struct Part<'a> {
    rows: Vec<usize>,
    weights: Vec<&'a mut [f32]>,
    net_input: Vec<f32>,
    neighbourhood: Neighbourhood,
}

impl Part<'_> {
    fn ready(&mut self, cols: usize) {
        self.net_input = vec![0.0; self.rows.len() * cols];
    }

    /// Eq. 2 for this part's neurons; its nearest neuron (numbered in the whole map) and its
    /// net input.
    fn measure(&mut self, shape: &Shape, x: &[f32]) -> (usize, f32) {
        let cols = shape.grid.cols;
        for (weights, z) in self.weights.iter().zip(self.net_input.chunks_exact_mut(cols)) {
            squared_distances(weights, x, z);
        }
        shape.distance.to_net_inputs(&mut self.net_input);
        let (nearest, z) = argmin_with_value(&self.net_input);
        (self.rows[nearest / cols] * cols + nearest % cols, z)
    }

    /// Eq. 7 on this part around the map's winner, each moved neuron measured again; returns
    /// the part's smallest net input.
    fn pull(&mut self, shape: &Shape, x: &[f32], step: &TrainingStep, winner: usize) -> f32 {
        shape.grid.neighbourhood_into(winner, step.rho, &mut self.neighbourhood);
        let g = &self.neighbourhood;
        for ((&row, weights), net_input) in self.rows.iter().zip(self.weights.iter_mut()).zip(self.net_input.chunks_exact_mut(shape.grid.cols)) {
            pull_towards_each(weights, x, step.alpha, &g.rows[row..=row], &g.cols, |n, w| net_input[n] = shape.distance.net_input(squared_distance(w, x)));
        }
        smallest(&self.net_input)
    }

    /// Eq. 3 for this part's neurons, given the map's smallest net input.
    fn activity(&self, shape: &Shape, z_min: f32, out: &mut [f32]) {
        contrast_activity_from(z_min, &self.net_input, shape.sigma, shape.s_exp, out);
    }
}

/// The near part's share of step `t`: the whole map's activity in `activity`, the far
/// part's rows copied from the meeting.
fn near_step(near: &mut Part, far_rows: &[usize], shape: &Shape, (x, step, t): (&[f32], &TrainingStep, usize), meeting: &Meeting, own: &mut [f32], activity: &mut [f32]) -> Result<(), Abandoned> {
    let mine = near.measure(shape, x);
    let winner = nearer(mine, meeting.swap_nearest(NEAR, 3 * t + 1, mine)?);
    let z_min = near.pull(shape, x, step, winner);
    let z_min = z_min.min(meeting.swap_smallest(NEAR, 3 * t + 2, z_min)?);
    near.activity(shape, z_min, own);
    scatter(&near.rows, own, activity);
    meeting.wait(FAR, 3 * t + 3)?;
    scatter(far_rows, &meeting.far_activity.lock().expect("the far part's activity"), activity);
    meeting.arrive(NEAR, 3 * t + 3);
    Ok(())
}

/// A part's values (its rows one after the other) into their rows of the whole map.
fn scatter(rows: &[usize], part: &[f32], map: &mut [f32]) {
    let cols = part.len() / rows.len().max(1);
    for (&row, values) in rows.iter().zip(part.chunks_exact(cols)) {
        map[row * cols..(row + 1) * cols].copy_from_slice(values);
    }
}

/// The far part's thread: every step, then home.
fn far_side(far: &mut Part, shape: &Shape, inputs: &[Vec<f32>], steps: &[TrainingStep], meeting: &Meeting) {
    for (t, step) in steps.iter().enumerate() {
        let x = &inputs[step.input];
        let mine = far.measure(shape, x);
        let Ok(theirs) = meeting.swap_nearest(FAR, 3 * t + 1, mine) else { return };
        let z_min = far.pull(shape, x, step, nearer(mine, theirs));
        let Ok(their_min) = meeting.swap_smallest(FAR, 3 * t + 2, z_min) else { return };
        // The near thread copied last step's activity before it reached this step's second
        // meeting, so the buffer is free.
        far.activity(shape, z_min.min(their_min), &mut meeting.far_activity.lock().expect("the far part's activity"));
        meeting.arrive(FAR, 3 * t + 3);
    }
}

/// Where the two threads meet: each side's progress (3 t + stage for step t) and what it
/// brings to the meeting. A side writes its slot before announcing its progress (release)
/// and reads the other's slot after seeing it (acquire); neither writes a slot again before
/// the other has passed the meeting that reads it.
struct Meeting {
    progress: [AtomicUsize; 2],
    /// Each side's nearest neuron ([`packed`]).
    nearest: [AtomicU64; 2],
    smallest: [AtomicU32; 2],
    far_activity: Mutex<Vec<f32>>,
    abandoned: AtomicBool,
}

impl Meeting {
    fn new(far_neurons: usize) -> Self {
        Meeting {
            progress: [AtomicUsize::new(0), AtomicUsize::new(0)],
            nearest: [AtomicU64::new(0), AtomicU64::new(0)],
            smallest: [AtomicU32::new(0), AtomicU32::new(0)],
            far_activity: Mutex::new(vec![0.0; far_neurons]),
            abandoned: AtomicBool::new(false),
        }
    }

    fn arrive(&self, side: usize, stage: usize) {
        self.progress[side].store(stage, Ordering::Release);
    }

    /// Waits until `side` has reached `stage`.
    fn wait(&self, side: usize, stage: usize) -> Result<(), Abandoned> {
        wait_until(&self.progress[side], &self.abandoned, stage)
    }

    fn swap_nearest(&self, side: usize, stage: usize, nearest: (usize, f32)) -> Result<(usize, f32), Abandoned> {
        self.nearest[side].store(packed(nearest), Ordering::Relaxed);
        self.arrive(side, stage);
        self.wait(1 - side, stage)?;
        Ok(unpacked(self.nearest[1 - side].load(Ordering::Relaxed)))
    }

    fn swap_smallest(&self, side: usize, stage: usize, z: f32) -> Result<f32, Abandoned> {
        self.smallest[side].store(z.to_bits(), Ordering::Relaxed);
        self.arrive(side, stage);
        self.wait(1 - side, stage)?;
        Ok(f32::from_bits(self.smallest[1 - side].load(Ordering::Relaxed)))
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::rng::Rng;

    /// `count` steps over `inputs` inputs, alpha and rho decaying as in training.
    pub(in crate::som) fn steps(inputs: usize, count: usize, rows: usize, rng: &mut Rng) -> Vec<TrainingStep> {
        (0..count)
            .map(|t| TrainingStep {
                input: (rng.next_f32() * inputs as f32) as usize % inputs,
                alpha: 0.1 * 0.99f32.powi(t as i32),
                rho: (rows as f32 * 0.97f32.powi(t as i32)).max(1.0),
            })
            .collect()
    }

    #[test]
    fn two_threads_train_the_bits_of_one() {
        for (rows, cols, dim, distance) in
            [(9, 7, 19, SomDistance::Euclidean), (35, 35, 40, SomDistance::SquaredEuclidean), (2, 5, 16, SomDistance::Euclidean), (3, 1, 24, SomDistance::Euclidean)]
        {
            let mut rng = Rng::new(rows as u64);
            let mut start = Som::new(Grid::new(rows, cols), dim, 2.0, 10.0, distance, &mut rng);
            if rows == 9 {
                // Every neuron alike: ties everywhere, which the first neuron must win.
                start.weights.iter_mut().for_each(|w| *w = 0.5);
            }
            let inputs: Vec<Vec<f32>> = (0..11).map(|_| (0..dim).map(|_| rng.next_f32() * 1.5).collect()).collect();
            let steps = steps(inputs.len(), 150, rows, &mut rng);
            let mut runs = Vec::new();
            for split in [false, true] {
                let mut som = start.clone();
                let mut heard = Vec::new();
                let listen = |t, activity: &mut [f32]| heard.push((t, activity.iter().map(|a| a.to_bits()).collect::<Vec<_>>()));
                if split {
                    train_with_activity(&mut som, &inputs, &steps, listen);
                } else {
                    som.train_with_activity(&inputs, &steps, 1, listen);
                }
                runs.push((som, heard));
            }
            assert_eq!(runs[0].1.len(), steps.len());
            assert!(runs[0].1 == runs[1].1, "{rows} x {cols}: the activities after every step");
            assert_eq!(runs[0].0, runs[1].0, "{rows} x {cols}: the trained map");
            assert_ne!(runs[0].0, start, "the map learned");
        }
    }

    #[test]
    fn switching_between_one_thread_and_two_chunk_by_chunk_keeps_the_bits() {
        let mut rng = Rng::new(3);
        let start = Som::new(Grid::new(8, 6), 20, 2.0, 10.0, SomDistance::Euclidean, &mut rng);
        let inputs: Vec<Vec<f32>> = (0..9).map(|_| (0..20).map(|_| rng.next_f32()).collect()).collect();
        let steps = steps(inputs.len(), 400, 8, &mut rng);
        let mut runs = Vec::new();
        // One chunk on one thread; chunks of 7 and 64 steps, so the chooser tries both ways
        // and switches.
        for chunk in [None, Some(7), Some(64)] {
            let mut som = start.clone();
            let mut heard = Vec::new();
            som.train_in_chunks(&inputs, &steps, chunk, |t, a| heard.push((t, a.iter().map(|x| x.to_bits()).collect::<Vec<_>>())));
            runs.push((som, heard));
        }
        for run in &runs[1..] {
            assert!(run.1 == runs[0].1, "the activities after every step, in order");
            assert_eq!(run.0, runs[0].0);
        }
    }

    #[test]
    fn every_step_reaches_the_callback_however_the_threads_finish() {
        // Many short runs: each ends with the helper leaving while the caller finishes its
        // last step, the moment a wrongly ordered farewell would cut that step off.
        let mut rng = Rng::new(8);
        let start = Som::new(Grid::new(2, 3), 16, 2.0, 10.0, SomDistance::Euclidean, &mut rng);
        let inputs = vec![vec![0.25; 16], vec![0.75; 16]];
        let steps = steps(2, 3, 2, &mut rng);
        for _ in 0..2_000 {
            let mut heard = 0;
            train_with_activity(&mut start.clone(), &inputs, &steps, |_, _| heard += 1);
            assert_eq!(heard, steps.len());
        }
    }

    #[test]
    fn a_panic_in_the_callback_reaches_the_caller_and_stops_the_helper() {
        let mut rng = Rng::new(4);
        let mut som = Som::new(Grid::new(6, 6), 20, 2.0, 10.0, SomDistance::Euclidean, &mut rng);
        let inputs = vec![vec![0.5; 20]];
        let steps = steps(1, 50, 6, &mut rng);
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            train_with_activity(&mut som, &inputs, &steps, |t, _| assert!(t < 10, "the output layer failed"));
        }));
        assert!(outcome.is_err(), "the panic is passed on, and the helper did not keep the scope waiting");
    }
}
