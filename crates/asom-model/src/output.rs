//! Layer 5: the supervised output layer (section 2.5): one neuron per class, unit-length
//! weights, cosine activity (eq. 9) and the delta rule (eq. 10).
//!
//! Erratum: eq. 10 prints `(y - d)`, which would move the weights away from the target; the
//! learning rule is `(d - y)`, as in the author's code. Weights are renormalised after every
//! update, also as in her code.

use serde::{Deserialize, Serialize};

use wide::f32x8;

use crate::map::lanes_from;
use crate::rng::Rng;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OutputLayer {
    classes: usize,
    dim: usize,
    /// Class-major, each row of unit length.
    weights: Vec<f32>,
}

fn normalise(v: &mut [f32]) {
    let squared_norm = v.iter().map(|x| x * x).sum::<f32>();
    divide_by_norm(v, squared_norm);
}

/// [`normalise`] on every row of a row-major matrix. Each row's norm is the same in-order sum
/// as `normalise` takes, but up to sixteen rows' sums advance side by side, one row to a vector lane
/// (issue 21: one row's sum is a chain of dependent adds, and a step of the output layer
/// renormalises every row).
fn normalise_rows(weights: &mut [f32], dim: usize) {
    let rows = weights.len() / dim;
    let mut first = 0;
    while first < rows {
        let count = (rows - first).min(16);
        let mut sums = [0.0f32; 16];
        {
            // A group's lanes past the last row repeat it; their sums are not used.
            let w = &*weights;
            let group = |from: usize| -> [&[f32]; 8] { std::array::from_fn(|r| &w[(from + r).min(rows - 1) * dim..][..dim]) };
            if count > 8 {
                let [a, b] = squared_norms_side_by_side([group(first), group(first + 8)], dim);
                sums[..8].copy_from_slice(&a);
                sums[8..].copy_from_slice(&b);
            } else {
                let [a] = squared_norms_side_by_side([group(first)], dim);
                sums[..8].copy_from_slice(&a);
            }
        }
        for (row, sum) in weights[first * dim..(first + count) * dim].chunks_exact_mut(dim).zip(sums) {
            divide_by_norm(row, sum);
        }
        first += count;
    }
}

/// The in-order sum of squares of each row of `G` groups of eight rows, all `dim` long:
/// eight values of each row of a group are loaded, transposed so that each lane holds one
/// row, and added in their order.
fn squared_norms_side_by_side<const G: usize>(groups: [[&[f32]; 8]; G], dim: usize) -> [[f32; 8]; G] {
    let whole = dim - dim % 8;
    let mut acc = [f32x8::ZERO; G];
    for start in (0..whole).step_by(8) {
        for (acc, group) in acc.iter_mut().zip(&groups) {
            for v in f32x8::transpose(group.map(|row| lanes_from(row, start))) {
                *acc += v * v;
            }
        }
    }
    std::array::from_fn(|g| {
        let lanes = acc[g].to_array();
        std::array::from_fn(|r| groups[g][r][whole..].iter().fold(lanes[r], |sum, w| sum + w * w))
    })
}

/// `dot(w, w)` and `dot(w, x)` for each of the `R` rows, side by side: each of the 2R sums
/// keeps [`crate::map::dot`]'s eight lanes and order, so the same bits, but one dot product
/// alone waits on its adder and 2R of them keep it busy (issue 21).
fn squares_and_dots<const R: usize>(rows: [&[f32]; R], x: &[f32]) -> ([f32; R], [f32; R]) {
    let whole = x.len() - x.len() % 8;
    let (mut squares, mut dots) = ([f32x8::ZERO; R], [f32x8::ZERO; R]);
    for start in (0..whole).step_by(8) {
        let xv = lanes_from(x, start);
        for ((s, d), row) in squares.iter_mut().zip(&mut dots).zip(rows) {
            let w = lanes_from(row, start);
            *s += w * w;
            *d += w * xv;
        }
    }
    let finish = |acc: f32x8, tail: f32| acc.to_array().iter().sum::<f32>() + tail;
    (
        std::array::from_fn(|r| finish(squares[r], rows[r][whole..].iter().map(|w| w * w).sum())),
        std::array::from_fn(|r| finish(dots[r], rows[r][whole..].iter().zip(&x[whole..]).map(|(w, x)| w * x).sum())),
    )
}

fn divide_by_norm(v: &mut [f32], squared_norm: f32) {
    let norm = squared_norm.sqrt();
    if norm > 0.0 {
        for x in v.iter_mut() {
            *x /= norm;
        }
    }
}

impl OutputLayer {
    /// Weights drawn uniformly from [0, 1), then turned into unit vectors.
    pub fn new(classes: usize, dim: usize, rng: &mut Rng) -> Self {
        let mut weights: Vec<f32> = (0..classes * dim).map(|_| rng.next_f32()).collect();
        for row in weights.chunks_exact_mut(dim) {
            normalise(row);
        }
        OutputLayer { classes, dim, weights }
    }

    pub fn classes(&self) -> usize {
        self.classes
    }

