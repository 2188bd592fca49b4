//! Scores of a fitted pipeline on labelled sequences.

use serde::{Deserialize, Serialize};

/// Per-class recall.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClassScore {
    pub name: String,
    pub support: u32,
    pub correct: u32,
    pub recall: f64,
}

/// Accuracy, per-class scores and the confusion matrix (`confusion[true][predicted]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    pub sequences: u32,
    pub correct: u32,
    pub accuracy: f64,
    pub per_class: Vec<ClassScore>,
    pub confusion: Vec<Vec<u32>>,
    /// The fraction of each sequence that was internally simulated.
    pub simulated_fraction: f32,
}

impl Evaluation {
    pub fn from_decisions(class_names: &[String], decisions: &[(usize, usize)], simulated_fraction: f32) -> Self {
        let classes = class_names.len();
        let mut confusion = vec![vec![0u32; classes]; classes];
        for &(truth, predicted) in decisions {
            confusion[truth][predicted] += 1;
        }
        let correct: u32 = (0..classes).map(|c| confusion[c][c]).sum();
        let per_class = class_names
            .iter()
            .enumerate()
            .map(|(c, name)| {
                let support: u32 = confusion[c].iter().sum();
                let hit = confusion[c][c];
                ClassScore {
                    name: name.clone(),
                    support,
                    correct: hit,
                    recall: if support > 0 { hit as f64 / support as f64 } else { 0.0 },
                }
            })
            .collect();
        let sequences = decisions.len() as u32;
        Evaluation {
            sequences,
            correct,
            accuracy: if sequences > 0 { correct as f64 / sequences as f64 } else { 0.0 },
            per_class,
            confusion,
            simulated_fraction,
        }
    }
}

/// What a reader decided on one continuous stream, frame by frame (accepted frames only).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StreamDecisions {
    /// The truth of each frame: the action it belongs to, or none.
    pub truth: Vec<Option<usize>>,
    /// The action asserted at each frame (`None`: no action, or unknown).
    pub asserted: Vec<Option<usize>>,
    /// The segments found: (first frame, end frame exclusive, final action asserted).
    pub segments: Vec<(usize, usize, Option<usize>)>,
    /// The class each frame's answer names, asserted or unknown, with its confidence (`None`:
    /// no action): what calibration is fitted on and judged by.
    pub answers: Vec<Option<Answer>>,
}

/// A frame's answer inside a segment (or lingering after one).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Answer {
    pub class: usize,
    /// The model's confidence: calibrated probability, or margin ([`crate::Pipeline::confidence`]).
    pub confidence: f32,
    pub evidence: crate::calibration::Evidence,
}

/// The shares of each true action at which `early_accuracy` is taken, in %.
pub const EARLY_PERCENT: [u32; 5] = [10, 20, 30, 40, 50];

/// How well a continuous stream was read (`asom eval --continuous --json` prints exactly
/// these keys).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContinuousEvaluation {
    /// Frames inside true actions whose current answer names the true action.
    pub frame_accuracy: f64,
    /// Frames of no action where an action is asserted.
    pub background_false_alarm: f64,
    /// A found segment matches a true one with the same action and temporal IoU >= 0.5, each
    /// true one matched at most once; F1 of precision and recall over segments.
    pub segment_f1: f64,
    /// Mean share of each true action observed when the answer first becomes right and stays
    /// right until its end (1.0 when it never does).
    pub observed_at_first_correct: f64,
    /// Accuracy of the answer when 10, 20, 30, 40, 50 % of each true action has been observed.
    pub early_accuracy: std::collections::BTreeMap<String, f64>,
}

/// Counts behind a [`ContinuousEvaluation`], for reports.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ContinuousCounts {
    pub streams: usize,
    pub frames: usize,
    pub action_frames: usize,
    pub true_segments: usize,
    pub found_segments: usize,
    pub matched_segments: usize,
}

fn share(part: usize, whole: usize) -> f64 {
    if whole == 0 { f64::NAN } else { part as f64 / whole as f64 }
}

fn iou(a: (usize, usize), b: (usize, usize)) -> f64 {
    let inter = a.1.min(b.1).saturating_sub(a.0.max(b.0));
    let union = a.1.max(b.1) - a.0.min(b.0);
    share(inter, union)
}

