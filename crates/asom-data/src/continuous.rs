//! Continuous streams built from segmented recordings: the benchmarks have no continuous
//! versions, so each subject's sequences are played back to back, in a seeded random order,
//! joined by the subject's own rest posture and smooth transitions of random length, never by
//! a cut.
//!
//! Per subject: every sequence is first moved (translated, not turned) so that the pelvis of
//! its first frame (the mean of the hips and the body centre) stands at the mean of those
//! places: the person stays on one spot, as a person being watched does, instead of sliding
//! between where each recording happened to be made. The rest posture is then the mean of
//! the first frames (where every recording starts: standing, arms down). A stream opens with the subject at rest; each
//! sequence is reached from rest and left for rest by a smoothstep interpolation of the joints
//! over 8-20 frames, and rest is held for 0-30 frames between two sequences (a fifth of the
//! pauses are none), with 4 mm of Gaussian jitter per coordinate while held. Frames of a
//! sequence carry its label; transitions and rest carry none.
//!
//! Not every recording starts at rest: Florence's "stand up" starts seated. Reached from rest,
//! it would be preceded by an unlabelled sitting down, a trained action the stream performs
//! without saying so (and "sit down" followed by an unlabelled standing up). With
//! [`Joining::KeepPosture`] (the default) such a recording instead follows the recording of
//! the same subject that ended nearest its first posture (a "sit down"): that one's last
//! posture is held for the pause, then a transition leads into the next one's first frame,
//! placed where the first one ended. [`Joining::ThroughRest`] joins every recording through
//! rest (the streams of docs/results.md runs 11-21).

use asom_model::layout::JointLayout;
use asom_model::rng::Rng;
use asom_model::sequence::{ContinuousDataset, ContinuousStream, Dataset, Frame};
use glam::Vec3;

/// Jitter of a held posture, metres per coordinate.
const REST_JITTER: f32 = 0.004;

/// A recording starts away from rest when its first posture is further from the rest posture
/// than this (mean joint distance about the pelvis, in units of the rest posture's mean joint
/// distance from its pelvis). Florence's seated starts of "stand up" lie at 0.34-0.63, most
/// other starts of Florence and MSR Action3D below 0.2.
const AWAY_FROM_REST: f32 = 0.3;

/// ... and follows another recording when that one ended nearer its first posture than this
/// share of the start's distance from rest (Florence's "sit down" endings lie at 0.35-0.74 of
/// it from a "stand up" of the same actor).
const NEAR_SHARE: f32 = 0.75;

/// How a subject's recordings are joined into one stream.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Joining {
    /// A recording that starts away from rest (seated, to stand up) follows the one that
    /// ended nearest its first posture (sitting down), without passing through rest; every
    /// other one is reached from rest and left for it.
    #[default]
    KeepPosture,
    /// Every recording is reached from rest and left for it (the streams of sessions 7-22).
    ThroughRest,
}

/// One stream per subject of `data`, its sequences joined as described above.
pub fn join_by_subject(data: &Dataset, seed: u64, joining: Joining) -> ContinuousDataset {
    let mut subjects: Vec<u32> = data.sequences.iter().map(|s| s.subject).collect();
    subjects.sort_unstable();
    subjects.dedup();
    let streams = subjects
        .iter()
        .map(|&subject| {
            let mut rng = Rng::derive(seed, 0xC0_1000 + subject as u64);
            let mut order: Vec<usize> = (0..data.sequences.len()).filter(|&i| data.sequences[i].subject == subject).collect();
            rng.shuffle(&mut order);
            join(data, &order, subject, joining, &mut rng)
        })
        .collect();
    ContinuousDataset { name: format!("{}-continuous", data.name), layout: data.layout.clone(), class_names: data.class_names.clone(), streams }
}

