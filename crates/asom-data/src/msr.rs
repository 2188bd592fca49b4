//! MSR Action3D (Li, Zhang, Liu 2010): 20 actions, 10 subjects, Kinect v1 skeletons.
//!
//! Files are `aAA_sSS_eEE_skeleton3D.txt` (real-world metres, preferred) or
//! `aAA_sSS_eEE_skeleton.txt` (screen u, v and depth): one line per joint, `x y z c`, 20 lines
//! a frame. All-zero frames (no skeleton tracked) are dropped; the screen files' overflow
//! values (v = 2.147e9 where a joint is off-screen) are repaired from the nearest frame where
//! that joint is valid; screen coordinates are back-projected to metres with the Kinect v1
//! depth camera's intrinsics so both versions live in the same space.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use asom_model::sequence::{Dataset, Frame, LabelledSequence, Sequence};
use asom_model::JointLayout;
use glam::Vec3;

use crate::report::LoadReport;
use crate::LoadError;

/// The standard action names, a01..a20.
pub const ACTIONS: [&str; 20] = [
    "high arm wave", "horizontal arm wave", "hammer", "hand catch", "forward punch", "high throw",
    "draw x", "draw tick", "draw circle", "hand clap", "two hand wave", "side boxing", "bend",
    "forward kick", "side kick", "jogging", "tennis swing", "tennis serve", "golf swing",
    "pick up and throw",
];

/// Which MSR sequences to load.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Subset {
    /// The paper's MSR(1): a10-a16, a18-a20 (ten actions; a17 tennis swing is not in it).
    Msr1,
    /// The paper's MSR(2): all twenty actions.
    Msr2,
    /// All twenty actions, only the 557 sequences of `files_used_in_cvpr12_paper.txt`.
    Cvpr12,
    /// The literature's action sets (Li, Zhang and Liu, "Action recognition based on a bag of
    /// 3D points", CVPR workshops 2010), eight actions each, tested cross-subject: AS1 and AS2
    /// group similar movements, AS3 complex ones. Every sequence of those actions is read.
    As1,
    As2,
    As3,
}

impl Subset {
    pub fn actions(self) -> Vec<u32> {
        match self {
            Subset::Msr1 => vec![10, 11, 12, 13, 14, 15, 16, 18, 19, 20],
            Subset::Msr2 | Subset::Cvpr12 => (1..=20).collect(),
            Subset::As1 => vec![2, 3, 5, 6, 10, 13, 18, 20],
            Subset::As2 => vec![1, 4, 7, 8, 9, 11, 12, 14],
            Subset::As3 => vec![6, 14, 15, 16, 17, 18, 19, 20],
        }
    }

    /// The sequence count the paper (or the literature's list) reports, where one does.
    pub fn published_count(self) -> Option<usize> {
        match self {
            Subset::Msr1 => Some(287),
            Subset::Msr2 => Some(563),
            Subset::Cvpr12 => Some(557),
            Subset::As1 | Subset::As2 | Subset::As3 => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Subset::Msr1 => "msr1",
            Subset::Msr2 => "msr2",
            Subset::Cvpr12 => "msr-cvpr12",
            Subset::As1 => "msr-as1",
            Subset::As2 => "msr-as2",
            Subset::As3 => "msr-as3",
        }
    }
}

/// Which coordinate files to read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Coordinates {
    /// `MSRAction3DSkeletonReal3D/*_skeleton3D.txt`, metres.
    Real3d,
    /// `MSRAction3DSkeleton(20joints)/*_skeleton.txt`, screen pixels and depth.
    Screen,
}

/// Values at or above this are overflow markers, not coordinates.
const OVERFLOW: f32 = 1e8;
/// Kinect v1 depth camera at 320 x 240: focal length in pixels and principal point.
const FOCAL_PX: f32 = 285.63;
const CENTRE_U: f32 = 160.0;
const CENTRE_V: f32 = 120.0;

/// Parses an id like `a13_s09_e02` into (action, subject, repetition).
pub fn parse_id(id: &str) -> Option<(u32, u32, u32)> {
    let mut parts = id.split('_');
    let take = |p: Option<&str>, prefix: char| p?.strip_prefix(prefix)?.parse::<u32>().ok();
    let a = take(parts.next(), 'a')?;
    let s = take(parts.next(), 's')?;
    let e = take(parts.next(), 'e')?;
    ((1..=20).contains(&a) && parts.next().is_none()).then_some((a, s, e))
}

