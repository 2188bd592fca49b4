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
}
