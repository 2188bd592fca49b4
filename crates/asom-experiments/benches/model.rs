//! Speed of the model at the paper's sizes: A-SOM 30 x 30 with 12 native dimensions (4
//! attention joints) plus 900 external ones, SOM layer 40 x 40. Figures go to
//! docs/performance.md; rerun with
//! `ASOM_DATA_DIR=$PWD/../shared/data cargo bench -p asom-experiments --bench model`.

use std::hint::black_box;

use asom_data::msr::{self, Coordinates, Subset};
use asom_data::synth::{dataset, SynthConfig};
use asom_model::asom::Asom;
use asom_model::config::PipelineConfig;
use asom_model::{Dataset, Pipeline};
use criterion::{criterion_group, criterion_main, Criterion};

/// The paper's MSR(1) (Real3D) when `ASOM_DATA_DIR` holds it, else synthetic actions.
fn benchmark_data() -> Dataset {
    let workspace = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    match asom_data::data_dir_from_env(&workspace) {
        Some(dir) => {
            let (data, _) = msr::load(&dir.join("msr-action3d"), Subset::Msr1, Coordinates::Real3d).expect("MSR(1) loads");
            eprintln!("benchmark data: MSR(1) Real3D, {} sequences", data.sequences.len());
            data
        }
        None => {
            eprintln!("benchmark data: synthetic actions (set ASOM_DATA_DIR for MSR(1))");
            dataset(&SynthConfig { subjects: 4, repetitions: 2, ..Default::default() })
        }
    }
}

/// A pipeline at the paper's sizes (defaults: Table 1, top-4 attention = 12 native dims),
/// trained briefly so that its activity is as peaked (and its feedback as sparse) as a
/// trained map's.
fn trained() -> (Pipeline, Dataset) {
    let data = benchmark_data();
    let mut config = PipelineConfig::default();
    config.asom.epochs = 8;
    config.som.epochs = 20;
    let pipeline = config.fit(&data, 1, &mut |_| {}).expect("the data fits");
    (pipeline, data)
}

fn benches(c: &mut Criterion) {
    let (pipeline, data) = trained();
    let asom: &Asom = pipeline.asom().expect("A-SOM architecture");
    assert_eq!(asom.native_dim(), 12);
    let frames: Vec<Vec<f32>> = data
        .sequences
        .iter()
        .flat_map(|s| pipeline.preprocessor().encode(&s.sequence).expect("encodes"))
        .collect();

    // How sparse the fed-back activity is, for the record.
    let mut state = asom.start();
    let mut active = 0usize;
    for x in &frames {
        asom.observe(&mut state, x);
        active += state.feedback.len();
    }
    eprintln!("mean fed-back entries per step: {:.1} of 900", active as f64 / frames.len() as f64);

    c.bench_function("asom/inference_step", |b| {
        let mut state = asom.start();
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % frames.len();
            black_box(asom.observe(&mut state, &frames[i]))
        })
    });
    c.bench_function("asom/simulation_step", |b| {
        let mut state = asom.start();
        let mut i = 0;
        b.iter(|| {
            // Keep the trajectory anchored: observe one frame, imagine one.
            i = (i + 1) % frames.len();
            asom.observe(&mut state, &frames[i]);
            black_box(asom.imagine(&mut state))
        })
    });
    c.bench_function("asom/training_step", |b| {
        let mut training = asom.clone();
        let mut state = training.start();
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % frames.len();
            black_box(training.train_step(&mut state, &frames[i], 0.01, 1.0, 0.35))
        })
    });

    let sequence = data.sequences.iter().map(|s| &s.sequence).find(|s| s.frames.len() >= 40).expect("a long sequence");
    let forty = asom_model::Sequence { id: "forty".into(), frames: sequence.frames[..40].to_vec() };
    c.bench_function("pipeline/recognise_40_frames", |b| b.iter(|| black_box(pipeline.recognise(&forty).expect("recognises"))));
    c.bench_function("pipeline/predict_40_frames_half_simulated", |b| {
        b.iter(|| black_box(pipeline.predict_with_simulated_fraction(&forty, 0.5).expect("predicts")))
    });

    let bytes = pipeline.to_bytes().expect("encodes");
    eprintln!("model file: {} bytes", bytes.len());
    c.bench_function("model_file/load", |b| b.iter(|| black_box(Pipeline::from_bytes(&bytes).expect("loads"))));
    c.bench_function("model_file/save", |b| b.iter(|| black_box(pipeline.to_bytes().expect("encodes"))));
}

criterion_group! {
    name = model;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = benches
}
criterion_main!(model);
