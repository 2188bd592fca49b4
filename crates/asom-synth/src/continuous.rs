//! Continuous performers: one endless stream per person, as a body tracker delivers it. The
//! person walks in, stands idle, performs several actions in a row with pauses of varying
//! length between them (some none at all), turns now and then, and walks out. Nobody marks
//! where an action begins; each frame carries its truth (the action it belongs to, or none).
//!
//! Every action is a [`performance`](crate::performance) of the subject, so the actions of a
//! continuous stream are exactly what a model trained on segmented performances learned; the
//! rest is what it never saw: standing, swaying, walking and turning.

use std::f32::consts::TAU;

use asom_model::rng::Rng;
use asom_model::sequence::{ContinuousDataset, ContinuousStream, Frame};
use asom_model::JointLayout;
use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::{performance, pose_at, Action, Subject, SynthConfig};

/// What a continuous performer does.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContinuousConfig {
    /// Actions performed in one stream (drawn from the config's actions, no action twice in a
    /// row).
    pub actions_per_stream: usize,
    /// Idle frames between two actions: uniform in this range (30 fps); 0 joins them directly.
    pub pause_frames: (usize, usize),
    /// Share of pauses with no idle frame at all: one action follows the other at once.
    pub no_pause_share: f64,
    /// Share of pauses in which the person turns (changes yaw).
    pub turn_share: f64,
    /// Frames of walking in at the start and out at the end.
    pub walk_frames: usize,
}

impl Default for ContinuousConfig {
    fn default() -> Self {
        ContinuousConfig { actions_per_stream: 6, pause_frames: (8, 45), no_pause_share: 0.15, turn_share: 0.3, walk_frames: 60 }
    }
}

/// One continuous stream of `subject`; `stream` seeds what it does.
pub fn stream(config: &SynthConfig, continuous: &ContinuousConfig, subject: &Subject, stream: u32) -> ContinuousStream {
    let mut rng = Rng::derive(config.seed, 0xC0_0000 + ((subject.id as u64) << 8) + stream as u64);
    let mut out = Recording { frames: Vec::new(), labels: Vec::new() };
    let mut body = subject.clone();
    // Walk in from one side to the place the subject performs at.
    let side = if rng.next_f64() < 0.5 { -1.0 } else { 1.0 };
    let station = body.position;
    let entry = station + Vec3::new(side * 1.6, 0.0, 0.4);
    walk(&mut out, &mut body, entry, station, continuous.walk_frames, &mut rng);
    idle(&mut out, &body, rng_range(&mut rng, continuous.pause_frames), &mut rng);
    let mut previous: Option<usize> = None;
    for k in 0..continuous.actions_per_stream {
        let label = loop {
            let l = rng.below(config.actions.len());
            if Some(l) != previous || config.actions.len() == 1 {
                break l;
            }
        };
        previous = Some(label);
        let performed = performance(config, &body, config.actions[label], 100 + stream * 16 + k as u32);
        out.extend(performed.frames, Some(label));
        if k + 1 < continuous.actions_per_stream {
            if rng.next_f64() < continuous.turn_share {
                turn(&mut out, &mut body, rng.uniform(-0.6, 0.6) as f32, 25, &mut rng);
            }
            if rng.next_f64() >= continuous.no_pause_share {
                idle(&mut out, &body, rng_range(&mut rng, continuous.pause_frames), &mut rng);
            }
        }
    }
    idle(&mut out, &body, rng_range(&mut rng, continuous.pause_frames), &mut rng);
    let exit = station + Vec3::new(-side * 1.6, 0.0, 0.4);
    let here = body.position;
    walk(&mut out, &mut body, here, exit, continuous.walk_frames, &mut rng);
    ContinuousStream {
        id: format!("synthetic-continuous/s{:02}/c{:02}", subject.id, stream),
        subject: subject.id,
        frames: out.frames,
        labels: out.labels,
    }
}

