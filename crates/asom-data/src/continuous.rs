//! Continuous streams built from segmented recordings: the benchmarks have no continuous
//! versions, so each subject's sequences are played back to back, in a seeded random order,
//! joined by the subject's own rest posture and smooth transitions of random length, never by
//! a cut.
//!
//! Per subject: every sequence is first moved (translated, not turned) so that the pelvis of
//! its first frame (the mean of the hips and the body centre) stands at the mean of those
//! places: the person stays on one spot, as a person being watched does, instead of sliding
//! between where each recording happened to be made. The rest posture is then the mean of
//! the first frames (where every recording starts: standing, arms down). A stream opens with the subject at rest; each
//! sequence is reached from rest and left for rest by a smoothstep interpolation of the joints
//! over 8-20 frames, and rest is held for 0-30 frames between two sequences (a fifth of the
//! pauses are none), with 4 mm of Gaussian jitter per coordinate while held. Frames of a
//! sequence carry its label; transitions and rest carry none.

use asom_model::rng::Rng;
use asom_model::sequence::{ContinuousDataset, ContinuousStream, Dataset, Frame};
use glam::Vec3;

/// Jitter of a held rest posture, metres per coordinate.
const REST_JITTER: f32 = 0.004;

/// One stream per subject of `data`, its sequences joined as described above.
pub fn join_by_subject(data: &Dataset, seed: u64) -> ContinuousDataset {
    let mut subjects: Vec<u32> = data.sequences.iter().map(|s| s.subject).collect();
    subjects.sort_unstable();
    subjects.dedup();
    let streams = subjects
        .iter()
        .map(|&subject| {
            let mut rng = Rng::derive(seed, 0xC0_1000 + subject as u64);
            let mut order: Vec<usize> = (0..data.sequences.len()).filter(|&i| data.sequences[i].subject == subject).collect();
            rng.shuffle(&mut order);
            join(data, &order, subject, &mut rng)
        })
        .collect();
    ContinuousDataset { name: format!("{}-continuous", data.name), layout: data.layout.clone(), class_names: data.class_names.clone(), streams }
}

fn join(data: &Dataset, order: &[usize], subject: u32, rng: &mut Rng) -> ContinuousStream {
    let pelvis = |f: &Frame| data.layout.pelvis(f);
    let place = order.iter().map(|&i| pelvis(&data.sequences[i].sequence.frames[0])).sum::<Vec3>() / order.len().max(1) as f32;
    let placed: Vec<Vec<Frame>> = order
        .iter()
        .map(|&i| {
            let frames = &data.sequences[i].sequence.frames;
            let shift = place - pelvis(&frames[0]);
            frames.iter().map(|f| f.iter().map(|p| *p + shift).collect()).collect()
        })
        .collect();
    let rest = rest_posture(placed.iter().map(|frames| &frames[0]));
    let mut frames: Vec<Frame> = Vec::new();
    let mut labels: Vec<Option<usize>> = Vec::new();
    let hold = |frames: &mut Vec<Frame>, labels: &mut Vec<Option<usize>>, n: usize, rng: &mut Rng| {
        for _ in 0..n {
            frames.push(rest.iter().map(|&p| p + jitter(rng)).collect());
            labels.push(None);
        }
    };
    hold(&mut frames, &mut labels, 20, rng);
    for (k, (&i, sequence)) in order.iter().zip(&placed).enumerate() {
        let label = data.sequences[i].label;
        let (first, last) = (&sequence[0], sequence.last().expect("sequences have frames"));
        let from = frames.last().cloned().unwrap_or_else(|| rest.clone());
        transition(&mut frames, &mut labels, &from, first, 8 + rng.below(13));
        frames.extend(sequence.iter().cloned());
        labels.extend(std::iter::repeat_n(Some(label), sequence.len()));
        transition(&mut frames, &mut labels, last, &rest, 8 + rng.below(13));
        let pause = if k + 1 == order.len() { 20 } else if rng.next_f64() < 0.2 { 0 } else { rng.below(31) };
        hold(&mut frames, &mut labels, pause, rng);
    }
    ContinuousStream { id: format!("{}/s{subject:02}", data.name), subject, frames, labels }
}

fn jitter(rng: &mut Rng) -> Vec3 {
    Vec3::new(rng.normal() as f32, rng.normal() as f32, rng.normal() as f32) * REST_JITTER
}

/// The mean posture of these frames, joint by joint.
fn rest_posture<'a>(frames: impl Iterator<Item = &'a Frame>) -> Frame {
    let mut sum: Frame = Vec::new();
    let mut n = 0.0f32;
    for f in frames {
        if sum.is_empty() {
            sum = vec![Vec3::ZERO; f.len()];
        }
        for (s, p) in sum.iter_mut().zip(f) {
            *s += *p;
        }
        n += 1.0;
    }
    sum.iter().map(|s| *s / n.max(1.0)).collect()
}

/// Frames strictly between `from` and `to`, easing in and out (smoothstep), labelled none.
fn transition(frames: &mut Vec<Frame>, labels: &mut Vec<Option<usize>>, from: &Frame, to: &Frame, n: usize) {
    for t in 1..=n {
        let s = t as f32 / (n + 1) as f32;
        let e = s * s * (3.0 - 2.0 * s);
        frames.push(from.iter().zip(to).map(|(a, b)| *a + (*b - *a) * e).collect());
        labels.push(None);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{dataset, SynthConfig};

    #[test]
    fn every_sequence_appears_once_labelled_and_joined_without_a_cut() {
        let data = dataset(&SynthConfig { subjects: 2, repetitions: 2, ..Default::default() });
        let joined = join_by_subject(&data, 3);
        assert_eq!(joined.streams.len(), 2);
        assert_eq!(joined, join_by_subject(&data, 3), "seeded");
        for stream in &joined.streams {
            let mine: Vec<_> = data.sequences.iter().filter(|s| s.subject == stream.subject).collect();
            let segments = stream.true_segments();
            assert_eq!(segments.len(), mine.len(), "one true action per sequence");
            let labelled: usize = mine.iter().map(|s| s.sequence.frames.len()).sum();
            assert_eq!(stream.labels.iter().filter(|l| l.is_some()).count(), labelled);
            // No jump between consecutive frames larger than the recordings' own.
            let largest_own = mine
                .iter()
                .flat_map(|s| s.sequence.frames.windows(2).map(|w| w[0].iter().zip(&w[1]).map(|(a, b)| (*a - *b).length()).fold(0.0, f32::max)))
                .fold(0.0, f32::max);
            for w in stream.frames.windows(2) {
                let jump = w[0].iter().zip(&w[1]).map(|(a, b)| (*a - *b).length()).fold(0.0, f32::max);
                // (1e-4: moving a recording rounds its own jumps in the last digit)
                assert!(jump <= largest_own.max(0.05) + 1e-4, "a cut: {jump} m");
            }
            // Every action starts on the same spot: the pelvis of each one's first frame.
            let starts: Vec<Vec3> = segments.iter().map(|&(a, _, _)| data.layout.pelvis(&stream.frames[a])).collect();
            assert!(starts.iter().all(|p| p.distance(starts[0]) < 1e-4), "{starts:?}");
        }
    }
}