fn join(data: &Dataset, order: &[usize], subject: u32, joining: Joining, rng: &mut Rng) -> ContinuousStream {
    let layout = &data.layout;
    let recording = |i: usize| &data.sequences[i].sequence.frames;
    let place = order.iter().map(|&i| layout.pelvis(&recording(i)[0])).sum::<Vec3>() / order.len().max(1) as f32;
    // A recording moved so that the pelvis of its first frame stands at `to`.
    let at_place = |frames: &[Frame], to: Vec3| -> Vec<Frame> {
        let shift = to - layout.pelvis(&frames[0]);
        frames.iter().map(|f| moved(f, shift)).collect()
    };
    let starts: Vec<Frame> = order.iter().map(|&i| moved(&recording(i)[0], place - layout.pelvis(&recording(i)[0]))).collect();
    let all_rest = rest_posture(starts.iter());
    let successor = match joining {
        Joining::ThroughRest => vec![None; order.len()],
        Joining::KeepPosture => successors(layout, &order.iter().map(|&i| recording(i).as_slice()).collect::<Vec<_>>(), &all_rest),
    };
    let mut follows = vec![false; order.len()];
    for &k in successor.iter().flatten() {
        follows[k] = true;
    }
    // The rest posture is where the recordings that start at rest start.
    let rest = if follows.contains(&true) { rest_posture(starts.iter().zip(&follows).filter(|(_, f)| !**f).map(|(s, _)| s)) } else { all_rest };
    let mut frames: Vec<Frame> = Vec::new();
    let mut labels: Vec<Option<usize>> = Vec::new();
    let hold = |frames: &mut Vec<Frame>, labels: &mut Vec<Option<usize>>, posture: &Frame, n: usize, rng: &mut Rng| {
        for _ in 0..n {
            frames.push(posture.iter().map(|&p| p + jitter(rng)).collect());
            labels.push(None);
        }
    };
    hold(&mut frames, &mut labels, &rest, 20, rng);
    // Chains in the shuffled order of their first recordings.
    let emitted = (0..order.len()).filter(|&k| !follows[k]).flat_map(|head| std::iter::successors(Some(head), |&k| successor[k]));
    let mut ended_at = place;
    for (n, k) in emitted.enumerate() {
        let i = order[k];
        let sequence = at_place(recording(i), if follows[k] { ended_at } else { place });
        let label = data.sequences[i].label;
        let (first, last) = (&sequence[0], sequence.last().expect("sequences have frames"));
        let from = frames.last().cloned().unwrap_or_else(|| rest.clone());
        transition(&mut frames, &mut labels, &from, first, 8 + rng.below(13));
        frames.extend(sequence.iter().cloned());
        labels.extend(std::iter::repeat_n(Some(label), sequence.len()));
        ended_at = layout.pelvis(last);
        let next_posture = match successor[k] {
            Some(_) => last.clone(),
            None => {
                transition(&mut frames, &mut labels, last, &rest, 8 + rng.below(13));
                rest.clone()
            }
        };
        let pause = if n + 1 == order.len() { 20 } else if rng.next_f64() < 0.2 { 0 } else { rng.below(31) };
        hold(&mut frames, &mut labels, &next_posture, pause, rng);
    }
    ContinuousStream { id: format!("{}/s{subject:02}", data.name), subject, frames, labels }
}

/// For each recording (in `recordings`' order), the one that follows it without passing
/// through rest: every recording that starts away from `rest` is given the predecessor that
/// ended nearest its first posture, if one ended near enough, first come first served in
/// the shuffled order; no chain closes on itself.
fn successors(layout: &JointLayout, recordings: &[&[Frame]], rest: &Frame) -> Vec<Option<usize>> {
    let scale = posture_scale(layout, rest);
    let apart = |a: &Frame, b: &Frame| posture_distance(layout, a, b) / scale;
    let mut successor: Vec<Option<usize>> = vec![None; recordings.len()];
    for (k, r) in recordings.iter().enumerate() {
        let away = apart(&r[0], rest);
        if away <= AWAY_FROM_REST {
            continue;
        }
        let downstream = |c: usize| std::iter::successors(Some(k), |&j| successor[j]).any(|j| j == c);
        let nearest = (0..recordings.len())
            .filter(|&c| c != k && successor[c].is_none() && !downstream(c))
            .map(|c| (c, apart(recordings[c].last().expect("sequences have frames"), &r[0])))
            .filter(|&(_, d)| d <= NEAR_SHARE * away)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((c, _)) = nearest {
            successor[c] = Some(k);
        }
    }
    successor
}

/// Mean joint distance between two postures, each taken about its own pelvis.
fn posture_distance(layout: &JointLayout, a: &Frame, b: &Frame) -> f32 {
    let (pa, pb) = (layout.pelvis(a), layout.pelvis(b));
    a.iter().zip(b).map(|(x, y)| ((*x - pa) - (*y - pb)).length()).sum::<f32>() / a.len().max(1) as f32
}

/// A posture's size: its joints' mean distance from its pelvis.
fn posture_scale(layout: &JointLayout, posture: &Frame) -> f32 {
    let pelvis = layout.pelvis(posture);
    (posture.iter().map(|p| (*p - pelvis).length()).sum::<f32>() / posture.len().max(1) as f32).max(1e-6)
}

