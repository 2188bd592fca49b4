//! The A-SOM's training loop on two threads (issue 21). The grid rows alternate between the
//! calling thread (even rows) and a helper (odd rows, so both hold half of eq. 7's
//! neighbourhood wherever the winner falls). Each part keeps its neurons' native weights as a
//! dimension-major matrix of its own, and its neurons' columns of the external weights (every
//! external input's row, cut to the part's neurons), so eqs. 2-5, 7 and 8 run on a part's
//! neurons alone. The parts meet twice a step:
//! - after eq. 2, to swap their smallest distances (eq. 3's reference) and the entries of the
//!   last step's total activity that each fed back (eq. 1's x^e for this step);
//! - after eq. 5, to swap their best neurons (eq. 6) and their largest total activities (the
//!   cut of the next feedback).
//!
//! Both parts then hold the same fed-back activity, the same winner and the same cut. Every
//! value is computed by the same kernels, neuron for neuron, as on one thread
//! ([`Asom::train_step`]), so the map is the same bits (tested below).

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;

use super::{difference_into, feedback_cut, largest_or_zero, learn_external_of, squared_norms_into, total_activity, Asom, AsomState, AsomTrainingStep, Feedback};
use crate::config::{Recurrence, TrainingWinner};
use crate::map::{argmax_with_value, contrast_activity_from, pull_towards_by_dim, smallest, squared_distances_by_dim, Grid, Neighbourhood};
use crate::two_threads::{larger, packed, unpacked, wait_until, Abandoned, Leaving};

/// Steps per chunk between two choices of one thread or two: a step takes some 7-25
/// microseconds, so a chunk lasts tens of milliseconds, against tens of microseconds to start
/// the helper.
pub(super) const CHUNK: usize = 2048;

/// The map split into its two parts, which hold its weights and the fed-back activity from
/// one chunk of steps to the next while the chooser keeps splitting (copying the map into its
/// parts and back costs about a millisecond, a step some microseconds).
pub(super) struct Split {
    parts: [Part; 2],
}

impl Split {
    /// The parts of `asom`, starting from `state`; the caller checked that the grid has two
    /// rows or more and that the native weights have a dimension-major copy.
    pub(super) fn gather(asom: &Asom, state: &AsomState) -> Self {
        Split { parts: [0, 1].map(|side| Part::gather(asom, state, (side..asom.grid.rows).step_by(2).collect())) }
    }

    /// `steps` on this thread (even grid rows) and a helper (odd rows). `map` gives the
    /// settings only: its weights are the parts' until [`Split::scatter`].
    pub(super) fn train<I: AsRef<[f32]> + Sync>(&mut self, map: &Asom, inputs: &[I], steps: &[AsomTrainingStep]) {
        let meeting = Meeting::default();
        let [near, far] = &mut self.parts;
        std::thread::scope(|scope| {
            let meeting = &meeting;
            scope.spawn(move || {
                let _leaving = Leaving(&meeting.abandoned);
                // Abandoned: the other side panicked, and the scope passes its panic on.
                let _ = far.run(1, map, inputs, steps, meeting);
            });
            let _leaving = Leaving(&meeting.abandoned);
            let _ = near.run(0, map, inputs, steps, meeting);
        });
    }

    /// Writes the parts back into `asom`, and the fed-back activity and the last winner into
    /// `state`, as one thread would have left them.
    pub(super) fn scatter(self, asom: &mut Asom, state: &mut AsomState) {
        for part in &self.parts {
            part.scatter(asom);
        }
        asom.native_weights = asom.native_by_dim.rows();
        let [near, far] = &self.parts;
        if near.pending {
            state.feedback.merge_from(&near.above, &far.above);
            state.feedback.keep_largest(asom.feedback_max_entries);
        } else {
            state.feedback.clone_from(&near.feedback);
        }
        state.previous_winner = near.previous_winner;
    }
}

