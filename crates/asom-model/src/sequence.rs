//! Skeleton sequences as the model sees them: joint positions per frame, with an optional label.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::layout::{JointLayout, JointMapping};
use crate::pipeline::Pipeline;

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

    /// The dataset in a model's terms: labels as indices into the model's classes (a test set
    /// may hold fewer classes than the model knows, in any order; a class the model does not
    /// know is refused by name), frames in the model's layout ([`Pipeline::mapping_from`], when
    /// the dataset's layout is another). Returns the mapping used, if any.
    pub fn in_model_terms(mut self, model: &Pipeline) -> Result<(Dataset, Option<JointMapping>)> {
        let classes = model.class_names();
        let unknown: Vec<&String> = self.class_names.iter().filter(|c| !classes.contains(c)).collect();
        if !unknown.is_empty() {
            return Err(ModelError::InvalidTrainingData(format!(
                "{} holds classes the model does not know: {unknown:?} (the model knows {classes:?})",
                self.name
            )));
        }
        let index: Vec<usize> = self.class_names.iter().map(|c| classes.iter().position(|k| k == c).expect("checked above")).collect();
        for s in &mut self.sequences {
            s.label = index[s.label];
        }
        self.class_names = classes.to_vec();
        self.in_layout_of(model)
    }

    /// The sequences' frames in the model's layout ([`Pipeline::mapping_from`], when theirs is
    /// another). Returns the mapping used, if any.
    pub fn in_layout_of(mut self, model: &Pipeline) -> Result<(Dataset, Option<JointMapping>)> {
        let mapping = map_to_layout(&mut self.layout, self.sequences.iter_mut().map(|s| &mut s.sequence.frames), model)?;
        Ok((self, mapping))
    }

    /// The sequences' frames through `mapping` (from this dataset's layout to `layout`), without
    /// a model: the tree rule alone (`asom convert`).
    pub fn remapped(mut self, mapping: &JointMapping, layout: JointLayout) -> Dataset {
        map_frames(self.sequences.iter_mut().map(|s| &mut s.sequence.frames), mapping);
        self.layout = layout;
        self
    }
}

/// Re-expresses frames of `from` in the model's layout (no-op when they are the same layout).
fn map_to_layout<'a>(from: &mut JointLayout, frames: impl Iterator<Item = &'a mut Vec<Frame>>, model: &Pipeline) -> Result<Option<JointMapping>> {
    let to = model.preprocessor().layout();
    if from.id == to.id && from.joints == to.joints {
        return Ok(None);
    }
    let mapping = model.mapping_from(from)?;
    map_frames(frames, &mapping);
    *from = to.clone();
    Ok(Some(mapping))
}

/// Every frame through `mapping`, in place.
fn map_frames<'a>(frames: impl Iterator<Item = &'a mut Vec<Frame>>, mapping: &JointMapping) {
    let mut scratch = Vec::new();
    for list in frames {
        for frame in list.iter_mut() {
            mapping.apply_into(frame, &mut scratch);
            std::mem::swap(frame, &mut scratch);
        }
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

impl ContinuousDataset {
    /// The streams' frames in the model's layout ([`Pipeline::mapping_from`], when theirs is
    /// another). Returns the mapping used, if any.
    pub fn in_layout_of(mut self, model: &Pipeline) -> Result<(ContinuousDataset, Option<JointMapping>)> {
        let mapping = map_to_layout(&mut self.layout, self.streams.iter_mut().map(|s| &mut s.frames), model)?;
        Ok((self, mapping))
    }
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
