//! `asom reproduce`: the paper's experiments (Tables 2 and 3) on the real datasets, under the
//! paper's protocol and the cross-subject one, over several seeds, folds in parallel.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, Result};
use asom_data::protocol::{self, Split};
use asom_model::config::Architecture;
use asom_model::metrics::Evaluation;
use asom_model::{Dataset, PipelineConfig};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use tracing::info;

use asom_data::select::{CoordinatesArg, DataArgs, SplitArg, SyntheticArgs};

pub const REPRODUCE_CONFIG: &str = include_str!("../../configs/reproduce.toml");
/// The built-in Florence config (used when no `--config` is given).
pub const REPRODUCE_FLORENCE_CONFIG: &str = include_str!("../../configs/reproduce-florence.toml");

/// The paper's Table 2 (SOM, A-SOM) and Table 3, per dataset.
const PAPER_TABLE_2: [(&str, f64, f64); 3] = [("msr1", 86.00, 86.50), ("msr2", 59.61, 72.22), ("florence", 72.22, 74.10)];
pub const PAPER_TABLE_3: [(&str, [f64; 11]); 3] = [
    ("msr1", [86.50, 80.41, 79.87, 78.24, 79.19, 79.60, 78.24, 78.11, 73.65, 72.16, 70.41]),
    ("msr2", [72.22, 63.81, 63.35, 61.34, 61.50, 62.11, 61.96, 60.57, 59.57, 57.95, 54.32]),
    ("florence", [74.10, 72.22, 70.74, 70.74, 68.89, 69.63, 64.26, 62.59, 54.81, 49.63, 45.37]),
];
pub const SIMULATED_PERCENT: [u32; 11] = [0, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50];

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProtocolArg {
    /// 25 % stratified test set, 10 folds of the rest, the best model on validation tested once.
    Paper,
    /// MSR: odd subjects train, even test. Florence: leave one actor out.
    CrossSubject,
}

#[derive(Args, Debug)]
pub struct ReproduceArgs {
    /// Datasets to run.
    #[arg(long, value_delimiter = ',', default_value = "msr1,msr2,florence")]
    pub datasets: Vec<String>,
    /// Architectures to run.
    #[arg(long, value_delimiter = ',', default_value = "asom,som")]
    pub architectures: Vec<String>,
    /// Protocols to run.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "paper")]
    pub protocols: Vec<ProtocolArg>,
    /// Seeds: each one draws its own split, folds, weights and training order.
    #[arg(long, value_delimiter = ',', default_value = "1,2,3,4,5")]
    pub seeds: Vec<u64>,
    /// Validation folds of the paper protocol.
    #[arg(long, default_value_t = 10)]
    pub folds: usize,
    /// Pipeline config (TOML) for every dataset, instead of the built-in ones
    /// (configs/reproduce.toml, and configs/reproduce-florence.toml for Florence).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// A dataset's own pipeline config, DATASET=PATH (repeatable); it wins over --config.
    #[arg(long = "dataset-config", value_name = "DATASET=PATH", value_parser = parse_dataset_config)]
    pub dataset_configs: Vec<(String, PathBuf)>,
    /// Folder for results.json and results.md.
    #[arg(long, default_value = "out/reproduce")]
    pub out_dir: PathBuf,
    /// Folder holding msr-action3d/ and florence3d/.
    #[arg(long, env = "ASOM_DATA_DIR")]
    pub data_dir: Option<PathBuf>,
    /// The synthetic actions, when `synthetic` is one of the datasets.
    #[command(flatten)]
    pub synthetic: SyntheticArgs,
    /// Keep the models already in the output folder's progress.jsonl (same config and folds)
    /// and fit only the rest.
    #[arg(long)]
    pub resume: bool,
    /// Print results.json on stdout as well.
    #[arg(long)]
    pub json: bool,
    /// Skip the PNG figures (Fig. 2 and 3, confusion matrices, U-matrices). Drawing them
    /// refits one A-SOM per dataset (first protocol, first seed, the chosen fold).
    #[arg(long)]
    pub no_figures: bool,
}

