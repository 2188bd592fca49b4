//! Issue 15: how many of a recording's frames come before anything visibly moves? Those
//! frames are labelled with the action, yet a causal reader of a continuous stream cannot
//! tell them from rest: they bound the frame accuracy any online segmenter can reach.
//!
//! For every recording of the cross-subject test people: each frame's largest joint
//! displacement from the recording's first frame, both taken about their joints' centroid,
//! in units of the first frame's mean joint distance from that centroid (a body-size unit).
//! The lead-in is the number of frames before it first exceeds a threshold. Run:
//!
//! ```sh
//! ASOM_DATA_DIR=../shared/data cargo run --profile test -p asom-experiments --example lead_in
//! ```

use asom_data::msr::{self, Coordinates, Subset};
use asom_model::{Dataset, Vec3};

const THRESHOLDS: [f32; 3] = [0.05, 0.1, 0.2];

fn main() {
    let synthetic = asom_data::synth::dataset(&asom_data::select::SyntheticArgs::default().config());
    println!("| test people | recordings | median frames | threshold | median lead-in frames | share of action frames before it |");
    println!("|---|---|---|---|---|---|");
    report("synthetic, subjects 8-10", &synthetic, |s| s >= 8);
    let Some(root) = asom_data::data_dir(None) else {
        eprintln!("ASOM_DATA_DIR is not set: the real data sets are left out");
        return;
    };
    let (msr, _) = msr::load(&root.join("msr-action3d"), Subset::Msr2, Coordinates::Real3d).expect("MSR Action3D loads");
    report("MSR(2), even subjects", &msr, |s| s % 2 == 0);
    let (florence, _) = asom_data::florence::load(&root.join("florence3d")).expect("Florence 3D loads");
    report("Florence, actors 8-10", &florence, |s| s >= 8);
    report("Florence, actors 5-7 (validation)", &florence, |s| (5..=7).contains(&s));
}

fn report(name: &str, data: &Dataset, test: fn(u32) -> bool) {
    let recordings: Vec<&[asom_model::Frame]> = data.sequences.iter().filter(|s| test(s.subject)).map(|s| s.sequence.frames.as_slice()).collect();
    let mut lengths: Vec<usize> = recordings.iter().map(|r| r.len()).collect();
    for threshold in THRESHOLDS {
        let mut leads: Vec<usize> = recordings.iter().map(|r| lead_in(r, threshold)).collect();
        let share = leads.iter().sum::<usize>() as f64 / lengths.iter().sum::<usize>() as f64;
        println!("| {name} | {} | {} | {threshold} | {} | {:.3} |", recordings.len(), median(&mut lengths), median(&mut leads), share);
    }
}

/// Frames before the largest joint displacement from the first frame exceeds `threshold`
/// body-size units (the whole recording when it never does).
fn lead_in(frames: &[asom_model::Frame], threshold: f32) -> usize {
    let centred = |f: &asom_model::Frame| -> Vec<Vec3> {
        let c = f.iter().copied().sum::<Vec3>() / f.len().max(1) as f32;
        f.iter().map(|p| *p - c).collect()
    };
    let first = centred(&frames[0]);
    let scale = (first.iter().map(|p| p.length()).sum::<f32>() / first.len().max(1) as f32).max(1e-6);
    frames
        .iter()
        .position(|f| centred(f).iter().zip(&first).map(|(p, q)| (*p - *q).length()).fold(0.0, f32::max) / scale > threshold)
        .unwrap_or(frames.len())
}

fn median(values: &mut [usize]) -> usize {
    values.sort_unstable();
    values[values.len() / 2]
}
