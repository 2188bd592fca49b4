//! Work spread over the machine's cores: one queue, results in item order.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use asom_model::metrics::Evaluation;
use asom_model::{LabelledSequence, Pipeline};

use crate::error::{ExperimentError, Result};

/// Runs `f` over `items` on every core (each thread takes the next item when it is done),
/// results in item order.
pub fn map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(items.len().max(1));
    let next = AtomicUsize::new(0);
    let mut results: Vec<Option<R>> = (0..items.len()).map(|_| None).collect();
    let slots: Vec<Mutex<&mut Option<R>>> = results.iter_mut().map(Mutex::new).collect();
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

/// (truth, prediction) of every sequence with `fraction` of it simulated, in order, spread
/// over the machine's cores.
pub fn decide(pipeline: &Pipeline, sequences: &[LabelledSequence], fraction: f32) -> Result<Vec<(usize, usize)>> {
    decide_each(sequences, |s| pipeline.decide(std::slice::from_ref(s), fraction))
}

/// [`decide`], its prefix twin (`Pipeline::decide_prefix_only`) and the two's scores
/// averaged, in one pass that reads the simulation and the twin once each
/// (`Pipeline::decide_simulated_and_twin`), spread over the cores as [`decide`].
pub fn decide_simulated_and_twin(pipeline: &Pipeline, sequences: &[LabelledSequence], fraction: f32) -> Result<[Vec<(usize, usize)>; 3]> {
    let each = decide_each(sequences, |s| pipeline.decide_simulated_and_twin(std::slice::from_ref(s), fraction))?;
    let mut readings: [Vec<(usize, usize)>; 3] = Default::default();
    for three in each {
        for (reading, decision) in readings.iter_mut().zip(three) {
            reading.push(decision);
        }
    }
    Ok(readings)
}

fn decide_each<D: Send>(
    sequences: &[LabelledSequence],
    decide_one: impl Fn(&LabelledSequence) -> Result<Vec<D>, asom_model::ModelError> + Sync,
) -> Result<Vec<D>> {
    let decisions = map(sequences, decide_one);
    let mut out = Vec::with_capacity(sequences.len());
    for (s, d) in sequences.iter().zip(decisions) {
        out.extend(d.map_err(ExperimentError::model(format!("predicting test sequence {}", s.sequence.id)))?);
    }
    Ok(out)
}

/// Scores a pipeline on every sequence, spread over the machine's cores.
pub fn evaluate(pipeline: &Pipeline, sequences: &[LabelledSequence], fraction: f32) -> Result<Evaluation> {
    let decisions = decide(pipeline, sequences, fraction)?;
    Ok(Evaluation::from_decisions(pipeline.class_names(), &decisions, fraction))
}
