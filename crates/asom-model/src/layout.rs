//! Joint layouts: which joints a tracker reports, in which order, how they connect, which side
//! of the body "left" names, and which of them anchor the body frame. A layout is data: a
//! TOML file (the built-in ones are in `crates/asom-model/layouts/`), so a new tracker needs a
//! new file, not new code. [`JointMapping`] reads frames of one layout as another's by joint
//! name, so one model serves several sensors.
//!
//! A layout file:
//! ```toml
//! name = "my-tracker"
//! description = "what it is"          # optional
//! sides = "person"                    # "person": "left" is the person's left; "mirrored": the
//!                                     # skeleton is the person's mirror image (MSR Action3D)
//! right_hip = "right hip"             # p1 of the ego-centred frame
//! left_hip = "left hip"               # p2
//! centre = "hip center"               # p3, the origin: a joint, or a list of joints averaged
//! neck = "shoulder center"            # centre-to-neck is the body length (a joint or a list)
//! joints = [                          # in the order the tracker sends them
//!     { name = "hip center" },
//!     { name = "spine", parent = "hip center", sdk = "SpineMid" },
//!     { name = "nose", parent = "neck", stands_for = "head" },  # read as another layout's "head"
//!     ...
//! ]
//! ```
//! The wire id of a user file is derived from its joints and sides ([`canonical_id`]), so two
//! processes that read the same file agree on it without a registry.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

/// The built-in layout files, compiled in.
const BUILTIN_FILES: [(&str, &str); 8] = [
    ("kinect-v1.toml", include_str!("../layouts/kinect-v1.toml")),
    ("kinect-v2.toml", include_str!("../layouts/kinect-v2.toml")),
    ("azure-kinect.toml", include_str!("../layouts/azure-kinect.toml")),
    ("mediapipe-pose.toml", include_str!("../layouts/mediapipe-pose.toml")),
    ("florence.toml", include_str!("../layouts/florence.toml")),
    ("kinect-v1-sdk.toml", include_str!("../layouts/kinect-v1-sdk.toml")),
    ("zed-34.toml", include_str!("../layouts/zed-34.toml")),
    ("zed-38.toml", include_str!("../layouts/zed-38.toml")),
];

/// User layouts' wire ids have this bit set; built-in ids are small numbers below it.
pub const USER_ID_BIT: u32 = 0x8000_0000;

/// Which side of the person a joint named "left" is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sides {
    /// "left" is the person's own left (the Kinect SDKs, MediaPipe, Florence).
    Person,
    /// The skeleton is the person's mirror image: "left" joints are the person's right, and
    /// the positions are reflected accordingly (MSR Action3D's files).
    Mirrored,
}

impl Sides {
    pub fn name(self) -> &'static str {
        match self {
            Sides::Person => "person",
            Sides::Mirrored => "mirrored",
        }
    }
}

/// A point of the body the preprocessing needs: one joint, or the mean of several (for
/// trackers without the joint, e.g. MediaPipe's body centre).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Anchor {
    joints: Vec<usize>,
}

impl Anchor {
    pub fn joint(index: usize) -> Self {
        Anchor { joints: vec![index] }
    }

    pub fn mean_of(joints: Vec<usize>) -> Self {
        Anchor { joints }
    }

    /// The joints averaged (one for a plain joint).
    pub fn joints(&self) -> &[usize] {
        &self.joints
    }

    /// The joint, when the anchor is one.
    pub fn single(&self) -> Option<usize> {
        match self.joints.as_slice() {
            [j] => Some(*j),
            _ => None,
        }
    }

    /// Where the anchor is in `frame` (a joint the frame lacks counts as the origin; frames
    /// are checked against the layout before this).
    pub fn at(&self, frame: &[Vec3]) -> Vec3 {
        let joint = |j: usize| frame.get(j).copied().unwrap_or_default();
        match self.joints.as_slice() {
            [j] => joint(*j),
            many => many.iter().map(|&j| joint(j)).sum::<Vec3>() / many.len() as f32,
        }
    }
}

