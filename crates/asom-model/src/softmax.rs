//! Layers 4-5 replaced (not in the paper, `output.classifier = "softmax"`): a multinomial
//! logistic regression on the standardised ordered vectors.
//!
//! The paper's readout (a 40 x 40 SOM layer, then the output layer on its activity) holds
//! more neurons than there are training sequences, so it learns each training vector by
//! itself and decides much as the nearest training sequence would (on held-out training
//! subjects its accuracy was within 3.4 points of a 1-nearest-neighbour rule's on the same
//! ordered vectors in all nine folds measured). A person the maps never saw moves like nobody in the training set; a linear
//! rule over every component of the ordered vector weighs the components that separate the
//! actions and ignores those that only separate the people (docs/results.md, run 17).
//!
//! Fitting is full-batch gradient descent on the mean cross-entropy plus `l2 / 2 ||W||^2`
//! (the biases are not penalised), from zero weights, with backtracking: a step that would
//! raise the loss is not taken and the rate halves. No randomness, so a fit depends on its
//! vectors only, and a sum's order is fixed, so the same vectors give the same bits.

use serde::{Deserialize, Serialize};

use wide::f32x8;

use crate::map::{argmax, lanes_from};

/// How a softmax readout is fitted (`output.softmax_*` in the config).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoftmaxParams {
    pub epochs: usize,
    pub rate: f32,
    pub l2: f32,
}

/// A fitted softmax readout: the standardisation of its inputs and one weight row (plus
/// bias) per class.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Softmax {
    classes: usize,
    dim: usize,
    /// Per input component: the training mean.
    mean: Vec<f32>,
    /// Per input component: 1 / the training standard deviation (1 where it is ~0).
    inverse_sd: Vec<f32>,
    /// Class-major rows of `dim` weights.
    weights: Vec<f32>,
    biases: Vec<f32>,
}

/// Below this the component is constant over the training set and is left unscaled.
const CONSTANT_SD: f32 = 1e-6;

impl Softmax {
    /// Fits the readout on `vectors` (all `dim` long) with their class `labels`;
    /// `progress` hears of every finished epoch.
    pub fn fit(vectors: &[Vec<f32>], labels: &[usize], classes: usize, params: SoftmaxParams, progress: &mut dyn FnMut(usize)) -> Softmax {
        assert!(!vectors.is_empty() && vectors.len() == labels.len() && classes > 0, "a softmax readout needs labelled vectors");
        let dim = vectors[0].len();
        let (mean, inverse_sd) = standardisation(vectors, dim);
        let mut readout = Softmax { classes, dim, mean, inverse_sd, weights: vec![0.0; classes * dim], biases: vec![0.0; classes] };
        let inputs: Vec<Vec<f32>> = vectors.iter().map(|v| readout.standardise(v)).collect();
        let mut rate = params.rate;
        let mut current = readout.loss_and_gradient(&inputs, labels, params.l2);
        for epoch in 0..params.epochs {
            let mut trial = readout.clone();
            trial.step(&current, rate);
            let next = trial.loss_and_gradient(&inputs, labels, params.l2);
            if next.loss <= current.loss {
                readout = trial;
                current = next;
            } else {
                rate *= 0.5;
            }
            progress(epoch + 1);
        }
        readout
    }

    pub fn classes(&self) -> usize {
        self.classes
    }

    /// Inputs per vector (the ordered vector's length).
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The probability of every class for an ordered vector.
    pub fn scores(&self, vector: &[f32]) -> Vec<f32> {
        self.scores_within(vector, 0.0)
    }

    /// [`Softmax::scores`] with every standardised component bounded to +- `bound` (0: not
    /// bounded): what the training vectors never spanned cannot outweigh all the rest.
    pub fn scores_within(&self, vector: &[f32], bound: f32) -> Vec<f32> {
        let mut x = self.standardise(vector);
        if bound > 0.0 {
            x.iter_mut().for_each(|v| *v = v.clamp(-bound, bound));
        }
        let mut scores = self.logits(&x);
        softmax_in_place(&mut scores);
        scores
    }