/// `streams` continuous streams of each subject in `subjects`.
pub fn dataset(config: &SynthConfig, continuous: &ContinuousConfig, subjects: &[u32], streams: u32) -> ContinuousDataset {
    let mut list = Vec::new();
    for &id in subjects {
        let subject = Subject::new(config.seed, id);
        for s in 0..streams {
            list.push(stream(config, continuous, &subject, s));
        }
    }
    ContinuousDataset {
        name: "synthetic-continuous".into(),
        layout: JointLayout::kinect_v1(),
        class_names: config.actions.iter().map(|a| a.name().to_string()).collect(),
        streams: list,
    }
}

struct Recording {
    frames: Vec<Frame>,
    labels: Vec<Option<usize>>,
}

impl Recording {
    fn extend(&mut self, frames: Vec<Frame>, label: Option<usize>) {
        self.labels.extend(std::iter::repeat_n(label, frames.len()));
        self.frames.extend(frames);
    }

    fn push(&mut self, frame: Frame) {
        self.frames.push(frame);
        self.labels.push(None);
    }
}

fn rng_range(rng: &mut Rng, (lo, hi): (usize, usize)) -> usize {
    lo + rng.below(hi.saturating_sub(lo) + 1)
}

fn noisy(mut frame: Frame, subject: &Subject, rng: &mut Rng) -> Frame {
    for p in frame.iter_mut() {
        *p += Vec3::new(rng.normal() as f32, rng.normal() as f32, rng.normal() as f32) * subject.noise;
    }
    frame
}

/// Standing at rest: a slow sway of the body and the arms, with tracking noise.
fn idle(out: &mut Recording, subject: &Subject, frames: usize, rng: &mut Rng) {
    let phase0 = rng.uniform(0.0, TAU as f64) as f32;
    for t in 0..frames {
        let phase = phase0 + TAU * t as f32 / 90.0;
        let mut body = subject.clone();
        body.position += Vec3::new(0.012 * phase.sin(), 0.0, 0.008 * (0.7 * phase).cos());
        let frame = pose_at(&body, Action::HighWave, 0.0, 1.0, 0.04 * phase.sin(), 0.0);
        out.push(noisy(frame, &body, rng));
    }
}

/// Walking from `from` to `to` (the body turned towards where it goes), legs and arms swinging.
fn walk(out: &mut Recording, subject: &mut Subject, from: Vec3, to: Vec3, frames: usize, rng: &mut Rng) {
    let facing = subject.yaw;
    let heading = {
        let d = to - from;
        // Yaw 0 faces the sensor (camera -z); walking sideways turns the body a little.
        (d.x.atan2(-d.z.abs().max(0.3)) * 0.5).clamp(-0.8, 0.8)
    };
    for t in 0..frames {
        let s = t as f32 / frames.max(1) as f32;
        let ease = s * s * (3.0 - 2.0 * s);
        subject.position = from + (to - from) * ease;
        // Turn towards the heading while walking, back to facing the sensor at the end.
        let turn = (std::f32::consts::PI * s).sin();
        subject.yaw = facing + heading * turn;
        // Two steps a second at 30 fps; the stride fades in and out.
        let phase = TAU * t as f32 / 30.0;
        let stride = 0.35 * turn.sqrt();
        let frame = pose_at(subject, Action::HighWave, 0.0, 1.0, 0.25 * stride * phase.sin(), stride * phase.sin());
        out.push(noisy(frame, subject, rng));
    }
    subject.yaw = facing;
    subject.position = to;
}

/// Turning on the spot by `by` radians over `frames` frames.
fn turn(out: &mut Recording, subject: &mut Subject, by: f32, frames: usize, rng: &mut Rng) {
    let start = subject.yaw;
    for t in 0..frames {
        let s = (t + 1) as f32 / frames as f32;
        subject.yaw = start + by * s * s * (3.0 - 2.0 * s);
        let frame = pose_at(subject, Action::HighWave, 0.0, 1.0, 0.0, 0.08 * (TAU * s * 2.0).sin());
        out.push(noisy(frame, subject, rng));
    }
}
