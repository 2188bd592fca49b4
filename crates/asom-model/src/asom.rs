//! Layer 2: the associative self-organizing map (eqs. 1-8) with one external input (r = 1): its
//! own total activity at the previous step. Fed back that activity with the native input
//! removed, the map continues a trajectory it has learned: internal simulation. Each formula
//! is a short method named for what it computes and cited by its equation number; a change
//! here is a change of the model, to be measured (docs/model.md).
//!
//! Layout for speed: the external weights form a 900 x 900 matrix, stored input-major (row q
//! holds the weight of external input q at every neuron). The fed-back activity is peaked, so
//! only its few non-zero entries (see `feedback_threshold`) are visited: an activity or an
//! update of eq. 8 touches k contiguous rows instead of the whole matrix.

use serde::{Deserialize, Serialize};

use crate::config::{AsomConfig, ExternalActivity, Recurrence, SimulationMode, TrainingWinner};
use wide::f32x8;

use crate::map::{argmax, contrast_activity, lanes_from, pull_towards_each, ByDimension, Grid, Neighbourhood};
use crate::rng::Rng;
use crate::two_threads::Chooser;

mod split;

/// The sparse total activity of the previous step: the external input x^e(t).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Feedback {
    pub indices: Vec<u32>,
    pub values: Vec<f32>,
}

impl Feedback {
    pub fn clear(&mut self) {
        self.indices.clear();
        self.values.clear();
    }

    pub fn len(&self) -> usize {
        self.indices.len()
    }

    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }

    /// Keeps the entries of `total` above `threshold` times its maximum (and above zero), at
    /// most `max_entries` of them (the largest; ties go to the lower index), in index order.
    fn set_from(&mut self, total: &[f32], threshold: f32, max_entries: usize) {
        self.clear();
        self.push_above(total, feedback_cut(threshold, largest_or_zero(total)), |i| i as u32);
        self.keep_largest(max_entries);
    }

    /// Appends the entries of `values` above `cut`, in order, each numbered `index(its
    /// position)`.
    fn push_above(&mut self, values: &[f32], cut: f32, index: impl Fn(usize) -> u32) {
        // Eight entries compared at once, and only the set bits of the mask visited: an
        // activity is peaked, so most groups of eight have none (simulation calls this every
        // step of every map).
        let mut chunks = values.chunks_exact(8);
        for (c, chunk) in (&mut chunks).enumerate() {
            let mut above = lanes_from(chunk, 0).simd_gt(f32x8::splat(cut)).to_bitmask();
            while above != 0 {
                let k = above.trailing_zeros() as usize;
                self.indices.push(index(c * 8 + k));
                self.values.push(chunk[k]);
                above &= above - 1;
            }
        }
        let whole = values.len() - chunks.remainder().len();
        for (i, &v) in chunks.remainder().iter().enumerate() {
            if v > cut {
                self.indices.push(index(whole + i));
                self.values.push(v);
            }
        }
    }

    /// The entries of two parts of a map (each in index order) in index order: what
    /// [`Feedback::push_above`] over the whole map would have kept.
    fn merge_from(&mut self, a: &Feedback, b: &Feedback) {
        self.clear();
        let (mut i, mut j) = (0, 0);
        while i < a.len() || j < b.len() {
            let from_a = j == b.len() || (i < a.len() && a.indices[i] < b.indices[j]);
            let (part, k) = if from_a { (a, &mut i) } else { (b, &mut j) };
            self.indices.push(part.indices[*k]);
            self.values.push(part.values[*k]);
            *k += 1;
        }
    }

    /// Keeps the `max_entries` largest entries (ties go to the lower index), in index order.
    fn keep_largest(&mut self, max_entries: usize) {
        if self.indices.len() > max_entries {
            let mut ranked: Vec<(f32, u32)> = self.values.iter().copied().zip(self.indices.iter().copied()).collect();
            let by_value = |a: &(f32, u32), b: &(f32, u32)| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1));
            ranked.select_nth_unstable_by(max_entries - 1, by_value);
            ranked.truncate(max_entries);
            ranked.sort_unstable_by_key(|&(_, i)| i);
            self.clear();
            for (v, i) in ranked {
                self.indices.push(i);
                self.values.push(v);
            }
        }
    }
}