/// Parses one file's text into frames of raw 4-column rows; errors carry the line number.
pub fn parse_rows(text: &str) -> Result<Vec<[f32; 4]>, (usize, String)> {
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let mut row = [0.0f32; 4];
        let mut count = 0;
        for token in line.split_whitespace() {
            if count == 4 {
                return Err((i + 1, "more than 4 numbers".into()));
            }
            row[count] = token.parse::<f32>().map_err(|_| (i + 1, format!("{token:?} is not a number")))?;
            if !row[count].is_finite() {
                return Err((i + 1, format!("{token:?} is not finite")));
            }
            count += 1;
        }
        if count != 4 {
            return Err((i + 1, format!("{count} numbers, expected 4 (x y z c)")));
        }
        rows.push(row);
    }
    Ok(rows)
}

fn to_point(row: [f32; 4], coordinates: Coordinates) -> Vec3 {
    match coordinates {
        Coordinates::Real3d => Vec3::new(row[0], row[1], row[2]),
        Coordinates::Screen => {
            // d is depth in sensor units, about millimetres / 4.
            let z = row[2] * 4.0 / 1000.0;
            Vec3::new((row[0] - CENTRE_U) * z / FOCAL_PX, (CENTRE_V - row[1]) * z / FOCAL_PX, z)
        }
    }
}

/// Turns one file's rows into a cleaned sequence, counting what was dropped or repaired.
pub fn clean_sequence(rows: &[[f32; 4]], coordinates: Coordinates, report: &mut LoadReport) -> Result<Vec<Frame>, String> {
    if rows.len() % 20 != 0 {
        return Err(format!("{} lines is not a whole number of 20-joint frames", rows.len()));
    }
    let mut frames: Vec<Vec<[f32; 4]>> = Vec::new();
    for chunk in rows.chunks_exact(20) {
        if chunk.iter().all(|r| r[0] == 0.0 && r[1] == 0.0 && r[2] == 0.0) {
            report.zero_frames_dropped += 1;
        } else {
            frames.push(chunk.to_vec());
        }
    }
    // Repair overflow values joint by joint from the nearest frame where the joint is valid.
    let bad = |r: &[f32; 4]| r[..3].iter().any(|v| v.abs() >= OVERFLOW);
    for joint in 0..20 {
        let valid: Vec<usize> = (0..frames.len()).filter(|&f| !bad(&frames[f][joint])).collect();
        for f in 0..frames.len() {
            if !bad(&frames[f][joint]) {
                continue;
            }
            let Some(&nearest) = valid.iter().min_by_key(|&&v| v.abs_diff(f)) else {
                return Err(format!("joint {} overflows in every frame", joint + 1));
            };
            frames[f][joint] = frames[nearest][joint];
            report.overflow_values_repaired += 1;
        }
    }
    Ok(frames.iter().map(|f| f.iter().map(|&r| to_point(r, coordinates)).collect()).collect())
}

/// Where the coordinate files of a kind live under the dataset folder.
pub fn folder(root: &Path, coordinates: Coordinates) -> PathBuf {
    match coordinates {
        Coordinates::Real3d => root.join("MSRAction3DSkeletonReal3D"),
        Coordinates::Screen => root.join("MSRAction3DSkeleton(20joints)"),
    }
}