/// One thread's grid rows of the map (in increasing order): their neurons' weights, the
/// activities of the step, and the fed-back activity both parts share.
struct Part {
    rows: Vec<usize>,
    /// w^n of this part's neurons, dimension-major.
    native_by_dim: Vec<f32>,
    /// w^e of this part's neurons: `external_weights[q * neurons + k]` for its k-th neuron.
    external_weights: Vec<f32>,
    /// ||w^e||^2 of this part's neurons (the Euclidean variant only).
    external_sq_norms: Vec<f32>,
    distances: Vec<f32>,
    native: Vec<f32>,
    external: Vec<f32>,
    total: Vec<f32>,
    delta: Vec<f32>,
    neighbourhood: Neighbourhood,
    row_factor: Vec<f32>,
    rates: Vec<f32>,
    /// The whole map's fed-back activity, the same in both parts.
    feedback: Feedback,
    previous_winner: Option<usize>,
    /// This part's entries of the last step's total activity above the cut (numbered in the
    /// whole map), and whether they are still to be fed back.
    above: Feedback,
    pending: bool,
    /// The other part's entries, as the first meeting brought them.
    theirs: Feedback,
}

impl Part {
    /// The part of `asom` that holds grid rows `rows`, starting from `state`.
    fn gather(asom: &Asom, state: &AsomState, rows: Vec<usize>) -> Self {
        let (grid, dim) = (asom.grid, asom.native_dim);
        let (neurons, cols, own) = (grid.neurons(), grid.cols, rows.len() * grid.cols);
        let by_dim = asom.native_by_dim.copy();
        let mut native_by_dim = Vec::with_capacity(own * dim);
        for d in 0..dim {
            for &row in &rows {
                native_by_dim.extend_from_slice(&by_dim[d * neurons + row * cols..][..cols]);
            }
        }
        let mut external_weights = Vec::with_capacity(neurons * own);
        for q in 0..neurons {
            for &row in &rows {
                external_weights.extend_from_slice(&asom.external_weights[q * neurons + row * cols..][..cols]);
            }
        }
        let external_sq_norms = if asom.external_sq_norms.is_empty() {
            Vec::new()
        } else {
            rows.iter().flat_map(|&row| asom.external_sq_norms[row * cols..][..cols].iter().copied()).collect()
        };
        Part {
            rows,
            native_by_dim,
            external_weights,
            external_sq_norms,
            distances: vec![0.0; own],
            native: vec![0.0; own],
            external: vec![0.0; own],
            total: vec![0.0; own],
            delta: vec![0.0; own],
            neighbourhood: Neighbourhood::default(),
            row_factor: Vec::new(),
            rates: Vec::new(),
            feedback: state.feedback.clone(),
            previous_winner: state.previous_winner,
            above: Feedback::default(),
            pending: false,
            theirs: Feedback::default(),
        }
    }

    /// Writes this part's weights back into the whole map (the native weights into their
    /// dimension-major copy).
    fn scatter(&self, asom: &mut Asom) {
        let (grid, dim) = (asom.grid, asom.native_dim);
        let (neurons, cols, own) = (grid.neurons(), grid.cols, self.rows.len() * grid.cols);
        let by_dim = asom.native_by_dim.copy_mut();
        for d in 0..dim {
            for (k, &row) in self.rows.iter().enumerate() {
                by_dim[d * neurons + row * cols..][..cols].copy_from_slice(&self.native_by_dim[d * own + k * cols..][..cols]);
            }
        }
        for q in 0..neurons {
            for (k, &row) in self.rows.iter().enumerate() {
                asom.external_weights[q * neurons + row * cols..][..cols].copy_from_slice(&self.external_weights[q * own + k * cols..][..cols]);
            }
        }
        if !self.external_sq_norms.is_empty() {
            for (k, &row) in self.rows.iter().enumerate() {
                asom.external_sq_norms[row * cols..][..cols].copy_from_slice(&self.external_sq_norms[k * cols..][..cols]);
            }
        }
    }

