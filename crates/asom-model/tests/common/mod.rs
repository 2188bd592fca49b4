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
