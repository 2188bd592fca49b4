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

    #[test]
    fn a_single_activation_repeats() {
        assert_eq!(ordered_vector(Grid::new(2, 2), &[3, 3, 3], 3), vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0]);
    }
}
