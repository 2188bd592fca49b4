//! `asom convert`: a dataset's sequences written as the generic JSON Lines recordings, in any
//! joint layout, with a chosen set of classes under chosen names. The cross-layout and
//! cross-dataset measurements of docs/results.md are made from its files.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result};
use asom_data::select::DataArgs;
use asom_model::layout::JointMapping;
use asom_model::Dataset;
use clap::{Args, ValueEnum};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Part {
    /// The split's test sequences.
    Test,
    /// The split's training sequences.
    Train,
}

#[derive(Args, Clone, Debug)]
pub struct ConvertArgs {
    /// Where to write the recordings (JSON Lines, docs/data-formats.md).
    #[arg(long, short)]
    pub out: PathBuf,
    /// Which part of the split to write (`--split all` for every sequence).
    #[arg(long, value_enum, default_value = "test")]
    pub part: Part,
    /// Re-express the frames in this layout (a built-in name or a layout file), by joint name
    /// with the recognizer's stand-in rule (docs/wire-format.md). Default: the dataset's own.
    #[arg(long, value_name = "NAME|FILE")]
    pub layout: Option<String>,
    /// Keep only these classes (comma separated; names as the dataset has them).
    #[arg(long, value_delimiter = ',')]
    pub classes: Vec<String>,
    /// Rename classes, `OLD=NEW` (comma separated), e.g. `high arm wave=wave`.
    #[arg(long, value_delimiter = ',')]
    pub rename: Vec<String>,
    #[command(flatten)]
    pub data: DataArgs,
}

pub fn run(args: &ConvertArgs) -> Result<()> {
    let (train, test) = args.data.train_test()?;
    let data = match args.part {
        Part::Test => test,
        Part::Train => train,
    };
    let data = rename(keep(data, &args.classes)?, &args.rename)?;
    let target = args.layout.as_deref().map(|spec| asom_data::layouts::resolve(spec, None).map(|l| (spec, l))).transpose()?;
    let (data, field) = match target {
        Some((spec, layout)) if layout.id != data.layout.id => {
            let mapping = JointMapping::between(&data.layout, &layout)?;
            super::say_mapping(&mapping, &layout);
            let field = if asom_model::JointLayout::builtin(&layout.name).is_some() { layout.name.clone() } else { spec.to_string() };
            (data.remapped(&mapping, layout), field)
        }
        _ => {
            let field = data.layout.name.clone();
            (data, field)
        }
    };
    let file = std::fs::File::create(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let mut out = std::io::BufWriter::new(file);
    asom_data::generic::write_jsonl(&data, &field, &mut out).with_context(|| format!("writing {}", args.out.display()))?;
    std::io::Write::flush(&mut out).with_context(|| format!("writing {}", args.out.display()))?;
    println!("wrote {} ({} sequences, {} frames, layout {}, classes {:?})", args.out.display(), data.sequences.len(), data.frame_count(), data.layout.name, data.class_names);
    Ok(())
}

/// Only the sequences of `classes` (all when empty), the class list shrunk to them.
fn keep(data: Dataset, classes: &[String]) -> Result<Dataset> {
    if classes.is_empty() {
        return Ok(data);
    }
    if let Some(missing) = classes.iter().find(|c| !data.class_names.contains(c)) {
        anyhow::bail!("--classes: {missing:?} is not a class of {} ({:?})", data.name, data.class_names);
    }
    let Dataset { name, layout, class_names, sequences } = data;
    let kept: Vec<String> = class_names.iter().filter(|c| classes.contains(c)).cloned().collect();
    let index: BTreeMap<usize, usize> =
        class_names.iter().enumerate().filter_map(|(i, c)| kept.iter().position(|k| k == c).map(|k| (i, k))).collect();
    let sequences = sequences.into_iter().filter_map(|mut s| index.get(&s.label).map(|&k| { s.label = k; s })).collect();
    Ok(Dataset { name, layout, class_names: kept, sequences })
}

/// Classes renamed by `OLD=NEW` pairs.
fn rename(mut data: Dataset, pairs: &[String]) -> Result<Dataset> {
    for pair in pairs {
        let (old, new) = pair.split_once('=').with_context(|| format!("--rename {pair:?}: write OLD=NEW"))?;
        let slot = data.class_names.iter_mut().find(|c| *c == old).with_context(|| format!("--rename: {old:?} is not a class of {}", data.name))?;
        *slot = new.to_string();
    }
    let mut sorted = data.class_names.clone();
    sorted.sort();
    sorted.dedup();
    anyhow::ensure!(sorted.len() == data.class_names.len(), "--rename gives two classes one name: {:?}", data.class_names);
    Ok(data)
}
