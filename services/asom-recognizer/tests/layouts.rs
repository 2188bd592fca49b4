//! Every built-in layout, and a layout file of a user's own, through the whole path a user's
//! recordings take: the generic JSON Lines format, training, the ingest's JSON Lines input and
//! the recognizer's engine, whose decisions must be the offline ones.

use std::time::Instant;

use asom_data::generic;
use asom_data::synth::{self, SynthConfig};
use asom_ingest::jsonl::LineParser;
use asom_model::layout::{builtin_layouts, JointMapping};
use asom_model::{Dataset, JointLayout, PipelineConfig, Vec3};
use asom_proto::PredictionKind;
use asom_recognizer::engine::{Engine, EngineConfig};

/// Synthetic actions (Kinect v1) re-expressed in `layout`, as JSON Lines recordings naming it.
fn recordings_in(layout: &JointLayout, layout_field: &str) -> String {
    let data = synth::dataset(&SynthConfig { subjects: 2, repetitions: 1, ..Default::default() });
    let mapping = JointMapping::between(&data.layout, layout).expect("every built-in layout maps from Kinect v1");
    let mut lines = Vec::new();
    generic::write_jsonl(&data.remapped(&mapping, layout.clone()), layout_field, &mut lines).unwrap();
    String::from_utf8(lines).unwrap()
}

const SMALL: &str = "[preprocess]\nattention = \"all\"\n[asom]\nrows = 8\ncols = 8\nepochs = 2\n[som]\nrows = 8\ncols = 8\nepochs = 10\n";

/// Trains on the recordings, streams them back through the ingest's parser into an engine, and
/// checks each sequence's final against the offline recognition.
fn round_trip(data: &Dataset, lines: &str, parser: &mut LineParser, accept: Vec<JointLayout>) {
    let model = PipelineConfig::from_toml(SMALL).unwrap().fit(data, 1, &mut |_| {}).unwrap();
    assert_eq!(model.preprocessor().layout().id, data.layout.id);
    let mut engine = Engine::new(&model, 1, EngineConfig { horizon_frames: Some(10), accept_layouts: accept, ..Default::default() }).unwrap();
    let mut index = 0;
    for (n, s) in data.sequences.iter().enumerate() {
        let mut out = Vec::new();
        let count = s.sequence.frames.len();
        for (i, original) in s.sequence.frames.iter().enumerate() {
            let json: serde_json::Value = serde_json::from_str(lines.lines().nth(index).unwrap()).unwrap();
            index += 1;
            let mut line = json.as_object().unwrap().clone();
            for key in ["sequence", "subject"] {
                line.remove(key);
            }
            line.insert("stream".into(), (n as u64).into());
            line.insert("start".into(), (i == 0).into());
            line.insert("end".into(), (i + 1 == count).into());
            line.insert("label".into(), (s.label as i64).into());
            let (frame, _) = parser.parse(&serde_json::Value::Object(line).to_string(), index, 9, 0).unwrap();
            let sent: Vec<Vec3> = frame.joints().iter().map(|p| Vec3::from_array(*p)).collect();
            assert_eq!(&sent, original, "the frame survived JSON and the wire bit for bit");
            engine.on_frame(&frame, 0, Instant::now(), &mut out).unwrap();
        }
        let last = out.last().unwrap();
        assert_eq!(last.prediction.kind, PredictionKind::FinalEnd);
        assert_eq!(last.prediction.scores, model.recognise(&s.sequence).unwrap().scores, "{} in {}", s.sequence.id, data.layout.name);
    }
}

#[test]
fn every_builtin_layout_round_trips_through_recordings_ingest_and_recognizer() {
    for layout in builtin_layouts() {
        let lines = recordings_in(&layout, &layout.name);
        let (data, _) = generic::parse_jsonl(&lines, "recordings.jsonl").unwrap_or_else(|e| panic!("{}: {e}", layout.name));
        assert_eq!(data.layout, layout);
        round_trip(&data, &lines, &mut LineParser::default(), Vec::new());
    }
}

#[test]
fn a_layout_file_of_ones_own_works_end_to_end() {
    // A sensor with Kinect v2's joints less the thumbs and hand tips: not a built-in.
    let v2 = JointLayout::builtin("kinect-v2").unwrap();
    let text = asom_model::layout::builtin_files().find(|(f, _)| *f == "kinect-v2.toml").unwrap().1;
    let text: String = text
        .lines()
        .filter(|l| !l.contains("thumb") && !l.contains("hand tip"))
        .map(|l| l.replace("name = \"kinect-v2\"", "name = \"my-sensor\"").replace("id = 2", ""))
        .map(|l| format!("{l}\n"))
        .collect();
    let dir = std::env::temp_dir().join(format!("asom-user-layout-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("my-sensor.toml"), &text).unwrap();
    let mine = asom_data::layouts::resolve("my-sensor.toml", Some(&dir)).unwrap();
    assert_eq!((mine.joint_count(), mine.id & 0x8000_0000 != 0), (v2.joint_count() - 4, true));
    // The recordings name the file relative to themselves.
    let lines = recordings_in(&mine, "my-sensor.toml");
    let file = dir.join("recordings.jsonl");
    std::fs::write(&file, &lines).unwrap();
    let (data, _) = generic::load(&file).unwrap();
    assert_eq!(data.layout, mine);
    // The ingest knows the file (--layout), the lines name it by name.
    let by_name = lines.replace("\"my-sensor.toml\"", "\"my-sensor\"");
    round_trip(&data, &by_name, &mut LineParser::new(vec![mine.clone()], None), Vec::new());
    std::fs::remove_dir_all(&dir).ok();
}
