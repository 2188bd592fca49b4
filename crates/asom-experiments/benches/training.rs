//! Speed of training, step by step, against the arithmetic it needs (issue 21).
//! Rerun with `cargo bench -p asom-experiments --bench training`.

use std::hint::black_box;

use asom_model::map::{by_dimension, squared_distances, squared_distances_by_dim};
use asom_model::rng::Rng;
use criterion::{criterion_group, criterion_main, Criterion};

fn random(n: usize, rng: &mut Rng) -> Vec<f32> {
    (0..n).map(|_| rng.next_f32()).collect()
}

fn benches(c: &mut Criterion) {
    let mut rng = Rng::new(1);
    for (neurons, dim) in [(900usize, 12usize), (900, 24), (900, 36), (900, 60)] {
        let w = random(neurons * dim, &mut rng);
        let x = random(dim, &mut rng);
        let mut out = vec![0.0; neurons];
        c.bench_function(&format!("kernel/squared_distances_{neurons}x{dim}"), |b| {
            b.iter(|| {
                squared_distances(black_box(&w), black_box(&x), &mut out);
                black_box(out[0])
            })
        });
        let by_dim = by_dimension(&w, dim);
        c.bench_function(&format!("kernel/squared_distances_by_dim_{neurons}x{dim}"), |b| {
            b.iter(|| {
                squared_distances_by_dim(black_box(&by_dim), black_box(&x), &mut out);
                black_box(out[0])
            })
        });
    }
}

criterion_group! {
    name = training;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(2));
    targets = benches
}
criterion_main!(training);
