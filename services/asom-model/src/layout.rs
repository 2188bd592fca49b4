//! Joint layouts: which joints a tracker reports, in which order, and which of them anchor the
//! body frame. A layout is data, so a new tracker needs a new layout value, not new code.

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
    fn bad_anchors_are_rejected() {
        let mut l = JointLayout::kinect_v1();
        l.neck = 40;
        assert!(l.validate().unwrap_err().to_string().contains("neck = 40"));
        let mut l = JointLayout::kinect_v1();
        l.left_hip = l.right_hip;
        assert!(l.validate().is_err());
    }
}
