//! What the A-SOM and the SOM layer share: the neuron grid, the contrast activity of eq. 3, the
//! winner of eq. 6 and the Gaussian neighbourhood of eq. 7.
//!
//! The distance (eq. 2) and update (eq. 7) kernels are written for speed (eight-lane vectors,
//! several rows or neurons side by side, a dimension-major copy for short rows), and every
//! fast form computes each value with the same operations in the same order as the plain
//! [`squared_distance`], [`Grid::neighbourhood`] and eq. 7 applied neuron by neuron, so a model
//! is the same bits whichever runs (tested here, and on whole models by
//! `tests/fingerprint.rs`).

use serde::{Deserialize, Serialize};
use wide::f32x8;

/// An I x J grid of neurons, numbered row-major.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Grid {
    pub rows: usize,
    pub cols: usize,
}

impl Grid {
    pub fn new(rows: usize, cols: usize) -> Self {
        Grid { rows, cols }
    }

    pub fn neurons(&self) -> usize {
        self.rows * self.cols
    }

    /// The location vector d_n of a neuron as (x = column, y = row).
    pub fn position(&self, neuron: usize) -> [f32; 2] {
        [(neuron % self.cols) as f32, (neuron / self.cols) as f32]
    }

    /// Fills `factors` with the neighbourhood `G_ijw = exp(-||d_w - d_ij||^2 / (2 rho^2))` of
    /// eq. 7. The Gaussian of a squared grid distance separates into a row and a column factor,
    /// so 30 + 30 exponentials replace 900. The plain formula; training steps use
    /// [`Grid::neighbourhood_into`], which gives the same bits without recomputing them.
    pub fn neighbourhood(&self, winner: usize, rho: f32, row_factor: &mut Vec<f32>, col_factor: &mut Vec<f32>) {
        let (wr, wc) = ((winner / self.cols) as f32, (winner % self.cols) as f32);
        let inv = -1.0 / (2.0 * rho * rho);
        row_factor.clear();
        row_factor.extend((0..self.rows).map(|r| ((r as f32 - wr).powi(2) * inv).exp()));
        col_factor.clear();
        col_factor.extend((0..self.cols).map(|c| ((c as f32 - wc).powi(2) * inv).exp()));
    }
}

/// Eq. 7's Gaussian around a winner as a row and a column factor ([`Grid::neighbourhood`]),
/// remembering the factor of each grid offset for the last radius: training keeps rho at
/// its floor for most of its steps, and then a step needs no exponential at all.
#[derive(Clone, Debug, Default)]
pub struct Neighbourhood {
    pub rows: Vec<f32>,
    pub cols: Vec<f32>,
    rho_bits: Option<u32>,
    by_offset: Vec<f32>,
}

impl Grid {
    /// [`Grid::neighbourhood`] into `n`, the same bits: a factor is `exp(k^2 inv)` for the
    /// integer offset k, whichever row or column it is computed for.
    pub fn neighbourhood_into(&self, winner: usize, rho: f32, n: &mut Neighbourhood) {
        if n.rho_bits != Some(rho.to_bits()) {
            let inv = -1.0 / (2.0 * rho * rho);
            n.by_offset.clear();
            n.by_offset.extend((0..self.rows.max(self.cols)).map(|k| ((k as f32).powi(2) * inv).exp()));
            n.rho_bits = Some(rho.to_bits());
        }
        let (wr, wc) = (winner / self.cols, winner % self.cols);
        n.rows.clear();
        n.rows.extend((0..self.rows).map(|r| n.by_offset[r.abs_diff(wr)]));
        n.cols.clear();
        n.cols.extend((0..self.cols).map(|c| n.by_offset[c.abs_diff(wc)]));
    }
}

/// Eq. 3: `y = z_e^s / max_k z_e^s` with `z_e = exp(-z / sigma)`.
///
/// Computed as `exp(-s (z - z_min) / sigma)`, which is the same value without the underflow of
/// the raw exponentials when z is large against sigma. Exponents past f32's range are written
/// as exact zeros without calling `exp`, which keeps a peaked activity cheap.
pub fn contrast_activity(net_input: &[f32], sigma: f32, s_exp: f32, out: &mut [f32]) {
    contrast_activity_from(smallest(net_input), net_input, sigma, s_exp, out);
}

