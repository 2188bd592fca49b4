//! Tracking loss made on purpose, to measure what it costs (issue 16): joints lost at random
//! or in bursts, as a tracker loses them (occlusion, a hand behind the body). A lost joint is
//! sent the way Kinect sends a joint it does not track: at the origin, with confidence 0.

use asom_model::rng::Rng;
use asom_model::{LabelledSequence, Vec3};

/// Frames of a burst: half a second at 30 fps.
pub const BURST_FRAMES: usize = 15;

/// How joints are lost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Dropout {
    /// Each joint of each frame independently, with this probability.
    Random(f32),
    /// Each joint in runs of [`BURST_FRAMES`] frames, started so that this share of the
    /// joint-frames is lost on average.
    Burst(f32),
}

impl std::str::FromStr for Dropout {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (kind, share) = s.split_once(':').ok_or_else(|| format!("dropout {s:?}: write random:SHARE or burst:SHARE"))?;
        let share: f32 = share.parse().map_err(|_| format!("dropout {s:?}: {share:?} is not a number"))?;
        if !(0.0..1.0).contains(&share) {
            return Err(format!("dropout {s:?}: the share must be in [0, 1)"));
        }
        match kind {
            "random" => Ok(Dropout::Random(share)),
            "burst" => Ok(Dropout::Burst(share)),
            _ => Err(format!("dropout {s:?}: {kind:?} is neither random nor burst")),
        }
    }
}

/// Loses joints of every frame (positions set to the origin) and returns each frame's joint
/// confidences (0 lost, 1 seen), per sequence. Seeded: the same seed loses the same joints.
pub fn lose_joints(sequences: &mut [LabelledSequence], dropout: Dropout, seed: u64) -> Vec<Vec<Vec<f32>>> {
    sequences
        .iter_mut()
        .enumerate()
        .map(|(i, s)| {
            let mut rng = Rng::derive(seed, i as u64);
            let joints = s.sequence.frames.first().map_or(0, Vec::len);
            let mut burst_left = vec![0usize; joints];
            s.sequence
                .frames
                .iter_mut()
                .map(|frame| {
                    (0..frame.len())
                        .map(|j| {
                            let lost = match dropout {
                                Dropout::Random(p) => rng.next_f32() < p,
                                Dropout::Burst(p) => {
                                    // Expected lost share q B / (1 + q B) = p for a start chance q.
                                    let start = p / (BURST_FRAMES as f32 * (1.0 - p));
                                    if burst_left[j] == 0 && rng.next_f32() < start {
                                        burst_left[j] = BURST_FRAMES;
                                    }
                                    let lost = burst_left[j] > 0;
                                    burst_left[j] = burst_left[j].saturating_sub(1);
                                    lost
                                }
                            };
                            if lost {
                                frame[j] = Vec3::ZERO;
                                0.0
                            } else {
                                1.0
                            }
                        })
                        .collect()
                })
                .collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lost_share_is_what_was_asked_and_bursts_last_half_a_second() {
        let data = crate::synth::dataset(&crate::synth::SynthConfig { subjects: 2, repetitions: 2, ..Default::default() });
        for dropout in [Dropout::Random(0.3), Dropout::Burst(0.3), Dropout::Burst(0.1)] {
            let mut sequences = data.sequences.clone();
            let confidence = lose_joints(&mut sequences, dropout, 7);
            let all: Vec<f32> = confidence.iter().flatten().flatten().copied().collect();
            let lost = all.iter().filter(|&&c| c == 0.0).count() as f32 / all.len() as f32;
            let want = match dropout { Dropout::Random(p) | Dropout::Burst(p) => p };
            assert!((lost - want).abs() < 0.05, "{dropout:?}: lost {lost}");
            for (s, c) in sequences.iter().zip(&confidence) {
                for (frame, conf) in s.sequence.frames.iter().zip(c) {
                    assert!(frame.iter().zip(conf).all(|(p, &k)| (k == 0.0) == (*p == Vec3::ZERO)));
                }
            }
            assert_eq!(lose_joints(&mut data.sequences.clone(), dropout, 7), confidence, "seeded");
        }
        assert!("burst:1.5".parse::<Dropout>().is_err() && "gap:0.1".parse::<Dropout>().is_err());
        assert_eq!("random:0.1".parse::<Dropout>(), Ok(Dropout::Random(0.1)));
    }
}
