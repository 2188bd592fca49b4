//! Frames as JSON Lines on stdin, for capture programs that would rather print than link
//! iceoryx2. One object per line:
//!
//! ```json
//! {"stream": 1, "layout": "kinect-v1", "joints": [[0.1, 0.2, 2.5], ...], "start": true}
//! ```
//!
//! `stream`, `layout` (a name or a layout id) and `joints` (metres, the layout's order) are
//! required; `start`, `end` (booleans), `sequence` (else counted per stream), `body`,
//! `label` (ground truth, for scoring only), `confidence` (one per joint) and `time_ns`
//! (capture time, else the time the line was read) are optional.

use std::collections::HashMap;

use asom_proto::{LayoutId, SkeletonFrame, MAX_JOINTS};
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
    label: Option<i32>,
    confidence: Option<Vec<f32>>,
    time_ns: Option<u64>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum LayoutField {
    Name(String),
    Id(u32),
}

/// Turns lines into frames, numbering frames of streams that do not number their own.
#[derive(Default)]
pub struct LineParser {
    next_sequence: HashMap<u64, u64>,
}

impl LineParser {
    /// Parses one line (`line_number` from 1, for the error message). The frame is validated:
    /// what the recognizer would reject is refused here, with the line named.
    pub fn parse(&mut self, line: &str, line_number: usize, source_id: u64, now_ns: u64) -> Result<SkeletonFrame, String> {
        let at = |what: String| format!("stdin line {line_number}: {what}");
        let parsed: Line = serde_json::from_str(line).map_err(|e| at(e.to_string()))?;
        let layout = match &parsed.layout {
            LayoutField::Name(n) => LayoutId::from_name(n).ok_or_else(|| at(format!("unknown layout {n:?}")))?,
            LayoutField::Id(i) => LayoutId::from_u32(*i).ok_or_else(|| at(format!("unknown layout id {i}")))?,
        };
        if parsed.joints.len() > MAX_JOINTS {
            return Err(at(format!("{} joints, a frame holds at most {MAX_JOINTS}", parsed.joints.len())));
        }
        let counter = self.next_sequence.entry(parsed.stream).or_insert(0);
        let sequence = parsed.sequence.unwrap_or(*counter);
        *counter = sequence + 1;
        let mut frame = SkeletonFrame::new(parsed.stream, sequence, layout);
        frame.joint_count = parsed.joints.len() as u32;
        frame.positions[..parsed.joints.len()].copy_from_slice(&parsed.joints);
        if let Some(c) = &parsed.confidence {
            if c.len() != parsed.joints.len() {
                return Err(at(format!("{} confidences for {} joints", c.len(), parsed.joints.len())));
            }
            frame.confidence[..c.len()].copy_from_slice(c);
        }
        frame.flags = if parsed.start { SkeletonFrame::START } else { 0 } | if parsed.end { SkeletonFrame::END } else { 0 };
        frame.body_id = parsed.body;
        frame.true_label = parsed.label.unwrap_or(-1);
        frame.capture_time_ns = parsed.time_ns.unwrap_or(now_ns);
        frame.source_id = source_id;
        frame.validate().map_err(|e| at(e.to_string()))?;
        Ok(frame)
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
        let a = p.parse(&format!(r#"{{"stream": 4, "layout": "kinect-v1", "joints": {}, "start": true, "label": 2}}"#, joints(20)), 1, 9, 100).unwrap();
        let b = p.parse(&format!(r#"{{"stream": 4, "layout": 1, "joints": {}, "end": true, "time_ns": 5}}"#, joints(20)), 2, 9, 200).unwrap();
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
            (format!(r#"{{"stream": 1, "layout": "kinect-v1", "joints": {}}}"#, joints(19)), "joints"),
            (format!(r#"{{"stream": 1, "layout": "kinect-v1", "joints": {}}}"#, joints(40)), "at most 33"),
            (format!(r#"{{"stream": 1, "layout": "kinect-v1", "joints": {}, "colour": 1}}"#, joints(20)), "unknown field"),
            (format!(r#"{{"stream": 1, "layout": "kinect-v1", "joints": {}, "confidence": [1.0]}}"#, joints(20)), "confidences"),
            (r#"{"stream": -1, "layout": "kinect-v1", "joints": []}"#.to_string(), "line 7"),
        ];
        for (line, expected) in cases {
            let err = p.parse(&line, 7, 1, 0).unwrap_err();
            assert!(err.contains("stdin line 7") && err.contains(expected), "{line} -> {err}");
        }
    }
}
