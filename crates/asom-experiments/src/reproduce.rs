//! The paper's experiments (Tables 2 and 3) under the paper's protocol and the cross-subject
//! one, over several seeds, every model of every run in one queue over the machine's cores.
//!
//! [`run`] goes in named phases: [`plan_jobs`] (every model to fit), [`Checkpoints`] (each
//! fitted model's decisions as one JSON line, so an interrupted reproduction resumes),
//! [`fit_jobs`] (the paper protocol's validation folds with the paper's readout alone, since
//! that alone chooses the fold, and every cross-subject model whole), the chosen folds fitted
//! again whole for the test, [`aggregate`] (the chosen fold, or the pooled held-out subjects,
//! per run), the figures, and the report (`results.json`, `results.md`).

use std::collections::HashMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use asom_data::protocol::{self, Split};
use asom_model::config::{Architecture, SomConfig};
use asom_model::metrics::Evaluation;
use asom_model::{Dataset, LabelledSequence, Pipeline, PipelineConfig};
use serde::{Deserialize, Serialize};
use tracing::info;

use crate::error::{ExperimentError, Result};
use crate::parallel;
use crate::results::{markdown, Protocol, Report, Run, SIMULATED_PERCENT};

/// What to reproduce.
pub struct Plan {
    /// Each dataset with the pipeline config its models use (the architecture field aside).
    pub datasets: Vec<(Dataset, PipelineConfig)>,
    pub architectures: Vec<Architecture>,
    pub protocols: Vec<Protocol>,
    /// Each seed draws its own split, folds, weights and training order.
    pub seeds: Vec<u64>,
    /// Validation folds of the paper protocol.
    pub folds: usize,
    /// Where results.json, results.md, progress.jsonl and the figures go.
    pub out_dir: PathBuf,
    /// Keep the models already in progress.jsonl (same config and folds), fit only the rest.
    pub resume: bool,
    /// Draw the PNG figures (refits one A-SOM per dataset).
    pub figures: bool,
    /// The command line, for the record.
    pub command: String,
}

/// What [`run`] reports as it goes, for progress bars.
#[derive(Clone, Debug)]
pub enum Event {
    Planned { runs: usize, models: usize, resumed: usize },
    Fitted { done: usize, of: usize },
    FiguresPlanned { models: usize },
    FigureModelDrawn,
}

/// What a reproduction wrote.
pub struct Outcome {
    pub report: Report,
    pub json: String,
    pub markdown: String,
    pub figures: Vec<PathBuf>,
}

/// The name of an architecture in run records and checkpoint keys.
pub fn architecture_name(architecture: Architecture) -> &'static str {
    match architecture {
        Architecture::Asom => "asom",
        Architecture::Som => "som",
    }
}

/// One (dataset, protocol, architecture, seed) run and the splits its models train on.
pub struct PlannedRun {
    pub dataset: usize,
    pub protocol: Protocol,
    pub architecture: Architecture,
    pub seed: u64,
    pub fits: Vec<Split>,
}

/// A model to fit: `split.train` trains it; under the paper protocol `split.test` is its
/// validation fold, otherwise its test set; `test` is what it is scored on.
#[derive(Clone)]
pub struct Job {
    pub run: usize,
    pub fold: usize,
    pub config: PipelineConfig,
    pub seed: u64,
    pub split: Split,
    pub test: Vec<usize>,
    pub role: Role,
}

/// What a model is fitted for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// A paper-protocol validation fold: only its validation accuracy is needed (to choose
    /// the fold), and that reads the paper's readout alone, so it is fitted without the
    /// simulated and prefix readouts. Every readout draws its own seeded weights, so the
    /// paper's readout, and the accuracy, are what the whole model would give.
    Validation,
    /// Scored on the test sequences at every share: every cross-subject model, and the
    /// paper protocol's chosen fold, fitted again whole.
    Scored,
}

/// (true, predicted) labels of the test sequences, one list per percentage.
type Decisions = Vec<Vec<(usize, usize)>>;

