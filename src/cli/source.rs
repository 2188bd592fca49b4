//! Where labelled sequences come from, and how they split into training and test sets.

use asom_data::synth::{self, SynthConfig};
use asom_model::Dataset;
use clap::Args;

/// The built-in synthetic actions (seeded, no files needed).
#[derive(Args, Clone, Debug)]
pub struct SyntheticArgs {
    /// Seed of the synthetic subjects and performances.
    #[arg(long, default_value_t = 7)]
    pub data_seed: u64,
    /// Number of simulated subjects.
    #[arg(long, default_value_t = 10)]
    pub subjects: u32,
    /// Repetitions of each action per subject.
    #[arg(long, default_value_t = 3)]
    pub repetitions: u32,
    /// Subjects with an id above this are held out for testing (cross-subject split).
    #[arg(long, default_value_t = 7)]
    pub train_subjects: u32,
}

impl SyntheticArgs {
    pub fn dataset(&self) -> Dataset {
        synth::dataset(&SynthConfig {
            seed: self.data_seed,
            subjects: self.subjects,
            repetitions: self.repetitions,
            ..Default::default()
        })
    }

    /// (training, test): subjects 1..=train_subjects train, the others test.
    pub fn split(&self) -> (Dataset, Dataset) {
        let data = self.dataset();
        let (train, test): (Vec<usize>, Vec<usize>) =
            (0..data.sequences.len()).partition(|&i| data.sequences[i].subject <= self.train_subjects);
        (data.subset(&train), data.subset(&test))
    }
}
