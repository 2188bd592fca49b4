//! Shared by the integration tests: a pipeline small enough to fit in milliseconds.

use asom_model::PipelineConfig;

/// Table 1 on an 8 x 8 A-SOM and a 6 x 6 SOM layer, with a few epochs.
pub fn small_config() -> PipelineConfig {
    let mut c = PipelineConfig::default();
    c.asom.rows = 8;
    c.asom.cols = 8;
    c.asom.epochs = 2;
    c.som.rows = 6;
    c.som.cols = 6;
    c.som.epochs = 5;
    c
}

/// [`small_config`] with softmax readouts (50 epochs), a readout for half the sequence
/// simulated and a prefix readout for 30 % cut off, voted on by `members` seeds.
#[allow(dead_code)] // not every test crate votes
pub fn small_vote_config(members: usize) -> PipelineConfig {
    let mut c = small_config();
    c.output.classifier = asom_model::config::Classifier::Softmax;
    c.output.softmax_epochs = 50;
    c.som.simulated_readouts = vec![0.5];
    c.som.prefix_readouts = vec![0.3];
    c.ensemble.members = members;
    c
}
