//! `asom reproduce`: flags, progress bars and printing around
//! `asom_experiments::reproduce`, the paper's experiments (Tables 2 and 3) on the real
//! datasets under the paper's protocol and the cross-subject one, over several seeds.

use std::path::PathBuf;

use anyhow::{Context, Result};
use asom_data::select::{CoordinatesArg, DataArgs, SplitArg, SyntheticArgs};
use asom_experiments::reproduce::{self, Event, Plan};
use asom_experiments::results::Protocol;
use asom_model::config::Architecture;
use asom_model::{Dataset, PipelineConfig};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};

pub const REPRODUCE_CONFIG: &str = include_str!("../../configs/reproduce.toml");
/// The built-in Florence config (used when no `--config` is given).
pub const REPRODUCE_FLORENCE_CONFIG: &str = include_str!("../../configs/reproduce-florence.toml");

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ProtocolArg {
    /// 25 % stratified test set, 10 folds of the rest, the best model on validation tested once
    /// (the folds are fitted with the paper's readout alone, which is what chooses; the chosen
    /// one is fitted again whole, the same model, for the test).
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
        joining: Default::default(),
        synthetic: args.synthetic.clone(),
    };
    Ok(data.load()?)
}

pub fn run(args: &ReproduceArgs) -> Result<()> {
    if let Some((name, _)) = args.dataset_configs.iter().find(|(name, _)| !args.datasets.contains(name)) {
        anyhow::bail!("--dataset-config names {name:?}, which is not among --datasets {:?}", args.datasets);
    }
    let mut datasets = Vec::with_capacity(args.datasets.len());
    for name in &args.datasets {
        datasets.push((load(args, name)?, dataset_config(args, name)?));
    }
    let plan = Plan {
        datasets,
        architectures: args.architectures.iter().map(|a| architecture(a)).collect::<Result<_>>()?,
        protocols: args
            .protocols
            .iter()
            .map(|p| match p {
                ProtocolArg::Paper => Protocol::Paper,
                ProtocolArg::CrossSubject => Protocol::CrossSubject,
            })
            .collect(),
        seeds: args.seeds.clone(),
        folds: args.folds,
        out_dir: args.out_dir.clone(),
        resume: args.resume,
        figures: !args.no_figures,
        command: std::env::args().collect::<Vec<_>>().join(" "),
    };
    let bar = ProgressBar::hidden();
    let progress = |event: Event| match event {
        Event::Planned { models, .. } => {
            bar.set_length(models as u64);
            bar.set_style(bar_style("{prefix:>12} [{bar:30}] {pos}/{len} models  {elapsed} (eta {eta})"));
            bar.set_prefix("reproduce");
            bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
        }
        Event::Fitted { .. } => bar.inc(1),
        Event::FiguresPlanned { models } => {
            bar.reset();
            bar.set_length(models as u64);
            bar.set_style(bar_style("{prefix:>12} [{bar:30}] {pos}/{len} models  {elapsed}"));
            bar.set_prefix("figures");
        }
        Event::FigureModelDrawn => bar.inc(1),
    };
    let outcome = reproduce::run(&plan, &progress)?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", outcome.json);
    } else {
        print!("{}", outcome.markdown);
        println!("\nwrote {} and results.md ({:.0} s)", args.out_dir.join("results.json").display(), outcome.report.wall_seconds);
        for f in &outcome.figures {
            println!("  {}", f.display());
        }
    }
    Ok(())
}

fn bar_style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template).expect("valid template").progress_chars("=> ")
}
