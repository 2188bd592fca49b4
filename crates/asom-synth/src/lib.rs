//! # asom-synth
//!
//! A seeded synthetic action generator: a Kinect v1 (20-joint) skeleton performing parametric
//! actions, varied per simulated subject (body size, limb proportions, tempo, amplitude,
//! tracking noise, dropped frames, orientation and position towards the camera).
//!
//! It is the embedded default data of the demo and of tests that must run on any machine, and
//! the load generator of the streaming service; [`continuous`] strings performances into the
//! endless streams of a person a tracker follows. Its own crate, so that the model crate's
//! tests need only this generator and not the dataset loaders. Positions are in metres in a
//! Kinect-like camera space: y up, the subject 2-3 m in front of the sensor, facing it.

use std::f32::consts::{FRAC_PI_2, PI, TAU};

use asom_model::rng::Rng;
use asom_model::sequence::{Dataset, Frame, LabelledSequence, Sequence};
use asom_model::JointLayout;
use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

pub mod continuous;

/// The parametric actions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Action {
    HighWave,
    TwoHandWave,
    Clap,
    Punch,
    ForwardKick,
    SideKick,
    Bend,
    Jog,
    ArmCircle,
    Squat,
}

impl Action {
    pub const ALL: [Action; 10] = [
        Action::HighWave,
        Action::TwoHandWave,
        Action::Clap,
        Action::Punch,
        Action::ForwardKick,
        Action::SideKick,
        Action::Bend,
        Action::Jog,
        Action::ArmCircle,
        Action::Squat,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Action::HighWave => "high wave",
            Action::TwoHandWave => "two hand wave",
            Action::Clap => "clap",
            Action::Punch => "punch",
            Action::ForwardKick => "forward kick",
            Action::SideKick => "side kick",
            Action::Bend => "bend",
            Action::Jog => "jog",
            Action::ArmCircle => "arm circle",
            Action::Squat => "squat",
        }
    }

    /// How many movement cycles one performance holds.
    fn cycles(self) -> f32 {
        match self {
            Action::HighWave | Action::TwoHandWave | Action::Clap => 3.0,
            Action::Punch | Action::Jog => 2.0,
            Action::ArmCircle => 1.5,
            Action::ForwardKick | Action::SideKick | Action::Bend | Action::Squat => 1.0,
        }
    }
}

/// One simulated performer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Subject {
    pub id: u32,
    /// Body size relative to an average adult.
    pub size: f32,
    pub arm_ratio: f32,
    pub leg_ratio: f32,
    /// > 1 performs faster (fewer frames).
    pub tempo: f32,
    /// Multiplies every movement angle.
    pub amplitude: f32,
    /// Standard deviation of the tracking noise on each coordinate, metres.
    pub noise: f32,
    /// Probability that the tracker drops a frame.
    pub drop_rate: f32,
    /// Rotation about the vertical axis, radians (0 faces the sensor).
    pub yaw: f32,
    /// Position of the hip centre in camera space (height set by the body).
    pub position: Vec3,
}

impl Subject {
    /// The subject with this id under this seed: the same pair always gives the same body.
    pub fn new(seed: u64, id: u32) -> Subject {
        let mut rng = Rng::derive(seed, 0x5_0000 + id as u64);
        let mut u = |lo: f64, hi: f64| rng.uniform(lo, hi) as f32;
        Subject {
            id,
            size: u(0.85, 1.15),
            arm_ratio: u(0.93, 1.07),
            leg_ratio: u(0.93, 1.07),
            tempo: u(0.8, 1.25),
            amplitude: u(0.8, 1.2),
            noise: u(0.003, 0.012),
            drop_rate: u(0.0, 0.05),
            yaw: u(-0.5, 0.5),
            position: Vec3::new(u(-0.6, 0.6), 0.0, u(2.2, 3.2)),
        }
    }
}

/// What to generate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SynthConfig {
    pub seed: u64,
    pub actions: Vec<Action>,
    /// Subject ids 1..=subjects.
    pub subjects: u32,
    pub repetitions: u32,
    /// Frames of a performance at tempo 1 (30 fps: 40 frames = 1.3 s).
    pub base_frames: usize,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig { seed: 7, actions: Action::ALL[..8].to_vec(), subjects: 8, repetitions: 3, base_frames: 40 }
    }
}

/// The dataset of every (subject, action, repetition); labels index `config.actions`.
pub fn dataset(config: &SynthConfig) -> Dataset {
    let mut sequences = Vec::new();
    for id in 1..=config.subjects {
        let subject = Subject::new(config.seed, id);
        for (label, &action) in config.actions.iter().enumerate() {
            for rep in 1..=config.repetitions {
                sequences.push(LabelledSequence {
                    sequence: performance(config, &subject, action, rep),
                    label,
                    subject: id,
                });
            }
        }
    }
    Dataset {
        name: "synthetic".into(),
        layout: JointLayout::kinect_v1(),
        class_names: config.actions.iter().map(|a| a.name().to_string()).collect(),
        sequences,
    }
}