fn jitter(rng: &mut Rng) -> Vec3 {
    Vec3::new(rng.normal() as f32, rng.normal() as f32, rng.normal() as f32) * REST_JITTER
}

/// A posture moved by `shift`.
fn moved(frame: &Frame, shift: Vec3) -> Frame {
    frame.iter().map(|p| *p + shift).collect()
}

/// The mean posture of these frames, joint by joint.
fn rest_posture<'a>(frames: impl Iterator<Item = &'a Frame>) -> Frame {
    let mut sum: Frame = Vec::new();
    let mut n = 0.0f32;
    for f in frames {
        if sum.is_empty() {
            sum = vec![Vec3::ZERO; f.len()];
        }
        for (s, p) in sum.iter_mut().zip(f) {
            *s += *p;
        }
        n += 1.0;
    }
    sum.iter().map(|s| *s / n.max(1.0)).collect()
}

/// Frames strictly between `from` and `to`, easing in and out (smoothstep), labelled none.
fn transition(frames: &mut Vec<Frame>, labels: &mut Vec<Option<usize>>, from: &Frame, to: &Frame, n: usize) {
    for t in 1..=n {
        let s = t as f32 / (n + 1) as f32;
        let e = s * s * (3.0 - 2.0 * s);
        frames.push(from.iter().zip(to).map(|(a, b)| *a + (*b - *a) * e).collect());
        labels.push(None);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{dataset, SynthConfig};
    use asom_model::sequence::{LabelledSequence, Sequence};

    #[test]
    fn every_sequence_appears_once_labelled_and_joined_without_a_cut() {
        let data = dataset(&SynthConfig { subjects: 2, repetitions: 2, ..Default::default() });
        for joining in [Joining::KeepPosture, Joining::ThroughRest] {
            every_sequence_once_without_a_cut(&data, &join_by_subject(&data, 3, joining));
            assert_eq!(join_by_subject(&data, 3, joining), join_by_subject(&data, 3, joining), "seeded");
        }
        // The synthetic recordings all start at rest, so the two ways join them alike.
        assert_eq!(join_by_subject(&data, 3, Joining::KeepPosture), join_by_subject(&data, 3, Joining::ThroughRest));
    }

    fn every_sequence_once_without_a_cut(data: &Dataset, joined: &ContinuousDataset) {
        assert_eq!(joined.streams.len(), 2);
        for stream in &joined.streams {
            let mine: Vec<_> = data.sequences.iter().filter(|s| s.subject == stream.subject).collect();
            let segments = stream.true_segments();
            assert_eq!(segments.len(), mine.len(), "one true action per sequence");
            let labelled: usize = mine.iter().map(|s| s.sequence.frames.len()).sum();
            assert_eq!(stream.labels.iter().filter(|l| l.is_some()).count(), labelled);
            // No jump between consecutive frames larger than the recordings' own.
            let largest_own = mine
                .iter()
                .flat_map(|s| s.sequence.frames.windows(2).map(|w| w[0].iter().zip(&w[1]).map(|(a, b)| (*a - *b).length()).fold(0.0, f32::max)))
                .fold(0.0, f32::max);
            for w in stream.frames.windows(2) {
                let jump = w[0].iter().zip(&w[1]).map(|(a, b)| (*a - *b).length()).fold(0.0, f32::max);
                // (1e-4: moving a recording rounds its own jumps in the last digit)
                assert!(jump <= largest_own.max(0.05) + 1e-4, "a cut: {jump} m");
            }
            // Every action starts on the same spot: the pelvis of each one's first frame.
            let starts: Vec<Vec3> = segments.iter().map(|&(a, _, _)| data.layout.pelvis(&stream.frames[a])).collect();
            assert!(starts.iter().all(|p| p.distance(starts[0]) < 1e-4), "{starts:?}");
        }
    }

    /// One subject who performs the eight synthetic actions, sits down and stands up again:
    /// the stand-up starts seated.
    fn sitting_subject() -> Dataset {
        let mut data = dataset(&SynthConfig { subjects: 1, repetitions: 1, ..Default::default() });
        let standing = data.sequences[0].sequence.frames[0].clone();
        let layout = data.layout.clone();
        let leg = |name: &str| layout.index_of(name).expect("a Kinect v1 joint");
        let legs = ["left knee", "right knee", "left ankle", "right ankle", "left foot", "right foot"].map(leg);
        // Knees and feet forward and up: seated, the pelvis where it was.
        let seated: Frame = standing.iter().enumerate().map(|(j, p)| if legs.contains(&j) { *p + Vec3::new(0.0, 0.35, -0.5) } else { *p }).collect();
        let between = |from: &Frame, to: &Frame| -> Vec<Frame> { (0..15).map(|t| from.iter().zip(to).map(|(a, b)| a.lerp(*b, t as f32 / 14.0)).collect()).collect() };
        let recording = |id: &str, frames: Vec<Frame>, label: usize| LabelledSequence { sequence: Sequence { id: id.into(), frames }, label, subject: 1 };
        let (sit, stand) = (data.class_names.len(), data.class_names.len() + 1);
        data.class_names.extend(["sit down".to_string(), "stand up".to_string()]);
        data.sequences.push(recording("sit down", between(&standing, &seated), sit));
        data.sequences.push(recording("stand up", between(&seated, &standing), stand));
        data
    }

    #[test]
    fn a_recording_that_starts_seated_follows_the_one_that_sat_down() {
        let data = sitting_subject();
        let seated = data.sequences.last().unwrap().sequence.frames[0].clone();
        let rest = &data.sequences[0].sequence.frames[0];
        let gap = |joining: Joining| -> (Vec<Frame>, Vec<Frame>) {
            let stream = join_by_subject(&data, 5, joining).streams.remove(0);
            let segments = stream.true_segments();
            let (sit, stand) = (data.class_names.len() - 2, data.class_names.len() - 1);
            let sit = segments.iter().find(|s| s.2 == sit).expect("sitting down is in the stream");
            let stand = segments.iter().find(|s| s.2 == stand).expect("standing up is in the stream");
            (stream.frames[sit.1..stand.0].to_vec(), stream.frames[stand.0..stand.1].to_vec())
        };
        let distance = |a: &Frame, b: &Frame| posture_distance(&data.layout, a, b);
        let (kept, standing_up) = gap(Joining::KeepPosture);
        // Straight on from the seat: every frame between the two is seated, and the stand-up
        // starts where the sit-down ended.
        assert!(!kept.is_empty());
        for f in &kept {
            assert!(distance(f, &seated) < 0.05, "a frame {} m from the seat", distance(f, &seated));
        }
        assert!(data.layout.pelvis(&standing_up[0]).distance(data.layout.pelvis(kept.last().unwrap())) < 0.02);
        // Through rest: the person stands up, unlabelled, and sits down again in between.
        let (through, _) = gap(Joining::ThroughRest);
        assert!(through.iter().any(|f| distance(f, rest) < 0.05), "no frame at rest between the two");
    }

    #[test]
    fn recordings_that_start_and_end_seated_are_chained_without_a_loop_and_each_played_once() {
        let mut data = sitting_subject();
        let seated = data.sequences.last().unwrap().sequence.frames[0].clone();
        let class = data.class_names.len();
        data.class_names.push("wave seated".into());
        // Two recordings that begin and end on the seat: each could follow the other.
        for id in ["seated 1", "seated 2"] {
            let frames = (0..10).map(|k| seated.iter().map(|p| *p + Vec3::Y * (0.01 * k as f32)).collect()).collect();
            data.sequences.push(LabelledSequence { sequence: Sequence { id: id.into(), frames }, label: class, subject: 1 });
        }
        for seed in 0..20 {
            let stream = join_by_subject(&data, seed, Joining::KeepPosture).streams.remove(0);
            let segments = stream.true_segments();
            assert_eq!(segments.len(), data.sequences.len(), "seed {seed}: every recording once");
            let labelled: usize = data.sequences.iter().map(|s| s.sequence.frames.len()).sum();
            assert_eq!(stream.labels.iter().filter(|l| l.is_some()).count(), labelled, "seed {seed}");
        }
    }

    #[test]
    fn a_start_away_from_rest_with_no_recording_ending_near_it_is_reached_from_rest() {
        let mut data = sitting_subject();
        let sit_down = data.sequences.len() - 2;
        data.sequences.remove(sit_down);
        let (keep, through) = (join_by_subject(&data, 5, Joining::KeepPosture), join_by_subject(&data, 5, Joining::ThroughRest));
        assert_eq!(keep.streams[0].true_segments().len(), data.sequences.len());
        // Only the rest posture differs: it is the mean of the starts at rest.
        assert_eq!(keep.streams[0].labels, through.streams[0].labels);
    }
}