/// The value an activity's entry must exceed to be fed back: `threshold` times the activity's
/// largest value, and above zero.
fn feedback_cut(threshold: f32, largest: f32) -> f32 {
    (threshold * largest).max(0.0)
}

/// The largest of `values` and 0 (`fold(0.0, f32::max)` over finite values), eight lanes at
/// a time: a maximum is exact, so the order does not matter.
fn largest_or_zero(values: &[f32]) -> f32 {
    let mut chunks = values.chunks_exact(8);
    let mut lanes = f32x8::ZERO;
    for chunk in &mut chunks {
        lanes = lanes.max(lanes_from(chunk, 0));
    }
    chunks.remainder().iter().chain(&lanes.to_array()).copied().fold(0.0f32, f32::max)
}

/// `out += sum_q (scale * v_q) * row_q` over the fed-back entries: the sparse product of eqs.
/// 4 and its cosine variant. Four rows at a time, so `out` is loaded and stored a quarter as
/// often while the weight rows stream through (the hot loop of internal simulation).
fn accumulate_rows(out: &mut [f32], weights: &[f32], n: usize, feedback: &Feedback, scale: f32) {
    let row = |q: u32| &weights[q as usize * n..(q as usize + 1) * n];
    let mut idx = feedback.indices.chunks_exact(4);
    let mut val = feedback.values.chunks_exact(4);
    for (q, v) in (&mut idx).zip(&mut val) {
        let (r0, r1, r2, r3) = (row(q[0]), row(q[1]), row(q[2]), row(q[3]));
        let (c0, c1, c2, c3) = (v[0] * scale, v[1] * scale, v[2] * scale, v[3] * scale);
        for ((((o, &w0), &w1), &w2), &w3) in out.iter_mut().zip(r0).zip(r1).zip(r2).zip(r3) {
            *o += (c0 * w0 + c1 * w1) + (c2 * w2 + c3 * w3);
        }
    }
    for (&q, &v) in idx.remainder().iter().zip(val.remainder()) {
        let c = v * scale;
        for (o, &w) in out.iter_mut().zip(row(q)) {
            *o += c * w;
        }
    }
}

/// Eq. 5 with r = 1, neuron by neuron: Y = (y^n + y^e) / 2.
fn total_activity(native: &[f32], external: &[f32], total: &mut [f32]) {
    for ((t, &yn), &ye) in total.iter_mut().zip(native).zip(external) {
        *t = 0.5 * (yn + ye);
    }
}

/// Eq. 8's y^n - y^e, neuron by neuron.
fn difference_into(native: &[f32], external: &[f32], delta: &mut [f32]) {
    for ((d, &yn), &ye) in delta.iter_mut().zip(native).zip(external) {
        *d = yn - ye;
    }
}

/// Eq. 8 on the neurons whose external weights are `weights` (input-major, `delta.len()`
/// neurons per input): the row of every fed-back input q moves by `beta x^e_q scale delta`.
/// `sq_norms`, when kept (the Euclidean variant), follows each weight it changes.
fn learn_external_of(weights: &mut [f32], sq_norms: &mut [f32], feedback: &Feedback, delta: &[f32], beta: f32, scale: f32) {
    let n = delta.len();
    for (&q, &v) in feedback.indices.iter().zip(&feedback.values) {
        let c = beta * v * scale;
        let row = &mut weights[q as usize * n..(q as usize + 1) * n];
        if sq_norms.is_empty() {
            for (w, &d) in row.iter_mut().zip(delta) {
                *w += c * d;
            }
        } else {
            for ((w, &d), s) in row.iter_mut().zip(delta).zip(sq_norms.iter_mut()) {
                let new = *w + c * d;
                *s += new * new - *w * *w;
                *w = new;
            }
        }
    }
}

/// ||w^e_n||^2 of each neuron into `norms`, from input-major external weights with
/// `norms.len()` neurons per input (summed over the inputs in order).
fn squared_norms_into(weights: &[f32], norms: &mut [f32]) {
    norms.fill(0.0);
    for row in weights.chunks_exact(norms.len()) {
        for (s, &w) in norms.iter_mut().zip(row) {
            *s += w * w;
        }
    }
}

