//! The loaders on the real datasets in `ASOM_DATA_DIR`: counts and anomalies as the datasets'
//! READMEs document them. Without the data these tests say they were skipped and pass.

mod common;

use asom_data::msr::{self, Coordinates, Subset};
use asom_data::florence;

#[test]
fn msr1_real3d_counts_and_anomalies() {
    let root = require_data!().join("msr-action3d");
    let (data, report) = msr::load(&root, Subset::Msr1, Coordinates::Real3d).unwrap();
    eprintln!("msr1: {} sequences (paper: {:?})", data.sequences.len(), Subset::Msr1.published_count());
    // 290 files of the ten actions; a13_s09_e02 has no tracked frame.
    assert_eq!(report.files_read, 290);
    assert_eq!(data.sequences.len(), 289);
    assert_eq!(report.empty_sequences_excluded, 1);
    assert_eq!(data.class_names.len(), 10);
    assert_eq!(data.class_names[0], "hand clap");
    assert!(!data.class_names.contains(&"tennis swing".to_string()));
    assert!(report.issues.iter().any(|i| i.location.contains("a13_s09_e02")));
}

#[test]
fn msr2_real3d_drops_every_zero_frame() {
    let root = require_data!().join("msr-action3d");
    let (data, report) = msr::load(&root, Subset::Msr2, Coordinates::Real3d).unwrap();
    assert_eq!((report.files_read, data.sequences.len()), (567, 566));
    // The README's count of all-zero frames in the Real3D files.
    assert_eq!(report.zero_frames_dropped, 1113);
    assert_eq!(report.frames_kept, 23_478 - 1113);
    assert_eq!(report.overflow_values_repaired, 0);
    // a13_s09_e03: 196 data frames before 740 zero ones.
    let long = data.sequences.iter().find(|s| s.sequence.id == "a13_s09_e03").unwrap();
    assert_eq!(long.sequence.frames.len(), 196);
    assert_eq!(data.sequences.iter().map(|s| s.subject).max(), Some(10));
}

#[test]
fn msr2_screen_repairs_the_overflow_values() {
    let root = require_data!().join("msr-action3d");
    let (data, report) = msr::load(&root, Subset::Msr2, Coordinates::Screen).unwrap();
    assert_eq!(data.sequences.len(), 566);
    assert_eq!(report.overflow_values_repaired, 85);
    assert_eq!(report.zero_frames_dropped, 432);
    // Back-projected to metres: the subjects stand 2-4 m from the sensor.
    for s in &data.sequences {
        for f in &s.sequence.frames {
            assert!(f.iter().all(|p| p.is_finite() && p.z > 0.5 && p.z < 5.0 && p.x.abs() < 3.0), "{}", s.sequence.id);
        }
    }
}

#[test]
fn the_cvpr12_list_gives_557_sequences() {
    let root = require_data!().join("msr-action3d");
    let (data, report) = msr::load(&root, Subset::Cvpr12, Coordinates::Real3d).unwrap();
    assert_eq!(data.sequences.len(), 557);
    assert_eq!(report.sequences_not_in_subset, 10);
}

#[test]
fn the_literature_action_sets_hold_eight_actions_each() {
    let root = require_data!().join("msr-action3d");
    let mut counts = Vec::new();
    for (subset, first, last) in [(Subset::As1, "horizontal arm wave", "pick up and throw"), (Subset::As2, "high arm wave", "forward kick"), (Subset::As3, "high throw", "pick up and throw")] {
        let (data, _) = msr::load(&root, subset, Coordinates::Real3d).unwrap();
        assert_eq!(data.class_names.len(), 8, "{}", subset.name());
        assert_eq!((data.class_names[0].as_str(), data.class_names[7].as_str()), (first, last), "{}", subset.name());
        assert_eq!(data.name, subset.name());
        counts.push(data.sequences.len());
    }
    eprintln!("AS1 / AS2 / AS3: {counts:?} sequences");
    // Every file of the eight actions but AS1's empty bend a13_s09_e02.
    assert_eq!(counts, vec![225, 231, 226]);
}

#[test]
fn florence_counts() {
    let root = require_data!().join("florence3d");
    let (data, report) = florence::load(&root).unwrap();
    eprintln!("florence: {} sequences (paper: {})", data.sequences.len(), florence::PUBLISHED_COUNT);
    assert_eq!(data.sequences.len(), 215);
    assert_eq!(report.frames_kept, 4016);
    assert!(report.issues.is_empty(), "{:?}", report.issues);
    let per_class: Vec<usize> = (0..9).map(|c| data.sequences.iter().filter(|s| s.label == c).count()).collect();
    assert_eq!(per_class, vec![24, 21, 22, 29, 26, 20, 20, 23, 30]);
    // Millimetres became metres: the sensor distance is 2.2-3.6 m.
    let z = data.sequences[0].sequence.frames[0][0].z;
    assert!((2.0..4.0).contains(&z), "{z}");
}
