//! Joints the tracker did not see. Trackers report a confidence per joint (Kinect: tracked /
//! inferred / not tracked; MediaPipe: visibility); a joint below a threshold is not fed to
//! the model as if measured but filled by a stated rule, the same online (the recognizer, from
//! the frames' `confidence`) and offline (`asom eval --dropout`).
//!
//! The rule: a joint below the threshold takes its last confident position, moved with the body
//! since then (by how far the pelvis, the mean of the hips and the centre, moved); the pelvis's
//! own joints, when they are the ones missing, stay where they were last seen. A joint never yet
//! seen confidently is left as sent.

use glam::Vec3;

use crate::layout::JointLayout;

/// The per-stream state of the fill rule.
#[derive(Clone, Debug)]
pub struct JointFill {
    threshold: f32,
    /// Per joint: its last confident position and the pelvis at that frame.
    last_seen: Vec<Option<(Vec3, Vec3)>>,
    pelvis_joints: Vec<usize>,
}

impl JointFill {
    /// Joints with a confidence below `threshold` are filled (0: none is).
    pub fn new(layout: &JointLayout, threshold: f32) -> Self {
        let mut pelvis_joints = vec![layout.right_hip, layout.left_hip];
        pelvis_joints.extend_from_slice(layout.centre.joints());
        JointFill { threshold, last_seen: vec![None; layout.joint_count()], pelvis_joints }
    }

    /// Fills the frame in place (`confidence` one per joint); returns how many joints it filled.
    pub fn apply(&mut self, layout: &JointLayout, frame: &mut [Vec3], confidence: &[f32]) -> usize {
        if self.threshold <= 0.0 || frame.len() != self.last_seen.len() || confidence.len() != frame.len() {
            return 0;
        }
        let missing = |j: usize| confidence[j] < self.threshold;
        let mut filled = 0;
        // The pelvis first: its joints stay where they were last seen.
        for &j in &self.pelvis_joints {
            if missing(j) {
                if let Some((p, _)) = self.last_seen[j] {
                    frame[j] = p;
                    filled += 1;
                }
            }
        }
        let pelvis = layout.pelvis(frame);
        for (j, (position, seen)) in frame.iter_mut().zip(self.last_seen.iter_mut()).enumerate() {
            if !missing(j) {
                *seen = Some((*position, pelvis));
            } else if !self.pelvis_joints.contains(&j) {
                if let Some((p, pelvis_then)) = *seen {
                    *position = p + (pelvis - pelvis_then);
                    filled += 1;
                }
            }
        }
        filled
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(layout: &JointLayout, shift: f32) -> Vec<Vec3> {
        (0..layout.joint_count()).map(|j| Vec3::new(j as f32 * 0.1 + shift, 0.05 * j as f32, 2.5)).collect()
    }

    #[test]
    fn a_missing_joint_moves_with_the_body_from_where_it_was_last_seen() {
        let l = JointLayout::kinect_v1();
        let mut fill = JointFill::new(&l, 0.5);
        let hand = l.index_of("right hand").unwrap();
        let mut first = frame(&l, 0.0);
        let mut confidence = vec![1.0; l.joint_count()];
        assert_eq!(fill.apply(&l, &mut first, &confidence), 0);
        // The body moves 0.3 m to the right; the hand is lost and reported at the origin.
        let mut second = frame(&l, 0.3);
        second[hand] = Vec3::ZERO;
        confidence[hand] = 0.1;
        assert_eq!(fill.apply(&l, &mut second, &confidence), 1);
        assert!((second[hand] - (first[hand] + Vec3::new(0.3, 0.0, 0.0))).length() < 1e-5, "{}", second[hand]);
        // A lost hip stays where it was; a joint never seen is left as sent.
        let mut third = frame(&l, 0.6);
        confidence[l.right_hip] = 0.0;
        let mut fresh = JointFill::new(&l, 0.5);
        let sent = third.clone();
        assert_eq!(fresh.apply(&l, &mut third.clone(), &confidence), 0);
        fill.apply(&l, &mut third, &confidence);
        assert_eq!(third[l.right_hip], second[l.right_hip]);
        assert_ne!(third[hand], sent[hand]);
        // Threshold 0: nothing is filled.
        let mut off = JointFill::new(&l, 0.0);
        assert_eq!(off.apply(&l, &mut frame(&l, 0.0), &vec![0.0; l.joint_count()]), 0);
    }
}