/// A tracker's skeleton: joint names in wire order and the joints the preprocessing needs.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct JointLayout {
    /// Short identifier, e.g. `kinect-v1`.
    pub name: String,
    /// The wire id frames of this layout carry (`SkeletonFrame::layout_id`).
    pub id: u32,
    /// One line for listings.
    pub description: String,
    /// What "left" names.
    pub sides: Sides,
    /// Joint names in the order the tracker reports them.
    pub joints: Vec<String>,
    /// Each joint's parent (towards the body centre); `None` for a root.
    pub parents: Vec<Option<usize>>,
    /// The tracker's own name of each joint (its SDK enum), where the file gives one.
    pub sdk_names: Vec<Option<String>>,
    /// Per joint, the name of another layout's joint it may stand for when that layout lacks
    /// one of its own name (MediaPipe's nose for a Kinect's head), for [`JointMapping`].
    pub stands_for: Vec<Option<String>>,
    /// Index of the right hip (p1 of the ego-centred transform).
    pub right_hip: usize,
    /// Index of the left hip (p2).
    pub left_hip: usize,
    /// The body centre, the origin of the ego-centred frame (p3: hip centre or spine).
    pub centre: Anchor,
    /// The neck / shoulder centre: centre-to-neck is the body length used for scaling.
    pub neck: Anchor,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LayoutFile {
    name: String,
    id: Option<u32>,
    #[serde(default)]
    description: String,
    sides: Sides,
    right_hip: String,
    left_hip: String,
    centre: OneOrMany,
    neck: OneOrMany,
    joints: Vec<JointEntry>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JointEntry {
    name: String,
    parent: Option<String>,
    sdk: Option<String>,
    stands_for: Option<String>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum OneOrMany {
    One(String),
    Many(Vec<String>),
}

impl JointLayout {
    /// Reads a user's layout file; `source` names it in errors. Its id is derived
    /// ([`canonical_id`]); a file may not claim a built-in's name for other joints.
    pub fn from_toml(text: &str, source: &str) -> Result<Self> {
        let layout = Self::parse(text, source, false)?;
        if let Some(builtin) = builtin_layouts().into_iter().find(|b| b.name == layout.name) {
            if builtin.joints != layout.joints || builtin.sides != layout.sides {
                return Err(ModelError::InvalidLayout {
                    layout: source.to_string(),
                    reason: format!("the name {:?} is a built-in layout's, with other joints or sides; choose another name", layout.name),
                });
            }
        }
        Ok(layout)
    }

    fn parse(text: &str, source: &str, builtin: bool) -> Result<Self> {
        let fail = |reason: String| ModelError::InvalidLayout { layout: source.to_string(), reason };
        let file: LayoutFile = toml::from_str(text).map_err(|e| fail(e.message().to_string()))?;
        let joints: Vec<String> = file.joints.iter().map(|j| j.name.trim().to_string()).collect();
        if let Some(j) = joints.iter().position(|n| n.is_empty()) {
            return Err(fail(format!("joint {j} has an empty name")));
        }
        // Before the names are looked up: a repeated name would otherwise surface as whatever
        // lookup it breaks first.
        if let Some(name) = first_repeated(&joints) {
            return Err(fail(format!("joint {name:?} appears twice")));
        }
        let index = |role: &str, name: &str| {
            joints.iter().position(|j| j == name).ok_or_else(|| fail(format!("{role} names {name:?}, which is not one of the joints")))
        };
        let anchor = |role: &str, names: &OneOrMany| -> Result<Anchor> {
            match names {
                OneOrMany::One(n) => Ok(Anchor::joint(index(role, n)?)),
                OneOrMany::Many(ns) if ns.is_empty() => Err(fail(format!("{role} lists no joint"))),
                OneOrMany::Many(ns) => Ok(Anchor::mean_of(ns.iter().map(|n| index(role, n)).collect::<Result<_>>()?)),
            }
        };
        let parents = file
            .joints
            .iter()
            .map(|j| j.parent.as_deref().map(|p| index(&format!("joint {:?}'s parent", j.name), p)).transpose())
            .collect::<Result<Vec<_>>>()?;
        let id = match (builtin, file.id) {
            (true, Some(id)) => id,
            (true, None) => return Err(fail("a built-in layout needs its id".into())),
            (false, Some(_)) => return Err(fail("`id` is reserved for the built-in layouts; a user layout's id is derived from its joints".into())),
            (false, None) => canonical_id(file.sides, &joints),
        };
        let layout = JointLayout {
            name: file.name.trim().to_string(),
            id,
            description: file.description,
            sides: file.sides,
            sdk_names: file.joints.iter().map(|j| j.sdk.clone()).collect(),
            stands_for: file.joints.iter().map(|j| j.stands_for.clone()).collect(),
            right_hip: index("right_hip", &file.right_hip)?,
            left_hip: index("left_hip", &file.left_hip)?,
            centre: anchor("centre", &file.centre)?,
            neck: anchor("neck", &file.neck)?,
            joints,
            parents,
        };
        layout.validate().map_err(|e| match e {
            ModelError::InvalidLayout { reason, .. } => fail(reason),
            other => other,
        })?;
        Ok(layout)
    }

    /// Kinect v1 (20 joints) in the order of MSR Action3D's files.
    pub fn kinect_v1() -> Self {
        Self::builtin("kinect-v1").expect("kinect-v1 is built in")
    }

    /// Florence 3D Actions (15 joints); the spine is the centre, as in the author's code.
    pub fn florence() -> Self {
        Self::builtin("florence").expect("florence is built in")
    }

    /// A built-in layout by name.
    pub fn builtin(name: &str) -> Option<Self> {
        builtin_layouts().into_iter().find(|l| l.name == name)
    }

    /// A built-in layout by wire id.
    pub fn builtin_by_id(id: u32) -> Option<Self> {
        builtin_layouts().into_iter().find(|l| l.id == id)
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
        match mirrored_name(name) {
            Some(partner) => self.index_of(&partner),
            None => Some(joint),
        }
    }

    /// Where the pelvis of `frame` is: the mean of the hips and the body centre (a joint the
    /// frame lacks counts as the origin; frames are checked against the layout before this).
    pub fn pelvis(&self, frame: &[Vec3]) -> Vec3 {
        let joint = |j: usize| frame.get(j).copied().unwrap_or_default();
        [joint(self.right_hip), joint(self.left_hip), self.centre.at(frame)].into_iter().sum::<Vec3>() / 3.0
    }

    /// The mirror image of a captured skeleton: reflected through the tracker's x = 0 plane,
    /// each sided joint taking its partner's place (a left-handed wave from a right-handed
    /// one; for tests and for checking a model on the other hand). `None` when the layout
    /// cannot be mirrored or the frame has the wrong joint count.
    pub fn mirror_image(&self, frame: &[Vec3]) -> Option<Vec<Vec3>> {
        if frame.len() != self.joints.len() || self.check_mirror().is_err() {
            return None;
        }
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

    /// Checks that the layout can be mirrored: every sided joint has its partner, the two
    /// hips are each other's and the centre is its own mirror image (so the body frame of a
    /// mirrored posture is the original's).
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
        let mut centre: Vec<usize> = self.centre.joints().to_vec();
        let mut image: Vec<usize> = centre.iter().filter_map(|&j| self.mirror_partner(j)).collect();
        centre.sort_unstable();
        image.sort_unstable();
        if centre != image {
            return Err(fail("cannot mirror: the centre is not its own mirror image".into()));
        }
        Ok(())
    }

    /// Checks the joints, the anchors and the parent tree.
    pub fn validate(&self) -> Result<()> {
        let fail = |reason: String| ModelError::InvalidLayout { layout: self.name.clone(), reason };
        let n = self.joints.len();
        if self.name.is_empty() {
            return Err(fail("the layout has no name".into()));
        }
        if n < 4 {
            return Err(fail(format!("{n} joints; at least 4 are needed")));
        }
        if self.parents.len() != n || self.sdk_names.len() != n || self.stands_for.len() != n {
            return Err(fail(format!("{n} joints but {} parents, {} SDK names and {} stands_for", self.parents.len(), self.sdk_names.len(), self.stands_for.len())));
        }
        if let Some(j) = (0..n).find(|&j| self.stands_for[j].as_ref().is_some_and(|other| self.joints.contains(other))) {
            return Err(fail(format!("joint {:?} stands for {:?}, which is a joint of this layout", self.joints[j], self.stands_for[j].as_deref().unwrap_or(""))));
        }
        if let Some(name) = first_repeated(&self.joints) {
            return Err(fail(format!("joint {name:?} appears twice")));
        }
        let anchors = [("right_hip", vec![self.right_hip]), ("left_hip", vec![self.left_hip]), ("centre", self.centre.joints().to_vec()), ("neck", self.neck.joints().to_vec())];
        for (what, joints) in &anchors {
            if let Some(&index) = joints.iter().find(|&&j| j >= n) {
                return Err(fail(format!("{what} = {index} but there are {n} joints")));
            }
        }
        for (i, (a, ja)) in anchors.iter().enumerate() {
            for (b, jb) in &anchors[i + 1..] {
                if ja == jb {
                    return Err(fail(format!("{a} and {b} are the same point ({})", self.joints[ja[0]])));
                }
            }
        }
        if let Some(&p) = self.parents.iter().flatten().find(|&&p| p >= n) {
            return Err(fail(format!("a parent index {p} but there are {n} joints")));
        }
        for start in 0..n {
            let mut at = start;
            for _ in 0..=n {
                match self.parents[at] {
                    Some(p) if p == start => {
                        return Err(fail(format!("the parents of {:?} lead back to it (a cycle)", self.joints[start])));
                    }
                    Some(p) => at = p,
                    None => break,
                }
            }
        }
        Ok(())
    }

    /// The canonical text the wire id of a user layout is computed from (see
    /// docs/wire-format.md): the sides, then every joint name, each on its own line.
    pub fn canonical_text(&self) -> String {
        canonical_text(self.sides, &self.joints)
    }
}

/// A name that occurs more than once (the first in sorted order), if any.
fn first_repeated(names: &[String]) -> Option<&String> {
    let mut sorted: Vec<&String> = names.iter().collect();
    sorted.sort();
    sorted.windows(2).find(|w| w[0] == w[1]).map(|w| w[0])
}

/// Reflection through the x = 0 plane.
fn reflect(p: Vec3) -> Vec3 {
    Vec3::new(-p.x, p.y, p.z)
}

/// `left X` <-> `right X`; `None` for a joint named neither way.
fn mirrored_name(name: &str) -> Option<String> {
    if let Some(rest) = name.strip_prefix("left ") {
        Some(format!("right {rest}"))
    } else {
        name.strip_prefix("right ").map(|rest| format!("left {rest}"))
    }
}

fn canonical_text(sides: Sides, joints: &[String]) -> String {
    let mut text = format!("asom-layout\nsides {}\n", sides.name());
    for joint in joints {
        text.push_str(joint);
        text.push('\n');
    }
    text
}

/// The wire id of a layout with these joints and sides: a built-in's id when they are a
/// built-in's, otherwise the CRC-32 (IEEE, zlib's) of [`JointLayout::canonical_text`] with
/// [`USER_ID_BIT`] set. The id names what the slots of a frame mean, so roles, parents and
/// the file's name do not enter it.
pub fn canonical_id(sides: Sides, joints: &[String]) -> u32 {
    builtin_layouts()
        .into_iter()
        .find(|b| b.sides == sides && b.joints == joints)
        .map(|b| b.id)
        .unwrap_or_else(|| crc32fast::hash(canonical_text(sides, joints).as_bytes()) | USER_ID_BIT)
}

/// Every built-in layout, in id order.
pub fn builtin_layouts() -> Vec<JointLayout> {
    let mut layouts: Vec<JointLayout> =
        BUILTIN_FILES.iter().map(|(file, text)| JointLayout::parse(text, file, true).expect("the built-in layout files are valid")).collect();
    layouts.sort_by_key(|l| l.id);
    layouts
}

/// The built-in layout files' names and texts, for `asom layouts --file`.
pub fn builtin_files() -> impl Iterator<Item = (&'static str, &'static str)> {
    BUILTIN_FILES.iter().copied()
}

/// A joint's side, for mirroring.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Left,
    Right,
    Midline,
}

/// Where a joint of the target layout comes from in a frame of the source layout.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum JointSource {
    /// The source's joint of the same name.
    Joint(usize),
    /// The target joint is not in the source: this weighted mean of source joints (weights
    /// sum to 1) stands in for it (see [`JointMapping::between`] for the rule).
    StandIn(Vec<StandInPart>),
}

