//! Which labelled sequences a command works on, and how they split into training and test
//! sets: the `--dataset`, `--split` ... flags shared by `asom train`, `asom eval` and the ingest
//! service's replay, so that a replay streams exactly the sequences `asom eval` scores.

use std::path::{Path, PathBuf};

use crate::msr::{self, Coordinates, Subset};
use crate::protocol::{self, Split};
use crate::synth::{self, SynthConfig};
use crate::{florence, generic, LoadError};
use asom_model::{ContinuousDataset, Dataset};
use tracing::{info, warn};

/// Why a selection could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SelectError {
    #[error("dataset {dataset} needs --data-dir or ASOM_DATA_DIR (the folder holding msr-action3d/ and florence3d/)")]
    NoDataDir { dataset: String },
    #[error("unknown dataset {0:?}: use synthetic, msr1, msr2, msr-cvpr12, msr-as1, msr-as2, msr-as3, florence, or a .csv / .jsonl file")]
    UnknownDataset(String),
    /// Not `source`: thiserror would make the load error the cause too, and a context chain
    /// would print it twice.
    #[error("{}", load_message(dataset, problem))]
    Load { dataset: String, problem: LoadError },
    #[error("dataset {0} has no usable sequence")]
    Empty(String),
    #[error("the split leaves no training sequence ({0}): train on every sequence with --split all, or test on other subjects with --test-subjects")]
    NoTraining(String),
    #[error("continuous streams: {0}")]
    Continuous(String),
}

type Result<T> = std::result::Result<T, SelectError>;