/// What a fitted model contributes to its run.
#[derive(Clone, Serialize, Deserialize)]
pub struct JobResult {
    validation_accuracy: Option<f64>,
    /// (true, predicted) labels of the test sequences, one list per simulated percentage.
    decisions: Decisions,
    /// The same with each share cut off instead of simulated, the observed part classified
    /// by the prefix readouts (`som.prefix_readouts`), at every percentage of Table 3 for
    /// either architecture. Empty in checkpoints written before it existed.
    #[serde(default)]
    prefix_decisions: Decisions,
    /// The A-SOM's decisions by the mean of the simulation's scores and its prefix twin's
    /// (`Pipeline::predict_simulated_with_prefix`), at every percentage of Table 3. Empty for
    /// the SOM baseline and in checkpoints written before it existed.
    #[serde(default)]
    averaged_decisions: Decisions,
    fit_seconds: f64,
}

/// The simulated percentages an architecture is scored at: all of Table 3's for the A-SOM,
/// none for the SOM baseline (it cannot simulate).
fn percents(architecture: Architecture) -> &'static [u32] {
    match architecture {
        Architecture::Asom => &SIMULATED_PERCENT,
        Architecture::Som => &SIMULATED_PERCENT[..1],
    }
}

/// Runs the plan: fits every model (resuming from checkpoints), scores them, draws the
/// figures and writes `results.json` and `results.md` into the output folder.
pub fn run(plan: &Plan, progress: &(dyn Fn(Event) + Sync)) -> Result<Outcome> {
    let started = Instant::now();
    if plan.datasets.is_empty() || plan.architectures.is_empty() || plan.protocols.is_empty() || plan.seeds.is_empty() {
        return Err(ExperimentError::Invalid("nothing to run: give at least one dataset, architecture, protocol and seed".into()));
    }
    if plan.folds < 2 && plan.protocols.contains(&Protocol::Paper) {
        return Err(ExperimentError::Invalid(format!("{} validation folds: the paper protocol needs at least 2", plan.folds)));
    }
    let (runs, jobs) = plan_jobs(plan);
    std::fs::create_dir_all(&plan.out_dir).map_err(ExperimentError::io(&plan.out_dir))?;
    let keys = JobKeys::new(plan, &runs);
    let mut checkpoints = Checkpoints::open(&plan.out_dir.join("progress.jsonl"), plan.resume)?;
    let mut done = std::mem::take(&mut checkpoints.done);
    let todo: Vec<&Job> = jobs.iter().filter(|j| !done.contains_key(&keys.of(j))).collect();
    let paper_runs = runs.iter().filter(|r| r.protocol == Protocol::Paper).count();
    info!(runs = runs.len(), models = jobs.len() + paper_runs, resumed = jobs.len() - todo.len(), "reproduction planned");
    progress(Event::Planned { runs: runs.len(), models: todo.len() + paper_runs, resumed: jobs.len() - todo.len() });
    let validation_models = todo.len();
    let kept = KeptModels::for_figures(plan, &runs);
    done.extend(fit_jobs(plan, &runs, &todo, &keys, &checkpoints, &kept, progress)?);
    // The paper protocol's chosen folds, fitted again whole for the test.
    let tests = chosen_fold_jobs(&runs, &jobs, &keys, &done);
    let todo: Vec<&Job> = tests.iter().filter(|j| !done.contains_key(&keys.of(j))).collect();
    progress(Event::Planned { runs: runs.len(), models: validation_models + todo.len(), resumed: jobs.len() - validation_models });
    done.extend(fit_jobs(plan, &runs, &todo, &keys, &checkpoints, &kept, progress)?);

    let results = aggregate(plan, &runs, &jobs, &tests, &keys, &done);
    let figures = if plan.figures { figures(plan, &jobs, &runs, &results, kept, progress) } else { Vec::new() };
    let report = Report {
        command: plan.command.clone(),
        folds: plan.folds,
        wall_seconds: started.elapsed().as_secs_f64(),
        configs: plan.datasets.iter().map(|(d, c)| (d.name.clone(), c.to_toml())).collect(),
        runs: results,
    };
    let json = serde_json::to_string_pretty(&report)?;
    let results_json = plan.out_dir.join("results.json");
    std::fs::write(&results_json, &json).map_err(ExperimentError::io(&results_json))?;
    let md = markdown(&report);
    let results_md = plan.out_dir.join("results.md");
    std::fs::write(&results_md, &md).map_err(ExperimentError::io(&results_md))?;
    Ok(Outcome { report, json, markdown: md, figures })
}

