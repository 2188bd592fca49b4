//! Progress bars for training, fed by the model's progress callback.

use std::collections::BTreeMap;

use asom_model::pipeline::{Phase, Progress};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

/// One bar per training phase of each model (an ensemble's members train side by side, so
/// their bars run at once); hidden automatically when stderr is not a terminal. Bars of
/// models trained at the same time share one `MultiProgress`.
pub struct TrainingBars {
    label: String,
    group: MultiProgress,
    /// Per ensemble member, the bar of the phase it trains now.
    bars: BTreeMap<usize, (Phase, ProgressBar)>,
}

impl TrainingBars {
    pub fn new(label: impl Into<String>, group: &MultiProgress) -> Self {
        TrainingBars { label: label.into(), group: group.clone(), bars: BTreeMap::new() }
    }

    pub fn update(&mut self, p: Progress) {
        let same_phase = matches!(self.bars.get(&p.member), Some((phase, _)) if *phase == p.phase);
        if !same_phase {
            if let Some((_, old)) = self.bars.remove(&p.member) {
                finish(&old);
            }
            let bar = self.group.add(ProgressBar::new(p.epochs as u64));
            bar.set_style(
                ProgressStyle::with_template("{prefix:>28} [{bar:30}] {pos}/{len} epochs  {elapsed} (eta {eta})")
                    .expect("valid template")
                    .progress_chars("=> "),
            );
            let phase = match p.phase {
                Phase::FirstLayer => "first layer",
                Phase::SomAndOutput => "SOM + output layer",
            };
            let member = if p.members > 1 { format!(" model {}/{}", p.member + 1, p.members) } else { String::new() };
            bar.set_prefix(format!("{}{member} {phase}", self.label));
            self.bars.insert(p.member, (p.phase, bar));
        }
        if let Some((_, bar)) = self.bars.get(&p.member) {
            bar.set_position(p.epoch as u64);
        }
    }
}

impl Drop for TrainingBars {
    fn drop(&mut self) {
        for (_, bar) in std::mem::take(&mut self.bars).into_values() {
            finish(&bar);
        }
    }
}

/// Clears a phase's bar and says once, at info (`-v`), how long the phase took.
fn finish(bar: &ProgressBar) {
    bar.finish_and_clear();
    let elapsed = bar.elapsed().as_secs_f64();
    tracing::info!("{}: {} of {} epochs in {elapsed:.1} s", bar.prefix().trim(), bar.position(), bar.length().unwrap_or(0));
}
