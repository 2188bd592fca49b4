//! The generic format for users' own recordings: one frame per row, in CSV or JSON Lines.
//!
//! Every row names its sequence, label, subject and joint layout; rows of a sequence appear
//! in frame order (sequences may interleave). Positions are metres in any right-handed
//! camera space with y up. See docs/data-formats.md.
//!
//! JSON Lines: `{"sequence": "rec-01", "label": "wave", "subject": 3, "layout": "kinect-v1",
//! "joints": [[x, y, z], ...]}`. CSV: a header `sequence,label,subject,layout,x0,y0,z0,...`
//! with three columns per joint (read with the `csv` crate: quoted cells, a byte-order mark);
//! lines starting with `#` are comments. `layout` is a built-in layout's name or the path of a
//! layout file (relative to the recording file).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use asom_model::sequence::{ContinuousDataset, ContinuousStream, Dataset, LabelledSequence, Sequence};
use asom_model::JointLayout;
use glam::Vec3;
use serde::Deserialize;

use crate::report::LoadReport;
use crate::LoadError;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonFrame {
    sequence: String,
    label: String,
    #[serde(default)]
    subject: u32,
    layout: String,
    joints: Vec<[f32; 3]>,
}

/// A file's rows, by line number, and the line number of a torn last line that was skipped.
struct Rows {
    rows: Vec<(usize, Row)>,
    torn_last_line: Option<usize>,
}

impl Rows {
    fn whole(rows: Vec<(usize, Row)>) -> Self {
        Rows { rows, torn_last_line: None }
    }

    /// The rows, with a skipped torn line reported.
    fn reported(self, report: &mut LoadReport, source: &str) -> Vec<(usize, Row)> {
        if let Some(line) = self.torn_last_line {
            report.torn_last_lines_skipped += 1;
            report.issue(format!("{source}:{line}"), "the last line is incomplete (an interrupted recording?): skipped");
        }
        self.rows
    }
}

struct Row {
    sequence: String,
    label: String,
    subject: u32,
    layout: String,
    joints: Vec<Vec3>,
}

/// Parses JSON Lines text; `source` names the file in errors.
pub fn parse_jsonl(text: &str, source: &str) -> Result<(Dataset, LoadReport), LoadError> {
    assemble(jsonl_rows(text, source)?, source)
}

/// Parses CSV text with a header row; `source` names the file in errors.
pub fn parse_csv(text: &str, source: &str) -> Result<(Dataset, LoadReport), LoadError> {
    assemble(Rows::whole(csv_rows(text, source)?), source)
}

/// The rows of JSON Lines text. A last line without its newline that ends before its object
/// does is torn (the writer was interrupted): skipped and reported, not an error; anywhere
/// else, or wrong in another way, it is one.
fn jsonl_rows(text: &str, source: &str) -> Result<Rows, LoadError> {
    let mut rows = Vec::new();
    let lines = text.lines().count();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let location = || format!("{source}:{}", i + 1);
        let f: JsonFrame = match serde_json::from_str(line) {
            Ok(f) => f,
            Err(e) if e.is_eof() && i + 1 == lines && !text.ends_with('\n') => return Ok(Rows { rows, torn_last_line: Some(i + 1) }),
            Err(e) => return Err(LoadError::Malformed { location: location(), reason: json_reason(line, &e) }),
        };
        rows.push((i + 1, Row {
            sequence: f.sequence,
            label: f.label,
            subject: f.subject,
            layout: f.layout,
            joints: f.joints.iter().map(|&[x, y, z]| Vec3::new(x, y, z)).collect(),
        }));
    }
    Ok(Rows::whole(rows))
}

/// What is wrong with a JSON line, in the reader's terms: JSON has no NaN or infinity, which
/// serde_json reports only as "expected value" at a column.
fn json_reason(line: &str, e: &serde_json::Error) -> String {
    let column = e.column().saturating_sub(1);
    let at = line.get(column..).unwrap_or("");
    for token in ["NaN", "nan", "Infinity", "-Infinity", "inf", "-inf"] {
        if at.starts_with(token) {
            return format!("{token} at column {} is not a JSON number: every coordinate must be a finite number (drop the frame, or write the untracked joint as 0)", e.column());
        }
    }
    e.to_string()
}