    pub(crate) fn check(&self) -> Result<(), String> {
        let sizes = [self.mean.len(), self.inverse_sd.len(), self.weights.len(), self.biases.len()];
        if self.classes == 0 || self.dim == 0 || sizes != [self.dim, self.dim, self.classes * self.dim, self.classes] {
            return Err(format!("softmax readout: {sizes:?} numbers for {} classes over {} inputs", self.classes, self.dim));
        }
        let numbers = self.mean.iter().chain(&self.inverse_sd).chain(&self.weights).chain(&self.biases);
        if numbers.copied().any(|w| !w.is_finite()) {
            return Err("softmax readout: weights contain NaN or infinity".into());
        }
        Ok(())
    }

    fn standardise(&self, vector: &[f32]) -> Vec<f32> {
        vector.iter().zip(&self.mean).zip(&self.inverse_sd).map(|((v, m), s)| (v - m) * s).collect()
    }

    /// `b + dot(w, x)` for every class, four classes side by side ([`logits_of`]; a live
    /// prediction reads one of these per frame and map of the vote).
    fn logits(&self, x: &[f32]) -> Vec<f32> {
        let mut logits = vec![0.0; self.classes];
        logits_of(&self.weights, &self.biases, [x], [&mut logits]);
        logits
    }

    /// The mean cross-entropy (plus the L2 penalty) over standardised inputs, and its
    /// gradient with respect to the weights and biases.
    ///
    /// In phases, each over blocks of inputs and classes so that a weight or gradient row is
    /// read once for several inputs (issue 21: one dot product at a time waits on its adder,
    /// and a fit is 400 of these passes). Every logit is [`crate::map::dot`]'s sum and every gradient
    /// element adds the inputs' terms in their order, so the bits are those of the plain loop
    /// over one input at a time (tested against it below).
    fn loss_and_gradient(&self, inputs: &[Vec<f32>], labels: &[usize], l2: f32) -> Gradient {
        let n = inputs.len() as f32;
        let mut errors = self.all_logits(inputs);
        let mut loss = 0.0f64;
        for (p, &label) in errors.chunks_exact_mut(self.classes).zip(labels) {
            softmax_in_place(p);
            loss -= f64::from(p[label].max(f32::MIN_POSITIVE).ln());
            // The error of each class's probability, over the number of inputs.
            for (class, v) in p.iter_mut().enumerate() {
                *v = (*v - if class == label { 1.0 } else { 0.0 }) / n;
            }
        }
        let mut gradient = Gradient { loss: 0.0, weights: vec![0.0; self.weights.len()], biases: vec![0.0; self.classes] };
        for e in errors.chunks_exact(self.classes) {
            gradient.biases.iter_mut().zip(e).for_each(|(b, e)| *b += e);
        }
        accumulate_outer(&mut gradient.weights, &errors, inputs, self.classes);
        let penalty: f64 = self.weights.iter().map(|&w| f64::from(w) * f64::from(w)).sum();
        gradient.loss = loss / f64::from(n) + 0.5 * f64::from(l2) * penalty;
        for (g, w) in gradient.weights.iter_mut().zip(&self.weights) {
            *g += l2 * w;
        }
        gradient
    }

    /// [`Softmax::logits`] of every input, input-major: two inputs against four classes at a
    /// time.
    fn all_logits(&self, inputs: &[Vec<f32>]) -> Vec<f32> {
        let classes = self.classes;
        let mut logits = vec![0.0; inputs.len() * classes];
        let mut pairs = inputs.chunks_exact(2);
        let mut outs = logits.chunks_exact_mut(2 * classes);
        for (pair, out) in (&mut pairs).zip(&mut outs) {
            let (first, second) = out.split_at_mut(classes);
            logits_of(&self.weights, &self.biases, [&pair[0], &pair[1]], [first, second]);
        }
        if let [last] = pairs.remainder() {
            logits_of(&self.weights, &self.biases, [last], [outs.into_remainder()]);
        }
        logits
    }

    fn step(&mut self, gradient: &Gradient, rate: f32) {
        for (w, g) in self.weights.iter_mut().zip(&gradient.weights) {
            *w -= rate * g;
        }
        for (b, g) in self.biases.iter_mut().zip(&gradient.biases) {
            *b -= rate * g;
        }
    }

    /// The most probable class.
    pub fn classify(&self, vector: &[f32]) -> usize {
        argmax(&self.scores(vector))
    }
}

struct Gradient {
    loss: f64,
    weights: Vec<f32>,
    biases: Vec<f32>,
}