/// Loads a subset of MSR Action3D from its folder (the one holding `MSRAction3DSkeletonReal3D`).
pub fn load(root: &Path, subset: Subset, coordinates: Coordinates) -> Result<(Dataset, LoadReport), LoadError> {
    let dir = folder(root, coordinates);
    let suffix = match coordinates {
        Coordinates::Real3d => "_skeleton3D.txt",
        Coordinates::Screen => "_skeleton.txt",
    };
    let listing = std::fs::read_dir(&dir).map_err(|e| LoadError::io(&dir, e))?;
    let mut files: Vec<(String, PathBuf)> = Vec::new();
    for entry in listing {
        let entry = entry.map_err(|e| LoadError::io(&dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(id) = name.strip_suffix(suffix) {
            files.push((id.to_string(), entry.path()));
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(LoadError::Missing(format!("no *{suffix} files in {}", dir.display())));
    }
    let allowed: Option<BTreeSet<String>> = match subset {
        Subset::Cvpr12 => {
            let list = root.join("files_used_in_cvpr12_paper.txt");
            let text = std::fs::read_to_string(&list).map_err(|e| LoadError::io(&list, e))?;
            Some(text.split_whitespace().map(str::to_string).collect())
        }
        _ => None,
    };
    let actions = subset.actions();
    let mut report = LoadReport::default();
    let mut sequences = Vec::new();
    for (id, path) in files {
        let Some((action, subject, _)) = parse_id(&id) else {
            report.issue(path.display().to_string(), "file name is not aAA_sSS_eEE; skipped");
            continue;
        };
        let label = match actions.iter().position(|&a| a == action) {
            Some(label) if allowed.as_ref().is_none_or(|set| set.contains(&id)) => label,
            _ => {
                report.sequences_not_in_subset += 1;
                continue;
            }
        };
        report.files_read += 1;
        let text = std::fs::read_to_string(&path).map_err(|e| LoadError::io(&path, e))?;
        let rows = match parse_rows(&text) {
            Ok(rows) => rows,
            Err((line, what)) => {
                report.malformed_files_excluded += 1;
                report.issue(format!("{}:{line}", path.display()), what);
                continue;
            }
        };
        match clean_sequence(&rows, coordinates, &mut report) {
            Ok(frames) if frames.is_empty() => {
                report.empty_sequences_excluded += 1;
                report.issue(path.display().to_string(), "no tracked skeleton in any frame; excluded");
            }
            Ok(frames) => {
                report.sequences_kept += 1;
                report.frames_kept += frames.len();
                sequences.push(LabelledSequence { sequence: Sequence { id, frames }, label, subject });
            }
            Err(what) => {
                report.malformed_files_excluded += 1;
                report.issue(path.display().to_string(), what);
            }
        }
    }
    let dataset = Dataset {
        name: subset.name().into(),
        layout: JointLayout::kinect_v1(),
        class_names: actions.iter().map(|&a| ACTIONS[a as usize - 1].to_string()).collect(),
        sequences,
    };
    Ok((dataset, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame_rows(value: f32) -> Vec<[f32; 4]> {
        (0..20).map(|j| [value + j as f32 * 0.01, 0.5, 2.5, 1.0]).collect()
    }

    #[test]
    fn ids_parse_and_foreign_names_do_not() {
        assert_eq!(parse_id("a13_s09_e02"), Some((13, 9, 2)));
        assert_eq!(parse_id("a21_s01_e01"), None);
        assert_eq!(parse_id("b01_s01_e01"), None);
        assert_eq!(parse_id("a01_s01_e01_x"), None);
    }

    #[test]
    fn malformed_lines_report_their_line_number() {
        assert_eq!(parse_rows("1 2 3 4\n1 2 x 4\n").unwrap_err().0, 2);
        assert!(parse_rows("1 2 3\n").unwrap_err().1.contains("3 numbers"));
        assert!(parse_rows("1 2 3 4 5\n").unwrap_err().1.contains("more than 4"));
        assert!(parse_rows("1 2 nan 4\n").is_err());
        // CRLF line endings and leading spaces, as in the screen files.
        assert_eq!(parse_rows("  1.2000000e+002  8.0e+001  6.69e+002  1.0e+000\r\n").unwrap().len(), 1);
    }

    #[test]
    fn zero_frames_are_dropped_and_counted() {
        let mut rows = frame_rows(0.0);
        rows.iter_mut().for_each(|r| *r = [0.0, 0.0, 0.0, 0.0]);
        rows.extend(frame_rows(0.2));
        rows.extend(vec![[0.0; 4]; 20]);
        let mut report = LoadReport::default();
        let frames = clean_sequence(&rows, Coordinates::Real3d, &mut report).unwrap();
        assert_eq!(frames.len(), 1);
        assert_eq!(report.zero_frames_dropped, 2);
    }

    #[test]
    fn overflow_values_are_repaired_from_the_nearest_valid_frame() {
        let mut rows = frame_rows(0.1);
        rows.extend(frame_rows(0.2));
        rows.extend(frame_rows(0.3));
        rows[20 + 5][1] = 2.14748e9;
        let mut report = LoadReport::default();
        let frames = clean_sequence(&rows, Coordinates::Real3d, &mut report).unwrap();
        assert_eq!(report.overflow_values_repaired, 1);
        assert_eq!(frames[1][5], frames[0][5]);
        // A joint that overflows everywhere cannot be repaired.
        let mut all = frame_rows(0.1);
        all[3][1] = 2.14748e9;
        assert!(clean_sequence(&all, Coordinates::Real3d, &mut LoadReport::default()).is_err());
    }

    #[test]
    fn a_partial_frame_is_an_error() {
        let rows = frame_rows(0.1)[..19].to_vec();
        assert!(clean_sequence(&rows, Coordinates::Real3d, &mut LoadReport::default()).unwrap_err().contains("19 lines"));
    }

    #[test]
    fn screen_coordinates_back_project_to_metres() {
        // The image centre at depth 625 units (2.5 m) is straight ahead.
        let p = to_point([160.0, 120.0, 625.0, 1.0], Coordinates::Screen);
        assert!((p - Vec3::new(0.0, 0.0, 2.5)).length() < 1e-6);
        // 28.563 pixels to the right at 2.5 m is 0.25 m.
        let q = to_point([160.0 + 28.563, 120.0, 625.0, 1.0], Coordinates::Screen);
        assert!((q.x - 0.25).abs() < 1e-4 && q.y.abs() < 1e-6);
    }
}
