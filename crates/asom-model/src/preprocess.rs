//! Layer 1: preprocessing (section 2.1 of the paper, details in NOTES.md).
//!
//! Per frame: the ego-centred transform (origin at the body centre p3, axes from the hips),
//! scaling to a standard body length, attention (keep the joints that move most, ranked
//! label-free on the training set), and optional velocity and acceleration. Optionally
//! (`bones = "canonical"`, not in the paper) every bone is first rescaled to its mean training
//! length, so that the performer's proportions do not reach the map.

use glam::{Mat3, Vec3};
use serde::{Deserialize, Serialize};

use crate::config::{Attention, BodyUp, Bones, DegenerateFrame, Dynamics, Mirror, PreprocessConfig, Scaling};
use crate::error::{ModelError, Result};
use crate::layout::{HipFrame, JointLayout, Side};
use crate::sequence::Sequence;

/// Below this length (in input units) an axis or the body length counts as undefined.
const DEGENERATE_LENGTH: f32 = 1e-6;

/// Why a single frame cannot be used.
#[derive(Clone, Debug, PartialEq)]
pub enum FrameRejection {
    WrongJointCount { expected: usize, found: usize },
    NonFinite { joint: usize },
    /// The body axes are undefined and there is no earlier good frame to borrow them from.
    Degenerate,
}

impl std::fmt::Display for FrameRejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FrameRejection::WrongJointCount { expected, found } => {
                write!(f, "{found} joints, the layout has {expected}")
            }
            FrameRejection::NonFinite { joint } => write!(f, "joint {joint} has a NaN or infinite coordinate"),
            FrameRejection::Degenerate => write!(f, "body axes undefined (hips coincide or centre on the hip line)"),
        }
    }
}

/// The ego-centred coordinate frame of one posture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyFrame {
    /// p3, the body centre.
    pub origin: Vec3,
    /// R = [x y z] as columns; a joint j maps to R^T (j - p3).
    pub axes: Mat3,
    /// Multiplier applied after the rotation (scale_units / body length).
    pub scale: f32,
}

impl BodyFrame {
    /// The frame of NOTES.md: p1 = right hip, p2 = left hip, p3 = centre, p4 = the projection
    /// of p3 on the line p1-p2; y = unit(p2 - p4), z = unit(p3 - p4), x = y cross z.
    pub fn of(frame: &[Vec3], layout: &JointLayout, config: &PreprocessConfig) -> Option<BodyFrame> {
        let (p1, p2, p3) = (frame[layout.right_hip], frame[layout.left_hip], layout.centre.at(frame));
        let hip_line = p2 - p1;
        if hip_line.length() < DEGENERATE_LENGTH {
            return None;
        }
        let along = hip_line / hip_line.length();
        let p4 = p1 + along * (p3 - p1).dot(along);
        let to_left = p2 - p4;
        let up = match config.up {
            BodyUp::Centre => p3 - p4,
            BodyUp::Neck => {
                let neck = layout.neck.at(frame) - p4;
                neck - along * neck.dot(along)
            }
        };
        if to_left.length() < DEGENERATE_LENGTH || up.length() < DEGENERATE_LENGTH {
            return None;
        }
        let y = to_left.normalize();
        let z = up.normalize();
        let x = y.cross(z);
        let scale = match config.scaling {
            Scaling::BodyLength => {
                let body_length = (layout.neck.at(frame) - p3).length();
                if body_length < DEGENERATE_LENGTH {
                    return None;
                }
                config.scale_units / body_length
            }
            Scaling::None => config.scale_units,
        };
        Some(BodyFrame { origin: p3, axes: Mat3::from_cols(x, y, z), scale })
    }

    pub fn apply(&self, joint: Vec3) -> Vec3 {
        self.axes.transpose() * (joint - self.origin) * self.scale
    }
}

/// Checks a frame's shape and values against the layout.
pub fn check_frame(frame: &[Vec3], layout: &JointLayout) -> std::result::Result<(), FrameRejection> {
    if frame.len() != layout.joint_count() {
        return Err(FrameRejection::WrongJointCount { expected: layout.joint_count(), found: frame.len() });
    }
    if let Some(joint) = frame.iter().position(|p| !p.is_finite()) {
        return Err(FrameRejection::NonFinite { joint });
    }
    Ok(())
}

/// Fitted preprocessing: the configuration plus the joints chosen by attention.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Preprocessor {
    config: PreprocessConfig,
    layout: JointLayout,
    /// Joint indices fed to the map, in layout order.
    selected_joints: Vec<usize>,
    /// Each joint's mean position in the training frames' [`HipFrame`]: where a joint that
    /// another sensor lacks is placed when the model reads that sensor's frames.
    canonical: Vec<Vec3>,
    /// With `bones = "canonical"`: the training frames' mean bone lengths, applied to every
    /// frame before the body frame is taken.
    bone_lengths: Option<BoneLengths>,
}

