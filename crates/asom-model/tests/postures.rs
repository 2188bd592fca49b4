//! What each neuron pictures: its native weights read back as a skeleton (issue 18's
//! "show what the map imagines").

use asom_model::config::Attention;
use asom_model::PipelineConfig;
use asom_synth::{dataset, SynthConfig};

mod common;
use common::small_config;

fn fit(config: &PipelineConfig) -> (asom_model::Pipeline, asom_model::Dataset) {
    let data = dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    (config.fit(&data, 1, &mut |_| {}).expect("fits"), data)
}

fn squared(a: [f32; 3], b: &[f32]) -> f32 {
    (0..3).map(|i| (a[i] - b[i]) * (a[i] - b[i])).sum()
}

/// The attended joints carry the weights' positions, the single-joint centre sits at the
/// origin, the bones are the layout's between drawn joints, and a frame's winner pictures
/// that frame better than the neurons do on average.
#[test]
fn each_neuron_pictures_the_posture_its_weights_hold() {
    for attention in [Attention::TopK, Attention::All] {
        let mut config = small_config();
        config.preprocess.attention = attention;
        let (model, data) = fit(&config);
        let postures = model.neuron_postures();
        let pre = model.preprocessor();
        let layout = pre.layout();
        let asom = model.asom().expect("an A-SOM model");
        let (weights, dim) = (asom.native_weights(), asom.native_dim());
        let neurons = weights.len() / dim;
        assert_eq!(postures.positions.len(), neurons * postures.joints.len());
        assert!(postures.joints.windows(2).all(|w| w[0] < w[1]), "layout order");
        for (slot, &joint) in pre.selected_joints().iter().enumerate() {
            let drawn = postures.joints.iter().position(|&j| j == joint).expect("every attended joint is drawn");
            for n in [0, neurons / 2, neurons - 1] {
                let p = postures.positions[n * postures.joints.len() + drawn];
                assert_eq!(p, [weights[n * dim + 3 * slot], weights[n * dim + 3 * slot + 1], weights[n * dim + 3 * slot + 2]]);
            }
        }
        if let Some(centre) = layout.centre.single() {
            let drawn = postures.joints.iter().position(|&j| j == centre).expect("a one-joint centre is drawn");
            assert!(postures.positions.iter().skip(drawn).step_by(postures.joints.len()).all(|p| *p == [0.0; 3]), "at the origin");
        }
        let neck: Vec<usize> = layout.neck.joints().iter().filter_map(|j| postures.joints.iter().position(|d| d == j)).collect();
        assert_eq!(postures.neck, neck, "the drawn joints of the neck");
        if attention == Attention::All {
            assert!(!postures.neck.is_empty(), "the neck is drawn");
        }
        for &(child, parent) in &postures.bones {
            assert_eq!(layout.parents[postures.joints[child]], Some(postures.joints[parent]));
        }
        let with_parents_drawn = postures.joints.iter().filter(|&&j| layout.parents[j].is_some_and(|p| postures.joints.contains(&p))).count();
        assert_eq!(postures.bones.len(), with_parents_drawn, "every bone between drawn joints");

        // The postures live in the encoded frames' space: a frame's winner (chosen by native
        // and fed-back activity together, on a barely trained map) pictures it better than
        // neurons do on average.
        let frames = pre.encode(&data.sequences[0].sequence).unwrap();
        let winners = asom.run(&frames, 0, false).winners;
        let error = |n: usize, frame: &[f32]| -> f32 {
            pre.selected_joints()
                .iter()
                .enumerate()
                .map(|(slot, joint)| {
                    let drawn = postures.joints.iter().position(|j| j == joint).unwrap();
                    squared(postures.positions[n * postures.joints.len() + drawn], &frame[3 * slot..3 * slot + 3])
                })
                .sum()
        };
        let (mut winner_error, mut mean_error) = (0.0, 0.0);
        for (frame, &w) in frames.iter().zip(&winners) {
            winner_error += error(w, frame);
            mean_error += (0..neurons).map(|n| error(n, frame)).sum::<f32>() / neurons as f32;
        }
        assert!(winner_error < mean_error, "{attention:?}: winners {winner_error}, any neuron {mean_error}");
    }
}