/// One source joint of a stand-in: read as the target joint `as_joint`, with this weight.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StandInPart {
    pub source: usize,
    pub as_joint: usize,
    pub weight: f32,
}

/// Reads frames of one layout as frames of another, by joint name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointMapping {
    pub from: String,
    pub to: String,
    /// Per target joint, where it comes from.
    pub sources: Vec<JointSource>,
    /// The two layouts' sides differ: the frame is mirrored (each sided joint read from its
    /// partner's name, positions reflected through x = 0), so the body stays the same body.
    pub mirror: bool,
    /// Per stood-in joint, the mean offset (in the [`HipFrame`]) of the joint from its
    /// stand-in in a model's training frames, added to the stand-in ([`JointMapping::placed_as`]).
    pub corrections: Vec<Option<Vec3>>,
    /// The target layout's hips and neck, which span the hip frame.
    hip_frame: HipFrameJoints,
}

/// The joints of a layout that span its [`HipFrame`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct HipFrameJoints {
    right_hip: usize,
    left_hip: usize,
    neck: Anchor,
}

/// A body frame that needs only the hips and the neck, so it exists for any layout a mapping
/// reads: origin the hips' midpoint, y along the hips to the left, z the way up to the neck
/// (square to y), unit length the hips-to-neck distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HipFrame {
    origin: Vec3,
    axes: glam::Mat3,
    scale: f32,
}

