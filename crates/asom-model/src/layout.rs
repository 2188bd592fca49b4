//! Joint layouts: which joints a tracker reports, in which order, and which of them anchor the
//! body frame. A layout is data, so a new tracker needs a new layout value, not new code.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

/// A tracker's skeleton: joint names in wire order and the joints the preprocessing needs.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct JointLayout {
    /// Short identifier, e.g. `kinect-v1`.
    pub name: String,
    /// Joint names in the order the tracker reports them.
    pub joints: Vec<String>,
    /// Index of the right hip (p1 of the ego-centred transform).
    pub right_hip: usize,
    /// Index of the left hip (p2).
    pub left_hip: usize,
    /// Index of the body centre, the origin of the ego-centred frame (p3: hip centre or spine).
    pub centre: usize,
    /// Index of the neck / shoulder centre: centre-to-neck is the body length used for scaling.
    pub neck: usize,
}

impl JointLayout {
    /// Kinect v1 (20 joints) in the order of MSR Action3D's files.
    pub fn kinect_v1() -> Self {
        let joints = [
            "right shoulder", "left shoulder", "shoulder center", "spine", "right hip", "left hip",
            "hip center", "right elbow", "left elbow", "right wrist", "left wrist", "right hand",
            "left hand", "right knee", "left knee", "right ankle", "left ankle", "right foot",
            "left foot", "head",
        ];
        JointLayout {
            name: "kinect-v1".into(),
            joints: joints.iter().map(|s| s.to_string()).collect(),
            right_hip: 4,
            left_hip: 5,
            centre: 6,
            neck: 2,
        }
    }

    /// Florence 3D Actions (15 joints); the spine is the centre, as in the author's code.
    pub fn florence() -> Self {
        let joints = [
            "head", "neck", "spine", "left shoulder", "left elbow", "left wrist", "right shoulder",
            "right elbow", "right wrist", "left hip", "left knee", "left ankle", "right hip",
            "right knee", "right ankle",
        ];
        JointLayout {
            name: "florence".into(),
            joints: joints.iter().map(|s| s.to_string()).collect(),
            right_hip: 12,
            left_hip: 9,
            centre: 2,
            neck: 1,
        }
    }

    /// The built-in layouts, by name.
    pub fn builtin(name: &str) -> Option<Self> {
        match name {
            "kinect-v1" => Some(Self::kinect_v1()),
            "florence" => Some(Self::florence()),
            _ => None,
        }
    }

    pub fn joint_count(&self) -> usize {
        self.joints.len()
    }

    pub fn index_of(&self, joint: &str) -> Option<usize> {
        self.joints.iter().position(|j| j == joint)
    }

    /// The joint's mirror image through the body's sagittal plane: `left X` and `right X`
    /// are each other's; a joint named neither way (head, spine) is its own. `None` when a
    /// sided joint has no partner of the other side.
    pub fn mirror_partner(&self, joint: usize) -> Option<usize> {
        let name = &self.joints[joint];
        let partner = if let Some(rest) = name.strip_prefix("left ") {
            format!("right {rest}")
        } else if let Some(rest) = name.strip_prefix("right ") {
            format!("left {rest}")
        } else {
            return Some(joint);
        };
        self.index_of(&partner)
    }

    /// Where the pelvis of `frame` is: the mean of the hips and the body centre (a joint the
    /// frame lacks counts as the origin; frames are checked against the layout before this).
    pub fn pelvis(&self, frame: &[Vec3]) -> Vec3 {
        [self.right_hip, self.left_hip, self.centre].iter().map(|&j| frame.get(j).copied().unwrap_or_default()).sum::<Vec3>() / 3.0
    }

    /// The mirror image of a captured skeleton: reflected through the tracker's x = 0 plane,
    /// each sided joint taking its partner's place (a left-handed wave from a right-handed
    /// one; for tests and for checking a model on the other hand). `None` when the layout
    /// cannot be mirrored or the frame has the wrong joint count.
    pub fn mirror_image(&self, frame: &[Vec3]) -> Option<Vec<Vec3>> {
        if frame.len() != self.joints.len() || self.check_mirror().is_err() {
            return None;
        }
        let reflect = |p: Vec3| Vec3::new(-p.x, p.y, p.z);
        (0..frame.len()).map(|j| self.mirror_partner(j).map(|partner| reflect(frame[partner]))).collect()
    }