/// Each bone's mean length over training frames, and the order to rebuild a skeleton in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoneLengths {
    /// Joints with their parents before them (roots first).
    order: Vec<usize>,
    /// Joint j's distance from its parent, in input units (0 for a root).
    lengths: Vec<f32>,
}

impl BoneLengths {
    /// Mean bone lengths over every well-formed training frame, summed in frame order.
    fn fit(layout: &JointLayout, training: &[&Sequence]) -> Result<Self> {
        let order = root_first_order(layout);
        let mut sums = vec![0.0f64; layout.joint_count()];
        let mut frames = 0u64;
        for frame in training.iter().flat_map(|s| &s.frames) {
            if check_frame(frame, layout).is_err() {
                continue;
            }
            for (j, parent) in layout.parents.iter().enumerate() {
                if let Some(p) = *parent {
                    sums[j] += (frame[j] - frame[p]).length() as f64;
                }
            }
            frames += 1;
        }
        if frames == 0 {
            return Err(ModelError::InvalidTrainingData("no well-formed training frame to measure bone lengths on".into()));
        }
        Ok(BoneLengths { order, lengths: sums.iter().map(|s| (s / frames as f64) as f32).collect() })
    }

    /// Whether decoded lengths can be applied to `layout`'s frames: one finite, non-negative
    /// length per joint and the layout's own root-first order (a model file is outside input).
    fn check(&self, layout: &JointLayout) -> std::result::Result<(), String> {
        if self.lengths.len() != layout.joint_count() || !self.lengths.iter().all(|l| l.is_finite() && *l >= 0.0) {
            return Err(format!("{} bone lengths, not {} finite ones, for the layout's joints", self.lengths.len(), layout.joint_count()));
        }
        if self.order != root_first_order(layout) {
            return Err("the bone order is not the layout's parent tree".into());
        }
        Ok(())
    }

    /// The frame with every bone at its mean length and along its own direction: each joint
    /// is placed from its (already placed) parent; roots stay where they are. A bone of no
    /// length keeps none (its direction is unknown).
    pub fn apply(&self, layout: &JointLayout, frame: &[Vec3]) -> Vec<Vec3> {
        let mut out = frame.to_vec();
        for &j in &self.order {
            if let Some(p) = layout.parents[j] {
                out[j] = out[p] + (frame[j] - frame[p]).normalize_or_zero() * self.lengths[j];
            }
        }
        out
    }
}

/// The layout's joints ordered so that every parent comes before its children (the parent
/// tree is validated acyclic by [`JointLayout::validate`]).
fn root_first_order(layout: &JointLayout) -> Vec<usize> {
    let depth = |mut j: usize| {
        let mut d = 0;
        while let Some(p) = layout.parents[j] {
            j = p;
            d += 1;
        }
        d
    };
    let mut order: Vec<usize> = (0..layout.joint_count()).collect();
    order.sort_by_key(|&j| (depth(j), j));
    order
}

impl Preprocessor {
    /// Chooses the attention joints from the training sequences (never from their labels).
    pub fn fit(config: &PreprocessConfig, layout: &JointLayout, training: &[&Sequence]) -> Result<Self> {
        layout.validate()?;
        let candidates: Vec<usize> = (0..layout.joint_count()).filter(|&j| layout.centre.single() != Some(j)).collect();
        let selected_joints = match config.attention {
            Attention::All => candidates,
            Attention::TopK => {
                if config.attention_joints > candidates.len() {
                    return Err(ModelError::InvalidConfig {
                        field: "preprocess.attention_joints".into(),
                        reason: format!("{} requested, layout {} has {} movable joints",
                            config.attention_joints, layout.name, candidates.len()),
                    });
                }
                let speeds = mean_joint_speeds(config, layout, training)?;
                let mut ranked = candidates;
                // Fastest first; ties keep layout order so the choice is deterministic.
                ranked.sort_by(|&a, &b| speeds[b].total_cmp(&speeds[a]).then(a.cmp(&b)));
                ranked.truncate(config.attention_joints);
                ranked.sort_unstable();
                ranked
            }
        };
        let canonical = canonical_skeleton(layout, training);
        let bone_lengths = match config.bones {
            Bones::AsCaptured => None,
            Bones::Canonical => Some(BoneLengths::fit(layout, training)?),
        };
        let pre = Preprocessor { config: config.clone(), layout: layout.clone(), selected_joints, canonical, bone_lengths };
        pre.frame_mirror()?;
        Ok(pre)
    }