impl HipFrame {
    /// The frame of a posture of `layout` (`None` for a degenerate one).
    pub fn of(frame: &[Vec3], layout: &JointLayout) -> Option<HipFrame> {
        Self::spanned_by(frame, layout.right_hip, layout.left_hip, &layout.neck)
    }

    fn spanned_by(frame: &[Vec3], right_hip: usize, left_hip: usize, neck: &Anchor) -> Option<HipFrame> {
        let (right, left) = (*frame.get(right_hip)?, *frame.get(left_hip)?);
        let origin = (right + left) / 2.0;
        let y = (left - right).try_normalize()?;
        let up = neck.at(frame) - origin;
        let z = (up - y * up.dot(y)).try_normalize()?;
        let scale = up.length();
        (scale > 1e-6).then(|| HipFrame { origin, axes: glam::Mat3::from_cols(y.cross(z), y, z), scale })
    }

    /// A camera-space point in this frame.
    pub fn to_frame(&self, p: Vec3) -> Vec3 {
        self.axes.transpose() * (p - self.origin) / self.scale
    }

    /// A point of this frame in camera space.
    pub fn to_camera(&self, q: Vec3) -> Vec3 {
        self.origin + self.axes * (q * self.scale)
    }
}

/// Resolves target joints to source joints for [`JointMapping::between`].
struct StandInRule<'a> {
    from: &'a JointLayout,
    to: &'a JointLayout,
    mirror: bool,
}

