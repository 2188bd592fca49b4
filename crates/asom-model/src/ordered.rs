//! Layer 3: the ordered vector representation (eqs. 16-20).
//!
//! A winner trajectory on the A-SOM grid becomes a fixed-length vector: consecutive repeats of
//! the same winner collapse into one activation, then the polyline through the activations is
//! resampled at equal arc-length steps to exactly K_max points, endpoints kept, and flattened
//! to (x1, y1, x2, y2, ...). Placing each new point at distance d_v along the path, and
//! dropping the original vertices in between, is what eqs. 16-20 do one insertion at a time.
//!
//! The paper places an activation at its grid position. The same construction works in any
//! space an activation can be placed in: [`ordered_vector_with`] takes the placement, so that
//! the pipeline can also use the winner's learned posture (`Embedding::Posture`).
//!
//! Not in the paper (issue 17): [`spectrum`] summarises a trajectory in time instead of along
//! its path, one point per step, as a Fourier temporal pyramid (`ordered.summary`): the
//! observed frames themselves, or the steps placed as the path places them
//! (`ordered.spectrum_steps`).

use crate::map::Grid;

/// The winners of a trajectory with consecutive repeats removed.
pub fn distinct_winners(winners: &[usize]) -> Vec<usize> {
    let mut out = winners.to_vec();
    out.dedup();
    out
}

/// k_v of a trajectory: its number of distinct consecutive activations.
pub fn activation_count(winners: &[usize]) -> usize {
    winners.iter().enumerate().filter(|&(i, w)| i == 0 || winners[i - 1] != *w).count()
}

/// K_max: the largest activation count over the training trajectories (at least 2).
pub fn k_max<'a>(trajectories: impl IntoIterator<Item = &'a [usize]>) -> usize {
    trajectories.into_iter().map(activation_count).max().unwrap_or(0).max(2)
}

/// Resamples a polyline of `dim`-dimensional points (flat, point after point) to exactly `k`
/// points spaced equally along its length (eq. 16 with K_max - 1 segments), keeping both
/// endpoints. A path of one point, or of zero length, repeats its first point.
pub fn resample_points(points: &[f32], dim: usize, k: usize) -> Vec<f32> {
    assert!(k >= 2 && dim > 0 && !points.is_empty() && points.len() % dim == 0, "resample needs k >= 2 and whole points");
    let point = |i: usize| &points[i * dim..(i + 1) * dim];
    let count = points.len() / dim;
    let lengths: Vec<f64> = (0..count - 1)
        .map(|i| point(i).iter().zip(point(i + 1)).map(|(&a, &b)| ((b - a) as f64).powi(2)).sum::<f64>().sqrt())
        .collect();
    let total: f64 = lengths.iter().sum();
    if total == 0.0 {
        return point(0).repeat(k);
    }
    let step = total / (k - 1) as f64;
    let mut out = Vec::with_capacity(k * dim);
    out.extend_from_slice(point(0));
    let (mut seg, mut walked) = (0usize, 0.0f64);
    for i in 1..k - 1 {
        let target = step * i as f64;
        while seg + 1 < lengths.len() && walked + lengths[seg] < target {
            walked += lengths[seg];
            seg += 1;
        }
        // Eqs. 18/20: the point on segment (a_n, a_n+1) at distance (target - walked) from a_n.
        let t = if lengths[seg] > 0.0 { ((target - walked) / lengths[seg]).clamp(0.0, 1.0) } else { 0.0 };
        out.extend(point(seg).iter().zip(point(seg + 1)).map(|(&a, &b)| (a as f64 + t * (b - a) as f64) as f32));
    }
    out.extend_from_slice(point(count - 1));
    out
}

/// [`resample_points`] for grid positions.
pub fn resample(path: &[[f32; 2]], k: usize) -> Vec<[f32; 2]> {
    let flat: Vec<f32> = path.iter().flatten().copied().collect();
    resample_points(&flat, 2, k).chunks_exact(2).map(|p| [p[0], p[1]]).collect()
}

/// The ordered vector of a trajectory with each activation placed by `place` (which appends
/// `dim` numbers for a neuron): `dim * k_max` numbers.
pub fn ordered_vector_with(winners: &[usize], k_max: usize, dim: usize, mut place: impl FnMut(usize, &mut Vec<f32>)) -> Vec<f32> {
    let distinct = distinct_winners(winners);
    let mut points = Vec::with_capacity(distinct.len() * dim);
    for w in distinct {
        place(w, &mut points);
    }
    resample_points(&points, dim, k_max)
}