/// Per component: the mean and the inverse standard deviation over the training vectors.
fn standardisation(vectors: &[Vec<f32>], dim: usize) -> (Vec<f32>, Vec<f32>) {
    let n = vectors.len() as f64;
    let mut sum = vec![0.0f64; dim];
    for v in vectors {
        for (s, &x) in sum.iter_mut().zip(v) {
            *s += f64::from(x);
        }
    }
    let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
    let mut squares = vec![0.0f64; dim];
    for v in vectors {
        for ((s, &x), m) in squares.iter_mut().zip(v).zip(&mean) {
            *s += (f64::from(x) - m).powi(2);
        }
    }
    let inverse_sd = squares.iter().map(|s| (s / n).sqrt() as f32).map(|sd| if sd > CONSTANT_SD { 1.0 / sd } else { 1.0 }).collect();
    (mean.iter().map(|&m| m as f32).collect(), inverse_sd)
}

/// `b + dot(w, x)` for every class row `w` of `weights` (class-major, one bias each) and each
/// of the `I` inputs, written to `out`.
fn logits_of<const I: usize>(weights: &[f32], biases: &[f32], xs: [&[f32]; I], mut out: [&mut [f32]; I]) {
    let dim = xs[0].len();
    let mut quads = weights.chunks_exact(4 * dim);
    let mut at = 0;
    for quad in &mut quads {
        let dots = dots::<I, 4>(std::array::from_fn(|r| &quad[r * dim..(r + 1) * dim]), xs);
        for (o, d) in out.iter_mut().zip(dots) {
            for (k, d) in d.into_iter().enumerate() {
                o[at + k] = biases[at + k] + d;
            }
        }
        at += 4;
    }
    for row in quads.remainder().chunks_exact(dim) {
        let dots = dots::<I, 1>([row], xs);
        for (o, d) in out.iter_mut().zip(dots) {
            o[at] = biases[at] + d[0];
        }
        at += 1;
    }
}

/// [`crate::map::dot`] of each of `R` rows with each of `I` vectors, side by side: every one keeps its
/// own eight lanes, summed over the chunks in order, then across the lanes, then the tail,
/// as [`crate::map::dot`] does, so the same bits.
#[inline(always)]
fn dots<const I: usize, const R: usize>(rows: [&[f32]; R], xs: [&[f32]; I]) -> [[f32; R]; I] {
    let dim = xs[0].len();
    let whole = dim - dim % 8;
    let mut acc = [[f32x8::ZERO; R]; I];
    for start in (0..whole).step_by(8) {
        let w: [f32x8; R] = std::array::from_fn(|r| lanes_from(rows[r], start));
        for (acc, x) in acc.iter_mut().zip(xs) {
            let x = lanes_from(x, start);
            for (a, w) in acc.iter_mut().zip(w) {
                *a += w * x;
            }
        }
    }
    std::array::from_fn(|i| {
        std::array::from_fn(|r| {
            let tail: f32 = rows[r][whole..].iter().zip(&xs[i][whole..]).map(|(a, b)| a * b).sum();
            acc[i][r].to_array().iter().sum::<f32>() + tail
        })
    })
}

/// `gradient[class] += errors[i][class] x_i` over the inputs i in their order, four inputs
/// per pass over a gradient row; each element's adds are the plain loop's, in its order.
fn accumulate_outer(gradient: &mut [f32], errors: &[f32], inputs: &[Vec<f32>], classes: usize) {
    let dim = gradient.len() / classes;
    let mut quads = inputs.chunks_exact(4).zip(errors.chunks_exact(4 * classes));
    for (xs, e) in &mut quads {
        let xs = [&xs[0][..], &xs[1], &xs[2], &xs[3]];
        for (class, row) in gradient.chunks_exact_mut(dim).enumerate() {
            accumulate(row, std::array::from_fn(|i| e[i * classes + class]), xs);
        }
    }
    let done = inputs.len() - inputs.len() % 4;
    for (x, e) in inputs[done..].iter().zip(errors[done * classes..].chunks_exact(classes)) {
        for (row, &e) in gradient.chunks_exact_mut(dim).zip(e) {
            accumulate(row, [e], [x]);
        }
    }
}

