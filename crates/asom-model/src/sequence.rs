//! Skeleton sequences as the model sees them: joint positions per frame, with an optional label.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::layout::JointLayout;

/// One frame: a position per joint of the layout, in the tracker's order.
pub type Frame = Vec<Vec3>;

/// A recorded or live sequence of frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sequence {
    /// Where the sequence came from (file name, stream id): used in error messages.
    pub id: String,
    pub frames: Vec<Frame>,
}

/// A sequence with its class index into [`Dataset::class_names`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LabelledSequence {
    pub sequence: Sequence,
    pub label: usize,
    /// The performer, for cross-subject protocols.
    pub subject: u32,
}

/// Labelled sequences that share a joint layout.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    pub name: String,
    pub layout: JointLayout,
    pub class_names: Vec<String>,
    pub sequences: Vec<LabelledSequence>,
}

impl Dataset {
    /// A dataset with only the sequences at `indices`, in that order.
    pub fn subset(&self, indices: &[usize]) -> Dataset {
        Dataset {
            name: self.name.clone(),
            layout: self.layout.clone(),
            class_names: self.class_names.clone(),
            sequences: indices.iter().map(|&i| self.sequences[i].clone()).collect(),
        }
    }

    pub fn frame_count(&self) -> usize {
        self.sequences.iter().map(|s| s.sequence.frames.len()).sum()
    }
}

/// A stream nobody cut into sequences: frames in capture order, each with the action it
/// belongs to (`None`: no action; the person is idle, walking, between actions). The truth of
/// one true action is a maximal run of frames with the same label.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContinuousStream {
    pub id: String,
    /// The performer, for cross-subject protocols.
    pub subject: u32,
    pub frames: Vec<Frame>,
    /// One per frame: an index into the dataset's class names, or `None`.
    pub labels: Vec<Option<usize>>,
}

impl ContinuousStream {
    /// The true actions: (first frame, end frame exclusive, label) of every maximal run of
    /// frames with the same label.
    pub fn true_segments(&self) -> Vec<(usize, usize, usize)> {
        label_runs(&self.labels)
    }
}

/// (first, end exclusive, label) of every maximal run of frames with the same label.
pub fn label_runs(labels: &[Option<usize>]) -> Vec<(usize, usize, usize)> {
    let mut out = Vec::new();
    let mut t = 0;
    while t < labels.len() {
        match labels[t] {
            Some(label) => {
                let start = t;
                while t < labels.len() && labels[t] == Some(label) {
                    t += 1;
                }
                out.push((start, t, label));
            }
            None => t += 1,
        }
    }
    out
}

/// Continuous streams that share a joint layout and a class list.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContinuousDataset {
    pub name: String,
    pub layout: JointLayout,
    pub class_names: Vec<String>,
    pub streams: Vec<ContinuousStream>,
}