/// Scratch buffers and the fed-back activity of one sequence being run through the map.
#[derive(Clone, Debug)]
pub struct AsomState {
    pub feedback: Feedback,
    /// y^n of the last step (eq. 3).
    pub native: Vec<f32>,
    /// y^e of the last step (eq. 4 or its cosine variant).
    pub external: Vec<f32>,
    /// Y of the last step (eq. 5).
    pub total: Vec<f32>,
    distances: Vec<f32>,
    neighbourhood: Neighbourhood,
    delta: Vec<f32>,
    /// The native input of the zero-padding simulation.
    zero_input: Vec<f32>,
    /// The previous training step's winner (`asom.recurrence = "on-change"`).
    previous_winner: Option<usize>,
}

impl AsomState {
    /// Forgets the previous activity: the start of a new sequence.
    pub fn reset(&mut self) {
        self.feedback.clear();
        self.previous_winner = None;
    }
}

/// An A-SOM's weights and the settings its activity depends on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Asom {
    grid: Grid,
    native_dim: usize,
    sigma: f32,
    s_exp: f32,
    external: ExternalActivity,
    external_sigma: f32,
    feedback_threshold: f32,
    feedback_max_entries: usize,
    simulation: SimulationMode,
    training_winner: TrainingWinner,
    recurrence: Recurrence,
    /// w^n, neuron-major: `native_weights[n * native_dim + d]`.
    native_weights: Vec<f32>,
    /// w^e, input-major: `external_weights[q * neurons + n]`.
    external_weights: Vec<f32>,
    /// ||w^e_n||^2 per neuron, kept for the Euclidean variant only (empty otherwise); derived,
    /// so not stored in files.
    #[serde(skip)]
    external_sq_norms: Vec<f32>,
    /// The native weights dimension-major, for short native inputs; derived.
    #[serde(skip)]
    native_by_dim: ByDimension,
}

/// The winners of a run through the map, and optionally its total activity at every step.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    pub winners: Vec<usize>,
    /// How many leading steps had native input; the rest were simulated.
    pub observed: usize,
    pub activities: Vec<Vec<f32>>,
}

impl Asom {
    /// A map with weights drawn uniformly from [0, 1), as the paper initialises them.
    pub fn new(config: &AsomConfig, native_dim: usize, rng: &mut Rng) -> Self {
        let grid = Grid::new(config.rows, config.cols);
        let neurons = grid.neurons();
        let native_weights = (0..neurons * native_dim).map(|_| rng.next_f32()).collect();
        let external_weights = (0..neurons * neurons).map(|_| rng.next_f32()).collect();
        let mut asom = Asom {
            grid,
            native_dim,
            sigma: config.sigma,
            s_exp: config.s_exp,
            external: config.external,
            external_sigma: config.external_sigma,
            feedback_threshold: config.feedback_threshold,
            feedback_max_entries: config.feedback_max_entries,
            simulation: config.simulation,
            training_winner: config.training_winner,
            recurrence: config.recurrence,
            native_weights,
            external_weights,
            external_sq_norms: Vec::new(),
            native_by_dim: ByDimension::default(),
        };
        asom.refresh_derived();
        asom
    }

    pub fn grid(&self) -> Grid {
        self.grid
    }

    pub fn native_dim(&self) -> usize {
        self.native_dim
    }

    pub fn native_weights(&self) -> &[f32] {
        &self.native_weights
    }

    /// Checks that a decoded map's arrays fit its sizes, then rebuilds derived data.
    pub(crate) fn check_and_refresh(&mut self) -> Result<(), String> {
        let n = self.grid.neurons();
        if n == 0 || self.native_dim == 0 {
            return Err("A-SOM has an empty grid or a zero native dimension".into());
        }
        if self.native_weights.len() != n * self.native_dim {
            return Err(format!("A-SOM native weights: {} values for {n} x {}", self.native_weights.len(), self.native_dim));
        }
        if self.external_weights.len() != n * n {
            return Err(format!("A-SOM external weights: {} values for {n} x {n}", self.external_weights.len()));
        }
        if self.native_weights.iter().chain(&self.external_weights).any(|w| !w.is_finite()) {
            return Err("A-SOM weights contain NaN or infinity".into());
        }
        self.refresh_derived();
        Ok(())
    }

    fn refresh_derived(&mut self) {
        self.native_by_dim = ByDimension::of(&self.native_weights, self.native_dim);
        self.refresh_external_norms();
    }