    /// Which side of the body a joint is on, by its name.
    pub fn side(&self, joint: usize) -> Side {
        let name = &self.joints[joint];
        if name.starts_with("left ") {
            Side::Left
        } else if name.starts_with("right ") {
            Side::Right
        } else {
            Side::Midline
        }
    }

    /// Checks that the layout can be mirrored: every sided joint has its partner and the two
    /// hips are each other's (so the body frame of a mirrored posture is the original's).
    pub fn check_mirror(&self) -> Result<()> {
        let fail = |reason: String| ModelError::InvalidLayout { layout: self.name.clone(), reason };
        for joint in 0..self.joints.len() {
            if self.mirror_partner(joint).is_none() {
                return Err(fail(format!("cannot mirror: joint {:?} has no partner on the other side", self.joints[joint])));
            }
        }
        if self.mirror_partner(self.right_hip) != Some(self.left_hip) {
            return Err(fail(format!(
                "cannot mirror: the right hip {:?} and left hip {:?} are not named as a left/right pair",
                self.joints[self.right_hip], self.joints[self.left_hip]
            )));
        }
        Ok(())
    }

    /// Checks that the anchor joints exist and are distinct.
    pub fn validate(&self) -> Result<()> {
        let fail = |reason: String| ModelError::InvalidLayout { layout: self.name.clone(), reason };
        if self.joints.len() < 4 {
            return Err(fail(format!("{} joints; at least 4 are needed", self.joints.len())));
        }
        let anchors = [
            ("right_hip", self.right_hip),
            ("left_hip", self.left_hip),
            ("centre", self.centre),
            ("neck", self.neck),
        ];
        for (what, index) in anchors {
            if index >= self.joints.len() {
                return Err(fail(format!("{what} = {index} but there are {} joints", self.joints.len())));
            }
        }
        for (i, (a, ia)) in anchors.iter().enumerate() {
            for (b, ib) in &anchors[i + 1..] {
                if ia == ib {
                    return Err(fail(format!("{a} and {b} are the same joint ({ia})")));
                }
            }
        }
        let mut names: Vec<&String> = self.joints.iter().collect();
        names.sort();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(fail(format!("joint name {:?} appears twice", w[0])));
        }
        Ok(())
    }
}

/// A joint's side, for mirroring.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Left,
    Right,
    Midline,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_layouts_are_valid() {
        for layout in [JointLayout::kinect_v1(), JointLayout::florence()] {
            layout.validate().unwrap();
            assert!(layout.joints[layout.right_hip].contains("right hip"));
            assert!(layout.joints[layout.left_hip].contains("left hip"));
        }
        assert_eq!(JointLayout::kinect_v1().joint_count(), 20);
        assert_eq!(JointLayout::florence().joint_count(), 15);
    }

    #[test]
    fn builtin_layouts_mirror_left_onto_right() {
        for layout in [JointLayout::kinect_v1(), JointLayout::florence()] {
            layout.check_mirror().unwrap();
            for j in 0..layout.joint_count() {
                let partner = layout.mirror_partner(j).unwrap();
                assert_eq!(layout.mirror_partner(partner), Some(j), "{}", layout.joints[j]);
                let (a, b) = (layout.side(j), layout.side(partner));
                assert!(matches!((a, b), (Side::Left, Side::Right) | (Side::Right, Side::Left) | (Side::Midline, Side::Midline)));
            }
            assert_eq!(layout.mirror_partner(layout.centre), Some(layout.centre));
        }
        let k = JointLayout::kinect_v1();
        assert_eq!(k.mirror_partner(k.index_of("right hand").unwrap()), k.index_of("left hand"));
    }

    #[test]
    fn a_layout_without_partners_cannot_mirror() {
        let mut l = JointLayout::florence();
        l.joints[5] = "left paw".into();
        let err = l.check_mirror().unwrap_err().to_string();
        assert!(err.contains("\"left paw\" has no partner"), "{err}");
        let mut l = JointLayout::florence();
        l.left_hip = 3; // the left shoulder: valid anchors, but not the right hip's partner
        l.validate().unwrap();
        assert!(l.check_mirror().unwrap_err().to_string().contains("not named as a left/right pair"));
    }

    #[test]
    fn bad_anchors_are_rejected() {
        let mut l = JointLayout::kinect_v1();
        l.neck = 40;
        assert!(l.validate().unwrap_err().to_string().contains("neck = 40"));
        let mut l = JointLayout::kinect_v1();
        l.left_hip = l.right_hip;
        assert!(l.validate().is_err());
    }
}