    /// Every step on this part, meeting the other side twice a step.
    fn run<I: AsRef<[f32]>>(&mut self, side: usize, map: &Asom, inputs: &[I], steps: &[AsomTrainingStep], meeting: &Meeting) -> Result<(), Abandoned> {
        for (t, step) in steps.iter().enumerate() {
            let x = inputs[step.input].as_ref();
            if step.starts_sequence {
                self.feedback.clear();
                self.previous_winner = None;
                self.pending = false;
            }
            // Eq. 2, then the first meeting: eq. 3's reference and this step's x^e.
            squared_distances_by_dim(&self.native_by_dim, x, &mut self.distances);
            let z_min = smallest(&self.distances);
            let their_min = meeting.swap_smallest_and_above(side, 2 * t + 1, z_min, &self.above, &mut self.theirs)?;
            if self.pending {
                self.feedback.merge_from(&self.above, &self.theirs);
                self.feedback.keep_largest(map.feedback_max_entries);
            }
            self.activities(map, z_min.min(their_min));
            // Eq. 6 and the next feedback's cut from the second meeting.
            let mine = (self.best(map), largest_or_zero(&self.total));
            let (theirs, their_largest) = meeting.swap_best(side, 2 * t + 2, mine)?;
            let winner = larger(mine.0, theirs);
            self.learn(map, x, step, winner);
            self.above.clear();
            let cut = feedback_cut(map.feedback_threshold, mine.1.max(their_largest));
            let (grid, rows) = (map.grid, &self.rows);
            self.above.push_above(&self.total, cut, |k| map_neuron(rows, grid, k) as u32);
            self.pending = true;
            if step.ends_sequence {
                self.end_of_sequence();
            }
        }
        Ok(())
    }

    /// Eqs. 3, 4 (or its cosine variant) and 5 for this part's neurons, given the map's
    /// smallest distance.
    fn activities(&mut self, map: &Asom, z_min: f32) {
        contrast_activity_from(z_min, &self.distances, map.sigma, map.s_exp, &mut self.native);
        map.external_activity_of(&self.external_weights, &self.external_sq_norms, &self.feedback, &mut self.external);
        total_activity(&self.native, &self.external, &mut self.total);
    }

    /// This part's candidate for eq. 6 (numbered in the whole map) and its activity.
    fn best(&self, map: &Asom) -> (usize, f32) {
        let activity = match map.training_winner {
            TrainingWinner::Native => &self.native,
            TrainingWinner::Total => &self.total,
        };
        let (k, value) = argmax_with_value(activity);
        (map_neuron(&self.rows, map.grid, k), value)
    }

    /// Eq. 7 on this part's rows around the map's winner, then eq. 8 on its neurons' columns.
    fn learn(&mut self, map: &Asom, x: &[f32], step: &AsomTrainingStep, winner: usize) {
        map.grid.neighbourhood_into(winner, step.rho, &mut self.neighbourhood);
        self.row_factor.clear();
        self.row_factor.extend(self.rows.iter().map(|&row| self.neighbourhood.rows[row]));
        pull_towards_by_dim(&mut self.native_by_dim, x, step.alpha, &self.row_factor, &self.neighbourhood.cols, &mut self.rates);
        let moved = self.previous_winner.replace(winner) != Some(winner);
        if moved || map.recurrence == Recurrence::EveryFrame {
            difference_into(&self.native, &self.external, &mut self.delta);
            let scale = map.input_scale(&self.feedback);
            learn_external_of(&mut self.external_weights, &mut self.external_sq_norms, &self.feedback, &self.delta, step.beta, scale);
        }
    }

    /// [`Asom::end_of_sequence`] for this part's neurons.
    fn end_of_sequence(&mut self) {
        if !self.external_sq_norms.is_empty() {
            squared_norms_into(&self.external_weights, &mut self.external_sq_norms);
        }
    }
}

/// The whole map's number of the k-th neuron of the part that holds grid rows `rows`.
fn map_neuron(rows: &[usize], grid: Grid, k: usize) -> usize {
    rows[k / grid.cols] * grid.cols + k % grid.cols
}

