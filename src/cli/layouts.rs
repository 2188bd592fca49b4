//! `asom layouts`: the joint layouts a frame or a recording may name, with their joint orders.

use anyhow::{Context, Result};
use asom_model::layout::{builtin_files, builtin_layouts, Anchor};
use asom_model::JointLayout;
use clap::Args;

#[derive(Args, Clone, Debug)]
pub struct LayoutsArgs {
    /// A layout to show joint by joint: a built-in name or a layout file (without it: the
    /// list of built-in layouts).
    pub layout: Option<String>,
    /// Print the layout's TOML file (a built-in one: the start of a file of your own).
    #[arg(long, requires = "layout")]
    pub file: bool,
    /// Print every built-in layout's joint order as the Markdown tables of docs/wire-format.md.
    #[arg(long, conflicts_with = "layout")]
    pub markdown: bool,
}

pub fn run(args: &LayoutsArgs) -> Result<()> {
    if args.markdown {
        print!("{}", markdown());
        return Ok(());
    }
    let Some(spec) = &args.layout else {
        println!("{:>4}  {:<16} {:>6}  {:<9} description", "id", "name", "joints", "sides");
        for l in builtin_layouts() {
            println!("{:>4}  {:<16} {:>6}  {:<9} {}", l.id, l.name, l.joint_count(), l.sides.name(), l.description);
        }
        println!("\n`asom layouts NAME` shows a layout's joint order; a layout file of your own works wherever a name does.");
        return Ok(());
    };
    if args.file {
        let text = match builtin_files().find(|(file, _)| file.strip_suffix(".toml") == Some(spec.as_str())) {
            Some((_, text)) => text.to_string(),
            None => std::fs::read_to_string(spec).with_context(|| format!("reading {spec}"))?,
        };
        print!("{text}");
        return Ok(());
    }
    let layout = asom_data::layouts::resolve(spec, None)?;
    println!("{} (id {}, {:#010x}): {}", layout.name, layout.id, layout.id, layout.description);
    println!("sides: {}; centre: {}; neck: {}; hips: {} / {}", layout.sides.name(), anchor(&layout, &layout.centre), anchor(&layout, &layout.neck), layout.joints[layout.right_hip], layout.joints[layout.left_hip]);
    println!("{:>5}  {:<18} {:<18} sensor's name", "index", "joint", "parent");
    for j in 0..layout.joint_count() {
        let parent = layout.parents[j].map_or("-", |p| layout.joints[p].as_str());
        println!("{j:>5}  {:<18} {:<18} {}", layout.joints[j], parent, layout.sdk_names[j].as_deref().unwrap_or("-"));
    }
    Ok(())
}

fn anchor(layout: &JointLayout, a: &Anchor) -> String {
    let names: Vec<&str> = a.joints().iter().map(|&j| layout.joints[j].as_str()).collect();
    if names.len() == 1 {
        names[0].to_string()
    } else {
        format!("mean of {}", names.join(", "))
    }
}

/// The joint-order tables of docs/wire-format.md (a test checks the document holds them).
pub fn markdown() -> String {
    let mut out = String::new();
    for l in builtin_layouts() {
        out.push_str(&format!("#### {} (layout_id {}, {} joints, sides: {})\n\n", l.name, l.id, l.joint_count(), l.sides.name()));
        out.push_str(&format!("{}. Centre: {}; neck: {}.\n\n", l.description, anchor(&l, &l.centre), anchor(&l, &l.neck)));
        out.push_str("| slot | joint | parent | sensor's name |\n|---:|---|---|---|\n");
        for j in 0..l.joint_count() {
            let parent = l.parents[j].map_or("–", |p| l.joints[p].as_str());
            let also = l.stands_for[j].as_ref().map_or(String::new(), |o| format!(" (stands for {o})"));
            out.push_str(&format!("| {j} | {}{also} | {parent} | {} |\n", l.joints[j], l.sdk_names[j].as_deref().unwrap_or("–")));
        }
        out.push('\n');
    }
    out
}