/// Every model to fit, across runs, in one list so both cores stay busy.
pub fn plan_jobs(plan: &Plan) -> (Vec<PlannedRun>, Vec<Job>) {
    let mut runs = Vec::new();
    let mut jobs = Vec::new();
    for (d, (data, base)) in plan.datasets.iter().enumerate() {
        for &protocol in &plan.protocols {
            for &architecture in &plan.architectures {
                for &seed in &plan.seeds {
                    let config = PipelineConfig { architecture, ..base.clone() };
                    let (test_split, fits) = splits(data, protocol, plan.folds, seed);
                    let run = runs.len();
                    for (fold, split) in fits.iter().enumerate() {
                        let (test, role) = match protocol {
                            Protocol::Paper => (test_split.test.clone(), Role::Validation),
                            Protocol::CrossSubject => (split.test.clone(), Role::Scored),
                        };
                        jobs.push(Job { run, fold, config: config.clone(), seed, split: split.clone(), test, role });
                    }
                    runs.push(PlannedRun { dataset: d, protocol, architecture, seed, fits });
                }
            }
        }
    }
    (runs, jobs)
}

/// A run's test split and the splits its models train on: under the paper protocol a 25 %
/// stratified holdout and validation folds of the rest; cross-subject, MSR's odd / even
/// subjects or Florence's leave-one-actor-out.
fn splits(data: &Dataset, protocol: Protocol, folds: usize, seed: u64) -> (Split, Vec<Split>) {
    match protocol {
        Protocol::Paper => {
            let holdout = protocol::stratified_holdout(data, 0.25, seed);
            let folds = protocol::stratified_folds(data, &holdout.train, folds, seed);
            (holdout, protocol::fold_splits(&folds))
        }
        Protocol::CrossSubject if data.name.starts_with("msr") => {
            let split = protocol::odd_even_subjects(data);
            (split.clone(), vec![split])
        }
        Protocol::CrossSubject => {
            let splits: Vec<Split> = protocol::leave_one_subject_out(data).into_iter().map(|(_, s)| s).collect();
            let all: Vec<usize> = (0..data.sequences.len()).collect();
            (Split { train: all.clone(), test: all }, splits)
        }
    }
}

/// Checkpoint keys: a model is the same model when its dataset config, fold count, dataset,
/// protocol, architecture, seed and fold are.
pub struct JobKeys<'a> {
    config_ids: Vec<String>,
    names: Vec<&'a str>,
    runs: &'a [PlannedRun],
}

impl<'a> JobKeys<'a> {
    fn new(plan: &'a Plan, runs: &'a [PlannedRun]) -> Self {
        let config_ids = plan
            .datasets
            .iter()
            .map(|(_, c)| format!("{:08x}", crc32fast::hash(format!("{}{}", c.to_toml(), plan.folds).as_bytes())))
            .collect();
        JobKeys { config_ids, names: plan.datasets.iter().map(|(d, _)| d.name.as_str()).collect(), runs }
    }

    fn of(&self, job: &Job) -> String {
        let run = &self.runs[job.run];
        let arch = architecture_name(run.architecture);
        let key = format!("{}/{}/{:?}/{arch}/{}/{}", self.config_ids[run.dataset], self.names[run.dataset], run.protocol, run.seed, job.fold);
        match (run.protocol, job.role) {
            (Protocol::Paper, Role::Scored) => format!("{key}/test"),
            _ => key,
        }
    }
}

/// One line of progress.jsonl.
#[derive(Serialize, Deserialize)]
struct Checkpoint {
    key: String,
    result: JobResult,
}