/// Where the two sides meet: each side's progress (2 t + 1 and 2 t + 2 after step t's two
/// meetings) and what it brings. A side writes a slot before announcing its progress
/// (release) and reads the other's after seeing it (acquire); it writes a slot again only
/// after the other side has reached the next meeting, which it does only after reading it.
#[derive(Default)]
struct Meeting {
    progress: [AtomicUsize; 2],
    smallest: [AtomicU32; 2],
    above: [Mutex<Feedback>; 2],
    best: [AtomicU64; 2],
    largest: [AtomicU32; 2],
    abandoned: AtomicBool,
}

impl Meeting {
    fn arrive_and_wait(&self, side: usize, stage: usize) -> Result<(), Abandoned> {
        self.progress[side].store(stage, Ordering::Release);
        wait_until(&self.progress[1 - side], &self.abandoned, stage)
    }

    /// The first meeting of a step: each side's smallest distance and last step's entries
    /// above the cut.
    fn swap_smallest_and_above(&self, side: usize, stage: usize, z_min: f32, above: &Feedback, theirs: &mut Feedback) -> Result<f32, Abandoned> {
        self.smallest[side].store(z_min.to_bits(), Ordering::Relaxed);
        self.above[side].lock().expect("a part's fed-back entries").clone_from(above);
        self.arrive_and_wait(side, stage)?;
        theirs.clone_from(&self.above[1 - side].lock().expect("a part's fed-back entries"));
        Ok(f32::from_bits(self.smallest[1 - side].load(Ordering::Relaxed)))
    }