fn csv_rows(text: &str, source: &str) -> Result<Vec<(usize, Row)>, LoadError> {
    let malformed = |line: u64, reason: String| LoadError::Malformed { location: format!("{source}:{line}"), reason };
    let mut reader = csv::ReaderBuilder::new().comment(Some(b'#')).trim(csv::Trim::All).flexible(true).from_reader(text.as_bytes());
    let columns: Vec<String> = match reader.headers() {
        Ok(h) => h.iter().map(str::to_string).collect(),
        Err(e) => return Err(malformed(e.position().map_or(1, |p| p.line()), e.to_string())),
    };
    if columns.is_empty() || columns.iter().all(String::is_empty) {
        return Err(malformed(1, "empty file: expected a header row".into()));
    }
    if columns.len() < 7 || columns[..4] != ["sequence", "label", "subject", "layout"] || (columns.len() - 4) % 3 != 0 {
        return Err(malformed(1, "header must be sequence,label,subject,layout then x,y,z columns per joint".into()));
    }
    let joints = (columns.len() - 4) / 3;
    let mut rows = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| malformed(e.position().map_or(0, |p| p.line()), e.to_string()))?;
        let line = record.position().map_or(0, |p| p.line());
        if record.len() == 1 && record[0].is_empty() {
            continue;
        }
        if record.len() != columns.len() {
            return Err(malformed(line, format!("{} cells, the header has {}", record.len(), columns.len())));
        }
        let subject = record[2].parse::<u32>().map_err(|_| malformed(line, format!("subject {:?} is not a whole number", &record[2])))?;
        let mut positions = Vec::with_capacity(joints);
        for j in 0..joints {
            let value = |k: usize| -> Result<f32, LoadError> {
                let cell = &record[4 + 3 * j + k];
                cell.parse::<f32>().map_err(|_| malformed(line, format!("column {} ({:?}) is not a number", columns[4 + 3 * j + k], cell)))
            };
            positions.push(Vec3::new(value(0)?, value(1)?, value(2)?));
        }
        rows.push((line as usize, Row {
            sequence: record[0].to_string(),
            label: record[1].to_string(),
            subject,
            layout: record[3].to_string(),
            joints: positions,
        }));
    }
    Ok(rows)
}

/// The layout every row names (a built-in name or a layout file, relative to the recording),
/// checked on each row with its joints.
fn common_layout(rows: &[(usize, Row)], source: &str) -> Result<JointLayout, LoadError> {
    let malformed = |line: usize, reason: String| LoadError::Malformed { location: format!("{source}:{line}"), reason };
    let Some((_, first)) = rows.first() else {
        return Err(LoadError::Malformed { location: source.to_string(), reason: "no frames".into() });
    };
    let layout = crate::layouts::resolve(&first.layout, Path::new(source).parent()).map_err(|e| match e {
        LoadError::Missing(reason) => malformed(rows[0].0, reason),
        other => other,
    })?;
    for (line, row) in rows {
        if row.layout != first.layout {
            return Err(malformed(*line, format!("layout {:?}, earlier rows use {:?}", row.layout, first.layout)));
        }
        if row.joints.len() != layout.joint_count() {
            return Err(malformed(*line, format!("{} joints, layout {} has {}", row.joints.len(), layout.name, layout.joint_count())));
        }
        if let Some(j) = row.joints.iter().position(|p| !p.is_finite()) {
            return Err(malformed(*line, format!("joint {j} is not finite")));
        }
    }
    Ok(layout)
}