    fn refresh_external_norms(&mut self) {
        if self.external != ExternalActivity::Euclidean {
            self.external_sq_norms.clear();
            return;
        }
        let mut norms = vec![0.0f32; self.grid.neurons()];
        squared_norms_into(&self.external_weights, &mut norms);
        self.external_sq_norms = norms;
    }

    /// Fresh state for a new sequence.
    pub fn start(&self) -> AsomState {
        let n = self.grid.neurons();
        AsomState {
            feedback: Feedback::default(),
            native: vec![0.0; n],
            external: vec![0.0; n],
            total: vec![0.0; n],
            distances: vec![0.0; n],
            neighbourhood: Neighbourhood::default(),
            delta: vec![0.0; n],
            zero_input: vec![0.0; self.native_dim],
            previous_winner: None,
        }
    }

    /// Eqs. 2-3: the native activity y^n for a native input.
    fn native_activity(&self, native_input: &[f32], state: &mut AsomState) {
        self.native_by_dim.squared_distances(&self.native_weights, native_input, &mut state.distances);
        contrast_activity(&state.distances, self.sigma, self.s_exp, &mut state.native);
    }

    /// The factor each fed-back value is multiplied by before it meets the weights: the cosine
    /// variant uses the unit-length input, the Euclidean one the raw input.
    fn input_scale(&self, feedback: &Feedback) -> f32 {
        match self.external {
            ExternalActivity::Cosine => {
                let norm = feedback.values.iter().map(|v| v * v).sum::<f32>().sqrt();
                if norm > 0.0 { 1.0 / norm } else { 0.0 }
            }
            ExternalActivity::Euclidean => 1.0,
        }
    }

    /// Eq. 4 (Euclidean, as printed) or the original A-SOM's dot product with the normalised
    /// input (cosine): the external activity y^e from the previous total activity.
    fn external_activity(&self, state: &mut AsomState) {
        self.external_activity_of(&self.external_weights, &self.external_sq_norms, &state.feedback, &mut state.external);
    }

    /// [`Asom::external_activity`] for the neurons whose external weights are `weights`
    /// (input-major, `out.len()` neurons per input) and, for the Euclidean variant, whose
    /// squared norms are `sq_norms`: the whole map, or one thread's part of it.
    fn external_activity_of(&self, weights: &[f32], sq_norms: &[f32], feedback: &Feedback, out: &mut [f32]) {
        let n = out.len();
        match self.external {
            ExternalActivity::Cosine => {
                out.fill(0.0);
                accumulate_rows(out, weights, n, feedback, self.input_scale(feedback));
            }
            ExternalActivity::Euclidean => {
                // ||x - w||^2 = ||x||^2 - 2 x.w + ||w||^2, with ||w||^2 kept per neuron.
                let x2: f32 = feedback.values.iter().map(|v| v * v).sum();
                for (o, &s) in out.iter_mut().zip(sq_norms) {
                    *o = s + x2;
                }
                accumulate_rows(out, weights, n, feedback, -2.0);
                let inv = -1.0 / self.external_sigma;
                for o in out.iter_mut() {
                    *o = (o.max(0.0) * inv).exp();
                }
            }
        }
    }

    /// Eq. 5 with r = 1.
    fn combine(state: &mut AsomState) {
        total_activity(&state.native, &state.external, &mut state.total);
    }

    /// Eq. 6, and the total activity becomes the next step's external input.
    fn finish_step(&self, state: &mut AsomState) -> usize {
        let winner = argmax(&state.total);
        state.feedback.set_from(&state.total, self.feedback_threshold, self.feedback_max_entries);
        winner
    }

    /// One step with native input: returns the winner (eq. 6).
    pub fn observe(&self, state: &mut AsomState, native_input: &[f32]) -> usize {
        debug_assert_eq!(native_input.len(), self.native_dim);
        self.native_activity(native_input, state);
        self.external_activity(state);
        Self::combine(state);
        self.finish_step(state)
    }

    /// One step without native input: internal simulation.
    pub fn imagine(&self, state: &mut AsomState) -> usize {
        match self.simulation {
            SimulationMode::ExternalOnly => {
                self.external_activity(state);
                state.native.fill(0.0);
                state.total.copy_from_slice(&state.external);
                self.finish_step(state)
            }
            SimulationMode::ZeroPadding => {
                let zeros = std::mem::take(&mut state.zero_input);
                let winner = self.observe(state, &zeros);
                state.zero_input = zeros;
                winner
            }
            SimulationMode::Reperceive => {
                self.external_activity(state);
                let pointed = argmax(&state.external);
                let posture = &self.native_weights[pointed * self.native_dim..(pointed + 1) * self.native_dim];
                self.native_activity(posture, state);
                Self::combine(state);
                self.finish_step(state)
            }
        }
    }