    /// The mirror of encoded frames when the config mirrors (`None` when it does not); an
    /// error when the layout cannot be mirrored or the selected joints lack a partner.
    pub(crate) fn frame_mirror(&self) -> Result<Option<FrameMirror>> {
        if self.config.mirror == Mirror::Off {
            return Ok(None);
        }
        self.layout.check_mirror()?;
        let mut source_slot = Vec::with_capacity(self.selected_joints.len());
        for &joint in &self.selected_joints {
            let partner = self.layout.mirror_partner(joint).expect("check_mirror passed");
            let slot = self.selected_joints.iter().position(|&j| j == partner).ok_or_else(|| ModelError::InvalidConfig {
                field: "preprocess.mirror".into(),
                reason: format!(
                    "joint {:?} is selected but its mirror {:?} is not (use attention = \"all\" or more attention joints)",
                    self.layout.joints[joint], self.layout.joints[partner]
                ),
            })?;
            source_slot.push(slot);
        }
        let sided = |side: Side| self.selected_joints.iter().enumerate().filter(|&(_, &j)| self.layout.side(j) == side).map(|(s, _)| s).collect();
        Ok(Some(FrameMirror { source_slot, right_slots: sided(Side::Right), left_slots: sided(Side::Left) }))
    }

    /// Mirrors a sequence's encoded frames in place when the config is
    /// [`Mirror::Canonical`] and the first `observed` of them moved the left side further
    /// than the right; returns whether it did. Other modes leave recognition alone.
    pub fn orient(&self, frames: &mut [Vec<f32>], observed: usize) -> Result<bool> {
        if self.config.mirror != Mirror::Canonical {
            return Ok(false);
        }
        let mirror = self.frame_mirror()?.expect("mirroring is on");
        if !Handedness::of(&mirror, &frames[..observed.min(frames.len())]).prefers_mirror() {
            return Ok(false);
        }
        for frame in frames.iter_mut() {
            *frame = mirror.apply(frame);
        }
        Ok(true)
    }

    pub fn config(&self) -> &PreprocessConfig {
        &self.config
    }

    /// Checks a decoded preprocessor's bone lengths against its config and layout (the
    /// layout itself validated first).
    pub(crate) fn check_bones(&self) -> std::result::Result<(), String> {
        match (&self.bone_lengths, self.config.bones) {
            (None, Bones::AsCaptured) => Ok(()),
            (Some(bones), Bones::Canonical) => bones.check(&self.layout),
            _ => Err("the stored bone lengths do not match preprocess.bones".into()),
        }
    }

    pub fn layout(&self) -> &JointLayout {
        &self.layout
    }

    pub fn selected_joints(&self) -> &[usize] {
        &self.selected_joints
    }

    /// Each joint's mean position in the training frames' hip frame.
    pub fn canonical_skeleton(&self) -> &[Vec3] {
        &self.canonical
    }

    /// Length of the vector one frame becomes (the A-SOM's native input dimension).
    pub fn dim(&self) -> usize {
        let per_order = 3 * self.selected_joints.len();
        match self.config.dynamics {
            Dynamics::None => per_order,
            Dynamics::Velocity => 2 * per_order,
            Dynamics::VelocityAcceleration => 3 * per_order,
        }
    }

    /// A streaming encoder, with the state a sequence carries from frame to frame.
    pub(crate) fn encoder(&self) -> FrameEncoder<'_> {
        FrameEncoder { pre: self, last_body: None, recent: Vec::new(), previous: None, previous_velocity: None }
    }

    /// Encodes a whole sequence. Frames that cannot be used (degenerate axes before any good
    /// frame, or with `DegenerateFrame::Skip`) are dropped; malformed frames are an error.
    pub fn encode(&self, sequence: &Sequence) -> Result<Vec<Vec<f32>>> {
        let mut encoder = self.encoder();
        let mut out = Vec::with_capacity(sequence.frames.len());
        for (index, frame) in sequence.frames.iter().enumerate() {
            match encoder.push(frame) {
                Ok(v) => out.push(v),
                Err(FrameRejection::Degenerate) => {}
                Err(other) => {
                    return Err(ModelError::InvalidFrame {
                        sequence: sequence.id.clone(),
                        frame: index,
                        reason: other.to_string(),
                    })
                }
            }
        }
        if out.is_empty() {
            return Err(ModelError::InvalidSequence {
                sequence: sequence.id.clone(),
                reason: format!("none of its {} frames has usable body axes", sequence.frames.len()),
            });
        }
        Ok(out)
    }
}

/// The mirror image of encoded frames through the body's sagittal plane. The mirrored
/// posture has the same body frame (its hips swap places), so in ego-centred coordinates
/// mirroring is exact and cheap: each joint takes its partner's coordinates with y (the axis
/// towards the left hip) negated. Smoothing, velocity and acceleration are linear, so every
/// block of the encoded frame mirrors the same way.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct FrameMirror {
    /// For each selected joint's slot, the slot of its partner.
    source_slot: Vec<usize>,
    right_slots: Vec<usize>,
    left_slots: Vec<usize>,
}

