//! A model reading another sensor's frames: the joints that sensor lacks are stood in for,
//! and the model corrects each stand-in by where its training people had the joint.

use asom_model::layout::JointMapping;
use asom_model::{JointLayout, Vec3};
use asom_synth::{dataset, SynthConfig};

mod common;
use common::small_config;

#[test]
fn stand_ins_corrected_by_the_training_people_land_near_the_true_joints() {
    let data = dataset(&SynthConfig { subjects: 3, repetitions: 1, ..Default::default() });
    let model = small_config().fit(&data, 1, &mut |_| {}).unwrap();
    let kinect = model.preprocessor().layout().clone();
    let florence = JointLayout::florence();
    let to_florence = JointMapping::between(&kinect, &florence).unwrap();
    let tree_only = JointMapping::between(&florence, &kinect).unwrap();
    let corrected = model.mapping_from(&florence).unwrap();
    assert_eq!(corrected.stand_ins(&kinect).collect::<Vec<_>>(), ["hip center", "right hand", "left hand", "right foot", "left foot"]);
    let (mut tree_error, mut corrected_error, mut n) = (0.0f32, 0.0f32, 0);
    let hip_center = kinect.index_of("hip center").unwrap();
    let below = |f: &[Vec3]| f[hip_center].y < (f[kinect.right_hip].y + f[kinect.left_hip].y) / 2.0;
    for frame in data.sequences.iter().flat_map(|s| &s.sequence.frames) {
        let seen = to_florence.apply(frame);
        let (tree, fixed) = (tree_only.apply(&seen), corrected.apply(&seen));
        for j in corrected.stand_ins(&kinect).map(|name| kinect.index_of(name).unwrap()) {
            tree_error += (tree[j] - frame[j]).length();
            corrected_error += (fixed[j] - frame[j]).length();
            n += 1;
        }
        // The hip centre stays on the side of the hip line the training people had it.
        assert_eq!(below(&fixed), below(frame));
    }
    let (tree_error, corrected_error) = (tree_error / n as f32, corrected_error / n as f32);
    assert!(corrected_error < 0.5 * tree_error, "mean stand-in error {corrected_error} m corrected, {tree_error} m by the tree rule alone");
}