/// progress.jsonl: every fitted model's results, appended as they finish.
pub struct Checkpoints {
    path: PathBuf,
    file: Mutex<std::fs::File>,
    done: HashMap<String, JobResult>,
}

impl Checkpoints {
    /// Reads what is there when resuming (unreadable lines are skipped with a warning), else
    /// starts the file anew.
    pub fn open(path: &Path, resume: bool) -> Result<Self> {
        let mut done = HashMap::new();
        if resume {
            if let Ok(text) = std::fs::read_to_string(path) {
                for (n, line) in text.lines().enumerate() {
                    match serde_json::from_str::<Checkpoint>(line) {
                        Ok(c) => {
                            done.insert(c.key, c.result);
                        }
                        Err(e) => tracing::warn!(file = %path.display(), line = n + 1, "ignoring an unreadable checkpoint line: {e}"),
                    }
                }
            }
        } else {
            std::fs::write(path, "").map_err(ExperimentError::io(path))?;
        }
        let file = std::fs::OpenOptions::new().append(true).create(true).open(path).map_err(ExperimentError::io(path))?;
        Ok(Checkpoints { path: path.to_path_buf(), file: Mutex::new(file), done })
    }

    fn append(&self, key: &str, result: &JobResult) -> Result<()> {
        let line = serde_json::to_string(&Checkpoint { key: key.to_string(), result: result.clone() })?;
        let mut file = self.file.lock().expect("no panics while writing a checkpoint");
        writeln!(file, "{line}").map_err(ExperimentError::io(&self.path))
    }
}

/// Fits and scores the models not yet checkpointed, in parallel; each is checkpointed as
/// soon as it is done, and those the figures will draw are kept.
pub fn fit_jobs(
    plan: &Plan,
    runs: &[PlannedRun],
    todo: &[&Job],
    keys: &JobKeys<'_>,
    checkpoints: &Checkpoints,
    kept: &KeptModels,
    progress: &(dyn Fn(Event) + Sync),
) -> Result<Vec<(String, JobResult)>> {
    let finished = AtomicUsize::new(0);
    let fitted: Vec<Result<(String, JobResult)>> = parallel::map(todo, |job| {
        let run = &runs[job.run];
        let data = &plan.datasets[run.dataset].0;
        let (result, model) = fit_and_score(job, run, data)?;
        kept.offer(job, model);
        let key = keys.of(job);
        checkpoints.append(&key, &result)?;
        let done = finished.fetch_add(1, Ordering::Relaxed) + 1;
        progress(Event::Fitted { done, of: todo.len() });
        let architecture = architecture_name(run.architecture);
        info!(done, of = todo.len(), dataset = %data.name, architecture, seed = job.seed, fit_seconds = result.fit_seconds, "model fitted");
        Ok((key, result))
    });
    fitted.into_iter().collect()
}

/// One model: fitted on its training split, its validation accuracy (paper protocol), and
/// its decisions on the test sequences at every simulated percentage. Every fold model's test
/// decisions are kept (cheap next to fitting), so a checkpoint holds all a run needs; only
/// the model chosen on validation is reported.
fn fit_and_score(job: &Job, run: &PlannedRun, data: &Dataset) -> Result<(JobResult, Pipeline)> {
    let fit_started = Instant::now();
    let config = match job.role {
        Role::Validation => PipelineConfig { som: SomConfig { simulated_readouts: Vec::new(), prefix_readouts: Vec::new(), ..job.config.som.clone() }, ..job.config.clone() },
        Role::Scored => job.config.clone(),
    };
    let model = config.fit(&data.subset(&job.split.train), job.seed, &mut |_| {}).map_err(ExperimentError::model(format!("fitting on {}", data.name)))?;
    let fit_seconds = fit_started.elapsed().as_secs_f64();
    let scoring = || format!("scoring a model of {}", data.name);
    let validation_accuracy = match run.protocol {
        Protocol::Paper => Some(model.evaluate(&data.subset(&job.split.test).sequences, 0.0).map_err(ExperimentError::model(scoring()))?.accuracy),
        Protocol::CrossSubject => None,
    };
    if job.role == Role::Validation {
        return Ok((JobResult { validation_accuracy, decisions: Vec::new(), prefix_decisions: Vec::new(), averaged_decisions: Vec::new(), fit_seconds }, model));
    }
    let test = data.subset(&job.test);
    let (decisions, prefix_decisions, averaged_decisions) = match run.architecture {
        Architecture::Asom => read_simulated_and_twin(&model, &test.sequences),
        Architecture::Som => read_whole_and_prefix(&model, &test.sequences),
    }
    .map_err(ExperimentError::model(scoring()))?;
    Ok((JobResult { validation_accuracy, decisions, prefix_decisions, averaged_decisions, fit_seconds }, model))
}