impl FrameMirror {
    pub fn apply(&self, frame: &[f32]) -> Vec<f32> {
        let joints = self.source_slot.len();
        let mut out = vec![0.0; frame.len()];
        for (block, chunk) in out.chunks_mut(3 * joints).enumerate() {
            let base = block * 3 * joints;
            for (slot, &source) in self.source_slot.iter().enumerate() {
                let from = &frame[base + 3 * source..base + 3 * source + 3];
                chunk[3 * slot] = from[0];
                chunk[3 * slot + 1] = -from[1];
                chunk[3 * slot + 2] = from[2];
            }
        }
        out
    }
}

/// How much further the right side's joints have travelled than the left's over the frames
/// pushed so far (positions only): [`Mirror::Canonical`]'s decision, made the same way
/// offline and in a stream.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Handedness {
    previous: Option<Vec<f32>>,
    right_minus_left: f64,
}

impl Handedness {
    /// The handedness of these encoded frames.
    pub(crate) fn of(mirror: &FrameMirror, frames: &[Vec<f32>]) -> Self {
        let mut handedness = Handedness::default();
        for frame in frames {
            handedness.push(mirror, frame);
        }
        handedness
    }

    pub fn push(&mut self, mirror: &FrameMirror, frame: &[f32]) {
        let positions = &frame[..3 * mirror.source_slot.len()];
        if let Some(before) = &self.previous {
            let travel = |slot: usize| -> f64 {
                let (now, then) = (&positions[3 * slot..3 * slot + 3], &before[3 * slot..3 * slot + 3]);
                let d: f32 = now.iter().zip(then).map(|(a, b)| (a - b) * (a - b)).sum();
                d.sqrt() as f64
            };
            self.right_minus_left += mirror.right_slots.iter().map(|&s| travel(s)).sum::<f64>();
            self.right_minus_left -= mirror.left_slots.iter().map(|&s| travel(s)).sum::<f64>();
        }
        match &mut self.previous {
            Some(p) => p.copy_from_slice(positions),
            None => self.previous = Some(positions.to_vec()),
        }
    }

    /// True when the left side has moved further: the sequence is read mirrored.
    pub fn prefers_mirror(&self) -> bool {
        self.right_minus_left < 0.0
    }
}

/// Per-sequence preprocessing state.
pub(crate) struct FrameEncoder<'a> {
    pre: &'a Preprocessor,
    last_body: Option<BodyFrame>,
    /// The last `smoothing_frames` raw position vectors, oldest first.
    recent: Vec<Vec<f32>>,
    previous: Option<Vec<f32>>,
    previous_velocity: Option<Vec<f32>>,
}

impl FrameEncoder<'_> {
    /// Encodes the next frame of the sequence.
    pub fn push(&mut self, frame: &[Vec3]) -> std::result::Result<Vec<f32>, FrameRejection> {
        let pre = self.pre;
        check_frame(frame, &pre.layout)?;
        let reboned;
        let frame = match &pre.bone_lengths {
            Some(bones) => {
                reboned = bones.apply(&pre.layout, frame);
                &reboned[..]
            }
            None => frame,
        };
        let body = match BodyFrame::of(frame, &pre.layout, &pre.config) {
            Some(body) => body,
            None => match (pre.config.degenerate, self.last_body) {
                (DegenerateFrame::KeepLast, Some(last)) => last,
                _ => return Err(FrameRejection::Degenerate),
            },
        };
        self.last_body = Some(body);
        let mut raw = Vec::with_capacity(3 * pre.selected_joints.len());
        for &j in &pre.selected_joints {
            raw.extend_from_slice(&body.apply(frame[j]).to_array());
        }
        let position = if pre.config.smoothing_frames > 1 {
            if self.recent.len() == pre.config.smoothing_frames {
                self.recent.remove(0);
            }
            self.recent.push(raw);
            let n = self.recent.len() as f32;
            (0..self.recent[0].len()).map(|k| self.recent.iter().map(|r| r[k]).sum::<f32>() / n).collect()
        } else {
            raw
        };
        let difference = |now: &[f32], before: &Option<Vec<f32>>| -> Vec<f32> {
            match before {
                Some(b) => now.iter().zip(b).map(|(n, b)| n - b).collect(),
                None => vec![0.0; now.len()],
            }
        };
        let mut out = position.clone();
        if pre.config.dynamics != Dynamics::None {
            let gain = pre.config.dynamics_gain;
            let velocity = difference(&position, &self.previous);
            out.extend(velocity.iter().map(|v| v * gain));
            if pre.config.dynamics == Dynamics::VelocityAcceleration {
                out.extend(difference(&velocity, &self.previous_velocity).iter().map(|a| a * gain));
            }
            self.previous_velocity = Some(velocity);
        }
        self.previous = Some(position);
        Ok(out)
    }
}

