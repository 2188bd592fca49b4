//! Where the recognizer's time goes, without transports: synthetic streams through the
//! [`Engine`] with a prediction on every frame, on every 5th, and with simulation switched off
//! (horizon 1), so the differences are the cost of prediction and of internal simulation.
//!
//! `cargo bench -p asom-recognizer --bench engine [-- MODEL]`; without MODEL it trains the
//! demo config on the synthetic actions (about a minute). Figures go to docs/performance.md.

use std::time::Instant;

use asom_data::synth::{self, SynthConfig};
use asom_model::{Pipeline, PipelineConfig};
use asom_proto::{LayoutId, SkeletonFrame};
use asom_recognizer::{Engine, EngineConfig};

const DEMO: &str = include_str!("../../../configs/demo.toml");

fn frames(streams: u64) -> Vec<SkeletonFrame> {
    // Held-out subjects performing every action, interleaved across streams like live capture.
    let config = SynthConfig { seed: 7, subjects: 10, repetitions: 1, ..Default::default() };
    let mut per_stream = Vec::new();
    for s in 0..streams {
        let subject = synth::Subject::new(config.seed, 11 + s as u32);
        let mut list = Vec::new();
        for (i, &action) in config.actions.iter().enumerate() {
            let seq = synth::performance(&config, &subject, action, 1);
            let n = seq.frames.len();
            for (k, joints) in seq.frames.iter().enumerate() {
                let mut f = SkeletonFrame::new(s, list.len() as u64, LayoutId::KinectV1);
                for (slot, j) in f.positions.iter_mut().zip(joints) {
                    *slot = j.to_array();
                }
                f.true_label = i as i32;
                f.flags = if k == 0 { SkeletonFrame::START } else { 0 } | if k + 1 == n { SkeletonFrame::END } else { 0 };
                list.push(f);
            }
        }
        per_stream.push(list);
    }
    let longest = per_stream.iter().map(Vec::len).max().unwrap_or(0);
    (0..longest).flat_map(|i| per_stream.iter().filter_map(move |l| l.get(i).copied())).collect()
}

/// The same held-out subjects as continuous performers (walking in, idle, actions in a row,
/// pauses, turning), no START / END: what the segmentation reads.
fn continuous_frames(streams: u64) -> Vec<SkeletonFrame> {
    let config = SynthConfig { seed: 7, subjects: 10, repetitions: 1, ..Default::default() };
    let continuous = synth::continuous::ContinuousConfig::default();
    let per_stream: Vec<Vec<SkeletonFrame>> = (0..streams)
        .map(|s| {
            let performer = synth::continuous::stream(&config, &continuous, &synth::Subject::new(config.seed, 11 + s as u32), 0);
            performer
                .frames
                .iter()
                .enumerate()
                .map(|(k, joints)| {
                    let mut f = SkeletonFrame::new(s, k as u64, LayoutId::KinectV1);
                    for (slot, j) in f.positions.iter_mut().zip(joints) {
                        *slot = j.to_array();
                    }
                    f
                })
                .collect()
        })
        .collect();
    let longest = per_stream.iter().map(Vec::len).max().unwrap_or(0);
    (0..longest).flat_map(|i| per_stream.iter().filter_map(move |l| l.get(i).copied())).collect()
}

fn time(model: &Pipeline, frames: &[SkeletonFrame], config: EngineConfig) -> (f64, usize) {
    let mut engine = Engine::new(model, 1, config).unwrap();
    let mut out = Vec::new();
    let now = Instant::now();
    let started = Instant::now();
    let mut outputs = 0;
    for f in frames {
        engine.on_frame(f, 0, now, &mut out).unwrap();
        outputs += out.len();
        out.clear();
    }
    (started.elapsed().as_secs_f64() * 1e6 / frames.len() as f64, outputs)
}

fn main() {
    let model = match std::env::args().nth(1).filter(|a| !a.starts_with('-')) {
        Some(path) => Pipeline::load(std::path::Path::new(&path)).expect("model file"),
        None => {
            let config = PipelineConfig::from_toml(DEMO).unwrap();
            let data = synth::dataset(&SynthConfig { subjects: 7, ..Default::default() });
            eprintln!("training the demo model ...");
            config.fit(&data, 1, &mut |_| {}).unwrap()
        }
    };
    let frames = frames(20);
    let horizon = model.mean_training_frames().round();
    println!("{} frames of 20 synthetic streams, model horizon {horizon} frames", frames.len());
    println!("{:<44} {:>12} {:>9}", "engine setting", "us / frame", "outputs");
    let every = |k| EngineConfig { predict_every: k, ..Default::default() };
    for (name, config) in [
        ("prediction every frame, simulate to horizon", every(1)),
        ("prediction every 5th frame", every(5)),
        ("finals only (observe + preprocess)", every(u32::MAX)),
        ("prediction every frame, no simulation", EngineConfig { horizon_frames: Some(1), ..every(1) }),
    ] {
        // Best of three: the machine is shared.
        let best = (0..3).map(|_| time(&model, &frames, config.clone())).min_by(|a, b| a.0.total_cmp(&b.0)).unwrap();
        println!("{name:<44} {:>12.1} {:>9}", best.0, best.1);
    }
    // Like for like: the very frames above with their START / END marks removed, so the
    // engine segments them (the performances are back to back per stream, no rest between).
    let unmarked: Vec<SkeletonFrame> = frames.iter().map(|f| SkeletonFrame { flags: 0, ..*f }).collect();
    for (name, config) in [("same frames unmarked: answer every frame", every(1)), ("same frames unmarked: answer every 5th", every(5))] {
        let best = (0..3).map(|_| time(&model, &unmarked, config.clone())).min_by(|a, b| a.0.total_cmp(&b.0)).unwrap();
        println!("{name:<44} {:>12.1} {:>9}", best.0, best.1);
    }
    // Each onset hypothesis is one more reader inside segments (`segment.onset_hypotheses`).
    let hypotheses = model.with_segment_overrides("[segment]\nonset_hypotheses = [0]\n").unwrap();
    let best = (0..3).map(|_| time(&hypotheses, &unmarked, every(1))).min_by(|a, b| a.0.total_cmp(&b.0)).unwrap();
    println!("{:<44} {:>12.1} {:>9}", "same, one more onset hypothesis", best.0, best.1);
    let continuous = continuous_frames(20);
    let actions = continuous.len();
    println!("{actions} frames of 20 continuous synthetic performers (no START / END)");
    for (name, config) in [
        ("continuous: answer every frame", every(1)),
        ("continuous: answer every 5th frame", every(5)),
        ("continuous, segmentation off (one sequence)", EngineConfig { segment_unmarked: false, ..every(1) }),
    ] {
        let best = (0..3).map(|_| time(&model, &continuous, config.clone())).min_by(|a, b| a.0.total_cmp(&b.0)).unwrap();
        println!("{name:<44} {:>12.1} {:>9}", best.0, best.1);
    }
    let best = (0..3).map(|_| time(&hypotheses, &continuous, every(1))).min_by(|a, b| a.0.total_cmp(&b.0)).unwrap();
    println!("{:<44} {:>12.1} {:>9}", "continuous, one more onset hypothesis", best.0, best.1);
}