/// The A-SOMs that the map figures draw (one per dataset: [`figure_run`]'s), kept as the
/// tables' fits make them, so the figures need not fit them again: with every readout they
/// were a sixth of a seed's fitting (151 of 806 CPU seconds in one seed of the paper
/// protocol). A model fitted in an earlier, resumed run is not here, and is fitted again.
pub struct KeptModels {
    /// Each figure run, and the fold it draws where that is known before fitting (a
    /// cross-subject run's first split; under the paper protocol, the fold validation chooses,
    /// whose whole fit is the run's one scored model).
    wanted: Vec<(usize, Option<usize>)>,
    models: Mutex<HashMap<(usize, usize), Pipeline>>,
}

impl KeptModels {
    /// Ready to keep the models the figures of `plan` will draw (none without figures).
    pub fn for_figures(plan: &Plan, runs: &[PlannedRun]) -> Self {
        let figure_runs = if plan.figures { (0..plan.datasets.len()).filter_map(|d| figure_run(plan, runs, d)).collect() } else { Vec::new() };
        let wanted = figure_runs
            .into_iter()
            .map(|run| match runs[run].protocol {
                Protocol::Paper => (run, None),
                Protocol::CrossSubject => (run, Some(0)),
            })
            .collect();
        KeptModels { wanted, models: Mutex::new(HashMap::new()) }
    }

    /// Keeps `model` if the figures draw it.
    fn offer(&self, job: &Job, model: Pipeline) {
        let drawn = |&(run, fold): &(usize, Option<usize>)| run == job.run && fold.is_none_or(|f| f == job.fold);
        if job.role == Role::Scored && self.wanted.iter().any(drawn) {
            self.models.lock().expect("no panics while keeping a model").insert((job.run, job.fold), model);
        }
    }

    /// The model fitted for `job`'s run and fold, if it was kept.
    fn take(&self, job: &Job) -> Option<Pipeline> {
        self.models.lock().expect("no panics while keeping a model").remove(&(job.run, job.fold))
    }
}

/// The run whose A-SOM the map figures of dataset `dataset` draw: the first protocol's
/// (the paper's before cross-subject, as the tables list them) first seed.
fn figure_run(plan: &Plan, runs: &[PlannedRun], dataset: usize) -> Option<usize> {
    let first_protocol = plan.protocols.iter().copied().min_by_key(|p| *p as u8)?;
    runs.iter().position(|r| r.dataset == dataset && r.protocol == first_protocol && r.architecture == Architecture::Asom && Some(&r.seed) == plan.seeds.first())
}

/// The A-SOM's test decisions at every percentage of Table 3, each sequence read once per
/// share: simulated, its prefix twin, and the two's scores averaged.
fn read_simulated_and_twin(model: &Pipeline, test: &[LabelledSequence]) -> asom_model::error::Result<(Decisions, Decisions, Decisions)> {
    let (mut simulated, mut twin, mut averaged) = (Vec::new(), Vec::new(), Vec::new());
    for &p in &SIMULATED_PERCENT {
        let three = model.decide_simulated_and_twin(test, p as f32 / 100.0)?;
        let [s, t, a] = [0, 1, 2].map(|k| three.iter().map(|d| d[k]).collect());
        simulated.push(s);
        twin.push(t);
        averaged.push(a);
    }
    Ok((simulated, twin, averaged))
}