    /// One training step: activity, eq. 7 on the native weights around the winner, eq. 8 on the
    /// external weights of the inputs that were active. Returns the winner.
    pub fn train_step(&mut self, state: &mut AsomState, native_input: &[f32], alpha: f32, rho: f32, beta: f32) -> usize {
        self.native_activity(native_input, state);
        self.external_activity(state);
        Self::combine(state);
        let winner = match self.training_winner {
            TrainingWinner::Native => argmax(&state.native),
            TrainingWinner::Total => argmax(&state.total),
        };
        // Eq. 7.
        self.grid.neighbourhood_into(winner, rho, &mut state.neighbourhood);
        let (by_dim, g) = (&mut self.native_by_dim, &state.neighbourhood);
        pull_towards_each(&mut self.native_weights, native_input, alpha, &g.rows, &g.cols, |n, w| by_dim.moved(n, w));
        let moved = state.previous_winner.replace(winner) != Some(winner);
        if moved || self.recurrence == Recurrence::EveryFrame {
            self.learn_external(state, beta);
        }
        state.feedback.set_from(&state.total, self.feedback_threshold, self.feedback_max_entries);
        winner
    }

    /// Eq. 8 alone, the native weights left as they are: one step teaching the recurrence on
    /// an observed input (issue 18's class-conditioned recurrence experiment). Returns the
    /// native winner.
    pub fn train_recurrence_step(&mut self, state: &mut AsomState, native_input: &[f32], beta: f32) -> usize {
        self.native_activity(native_input, state);
        self.external_activity(state);
        Self::combine(state);
        let winner = argmax(&state.native);
        self.learn_external(state, beta);
        state.feedback.set_from(&state.total, self.feedback_threshold, self.feedback_max_entries);
        winner
    }

    /// The neuron the fed-back activity alone points to (eq. 4's largest external activity):
    /// the map's one-step-ahead guess, before the next input is seen.
    pub fn expected_winner(&self, state: &mut AsomState) -> usize {
        self.external_activity(state);
        argmax(&state.external)
    }

    /// Eq. 8: w^e_q += beta x^e_q (y^n - y^e) for every active input q.
    fn learn_external(&mut self, state: &mut AsomState, beta: f32) {
        let scale = self.input_scale(&state.feedback);
        difference_into(&state.native, &state.external, &mut state.delta);
        learn_external_of(&mut self.external_weights, &mut self.external_sq_norms, &state.feedback, &state.delta, beta, scale);
    }

    /// Called after each training sequence: recompute derived norms so rounding cannot drift.
    pub(crate) fn end_of_sequence(&mut self) {
        if self.external == ExternalActivity::Euclidean {
            self.refresh_external_norms();
        }
    }

    /// This map, ready for a loop of training steps ([`AsomTraining`]).
    pub fn training(self) -> AsomTraining {
        let state = self.start();
        AsomTraining { asom: self, state, chooser: Chooser::default(), split: None }
    }

    /// Runs a sequence: the observed frames with native input, then `simulate_steps` steps
    /// of internal simulation. `keep_activity` records the total activity map of each step.
    pub fn run(&self, observed: &[Vec<f32>], simulate_steps: usize, keep_activity: bool) -> Trajectory {
        let mut state = self.start();
        let mut winners = Vec::with_capacity(observed.len() + simulate_steps);
        let mut activities = Vec::new();
        for x in observed {
            winners.push(self.observe(&mut state, x));
            if keep_activity {
                activities.push(state.total.clone());
            }
        }
        for _ in 0..simulate_steps {
            winners.push(self.imagine(&mut state));
            if keep_activity {
                activities.push(state.total.clone());
            }
        }
        Trajectory { winners, observed: observed.len(), activities }
    }

    /// Mean distance of each input to its best-matching native weight vector.
    pub fn quantization_error(&self, inputs: &[Vec<f32>]) -> f32 {
        crate::map::quantization_error(&self.native_weights, inputs)
    }
}

