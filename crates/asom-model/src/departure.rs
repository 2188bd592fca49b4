//! The first frames of an action named by the direction the body leaves its first posture in
//! (issue 15; not in the paper, `departure.frames`, off by default).
//!
//! The A-SOM quantises the first, small departures from rest onto the same few neurons for
//! every action, so layers 3-5 need 8-12 frames to name one. The direction of the first
//! movement tells earlier: frame k's displacement from frame 0, each joint's at unit length,
//! named by a nearest class centroid, was right on 97 % of held-out synthetic performers at
//! frame 2, where the maps were right on 24 % (docs/results.md, run 23, the `lead_in` example).
//!
//! A [`Departure`] readout is a softmax ([`crate::softmax`]) for each count of observed frames
//! from 2 to `departure.frames` (or one for them all, `timing = "pooled"`), fitted on the
//! training sequences' frames as the model encodes them (so heading, size and bones are
//! normalised as the maps see them): the frame at that count against the sequence's first. While a reading has observed that many frames or fewer,
//! its recognition while the action is in progress is this readout's; from the next frame on,
//! and for its final (the whole sequence, or a segment that has ended), it is the maps'.

use serde::{Deserialize, Serialize};

use crate::config::{DepartureConfig, DepartureTiming, DepartureUnit};
use crate::map::argmax;
use crate::pipeline::Recognition;
use crate::softmax::{Softmax, SoftmaxParams};

/// One softmax per observed-frame count from 2 frames up, or one for them all.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Departure {
    unit: DepartureUnit,
    timing: DepartureTiming,
    /// The most observed frames it names.
    last_frame: usize,
    /// Per frame: `readouts[m - 2]` names a reading that has observed m frames; pooled: the
    /// one readout names them all.
    readouts: Vec<Softmax>,
}

/// A displacement shorter than this (in encoded units) has no direction: its part of the
/// feature is zero.
const NO_DIRECTION: f32 = 1e-6;

impl Departure {
    /// Fits a readout for each count of observed frames 2..=`frames` on the encoded training
    /// sequences long enough to have that many frames. Counts no training sequence reaches
    /// get no readout (the maps name those readings).
    pub fn fit(encoded: &[Vec<Vec<f32>>], labels: &[usize], classes: usize, config: &DepartureConfig, params: SoftmaxParams) -> Departure {
        let DepartureConfig { frames, unit, timing } = *config;
        let at = |observed: usize| -> (Vec<Vec<f32>>, Vec<usize>) {
            encoded
                .iter()
                .zip(labels)
                .filter(|(frames, _)| frames.len() >= observed)
                .map(|(frames, &label)| (direction(unit, &frames[0], &frames[observed - 1]), label))
                .unzip()
        };
        let reached = (2..=frames).take_while(|&m| encoded.iter().any(|f| f.len() >= m)).count();
        let readouts = match timing {
            DepartureTiming::PerFrame => (2..reached + 2).map(&at).map(|(v, l)| Softmax::fit(&v, &l, classes, params, &mut |_| {})).collect(),
            DepartureTiming::Pooled if reached > 0 => {
                let (mut vectors, mut named) = (Vec::new(), Vec::new());
                for m in 2..reached + 2 {
                    let (v, l) = at(m);
                    vectors.extend(v);
                    named.extend(l);
                }
                vec![Softmax::fit(&vectors, &named, classes, params, &mut |_| {})]
            }
            DepartureTiming::Pooled => Vec::new(),
        };
        let last_frame = if readouts.is_empty() { 1 } else { reached + 1 };
        Departure { unit, timing, last_frame, readouts }
    }

    /// The recognition of a reading that has observed `observed` frames, the first `first` and
    /// the latest `latest`; `None` when the maps name it (one frame, or more than this
    /// readout covers).
    pub fn recognise(&self, observed: usize, first: &[f32], latest: &[f32]) -> Option<Recognition> {
        if !(2..=self.last_frame).contains(&observed) {
            return None;
        }
        let readout = match self.timing {
            DepartureTiming::PerFrame => self.readouts.get(observed - 2)?,
            DepartureTiming::Pooled => self.readouts.first()?,
        };
        let scores = readout.scores(&direction(self.unit, first, latest));
        Some(Recognition { class: argmax(&scores), scores })
    }

    /// The most observed frames this readout names.
    pub fn last_frame(&self) -> usize {
        self.last_frame
    }

    /// A decoded readout fits its model: it names at most `frames` frames, with one readout
    /// per count from 2 (per frame) or one for them all (pooled), each over `dim` inputs and
    /// `classes` classes.
    pub(crate) fn check(&self, frames: usize, dim: usize, classes: usize) -> Result<(), String> {
        if self.last_frame > frames.max(1) || self.last_frame == 0 {
            return Err(format!("a departure readout naming up to {} frames, departure.frames is {frames}", self.last_frame));
        }
        let expected = match (self.timing, self.last_frame) {
            (_, 1) => 0,
            (DepartureTiming::PerFrame, last) => last - 1,
            (DepartureTiming::Pooled, _) => 1,
        };
        if self.readouts.len() != expected {
            return Err(format!("{} departure readouts for {} frames, {:?} timing needs {expected}", self.readouts.len(), self.last_frame, self.timing));
        }
        for r in &self.readouts {
            r.check().map_err(|e| format!("departure {e}"))?;
            if r.dim() != dim || r.classes() != classes {
                return Err(format!("a departure readout over {} inputs and {} classes, the model encodes {dim} and names {classes}", r.dim(), r.classes()));
            }
        }
        Ok(())
    }
}