/// Mean speed of every joint in the ego-centred, scaled frame, pooled over all training frames.
/// Each joint's mean position in the [`HipFrame`] over the training frames (the origin for a
/// layout whose frames are all degenerate). Summed in frame order: deterministic.
fn canonical_skeleton(layout: &JointLayout, training: &[&Sequence]) -> Vec<Vec3> {
    let mut sums = vec![glam::DVec3::ZERO; layout.joint_count()];
    let mut frames = 0u64;
    for frame in training.iter().flat_map(|s| &s.frames) {
        if frame.len() != layout.joint_count() {
            continue;
        }
        if let Some(hips) = HipFrame::of(frame, layout) {
            for (sum, &p) in sums.iter_mut().zip(frame) {
                *sum += hips.to_frame(p).as_dvec3();
            }
            frames += 1;
        }
    }
    sums.into_iter().map(|s| if frames == 0 { Vec3::ZERO } else { (s / frames as f64).as_vec3() }).collect()
}

fn mean_joint_speeds(config: &PreprocessConfig, layout: &JointLayout, training: &[&Sequence]) -> Result<Vec<f32>> {
    let joints = layout.joint_count();
    let mut total = vec![0.0f64; joints];
    let mut steps = 0u64;
    for sequence in training {
        let mut previous: Option<Vec<Vec3>> = None;
        for (index, frame) in sequence.frames.iter().enumerate() {
            check_frame(frame, layout).map_err(|reason| ModelError::InvalidFrame {
                sequence: sequence.id.clone(),
                frame: index,
                reason: reason.to_string(),
            })?;
            let Some(body) = BodyFrame::of(frame, layout, config) else { continue };
            let now: Vec<Vec3> = frame.iter().map(|&p| body.apply(p)).collect();
            if let Some(before) = &previous {
                for j in 0..joints {
                    total[j] += (now[j] - before[j]).length() as f64;
                }
                steps += 1;
            }
            previous = Some(now);
        }
    }
    if steps == 0 {
        return Err(ModelError::InvalidTrainingData(
            "no two consecutive usable frames to rank joints by speed".into(),
        ));
    }
    Ok(total.iter().map(|t| (t / steps as f64) as f32).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    fn posture() -> Vec<Vec3> {
        // A Kinect v1 body standing upright, facing -z, in metres.
        let l = JointLayout::kinect_v1();
        let mut f = vec![Vec3::ZERO; l.joint_count()];
        f[l.centre.single().unwrap()] = Vec3::new(0.0, 1.0, 2.5);
        f[l.right_hip] = Vec3::new(-0.1, 0.95, 2.5);
        f[l.left_hip] = Vec3::new(0.1, 0.95, 2.5);
        f[l.neck.single().unwrap()] = Vec3::new(0.0, 1.5, 2.5);
        for (j, p) in f.iter_mut().enumerate() {
            if *p == Vec3::ZERO {
                *p = Vec3::new(0.05 * j as f32 - 0.5, 0.6 + 0.05 * j as f32, 2.4 + 0.01 * j as f32);
            }
        }
        f
    }

    #[test]
    fn body_frame_is_orthonormal_and_centred() {
        let l = JointLayout::kinect_v1();
        let config = PreprocessConfig::default();
        let f = posture();
        let body = BodyFrame::of(&f, &l, &config).unwrap();
        let m = body.axes;
        assert!((m.transpose() * m - Mat3::IDENTITY).abs_diff_eq(Mat3::ZERO, 1e-5));
        assert!(body.apply(f[l.centre.single().unwrap()]).length() < 1e-4);
        // The neck is straight up: (0, 0, body length) = (0, 0, scale_units).
        let neck = body.apply(f[l.neck.single().unwrap()]);
        assert!((neck - Vec3::new(0.0, 0.0, 1000.0)).length() < 1e-2, "{neck}");
        // The left hip lies on +y.
        let left = body.apply(f[l.left_hip]);
        assert!(left.y > 0.0 && left.x.abs() < 1e-3);
    }

    #[test]
    fn the_neck_up_frame_does_not_turn_when_the_centre_crosses_the_hip_line() {
        let l = JointLayout::kinect_v1();
        let neck_up = PreprocessConfig { up: BodyUp::Neck, ..Default::default() };
        let f = posture();
        let mut low = f.clone();
        low[l.centre.single().unwrap()] = Vec3::new(0.0, 0.92, 2.5); // below the hips
        let (paper, paper_low) = (BodyFrame::of(&f, &l, &PreprocessConfig::default()).unwrap(), BodyFrame::of(&low, &l, &PreprocessConfig::default()).unwrap());
        assert!(paper.axes.z_axis.dot(paper_low.axes.z_axis) < 0.0, "the paper's frame turns round");
        let (neck, neck_low) = (BodyFrame::of(&f, &l, &neck_up).unwrap(), BodyFrame::of(&low, &l, &neck_up).unwrap());
        assert!((neck.axes.z_axis - neck_low.axes.z_axis).length() < 1e-6 && neck.axes.z_axis.y > 0.99);
    }

    #[test]
    fn degenerate_frames_borrow_the_last_good_axes_or_are_skipped() {
        let l = JointLayout::kinect_v1();
        let seq = Sequence { id: "s".into(), frames: vec![posture(), vec![Vec3::ZERO; 20], posture()] };
        let pre = Preprocessor::fit(&PreprocessConfig::default(), &l, &[&seq]).unwrap();
        assert_eq!(pre.encode(&seq).unwrap().len(), 3);
        let skip = PreprocessConfig { degenerate: DegenerateFrame::Skip, ..Default::default() };
        let pre = Preprocessor::fit(&skip, &l, &[&seq]).unwrap();
        assert_eq!(pre.encode(&seq).unwrap().len(), 2);
        let all_zero = Sequence { id: "zero".into(), frames: vec![vec![Vec3::ZERO; 20]; 4] };
        let e = pre.encode(&all_zero).unwrap_err().to_string();
        assert!(e.contains("zero") && e.contains("usable"), "{e}");
    }

    #[test]
    fn malformed_frames_name_sequence_and_frame() {
        let l = JointLayout::kinect_v1();
        let good = Sequence { id: "good".into(), frames: vec![posture(), posture()] };
        let pre = Preprocessor::fit(&PreprocessConfig::default(), &l, &[&good]).unwrap();
        let mut nan = posture();
        nan[3].x = f32::NAN;
        let bad = Sequence { id: "a01_s01".into(), frames: vec![posture(), nan] };
        let e = pre.encode(&bad).unwrap_err().to_string();
        assert!(e.contains("a01_s01") && e.contains("frame 1") && e.contains("joint 3"), "{e}");
        let short = Sequence { id: "short".into(), frames: vec![posture()[..15].to_vec()] };
        assert!(pre.encode(&short).unwrap_err().to_string().contains("15 joints"));
    }

    #[test]
    fn attention_picks_the_joints_that_move() {
        let l = JointLayout::kinect_v1();
        let hand = l.index_of("left hand").unwrap();
        let wrist = l.index_of("left wrist").unwrap();
        let frames: Vec<Vec<Vec3>> = (0..10)
            .map(|t| {
                let mut f = posture();
                f[hand].y += 0.1 * (t as f32).sin();
                f[wrist].x += 0.05 * (t as f32).cos();
                f
            })
            .collect();
        let seq = Sequence { id: "wave".into(), frames };
        let config = PreprocessConfig { attention_joints: 2, ..Default::default() };
        let pre = Preprocessor::fit(&config, &l, &[&seq]).unwrap();
        assert_eq!(pre.selected_joints(), &[wrist, hand]);
        assert_eq!(pre.dim(), 6);
    }

    #[test]
    fn dynamics_append_differences() {
        let l = JointLayout::kinect_v1();
        let mut moved = posture();
        moved[0].y += 0.5;
        let seq = Sequence { id: "s".into(), frames: vec![posture(), moved.clone(), moved] };
        let config = PreprocessConfig {
            attention: Attention::All,
            dynamics: Dynamics::VelocityAcceleration,
            ..Default::default()
        };
        let pre = Preprocessor::fit(&config, &l, &[&seq]).unwrap();
        let v = pre.encode(&seq).unwrap();
        let d = 3 * 19;
        assert_eq!(v[0].len(), 3 * d);
        assert!(v[0][d..].iter().all(|&x| x == 0.0));
        for k in 0..d {
            assert!((v[1][d + k] - (v[1][k] - v[0][k])).abs() < 1e-3);
            assert!((v[2][2 * d + k] - (v[2][d + k] - v[1][d + k])).abs() < 1e-3);
        }
        // The gain scales the appended differences, not the positions.
        let gained = PreprocessConfig { dynamics_gain: 2.0, ..config };
        let g = Preprocessor::fit(&gained, &l, &[&seq]).unwrap().encode(&seq).unwrap();
        for k in 0..d {
            assert_eq!(g[1][k], v[1][k]);
            assert!((g[1][d + k] - 2.0 * v[1][d + k]).abs() < 1e-3);
        }
    }

    #[test]
    fn smoothing_averages_the_last_frames() {
        let l = JointLayout::kinect_v1();
        let mut moved = posture();
        moved[0].y += 0.3;
        let seq = Sequence { id: "s".into(), frames: vec![posture(), moved.clone(), moved] };
        let plain = PreprocessConfig { attention: Attention::All, ..Default::default() };
        let smooth = PreprocessConfig { smoothing_frames: 2, ..plain.clone() };
        let raw = Preprocessor::fit(&plain, &l, &[&seq]).unwrap().encode(&seq).unwrap();
        let avg = Preprocessor::fit(&smooth, &l, &[&seq]).unwrap().encode(&seq).unwrap();
        for k in 0..raw[0].len() {
            assert_eq!(avg[0][k], raw[0][k]);
            assert!((avg[1][k] - 0.5 * (raw[0][k] + raw[1][k])).abs() < 1e-3);
            assert!((avg[2][k] - 0.5 * (raw[1][k] + raw[2][k])).abs() < 1e-3);
        }
    }

    /// Three frames of `posture()` with one hand swinging out sideways.
    fn swinging(hand: &str) -> Sequence {
        let l = JointLayout::kinect_v1();
        let h = l.index_of(hand).unwrap();
        let frames = (0..3)
            .map(|t| {
                let mut f = posture();
                f[h] += Vec3::new(0.1 * t as f32, 0.05 * t as f32, 0.0);
                f
            })
            .collect();
        Sequence { id: hand.into(), frames }
    }

    #[test]
    fn mirroring_encoded_frames_is_encoding_the_mirror_image() {
        let l = JointLayout::kinect_v1();
        let config = PreprocessConfig {
            attention: Attention::All,
            dynamics: Dynamics::Velocity,
            smoothing_frames: 2,
            mirror: Mirror::Canonical,
            ..Default::default()
        };
        let seq = swinging("right hand");
        let pre = Preprocessor::fit(&config, &l, &[&seq]).unwrap();
        let mirror = pre.frame_mirror().unwrap().unwrap();
        let image = Sequence { id: "m".into(), frames: seq.frames.iter().map(|f| l.mirror_image(f).unwrap()).collect() };
        let (a, b) = (pre.encode(&seq).unwrap(), pre.encode(&image).unwrap());
        for (x, y) in a.iter().zip(&b) {
            for (u, v) in mirror.apply(x).iter().zip(y) {
                assert!((u - v).abs() < 0.5, "{u} vs {v}");
            }
            // Mirroring twice is the identity.
            assert_eq!(&mirror.apply(&mirror.apply(x)), x);
        }
    }

    #[test]
    fn canonical_orientation_makes_the_more_active_side_the_right_one() {
        let l = JointLayout::kinect_v1();
        let config = PreprocessConfig { attention: Attention::All, mirror: Mirror::Canonical, ..Default::default() };
        let (right, left) = (swinging("right hand"), swinging("left hand"));
        let pre = Preprocessor::fit(&config, &l, &[&right, &left]).unwrap();
        let mut r = pre.encode(&right).unwrap();
        let mut m = pre.encode(&left).unwrap();
        assert!(!pre.orient(&mut r, 3).unwrap(), "a right-hand swing stays as it is");
        let before = m.clone();
        assert!(!pre.orient(&mut m, 1).unwrap(), "one frame has not moved: kept");
        assert_eq!(m, before);
        assert!(pre.orient(&mut m, 3).unwrap(), "a left-hand swing is mirrored");
        // Now the swinging hand is in the right hand's slot, moving as the right one did.
        let slot = |name: &str| 3 * pre.selected_joints().iter().position(|&j| j == l.index_of(name).unwrap()).unwrap();
        let (rh, lh) = (slot("right hand"), slot("left hand"));
        assert!((m[2][rh + 1] - m[0][rh + 1]).abs() > 10.0 && (m[2][lh + 1] - m[0][lh + 1]).abs() < 1e-3);
        // Off and augment never mirror at recognition time.
        let off = Preprocessor::fit(&PreprocessConfig { mirror: Mirror::Augment, ..config }, &l, &[&left]).unwrap();
        let mut frames = off.encode(&left).unwrap();
        assert!(!off.orient(&mut frames, 3).unwrap());
    }

    #[test]
    fn mirroring_needs_both_sides_of_every_selected_joint() {
        let l = JointLayout::kinect_v1();
        // Top-1 attention picks the swinging right hand alone.
        let config = PreprocessConfig { attention: Attention::TopK, attention_joints: 1, mirror: Mirror::Augment, ..Default::default() };
        let err = Preprocessor::fit(&config, &l, &[&swinging("right hand")]).unwrap_err().to_string();
        assert!(err.contains("preprocess.mirror") && err.contains("\"right hand\" is selected but its mirror \"left hand\" is not"), "{err}");
        let mut florence_like = JointLayout::florence();
        florence_like.joints[0] = "left head".into();
        let seq = Sequence { id: "s".into(), frames: vec![vec![Vec3::ONE; 15]] };
        let canonical = PreprocessConfig { attention: Attention::All, mirror: Mirror::Canonical, ..Default::default() };
        let err = Preprocessor::fit(&canonical, &florence_like, &[&seq]).unwrap_err();
        assert!(err.to_string().contains("no partner"), "{err}");
    }

    #[test]
    fn a_rotated_body_gives_the_same_vectors() {
        let l = JointLayout::kinect_v1();
        let config = PreprocessConfig { attention: Attention::All, ..Default::default() };
        let f = posture();
        let q = Quat::from_rotation_y(0.7);
        let g: Vec<Vec3> = f.iter().map(|&p| q * p + Vec3::new(1.0, 0.2, -0.3)).collect();
        let pre = Preprocessor::fit(&config, &l, &[&Sequence { id: "f".into(), frames: vec![f.clone(), f.clone()] }]).unwrap();
        let a = pre.encode(&Sequence { id: "a".into(), frames: vec![f] }).unwrap();
        let b = pre.encode(&Sequence { id: "b".into(), frames: vec![g] }).unwrap();
        for (x, y) in a[0].iter().zip(&b[0]) {
            assert!((x - y).abs() < 0.5, "{x} vs {y}");
        }
    }

    /// The same joint angles on a body with other limb and trunk lengths.
    fn proportioned(layout: &JointLayout, frame: &[Vec3], factor: impl Fn(usize) -> f32) -> Vec<Vec3> {
        let mut out = frame.to_vec();
        for &j in &root_first_order(layout) {
            if let Some(p) = layout.parents[j] {
                out[j] = out[p] + (frame[j] - frame[p]) * factor(j);
            }
        }
        out
    }

    #[test]
    fn canonical_bones_take_the_performers_proportions_out() {
        let l = JointLayout::kinect_v1();
        let f = posture();
        // Arms a fifth longer, legs shorter, the trunk as it was: a body frame scaled by the
        // trunk alone cannot make up for that.
        let g = proportioned(&l, &f, |j| match l.joints[j].as_str() {
            n if n.contains("elbow") || n.contains("wrist") || n.contains("hand") => 1.2,
            n if n.contains("knee") || n.contains("ankle") || n.contains("foot") => 0.85,
            _ => 1.0,
        });
        let training = Sequence { id: "t".into(), frames: vec![f.clone()] };
        let encode = |bones: Bones| {
            let config = PreprocessConfig { attention: Attention::All, bones, ..Default::default() };
            let pre = Preprocessor::fit(&config, &l, &[&training]).unwrap();
            let a = pre.encode(&Sequence { id: "a".into(), frames: vec![f.clone()] }).unwrap().remove(0);
            let b = pre.encode(&Sequence { id: "b".into(), frames: vec![g.clone()] }).unwrap().remove(0);
            a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max)
        };
        assert!(encode(Bones::AsCaptured) > 20.0, "the proportions show without it");
        assert!(encode(Bones::Canonical) < 1e-2, "and are gone with it: {}", encode(Bones::Canonical));
    }

    #[test]
    fn canonical_bones_keep_directions_and_give_each_bone_its_mean_length() {
        let l = JointLayout::kinect_v1();
        let f = posture();
        let long = proportioned(&l, &f, |_| 1.5);
        let bones = BoneLengths::fit(&l, &[&Sequence { id: "t".into(), frames: vec![f.clone(), long.clone()] }]).unwrap();
        let rebuilt = bones.apply(&l, &long);
        for (j, parent) in l.parents.iter().enumerate() {
            let Some(p) = *parent else {
                assert_eq!(rebuilt[j], long[j], "a root stays where it was");
                continue;
            };
            let (before, after) = (long[j] - long[p], rebuilt[j] - rebuilt[p]);
            let mean = 1.25 * (f[j] - f[p]).length();
            assert!((after.length() - mean).abs() < 1e-4, "joint {j}: {} against {mean}", after.length());
            assert!(before.normalize().dot(after.normalize()) > 0.9999, "joint {j} turned");
        }
        let none = BoneLengths::fit(&l, &[&Sequence { id: "t".into(), frames: vec![vec![Vec3::NAN; l.joint_count()]] }]);
        assert!(none.is_err(), "no well-formed frame, no lengths");
        assert_eq!(bones.check(&l), Ok(()));
        let short = BoneLengths { lengths: bones.lengths[1..].to_vec(), ..bones.clone() };
        let nan = BoneLengths { lengths: vec![f32::NAN; l.joint_count()], ..bones.clone() };
        let unordered = BoneLengths { order: bones.order.iter().rev().copied().collect(), ..bones.clone() };
        for bad in [short, nan, unordered] {
            assert!(bad.check(&l).is_err(), "a decoded model's bones must fit its layout");
        }
    }
}