impl ContinuousEvaluation {
    /// Scores the decisions of every stream, pooled.
    pub fn from_streams(streams: &[StreamDecisions]) -> (Self, ContinuousCounts) {
        let mut counts = ContinuousCounts { streams: streams.len(), ..Default::default() };
        let (mut action_right, mut background, mut background_asserted) = (0, 0, 0);
        let mut observed_shares = Vec::new();
        let mut early = [0usize; EARLY_PERCENT.len()];
        for s in streams {
            counts.frames += s.truth.len();
            for (truth, asserted) in s.truth.iter().zip(&s.asserted) {
                match truth {
                    Some(l) => {
                        counts.action_frames += 1;
                        action_right += usize::from(*asserted == Some(*l));
                    }
                    None => {
                        background += 1;
                        background_asserted += usize::from(asserted.is_some());
                    }
                }
            }
            let truths = crate::sequence::label_runs(&s.truth);
            let found: Vec<&(usize, usize, Option<usize>)> = s.segments.iter().filter(|g| g.2.is_some()).collect();
            counts.true_segments += truths.len();
            counts.found_segments += found.len();
            let mut used = vec![false; found.len()];
            for &(a, b, label) in &truths {
                // The best unused match of the same action.
                let best = found
                    .iter()
                    .enumerate()
                    .filter(|(k, g)| !used[*k] && g.2 == Some(label))
                    .map(|(k, g)| (k, iou((a, b), (g.0, g.1))))
                    .filter(|(_, v)| *v >= 0.5)
                    .max_by(|x, y| x.1.total_cmp(&y.1));
                if let Some((k, _)) = best {
                    used[k] = true;
                    counts.matched_segments += 1;
                }
                let len = b - a;
                let mut first_right = b;
                while first_right > a && s.asserted[first_right - 1] == Some(label) {
                    first_right -= 1;
                }
                observed_shares.push(if first_right == b { 1.0 } else { (first_right - a + 1) as f64 / len as f64 });
                for (k, &p) in EARLY_PERCENT.iter().enumerate() {
                    let at = a + ((p as usize * len).div_ceil(100)).max(1) - 1;
                    early[k] += usize::from(s.asserted[at.min(b - 1)] == Some(label));
                }
            }
        }
        let precision = share(counts.matched_segments, counts.found_segments);
        let recall = share(counts.matched_segments, counts.true_segments);
        let f1 = match (precision.is_nan(), recall.is_nan()) {
            (false, false) if precision + recall > 0.0 => 2.0 * precision * recall / (precision + recall),
            (true, true) => f64::NAN,
            _ => 0.0,
        };
        let evaluation = ContinuousEvaluation {
            frame_accuracy: share(action_right, counts.action_frames),
            background_false_alarm: share(background_asserted, background),
            segment_f1: f1,
            observed_at_first_correct: if observed_shares.is_empty() { f64::NAN } else { observed_shares.iter().sum::<f64>() / observed_shares.len() as f64 },
            early_accuracy: EARLY_PERCENT.iter().zip(early).map(|(p, n)| (p.to_string(), share(n, counts.true_segments))).collect(),
        };
        (evaluation, counts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accuracy_recall_and_confusion() {
        let names = vec!["a".to_string(), "b".to_string()];
        let e = Evaluation::from_decisions(&names, &[(0, 0), (0, 1), (1, 1), (1, 1)], 0.0);
        assert_eq!(e.accuracy, 0.75);
        assert_eq!(e.confusion, vec![vec![1, 1], vec![0, 2]]);
        assert_eq!(e.per_class[0].recall, 0.5);
        assert_eq!(e.per_class[1].recall, 1.0);
    }

    #[test]
    fn continuous_scores_count_frames_segments_and_early_answers() {
        // Two true actions (0 over frames 2..12, 1 over 14..24) and background around them.
        let mut truth = vec![None; 26];
        truth[2..12].iter_mut().for_each(|t| *t = Some(0));
        truth[14..24].iter_mut().for_each(|t| *t = Some(1));
        let mut asserted = vec![None; 26];
        // Action 0 right from its 4th frame on; action 1 wrong until its 8th, then right.
        asserted[5..12].iter_mut().for_each(|a| *a = Some(0));
        asserted[14..21].iter_mut().for_each(|a| *a = Some(0));
        asserted[21..24].iter_mut().for_each(|a| *a = Some(1));
        // A false alarm in the background.
        asserted[25] = Some(1);
        let segments = vec![(3, 12, Some(0)), (14, 24, Some(1)), (25, 26, Some(1)), (12, 14, None)];
        let (e, c) = ContinuousEvaluation::from_streams(&[StreamDecisions { truth, asserted, segments, ..Default::default() }]);
        assert_eq!((c.action_frames, c.true_segments, c.found_segments, c.matched_segments), (20, 2, 3, 2));
        assert_eq!(e.frame_accuracy, 10.0 / 20.0);
        assert_eq!(e.background_false_alarm, 1.0 / 6.0);
        let (p, r) = (2.0 / 3.0, 1.0);
        assert!((e.segment_f1 - 2.0 * p * r / (p + r)).abs() < 1e-12);
        assert!((e.observed_at_first_correct - (4.0 / 10.0 + 8.0 / 10.0) / 2.0).abs() < 1e-12);
        // At 10 % (first frame) both wrong; at 40 % (4th frame) the first is right.
        assert_eq!(e.early_accuracy["10"], 0.0);
        assert_eq!(e.early_accuracy["40"], 0.5);
        assert_eq!(e.early_accuracy.keys().cloned().collect::<Vec<_>>(), ["10", "20", "30", "40", "50"]);
    }
}