/// `row += scale_i x_i` for the `I` vectors in their order (chunks rather than indices
/// into the row: without the bounds checks, 1.3x faster).
#[inline(always)]
fn accumulate<const I: usize>(row: &mut [f32], scale: [f32; I], xs: [&[f32]; I]) {
    let len = row.len();
    let xs: [&[f32]; I] = xs.map(|x| &x[..len]);
    let mut chunks = row.chunks_exact_mut(8);
    for (c, g) in (&mut chunks).enumerate() {
        let mut v = lanes_from(g, 0);
        for (s, x) in scale.iter().zip(xs) {
            v += f32x8::splat(*s) * lanes_from(x, c * 8);
        }
        g.copy_from_slice(&v.to_array());
    }
    let whole = len - chunks.into_remainder().len();
    for j in whole..len {
        for (s, x) in scale.iter().zip(xs) {
            row[j] += s * x[j];
        }
    }
}

fn softmax_in_place(logits: &mut [f32]) {
    let top = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut total = 0.0;
    for v in logits.iter_mut() {
        *v = (*v - top).exp();
        total += *v;
    }
    for v in logits.iter_mut() {
        *v /= total;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::dot;

    const PARAMS: SoftmaxParams = SoftmaxParams { epochs: 200, rate: 0.5, l2: 1e-3 };

    /// Three classes, each a cloud around its own point in 4-d, offset by a nuisance
    /// component shared by all of them (like a performer's height).
    fn clouds() -> (Vec<Vec<f32>>, Vec<usize>) {
        let mut rng = crate::rng::Rng::new(3);
        let centres = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let (mut vectors, mut labels) = (Vec::new(), Vec::new());
        for i in 0..60 {
            let class = i % 3;
            let nuisance = 10.0 * rng.next_f32();
            let mut v: Vec<f32> = centres[class].iter().map(|c| c + 0.3 * (rng.next_f32() - 0.5)).collect();
            v.push(nuisance);
            vectors.push(v);
            labels.push(class);
        }
        (vectors, labels)
    }

    /// The loss and gradient as they were computed before issue 21: one input at a time.
    fn one_input_at_a_time(readout: &Softmax, inputs: &[Vec<f32>], labels: &[usize], l2: f32) -> Gradient {
        let n = inputs.len() as f32;
        let mut gradient = Gradient { loss: 0.0, weights: vec![0.0; readout.weights.len()], biases: vec![0.0; readout.classes] };
        let mut loss = 0.0f64;
        for (x, &label) in inputs.iter().zip(labels) {
            let mut p: Vec<f32> = readout.weights.chunks_exact(readout.dim).zip(&readout.biases).map(|(w, b)| b + dot(w, x)).collect();
            softmax_in_place(&mut p);
            loss -= f64::from(p[label].max(f32::MIN_POSITIVE).ln());
            for (class, (row, bias)) in gradient.weights.chunks_exact_mut(readout.dim).zip(&mut gradient.biases).enumerate() {
                let scaled = (p[class] - if class == label { 1.0 } else { 0.0 }) / n;
                *bias += scaled;
                for (g, xi) in row.iter_mut().zip(x) {
                    *g += scaled * xi;
                }
            }
        }
        let penalty: f64 = readout.weights.iter().map(|&w| f64::from(w) * f64::from(w)).sum();
        gradient.loss = loss / f64::from(n) + 0.5 * f64::from(l2) * penalty;
        for (g, w) in gradient.weights.iter_mut().zip(&readout.weights) {
            *g += l2 * w;
        }
        gradient
    }

    #[test]
    fn the_blocked_loss_and_gradient_are_the_bits_of_one_input_at_a_time() {
        let mut rng = crate::rng::Rng::new(11);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        // Inputs, classes and lengths that leave every remainder of the blocks.
        for (inputs, classes, dim) in [(1, 1, 1), (2, 3, 7), (5, 4, 8), (9, 6, 13), (13, 20, 131), (4, 5, 16), (7, 9, 70)] {
            let mut readout = Softmax { classes, dim, mean: vec![0.0; dim], inverse_sd: vec![1.0; dim], weights: vec![0.0; classes * dim], biases: vec![0.0; classes] };
            readout.weights.iter_mut().for_each(|w| *w = rng.next_f32() - 0.5);
            readout.biases.iter_mut().for_each(|b| *b = rng.next_f32() - 0.5);
            let xs: Vec<Vec<f32>> = (0..inputs).map(|_| (0..dim).map(|_| 4.0 * rng.next_f32() - 2.0).collect()).collect();
            let labels: Vec<usize> = (0..inputs).map(|i| (i * 7 + 3) % classes).collect();
            let (blocked, plain) = (readout.loss_and_gradient(&xs, &labels, 1e-2), one_input_at_a_time(&readout, &xs, &labels, 1e-2));
            assert_eq!(blocked.loss.to_bits(), plain.loss.to_bits(), "{inputs} x {classes} x {dim}");
            assert_eq!(bits(&blocked.weights), bits(&plain.weights), "{inputs} x {classes} x {dim}");
            assert_eq!(bits(&blocked.biases), bits(&plain.biases), "{inputs} x {classes} x {dim}");
            // A live prediction's logits, one input against four classes at a time.
            for x in &xs {
                let one_by_one: Vec<f32> = readout.weights.chunks_exact(dim).zip(&readout.biases).map(|(w, b)| b + dot(w, x)).collect();
                assert_eq!(bits(&readout.logits(x)), bits(&one_by_one), "{classes} x {dim}");
            }
        }
    }

    #[test]
    fn it_separates_classes_a_nuisance_component_does_not_tell_apart() {
        let (vectors, labels) = clouds();
        let readout = Softmax::fit(&vectors[..45], &labels[..45], 3, PARAMS, &mut |_| {});
        readout.check().unwrap();
        let right = vectors[45..].iter().zip(&labels[45..]).filter(|(v, &l)| readout.classify(v) == l).count();
        assert_eq!(right, 15);
        let scores = readout.scores(&vectors[50]);
        assert!((scores.iter().sum::<f32>() - 1.0).abs() < 1e-5 && scores.iter().all(|&p| p > 0.0), "{scores:?}");
    }

    #[test]
    fn a_fit_is_the_same_bits_every_time_and_too_large_a_rate_only_slows_it() {
        let (vectors, labels) = clouds();
        let a = Softmax::fit(&vectors, &labels, 3, PARAMS, &mut |_| {});
        assert_eq!(a, Softmax::fit(&vectors, &labels, 3, PARAMS, &mut |_| {}));
        // A rate that overshoots at first is halved until the loss falls: still a good fit.
        let wild = Softmax::fit(&vectors, &labels, 3, SoftmaxParams { rate: 1e4, ..PARAMS }, &mut |_| {});
        wild.check().unwrap();
        let right = vectors.iter().zip(&labels).filter(|(v, &l)| wild.classify(v) == l).count();
        assert_eq!(right, 60);
        let mut epochs = 0;
        Softmax::fit(&vectors, &labels, 3, PARAMS, &mut |e| epochs = e);
        assert_eq!(epochs, PARAMS.epochs);
    }

    #[test]
    fn a_bound_keeps_a_component_the_training_never_varied_from_deciding() {
        // Component 0 tells the classes apart; component 1 is all but constant in training
        // (sd 1e-4) and sides with the class in three samples of four.
        let lean = |i: usize| if (i % 2 == 1) != (i % 8 >= 6) { 1e-4 } else { -1e-4 };
        let vectors: Vec<Vec<f32>> = (0..40).map(|i| vec![if i % 2 == 0 { -1.0 } else { 1.0 }, 5.0 + lean(i)]).collect();
        let labels: Vec<usize> = (0..40).map(|i| i % 2).collect();
        let readout = Softmax::fit(&vectors, &labels, 2, PARAMS, &mut |_| {});
        // Class 0's value of component 0, and component 1 moved by 1 % of its value: 500 sd.
        let new = [-1.0, 5.05];
        let unbounded = readout.scores(&new);
        let bounded = readout.scores_within(&new, 3.0);
        assert_eq!(argmax(&unbounded), 1, "unbounded, the deviation decides: {unbounded:?}");
        assert_eq!(argmax(&bounded), 0, "bounded, component 0 decides: {bounded:?}");
        assert_eq!(readout.scores_within(&vectors[0], 3.0), readout.scores(&vectors[0]), "a training vector lies within the bound");
    }

    #[test]
    fn a_readout_with_a_nan_weight_or_the_wrong_sizes_is_refused() {
        let (vectors, labels) = clouds();
        let good = Softmax::fit(&vectors, &labels, 3, SoftmaxParams { epochs: 5, ..PARAMS }, &mut |_| {});
        let mut bad = good.clone();
        bad.weights[2] = f32::NAN;
        assert!(bad.check().unwrap_err().contains("NaN"));
        let mut bad = good;
        bad.biases.pop();
        assert!(bad.check().unwrap_err().contains("3 classes"));
    }
}