/// One step of the A-SOM's training loop: which input, at which rates of eqs. 7 and 8, and
/// where the training sequences begin and end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AsomTrainingStep {
    pub input: usize,
    pub alpha: f32,
    pub rho: f32,
    pub beta: f32,
    /// The first frame of a sequence: the fed-back activity is forgotten before it.
    pub starts_sequence: bool,
    /// The last frame of a sequence: [`Asom::end_of_sequence`] follows it.
    pub ends_sequence: bool,
}

/// An A-SOM in a loop of training steps, which may run on two threads
/// ([`AsomTraining::train_steps`]); the same bits as that many [`Asom::train_step`] calls.
pub struct AsomTraining {
    asom: Asom,
    /// The fed-back activity and the last winner, carried from step to step and from call to
    /// call: a call may end inside a sequence.
    state: AsomState,
    /// One thread or two for the next chunk of steps.
    chooser: Chooser,
    /// While the chooser splits: the map and the state, which `asom` and `state` then are not.
    split: Option<split::Split>,
}

impl AsomTraining {
    /// [`Asom::train_step`] for every step, `inputs[step.input]` at the step's rates, the
    /// fed-back activity forgotten where a sequence starts and [`Asom::end_of_sequence`]
    /// where one ends. With `threads` >= 2 a map whose native weights have a dimension-major
    /// copy may be split between this thread and a second one ([`split`]), chunk by chunk,
    /// whenever that is faster on the machine as it is loaded now ([`Chooser`]); the same
    /// bits whichever runs.
    pub fn train_steps<I: AsRef<[f32]> + Sync>(&mut self, inputs: &[I], steps: &[AsomTrainingStep], threads: usize) {
        let splittable = threads >= 2 && self.asom.grid.rows >= 2 && self.asom.native_by_dim.is_kept();
        self.train_steps_in_chunks(inputs, steps, splittable.then_some(split::CHUNK));
    }

    /// [`AsomTraining::train_steps`] in chunks of `chunk` steps, each on one thread or split
    /// between two as the chooser says; without a chunk size, on one thread throughout.
    fn train_steps_in_chunks<I: AsRef<[f32]> + Sync>(&mut self, inputs: &[I], steps: &[AsomTrainingStep], chunk: Option<usize>) {
        let AsomTraining { asom, state, chooser, split } = self;
        chooser.run_in_chunks(steps, chunk, |_, part, two| {
            if two {
                split.get_or_insert_with(|| split::Split::gather(asom, state)).train(asom, inputs, part);
                return;
            }
            if let Some(parts) = split.take() {
                parts.scatter(asom, state);
            }
            for step in part {
                if step.starts_sequence {
                    state.reset();
                }
                asom.train_step(state, inputs[step.input].as_ref(), step.alpha, step.rho, step.beta);
                if step.ends_sequence {
                    asom.end_of_sequence();
                }
            }
        });
    }