impl StandInRule<'_> {
    /// The source joint with the target joint's name (its partner's when the sides differ),
    /// else one that stands for it (`stands_for` in either layout's file).
    fn direct(&self, target: usize) -> Option<usize> {
        let seen = |name: &str| if self.mirror { mirrored_name(name).unwrap_or_else(|| name.to_string()) } else { name.to_string() };
        let wanted = seen(&self.to.joints[target]);
        self.from.index_of(&wanted)
            .or_else(|| self.from.stands_for.iter().position(|s| s.as_deref() == Some(wanted.as_str())))
            .or_else(|| self.to.stands_for[target].as_deref().and_then(|other| self.from.index_of(&seen(other))))
    }

    /// The joint from below, as weights of target joints the source has: itself if the source
    /// has it, else the mean of what its children give this way (children that give nothing
    /// left out).
    fn below(&self, target: usize) -> Option<Vec<(usize, f32)>> {
        if self.direct(target).is_some() {
            return Some(vec![(target, 1.0)]);
        }
        let parts: Vec<Vec<(usize, f32)>> =
            (0..self.to.joint_count()).filter(|&c| self.to.parents[c] == Some(target)).filter_map(|c| self.below(c)).collect();
        if parts.is_empty() {
            return None;
        }
        let share = 1.0 / parts.len() as f32;
        let mut mean: Vec<(usize, f32)> = Vec::new();
        for (joint, weight) in parts.into_iter().flatten() {
            match mean.iter_mut().find(|(j, _)| *j == joint) {
                Some((_, w)) => *w += weight * share,
                None => mean.push((joint, weight * share)),
            }
        }
        Some(mean)
    }

    /// From below, else the nearest ancestor from below, else the midpoint of the hips.
    fn stand_in(&self, target: usize) -> Vec<StandInPart> {
        let weights = self.below(target).or_else(|| {
            let mut ancestor = self.to.parents[target];
            while let Some(a) = ancestor {
                if let Some(found) = self.below(a) {
                    return Some(found);
                }
                ancestor = self.to.parents[a];
            }
            None
        });
        let weights = weights.unwrap_or_else(|| vec![(self.to.right_hip, 0.5), (self.to.left_hip, 0.5)]);
        weights
            .into_iter()
            .filter_map(|(as_joint, weight)| self.direct(as_joint).map(|source| StandInPart { source, as_joint, weight }))
            .collect()
    }
}

impl JointMapping {
    /// The mapping from `from`'s frames to `to`'s. Each joint of `to` is read from the joint of
    /// `from` with its name (its partner's name when the sides differ). A joint `from` lacks is
    /// stood in for from below: the mean of its children in `to`'s tree, each child itself if
    /// `from` has it or else stood in for from below in turn (a missing hip centre is the mean
    /// of the hips and the spine); with nothing below, its nearest ancestor stood in for that
    /// way (a missing hand is the wrist); with nothing there either, the midpoint of the hips.
    /// Both hips must be in `from`.
    pub fn between(from: &JointLayout, to: &JointLayout) -> Result<Self> {
        let fail = |reason: String| ModelError::InvalidLayout { layout: format!("{} -> {}", from.name, to.name), reason };
        let rule = StandInRule { from, to, mirror: from.sides != to.sides };
        for hip in [to.right_hip, to.left_hip] {
            if rule.direct(hip).is_none() {
                return Err(fail(format!("the hip {:?} is not in {}: the body frame needs both hips", to.joints[hip], from.name)));
            }
        }
        let sources = (0..to.joint_count())
            .map(|target| match rule.direct(target) {
                Some(s) => JointSource::Joint(s),
                None => JointSource::StandIn(rule.stand_in(target)),
            })
            .collect();
        let hip_frame = HipFrameJoints { right_hip: to.right_hip, left_hip: to.left_hip, neck: to.neck.clone() };
        Ok(JointMapping { from: from.name.clone(), to: to.name.clone(), sources, mirror: rule.mirror, corrections: vec![None; to.joint_count()], hip_frame })
    }