    /// The second meeting: each side's best neuron and largest total activity.
    fn swap_best(&self, side: usize, stage: usize, (best, largest): ((usize, f32), f32)) -> Result<((usize, f32), f32), Abandoned> {
        self.best[side].store(packed(best), Ordering::Relaxed);
        self.largest[side].store(largest.to_bits(), Ordering::Relaxed);
        self.arrive_and_wait(side, stage)?;
        Ok((unpacked(self.best[1 - side].load(Ordering::Relaxed)), f32::from_bits(self.largest[1 - side].load(Ordering::Relaxed))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{AsomConfig, ExternalActivity, SimulationMode};
    use crate::rng::Rng;

    /// `count` steps over `inputs` inputs in sequences of 1 to 12 frames, the rates decaying
    /// as in training.
    fn steps(inputs: usize, count: usize, rows: usize, rng: &mut Rng) -> Vec<AsomTrainingStep> {
        let mut steps = Vec::with_capacity(count);
        let mut left = 0;
        for t in 0..count {
            let starts_sequence = left == 0;
            if starts_sequence {
                left = 1 + (rng.next_f32() * 12.0) as usize;
            }
            left -= 1;
            steps.push(AsomTrainingStep {
                input: (rng.next_f32() * inputs as f32) as usize % inputs,
                alpha: 0.1 * 0.99f32.powi(t as i32),
                rho: (rows as f32 * 0.97f32.powi(t as i32)).max(1.0),
                beta: 0.35 * 0.995f32.powi(t as i32),
                starts_sequence,
                ends_sequence: left == 0 || t + 1 == count,
            });
        }
        steps
    }

    /// A change to Table 1's A-SOM settings.
    type Vary = fn(&mut AsomConfig);

    fn map(rows: usize, cols: usize, dim: usize, vary: impl FnOnce(&mut AsomConfig), rng: &mut Rng) -> Asom {
        let mut config = AsomConfig { rows, cols, ..AsomConfig::default() };
        vary(&mut config);
        Asom::new(&config, dim, rng)
    }

    #[test]
    fn two_threads_train_the_bits_of_one() {
        // Table 1's map and smaller ones; odd and even row counts; both external activities,
        // both winners, both recurrences; a feedback capped below what the cut keeps; ties.
        let cases: [(usize, usize, usize, Vary); 6] = [
            (30, 30, 12, |_| {}),
            (9, 7, 5, |c| c.external = ExternalActivity::Euclidean),
            (2, 5, 15, |c| c.training_winner = TrainingWinner::Total),
            (3, 1, 3, |c| c.recurrence = Recurrence::EveryFrame),
            (6, 11, 12, |c| c.feedback_max_entries = 5),
            (5, 4, 2, |c| c.simulation = SimulationMode::ZeroPadding),
        ];
        for (rows, cols, dim, vary) in cases {
            let mut rng = Rng::new(rows as u64 * 100 + cols as u64);
            let mut start = map(rows, cols, dim, vary, &mut rng);
            if rows == 5 {
                // Every neuron alike: ties everywhere, which the first neuron must win.
                start.native_weights.iter_mut().for_each(|w| *w = 0.5);
                start.external_weights.iter_mut().for_each(|w| *w = 0.25);
                start.refresh_derived();
            }
            let inputs: Vec<Vec<f32>> = (0..13).map(|_| (0..dim).map(|_| rng.next_f32() * 1.5).collect()).collect();
            let steps = steps(inputs.len(), 300, rows, &mut rng);
            let mut one = start.clone().training();
            one.train_steps_in_chunks(&inputs, &steps, None);
            let mut two = start.clone();
            let mut state = two.start();
            let mut split = Split::gather(&two, &state);
            split.train(&two, &inputs, &steps);
            split.scatter(&mut two, &mut state);
            assert_eq!(state.feedback, one.state.feedback, "{rows} x {cols}: the last fed-back activity");
            assert_eq!(state.previous_winner, one.state.previous_winner);
            assert_eq!(two, one.asom, "{rows} x {cols}: the trained map");
            assert_eq!(two.native_by_dim, one.asom.native_by_dim, "{rows} x {cols}: the dimension-major copy");
            assert_eq!(two.external_sq_norms, one.asom.external_sq_norms);
            assert_ne!(two, start, "the map learned");
        }
    }

    #[test]
    fn switching_between_one_thread_and_two_chunk_by_chunk_keeps_the_bits() {
        for external in [ExternalActivity::Cosine, ExternalActivity::Euclidean] {
            let mut rng = Rng::new(5);
            let start = map(8, 6, 12, |c| c.external = external, &mut rng);
            let inputs: Vec<Vec<f32>> = (0..9).map(|_| (0..12).map(|_| rng.next_f32()).collect()).collect();
            let steps = steps(inputs.len(), 500, 8, &mut rng);
            // One thread throughout; chunks of 7 and 64 steps (so the chooser tries both ways
            // and switches, inside sequences too); chunks of 7 in calls of 100 steps (the split
            // and the chooser carried from call to call); and the public loop.
            let mut runs = Vec::new();
            for chunk in [None, Some(7), Some(64)] {
                let mut training = start.clone().training();
                training.train_steps_in_chunks(&inputs, &steps, chunk);
                runs.push(training.finish());
            }
            let mut training = start.clone().training();
            for part in steps.chunks(100) {
                training.train_steps_in_chunks(&inputs, part, Some(7));
            }
            runs.push(training.finish());
            let mut training = start.clone().training();
            training.train_steps(&inputs, &steps, 2);
            runs.push(training.finish());
            for run in &runs[1..] {
                assert_eq!(*run, runs[0], "{external:?}");
            }
        }
    }

    #[test]
    fn a_panic_on_one_side_reaches_the_caller_and_releases_the_other() {
        let mut rng = Rng::new(4);
        let asom = map(6, 6, 3, |_| {}, &mut rng);
        let state = asom.start();
        // The last step's input is too short for the helper's rows and the caller's alike.
        let inputs = vec![vec![0.5; 3], vec![0.5; 1]];
        let mut steps = steps(1, 50, 6, &mut rng);
        steps.last_mut().expect("steps").input = 1;
        let mut split = Split::gather(&asom, &state);
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| split.train(&asom, &inputs, &steps)));
        assert!(outcome.is_err(), "the panic is passed on, and neither side kept the scope waiting");
    }
}