/// The SOM baseline's test decisions (it cannot simulate): its whole sequences, and its
/// prefix twin (the SOM on the same prefix) at every percentage of Table 3, which with
/// nothing cut off is the whole sequence.
fn read_whole_and_prefix(model: &Pipeline, test: &[LabelledSequence]) -> asom_model::error::Result<(Decisions, Decisions, Decisions)> {
    let whole = model.decide(test, 0.0)?;
    let prefix = SIMULATED_PERCENT
        .iter()
        .map(|&p| if p == 0 { Ok(whole.clone()) } else { model.decide_prefix_only(test, p as f32 / 100.0) })
        .collect::<asom_model::error::Result<Vec<_>>>()?;
    Ok((vec![whole], prefix, Vec::new()))
}

/// The fold of a paper-protocol run with the best validation accuracy (the first of equals).
fn best_fold(parts: &[&JobResult]) -> usize {
    let accuracy = |i: usize| parts[i].validation_accuracy.unwrap_or(0.0);
    (0..parts.len()).fold(0, |b, i| if accuracy(i) > accuracy(b) { i } else { b })
}

/// For every paper-protocol run, its chosen fold to fit again whole and score on the test
/// set; none where the fold's own checkpoint already holds test decisions (one written when
/// every fold was fitted whole).
fn chosen_fold_jobs(runs: &[PlannedRun], jobs: &[Job], keys: &JobKeys<'_>, done: &HashMap<String, JobResult>) -> Vec<Job> {
    (0..runs.len())
        .filter(|&r| runs[r].protocol == Protocol::Paper)
        .filter_map(|r| {
            let folds: Vec<&Job> = jobs.iter().filter(|j| j.run == r).collect();
            let parts: Vec<&JobResult> = folds.iter().map(|j| &done[&keys.of(j)]).collect();
            let best = best_fold(&parts);
            parts[best].decisions.is_empty().then(|| Job { role: Role::Scored, ..folds[best].clone() })
        })
        .collect()
}

/// Each run's test evaluations: under the paper protocol the best model on validation (the
/// first of equals) is tested once; cross-subject, each split's model scores its own held-out
/// subjects and the decisions are pooled.
pub fn aggregate(plan: &Plan, runs: &[PlannedRun], jobs: &[Job], tests: &[Job], keys: &JobKeys<'_>, done: &HashMap<String, JobResult>) -> Vec<Run> {
    let mut results = Vec::new();
    for (run_index, run) in runs.iter().enumerate() {
        let data = &plan.datasets[run.dataset].0;
        let parts: Vec<&JobResult> = jobs.iter().filter(|j| j.run == run_index).map(|j| &done[&keys.of(j)]).collect();
        let refit = tests.iter().find(|j| j.run == run_index).map(|j| &done[&keys.of(j)]);
        let fit_seconds = parts.iter().chain(refit.iter()).map(|p| p.fit_seconds).sum();
        let percents = percents(run.architecture);
        let chosen = match run.protocol {
            Protocol::Paper => Some(best_fold(&parts)),
            Protocol::CrossSubject => None,
        };
        let evaluations = |of: fn(&JobResult) -> &Decisions, percents: &[u32]| -> Vec<Evaluation> {
            let pooled: Decisions = match chosen {
                Some(best) => of(refit.unwrap_or(parts[best])).clone(),
                None => (0..of(parts[0]).len()).map(|k| parts.iter().flat_map(|p| of(p)[k].iter().copied()).collect()).collect(),
            };
            pooled.iter().zip(percents).map(|(decisions, &p)| Evaluation::from_decisions(&data.class_names, decisions, p as f32 / 100.0)).collect()
        };
        let test = evaluations(|p| &p.decisions, percents);
        let prefix_only = evaluations(|p| &p.prefix_decisions, &SIMULATED_PERCENT);
        // Checkpoints written before the averaged reading existed hold none.
        let averaged = if parts.iter().chain(refit.iter()).all(|p| !p.averaged_decisions.is_empty() || p.decisions.is_empty()) {
            evaluations(|p| &p.averaged_decisions, &SIMULATED_PERCENT)
        } else {
            Vec::new()
        };
        results.push(Run {
            dataset: data.name.clone(),
            protocol: run.protocol,
            architecture: architecture_name(run.architecture).to_string(),
            seed: run.seed,
            training_sequences: run.fits.first().map_or(0, |s| s.train.len()),
            test_sequences: test[0].sequences as usize,
            validation_accuracy: parts.iter().filter_map(|p| p.validation_accuracy).collect(),
            chosen_fold: chosen,
            test,
            prefix_only,
            simulated_with_prefix: averaged,
            fit_seconds,
        });
    }
    results
}

