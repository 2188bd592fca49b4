//! Issue 15: how many of a recording's frames come before anything visibly moves? Those
//! frames are labelled with the action, yet a causal reader of a continuous stream cannot
//! tell them from rest: they bound the frame accuracy any online segmenter can reach.
//!
//! For every recording of the cross-subject test people: each frame's largest joint
//! displacement from the recording's first frame, both taken about their joints' centroid,
//! in units of the first frame's mean joint distance from that centroid (a body-size unit).
//! The lead-in is the number of frames before it first exceeds a threshold.
//!
//! Second, what the first frames tell: frame k of each validation recording (held-out
//! training people) named by the nearest class centroid of the unit-length displacement of
//! every joint from the recording's first frame (same centring and unit), the centroids taken
//! over the other training people's recordings at the same frame. No smoothing, no body frame,
//! no map: a probe of how soon the movement's direction names the action. Run:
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
    println!();
    println!("| validation people (training people) | recordings | named right at frame 1 / 2 / 3 / 4 / 6 / 8 / 12 / 16 |");
    println!("|---|---|---|");
    let validation = asom_data::synth::dataset(&asom_data::synth::SynthConfig { subjects: 20, ..asom_data::select::SyntheticArgs::default().config() });
    first_frames("synthetic, subjects 11-20 (1-7)", &validation, |s| s <= 7, |s| s >= 11);
    first_frames("MSR(2), subjects 7, 9 (1, 3, 5)", &msr, |s| s == 1 || s == 3 || s == 5, |s| s == 7 || s == 9);
    first_frames("Florence, actors 5-7 (1-4)", &florence, |s| s <= 4, |s| (5..=7).contains(&s));
}

const PROBE_FRAMES: [usize; 8] = [1, 2, 3, 4, 6, 8, 12, 16];

fn first_frames(name: &str, data: &Dataset, train: fn(u32) -> bool, test: fn(u32) -> bool) {
    let classes = data.class_names.len();
    let right: Vec<String> = PROBE_FRAMES
        .iter()
        .map(|&k| {
            let mut centroids = vec![Vec::<f32>::new(); classes];
            for s in data.sequences.iter().filter(|s| train(s.subject) && s.sequence.frames.len() > k) {
                let d = direction(&s.sequence.frames, k);
                let c = &mut centroids[s.label];
                if c.is_empty() {
                    *c = vec![0.0; d.len()];
                }
                c.iter_mut().zip(&d).for_each(|(c, d)| *c += d);
            }
            let tested: Vec<_> = data.sequences.iter().filter(|s| test(s.subject) && s.sequence.frames.len() > k).collect();
            let named = tested
                .iter()
                .filter(|s| {
                    let d = direction(&s.sequence.frames, k);
                    let score = |c: &Vec<f32>| if c.is_empty() { f32::NEG_INFINITY } else { c.iter().zip(&d).map(|(a, b)| a * b).sum::<f32>() / c.iter().map(|a| a * a).sum::<f32>().sqrt().max(1e-12) };
                    (0..classes).max_by(|&a, &b| score(&centroids[a]).total_cmp(&score(&centroids[b]))) == Some(s.label)
                })
                .count();
            format!("{:.1}", 100.0 * named as f64 / tested.len().max(1) as f64)
        })
        .collect();
    let n = data.sequences.iter().filter(|s| test(s.subject)).count();
    println!("| {name} | {n} | {} |", right.join(" / "));
}

/// The unit-length displacement of every joint at frame `k` from frame 0, about the centroid.
fn direction(frames: &[asom_model::Frame], k: usize) -> Vec<f32> {
    let (first, now) = (centred(&frames[0]), centred(&frames[k]));
    let d: Vec<f32> = now.iter().zip(&first).flat_map(|(p, q)| (*p - *q).to_array()).collect();
    let norm = d.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
    d.iter().map(|v| v / norm).collect()
}

fn centred(frame: &asom_model::Frame) -> Vec<Vec3> {
    let c = frame.iter().copied().sum::<Vec3>() / frame.len().max(1) as f32;
    frame.iter().map(|p| *p - c).collect()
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