    /// The mapping with each stood-in joint corrected by how far, on average, the joint lay
    /// from its stand-in in the training frames `canonical` summarises (each target joint's
    /// mean position in the [`HipFrame`], a fitted model's): a stood-in hand still moves with
    /// the wrist it is read from, but sits where the model's people held their hands beyond
    /// it, and a stood-in hip centre lies where theirs was, below or above the hip line, so
    /// the ego-centred frame keeps its orientation. The joints that span the hip frame keep
    /// the tree rule alone.
    pub fn placed_as(mut self, canonical: &[Vec3]) -> Self {
        if canonical.len() != self.sources.len() {
            return self;
        }
        for (j, source) in self.sources.iter().enumerate() {
            let spans = j == self.hip_frame.right_hip || j == self.hip_frame.left_hip || self.hip_frame.neck.joints().contains(&j);
            if let (JointSource::StandIn(parts), false) = (source, spans) {
                let stand_in: Vec3 = parts.iter().map(|p| canonical[p.as_joint] * p.weight).sum();
                self.corrections[j] = Some(canonical[j] - stand_in);
            }
        }
        self
    }

    /// The target joints that are stood in for, by name, for logs (corrected or not).
    pub fn stand_ins<'a>(&'a self, to: &'a JointLayout) -> impl Iterator<Item = &'a str> + 'a {
        self.sources.iter().zip(&to.joints).filter(|(s, _)| matches!(s, JointSource::StandIn(_))).map(|(_, n)| n.as_str())
    }

    /// A frame of the source layout as a frame of the target (`out` is overwritten).
    pub fn apply_into(&self, frame: &[Vec3], out: &mut Vec<Vec3>) {
        let at = |j: usize| {
            let p = frame.get(j).copied().unwrap_or_default();
            if self.mirror { reflect(p) } else { p }
        };
        out.clear();
        out.extend(self.sources.iter().map(|s| match s {
            JointSource::Joint(j) => at(*j),
            JointSource::StandIn(parts) => parts.iter().map(|p| at(p.source) * p.weight).sum::<Vec3>(),
        }));
        if self.corrections.iter().any(Option::is_some) {
            let h = &self.hip_frame;
            if let Some(frame) = HipFrame::spanned_by(out, h.right_hip, h.left_hip, &h.neck) {
                for (slot, correction) in out.iter_mut().zip(&self.corrections) {
                    if let Some(q) = correction {
                        *slot += frame.to_camera(*q) - frame.origin;
                    }
                }
            }
        }
    }

    pub fn apply(&self, frame: &[Vec3]) -> Vec<Vec3> {
        let mut out = Vec::new();
        self.apply_into(frame, &mut out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_layouts_are_valid_with_their_ids() {
        let layouts = builtin_layouts();
        let ids: Vec<(u32, &str, usize)> = layouts.iter().map(|l| (l.id, l.name.as_str(), l.joint_count())).collect();
        assert_eq!(ids, [(1, "kinect-v1", 20), (2, "kinect-v2", 25), (3, "azure-kinect", 32), (4, "mediapipe-pose", 33), (5, "florence", 15), (6, "kinect-v1-sdk", 20), (7, "zed-34", 34), (8, "zed-38", 38)]);
        for layout in &layouts {
            layout.validate().unwrap();
            assert_eq!(layout.joints[layout.right_hip], "right hip");
            assert_eq!(layout.joints[layout.left_hip], "left hip");
            assert_eq!(canonical_id(layout.sides, &layout.joints), layout.id, "{}", layout.name);
            layout.check_mirror().unwrap();
        }
        assert_eq!(JointLayout::kinect_v1().sides, Sides::Mirrored);
        assert_eq!(JointLayout::builtin_by_id(5), Some(JointLayout::florence()));
    }

    #[test]
    fn builtin_layouts_mirror_left_onto_right() {
        for layout in builtin_layouts() {
            for j in 0..layout.joint_count() {
                let partner = layout.mirror_partner(j).unwrap();
                assert_eq!(layout.mirror_partner(partner), Some(j), "{}", layout.joints[j]);
                let (a, b) = (layout.side(j), layout.side(partner));
                assert!(matches!((a, b), (Side::Left, Side::Right) | (Side::Right, Side::Left) | (Side::Midline, Side::Midline)));
            }
        }
        let k = JointLayout::kinect_v1();
        assert_eq!(k.mirror_partner(k.index_of("right hand").unwrap()), k.index_of("left hand"));
    }

    #[test]
    fn a_user_file_gets_a_derived_id_and_a_copy_of_a_builtin_gets_the_builtins() {
        let builtin = include_str!("../layouts/kinect-v1-sdk.toml");
        let copy = builtin.replace("id = 6\n", "").replace("name = \"kinect-v1-sdk\"", "name = \"my-kinect\"");
        assert_eq!(JointLayout::from_toml(&copy, "my.toml").unwrap().id, 6);
        let renamed = copy.replace("\"head\"", "\"skull\"");
        let user = JointLayout::from_toml(&renamed, "my.toml").unwrap();
        assert!(user.id & USER_ID_BIT != 0);
        assert_eq!(user.id, crc32fast::hash(user.canonical_text().as_bytes()) | USER_ID_BIT);
        assert!(user.canonical_text().starts_with("asom-layout\nsides person\nhip center\nspine\n"));
    }

    #[test]
    fn bad_layout_files_are_refused_with_the_file_and_the_reason() {
        let good = include_str!("../layouts/florence.toml").replace("id = 5\n", "").replace("name = \"florence\"", "name = \"mine\"");
        JointLayout::from_toml(&good, "mine.toml").unwrap();
        let cases = [
            (good.replace("{ name = \"left knee\"", "{ name = \"left hip\""), "\"left hip\" appears twice"),
            (good.replace("neck = \"shoulder center\"\n", ""), "missing field `neck`"),
            (good.replace("centre = \"spine\"", "centre = \"pelvis\""), "centre names \"pelvis\""),
            (good.replace("{ name = \"spine\", sdk", "{ name = \"spine\", parent = \"left hip\", sdk"), "a cycle"),
            (good.replace("neck = \"shoulder center\"", "neck = \"spine\""), "centre and neck are the same point"),
            (good.replace("sides = \"person\"", "sides = \"camera\""), "unknown variant"),
            (good.replace("name = \"mine\"", "name = \"mine\"\nid = 7"), "`id` is reserved"),
            (good.replace("name = \"mine\"", "name = \"kinect-v1\""), "a built-in layout's"),
            (good.replace("parent = \"left knee\"", "parent = \"left kneee\""), "parent names \"left kneee\""),
            (good.replace("{ name = \"head\", parent", "{ name = \"head\", stands_for = \"spine\", parent"), "stands for \"spine\", which is a joint of this layout"),
        ];
        for (text, expected) in cases {
            let err = JointLayout::from_toml(&text, "mine.toml").unwrap_err().to_string();
            assert!(err.contains("mine.toml") && err.contains(expected), "{expected}: {err}");
        }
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
        l.neck = Anchor::joint(40);
        assert!(l.validate().unwrap_err().to_string().contains("neck = 40"));
        let mut l = JointLayout::kinect_v1();
        l.left_hip = l.right_hip;
        assert!(l.validate().is_err());
    }

    fn numbered_frame(layout: &JointLayout) -> Vec<Vec3> {
        (0..layout.joint_count()).map(|j| Vec3::new(j as f32 + 1.0, 2.0 * j as f32, 3.0)).collect()
    }

    #[test]
    fn a_mapping_between_orders_of_the_same_sensor_moves_every_joint_by_name() {
        let (msr, sdk) = (JointLayout::kinect_v1(), JointLayout::builtin("kinect-v1-sdk").unwrap());
        let mut same_sides = sdk.clone();
        same_sides.sides = Sides::Mirrored;
        let m = JointMapping::between(&same_sides, &msr).unwrap();
        assert!(!m.mirror && m.stand_ins(&msr).next().is_none());
        let frame = numbered_frame(&same_sides);
        let mapped = m.apply(&frame);
        for (j, name) in msr.joints.iter().enumerate() {
            assert_eq!(mapped[j], frame[same_sides.index_of(name).unwrap()], "{name}");
        }
    }

    #[test]
    fn zed_frames_read_as_kinect_and_azure_frames_joint_for_joint() {
        // Every Kinect v1 and Azure joint has a ZED joint of its name or one standing for it,
        // so a recognizer of those models reads ZED frames without stand-ins; BODY_34 is
        // Azure's order with the heels appended.
        let (msr, azure) = (JointLayout::kinect_v1(), JointLayout::builtin("azure-kinect").unwrap());
        let (zed34, zed38) = (JointLayout::builtin("zed-34").unwrap(), JointLayout::builtin("zed-38").unwrap());
        assert_eq!(zed34.joints[..32], azure.joints[..]);
        assert_eq!(zed34.joints[32..], ["left heel", "right heel"]);
        for zed in [&zed34, &zed38] {
            let m = JointMapping::between(zed, &msr).unwrap();
            assert!(m.mirror && m.stand_ins(&msr).next().is_none(), "{}", zed.name);
            let frame = numbered_frame(zed);
            let mapped = m.apply(&frame);
            // The person's right wrist is MSR's "left wrist", reflected (MSR's sides are mirrored).
            let right_wrist = frame[zed.index_of("right wrist").unwrap()];
            assert_eq!(mapped[msr.index_of("left wrist").unwrap()], Vec3::new(-right_wrist.x, right_wrist.y, right_wrist.z));
        }
        let m = JointMapping::between(&zed38, &msr).unwrap();
        let source = |name: &str| m.sources[msr.index_of(name).unwrap()].clone();
        assert_eq!(source("head"), JointSource::Joint(zed38.index_of("nose").unwrap()));
        assert_eq!(source("shoulder center"), JointSource::Joint(zed38.index_of("neck").unwrap()));
        assert_eq!(source("left hand"), JointSource::Joint(zed38.index_of("right index knuckle").unwrap()));
        assert_eq!(source("right foot"), JointSource::Joint(zed38.index_of("left big toe").unwrap()));
        // BODY_38 has no head joint: Azure's head is read from the nose too (which stands for it).
        let to_azure = JointMapping::between(&zed38, &azure).unwrap();
        assert!(to_azure.stand_ins(&azure).next().is_none());
        assert_eq!(to_azure.sources[azure.index_of("head").unwrap()], JointSource::Joint(zed38.index_of("nose").unwrap()));
    }

    #[test]
    fn a_mapping_across_sides_is_the_mirror_image_not_a_relabelling() {
        let (msr, sdk) = (JointLayout::kinect_v1(), JointLayout::builtin("kinect-v1-sdk").unwrap());
        let m = JointMapping::between(&sdk, &msr).unwrap();
        assert!(m.mirror);
        let frame = numbered_frame(&sdk);
        let mapped = m.apply(&frame);
        // The person's right hand (SDK "right hand") is MSR's "left hand", reflected.
        let right_hand = frame[sdk.index_of("right hand").unwrap()];
        assert_eq!(mapped[msr.index_of("left hand").unwrap()], Vec3::new(-right_hand.x, right_hand.y, right_hand.z));
        // Mapping there and back is the identity.
        let back = JointMapping::between(&msr, &sdk).unwrap().apply(&mapped);
        assert_eq!(back, frame);
    }

    #[test]
    fn missing_joints_stand_in_by_the_stated_rule() {
        let (msr, florence) = (JointLayout::kinect_v1(), JointLayout::florence());
        let m = JointMapping::between(&florence, &msr).unwrap();
        let stood: Vec<&str> = m.stand_ins(&msr).collect();
        assert_eq!(stood, ["hip center", "right hand", "left hand", "right foot", "left foot"]);
        let frame = numbered_frame(&florence);
        let mapped = m.apply(&frame);
        let at = |name: &str| florence.index_of(name).map(|j| { let p = frame[j]; Vec3::new(-p.x, p.y, p.z) }).unwrap();
        // No descendant: the nearest ancestor (the wrist for the hand; sides differ, so the
        // person's right wrist stands in for MSR's "left hand").
        assert_eq!(mapped[msr.index_of("left hand").unwrap()], at("right wrist"));
        // Descendants: the hip centre is the mean of the spine and the two hips.
        let hip_center = mapped[msr.index_of("hip center").unwrap()];
        assert!((hip_center - (at("spine") + at("left hip") + at("right hip")) / 3.0).length() < 1e-4, "{hip_center}");
        // Several generations: MediaPipe has neither spine nor shoulder centre, so Kinect v1's
        // hip centre is the mean of the hips and of the shoulder centre's stand-in (the mean
        // of the shoulders and the nose, which stands for the head): off the hip line.
        let mediapipe = JointLayout::builtin("mediapipe-pose").unwrap();
        let from_mp = JointMapping::between(&mediapipe, &msr).unwrap();
        let JointSource::StandIn(parts) = &from_mp.sources[msr.index_of("hip center").unwrap()] else { panic!("stood in") };
        let mut named: Vec<(&str, f32)> = parts.iter().map(|p| (mediapipe.joints[p.source].as_str(), p.weight)).collect();
        named.sort_by(|a, b| a.0.cmp(b.0));
        let ninth = 1.0 / 3.0 * (1.0 / 3.0);
        assert_eq!(named, [("left hip", 1.0 / 3.0), ("left shoulder", ninth), ("nose", ninth), ("right hip", 1.0 / 3.0), ("right shoulder", ninth)]);
        // A joint that stands for another's: MediaPipe's nose is Kinect v1's head, both ways.
        assert_eq!(from_mp.sources[msr.index_of("head").unwrap()], JointSource::Joint(mediapipe.index_of("nose").unwrap()));
        let to_mp = JointMapping::between(&msr, &mediapipe).unwrap();
        assert_eq!(to_mp.sources[mediapipe.index_of("nose").unwrap()], JointSource::Joint(msr.index_of("head").unwrap()));
        let mut headless = florence.clone();
        headless.joints[florence.right_hip] = "right haunch".into();
        assert!(JointMapping::between(&headless, &msr).unwrap_err().to_string().contains("\"left hip\" is not in florence: the body frame needs both hips"));
    }
}