/// One (dataset, protocol, architecture, seed) run.
#[derive(Serialize)]
pub struct Run {
    pub dataset: String,
    pub protocol: ProtocolArg,
    pub architecture: String,
    pub seed: u64,
    pub training_sequences: usize,
    pub test_sequences: usize,
    /// Validation accuracy of each fold's model (paper protocol).
    pub validation_accuracy: Vec<f64>,
    pub chosen_fold: Option<usize>,
    /// Test accuracy with 0, 5, ..., 50 % simulated (A-SOM), or just 0 % (SOM).
    pub test: Vec<Evaluation>,
    pub fit_seconds: f64,
}

/// A model to fit: `split.train` trains it; under the paper protocol `split.test` is its
/// validation fold, otherwise its test set; `test` is what it is scored on.
struct Job {
    run: usize,
    fold: usize,
    config: PipelineConfig,
    seed: u64,
    split: Split,
    test: Vec<usize>,
}

/// What a fitted model contributes to its run.
#[derive(Clone, Serialize, serde::Deserialize)]
struct JobResult {
    validation_accuracy: Option<f64>,
    /// (true, predicted) labels of the test sequences, one list per simulated percentage.
    decisions: Vec<Vec<(usize, usize)>>,
    fit_seconds: f64,
}

/// One line of progress.jsonl.
#[derive(Serialize, serde::Deserialize)]
struct Checkpoint {
    key: String,
    result: JobResult,
}

/// Runs `f` over `items` on every core, results in item order.
fn parallel_map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(items.len().max(1));
    let next = AtomicUsize::new(0);
    let mut results: Vec<Option<R>> = (0..items.len()).map(|_| None).collect();
    let slots: Vec<std::sync::Mutex<&mut Option<R>>> = results.iter_mut().map(std::sync::Mutex::new).collect();
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= items.len() {
                    break;
                }
                let r = f(&items[i]);
                **slots[i].lock().expect("no panics while holding a slot") = Some(r);
            });
        }
    });
    drop(slots);
    results.into_iter().map(|r| r.expect("every item ran")).collect()
}

fn architecture(name: &str) -> Result<Architecture> {
    match name {
        "asom" => Ok(Architecture::Asom),
        "som" => Ok(Architecture::Som),
        other => anyhow::bail!("unknown architecture {other:?}: use asom or som"),
    }
}

fn parse_dataset_config(text: &str) -> std::result::Result<(String, PathBuf), String> {
    match text.split_once('=') {
        Some((name, path)) if !name.is_empty() && !path.is_empty() => Ok((name.to_string(), PathBuf::from(path))),
        _ => Err(format!("{text:?} is not DATASET=PATH (e.g. florence=configs/reproduce-florence.toml)")),
    }
}

/// The pipeline config of each dataset: its --dataset-config, else --config, else the
/// built-in one (Florence has its own).
fn dataset_config(args: &ReproduceArgs, dataset: &str) -> Result<PipelineConfig> {
    if let Some((_, path)) = args.dataset_configs.iter().rev().find(|(name, _)| name == dataset) {
        return super::read_config(Some(path), "").with_context(|| format!("the config of dataset {dataset}"));
    }
    let builtin = if dataset == "florence" { REPRODUCE_FLORENCE_CONFIG } else { REPRODUCE_CONFIG };
    super::read_config(args.config.as_deref(), builtin)
}

fn load(args: &ReproduceArgs, name: &str) -> Result<Dataset> {
    let data = DataArgs {
        dataset: name.to_string(),
        data_dir: args.data_dir.clone(),
        coordinates: CoordinatesArg::Real3d,
        split: SplitArg::All,
        split_seed: 1,
        test_subjects: Vec::new(),
        synthetic: args.synthetic.clone(),
    };
    Ok(data.load()?)
}

