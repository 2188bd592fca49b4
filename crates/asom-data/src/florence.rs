//! Florence 3D Actions (Seidenari et al. 2013): 9 actions, 10 actors, 15 joints in millimetres.
//!
//! One line per frame: `idvideo idactor idcategory` then x y z of 15 joints. A video's lines
//! are contiguous. Positions are converted to metres.

use std::path::Path;

use asom_model::sequence::{Dataset, Frame, LabelledSequence, Sequence};
use asom_model::JointLayout;
use glam::Vec3;

use crate::report::LoadReport;
use crate::LoadError;

/// Category names, ids 1..9 in the order of the dataset's README.
pub const ACTIONS: [&str; 9] =
    ["wave", "drink from a bottle", "answer phone", "clap", "tight lace", "sit down", "stand up", "read watch", "bow"];

/// The world-coordinate file's name in the dataset folder.
pub const FILE: &str = "Florence_dataset_WorldCoordinates_reconstructed.txt";

/// The sequence count the paper reports.
pub const PUBLISHED_COUNT: usize = 215;

struct Row {
    video: u32,
    actor: u32,
    category: u32,
    frame: Frame,
}

fn parse_line(line: &str) -> Result<Row, String> {
    let tokens: Vec<&str> = line.split_whitespace().collect();
    if tokens.len() != 48 {
        return Err(format!("{} columns, expected 48 (3 ids and 15 joints x 3)", tokens.len()));
    }
    let id = |i: usize, what: &str| tokens[i].parse::<u32>().map_err(|_| format!("{what} {:?} is not a whole number", tokens[i]));
    let (video, actor, category) = (id(0, "video id")?, id(1, "actor id")?, id(2, "category id")?);
    if !(1..=ACTIONS.len() as u32).contains(&category) {
        return Err(format!("category {category} is outside 1..={}", ACTIONS.len()));
    }
    let mut values = [0.0f32; 45];
    for (v, t) in values.iter_mut().zip(&tokens[3..]) {
        *v = t.parse::<f32>().map_err(|_| format!("{t:?} is not a number"))?;
        if !v.is_finite() {
            return Err(format!("{t:?} is not finite"));
        }
    }
    let frame = values.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2]) / 1000.0).collect();
    Ok(Row { video, actor, category, frame })
}

/// Parses the whole file's text; `source` names it in issues.
pub fn parse(text: &str, source: &str) -> (Dataset, LoadReport) {
    let mut report = LoadReport { files_read: 1, ..Default::default() };
    let mut sequences: Vec<LabelledSequence> = Vec::new();
    let mut current: Option<(u32, LabelledSequence)> = None;
    let mut bad_videos = std::collections::BTreeSet::new();
    let mut finish = |current: Option<(u32, LabelledSequence)>, report: &mut LoadReport, bad: &std::collections::BTreeSet<u32>| {
        if let Some((video, s)) = current {
            if bad.contains(&video) {
                return;
            }
            if s.sequence.frames.is_empty() {
                report.empty_sequences_excluded += 1;
            } else {
                report.sequences_kept += 1;
                report.frames_kept += s.sequence.frames.len();
                sequences.push(s);
            }
        }
    };
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let row = match parse_line(line) {
            Ok(row) => row,
            Err(what) => {
                // The line's video cannot be trusted: exclude the video it belongs to, if known.
                if let Some((video, _)) = &current {
                    bad_videos.insert(*video);
                }
                report.issue(format!("{source}:{}", i + 1), what);
                continue;
            }
        };
        if current.as_ref().map(|(v, _)| *v) != Some(row.video) {
            finish(current.take(), &mut report, &bad_videos);
            current = Some((
                row.video,
                LabelledSequence {
                    sequence: Sequence { id: format!("florence/video{:03}", row.video), frames: Vec::new() },
                    label: row.category as usize - 1,
                    subject: row.actor,
                },
            ));
        }
        if let Some((_, s)) = &mut current {
            if s.label + 1 != row.category as usize || s.subject != row.actor {
                report.issue(format!("{source}:{}", i + 1), format!("video {} changes actor or category mid-video", row.video));
                bad_videos.insert(row.video);
            }
            if row.frame.iter().all(|p| *p == Vec3::ZERO) {
                report.zero_frames_dropped += 1;
            } else {
                s.sequence.frames.push(row.frame);
            }
        }
    }
    finish(current.take(), &mut report, &bad_videos);
    // The count is of videos excluded; each bad line is in `issues`.
    report.malformed_files_excluded = bad_videos.len();
    let dataset = Dataset {
        name: "florence".into(),
        layout: JointLayout::florence(),
        class_names: ACTIONS.iter().map(|s| s.to_string()).collect(),
        sequences,
    };
    (dataset, report)
}

/// Loads the dataset from its folder (the one holding the world-coordinate file).
pub fn load(root: &Path) -> Result<(Dataset, LoadReport), LoadError> {
    let path = root.join(FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| LoadError::io(&path, e))?;
    Ok(parse(&text, &path.display().to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(video: u32, actor: u32, category: u32, value: f32) -> String {
        let mut s = format!("{video} {actor} {category}");
        for j in 0..45 {
            s.push_str(&format!(" {}", value + j as f32));
        }
        s
    }

    #[test]
    fn videos_group_by_id_in_metres() {
        let text = [line(1, 1, 1, 100.0), line(1, 1, 1, 110.0), line(2, 3, 9, 50.0)].join("\n");
        let (data, report) = parse(&text, "f.txt");
        assert_eq!(data.sequences.len(), 2);
        assert_eq!(data.sequences[0].sequence.frames.len(), 2);
        assert_eq!((data.sequences[1].label, data.sequences[1].subject), (8, 3));
        assert!((data.sequences[0].sequence.frames[0][0].x - 0.1).abs() < 1e-6);
        assert_eq!(report.sequences_kept, 2);
    }

    #[test]
    fn a_malformed_line_excludes_its_video_and_names_the_line() {
        let text = [line(1, 1, 1, 100.0), "1 1 1 2 3".to_string(), line(1, 1, 1, 120.0), line(2, 1, 2, 5.0)].join("\n");
        let (data, report) = parse(&text, "f.txt");
        assert_eq!(data.sequences.len(), 1);
        assert_eq!(report.malformed_files_excluded, 1);
        assert_eq!(report.issues[0].location, "f.txt:2");
        let (_, report) = parse(&line(1, 1, 12, 0.0), "f.txt");
        assert!(report.issues[0].what.contains("category 12"));
    }

    #[test]
    fn zero_frames_drop_and_empty_videos_are_excluded() {
        let text = [line(1, 1, 1, 100.0), format!("2 1 1{}", " 0".repeat(45))].join("\n");
        let (data, report) = parse(&text, "f.txt");
        assert_eq!(data.sequences.len(), 1);
        assert_eq!((report.zero_frames_dropped, report.empty_sequences_excluded), (1, 1));
    }
}
