//! Progress bars for training, fed by the model's progress callback.

use asom_model::pipeline::{Phase, Progress};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

/// One bar per training phase; hidden automatically when stderr is not a terminal. Bars of
/// models trained at the same time share one `MultiProgress`.
pub struct TrainingBars {
    label: String,
    group: MultiProgress,
    /// The bar of the phase (of the ensemble member) training now.
    bar: Option<((usize, Phase), ProgressBar)>,
}

impl TrainingBars {
    pub fn new(label: impl Into<String>, group: &MultiProgress) -> Self {
        TrainingBars { label: label.into(), group: group.clone(), bar: None }
    }

    pub fn update(&mut self, p: Progress) {
        let same_phase = matches!(&self.bar, Some((key, _)) if *key == (p.member, p.phase));
        if !same_phase {
            if let Some((_, old)) = self.bar.take() {
                old.finish_and_clear();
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
            self.bar = Some(((p.member, p.phase), bar));
        }
        if let Some((_, bar)) = &self.bar {
            bar.set_position(p.epoch as u64);
        }
    }
}

impl Drop for TrainingBars {
    fn drop(&mut self) {
        if let Some((_, bar)) = self.bar.take() {
            bar.finish_and_clear();
        }
    }
}