    /// Inputs per neuron (the SOM layer's neuron count).
    pub fn dim(&self) -> usize {
        self.dim
    }

    pub(crate) fn check(&self) -> Result<(), String> {
        if self.classes == 0 || self.dim == 0 || self.weights.len() != self.classes * self.dim {
            return Err(format!("output layer: {} weights for {} x {}", self.weights.len(), self.classes, self.dim));
        }
        if self.weights.iter().any(|w| !w.is_finite()) {
            return Err("output layer: weights contain NaN or infinity".into());
        }
        Ok(())
    }

    /// Eq. 9: `y_i = x . w_i / (||x|| ||w_i||)` for every class.
    pub fn activity(&self, x: &[f32]) -> Vec<f32> {
        let x_norm = crate::map::dot(x, x).sqrt();
        let cosine = |(w_squared, dot): (f32, f32)| {
            let w_norm = w_squared.sqrt();
            if x_norm > 0.0 && w_norm > 0.0 { dot / (x_norm * w_norm) } else { 0.0 }
        };
        let mut y = Vec::with_capacity(self.classes);
        let mut quads = self.weights.chunks_exact(4 * self.dim);
        for quad in &mut quads {
            let rows: [&[f32]; 4] = std::array::from_fn(|r| &quad[r * self.dim..(r + 1) * self.dim]);
            let (squares, dots) = squares_and_dots(rows, x);
            y.extend(squares.into_iter().zip(dots).map(cosine));
        }
        for w in quads.remainder().chunks_exact(self.dim) {
            y.push(cosine((crate::map::dot(w, w), crate::map::dot(w, x))));
        }
        y
    }

    /// Eq. 10 with the sign fixed: `w_i += gamma x (d_i - y_i)`, then renormalise.
    pub fn train_step(&mut self, x: &[f32], target: usize, gamma: f32) {
        let y = self.activity(x);
        for (i, w) in self.weights.chunks_exact_mut(self.dim).enumerate() {
            let desired = if i == target { 1.0 } else { 0.0 };
            let rate = gamma * (desired - y[i]);
            for (wi, &xi) in w.iter_mut().zip(x) {
                *wi += rate * xi;
            }
        }
        normalise_rows(&mut self.weights, self.dim);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_normalised_side_by_side_are_the_bits_of_one_at_a_time() {
        let mut rng = Rng::new(5);
        for (rows, dim) in [(1, 7), (4, 1225), (7, 33), (10, 1225), (12, 33), (20, 1225)] {
            let start: Vec<f32> = (0..rows * dim).map(|_| rng.next_f32() - 0.3).collect();
            let mut together = start.clone();
            normalise_rows(&mut together, dim);
            let mut alone = start;
            for row in alone.chunks_exact_mut(dim) {
                normalise(row);
            }
            assert!(together.iter().zip(&alone).all(|(a, b)| a.to_bits() == b.to_bits()), "{rows} x {dim}");
        }
    }

    #[test]
    fn the_activity_of_rows_side_by_side_is_the_bits_of_one_row_at_a_time() {
        let mut rng = Rng::new(9);
        for (classes, dim) in [(1, 5), (3, 8), (4, 13), (9, 1225), (20, 77)] {
            let layer = OutputLayer::new(classes, dim, &mut rng);
            let x: Vec<f32> = (0..dim).map(|_| rng.next_f32() - 0.2).collect();
            let x_norm = crate::map::dot(&x, &x).sqrt();
            let alone: Vec<u32> = layer
                .weights
                .chunks_exact(dim)
                .map(|w| (crate::map::dot(w, &x) / (x_norm * crate::map::dot(w, w).sqrt())).to_bits())
                .collect();
            let together: Vec<u32> = layer.activity(&x).iter().map(|y| y.to_bits()).collect();
            assert_eq!(together, alone, "{classes} x {dim}");
        }
    }

    #[test]
    fn activity_is_the_cosine_eq_9() {
        let mut layer = OutputLayer::new(2, 2, &mut Rng::new(0));
        layer.weights = vec![1.0, 0.0, 0.6, 0.8];
        let y = layer.activity(&[3.0, 4.0]);
        assert!((y[0] - 0.6).abs() < 1e-6 && (y[1] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn the_delta_rule_moves_towards_the_target_eq_10_corrected() {
        let mut layer = OutputLayer::new(2, 2, &mut Rng::new(0));
        layer.weights = vec![1.0, 0.0, 0.0, 1.0];
        let x = [0.6f32, 0.8];
        let before = layer.activity(&x);
        layer.train_step(&x, 0, 0.35);
        let after = layer.activity(&x);
        assert!(after[0] > before[0], "target class activity rises");
        assert!(after[1] < before[1], "other class activity falls");
        // Hand computed for class 0: w = (1, 0) + 0.35 (1 - 0.6) (0.6, 0.8) = (1.084, 0.112),
        // renormalised.
        let n = (1.084f32 * 1.084 + 0.112 * 0.112).sqrt();
        assert!((layer.weights[0] - 1.084 / n).abs() < 1e-5 && (layer.weights[1] - 0.112 / n).abs() < 1e-5);
    }
}