fn assemble(rows: Rows, source: &str) -> Result<(Dataset, LoadReport), LoadError> {
    let malformed = |line: usize, reason: String| LoadError::Malformed { location: format!("{source}:{line}"), reason };
    let mut report = LoadReport { files_read: 1, ..Default::default() };
    let rows = rows.reported(&mut report, source);
    let layout = common_layout(&rows, source)?;
    let class_names: Vec<String> = rows.iter().map(|(_, r)| r.label.clone()).collect::<BTreeSet<_>>().into_iter().collect();
    let mut order: Vec<String> = Vec::new();
    let mut by_id: BTreeMap<String, LabelledSequence> = BTreeMap::new();
    for (line, row) in rows {
        if row.label.is_empty() {
            return Err(malformed(line, "empty label: a sequence names its action (empty labels are for continuous streams, asom eval --continuous)".into()));
        }
        let label = class_names.iter().position(|c| *c == row.label).expect("collected above");
        let entry = by_id.entry(row.sequence.clone()).or_insert_with(|| {
            order.push(row.sequence.clone());
            LabelledSequence { sequence: Sequence { id: row.sequence.clone(), frames: Vec::new() }, label, subject: row.subject }
        });
        if entry.label != label || entry.subject != row.subject {
            return Err(malformed(line, format!("sequence {:?} changes label or subject", row.sequence)));
        }
        if row.joints.iter().all(|p| *p == Vec3::ZERO) {
            report.zero_frames_dropped += 1;
        } else {
            entry.sequence.frames.push(row.joints);
        }
    }
    let mut sequences = Vec::new();
    for id in order {
        let s = by_id.remove(&id).expect("inserted above");
        if s.sequence.frames.is_empty() {
            report.empty_sequences_excluded += 1;
            report.issue(source, format!("sequence {id:?} has no tracked frame; excluded"));
        } else {
            report.sequences_kept += 1;
            report.frames_kept += s.sequence.frames.len();
            sequences.push(s);
        }
    }
    let name = Path::new(source).file_stem().map_or("recordings".into(), |s| s.to_string_lossy().into_owned());
    Ok((Dataset { name, layout, class_names, sequences }, report))
}

/// Whether a `--dataset` names a file of this format (`.csv`, `.jsonl` or `.ndjson`).
pub fn is_recordings_file(name: &str) -> bool {
    name.ends_with(".csv") || name.ends_with(".jsonl") || name.ends_with(".ndjson")
}

/// The rows of a `.csv` or `.jsonl` file, and the name errors give it.
fn read_rows(path: &Path) -> Result<(Rows, String), LoadError> {
    let text = std::fs::read_to_string(path).map_err(|e| LoadError::io(path, e))?;
    let source = path.display().to_string();
    let rows = match path.extension().and_then(|e| e.to_str()) {
        Some("csv") => Rows::whole(csv_rows(&text, &source)?),
        Some("jsonl") | Some("ndjson") => jsonl_rows(&text, &source)?,
        _ => return Err(LoadError::Malformed { location: source, reason: "expected a .csv or .jsonl file".into() }),
    };
    Ok((rows, source))
}

/// Loads a `.csv` or `.jsonl` file.
pub fn load(path: &Path) -> Result<(Dataset, LoadReport), LoadError> {
    let (rows, source) = read_rows(path)?;
    assemble(rows, &source)
}

/// Loads a `.csv` or `.jsonl` file of continuous streams: the same rows, one `sequence` per
/// stream in frame order, `label` the action each frame belongs to and empty for frames that
/// belong to none.
pub fn load_continuous(path: &Path) -> Result<(ContinuousDataset, LoadReport), LoadError> {
    let (rows, source) = read_rows(path)?;
    assemble_continuous(rows, &source)
}

/// Parses JSON Lines text of continuous streams; `source` names the file in errors.
pub fn parse_continuous_jsonl(text: &str, source: &str) -> Result<(ContinuousDataset, LoadReport), LoadError> {
    assemble_continuous(jsonl_rows(text, source)?, source)
}

fn assemble_continuous(rows: Rows, source: &str) -> Result<(ContinuousDataset, LoadReport), LoadError> {
    let malformed = |line: usize, reason: String| LoadError::Malformed { location: format!("{source}:{line}"), reason };
    let mut report = LoadReport { files_read: 1, ..Default::default() };
    let rows = rows.reported(&mut report, source);
    let layout = common_layout(&rows, source)?;
    let class_names: Vec<String> =
        rows.iter().filter(|(_, r)| !r.label.is_empty()).map(|(_, r)| r.label.clone()).collect::<BTreeSet<_>>().into_iter().collect();
    let mut order: Vec<String> = Vec::new();
    let mut by_id: BTreeMap<String, ContinuousStream> = BTreeMap::new();
    for (line, row) in rows {
        let label = (!row.label.is_empty()).then(|| class_names.iter().position(|c| *c == row.label).expect("collected above"));
        let entry = by_id.entry(row.sequence.clone()).or_insert_with(|| {
            order.push(row.sequence.clone());
            ContinuousStream { id: row.sequence.clone(), subject: row.subject, frames: Vec::new(), labels: Vec::new() }
        });
        if entry.subject != row.subject {
            return Err(malformed(line, format!("stream {:?} changes subject", row.sequence)));
        }
        // An untracked frame (all joints at the origin) is not a frame of the stream.
        if row.joints.iter().all(|p| *p == Vec3::ZERO) {
            report.zero_frames_dropped += 1;
        } else {
            entry.frames.push(row.joints);
            entry.labels.push(label);
        }
    }
    let streams: Vec<ContinuousStream> = order.into_iter().filter_map(|id| by_id.remove(&id)).filter(|s| !s.frames.is_empty()).collect();
    report.sequences_kept = streams.len();
    report.frames_kept = streams.iter().map(|s| s.frames.len()).sum();
    let name = Path::new(source).file_stem().map_or("streams".into(), |s| s.to_string_lossy().into_owned());
    Ok((ContinuousDataset { name, layout, class_names, streams }, report))
}