/// The figures, or none with a warning: the tables stand without the pictures (no font, say).
fn figures(plan: &Plan, jobs: &[Job], runs: &[PlannedRun], results: &[Run], kept: KeptModels, progress: &(dyn Fn(Event) + Sync)) -> Vec<PathBuf> {
    #[cfg(feature = "plots")]
    {
        match draw_figures(plan, jobs, runs, results, kept, progress) {
            Ok(paths) => paths,
            Err(e) => {
                tracing::warn!("no figures: {}", crate::error_chain(&e));
                Vec::new()
            }
        }
    }
    #[cfg(not(feature = "plots"))]
    {
        let _ = (plan, jobs, runs, results, kept, progress);
        tracing::warn!("no figures: built without the plots feature");
        Vec::new()
    }
}

/// Every figure, into the output folder. The A-SOM of Fig. 2 and the U-matrix is the model
/// the tables scored: kept from their fit, or fitted again when that fit was resumed from a
/// checkpoint (fitting is deterministic for a seed, so it is the same model).
#[cfg(feature = "plots")]
fn draw_figures(plan: &Plan, jobs: &[Job], runs: &[PlannedRun], results: &[Run], kept: KeptModels, progress: &(dyn Fn(Event) + Sync)) -> Result<Vec<PathBuf>> {
    use crate::figures;
    let mut written = Vec::new();
    let protocols = crate::results::protocols_of(results);
    for protocol in &protocols {
        let name = protocol.name();
        let of_protocol: Vec<&Run> = results.iter().filter(|r| r.protocol == *protocol).collect();
        if let Some(p) = figures::prediction_error(name, &of_protocol, &plan.out_dir)? {
            written.push(p);
        }
        for (data, _) in &plan.datasets {
            if let Some(p) = figures::readings_error(&data.name, name, &of_protocol, &plan.out_dir)? {
                written.push(p);
            }
            for &arch in &plan.architectures {
                if let Some(p) = figures::confusion(&data.name, architecture_name(arch), name, &data.class_names, &of_protocol, &plan.out_dir)? {
                    written.push(p);
                }
            }
        }
    }
    // One A-SOM per dataset: the first protocol's first seed, its chosen fold.
    let picks: Vec<&Job> = (0..plan.datasets.len())
        .filter_map(|d| {
            let run = figure_run(plan, runs, d)?;
            let fold = results[run].chosen_fold.unwrap_or(0);
            jobs.iter().find(|j| j.run == run && j.fold == fold)
        })
        .collect();
    progress(Event::FiguresPlanned { models: picks.len() });
    let drawn: Vec<Result<Vec<PathBuf>>> = parallel::map(&picks, |job| {
        let data = &plan.datasets[runs[job.run].dataset].0;
        let model = match kept.take(job) {
            Some(model) => model,
            None => {
                info!(dataset = %data.name, "fitting the figures' A-SOM again (its fit was resumed from a checkpoint)");
                job.config.fit(&data.subset(&job.split.train), job.seed, &mut |_| {}).map_err(ExperimentError::model(format!("refitting on {}", data.name)))?
            }
        };
        let r = figures::map_figures(&model, &data.subset(&job.test), &plan.out_dir);
        progress(Event::FigureModelDrawn);
        r
    });
    for d in drawn {
        written.extend(d?);
    }
    Ok(written)
}