    /// The trained map.
    pub fn finish(mut self) -> Asom {
        if let Some(parts) = self.split.take() {
            parts.scatter(&mut self.asom, &mut self.state);
        }
        self.asom
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny(external: ExternalActivity) -> (Asom, AsomConfig) {
        let config = AsomConfig {
            rows: 2,
            cols: 2,
            sigma: 4.0,
            s_exp: 2.0,
            external,
            external_sigma: 2.0,
            feedback_threshold: 0.0,
            feedback_max_entries: 4,
            ..Default::default()
        };
        let mut asom = Asom::new(&config, 2, &mut Rng::new(1));
        asom.native_weights = vec![0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 1.0];
        asom.external_weights = vec![
            0.1, 0.2, 0.3, 0.4, //
            0.5, 0.6, 0.7, 0.8, //
            0.0, 0.0, 0.0, 0.0, //
            1.0, 0.0, 0.0, 0.0,
        ];
        asom.refresh_derived();
        (asom, config)
    }

    /// The fed-back entries as they were chosen before (issue 21): a branch per entry.
    fn kept_one_by_one(total: &[f32], threshold: f32) -> (Vec<u32>, Vec<f32>) {
        let max = total.iter().copied().fold(0.0f32, f32::max);
        let cut = (threshold * max).max(0.0);
        total.iter().enumerate().filter(|(_, &v)| v > cut).map(|(i, &v)| (i as u32, v)).unzip()
    }

    #[test]
    fn feedback_keeps_the_entries_a_branch_per_entry_kept() {
        let mut rng = Rng::new(21);
        let mut f = Feedback::default();
        for len in [0, 1, 7, 8, 9, 225, 900, 901] {
            for threshold in [0.0, 0.2, 0.9] {
                let total: Vec<f32> = (0..len).map(|i| if i % 5 == 0 { 0.0 } else { rng.next_f32() - 0.3 }).collect();
                f.set_from(&total, threshold, usize::MAX);
                let (indices, values) = kept_one_by_one(&total, threshold);
                assert_eq!((f.indices.clone(), f.values.clone()), (indices, values), "{len} entries, threshold {threshold}");
            }
        }
    }

    #[test]
    fn native_activity_follows_eqs_2_and_3() {
        let (asom, _) = tiny(ExternalActivity::Cosine);
        let mut s = asom.start();
        asom.native_activity(&[1.0, 0.0], &mut s);
        // z = [1, 0, 2, 1]; y = exp(-2 (z - 0) / 4).
        let expected = [(-0.5f32).exp(), 1.0, (-1.0f32).exp(), (-0.5f32).exp()];
        for (a, b) in s.native.iter().zip(expected) {
            assert!((a - b).abs() < 1e-6);
        }
    }

    #[test]
    fn cosine_external_activity_is_the_dot_product_with_the_unit_input() {
        let (asom, _) = tiny(ExternalActivity::Cosine);
        let mut s = asom.start();
        s.feedback = Feedback { indices: vec![0, 1], values: vec![3.0, 4.0] };
        asom.external_activity(&mut s);
        // x_hat = (0.6, 0.8): y^e_n = 0.6 w[0][n] + 0.8 w[1][n].
        let expected = [0.46, 0.6, 0.74, 0.88];
        for (a, b) in s.external.iter().zip(expected) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }

    #[test]
    fn euclidean_external_activity_follows_eq_4() {
        let (asom, _) = tiny(ExternalActivity::Euclidean);
        let mut s = asom.start();
        s.feedback = Feedback { indices: vec![1], values: vec![0.5] };
        asom.external_activity(&mut s);
        let x = [0.0f32, 0.5, 0.0, 0.0];
        for n in 0..4 {
            let d2: f32 = (0..4).map(|q| (x[q] - asom.external_weights[q * 4 + n]).powi(2)).sum();
            let expected = (-d2 / 2.0).exp();
            assert!((s.external[n] - expected).abs() < 1e-6, "{n}: {} vs {expected}", s.external[n]);
        }
    }

    #[test]
    fn total_activity_is_the_mean_of_native_and_external_eq_5() {
        let (asom, _) = tiny(ExternalActivity::Cosine);
        let mut s = asom.start();
        s.feedback = Feedback { indices: vec![3], values: vec![1.0] };
        let winner = asom.observe(&mut s, &[0.0, 1.0]);
        for n in 0..4 {
            assert!((s.total[n] - 0.5 * (s.native[n] + s.external[n])).abs() < 1e-7);
        }
        // Native peak at neuron 2 (distance 0) plus external weight 0 there; neuron 0 gets
        // external 1.0 but native exp(-0.5): 0.5 (1 + 0) < 0.5 (0.6065 + 1.0).
        assert_eq!(winner, 0);
    }

    #[test]
    fn external_update_follows_eq_8() {
        let (mut asom, _) = tiny(ExternalActivity::Cosine);
        let mut s = asom.start();
        s.feedback = Feedback { indices: vec![1], values: vec![2.0] };
        let before = asom.external_weights.clone();
        asom.native_activity(&[1.0, 1.0], &mut s);
        let yn = s.native.clone();
        asom.external_activity(&mut s);
        let ye = s.external.clone();
        s.feedback = Feedback { indices: vec![1], values: vec![2.0] };
        asom.train_step(&mut s, &[1.0, 1.0], 0.0, 1.0, 0.5);
        // Unit input: x_hat_1 = 1; w[1][n] += 0.5 * 1 * (y^n - y^e); other rows unchanged.
        for n in 0..4 {
            let expected = before[4 + n] + 0.5 * (yn[n] - ye[n]);
            assert!((asom.external_weights[4 + n] - expected).abs() < 1e-6);
            assert_eq!(asom.external_weights[n], before[n]);
        }
    }

    #[test]
    fn on_change_recurrence_learns_only_when_the_winner_moves() {
        for (recurrence, learns_while_staying) in [(Recurrence::EveryFrame, true), (Recurrence::OnChange, false)] {
            let (mut asom, _) = tiny(ExternalActivity::Cosine);
            asom.recurrence = recurrence;
            let mut s = asom.start();
            // Neuron 2's posture twice: the second step has feedback but the same winner.
            asom.train_step(&mut s, &[0.0, 1.0], 0.0, 1.0, 0.5);
            let before = asom.external_weights.clone();
            asom.train_step(&mut s, &[0.0, 1.0], 0.0, 1.0, 0.5);
            assert_eq!(asom.external_weights != before, learns_while_staying, "{recurrence:?}");
            // Then neuron 1's posture: the winner moved, and both rules learn the move.
            let before = asom.external_weights.clone();
            asom.train_step(&mut s, &[1.0, 0.0], 0.0, 1.0, 0.5);
            assert_ne!(asom.external_weights, before, "{recurrence:?}");
            // A new sequence forgets the previous winner.
            s.reset();
            assert_eq!(s.previous_winner, None);
        }
    }

    #[test]
    fn reperceiving_perceives_the_posture_the_external_activity_points_at() {
        let (mut asom, _) = tiny(ExternalActivity::Cosine);
        asom.simulation = SimulationMode::Reperceive;
        let mut s = asom.start();
        s.feedback = Feedback { indices: vec![3], values: vec![1.0] };
        // Row 3 of the external weights points at neuron 0 (weight 1.0, the others 0).
        let winner = asom.imagine(&mut s);
        let mut seen = asom.start();
        asom.native_activity(&[0.0, 0.0], &mut seen);
        assert_eq!(s.native, seen.native, "neuron 0's posture (0, 0), perceived");
        for n in 0..4 {
            assert!((s.total[n] - 0.5 * (s.native[n] + s.external[n])).abs() < 1e-7);
        }
        assert_eq!(winner, 0);
    }

    #[test]
    fn euclidean_norms_stay_exact_through_updates() {
        let (mut asom, _) = tiny(ExternalActivity::Euclidean);
        let mut s = asom.start();
        for t in 0..20 {
            asom.train_step(&mut s, &[(t % 3) as f32 * 0.5, 0.2], 0.1, 1.0, 0.3);
        }
        let cached = asom.external_sq_norms.clone();
        asom.refresh_derived();
        for (a, b) in cached.iter().zip(&asom.external_sq_norms) {
            assert!((a - b).abs() < 1e-4);
        }
    }

    #[test]
    fn feedback_keeps_only_entries_above_the_threshold() {
        let mut f = Feedback::default();
        f.set_from(&[0.5, 0.001, 1.0, 0.0, -0.2], 0.01, 900);
        assert_eq!(f.indices, vec![0, 2]);
        f.set_from(&[0.5, 0.001, 1.0, 0.0, -0.2], 0.0, 900);
        assert_eq!(f.indices, vec![0, 1, 2]);
        // Capped: the two largest, in index order; the tie at 0.5 goes to the lower index.
        f.set_from(&[0.5, 0.001, 1.0, 0.5, -0.2], 0.0, 2);
        assert_eq!((f.indices.clone(), f.values.clone()), (vec![0, 2], vec![0.5, 1.0]));
    }

    #[test]
    fn teaching_the_recurrence_alone_leaves_the_native_map_and_learns_what_follows() {
        let (mut asom, _) = tiny(ExternalActivity::Cosine);
        let native = asom.native_weights.clone();
        let (a, b) = ([0.0, 0.0], [1.0, 0.0]); // the postures of neurons 0 and 1
        let expected_after_a = |asom: &Asom| {
            let mut state = asom.start();
            asom.observe(&mut state, &a);
            asom.expected_winner(&mut state)
        };
        assert_ne!(expected_after_a(&asom), 1, "untaught, the map does not expect b");
        for _ in 0..200 {
            let mut state = asom.start();
            asom.train_recurrence_step(&mut state, &a, 0.3);
            asom.train_recurrence_step(&mut state, &b, 0.3);
        }
        assert_eq!(asom.native_weights, native, "eq. 7 is not applied");
        assert_eq!(asom.native_by_dim.rows(), native, "the dimension-major copy stays the same");
        assert_eq!(expected_after_a(&asom), 1, "having seen a, the map now expects b's neuron");
    }
}