/// Writes labelled sequences as JSON Lines in this format; `layout` is what every row names
/// (the layout's name for a built-in one, a layout file's path for a user's).
pub fn write_jsonl(data: &Dataset, layout: &str, out: &mut dyn std::io::Write) -> std::io::Result<()> {
    for s in &data.sequences {
        for frame in &s.sequence.frames {
            write_row(out, &s.sequence.id, &data.class_names[s.label], s.subject, layout, frame)?;
        }
    }
    Ok(())
}

/// Writes continuous streams as JSON Lines in this format (`label` empty for no action).
pub fn write_continuous_jsonl(data: &ContinuousDataset, out: &mut dyn std::io::Write) -> std::io::Result<()> {
    for stream in &data.streams {
        for (frame, label) in stream.frames.iter().zip(&stream.labels) {
            write_row(out, &stream.id, label.map_or("", |l| data.class_names[l].as_str()), stream.subject, &data.layout.name, frame)?;
        }
    }
    Ok(())
}

/// One JSON Lines row of this format, written whole with its newline.
pub fn write_row(out: &mut dyn std::io::Write, sequence: &str, label: &str, subject: u32, layout: &str, frame: &[Vec3]) -> std::io::Result<()> {
    let line = serde_json::json!({
        "sequence": sequence,
        "label": label,
        "subject": subject,
        "layout": layout,
        "joints": frame.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>(),
    });
    let mut text = line.to_string();
    text.push('\n');
    out.write_all(text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn florence_joints(offset: f32) -> String {
        (0..15).map(|j| format!("[{}, {}, 2.5]", j as f32 * 0.1 + offset, j as f32 * 0.05)).collect::<Vec<_>>().join(", ")
    }

    #[test]
    fn json_lines_group_frames_by_sequence() {
        let text = format!(
            "{{\"sequence\": \"a\", \"label\": \"wave\", \"subject\": 1, \"layout\": \"florence\", \"joints\": [{}]}}\n\
             {{\"sequence\": \"b\", \"label\": \"bow\", \"subject\": 2, \"layout\": \"florence\", \"joints\": [{}]}}\n\
             {{\"sequence\": \"a\", \"label\": \"wave\", \"subject\": 1, \"layout\": \"florence\", \"joints\": [{}]}}\n",
            florence_joints(0.0), florence_joints(0.1), florence_joints(0.2)
        );
        let (data, report) = parse_jsonl(&text, "r.jsonl").unwrap();
        assert_eq!(data.class_names, vec!["bow", "wave"]);
        assert_eq!(data.sequences.len(), 2);
        assert_eq!((data.sequences[0].sequence.id.as_str(), data.sequences[0].sequence.frames.len()), ("a", 2));
        assert_eq!(data.sequences[0].label, 1);
        assert_eq!(report.frames_kept, 3);
    }

    #[test]
    fn written_sequences_read_back_the_same() {
        let data = crate::synth::dataset(&crate::synth::SynthConfig { subjects: 1, repetitions: 1, ..Default::default() });
        let mut text = Vec::new();
        write_jsonl(&data, "kinect-v1", &mut text).unwrap();
        let (back, _) = parse_jsonl(std::str::from_utf8(&text).unwrap(), "w.jsonl").unwrap();
        assert_eq!(back.layout, data.layout);
        assert_eq!(back.sequences.len(), data.sequences.len());
        for (a, b) in back.sequences.iter().zip(&data.sequences) {
            assert_eq!((&a.sequence, back.class_names[a.label].as_str(), a.subject), (&b.sequence, data.class_names[b.label].as_str(), b.subject));
        }
    }

    #[test]
    fn a_torn_last_line_is_skipped_and_reported_and_a_torn_line_elsewhere_is_an_error() {
        let whole = format!("{{\"sequence\": \"a\", \"label\": \"wave\", \"layout\": \"florence\", \"joints\": [{}]}}\n", florence_joints(0.0));
        let torn = &whole[..whole.len() / 2];
        let (data, report) = parse_jsonl(&format!("{whole}{whole}{torn}"), "rec.jsonl").unwrap();
        assert_eq!((data.sequences[0].sequence.frames.len(), report.torn_last_lines_skipped), (2, 1));
        assert_eq!(report.issues[0].location, "rec.jsonl:3");
        let (streams, report) = parse_continuous_jsonl(&format!("{whole}{torn}"), "rec.jsonl").unwrap();
        assert_eq!((streams.streams[0].frames.len(), report.torn_last_lines_skipped), (1, 1));
        let e = parse_jsonl(&format!("{whole}{torn}\n{whole}"), "rec.jsonl").unwrap_err().to_string();
        assert!(e.contains("rec.jsonl:2"), "{e}");
        let e = parse_jsonl(&format!("{whole}{torn}\n"), "rec.jsonl").unwrap_err().to_string();
        assert!(e.contains("rec.jsonl:2"), "a last line with its newline is whole, and wrong: {e}");
    }

    #[test]
    fn json_errors_name_file_and_line() {
        let e = parse_jsonl("\n{\"sequence\": 1}\n", "r.jsonl").unwrap_err().to_string();
        assert!(e.contains("r.jsonl:2"), "{e}");
        let wrong = format!("{{\"sequence\": \"a\", \"label\": \"x\", \"layout\": \"kinect-v1\", \"joints\": [{}]}}", florence_joints(0.0));
        let e = parse_jsonl(&wrong, "r.jsonl").unwrap_err().to_string();
        assert!(e.contains("15 joints") && e.contains("20"), "{e}");
        let unknown = "{\"sequence\": \"a\", \"label\": \"x\", \"layout\": \"mocap-9\", \"joints\": [[0, 0, 0]]}";
        assert!(parse_jsonl(unknown, "r.jsonl").unwrap_err().to_string().contains("mocap-9"));
        let nan = format!("{{\"sequence\": \"a\", \"label\": \"x\", \"layout\": \"florence\", \"joints\": [{}]}}", florence_joints(0.0).replacen("2.5", "NaN", 1));
        let e = parse_jsonl(&nan, "r.jsonl").unwrap_err().to_string();
        assert!(e.contains("r.jsonl:1") && e.contains("NaN at column") && e.contains("finite number"), "{e}");
    }

    #[test]
    fn csv_reads_and_reports_bad_cells() {
        let header = format!("sequence,label,subject,layout,{}", (0..15).map(|j| format!("x{j},y{j},z{j}")).collect::<Vec<_>>().join(","));
        let row = |seq: &str, v: f32| format!("{seq},clap,4,florence,{}", (0..45).map(|k| format!("{}", v + k as f32)).collect::<Vec<_>>().join(","));
        let text = format!("# recorded in the lab\n{header}\n{}\n{}\n", row("s1", 0.0), row("s1", 1.0));
        let (data, _) = parse_csv(&text, "r.csv").unwrap();
        assert_eq!(data.sequences[0].sequence.frames.len(), 2);
        assert_eq!(data.sequences[0].subject, 4);
        let bad = format!("{header}\n{}\n", row("s1", 0.0).replacen(",0,", ",zero,", 1));
        let e = parse_csv(&bad, "r.csv").unwrap_err().to_string();
        assert!(e.contains("r.csv:2") && e.contains("zero"), "{e}");
        let short = format!("{header}\ns1,clap,4,florence,1,2\n");
        assert!(parse_csv(&short, "r.csv").unwrap_err().to_string().contains("cells"));
        assert!(parse_csv("a,b\n", "r.csv").unwrap_err().to_string().contains("header"));
        // A byte-order mark (spreadsheet exports) and quoted cells.
        let quoted = format!("\u{feff}{header}\n\"s 1, left\",\"clap\",4,florence,{}\n", (0..45).map(|k| k.to_string()).collect::<Vec<_>>().join(","));
        let (data, _) = parse_csv(&quoted, "r.csv").unwrap();
        assert_eq!(data.sequences[0].sequence.id, "s 1, left");
    }
}