/// The pyramid levels of [`spectrum_with`]: the whole trajectory, its halves, its quarters.
pub const SPECTRUM_LEVELS: [usize; 3] = [1, 2, 4];
/// The parts over all levels of [`spectrum_with`].
pub const SPECTRUM_PARTS: usize = 7;
/// The most coefficients per part a config may ask for.
pub const MAX_SPECTRUM_COEFFICIENTS: usize = 16;

/// The Fourier temporal pyramid of a trajectory (Wang et al., CVPR 2012; used on skeletons
/// by Vemulapalli et al., CVPR 2014) of `dim`-dimensional points, one per step (flat, point
/// after point): `SPECTRUM_PARTS * coefficients * dim` numbers. The trajectory is cut into
/// the parts of [`SPECTRUM_LEVELS`], and for each part of L steps and each component x_t its
/// discrete Fourier coefficients X_k = sum_t x_t e^(-2 pi i k t / L), k = 0..coefficients,
/// give X_0 / L (the part's mean, signed) and |X_k| / L (how strongly the component swings at
/// k cycles per part, whatever the phase). Part after part, coefficient after coefficient,
/// component after component.
pub fn spectrum(points: &[f32], dim: usize, coefficients: usize) -> Vec<f32> {
    assert!(dim > 0 && !points.is_empty() && points.len() % dim == 0, "a spectrum needs whole points");
    let mut sums = SpectrumSums::new(points.len() / dim, dim, coefficients);
    sums.extend(points);
    sums.finish()
}

/// [`spectrum`]'s sums, filled step by step: a trajectory whose first steps are shared (a
/// vote's members read the same observed frames, then each simulates its own) sums those
/// once and clones the sums for each continuation. The bits are those of one pass.
#[derive(Clone, Debug)]
pub struct SpectrumSums {
    steps: usize,
    dim: usize,
    coefficients: usize,
    /// The steps summed so far.
    filled: usize,
    /// Per part: its first step and its length.
    parts: Vec<(usize, usize)>,
    /// Per part and coefficient: e^(-2 pi i k / L) and its power at the next step.
    advance: Vec<(f64, f64)>,
    turn: Vec<(f64, f64)>,
    /// Per part and coefficient: the real sums, then the imaginary ones, `dim` each.
    sums: Vec<f32>,
}

impl SpectrumSums {
    /// Empty sums for a trajectory of `steps` steps.
    pub fn new(steps: usize, dim: usize, coefficients: usize) -> Self {
        assert!(steps > 0 && dim > 0 && coefficients > 0, "a spectrum needs steps, components and coefficients");
        let mut parts = Vec::with_capacity(SPECTRUM_PARTS);
        for &count in &SPECTRUM_LEVELS {
            for part in 0..count {
                let from = (part * steps / count).min(steps - 1);
                let to = ((part + 1) * steps / count).max(from + 1);
                parts.push((from, to - from));
            }
        }
        let advance = parts
            .iter()
            .flat_map(|&(_, len)| {
                (0..coefficients).map(move |k| {
                    let angle = -2.0 * std::f64::consts::PI * k as f64 / len as f64;
                    (angle.cos(), angle.sin())
                })
            })
            .collect();
        SpectrumSums {
            steps,
            dim,
            coefficients,
            filled: 0,
            turn: vec![(1.0, 0.0); parts.len() * coefficients],
            sums: vec![0.0; parts.len() * 2 * coefficients * dim],
            parts,
            advance,
        }
    }

    /// The trajectory's steps this many steps long.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Adds the next steps' points (flat, `dim` numbers each).
    pub fn extend(&mut self, points: &[f32]) {
        assert!(points.len() % self.dim == 0 && self.filled + points.len() / self.dim <= self.steps, "whole points, within the trajectory");
        let (dim, coefficients) = (self.dim, self.coefficients);
        for point in points.chunks_exact(dim) {
            let t = self.filled;
            for (p, &(from, len)) in self.parts.iter().enumerate() {
                if t < from || t >= from + len {
                    continue;
                }
                let sums = &mut self.sums[p * 2 * coefficients * dim..][..2 * coefficients * dim];
                let turns = &mut self.turn[p * coefficients..][..coefficients];
                let steps = &self.advance[p * coefficients..][..coefficients];
                for (k, (sum, (rotation, step))) in sums.chunks_exact_mut(2 * dim).zip(turns.iter_mut().zip(steps)).enumerate() {
                    let (re, im) = sum.split_at_mut(dim);
                    let (cos, sin) = (rotation.0 as f32, rotation.1 as f32);
                    re.iter_mut().zip(point).for_each(|(r, &x)| *r += cos * x);
                    if k > 0 {
                        im.iter_mut().zip(point).for_each(|(i, &x)| *i += sin * x);
                    }
                    // e^(-2 pi i k t / L) one step on, in f64 so that a long part does not drift.
                    *rotation = (rotation.0 * step.0 - rotation.1 * step.1, rotation.1 * step.0 + rotation.0 * step.1);
                }
            }
            self.filled += 1;
        }
    }

