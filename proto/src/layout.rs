//! Joint layout identifiers: which tracker a frame comes from, and so how many joints it has
//! and in which order. The numbers are part of the wire format and never change meaning.
//! These are the built-in layouts (their joint orders are the files in
//! `crates/asom-model/layouts/`, tabled in docs/wire-format.md); a user's layout file has an
//! id with the top bit set, derived from its joints, which this crate does not know.

use serde::{Deserialize, Serialize};

/// A tracker's skeleton, as carried in [`SkeletonFrame::layout_id`](crate::SkeletonFrame).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u32)]
pub enum LayoutId {
    /// Microsoft Kinect v1, 20 joints in MSR Action3D's order (not the SDK's; see 6).
    KinectV1 = 1,
    /// Microsoft Kinect v2, 25 joints.
    KinectV2 = 2,
    /// Azure Kinect body tracking, 32 joints.
    AzureKinect = 3,
    /// MediaPipe Pose, 33 landmarks.
    MediaPipePose = 4,
    /// Florence 3D Actions' 15 joints.
    Florence = 5,
    /// Microsoft Kinect v1, 20 joints in the Kinect SDK 1.x's order.
    KinectV1Sdk = 6,
    /// Stereolabs ZED body tracking, BODY_34.
    Zed34 = 7,
    /// Stereolabs ZED body tracking, BODY_38.
    Zed38 = 8,
}

impl LayoutId {
    pub const ALL: [LayoutId; 8] = [
        LayoutId::KinectV1,
        LayoutId::KinectV2,
        LayoutId::AzureKinect,
        LayoutId::MediaPipePose,
        LayoutId::Florence,
        LayoutId::KinectV1Sdk,
        LayoutId::Zed34,
        LayoutId::Zed38,
    ];

    pub fn from_u32(value: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|l| *l as u32 == value)
    }

    /// The joint layout names the model library uses (`kinect-v1`, ...).
    pub fn name(self) -> &'static str {
        match self {
            LayoutId::KinectV1 => "kinect-v1",
            LayoutId::KinectV2 => "kinect-v2",
            LayoutId::AzureKinect => "azure-kinect",
            LayoutId::MediaPipePose => "mediapipe-pose",
            LayoutId::Florence => "florence",
            LayoutId::KinectV1Sdk => "kinect-v1-sdk",
            LayoutId::Zed34 => "zed-34",
            LayoutId::Zed38 => "zed-38",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|l| l.name() == name)
    }

    pub fn joint_count(self) -> usize {
        match self {
            LayoutId::KinectV1 => 20,
            LayoutId::KinectV2 => 25,
            LayoutId::AzureKinect => 32,
            LayoutId::MediaPipePose => 33,
            LayoutId::Florence => 15,
            LayoutId::KinectV1Sdk => 20,
            LayoutId::Zed34 => 34,
            LayoutId::Zed38 => 38,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_names_and_counts_round_trip() {
        for l in LayoutId::ALL {
            assert_eq!(LayoutId::from_u32(l as u32), Some(l));
            assert_eq!(LayoutId::from_name(l.name()), Some(l));
            assert!(l.joint_count() <= crate::MAX_JOINTS);
        }
        assert_eq!(LayoutId::from_u32(0), None);
        assert_eq!(LayoutId::from_u32(9), None);
    }
}