/// The smallest value (infinity for none; NaNs ignored). Minimum is exact and does not depend
/// on order, so the minimum of two parts' minima is the whole's, bit for bit.
pub fn smallest(values: &[f32]) -> f32 {
    values.iter().copied().fold(f32::INFINITY, f32::min)
}

/// [`contrast_activity`] given the smallest net input of the whole map, for part of it.
pub fn contrast_activity_from(z_min: f32, net_input: &[f32], sigma: f32, s_exp: f32, out: &mut [f32]) {
    let scale = s_exp / sigma;
    for (y, &z) in out.iter_mut().zip(net_input) {
        let exponent = (z - z_min) * scale;
        *y = if exponent > 104.0 { 0.0 } else { (-exponent).exp() };
    }
}

/// Eq. 6: the neuron with the largest activity (the first one on ties).
pub fn argmax(values: &[f32]) -> usize {
    argmax_with_value(values).0
}

/// [`argmax`] and the value it found (minus infinity when no value is above it).
pub fn argmax_with_value(values: &[f32]) -> (usize, f32) {
    first_best(values, f32::NEG_INFINITY, |v, best| v.simd_gt(best), |v, best| v > best)
}

/// The index of the smallest value (the first one on ties): the nearest neuron.
pub fn argmin(values: &[f32]) -> usize {
    argmin_with_value(values).0
}

/// [`argmin`] and the value it found (infinity when no value is below infinity). A later
/// part's winner replaces an earlier part's only if its value is smaller: the argmin of the
/// whole, whichever thread scanned which part.
pub fn argmin_with_value(values: &[f32]) -> (usize, f32) {
    first_best(values, f32::INFINITY, |v, best| v.simd_lt(best), |v, best| v < best)
}

/// The first value that `better` prefers to every earlier one, starting from `worst` (index 0
/// and `worst` when none is), and its index: the scan `if better(v, best) { best = v }` from
/// the first value to the last, eight lanes at a time (issue 21: the scalar scan's branch took
/// a fifth of a first-layer training step). Each lane keeps its own first best; the lanes are
/// then merged by value and, between equal values, by the smaller index, which is the scan's
/// first best (NaN is never better, and -0 and +0 are equal, as in the scan).
fn first_best(values: &[f32], worst: f32, better_lanes: impl Fn(f32x8, f32x8) -> f32x8, better: impl Fn(f32, f32) -> bool) -> (usize, f32) {
    // Indices ride in f32 lanes, exact below 2^24.
    if values.len() < 16 || values.len() >= 1 << 24 {
        return first_best_from(values, 0, (0, worst), better);
    }
    let mut best = f32x8::splat(worst);
    let mut best_at = f32x8::ZERO;
    let mut at = f32x8::from([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]);
    let mut groups = values.chunks_exact(8);
    for group in &mut groups {
        let v = lanes_from(group, 0);
        let wins = better_lanes(v, best);
        best = wins.select(v, best);
        best_at = wins.select(at, best_at);
        at += f32x8::splat(8.0);
    }
    let (lane_best, lane_at) = (best.to_array(), best_at.to_array());
    let mut merged = (0, worst);
    for (&v, &i) in lane_best.iter().zip(&lane_at) {
        let i = i as usize;
        if better(v, merged.1) || (v == merged.1 && i < merged.0) {
            merged = (i, v);
        }
    }
    let rest = groups.remainder();
    first_best_from(rest, values.len() - rest.len(), merged, better)
}

/// The scan of [`first_best`] over `values` (numbered from `first`), from `best` on.
fn first_best_from(values: &[f32], first: usize, mut best: (usize, f32), better: impl Fn(f32, f32) -> bool) -> (usize, f32) {
    for (i, &v) in values.iter().enumerate() {
        if better(v, best.1) {
            best = (first + i, v);
        }
    }
    best
}

/// Squared Euclidean distance of `x` to every row of a row-major weight matrix (eq. 2).
///
/// Four rows at a time: one row's eight-lane sum is a chain of dependent adds, so a single
/// row waits on the adder's latency; four independent chains keep it busy. Each row is still
/// summed in [`squared_distance`]'s order, so the values are the same bits.
pub fn squared_distances(weights: &[f32], x: &[f32], out: &mut [f32]) {
    let dim = x.len();
    let mut quads = weights.chunks_exact(4 * dim);
    let mut outs = out.chunks_exact_mut(4);
    for (w, z) in (&mut quads).zip(&mut outs) {
        z.copy_from_slice(&squared_distances_of_four(w, x));
    }
    for (z, w) in outs.into_remainder().iter_mut().zip(quads.remainder().chunks_exact(dim)) {
        *z = squared_distance(w, x);
    }
}