/// The displacement from `first` to `latest` at unit length: each joint's (each three values)
/// with `unit = "joint"`, so that a hand's small first movement counts as much as the trunk's,
/// or the whole vector's with `unit = "whole"`.
pub fn direction(unit: DepartureUnit, first: &[f32], latest: &[f32]) -> Vec<f32> {
    let mut d: Vec<f32> = latest.iter().zip(first).map(|(l, f)| l - f).collect();
    let group = match unit {
        DepartureUnit::Joint if d.len() % 3 == 0 => 3,
        _ => d.len().max(1),
    };
    for part in d.chunks_mut(group) {
        let norm = part.iter().map(|v| v * v).sum::<f32>().sqrt();
        let scale = if norm > NO_DIRECTION { 1.0 / norm } else { 0.0 };
        part.iter_mut().for_each(|v| *v *= scale);
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    const PARAMS: SoftmaxParams = SoftmaxParams { epochs: 200, rate: 0.5, l2: 1e-3 };

    fn config(frames: usize, timing: DepartureTiming) -> DepartureConfig {
        DepartureConfig { frames, unit: DepartureUnit::Joint, timing }
    }

    #[test]
    fn each_joint_s_displacement_has_unit_length_and_a_still_joint_none() {
        let d = direction(DepartureUnit::Joint, &[0.0, 0.0, 0.0, 1.0, 1.0, 1.0], &[0.0, 0.0, 0.1, 1.0, 1.0, 1.0]);
        assert_eq!(d, vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
        let d = direction(DepartureUnit::Whole, &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], &[0.0, 0.0, 3.0, 4.0, 0.0, 0.0]);
        assert_eq!(d, vec![0.0, 0.0, 0.6, 0.8, 0.0, 0.0]);
    }

    /// Two actions leave the same posture in opposite directions, by different amounts per
    /// person: a readout names each from its second frame, and leaves longer readings alone.
    #[test]
    fn the_direction_of_the_first_movement_names_the_action() {
        let sequence = |sign: f32, speed: f32| -> Vec<Vec<f32>> { (0..6).map(|t| vec![0.5 + sign * speed * t as f32, 0.2, 0.1]).collect() };
        let encoded: Vec<Vec<Vec<f32>>> = [0.01, 0.02, 0.05].iter().flat_map(|&s| [sequence(1.0, s), sequence(-1.0, s)]).collect();
        let labels = [0, 1, 0, 1, 0, 1];
        for timing in [DepartureTiming::PerFrame, DepartureTiming::Pooled] {
            let departure = Departure::fit(&encoded, &labels, 2, &config(4, timing), PARAMS);
            assert_eq!(departure.last_frame(), 4);
            let unseen = sequence(-1.0, 0.003);
            for observed in 2..=4 {
                let named = departure.recognise(observed, &unseen[0], &unseen[observed - 1]).unwrap();
                assert_eq!(named.class, 1, "{timing:?}, {observed} frames");
                assert!(named.scores[1] > 0.9, "{:?}", named.scores);
            }
            assert_eq!(departure.recognise(1, &unseen[0], &unseen[0]), None);
            assert_eq!(departure.recognise(5, &unseen[0], &unseen[4]), None);
            assert!(departure.check(4, 3, 2).is_ok());
            assert!(departure.check(3, 3, 2).unwrap_err().contains("up to 4 frames"));
            assert!(departure.check(4, 6, 2).unwrap_err().contains("over 3 inputs"));
        }
    }

    #[test]
    fn a_file_with_readouts_its_timing_does_not_use_is_refused() {
        let encoded: Vec<Vec<Vec<f32>>> = vec![(0..4).map(|t| vec![t as f32, 0.0, 0.0]).collect(), (0..4).map(|t| vec![-(t as f32), 0.0, 0.0]).collect()];
        let mut departure = Departure::fit(&encoded, &[0, 1], 2, &config(4, DepartureTiming::PerFrame), PARAMS);
        departure.timing = DepartureTiming::Pooled;
        assert!(departure.check(4, 3, 2).unwrap_err().contains("3 departure readouts"));
    }

    #[test]
    fn counts_no_training_sequence_reaches_get_no_readout() {
        let encoded = vec![vec![vec![0.0, 0.0, 0.0], vec![1.0, 0.0, 0.0], vec![2.0, 0.0, 0.0]], vec![vec![0.0; 3], vec![-1.0, 0.0, 0.0]]];
        for timing in [DepartureTiming::PerFrame, DepartureTiming::Pooled] {
            let departure = Departure::fit(&encoded, &[0, 1], 2, &config(10, timing), PARAMS);
            assert_eq!(departure.last_frame(), 3, "{timing:?}");
            assert!(departure.check(10, 3, 2).is_ok());
        }
    }
}
