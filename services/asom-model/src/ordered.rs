//! Layer 3: the ordered vector representation (eqs. 16-20).
//!
//! A winner trajectory on the A-SOM grid becomes a fixed-length vector: consecutive repeats of
//! the same winner collapse into one activation, then the polyline through the activations is
//! resampled at equal arc-length steps to exactly K_max points, endpoints kept, and flattened
//! to (x1, y1, x2, y2, ...). Placing each new point at distance d_v along the path, and
//! dropping the original vertices in between, is what eqs. 16-20 do one insertion at a time.

use crate::map::Grid;

/// The activations of a trajectory with consecutive repeats removed.
pub fn distinct_activations(grid: Grid, winners: &[usize]) -> Vec<[f32; 2]> {
    let mut out: Vec<[f32; 2]> = Vec::with_capacity(winners.len());
    let mut last = None;
    for &w in winners {
        if last != Some(w) {
            out.push(grid.position(w));
            last = Some(w);
        }
    }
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

/// Resamples a polyline to exactly `k` points spaced equally along its length (eq. 16 with
/// K_max - 1 segments), keeping both endpoints. A path of one point repeats it.
pub fn resample(path: &[[f32; 2]], k: usize) -> Vec<[f32; 2]> {
    assert!(k >= 2 && !path.is_empty(), "resample needs k >= 2 and a non-empty path");
    let segment = |i: usize| -> f64 {
        let (a, b) = (path[i], path[i + 1]);
        (((b[0] - a[0]) as f64).powi(2) + ((b[1] - a[1]) as f64).powi(2)).sqrt()
    };
    let lengths: Vec<f64> = (0..path.len().saturating_sub(1)).map(segment).collect();
    let total: f64 = lengths.iter().sum();
    if total == 0.0 {
        return vec![path[0]; k];
    }
    let step = total / (k - 1) as f64;
    let mut out = Vec::with_capacity(k);
    out.push(path[0]);
    let (mut seg, mut walked) = (0usize, 0.0f64);
    for i in 1..k - 1 {
        let target = step * i as f64;
        while seg + 1 < lengths.len() && walked + lengths[seg] < target {
            walked += lengths[seg];
            seg += 1;
        }
        // Eqs. 18/20: the point on segment (a_n, a_n+1) at distance (target - walked) from a_n.
        let t = if lengths[seg] > 0.0 { ((target - walked) / lengths[seg]).clamp(0.0, 1.0) } else { 0.0 };
        let (a, b) = (path[seg], path[seg + 1]);
        out.push([
            (a[0] as f64 + t * (b[0] - a[0]) as f64) as f32,
            (a[1] as f64 + t * (b[1] - a[1]) as f64) as f32,
        ]);
    }
    out.push(path[path.len() - 1]);
    out
}

/// The ordered vector of a trajectory: 2 * k_max numbers.
pub fn ordered_vector(grid: Grid, winners: &[usize], k_max: usize) -> Vec<f32> {
    let path = distinct_activations(grid, winners);
    resample(&path, k_max).into_iter().flatten().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeats_collapse_and_count() {
        let grid = Grid::new(3, 3);
        let w = [0, 0, 1, 1, 1, 4, 1];
        assert_eq!(distinct_activations(grid, &w), vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 0.0]]);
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
    fn a_single_activation_repeats() {
        assert_eq!(ordered_vector(Grid::new(2, 2), &[3, 3, 3], 3), vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0]);
    }
}