/// "loading D: why", without naming a file twice (a file's errors begin with its path).
fn load_message(dataset: &str, problem: &LoadError) -> String {
    let why = problem.to_string();
    if why.starts_with(dataset) {
        why
    } else {
        format!("loading {dataset}: {why}")
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum CoordinatesArg {
    /// MSRAction3DSkeletonReal3D: metres (preferred).
    Real3d,
    /// MSRAction3DSkeleton(20joints): screen pixels and depth, back-projected to metres.
    Screen,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum SplitArg {
    /// Test on subjects never seen in training (MSR: even subjects; otherwise --test-subjects,
    /// by default the highest 30 % of subject ids).
    CrossSubject,
    /// The paper's: a random, class-stratified 25 % test set (seeded by --split-seed).
    Paper,
    /// Train and test on everything (a training-set score, not a generalisation one).
    All,
}

/// Which sequences to use.
#[derive(Clone, Debug)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct DataArgs {
    /// synthetic, msr1, msr2, msr-cvpr12, msr-as1, msr-as2, msr-as3, florence, or a .csv / .jsonl file of your own
    /// recordings (docs/data-formats.md).
    #[cfg_attr(feature = "cli", arg(long, default_value = "synthetic"))]
    pub dataset: String,
    /// Folder holding msr-action3d/ and florence3d/.
    #[cfg_attr(feature = "cli", arg(long, env = "ASOM_DATA_DIR"))]
    pub data_dir: Option<PathBuf>,
    /// Which MSR Action3D coordinate files to read.
    #[cfg_attr(feature = "cli", arg(long, value_enum, default_value = "real3d"))]
    pub coordinates: CoordinatesArg,
    /// How to split the sequences into training and test sets.
    #[cfg_attr(feature = "cli", arg(long, value_enum, default_value = "cross-subject"))]
    pub split: SplitArg,
    /// Seed of the paper split's random test set.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 1))]
    pub split_seed: u64,
    /// Subjects to test on with --split cross-subject (comma separated).
    #[cfg_attr(feature = "cli", arg(long, value_delimiter = ','))]
    pub test_subjects: Vec<u32>,
    /// How --continuous joins recordings into streams (a real dataset's test subjects, a file
    /// of recordings cut by hand): keep-posture lets a recording that starts seated follow the
    /// one that sat down; through-rest reaches every recording from rest (the streams of
    /// docs/results.md runs 11-21).
    #[cfg_attr(feature = "cli", arg(long, value_enum, default_value = "keep-posture"))]
    pub joining: crate::continuous::Joining,
    #[cfg_attr(feature = "cli", command(flatten))]
    pub synthetic: SyntheticArgs,
}

/// The built-in synthetic actions (seeded, no files needed).
#[derive(Clone, Debug)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct SyntheticArgs {
    /// Seed of the synthetic subjects and performances.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = SyntheticArgs::default().data_seed))]
    pub data_seed: u64,
    /// Number of simulated subjects.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = SyntheticArgs::default().subjects))]
    pub subjects: u32,
    /// Repetitions of each action per subject.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = SyntheticArgs::default().repetitions))]
    pub repetitions: u32,
    /// Continuous streams per test subject (`--continuous` on the synthetic actions).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = SyntheticArgs::default().continuous_streams))]
    pub continuous_streams: u32,
    /// How many of the ten built-in synthetic actions are performed (the first N: high wave,
    /// two hand wave, clap, punch, forward kick, side kick, bend, jog, arm circle, squat).
    /// Streams with more actions than a model was trained on test it open-set.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = SyntheticArgs::default().synthetic_actions, value_parser = clap::value_parser!(u8).range(1..=10)))]
    pub synthetic_actions: u8,
}

impl Default for SyntheticArgs {
    /// The flags' defaults (the flags read theirs from here).
    fn default() -> Self {
        SyntheticArgs { data_seed: 7, subjects: 10, repetitions: 3, continuous_streams: 2, synthetic_actions: 8 }
    }
}

impl SyntheticArgs {
    pub fn config(&self) -> SynthConfig {
        let actions = synth::Action::ALL[..self.synthetic_actions as usize].to_vec();
        SynthConfig { seed: self.data_seed, subjects: self.subjects, repetitions: self.repetitions, actions, ..Default::default() }
    }
}

fn subset_of(name: &str) -> Option<Subset> {
    match name {
        "msr1" => Some(Subset::Msr1),
        "msr2" => Some(Subset::Msr2),
        "msr-cvpr12" => Some(Subset::Cvpr12),
        "msr-as1" => Some(Subset::As1),
        "msr-as2" => Some(Subset::As2),
        "msr-as3" => Some(Subset::As3),
        _ => None,
    }
}

impl DataArgs {
    fn data_dir(&self) -> Result<&Path> {
        self.data_dir.as_deref().ok_or_else(|| SelectError::NoDataDir { dataset: self.dataset.clone() })
    }

    /// Loads the dataset, logging what the loader dropped or repaired. The kept and excluded
    /// counts, beside the paper's, go to stderr: users compare them with the paper's table.
    pub fn load(&self) -> Result<Dataset> {
        let failed = |problem| SelectError::Load { dataset: self.dataset.clone(), problem };
        let (data, report, published) = match self.dataset.as_str() {
            "synthetic" => (synth::dataset(&self.synthetic.config()), None, None),
            name if subset_of(name).is_some() => {
                let subset = subset_of(name).expect("checked");
                let coordinates = match self.coordinates {
                    CoordinatesArg::Real3d => Coordinates::Real3d,
                    CoordinatesArg::Screen => Coordinates::Screen,
                };
                let root = self.data_dir()?.join("msr-action3d");
                let (data, report) = msr::load(&root, subset, coordinates).map_err(failed)?;
                (data, Some(report), subset.published_count())
            }
            "florence" => {
                let root = self.data_dir()?.join("florence3d");
                let (data, report) = florence::load(&root).map_err(failed)?;
                (data, Some(report), Some(florence::PUBLISHED_COUNT))
            }
            file if generic::is_recordings_file(file) => {
                let (data, report) = generic::load(Path::new(file)).map_err(failed)?;
                (data, Some(report), None)
            }
            other => return Err(SelectError::UnknownDataset(other.into())),
        };
        // What was kept and excluded always goes to stderr, beside the paper's count.
        if let Some(r) = &report {
            let paper = published.map_or(String::new(), |p| format!(" (the paper: {p})"));
            eprintln!("{}: {} sequences{paper}; {}", data.name, data.sequences.len(), r.summary_lines().join("; "));
            for issue in &r.issues {
                warn!(dataset = %data.name, location = %issue.location, "{}", issue.what);
            }
        }
        info!(dataset = %data.name, sequences = data.sequences.len(), classes = data.class_names.len(), "loaded");
        if data.sequences.is_empty() {
            return Err(SelectError::Empty(data.name));
        }
        Ok(data)
    }

    /// The split of the loaded dataset the flags ask for.
    pub fn split_of(&self, data: &Dataset) -> Split {
        match self.split {
            SplitArg::All => {
                let all: Vec<usize> = (0..data.sequences.len()).collect();
                Split { train: all.clone(), test: all }
            }
            SplitArg::Paper => protocol::stratified_holdout(data, 0.25, self.split_seed),
            SplitArg::CrossSubject => {
                if self.test_subjects.is_empty() && subset_of(&self.dataset).is_some() {
                    return protocol::odd_even_subjects(data);
                }
                let test_subjects = if self.test_subjects.is_empty() { upper_subjects(data) } else { self.test_subjects.clone() };
                let (test, train) = (0..data.sequences.len()).partition(|&i| test_subjects.contains(&data.sequences[i].subject));
                Split { train, test }
            }
        }
    }

    /// (training, test) datasets.
    pub fn train_test(&self) -> Result<(Dataset, Dataset)> {
        let data = self.load()?;
        let split = self.split_of(&data);
        if split.train.is_empty() {
            let mut subjects: Vec<u32> = data.sequences.iter().map(|s| s.subject).collect();
            subjects.sort_unstable();
            subjects.dedup();
            let why = match (self.split, subjects.len()) {
                (SplitArg::CrossSubject, 1) => format!("every sequence is of subject {}, the test subject", subjects[0]),
                (SplitArg::CrossSubject, _) => format!("every one of the subjects {subjects:?} is a test subject"),
                _ => format!("{} sequences, all drawn for the test", data.sequences.len()),
            };
            return Err(SelectError::NoTraining(why));
        }
        Ok((data.subset(&split.train), data.subset(&split.test)))
    }
}

impl DataArgs {
    /// The continuous test streams the flags ask for: a `.csv` / `.jsonl` file of continuous
    /// streams (split by subject: `--split all`, or `cross-subject` with `--test-subjects`);
    /// continuous synthetic performers of the test subjects; or the test subjects' sequences
    /// of a benchmark, or of a file of recordings (every sequence one labelled action),
    /// joined back to back ([`crate::continuous`], seeded by `--split-seed`).
    pub fn continuous_test(&self) -> Result<ContinuousDataset> {
        let streams_file = match generic::is_recordings_file(&self.dataset) {
            true => Some(self.streams_file()?),
            false => None,
        };
        let data = match streams_file {
            Some(Some(data)) => data,
            // Not a file of streams: sequences to join, as a benchmark's are.
            Some(None) | None => {
                if self.split == SplitArg::Paper {
                    return Err(SelectError::Continuous("the paper's split puts a subject in training and test alike: use --split cross-subject".into()));
                }
                let all = self.load()?;
                let test = all.subset(&self.split_of(&all).test);
                if self.dataset == "synthetic" {
                    let mut subjects: Vec<u32> = test.sequences.iter().map(|s| s.subject).collect();
                    subjects.sort_unstable();
                    subjects.dedup();
                    let continuous = synth::continuous::ContinuousConfig::default();
                    synth::continuous::dataset(&self.synthetic.config(), &continuous, &subjects, self.synthetic.continuous_streams)
                } else {
                    crate::continuous::join_by_subject(&test, self.split_seed, self.joining)
                }
            }
        };
        if data.streams.is_empty() {
            return Err(SelectError::Continuous(format!("{} holds no stream to test", data.name)));
        }
        info!(dataset = %data.name, streams = data.streams.len(), "continuous streams");
        Ok(data)
    }

    /// The `--dataset` file read as continuous streams, split by subject; `None` when every
    /// sequence in it is one labelled action throughout (recordings cut by hand, to be joined).
    fn streams_file(&self) -> Result<Option<ContinuousDataset>> {
        let (mut data, report) = generic::load_continuous(Path::new(&self.dataset))
            .map_err(|problem| SelectError::Load { dataset: self.dataset.clone(), problem })?;
        let one_action = |labels: &[Option<usize>]| labels.first().is_some_and(|first| first.is_some() && labels.iter().all(|l| l == first));
        if data.streams.iter().all(|s| one_action(&s.labels)) {
            eprintln!("{}: every sequence is one labelled action: read as recordings, each test subject's joined into a continuous stream", data.name);
            return Ok(None);
        }
        eprintln!("{}: {} streams; {}", data.name, data.streams.len(), report.summary_lines().join("; "));
        match self.split {
            SplitArg::All => {}
            SplitArg::CrossSubject if !self.test_subjects.is_empty() => data.streams.retain(|s| self.test_subjects.contains(&s.subject)),
            SplitArg::CrossSubject => {
                return Err(SelectError::Continuous("a file of streams splits by --test-subjects, or use --split all".into()))
            }
            SplitArg::Paper => return Err(SelectError::Continuous("the paper's split draws sequences, not streams: use --split all or cross-subject".into())),
        }
        Ok(Some(data))
    }
}

/// The highest 30 % of the subject ids (at least one).
fn upper_subjects(data: &Dataset) -> Vec<u32> {
    let mut subjects: Vec<u32> = data.sequences.iter().map(|s| s.subject).collect();
    subjects.sort_unstable();
    subjects.dedup();
    let n = ((subjects.len() as f64 * 0.3).ceil() as usize).clamp(1, subjects.len());
    subjects[subjects.len() - n..].to_vec()
}