pub fn run(args: &ReproduceArgs) -> Result<()> {
    let started = Instant::now();
    if let Some((name, _)) = args.dataset_configs.iter().find(|(name, _)| !args.datasets.contains(name)) {
        anyhow::bail!("--dataset-config names {name:?}, which is not among --datasets {:?}", args.datasets);
    }
    let configs: Vec<PipelineConfig> = args.datasets.iter().map(|d| dataset_config(args, d)).collect::<Result<_>>()?;
    let datasets: Vec<Dataset> = args.datasets.iter().map(|d| load(args, d)).collect::<Result<_>>()?;
    let architectures: Vec<(String, Architecture)> =
        args.architectures.iter().map(|a| Ok((a.clone(), architecture(a)?))).collect::<Result<_>>()?;

    // Every model to fit, across runs, goes into one queue so both cores stay busy.
    let mut runs: Vec<PlannedRun> = Vec::new();
    let mut jobs: Vec<Job> = Vec::new();
    for (d, data) in datasets.iter().enumerate() {
        for &protocol in &args.protocols {
            for (arch_name, arch) in &architectures {
                for &seed in &args.seeds {
                    let config = PipelineConfig { architecture: *arch, ..configs[d].clone() };
                    let (test_split, fits) = match protocol {
                        ProtocolArg::Paper => {
                            let holdout = protocol::stratified_holdout(data, 0.25, seed);
                            let folds = protocol::stratified_folds(data, &holdout.train, args.folds, seed);
                            (holdout, protocol::fold_splits(&folds))
                        }
                        ProtocolArg::CrossSubject if data.name.starts_with("msr") => {
                            let split = protocol::odd_even_subjects(data);
                            (split.clone(), vec![split])
                        }
                        ProtocolArg::CrossSubject => {
                            let splits: Vec<Split> = protocol::leave_one_subject_out(data).into_iter().map(|(_, s)| s).collect();
                            let all: Vec<usize> = (0..data.sequences.len()).collect();
                            (Split { train: all.clone(), test: all }, splits)
                        }
                    };
                    let run = runs.len();
                    for (fold, split) in fits.iter().enumerate() {
                        let test = match protocol {
                            ProtocolArg::Paper => test_split.test.clone(),
                            ProtocolArg::CrossSubject => split.test.clone(),
                        };
                        jobs.push(Job { run, fold, config: config.clone(), seed, split: split.clone(), test });
                    }
                    runs.push((d, protocol, arch_name.clone(), seed, fits));
                }
            }
        }
    }
    // Finished models are checkpointed one JSON line each; --resume skips what is there.
    std::fs::create_dir_all(&args.out_dir).with_context(|| format!("creating {}", args.out_dir.display()))?;
    let checkpoint_path = args.out_dir.join("progress.jsonl");
    let config_ids: Vec<String> =
        configs.iter().map(|c| format!("{:08x}", crc32fast::hash(format!("{}{}", c.to_toml(), args.folds).as_bytes()))).collect();
    let key = |job: &Job| {
        let (d, protocol, arch, seed, ..) = &runs[job.run];
        format!("{}/{}/{protocol:?}/{arch}/{seed}/{}", config_ids[*d], datasets[*d].name, job.fold)
    };
    let mut done: std::collections::HashMap<String, JobResult> = std::collections::HashMap::new();
    if args.resume {
        if let Ok(text) = std::fs::read_to_string(&checkpoint_path) {
            for (n, line) in text.lines().enumerate() {
                match serde_json::from_str::<Checkpoint>(line) {
                    Ok(c) => {
                        done.insert(c.key, c.result);
                    }
                    Err(e) => tracing::warn!(file = %checkpoint_path.display(), line = n + 1, "ignoring an unreadable checkpoint line: {e}"),
                }
            }
        }
    } else {
        std::fs::write(&checkpoint_path, "").with_context(|| format!("creating {}", checkpoint_path.display()))?;
    }
    let todo: Vec<&Job> = jobs.iter().filter(|j| !done.contains_key(&key(j))).collect();
    info!(runs = runs.len(), models = jobs.len(), resumed = jobs.len() - todo.len(), "reproduction planned");
    let bar = ProgressBar::new(todo.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} models  {elapsed} (eta {eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix("reproduce");
    let checkpoint = std::sync::Mutex::new(
        std::fs::OpenOptions::new().append(true).create(true).open(&checkpoint_path).with_context(|| format!("opening {}", checkpoint_path.display()))?,
    );
    let fitted: Vec<Result<(String, JobResult)>> = parallel_map(&todo, |job| {
        let (d, protocol, arch, ..) = &runs[job.run];
        let data = &datasets[*d];
        let fit_started = Instant::now();
        let model = job.config.fit(&data.subset(&job.split.train), job.seed, &mut |_| {}).with_context(|| format!("fitting on {}", data.name))?;
        let fit_seconds = fit_started.elapsed().as_secs_f64();
        let validation_accuracy = match protocol {
            ProtocolArg::Paper => Some(model.evaluate(&data.subset(&job.split.test).sequences, 0.0)?.accuracy),
            ProtocolArg::CrossSubject => None,
        };
        // Every fold model's test decisions are kept (cheap next to fitting), so a checkpoint
        // holds all a run needs; only the model chosen on validation is reported.
        let percents: &[u32] = if arch == "asom" { &SIMULATED_PERCENT } else { &SIMULATED_PERCENT[..1] };
        let test = data.subset(&job.test);
        let decisions = percents.iter().map(|&p| model.decide(&test.sequences, p as f32 / 100.0)).collect::<Result<Vec<_>, _>>()?;
        let result = JobResult { validation_accuracy, decisions, fit_seconds };
        let k = key(job);
        let line = serde_json::to_string(&Checkpoint { key: k.clone(), result: result.clone() })?;
        {
            use std::io::Write as _;
            let mut file = checkpoint.lock().expect("no panics while writing a checkpoint");
            writeln!(file, "{line}").with_context(|| format!("writing {}", checkpoint_path.display()))?;
        }
        bar.inc(1);
        info!(done = bar.position(), of = bar.length().unwrap_or(0), dataset = %data.name, architecture = %arch, seed = job.seed, fit_seconds, "model fitted");
        Ok((k, result))
    });
    bar.finish_and_clear();
    for r in fitted {
        let (k, result) = r?;
        done.insert(k, result);
    }

    let mut results = Vec::new();
    for (run_index, (d, protocol, arch_name, seed, fits)) in runs.iter().enumerate() {
        let data = &datasets[*d];
        let parts: Vec<&JobResult> = jobs.iter().filter(|j| j.run == run_index).map(|j| &done[&key(j)]).collect();
        let fit_seconds = parts.iter().map(|p| p.fit_seconds).sum();
        let percents: &[u32] = if arch_name == "asom" { &SIMULATED_PERCENT } else { &SIMULATED_PERCENT[..1] };
        let (chosen, pooled): (Option<usize>, Vec<Vec<(usize, usize)>>) = match protocol {
            ProtocolArg::Paper => {
                // The best model on validation (the first of equals) is tested once.
                let accuracy = |i: usize| parts[i].validation_accuracy.unwrap_or(0.0);
                let best = (0..parts.len()).fold(0, |b, i| if accuracy(i) > accuracy(b) { i } else { b });
                (Some(best), parts[best].decisions.clone())
            }
            ProtocolArg::CrossSubject => {
                // Each split's model scores its own held-out subjects; decisions are pooled.
                let pooled = (0..percents.len()).map(|k| parts.iter().flat_map(|p| p.decisions[k].iter().copied()).collect()).collect();
                (None, pooled)
            }
        };
        let test: Vec<Evaluation> = pooled
            .iter()
            .zip(percents)
            .map(|(decisions, &p)| Evaluation::from_decisions(&data.class_names, decisions, p as f32 / 100.0))
            .collect();
        results.push(Run {
            dataset: data.name.clone(),
            protocol: *protocol,
            architecture: arch_name.clone(),
            seed: *seed,
            training_sequences: fits.first().map_or(0, |s| s.train.len()),
            test_sequences: test[0].sequences as usize,
            validation_accuracy: parts.iter().filter_map(|p| p.validation_accuracy).collect(),
            chosen_fold: chosen,
            test,
            fit_seconds,
        });
    }

    let figures = if args.no_figures {
        Vec::new()
    } else {
        match draw_figures(args, &datasets, &jobs, &runs, &results) {
            Ok(paths) => paths,
            Err(e) => {
                // The tables stand without the pictures (no font, say): warn, do not fail.
                tracing::warn!("no figures: {e:#}");
                Vec::new()
            }
        }
    };
    let wall = started.elapsed().as_secs_f64();
    let report = Report {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        folds: args.folds,
        wall_seconds: wall,
        configs: datasets.iter().zip(&configs).map(|(d, c)| (d.name.clone(), c.to_toml())).collect(),
        runs: results,
    };
    let json = serde_json::to_string_pretty(&report)?;
    std::fs::write(args.out_dir.join("results.json"), &json)?;
    let md = markdown(&report);
    std::fs::write(args.out_dir.join("results.md"), &md)?;
    if args.json {
        println!("{json}");
    } else {
        print!("{md}");
        println!("\nwrote {} and results.md ({:.0} s)", args.out_dir.join("results.json").display(), wall);
        for f in &figures {
            println!("  {}", f.display());
        }
    }
    Ok(())
}

/// The protocols the runs used, in declaration order, each once.
fn protocols_of(runs: &[Run]) -> Vec<ProtocolArg> {
    let mut protocols: Vec<ProtocolArg> = runs.iter().map(|r| r.protocol).collect();
    protocols.sort_by_key(|p| *p as u8);
    protocols.dedup();
    protocols
}

/// Test accuracy in % of each seed's run of `dataset` and `architecture` at simulated
/// percentage index `k` (runs of one protocol).
pub fn accuracies(runs: &[&Run], dataset: &str, architecture: &str, k: usize) -> Vec<f64> {
    runs.iter()
        .filter(|r| r.dataset == dataset && r.architecture == architecture)
        .filter_map(|r| r.test.get(k).map(|e| 100.0 * e.accuracy))
        .collect()
}

type PlannedRun = (usize, ProtocolArg, String, u64, Vec<Split>);

/// Every figure, into the output folder. The A-SOM of Fig. 2 and the U-matrix is refitted:
/// fitting is deterministic for a seed, so it is the very model the tables scored.
fn draw_figures(args: &ReproduceArgs, datasets: &[Dataset], jobs: &[Job], runs: &[PlannedRun], results: &[Run]) -> Result<Vec<std::path::PathBuf>> {
    let mut written = Vec::new();
    let protocols = protocols_of(results);
    for protocol in &protocols {
        let name = match protocol {
            ProtocolArg::Paper => "paper",
            ProtocolArg::CrossSubject => "cross-subject",
        };
        let of_protocol: Vec<&Run> = results.iter().filter(|r| r.protocol == *protocol).collect();
        if let Some(p) = super::figures::prediction_error(name, &of_protocol, &args.out_dir)? {
            written.push(p);
        }
        for data in datasets {
            for arch in &args.architectures {
                if let Some(p) = super::figures::confusion(&data.name, arch, name, &data.class_names, &of_protocol, &args.out_dir)? {
                    written.push(p);
                }
            }
        }
    }
    // One A-SOM per dataset: the first protocol's first seed, its chosen fold.
    let Some(&first_protocol) = protocols.first() else { return Ok(written) };
    let picks: Vec<&Job> = datasets
        .iter()
        .enumerate()
        .filter_map(|(d, _)| {
            let run = runs.iter().position(|(rd, p, arch, seed, _)| *rd == d && *p == first_protocol && arch == "asom" && Some(seed) == args.seeds.first())?;
            let fold = results[run].chosen_fold.unwrap_or(0);
            jobs.iter().find(|j| j.run == run && j.fold == fold)
        })
        .collect();
    let bar = ProgressBar::new(picks.len() as u64);
    bar.set_style(ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} models  {elapsed}").expect("valid template").progress_chars("=> "));
    bar.set_prefix("figures");
    let drawn: Vec<Result<Vec<std::path::PathBuf>>> = parallel_map(&picks, |job| {
        let data = &datasets[runs[job.run].0];
        let model = job.config.fit(&data.subset(&job.split.train), job.seed, &mut |_| {}).with_context(|| format!("refitting on {}", data.name))?;
        let r = super::figures::map_figures(&model, &data.subset(&job.test), &args.out_dir);
        bar.inc(1);
        r
    });
    bar.finish_and_clear();
    for d in drawn {
        written.extend(d?);
    }
    Ok(written)
}

#[derive(Serialize)]
pub struct Report {
    pub command: String,
    pub folds: usize,
    pub wall_seconds: f64,
    /// Each dataset's pipeline config (TOML), the architecture field aside.
    pub configs: std::collections::BTreeMap<String, String>,
    pub runs: Vec<Run>,
}

fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = if values.len() > 1 { values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
    (mean, var.sqrt())
}

/// Table 2 and Table 3 with the paper's numbers beside ours (mean +- sample std over seeds).
pub fn markdown(report: &Report) -> String {
    let mut out = String::new();
    let mut datasets: Vec<&str> = report.runs.iter().map(|r| r.dataset.as_str()).collect();
    datasets.dedup();
    let protocols = protocols_of(&report.runs);
    let cell = |dataset: &str, protocol: ProtocolArg, arch: &str, k: usize| -> Option<(f64, f64, usize)> {
        let of_protocol: Vec<&Run> = report.runs.iter().filter(|r| r.protocol == protocol).collect();
        let values = accuracies(&of_protocol, dataset, arch, k);
        (!values.is_empty()).then(|| {
            let (m, s) = mean_std(&values);
            (m, s, values.len())
        })
    };
    let show = |c: Option<(f64, f64, usize)>| c.map_or("-".to_string(), |(m, s, _)| format!("{m:.2} ± {s:.2}"));
    for protocol in protocols {
        let name = match protocol {
            ProtocolArg::Paper => format!("paper protocol (25 % stratified test set, best of {} folds on validation)", report.folds),
            ProtocolArg::CrossSubject => "cross-subject protocol (MSR: odd subjects train; Florence: leave one actor out)".to_string(),
        };
        let seeds = report.runs.iter().filter(|r| r.protocol == protocol).map(|r| r.seed).collect::<std::collections::BTreeSet<_>>();
        let beside = match protocol {
            ProtocolArg::Paper => "the paper's single figures beside",
            ProtocolArg::CrossSubject => "the paper's figures (from its own protocol: for scale only) beside",
        };
        let _ = writeln!(out, "## Table 2, {name}\n\nTest accuracy in %, mean ± standard deviation over seeds {seeds:?}; {beside}.\n");
        let _ = writeln!(out, "| dataset | SOM (ours) | SOM (paper) | A-SOM (ours) | A-SOM (paper) |\n|---|---|---|---|---|");
        for d in &datasets {
            let paper = PAPER_TABLE_2.iter().find(|(n, ..)| n == d);
            let _ = writeln!(
                out,
                "| {d} | {} | {} | {} | {} |",
                show(cell(d, protocol, "som", 0)),
                paper.map_or("-".into(), |p| format!("{:.2}", p.1)),
                show(cell(d, protocol, "asom", 0)),
                paper.map_or("-".into(), |p| format!("{:.2}", p.2)),
            );
        }
        if report.runs.iter().any(|r| r.protocol == protocol && r.architecture == "asom") {
            let _ = writeln!(out, "\n## Table 3, {name}\n\nA-SOM test accuracy in % with the last p % of each test sequence internally simulated; each dataset's second row is the paper's.\n");
            let header: Vec<String> = SIMULATED_PERCENT.iter().map(|p| p.to_string()).collect();
            let _ = writeln!(out, "| dataset | {} |\n|---|{}", header.join(" | "), "---|".repeat(header.len()));
            for d in &datasets {
                let ours: Vec<String> = (0..SIMULATED_PERCENT.len()).map(|k| cell(d, protocol, "asom", k).map_or("-".into(), |(m, _, _)| format!("{m:.2}"))).collect();
                let _ = writeln!(out, "| {d} (ours) | {} |", ours.join(" | "));
                if let Some((_, row)) = PAPER_TABLE_3.iter().find(|(n, _)| n == d) {
                    let paper: Vec<String> = row.iter().map(|v| format!("{v:.2}")).collect();
                    let _ = writeln!(out, "| {d} (paper) | {} |", paper.join(" | "));
                }
            }
        }
        out.push('\n');
    }
    let _ = writeln!(out, "Wall time {:.0} s. Command: `{}`", report.wall_seconds, report.command);
    out
}