/// Eight consecutive values from `chunk * 8` on.
#[inline(always)]
fn lanes(values: &[f32], chunk: usize) -> f32x8 {
    lanes_from(values, chunk * 8)
}

/// The sum of a row's eight lanes, in lane order, plus its tail: [`squared_distance`]'s last line.
#[inline(always)]
fn finish(acc: f32x8, row: &[f32], x: &[f32], whole: usize) -> f32 {
    let tail: f32 = row[whole..].iter().zip(&x[whole..]).map(|(a, b)| (a - b) * (a - b)).sum();
    acc.to_array().iter().sum::<f32>() + tail
}

/// [`squared_distance`] of `x` to each of the four rows in `rows`, side by side.
fn squared_distances_of_four(rows: &[f32], x: &[f32]) -> [f32; 4] {
    let dim = x.len();
    let (chunks, whole) = (dim / 8, dim - dim % 8);
    let (r0, rest) = rows.split_at(dim);
    let (r1, rest) = rest.split_at(dim);
    let (r2, r3) = rest.split_at(dim);
    let mut acc = [f32x8::ZERO; 4];
    for c in 0..chunks {
        let xc = lanes(x, c);
        let d = [lanes(r0, c) - xc, lanes(r1, c) - xc, lanes(r2, c) - xc, lanes(r3, c) - xc];
        for (a, d) in acc.iter_mut().zip(d) {
            *a += d * d;
        }
    }
    [finish(acc[0], r0, x, whole), finish(acc[1], r1, x, whole), finish(acc[2], r2, x, whole), finish(acc[3], r3, x, whole)]
}

/// A map's derived dimension-major copy of its weights, kept only for rows short enough
/// that [`squared_distances_by_dim`] beats [`squared_distances`] (below 16 values: measured
/// by the `training` bench, 1.8x at Table 1's 12; at 24 and more the row-major kernel wins).
/// Derived from the weights, so never stored in model files.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ByDimension {
    by_dim: Vec<f32>,
    /// Neurons per dimension (0 without a copy).
    neurons: usize,
}

impl ByDimension {
    const SHORTER_THAN: usize = 16;

    /// The copy for `weights` (row-major, `dim` values per neuron), or none for long rows.
    pub fn of(weights: &[f32], dim: usize) -> Self {
        if dim == 0 || dim >= Self::SHORTER_THAN {
            return ByDimension::default();
        }
        ByDimension { by_dim: by_dimension(weights, dim), neurons: weights.len() / dim }
    }

    /// Eq. 2 for every neuron, from whichever layout is faster; the same bits either way.
    pub fn squared_distances(&self, weights: &[f32], x: &[f32], out: &mut [f32]) {
        if self.by_dim.is_empty() {
            squared_distances(weights, x, out);
        } else {
            squared_distances_by_dim(&self.by_dim, x, out);
        }
    }

    /// Whether this map keeps a copy (its rows are short).
    pub fn is_kept(&self) -> bool {
        !self.by_dim.is_empty()
    }

    /// The copy itself (`dim` x `neurons`, empty when none is kept), for a training loop that
    /// moves its parts on several threads and writes the rows back at its end as
    /// [`ByDimension::pull_towards`]'s loop does.
    pub fn copy_mut(&mut self) -> &mut [f32] {
        &mut self.by_dim
    }

    /// The copy itself, read-only (see [`ByDimension::copy_mut`]).
    pub fn copy(&self) -> &[f32] {
        &self.by_dim
    }

    /// Eq. 7 on the copy alone ([`pull_towards_by_dim`]), for a training loop that writes the
    /// rows back once at its end ([`ByDimension::rows`]).
    pub fn pull_towards(&mut self, x: &[f32], alpha: f32, row_factor: &[f32], col_factor: &[f32], rates: &mut Vec<f32>) {
        pull_towards_by_dim(&mut self.by_dim, x, alpha, row_factor, col_factor, rates);
    }