    /// The spectrum, once every step is in.
    pub fn finish(&self) -> Vec<f32> {
        assert_eq!(self.filled, self.steps, "every step summed");
        let dim = self.dim;
        let mut out = Vec::with_capacity(self.parts.len() * self.coefficients * dim);
        for (&(_, len), part) in self.parts.iter().zip(self.sums.chunks_exact(2 * self.coefficients * dim)) {
            let len = len as f32;
            for (k, sum) in part.chunks_exact(2 * dim).enumerate() {
                let (re, im) = sum.split_at(dim);
                if k == 0 {
                    out.extend(re.iter().map(|r| r / len));
                } else {
                    out.extend(re.iter().zip(im).map(|(r, i)| (r * r + i * i).sqrt() / len));
                }
            }
        }
        out
    }
}

/// The paper's ordered vector: activations at their grid positions, 2 * k_max numbers.
pub fn ordered_vector(grid: Grid, winners: &[usize], k_max: usize) -> Vec<f32> {
    ordered_vector_with(winners, k_max, 2, |w, out| out.extend(grid.position(w)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeats_collapse_and_count() {
        let grid = Grid::new(3, 3);
        let w = [0, 0, 1, 1, 1, 4, 1];
        let positions: Vec<[f32; 2]> = distinct_winners(&w).into_iter().map(|n| grid.position(n)).collect();
        assert_eq!(positions, vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 0.0]]);
        assert_eq!(activation_count(&w), 4);
        assert_eq!(k_max([&w[..], &[0, 1][..]]), 4);
    }

    #[test]
    fn resampling_a_straight_line_spaces_points_equally() {
        // From (0,0) via (1,0) to (4,0): length 4, 5 points at x = 0, 1, 2, 3, 4.
        let out = resample(&[[0.0, 0.0], [1.0, 0.0], [4.0, 0.0]], 5);
        let xs: Vec<f32> = out.iter().map(|p| p[0]).collect();
        assert_eq!(xs, vec![0.0, 1.0, 2.0, 3.0, 4.0]);
    }

    #[test]
    fn resampling_an_l_shape_hand_computed() {
        // (0,0) -> (2,0) -> (2,2): length 4, k = 3: (0,0), (2,0), (2,2); k = 5 adds (1,0), (2,1).
        assert_eq!(resample(&[[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]], 3), vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]]);
        assert_eq!(
            resample(&[[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]], 5),
            vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0], [2.0, 2.0]]
        );
    }

    #[test]
    fn resampling_in_three_dimensions_matches_the_hand_computed_points() {
        // (0,0,0) -> (0,0,2) -> (0,2,2): length 4, k = 5 adds (0,0,1) and (0,1,2).
        let out = resample_points(&[0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 2.0, 2.0], 3, 5);
        assert_eq!(out, vec![0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 1.0, 2.0, 0.0, 2.0, 2.0]);
    }

    #[test]
    fn placement_decides_the_space_the_path_is_resampled_in() {
        // Neurons 0, 1, 2 placed on a line at 0, 10, 11: the midpoint (k = 3) lies at 5.5 in
        // that space, on the first segment; on the 1 x 3 grid (0, 1, 2) it is neuron 1.
        let placed = ordered_vector_with(&[0, 0, 1, 2], 3, 1, |w, out| out.push([0.0, 10.0, 11.0][w]));
        assert_eq!(placed, vec![0.0, 5.5, 11.0]);
        assert_eq!(ordered_vector(Grid::new(1, 3), &[0, 0, 1, 2], 3), vec![0.0, 0.0, 1.0, 0.0, 2.0, 0.0]);
    }

    /// The spectrum computed the slow way: every frame's placement, every coefficient by its
    /// own cos and sin.
    fn spectrum_by_definition(points: &[f32], dim: usize, coefficients: usize) -> Vec<f32> {
        let frames = points.len() / dim;
        let mut out = Vec::new();
        for &parts in &SPECTRUM_LEVELS {
            for part in 0..parts {
                let from = (part * frames / parts).min(frames - 1);
                let to = ((part + 1) * frames / parts).max(from + 1);
                let len = (to - from) as f64;
                for k in 0..coefficients {
                    for d in 0..dim {
                        let (mut re, mut im) = (0.0f64, 0.0f64);
                        for t in from..to {
                            let angle = -2.0 * std::f64::consts::PI * (k * (t - from)) as f64 / len;
                            re += points[t * dim + d] as f64 * angle.cos();
                            im += points[t * dim + d] as f64 * angle.sin();
                        }
                        out.push((if k == 0 { re } else { (re * re + im * im).sqrt() } / len) as f32);
                    }
                }
            }
        }
        out
    }

    #[test]
    fn the_spectrum_is_the_fourier_pyramid_of_the_frames() {
        // Repeated points, a part boundary inside a run of them, parts of one frame.
        for winners in [vec![3usize, 3, 3, 1, 1, 4, 4, 4, 4, 2, 2, 2, 5, 5], vec![7], vec![1, 2, 1], vec![0, 0, 1, 1, 1, 1, 1, 2, 3, 3, 0]] {
            let position = |w: usize| [w as f32 * 1.5 - 2.0, (w * w) as f32 * 0.25];
            let points: Vec<f32> = winners.iter().flat_map(|&w| position(w)).collect();
            let fast = spectrum(&points, 2, 4);
            let slow = spectrum_by_definition(&points, 2, 4);
            assert_eq!(fast.len(), SPECTRUM_PARTS * 4 * 2);
            for (i, (a, b)) in fast.iter().zip(&slow).enumerate() {
                assert!((a - b).abs() < 1e-5, "{winners:?}, number {i}: {a} against {b}");
            }
        }
    }

    #[test]
    fn sums_shared_then_continued_are_the_bits_of_one_pass() {
        let points: Vec<f32> = (0..23 * 3).map(|i| ((i * 37) % 11) as f32 * 0.7 - 3.0).collect();
        let whole = spectrum(&points, 3, 4);
        for shared in [1, 5, 12, 22] {
            let mut first = SpectrumSums::new(23, 3, 4);
            first.extend(&points[..shared * 3]);
            let mut continued = first.clone();
            continued.extend(&points[shared * 3..]);
            assert_eq!(continued.finish(), whole, "{shared} steps shared");
        }
    }

    #[test]
    fn a_spectrum_of_one_coefficient_is_the_pyramid_of_means() {
        let points = [0.0f32, 0.0, 1.0, 2.0, 2.0, 2.0, 1.0, 0.0];
        let spectrum = spectrum(&points, 1, 1);
        // Whole, halves (frames 0-3, 4-7), quarters (0-1, 2-3, 4-5, 6-7).
        let means = [1.0, 0.75, 1.25, 0.0, 1.5, 2.0, 0.5];
        assert_eq!(spectrum.len(), 7);
        for (a, b) in spectrum.iter().zip(means) {
            assert!((a - b).abs() < 1e-6, "{spectrum:?}");
        }
    }

    #[test]
    fn a_swing_shows_at_its_frequency_and_not_its_phase() {
        // One full cycle over the whole: |X_1| / L = amplitude / 2, the same for any phase.
        let frames = 64;
        for phase in [0.0f64, 0.7, 2.0] {
            let values: Vec<f32> = (0..frames).map(|t| (2.0 * std::f64::consts::PI * t as f64 / frames as f64 + phase).sin() as f32 * 3.0).collect();
            let spectrum = spectrum(&values, 1, 3);
            assert!(spectrum[0].abs() < 1e-5, "the whole's mean is 0: {}", spectrum[0]);
            assert!((spectrum[1] - 1.5).abs() < 1e-4, "one cycle at amplitude 3: {}", spectrum[1]);
            assert!(spectrum[2].abs() < 1e-4, "nothing at two cycles: {}", spectrum[2]);
        }
    }

    #[test]
    fn a_single_activation_repeats() {
        assert_eq!(ordered_vector(Grid::new(2, 2), &[3, 3, 3], 3), vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0]);
    }
}
