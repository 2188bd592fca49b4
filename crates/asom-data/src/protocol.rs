//! Evaluation protocols as index splits: the paper's (a stratified 25 % test set, 10 folds of
//! the rest for validation) and the literature's cross-subject ones. Pure and seeded.

use asom_model::rng::Rng;
use asom_model::Dataset;

/// Training and test indices into a dataset's sequences.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Split {
    pub train: Vec<usize>,
    pub test: Vec<usize>,
}

/// Indices grouped by label, each group shuffled with the seed.
fn shuffled_by_class(data: &Dataset, indices: &[usize], rng: &mut Rng) -> Vec<Vec<usize>> {
    let mut by_class = vec![Vec::new(); data.class_names.len()];
    for &i in indices {
        by_class[data.sequences[i].label].push(i);
    }
    for group in &mut by_class {
        rng.shuffle(group);
    }
    by_class
}

/// The paper's test set: `fraction` of every class (rounded, at least one where a class has
/// two or more sequences), chosen at random.
pub fn stratified_holdout(data: &Dataset, fraction: f64, seed: u64) -> Split {
    let all: Vec<usize> = (0..data.sequences.len()).collect();
    let mut rng = Rng::derive(seed, 0x7E57);
    let mut split = Split { train: Vec::new(), test: Vec::new() };
    for group in shuffled_by_class(data, &all, &mut rng) {
        let mut take = (group.len() as f64 * fraction).round() as usize;
        if take == 0 && group.len() >= 2 && fraction > 0.0 {
            take = 1;
        }
        split.test.extend_from_slice(&group[..take]);
        split.train.extend_from_slice(&group[take..]);
    }
    split.train.sort_unstable();
    split.test.sort_unstable();
    split
}

/// `k` stratified folds of `indices`: each class is dealt round-robin over the folds.
pub fn stratified_folds(data: &Dataset, indices: &[usize], k: usize, seed: u64) -> Vec<Vec<usize>> {
    let mut rng = Rng::derive(seed, 0xF01D);
    let k = k.max(1);
    let mut folds = vec![Vec::new(); k];
    let mut next = 0;
    for group in shuffled_by_class(data, indices, &mut rng) {
        for i in group {
            folds[next % k].push(i);
            next += 1;
        }
    }
    for f in &mut folds {
        f.sort_unstable();
    }
    folds
}

/// For each fold: (training = the other folds, validation = the fold).
pub fn fold_splits(folds: &[Vec<usize>]) -> Vec<Split> {
    (0..folds.len())
        .map(|v| {
            let mut train: Vec<usize> = folds.iter().enumerate().filter(|(i, _)| *i != v).flat_map(|(_, f)| f.iter().copied()).collect();
            train.sort_unstable();
            Split { train, test: folds[v].clone() }
        })
        .collect()
}

/// MSR Action3D's cross-subject protocol: odd subjects train, even subjects test.
pub fn odd_even_subjects(data: &Dataset) -> Split {
    let (train, test) = (0..data.sequences.len()).partition(|&i| data.sequences[i].subject % 2 == 1);
    Split { train, test }
}

/// Leave one subject out: one split per subject, in ascending subject order.
pub fn leave_one_subject_out(data: &Dataset) -> Vec<(u32, Split)> {
    let mut subjects: Vec<u32> = data.sequences.iter().map(|s| s.subject).collect();
    subjects.sort_unstable();
    subjects.dedup();
    subjects
        .into_iter()
        .map(|held_out| {
            let (test, train) = (0..data.sequences.len()).partition(|&i| data.sequences[i].subject == held_out);
            (held_out, Split { train, test })
        })
        .collect()
}

/// Subjects up to `last_training_subject` train, the others test.
pub fn subjects_up_to(data: &Dataset, last_training_subject: u32) -> Split {
    let (train, test) = (0..data.sequences.len()).partition(|&i| data.sequences[i].subject <= last_training_subject);
    Split { train, test }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{dataset, SynthConfig};

    fn data() -> Dataset {
        dataset(&SynthConfig { subjects: 5, repetitions: 2, ..Default::default() })
    }

    #[test]
    fn holdout_is_stratified_disjoint_and_seeded() {
        let d = data();
        let s = stratified_holdout(&d, 0.25, 1);
        assert_eq!(s.train.len() + s.test.len(), d.sequences.len());
        assert!(s.test.iter().all(|i| !s.train.contains(i)));
        // 10 sequences per class: round(2.5) = 3 of each of the 8 classes.
        for c in 0..8 {
            assert_eq!(s.test.iter().filter(|&&i| d.sequences[i].label == c).count(), 3);
        }
        assert_eq!(s, stratified_holdout(&d, 0.25, 1));
        assert_ne!(s, stratified_holdout(&d, 0.25, 2));
    }

    #[test]
    fn folds_partition_and_balance_classes() {
        let d = data();
        let s = stratified_holdout(&d, 0.25, 1);
        let folds = stratified_folds(&d, &s.train, 10, 1);
        let mut all: Vec<usize> = folds.iter().flatten().copied().collect();
        all.sort_unstable();
        assert_eq!(all, s.train);
        let sizes: Vec<usize> = folds.iter().map(Vec::len).collect();
        assert!(sizes.iter().max().unwrap() - sizes.iter().min().unwrap() <= 1, "{sizes:?}");
        for split in fold_splits(&folds) {
            assert_eq!(split.train.len() + split.test.len(), s.train.len());
        }
    }

    #[test]
    fn subject_protocols_keep_subjects_apart() {
        let d = data();
        let s = odd_even_subjects(&d);
        assert!(s.train.iter().all(|&i| d.sequences[i].subject % 2 == 1));
        assert!(s.test.iter().all(|&i| d.sequences[i].subject % 2 == 0));
        let loso = leave_one_subject_out(&d);
        assert_eq!(loso.len(), 5);
        for (subject, split) in loso {
            assert!(split.test.iter().all(|&i| d.sequences[i].subject == subject));
            assert!(split.train.iter().all(|&i| d.sequences[i].subject != subject));
        }
    }
}