    /// The weights row-major again: the copy is a `dim` x `neurons` matrix, so turning it
    /// dimension-major once more gives the rows back.
    pub fn rows(&self) -> Vec<f32> {
        by_dimension(&self.by_dim, self.neurons)
    }

    /// Follows eq. 7's move of one neuron.
    pub fn moved(&mut self, neuron: usize, row: &[f32]) {
        if !self.by_dim.is_empty() {
            set_by_dimension(&mut self.by_dim, self.neurons, neuron, row);
        }
    }
}

/// A row-major weight matrix turned dimension-major: `by_dim[d * neurons + n] = weights[n *
/// dim + d]`, the layout [`squared_distances_by_dim`] reads.
pub fn by_dimension(weights: &[f32], dim: usize) -> Vec<f32> {
    let neurons = weights.len() / dim;
    let mut by_dim = vec![0.0; weights.len()];
    for (n, row) in weights.chunks_exact(dim).enumerate() {
        for (d, &w) in row.iter().enumerate() {
            by_dim[d * neurons + n] = w;
        }
    }
    by_dim
}

/// Writes one neuron's weights into a dimension-major copy (after eq. 7 moved it).
pub fn set_by_dimension(by_dim: &mut [f32], neurons: usize, neuron: usize, row: &[f32]) {
    for (d, &w) in row.iter().enumerate() {
        by_dim[d * neurons + neuron] = w;
    }
}

/// [`squared_distances`] from a dimension-major copy of the weights ([`by_dimension`]): eight
/// neurons per vector, each lane doing exactly what [`squared_distance`] does for its row
/// (eight partial sums over the whole chunks, added in order, then the tail), so the values
/// are the same bits. For short rows (a 12-value posture), where a row fills one or two
/// vectors and its horizontal sum costs more than its arithmetic, this is several times faster.
pub fn squared_distances_by_dim(by_dim: &[f32], x: &[f32], out: &mut [f32]) {
    let (dim, neurons) = (x.len(), out.len());
    debug_assert_eq!(by_dim.len(), dim * neurons);
    let (chunks, whole) = (dim / 8, dim - dim % 8);
    let xs: Vec<f32x8> = x.iter().map(|&v| f32x8::splat(v)).collect();
    let mut groups = out.chunks_exact_mut(8);
    for (g, z) in (&mut groups).enumerate() {
        let at = |d: usize| lanes_from(by_dim, d * neurons + g * 8) - xs[d];
        let mut acc = [f32x8::ZERO; 8];
        for c in 0..chunks {
            for (k, a) in acc.iter_mut().enumerate() {
                let diff = at(c * 8 + k);
                *a += diff * diff;
            }
        }
        let mut sum = acc[0];
        for &a in &acc[1..] {
            sum += a;
        }
        let mut tail = f32x8::ZERO;
        for d in whole..dim {
            let diff = at(d);
            tail += diff * diff;
        }
        z.copy_from_slice(&(sum + tail).to_array());
    }
    // The last few neurons one by one, in the same order.
    let first = neurons - groups.into_remainder().len();
    for (n, z) in out.iter_mut().enumerate().skip(first) {
        let diff = |d: usize| by_dim[d * neurons + n] - x[d];
        let mut acc = [0.0f32; 8];
        for c in 0..chunks {
            for (k, a) in acc.iter_mut().enumerate() {
                let v = diff(c * 8 + k);
                *a += v * v;
            }
        }
        let tail: f32 = (whole..dim).map(|d| diff(d) * diff(d)).sum();
        *z = acc.iter().sum::<f32>() + tail;
    }
}

/// Eight consecutive values from `start` on.
#[inline(always)]
pub(crate) fn lanes_from(values: &[f32], start: usize) -> f32x8 {
    let eight: [f32; 8] = values[start..start + 8].try_into().expect("eight values");
    f32x8::from(eight)
}

/// Mean distance of each input to its nearest row of a row-major weight matrix.
pub fn quantization_error(weights: &[f32], inputs: &[Vec<f32>]) -> f32 {
    let Some(dim) = inputs.first().map(Vec::len) else { return 0.0 };
    let mut d = vec![0.0; weights.len() / dim];
    let total: f64 = inputs
        .iter()
        .map(|x| {
            squared_distances(weights, x, &mut d);
            d.iter().copied().fold(f32::INFINITY, f32::min).sqrt() as f64
        })
        .sum();
    (total / inputs.len() as f64) as f32
}

