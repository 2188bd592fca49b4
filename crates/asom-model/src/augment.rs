//! More training performers from the ones recorded (issue 17; not in the paper,
//! `[augment]`, off by default).
//!
//! A new person does an action with their own amplitude, and the body frame of the paper
//! (NOTES.md: z from the hip line up to the body centre, y across the hips) faces wherever the
//! tracker put the hips. Each copy of a training sequence moves every frame further from or
//! nearer to the sequence's mean posture by one factor `a` drawn in `1 ± amplitude`, and turns
//! the whole body about the frame's up axis by one angle drawn in `± turn_degrees`. Copies are
//! made of the encoded frames (body frame, bones as the preprocessing left them), so every
//! layer trains on them as on the recordings: the A-SOM, the ordered vectors, every readout and
//! the departure readout. The draws come from the model's seed through a stream of their own,
//! so a model without copies is the paper's, bit for bit.

use crate::config::AugmentConfig;
use crate::rng::Rng;

/// The stream the copies' draws come from (distinct from every other use of the seed).
const AUGMENT_STREAM: u64 = 0xA06_3E17;

/// Appends `config.copies` copies of every sequence of `encoded` (frames of `joints` joints per
/// block of x, y, z, the position block first, then any velocity and acceleration blocks),
/// each with its label, after the originals.
pub fn extend_with_copies(encoded: &mut Vec<Vec<Vec<f32>>>, labels: &mut Vec<usize>, joints: usize, config: &AugmentConfig, seed: u64) {
    if config.copies == 0 {
        return;
    }
    let mut rng = Rng::derive(seed, AUGMENT_STREAM);
    let originals = encoded.len();
    for _ in 0..config.copies {
        for i in 0..originals {
            let amplitude = 1.0 + config.amplitude as f64 * rng.uniform(-1.0, 1.0);
            let turn = (config.turn_degrees as f64 * rng.uniform(-1.0, 1.0)).to_radians();
            let copy = copy_of(&encoded[i], joints, amplitude as f32, turn as f32);
            encoded.push(copy);
            labels.push(labels[i]);
        }
    }
}

/// One copy of a sequence: each position moved `amplitude` times as far from the sequence's
/// mean posture, the derivatives scaled alike, everything turned by `turn` radians about z.
pub fn copy_of(frames: &[Vec<f32>], joints: usize, amplitude: f32, turn: f32) -> Vec<Vec<f32>> {
    let positions = 3 * joints;
    let mean = mean_posture(frames, positions);
    let (sin, cos) = turn.sin_cos();
    frames
        .iter()
        .map(|frame| {
            let mut out = frame.clone();
            for (block, chunk) in out.chunks_mut(positions).enumerate() {
                for (slot, p) in chunk.chunks_mut(3).enumerate() {
                    // p + (a - 1)(p - m) rather than m + a(p - m): a copy with a = 1 and no
                    // turn is then the sequence to the bit.
                    let (x, y) = if block == 0 {
                        let m = &mean[3 * slot..3 * slot + 3];
                        let away = |v: f32, m: f32| v + (amplitude - 1.0) * (v - m);
                        p[2] = away(p[2], m[2]);
                        (away(p[0], m[0]), away(p[1], m[1]))
                    } else {
                        p[2] *= amplitude;
                        (amplitude * p[0], amplitude * p[1])
                    };
                    p[0] = cos * x - sin * y;
                    p[1] = sin * x + cos * y;
                }
            }
            out
        })
        .collect()
}

/// The mean of the position block over a sequence's frames.
fn mean_posture(frames: &[Vec<f32>], positions: usize) -> Vec<f32> {
    let mut mean = vec![0.0f64; positions];
    for frame in frames {
        for (m, &v) in mean.iter_mut().zip(&frame[..positions]) {
            *m += v as f64;
        }
    }
    let n = frames.len().max(1) as f64;
    mean.into_iter().map(|m| (m / n) as f32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sequence() -> Vec<Vec<f32>> {
        // Two joints, positions then velocities.
        vec![vec![1.0, 0.0, 2.0, 0.0, 1.0, -1.0, 0.5, 0.0, 0.1, 0.0, 0.0, 0.0], vec![3.0, 0.0, 4.0, 0.0, 3.0, 1.0, 0.5, 0.0, 0.1, 0.0, 0.0, 0.0]]
    }

    #[test]
    fn a_copy_without_amplitude_or_turn_is_the_sequence() {
        assert_eq!(copy_of(&sequence(), 2, 1.0, 0.0), sequence());
    }

    #[test]
    fn amplitude_moves_each_position_from_the_mean_posture_and_scales_the_derivatives() {
        let copy = copy_of(&sequence(), 2, 2.0, 0.0);
        // The first joint's mean is (2, 0, 3): frame 0 at (1, 0, 2) moves to (0, 0, 1).
        assert_eq!(&copy[0][..3], &[0.0, 0.0, 1.0]);
        assert_eq!(&copy[1][..3], &[4.0, 0.0, 5.0]);
        // The velocity block doubles.
        assert_eq!(&copy[0][6..9], &[1.0, 0.0, 0.2]);
    }

    #[test]
    fn a_turn_rotates_every_joint_about_the_up_axis() {
        let copy = copy_of(&sequence(), 2, 1.0, std::f32::consts::FRAC_PI_2);
        for (a, b) in copy.iter().zip(sequence()) {
            for (p, q) in a.chunks(3).zip(b.chunks(3)) {
                // A quarter turn: (x, y) -> (-y, x); heights unchanged.
                assert!((p[0] + q[1]).abs() < 1e-6 && (p[1] - q[0]).abs() < 1e-6 && p[2] == q[2], "{p:?} from {q:?}");
            }
        }
    }

    #[test]
    fn copies_follow_the_originals_with_their_labels_and_the_same_draws_per_seed() {
        let config = AugmentConfig { copies: 2, amplitude: 0.2, turn_degrees: 10.0 };
        let run = |seed| {
            let (mut encoded, mut labels) = (vec![sequence(), sequence()], vec![3, 5]);
            extend_with_copies(&mut encoded, &mut labels, 2, &config, seed);
            (encoded, labels)
        };
        let (encoded, labels) = run(7);
        assert_eq!(labels, vec![3, 5, 3, 5, 3, 5]);
        assert_eq!(encoded.len(), 6);
        assert_eq!(&encoded[..2], &[sequence(), sequence()]);
        assert!(encoded[2..].iter().all(|c| *c != sequence()), "every copy differs from its original");
        assert_eq!(run(7), (encoded.clone(), labels), "the same seed makes the same copies");
        assert_ne!(run(8).0, encoded, "another seed other copies");
        let none = AugmentConfig { copies: 0, ..config };
        let (mut e, mut l) = (vec![sequence()], vec![1]);
        extend_with_copies(&mut e, &mut l, 2, &none, 7);
        assert_eq!((e, l), (vec![sequence()], vec![1]));
    }
}
