//! Frames as JSON Lines on stdin, for capture programs that would rather print than link
//! iceoryx2. One object per line:
//!
//! ```json
//! {"stream": 1, "layout": "kinect-v1", "joints": [[0.1, 0.2, 2.5], ...], "start": true}
//! ```
//!
//! `stream`, `layout` (a built-in name, a layout file's `.toml` path, a name registered with
//! `--layout FILE`, or a layout id)
//! and `joints` (metres, the layout's order) are required; `start`, `end` (booleans),
//! `sequence` (else counted per stream), `body`, `label` (ground truth, for scoring only: the
//! class index in the model's list, or its name when the ingest was given the model's classes),
//! `confidence` (one per joint) and `time_ns` (capture time, else the time the line was read;
//! with `--paced` the ingest sends each line at its `time_ns`) are optional.

use std::collections::HashMap;

use asom_model::JointLayout;
use asom_proto::{SkeletonFrame, MAX_JOINTS};
use serde::Deserialize;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Line {
    stream: u64,
    layout: LayoutField,
    joints: Vec<[f32; 3]>,
    #[serde(default)]
    start: bool,
    #[serde(default)]
    end: bool,
    sequence: Option<u64>,
    #[serde(default)]
    body: u32,
    label: Option<LabelField>,
    confidence: Option<Vec<f32>>,
    time_ns: Option<u64>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum LayoutField {
    Name(String),
    Id(u32),
}

#[derive(Deserialize)]
#[serde(untagged)]
enum LabelField {
    Index(i32),
    Name(String),
}

/// `--paced`: when each line is due, from its `time_ns` relative to the first line's.
#[derive(Default)]
pub struct Pace {
    first_ns: Option<u64>,
}

impl Pace {
    /// How long to wait before sending a line stamped `time_ns`, `elapsed` after the first
    /// line went out (`None`: it is due; a stamp earlier than the first line's is due at once).
    pub fn wait(&mut self, time_ns: u64, elapsed: std::time::Duration) -> Option<std::time::Duration> {
        let first = *self.first_ns.get_or_insert(time_ns);
        std::time::Duration::from_nanos(time_ns.saturating_sub(first)).checked_sub(elapsed).filter(|w| !w.is_zero())
    }
}

/// Turns lines into frames, numbering frames of streams that do not number their own.
pub struct LineParser {
    layouts: Vec<JointLayout>,
    /// The model's class names, when known: `label` may then name the class.
    classes: Option<Vec<String>>,
    next_sequence: HashMap<u64, u64>,
}

impl Default for LineParser {
    fn default() -> Self {
        Self::new(Vec::new(), None)
    }
}

impl LineParser {
    /// A parser that knows the built-in layouts and `extra` ones, and the model's `classes`.
    pub fn new(extra: Vec<JointLayout>, classes: Option<Vec<String>>) -> Self {
        let mut layouts = asom_model::layout::builtin_layouts();
        layouts.extend(extra);
        LineParser { layouts, classes, next_sequence: HashMap::new() }
    }

    /// The layout a line names: a known one by name or id, or a layout file's path (read once,
    /// then known by its path and its name).
    fn layout(&mut self, field: &LayoutField) -> Result<&JointLayout, String> {
        let known = |layouts: &[JointLayout]| layouts.iter().map(|l| l.name.as_str()).collect::<Vec<_>>().join(", ");
        let index = match field {
            LayoutField::Name(n) => match self.layouts.iter().position(|l| l.name == *n) {
                Some(i) => i,
                None if n.ends_with(".toml") => {
                    let layout = asom_data::layouts::resolve(n, None).map_err(|e| e.to_string())?;
                    let mut by_path = layout.clone();
                    by_path.name = n.clone();
                    self.layouts.extend([by_path, layout]);
                    self.layouts.len() - 2
                }
                None => return Err(format!("unknown layout {n:?} (known: {}; a layout file is named by its .toml path or registered with --layout FILE)", known(&self.layouts))),
            },
            LayoutField::Id(i) => self.layouts.iter().position(|l| l.id == *i).ok_or_else(|| {
                format!("unknown layout id {i} (known: {}; a layout file is registered with --layout FILE)", known(&self.layouts))
            })?,
        };
        Ok(&self.layouts[index])
    }

    fn label(&self, field: Option<&LabelField>) -> Result<i32, String> {
        match (field, &self.classes) {
            (None, _) => Ok(-1),
            (Some(LabelField::Index(i)), _) => Ok(*i),
            (Some(LabelField::Name(name)), Some(classes)) => classes
                .iter()
                .position(|c| c == name)
                .map(|i| i as i32)
                .ok_or_else(|| format!("label {name:?} is not one of the model's classes ({})", classes.join(", "))),
            (Some(LabelField::Name(name)), None) => Err(format!(
                "label {name:?} is a name: give the ingest the model (--classes-from MODEL) to turn names into class indices, or send the index"
            )),
        }
    }

    /// Parses one line (`line_number` from 1, for the error message). The frame is validated:
    /// what the recognizer would reject is refused here, with the line named. Also returns the
    /// line's `time_ns`, if it had one.
    pub fn parse(&mut self, line: &str, line_number: usize, source_id: u64, now_ns: u64) -> Result<(SkeletonFrame, Option<u64>), String> {
        let at = |what: String| format!("stdin line {line_number}: {what}");
        let parsed: Line = serde_json::from_str(line).map_err(|e| at(e.to_string()))?;
        let layout = self.layout(&parsed.layout).map_err(at)?;
        if parsed.joints.len() > MAX_JOINTS {
            return Err(at(format!("{} joints, a frame holds at most {MAX_JOINTS}", parsed.joints.len())));
        }
        if parsed.joints.len() != layout.joint_count() {
            return Err(at(format!("{} joints, layout {} has {}", parsed.joints.len(), layout.name, layout.joint_count())));
        }
        let layout_id = layout.id;
        let true_label = self.label(parsed.label.as_ref()).map_err(at)?;
        let counter = self.next_sequence.entry(parsed.stream).or_insert(0);
        let sequence = parsed.sequence.unwrap_or(*counter);
        *counter = sequence + 1;
        let mut frame = SkeletonFrame::of_layout(parsed.stream, sequence, layout_id, parsed.joints.len() as u32);
        frame.positions[..parsed.joints.len()].copy_from_slice(&parsed.joints);
        if let Some(c) = &parsed.confidence {
            if c.len() != parsed.joints.len() {
                return Err(at(format!("{} confidences for {} joints", c.len(), parsed.joints.len())));
            }
            frame.confidence[..c.len()].copy_from_slice(c);
        }
        frame.flags = if parsed.start { SkeletonFrame::START } else { 0 } | if parsed.end { SkeletonFrame::END } else { 0 };
        frame.body_id = parsed.body;
        frame.true_label = true_label;
        frame.capture_time_ns = parsed.time_ns.unwrap_or(now_ns);
        frame.source_id = source_id;
        frame.validate().map_err(|e| at(e.to_string()))?;
        Ok((frame, parsed.time_ns))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn joints(n: usize) -> String {
        let j: Vec<String> = (0..n).map(|i| format!("[{}, 0.5, 2.0]", i as f32 * 0.1)).collect();
        format!("[{}]", j.join(","))
    }

    #[test]
    fn lines_become_numbered_frames() {
        let mut p = LineParser::default();
        let (a, _) = p.parse(&format!(r#"{{"stream": 4, "layout": "kinect-v1", "joints": {}, "start": true, "label": 2}}"#, joints(20)), 1, 9, 100).unwrap();
        let (b, _) = p.parse(&format!(r#"{{"stream": 4, "layout": 1, "joints": {}, "end": true, "time_ns": 5}}"#, joints(20)), 2, 9, 200).unwrap();
        assert_eq!((a.sequence, b.sequence), (0, 1));
        assert!(a.is_start() && !a.is_end() && b.is_end());
        assert_eq!((a.true_label, b.true_label), (2, -1));
        assert_eq!((a.capture_time_ns, b.capture_time_ns), (100, 5));
        assert_eq!(a.positions[3], [0.3, 0.5, 2.0]);
        assert_eq!(a.source_id, 9);
    }

    #[test]
    fn bad_lines_name_the_line_and_the_problem() {
        let mut p = LineParser::default();
        let cases = [
            ("not json".to_string(), "line 7"),
            (format!(r#"{{"stream": 1, "layout": "kinect-v9", "joints": {}}}"#, joints(20)), "unknown layout"),
            (format!(r#"{{"stream": 1, "layout": "kinect-v1", "joints": {}}}"#, joints(19)), "19 joints, layout kinect-v1 has 20"),
            (format!(r#"{{"stream": 1, "layout": "kinect-v1", "joints": {}, "label": "wave"}}"#, joints(20)), "--classes-from"),
            (r#"{"stream": 1, "layout": "kinect-v1", "joints": [[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#.to_string(), "lost the body"),
            (format!(r#"{{"stream": 1, "layout": "kinect-v1", "joints": {}}}"#, joints(71)), "at most 70"),
            (format!(r#"{{"stream": 1, "layout": "kinect-v1", "joints": {}, "colour": 1}}"#, joints(20)), "unknown field"),
            (format!(r#"{{"stream": 1, "layout": "kinect-v1", "joints": {}, "confidence": [1.0]}}"#, joints(20)), "confidences"),
            (r#"{"stream": -1, "layout": "kinect-v1", "joints": []}"#.to_string(), "line 7"),
        ];
        for (line, expected) in cases {
            let err = p.parse(&line, 7, 1, 0).unwrap_err();
            assert!(err.contains("stdin line 7") && err.contains(expected), "{line} -> {err}");
        }
    }

    #[test]
    fn paced_lines_are_due_at_their_recorded_offsets() {
        use std::time::Duration;
        let mut pace = Pace::default();
        let ms = Duration::from_millis;
        assert_eq!(pace.wait(5_000_000_000, ms(0)), None, "the first line goes at once");
        assert_eq!(pace.wait(5_033_000_000, ms(10)), Some(ms(23)));
        assert_eq!(pace.wait(5_066_000_000, ms(70)), None, "late: at once, no catching up by skipping");
        assert_eq!(pace.wait(4_000_000_000, ms(80)), None, "a stamp before the first: at once");
    }

    #[test]
    fn user_layouts_and_label_names_are_read_when_the_ingest_knows_them() {
        let text = asom_model::layout::builtin_files().find(|(f, _)| *f == "florence.toml").unwrap().1;
        let mine = JointLayout::from_toml(&text.replace("id = 5\n", "").replace("name = \"florence\"", "name = \"mine\"").replace("\"head\"", "\"skull\""), "mine.toml").unwrap();
        let mut p = LineParser::new(vec![mine.clone()], Some(vec!["bow".into(), "wave".into()]));
        let line = format!(r#"{{"stream": 2, "layout": "mine", "joints": {}, "label": "wave", "time_ns": 77}}"#, joints(15));
        let (frame, time) = p.parse(&line, 1, 9, 100).unwrap();
        assert_eq!((frame.layout_id, frame.joint_count, frame.true_label, time), (mine.id, 15, 1, Some(77)));
        let by_id = format!(r#"{{"stream": 2, "layout": {}, "joints": {}}}"#, mine.id, joints(15));
        assert_eq!(p.parse(&by_id, 2, 9, 100).unwrap().0.layout_id, mine.id);
        let dir = std::env::temp_dir().join(format!("asom-jsonl-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("mine.toml");
        std::fs::write(&file, text.replace("id = 5\n", "").replace("name = \"florence\"", "name = \"mine\"").replace("\"head\"", "\"skull\"")).unwrap();
        let by_path = format!(r#"{{"stream": 3, "layout": {:?}, "joints": {}}}"#, file.display().to_string(), joints(15));
        let mut fresh = LineParser::default();
        assert_eq!(fresh.parse(&by_path, 1, 9, 100).unwrap().0.layout_id, mine.id);
        assert_eq!(fresh.parse(&by_path, 2, 9, 100).unwrap().0.layout_id, mine.id, "read once, then known");
        std::fs::remove_dir_all(&dir).ok();
        let err = p.parse(&line.replace("wave", "jump"), 3, 9, 100).unwrap_err();
        assert!(err.contains("\"jump\" is not one of the model's classes (bow, wave)"), "{err}");
    }
}