/// `||a - b||^2` with eight independent accumulators over exact chunks of eight, so the loop
/// vectorises without bounds checks (the hot loop of both maps; the summation order is the
/// same as a plain eight-lane loop, so results do not depend on the instruction set).
pub fn squared_distance(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (a8, b8) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = a8.remainder().iter().zip(b8.remainder()).map(|(x, y)| (x - y) * (x - y)).sum();
    for (x, y) in a8.zip(b8) {
        for k in 0..8 {
            let d = x[k] - y[k];
            acc[k] += d * d;
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// `a . b`, eight lanes like [`squared_distance`].
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (a8, b8) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = a8.remainder().iter().zip(b8.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in a8.zip(b8) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// Eq. 7 leaves a neuron alone when its rate `alpha G` is below this: its update would be
/// below f32 resolution anyway.
const RATE_CUT: f32 = 1e-12;

/// Eq. 7 for a whole weight matrix: `w += alpha G (x - w)`, skipping neurons whose rate is
/// below [`RATE_CUT`].
pub fn pull_towards(weights: &mut [f32], x: &[f32], alpha: f32, row_factor: &[f32], col_factor: &[f32]) {
    pull_towards_each(weights, x, alpha, row_factor, col_factor, |_, _| {});
}

/// [`pull_towards`], calling `moved(neuron, its new weights)` for every neuron it moves (the
/// others keep their weights bit for bit). A grid row is skipped whole when even its largest
/// factor leaves every rate below the cut: late in training, with a radius near 1, eq. 7
/// touches a few dozen neurons, not the map.
pub fn pull_towards_each(
    weights: &mut [f32],
    x: &[f32],
    alpha: f32,
    row_factor: &[f32],
    col_factor: &[f32],
    mut moved: impl FnMut(usize, &[f32]),
) {
    let dim = x.len();
    let cols = col_factor.len();
    let col_max = col_factor.iter().copied().fold(0.0f32, f32::max);
    for (r, &rf) in row_factor.iter().enumerate() {
        let row_rate = alpha * rf;
        // Rounding is monotone, so no rate of this row reaches row_rate * col_max.
        if row_rate * col_max < RATE_CUT {
            continue;
        }
        for (c, &cf) in col_factor.iter().enumerate() {
            let rate = row_rate * cf;
            if rate < RATE_CUT {
                continue;
            }
            let n = r * cols + c;
            let w = &mut weights[n * dim..(n + 1) * dim];
            for (wi, &xi) in w.iter_mut().zip(x) {
                *wi += rate * (xi - *wi);
            }
            moved(n, w);
        }
    }
}

/// [`pull_towards_each`] on dimension-major weights ([`by_dimension`]): the same rates, the same
/// cut and the same formula for every neuron, so the same bits, but a grid row's neurons are
/// neighbours in memory for each dimension, so a row's update runs eight neurons per vector.
/// `rates` is scratch space.
pub fn pull_towards_by_dim(by_dim: &mut [f32], x: &[f32], alpha: f32, row_factor: &[f32], col_factor: &[f32], rates: &mut Vec<f32>) {
    let cols = col_factor.len();
    let neurons = row_factor.len() * cols;
    let col_max = col_factor.iter().copied().fold(0.0f32, f32::max);
    for (r, &rf) in row_factor.iter().enumerate() {
        let row_rate = alpha * rf;
        if row_rate * col_max < RATE_CUT {
            continue;
        }
        rates.clear();
        rates.extend(col_factor.iter().map(|&cf| row_rate * cf));
        let (Some(first), Some(last)) = (rates.iter().position(|&v| v >= RATE_CUT), rates.iter().rposition(|&v| v >= RATE_CUT)) else {
            continue;
        };
        let span = &rates[first..=last];
        let row_start = r * cols + first;
        // The Gaussian falls away from the winner's column, so every column of the span is
        // above the cut and moves: whole vectors need no select. (Widening the span to whole
        // vectors and keeping the extra columns by a select let the compiler turn the store
        // into a masked store, which took half of this function's time on this machine.)
        if span.iter().all(|&v| v >= RATE_CUT) {
            let whole = span.len() - span.len() % 8;
            for (d, &xd) in x.iter().enumerate() {
                let weights = &mut by_dim[d * neurons + row_start..][..span.len()];
                let xv = f32x8::splat(xd);
                for (w, rate) in weights.chunks_exact_mut(8).zip(span.chunks_exact(8)) {
                    let old = lanes_from(w, 0);
                    w.copy_from_slice(&(old + lanes_from(rate, 0) * (xv - old)).to_array());
                }
                for (w, &rate) in weights[whole..].iter_mut().zip(&span[whole..]) {
                    *w += rate * (xd - *w);
                }
            }
        } else {
            for (d, &xd) in x.iter().enumerate() {
                let weights = &mut by_dim[d * neurons + row_start..][..span.len()];
                for (w, &rate) in weights.iter_mut().zip(span) {
                    if rate >= RATE_CUT {
                        *w += rate * (xd - *w);
                    }
                }
            }
        }
    }
}

/// The U-matrix of a map (Ultsch): for each neuron, the mean Euclidean distance between its
/// weight vector and those of its 4-neighbours on the grid. Clusters of similar inputs show as
/// valleys, borders between them as ridges. `weights` is row-major, `dim` values per neuron.
pub fn u_matrix(grid: Grid, weights: &[f32], dim: usize) -> Vec<f32> {
    debug_assert_eq!(weights.len(), grid.neurons() * dim);
    let w = |n: usize| &weights[n * dim..(n + 1) * dim];
    (0..grid.neurons())
        .map(|n| {
            let (r, c) = (n / grid.cols, n % grid.cols);
            let mut neighbours = Vec::with_capacity(4);
            if r > 0 {
                neighbours.push(n - grid.cols);
            }
            if r + 1 < grid.rows {
                neighbours.push(n + grid.cols);
            }
            if c > 0 {
                neighbours.push(n - 1);
            }
            if c + 1 < grid.cols {
                neighbours.push(n + 1);
            }
            if neighbours.is_empty() {
                return 0.0;
            }
            neighbours.iter().map(|&m| squared_distance(w(n), w(m)).sqrt()).sum::<f32>() / neighbours.len() as f32
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_u_matrix_shows_the_border_between_two_clusters() {
        // A 2 x 4 map: the left two columns hold 0, the right two hold 3 (dim 1).
        let grid = Grid::new(2, 4);
        let weights = [0.0, 0.0, 3.0, 3.0, 0.0, 0.0, 3.0, 3.0];
        let u = u_matrix(grid, &weights, 1);
        // Corner (0,0): neighbours (1,0) and (0,1), both 0. Border neuron (0,1): neighbours
        // (1,1) = 0, (0,0) = 0, (0,2) = 3: mean 1.
        assert_eq!(u, vec![0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0]);
        assert_eq!(u_matrix(Grid::new(1, 1), &[5.0], 1), vec![0.0]);
    }

    #[test]
    fn the_eight_lane_argmin_and_argmax_are_the_first_best_of_a_plain_scan() {
        fn scan(values: &[f32], worst: f32, better: impl Fn(f32, f32) -> bool) -> (usize, u32) {
            let mut best = (0, worst);
            for (i, &v) in values.iter().enumerate() {
                if better(v, best.1) {
                    best = (i, v);
                }
            }
            (best.0, best.1.to_bits())
        }
        let mut rng = crate::rng::Rng::new(21);
        // Few distinct values, so ties across lanes are common; zeros of both signs, NaN and
        // the infinities among them.
        let palette = [3.0, 1.0, 0.0, -0.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 2.5, -1.0];
        for len in (0..70).chain([900, 1225, 1601]) {
            for round in 0..40 {
                let values: Vec<f32> = (0..len)
                    .map(|_| if round % 4 == 0 { rng.next_f32() } else { palette[rng.below(if round % 4 == 1 { 4 } else { palette.len() })] })
                    .collect();
                let (i, v) = argmin_with_value(&values);
                assert_eq!((i, v.to_bits()), scan(&values, f32::INFINITY, |v, b| v < b), "argmin of {values:?}");
                assert_eq!(argmax(&values), scan(&values, f32::NEG_INFINITY, |v, b| v > b).0, "argmax of {values:?}");
            }
        }
        assert_eq!(argmin_with_value(&[f32::NAN; 20]), (0, f32::INFINITY));
        assert_eq!(argmax(&[f32::NEG_INFINITY; 20]), 0);
    }

    #[test]
    fn contrast_activity_matches_eq3_on_a_hand_computed_case() {
        // z = [1, 2, 4], sigma = 2, s = 3: z_e = exp(-z/2); y = (z_e / max z_e)^3.
        let z = [1.0f32, 2.0, 4.0];
        let mut y = [0.0f32; 3];
        contrast_activity(&z, 2.0, 3.0, &mut y);
        let ze: Vec<f64> = z.iter().map(|&v| (-(v as f64) / 2.0).exp()).collect();
        for i in 0..3 {
            let expected = (ze[i] / ze[0]).powi(3);
            assert!((y[i] as f64 - expected).abs() < 1e-6, "{i}: {} vs {expected}", y[i]);
        }
        assert_eq!(y[0], 1.0);
    }

    #[test]
    fn contrast_activity_is_exactly_zero_far_away() {
        let z = [0.0f32, 1e9];
        let mut y = [1.0f32; 2];
        contrast_activity(&z, 1.0, 10.0, &mut y);
        assert_eq!(y, [1.0, 0.0]);
    }

    #[test]
    fn neighbourhood_is_the_gaussian_of_grid_distance() {
        let grid = Grid::new(3, 4);
        let (mut r, mut c) = (Vec::new(), Vec::new());
        grid.neighbourhood(5, 1.5, &mut r, &mut c); // winner at row 1, col 1
        for n in 0..grid.neurons() {
            let [x, y] = grid.position(n);
            let d2 = (x - 1.0).powi(2) + (y - 1.0).powi(2);
            let expected = (-d2 / (2.0 * 1.5 * 1.5)).exp();
            assert!((r[n / 4] * c[n % 4] - expected).abs() < 1e-6);
        }
    }

    #[test]
    fn the_remembered_neighbourhood_is_the_bits_of_the_computed_one() {
        let mut remembered = Neighbourhood::default();
        for (grid, winner, rho) in [(Grid::new(30, 30), 465, 30.0), (Grid::new(30, 30), 0, 1.0), (Grid::new(30, 30), 899, 1.0), (Grid::new(7, 35), 100, 2.5)] {
            let (mut r, mut c) = (Vec::new(), Vec::new());
            grid.neighbourhood(winner, rho, &mut r, &mut c);
            grid.neighbourhood_into(winner, rho, &mut remembered);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!((bits(&remembered.rows), bits(&remembered.cols)), (bits(&r), bits(&c)), "winner {winner}, rho {rho}");
        }
    }

    #[test]
    fn squared_distance_matches_the_naive_sum() {
        let a: Vec<f32> = (0..19).map(|i| i as f32 * 0.5).collect();
        let b: Vec<f32> = (0..19).map(|i| (i as f32).sin()).collect();
        let naive: f32 = a.iter().zip(&b).map(|(x, y)| (x - y) * (x - y)).sum();
        assert!((squared_distance(&a, &b) - naive).abs() < 1e-3);
    }

    fn random(n: usize, rng: &mut crate::rng::Rng) -> Vec<f32> {
        (0..n).map(|_| rng.next_f32() * 4.0 - 2.0).collect()
    }

    #[test]
    fn squared_distances_are_the_bits_of_squared_distance_row_by_row() {
        let mut rng = crate::rng::Rng::new(7);
        for dim in [1, 3, 7, 8, 9, 12, 16, 23, 60, 278] {
            for neurons in [1, 3, 4, 5, 9, 30] {
                let (w, x) = (random(neurons * dim, &mut rng), random(dim, &mut rng));
                let mut out = vec![0.0; neurons];
                squared_distances(&w, &x, &mut out);
                for (n, z) in out.iter().enumerate() {
                    assert_eq!(z.to_bits(), squared_distance(&w[n * dim..(n + 1) * dim], &x).to_bits(), "dim {dim}, neuron {n}");
                }
            }
        }
    }

    #[test]
    fn distances_from_the_dimension_major_copy_are_the_same_bits() {
        let mut rng = crate::rng::Rng::new(9);
        for dim in [1, 3, 7, 8, 9, 12, 16, 23, 60] {
            for neurons in [1, 7, 8, 9, 30, 900] {
                let (w, x) = (random(neurons * dim, &mut rng), random(dim, &mut rng));
                let (mut by_rows, mut by_dim) = (vec![0.0; neurons], vec![0.0; neurons]);
                squared_distances(&w, &x, &mut by_rows);
                squared_distances_by_dim(&by_dimension(&w, dim), &x, &mut by_dim);
                let bits = |v: &[f32]| v.iter().map(|z| z.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&by_rows), bits(&by_dim), "dim {dim}, {neurons} neurons");
            }
        }
        let mut w = random(20 * 5, &mut rng);
        let mut by_dim = by_dimension(&w, 5);
        w[7 * 5..8 * 5].copy_from_slice(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        set_by_dimension(&mut by_dim, 20, 7, &w[7 * 5..8 * 5]);
        assert_eq!(by_dim, by_dimension(&w, 5));
    }

    /// Eq. 7 as it was written before rows were skipped: every neuron's rate, then the cut.
    fn pull_towards_every_neuron(weights: &mut [f32], x: &[f32], alpha: f32, row_factor: &[f32], col_factor: &[f32]) {
        let cols = col_factor.len();
        for (n, w) in weights.chunks_exact_mut(x.len()).enumerate() {
            let rate = alpha * row_factor[n / cols] * col_factor[n % cols];
            if rate < 1e-12 {
                continue;
            }
            for (wi, &xi) in w.iter_mut().zip(x) {
                *wi += rate * (xi - *wi);
            }
        }
    }

    #[test]
    fn skipping_rows_moves_the_same_neurons_by_the_same_bits() {
        let mut rng = crate::rng::Rng::new(3);
        let grid = Grid::new(35, 35);
        let (mut r, mut c) = (Vec::new(), Vec::new());
        for (winner, rho, alpha) in [(0, 35.0, 0.1), (612, 1.0, 0.01), (1224, 2.5, 0.05), (17, 0.3, 1e-6)] {
            grid.neighbourhood(winner, rho, &mut r, &mut c);
            let (start, x) = (random(grid.neurons() * 5, &mut rng), random(5, &mut rng));
            let (mut skipped, mut every) = (start.clone(), start.clone());
            let mut moved = Vec::new();
            pull_towards_each(&mut skipped, &x, alpha, &r, &c, |n, _| moved.push(n));
            pull_towards_every_neuron(&mut every, &x, alpha, &r, &c);
            assert_eq!(skipped.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), every.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
            let changed: Vec<usize> = (0..grid.neurons()).filter(|&n| start[n * 5..(n + 1) * 5] != every[n * 5..(n + 1) * 5]).collect();
            assert!(changed.iter().all(|n| moved.contains(n)), "every neuron that changed was reported (rho {rho})");
        }
    }

    #[test]
    fn eq_7_on_the_dimension_major_copy_is_the_same_bits() {
        let mut rng = crate::rng::Rng::new(4);
        let (mut r, mut c, mut rates) = (Vec::new(), Vec::new(), Vec::new());
        let cases = [(30, 0, 30.0, 0.1), (30, 465, 1.0, 0.01), (30, 899, 3.0, 0.05), (30, 31, 0.4, 1e-5), (5, 12, 1.0, 0.01), (11, 120, 1.0, 0.01)];
        for (side, winner, rho, alpha) in cases {
            let grid = Grid::new(side, side);
            grid.neighbourhood(winner, rho, &mut r, &mut c);
            let (mut rows, x) = (random(grid.neurons() * 12, &mut rng), random(12, &mut rng));
            let mut copy = ByDimension::of(&rows, 12);
            pull_towards(&mut rows, &x, alpha, &r, &c);
            copy.pull_towards(&x, alpha, &r, &c, &mut rates);
            let bits = |v: &[f32]| v.iter().map(|w| w.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&copy.rows()), bits(&rows), "winner {winner}, rho {rho}");
        }
    }

    #[test]
    fn pull_towards_moves_the_winner_by_alpha() {
        // One neuron, G = 1: w = 0 + 0.25 (4 - 0) = 1 (eq. 7).
        let mut w = vec![0.0f32, 8.0];
        pull_towards(&mut w, &[4.0, 4.0], 0.25, &[1.0], &[1.0]);
        assert_eq!(w, vec![1.0, 7.0]);
    }

    #[test]
    fn argmax_takes_the_first_maximum() {
        assert_eq!(argmax(&[0.1, 0.7, 0.7, 0.2]), 1);
    }
}
