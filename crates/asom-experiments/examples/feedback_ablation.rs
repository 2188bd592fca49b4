//! Does the sparse, capped feedback change what the model decides? Trains the demo pipeline on
//! the synthetic actions with the exact feedback (every positive entry of the total activity)
//! and with the default shortcut (entries above 20 % of the maximum, at most 256), for several
//! seeds, and prints a markdown table of held-out accuracy. Run:
//!
//! ```sh
//! cargo run --release -p asom-experiments --example feedback_ablation
//! ```

use std::time::Instant;

use asom_data::synth::{dataset, SynthConfig};
use asom_model::PipelineConfig;

const DEMO: &str = include_str!("../../../configs/demo.toml");

fn main() {
    let data = dataset(&SynthConfig { subjects: 10, ..Default::default() });
    let (train, test): (Vec<usize>, Vec<usize>) = (0..data.sequences.len()).partition(|&i| data.sequences[i].subject <= 7);
    let (train, test) = (data.subset(&train), data.subset(&test));
    let base = PipelineConfig::from_toml(DEMO).expect("the demo config is valid");
    let mut exact = base.clone();
    exact.asom.feedback_threshold = 0.0;
    exact.asom.feedback_max_entries = exact.asom.rows * exact.asom.cols;

    println!("| seed | feedback | whole sequence | 30 % simulated | 50 % simulated | fit seconds |");
    println!("|---|---|---|---|---|---|");
    for seed in 1..=3u64 {
        for (name, config) in [("exact", &exact), ("sparse (default)", &base)] {
            let started = Instant::now();
            let model = config.fit(&train, seed, &mut |_| {}).expect("fits");
            let seconds = started.elapsed().as_secs_f64();
            let score = |p: f32| 100.0 * model.evaluate(&test.sequences, p).expect("evaluates").accuracy;
            println!("| {seed} | {name} | {:.2} | {:.2} | {:.2} | {seconds:.1} |", score(0.0), score(0.3), score(0.5));
        }
    }
}
