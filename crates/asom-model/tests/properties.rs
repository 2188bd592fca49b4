//! Property tests of the layers: resampling, the ego-centred transform, SOM training.

use asom_model::config::{Attention, PreprocessConfig, SomDistance};
use asom_model::map::Grid;
use asom_model::ordered::resample;
use asom_model::preprocess::Preprocessor;
use asom_model::rng::Rng;
use asom_model::som::{Som, SomScratch};
use asom_model::{JointLayout, Sequence};
use glam::{EulerRot, Quat, Vec3};
use proptest::prelude::*;

/// Arc-length position of a point on a path whose x strictly increases (found by its x).
fn arc_position(path: &[[f32; 2]], p: [f32; 2]) -> f64 {
    let mut walked = 0.0f64;
    for w in path.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = (((b[0] - a[0]) as f64).powi(2) + ((b[1] - a[1]) as f64).powi(2)).sqrt();
        if (p[0] as f64) <= b[0] as f64 + 1e-6 {
            let t = ((p[0] - a[0]) as f64 / (b[0] - a[0]) as f64).clamp(0.0, 1.0);
            return walked + t * len;
        }
        walked += len;
    }
    walked
}

proptest! {
    #[test]
    fn resampling_gives_k_equally_spaced_points_and_keeps_the_ends(
        steps in prop::collection::vec((0.5f32..5.0, -10.0f32..10.0), 1..30),
        k in 2usize..80,
    ) {
        let mut path = vec![[0.0f32, 0.0]];
        for (dx, y) in steps {
            let last = path[path.len() - 1];
            path.push([last[0] + dx, y]);
        }
        let out = resample(&path, k);
        prop_assert_eq!(out.len(), k);
        prop_assert_eq!(out[0], path[0]);
        prop_assert_eq!(out[k - 1], path[path.len() - 1]);
        let total = arc_position(&path, path[path.len() - 1]);
        let step = total / (k - 1) as f64;
        for (i, p) in out.iter().enumerate() {
            let at = arc_position(&path, *p);
            prop_assert!((at - step * i as f64).abs() < 1e-3 * total.max(1.0), "point {} at {} not {}", i, at, step * i as f64);
        }
    }

    #[test]
    fn resampling_any_path_keeps_count_and_ends(
        points in prop::collection::vec((0.0f32..30.0, 0.0f32..30.0), 1..40),
        k in 2usize..60,
    ) {
        let path: Vec<[f32; 2]> = points.iter().map(|&(x, y)| [x, y]).collect();
        let out = resample(&path, k);
        prop_assert_eq!(out.len(), k);
        prop_assert_eq!(out[0], path[0]);
        prop_assert_eq!(out[k - 1], path[path.len() - 1]);
    }
}

/// An upright Kinect v1 body with random limb positions around it.
fn random_body(rng: &mut Rng) -> Vec<Vec3> {
    let layout = JointLayout::kinect_v1();
    let mut body: Vec<Vec3> = (0..20)
        .map(|_| Vec3::new(rng.uniform(-0.8, 0.8) as f32, rng.uniform(-0.9, 0.7) as f32, rng.uniform(-0.4, 0.4) as f32))
        .collect();
    body[layout.centre.single().unwrap()] = Vec3::ZERO;
    body[layout.right_hip] = Vec3::new(-0.1, -0.05, 0.0);
    body[layout.left_hip] = Vec3::new(0.1, -0.05, 0.0);
    body[layout.neck.single().unwrap()] = Vec3::new(0.0, 0.48, 0.02);
    body
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn the_transform_is_invariant_to_a_rigid_motion_of_the_body(
        seed in any::<u64>(),
        (yaw, pitch, roll) in (-3.1f32..3.1, -1.5f32..1.5, -3.1f32..3.1),
        (tx, ty, tz) in (-5.0f32..5.0, -5.0f32..5.0, -5.0f32..5.0),
    ) {
        let mut rng = Rng::new(seed);
        let frames: Vec<Vec<Vec3>> = (0..3).map(|_| random_body(&mut rng)).collect();
        let motion = Quat::from_euler(EulerRot::YXZ, yaw, pitch, roll);
        let moved: Vec<Vec<Vec3>> = frames
            .iter()
            .map(|f| f.iter().map(|&p| motion * p + Vec3::new(tx, ty, tz)).collect())
            .collect();
        let config = PreprocessConfig { attention: Attention::All, ..Default::default() };
        let layout = JointLayout::kinect_v1();
        let original = Sequence { id: "original".into(), frames };
        let pre = Preprocessor::fit(&config, &layout, &[&original]).unwrap();
        let a = pre.encode(&original).unwrap();
        let b = pre.encode(&Sequence { id: "moved".into(), frames: moved }).unwrap();
        for (fa, fb) in a.iter().zip(&b) {
            for (x, y) in fa.iter().zip(fb) {
                // Units are thousandths of a body length; f32 rounding of a 5 m offset is ~0.05.
                prop_assert!((x - y).abs() < 0.2, "{} vs {}", x, y);
            }
        }
    }

    #[test]
    fn som_training_lowers_the_quantization_error_on_clustered_data(seed in any::<u64>()) {
        let mut rng = Rng::new(seed);
        let centres: Vec<Vec<f32>> = (0..5).map(|_| (0..4).map(|_| rng.uniform(-50.0, 50.0) as f32).collect()).collect();
        let data: Vec<Vec<f32>> = (0..200)
            .map(|i| centres[i % 5].iter().map(|c| c + rng.normal() as f32).collect())
            .collect();
        let mut som = Som::new(Grid::new(6, 6), 4, 1e3, 10.0, SomDistance::SquaredEuclidean, &mut rng);
        let before = som.quantization_error(&data);
        let mut scratch = SomScratch::default();
        let (mut alpha, mut rho) = (0.5f32, 3.0f32);
        for _ in 0..5 {
            for x in &data {
                som.train_step(x, alpha, rho, &mut scratch);
            }
            alpha *= 0.7;
            rho = (rho * 0.7).max(0.5);
        }
        let after = som.quantization_error(&data);
        prop_assert!(after < 0.2 * before, "quantization error {} -> {}", before, after);
        // Every cluster is within a few noise widths of some neuron.
        prop_assert!(after < 4.0, "quantization error {}", after);
    }
}