/// One performance: frames at 30 fps, with tracking noise and dropped frames.
pub fn performance(config: &SynthConfig, subject: &Subject, action: Action, repetition: u32) -> Sequence {
    let stream = ((subject.id as u64) << 32) | ((action as u64) << 16) | repetition as u64;
    let mut rng = Rng::derive(config.seed, stream);
    let frames = ((config.base_frames as f64 / subject.tempo as f64) * rng.uniform(0.85, 1.15)).round().max(12.0) as usize;
    let amplitude = subject.amplitude * rng.uniform(0.92, 1.08) as f32;
    let mut out = Vec::with_capacity(frames);
    for t in 0..frames {
        if t > 0 && t + 1 < frames && (rng.next_f64() as f32) < subject.drop_rate {
            continue;
        }
        let progress = t as f32 / (frames - 1) as f32;
        let mut frame = pose(subject, action, progress, amplitude);
        for p in frame.iter_mut() {
            *p += Vec3::new(rng.normal() as f32, rng.normal() as f32, rng.normal() as f32) * subject.noise;
        }
        out.push(frame);
    }
    Sequence { id: format!("synthetic/s{:02}/{}/e{:02}", subject.id, action.name().replace(' ', "-"), repetition), frames: out }
}

fn smoothstep(edge0: f32, edge1: f32, x: f32) -> f32 {
    let t = ((x - edge0) / (edge1 - edge0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// A limb direction from an elevation (0 = hanging down, pi/2 = horizontal, pi = straight up)
/// and an azimuth (0 = forward, pi/2 = out to the side). `side` is +1 for left, -1 for right.
fn limb(elevation: f32, azimuth: f32, side: f32) -> Vec3 {
    Vec3::new(side * elevation.sin() * azimuth.sin(), -elevation.cos(), elevation.sin() * azimuth.cos())
}

/// Elevation and azimuth of upper and lower segment of one limb.
#[derive(Clone, Copy)]
struct LimbAngles {
    upper: (f32, f32),
    lower: (f32, f32),
}

const HANGING: LimbAngles = LimbAngles { upper: (0.05, 0.3), lower: (0.1, 0.3) };
const STANDING: LimbAngles = LimbAngles { upper: (0.0, 0.0), lower: (0.0, 0.0) };

/// The skeleton of `subject` performing `action` at `progress` in [0, 1], in camera space.
pub fn pose(subject: &Subject, action: Action, progress: f32, amplitude: f32) -> Frame {
    pose_at(subject, action, progress, amplitude, 0.0, 0.0)
}

/// [`pose`] with the arms swung forward and back by `arm_swing` radians (left and right
/// opposite) and the legs by `leg_swing`: the gait of a walk, the sway of someone standing.
pub(crate) fn pose_at(subject: &Subject, action: Action, progress: f32, amplitude: f32, arm_swing: f32, leg_swing: f32) -> Frame {
    let s = progress.clamp(0.0, 1.0);
    // Rise over the first fifth, hold, settle over the last fifth: early frames are ambiguous,
    // which is what makes predicting the intended action from a prefix a real task.
    let envelope = smoothstep(0.0, 0.2, s) * (1.0 - smoothstep(0.8, 1.0, s));
    let phase = TAU * action.cycles() * s;
    let wave = phase.sin() * envelope * amplitude;
    let pump = (1.0 - phase.cos()) * 0.5 * amplitude;
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;

    let (mut left_arm, mut right_arm) = (HANGING, HANGING);
    let (mut left_leg, mut right_leg) = (STANDING, STANDING);
    let (mut bend, mut drop) = (0.0f32, 0.0f32);
    let e = envelope;
    match action {
        Action::HighWave => {
            right_arm = LimbAngles { upper: (lerp(0.05, 2.5, e), 1.2), lower: (lerp(0.1, 2.9, e) + 0.5 * wave, 1.2) };
        }
        Action::TwoHandWave => {
            let arm = LimbAngles { upper: (lerp(0.05, 2.5, e), 1.2), lower: (lerp(0.1, 2.9, e) + 0.5 * wave, 1.2) };
            left_arm = arm;
            right_arm = LimbAngles { lower: (lerp(0.1, 2.9, e) - 0.5 * wave, 1.2), ..arm };
        }
        Action::Clap => {
            let open = (0.5 + 0.5 * phase.cos()) * amplitude;
            let arm = LimbAngles {
                upper: (lerp(0.05, 1.2, e), lerp(0.3, 0.2 + 0.5 * open, e)),
                lower: (lerp(0.1, 1.5, e), lerp(0.3, -0.5 + 0.9 * open, e)),
            };
            left_arm = arm;
            right_arm = arm;
        }
        Action::Punch => {
            right_arm = LimbAngles {
                upper: (lerp(0.05, 0.4 + 1.1 * pump, e), 0.15),
                lower: (lerp(0.1, 2.2 - 0.65 * pump, e), 0.1),
            };
            left_arm = LimbAngles { upper: (lerp(0.05, 0.4, e), 0.2), lower: (lerp(0.1, 2.2, e), 0.1) };
        }
        Action::ForwardKick => {
            let kick = (PI * s).sin().powi(2) * amplitude;
            right_leg = LimbAngles { upper: (1.3 * kick, 0.0), lower: (1.3 * kick - 0.9 * (TAU * s).sin().abs() * kick, 0.0) };
        }
        Action::SideKick => {
            let kick = (PI * s).sin().powi(2) * amplitude;
            right_leg = LimbAngles { upper: (0.9 * kick, FRAC_PI_2), lower: (0.9 * kick, FRAC_PI_2) };
        }
        Action::Bend => {
            bend = 1.3 * (PI * s).sin().powi(2) * amplitude;
        }
        Action::Jog => {
            let (r, l) = (phase.sin().max(0.0) * e * amplitude, (-phase.sin()).max(0.0) * e * amplitude);
            right_leg = LimbAngles { upper: (0.9 * r, 0.0), lower: (0.9 * r - 1.6 * r, 0.0) };
            left_leg = LimbAngles { upper: (0.9 * l, 0.0), lower: (0.9 * l - 1.6 * l, 0.0) };
            let swing = phase.sin() * e * amplitude;
            right_arm = LimbAngles { upper: (lerp(0.05, 0.3, e) - 0.5 * swing, 0.1), lower: (lerp(0.1, 1.6, e) - 0.5 * swing, 0.1) };
            left_arm = LimbAngles { upper: (lerp(0.05, 0.3, e) + 0.5 * swing, 0.1), lower: (lerp(0.1, 1.6, e) + 0.5 * swing, 0.1) };
            drop = -0.03 * phase.sin().abs() * e;
        }
        Action::ArmCircle => {
            let (c, d) = (phase.cos() * e * amplitude, phase.sin() * e * amplitude);
            let arm = (lerp(0.05, 1.5, e) + 0.45 * d, lerp(0.3, 0.45 * c, e));
            right_arm = LimbAngles { upper: arm, lower: arm };
        }
        Action::Squat => {
            let depth = (PI * s).sin().powi(2) * amplitude;
            drop = 0.35 * depth;
            let leg = LimbAngles { upper: (1.4 * depth, 0.1), lower: (-0.3 * depth, 0.1) };
            left_leg = leg;
            right_leg = leg;
            let arm = LimbAngles { upper: (lerp(0.05, 1.5, depth), 0.1), lower: (lerp(0.1, 1.5, depth), 0.1) };
            left_arm = arm;
            right_arm = arm;
        }
    }
    if arm_swing != 0.0 {
        left_arm.upper.0 += arm_swing;
        right_arm.upper.0 -= arm_swing;
    }
    if leg_swing != 0.0 {
        left_leg.upper.0 += leg_swing;
        right_leg.upper.0 -= leg_swing;
        left_leg.lower.0 += leg_swing - 0.3 * leg_swing.abs();
        right_leg.lower.0 -= leg_swing + 0.3 * leg_swing.abs();
    }
    skeleton(subject, bend, drop, left_arm, right_arm, left_leg, right_leg)
}

/// Forward kinematics of the Kinect v1 skeleton, body frame then camera space.
fn skeleton(
    subject: &Subject,
    bend: f32,
    drop: f32,
    left_arm: LimbAngles,
    right_arm: LimbAngles,
    left_leg: LimbAngles,
    right_leg: LimbAngles,
) -> Frame {
    let k = subject.size;
    let (arm, leg) = (k * subject.arm_ratio, k * subject.leg_ratio);
    // Body frame: x to the subject's left, y up, z forward; the hip centre at the origin.
    let hip_centre = Vec3::new(0.0, -drop, 0.0);
    let torso = Quat::from_rotation_x(bend);
    let up = |h: f32| hip_centre + torso * Vec3::new(0.0, h * k, 0.0);
    let spine = up(0.22);
    let neck = up(0.48);
    let head = neck + torso * Vec3::new(0.0, 0.2 * k, 0.04 * k);
    let shoulder = |side: f32| neck + torso * Vec3::new(side * 0.17 * k, -0.03 * k, 0.0);
    let hip = |side: f32| hip_centre + Vec3::new(side * 0.09 * k, -0.05 * k, 0.0);
    let chain = |root: Vec3, a: LimbAngles, side: f32, lengths: [f32; 3], rotate: Quat, end_forward: bool| {
        let first = root + rotate * limb(a.upper.0, a.upper.1, side) * lengths[0];
        let lower = rotate * limb(a.lower.0, a.lower.1, side);
        let second = first + lower * lengths[1];
        let tip = if end_forward { second + Vec3::new(0.0, 0.0, lengths[2]) } else { second + lower * lengths[2] };
        [first, second, tip]
    };
    let arm_lengths = [0.28 * arm, 0.27 * arm, 0.08 * arm];
    let leg_lengths = [0.45 * leg, 0.43 * leg, 0.1 * leg];
    let [l_elbow, l_wrist, l_hand] = chain(shoulder(1.0), left_arm, 1.0, arm_lengths, torso, false);
    let [r_elbow, r_wrist, r_hand] = chain(shoulder(-1.0), right_arm, -1.0, arm_lengths, torso, false);
    let [l_knee, l_ankle, l_foot] = chain(hip(1.0), left_leg, 1.0, leg_lengths, Quat::IDENTITY, true);
    let [r_knee, r_ankle, r_foot] = chain(hip(-1.0), right_leg, -1.0, leg_lengths, Quat::IDENTITY, true);
    // Kinect v1 order (see JointLayout::kinect_v1).
    let body = [
        shoulder(-1.0), shoulder(1.0), neck, spine, hip(-1.0), hip(1.0), hip_centre, r_elbow, l_elbow, r_wrist,
        l_wrist, r_hand, l_hand, r_knee, l_knee, r_ankle, l_ankle, r_foot, l_foot, head,
    ];
    // Facing the sensor: body forward (+z) is camera -z; then the subject's own yaw.
    let to_camera = Quat::from_rotation_y(PI + subject.yaw);
    let origin = subject.position + Vec3::new(0.0, 0.1 + 0.98 * leg, 0.0);
    body.iter().map(|&p| origin + to_camera * p).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generation_is_seeded() {
        let config = SynthConfig { subjects: 2, repetitions: 1, ..Default::default() };
        assert_eq!(dataset(&config), dataset(&config));
        let other = SynthConfig { seed: 8, ..config.clone() };
        assert_ne!(dataset(&config).sequences[0], dataset(&other).sequences[0]);
    }

    #[test]
    fn sequences_are_well_formed_kinect_v1() {
        let config = SynthConfig { subjects: 3, repetitions: 2, actions: Action::ALL.to_vec(), ..Default::default() };
        let data = dataset(&config);
        assert_eq!(data.sequences.len(), 3 * 2 * 10);
        let layout = JointLayout::kinect_v1();
        for s in &data.sequences {
            assert!(s.sequence.frames.len() >= 10, "{}", s.sequence.id);
            for f in &s.sequence.frames {
                assert_eq!(f.len(), 20);
                assert!(f.iter().all(|p| p.is_finite()));
                // Head above the hip centre, feet below it, subject in front of the sensor.
                assert!(f[19].y > f[layout.centre.single().unwrap()].y && f[17].y < f[layout.centre.single().unwrap()].y);
                assert!(f[layout.centre.single().unwrap()].z > 1.5);
            }
        }
    }

    #[test]
    fn bones_keep_their_length() {
        let subject = Subject { noise: 0.0, ..Subject::new(1, 1) };
        let lengths = |f: &Frame| ((f[9] - f[7]).length(), (f[15] - f[13]).length());
        let reference = lengths(&pose(&subject, Action::Punch, 0.0, 1.0));
        for action in Action::ALL {
            for i in 0..=10 {
                let (forearm, shin) = lengths(&pose(&subject, action, i as f32 / 10.0, 1.0));
                assert!((forearm - reference.0).abs() < 1e-4 && (shin - reference.1).abs() < 1e-4, "{action:?}");
            }
        }
    }

    #[test]
    fn actions_differ_mid_performance() {
        let subject = Subject::new(1, 1);
        let mid: Vec<Frame> = Action::ALL.iter().map(|&a| pose(&subject, a, 0.45, 1.0)).collect();
        for i in 0..mid.len() {
            for j in i + 1..mid.len() {
                let d: f32 = mid[i].iter().zip(&mid[j]).map(|(a, b)| (*a - *b).length()).sum();
                assert!(d > 0.05, "{:?} and {:?} look alike", Action::ALL[i], Action::ALL[j]);
            }
        }
    }
}
