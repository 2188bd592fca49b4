//! The `asom` binary end to end: help, configs, demo, train / eval / info, and bad input.

use std::path::Path;
use std::process::{Command, Output};

fn asom(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_asom")).args(args).output().expect("asom runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

const SMALL: &str = "[preprocess]\nattention = \"all\"\n[asom]\nrows = 16\ncols = 16\nepochs = 6\n[som]\nrows = 20\ncols = 20\nepochs = 80\n";

fn write(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

#[test]
fn help_names_every_subcommand() {
    let o = asom(&["--help"]);
    assert!(o.status.success());
    for sub in ["demo", "train", "eval", "info", "config", "recognizer", "ingest", "watch", "record", "status", "swap-model", "--settings"] {
        assert!(stdout(&o).contains(sub), "--help does not mention {sub}");
    }
}

#[test]
fn config_prints_table_1_as_toml() {
    let o = asom(&["config"]);
    assert!(o.status.success());
    let parsed = asom_model::PipelineConfig::from_toml(&stdout(&o)).expect("asom config prints a valid config");
    assert_eq!(parsed, asom_model::PipelineConfig::default());
}

#[test]
fn the_demo_trains_scores_and_reloads() {
    let dir = tempfile::tempdir().unwrap();
    let config = write(dir.path(), "small.toml", SMALL);
    let out = dir.path().join("out");
    let o = asom(&[
        "demo", "--config", &config, "--subjects", "4", "--train-subjects", "3", "--repetitions", "2",
        "--out-dir", out.to_str().unwrap(), "--json", "--no-live",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let result: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("JSON on stdout");
    assert_eq!(result["test_sequences"], 16);
    let asom = result["asom"].as_array().unwrap();
    assert_eq!(asom.len(), 6);
    // Eight classes: chance is 12.5 %. Measured with this small config, seed 1: A-SOM 0.63,
    // SOM 0.75 (seeds 2 and 3: 0.75 / 0.63 and 0.69 / 0.94).
    let whole = asom[0]["accuracy"].as_f64().unwrap();
    assert!(whole >= 0.5, "A-SOM accuracy {whole}");
    let som = result["som_baseline"]["accuracy"].as_f64().unwrap();
    assert!(som >= 0.5, "SOM accuracy {som}");
    assert!(out.join("asom-synthetic.asom").exists());
}

#[test]
fn train_eval_and_info_work_on_one_model_file() {
    let dir = tempfile::tempdir().unwrap();
    let config = write(dir.path(), "small.toml", &format!("{SMALL}prefix_readouts = [0.25]\n[departure]\nframes = 6\nunit = \"whole\"\n[augment]\ncopies = 1\namplitude = 0.2\n"));
    let model = dir.path().join("m.asom").display().to_string();
    let data = ["--subjects", "3", "--test-subjects", "3", "--repetitions", "1"];
    let mut train = vec!["train", "--config", &config, "--out", &model, "--seed", "3", "--json"];
    train.extend(data);
    let o = asom(&train);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(summary["training_sequences"], 16);

    let mut eval = vec!["eval", "--model", &model, "--simulated", "0,25", "--json"];
    eval.extend(data);
    let o = asom(&eval);
    assert!(o.status.success(), "{}", stderr(&o));
    let results: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(results.as_array().unwrap().len(), 2);
    assert_eq!(results[1]["simulated_fraction"], 0.25);
    // The prefix twin at every share (at 0 it is the whole sequence, the same decisions);
    // the simulation's posture error against holding still and the nearest training prefix
    // wherever something was simulated.
    assert_eq!(results[0]["prefix_only_accuracy"], results[0]["accuracy"]);
    assert!(results[1]["prefix_only_accuracy"].as_f64().is_some_and(|a| (0.0..=1.0).contains(&a)), "{}", results[1]);
    assert_eq!(results[0]["simulated_with_prefix_accuracy"], results[0]["accuracy"]);
    assert!(results[1]["simulated_with_prefix_accuracy"].as_f64().is_some_and(|a| (0.0..=1.0).contains(&a)), "{}", results[1]);
    assert!(results[0]["simulation_error_ratio"].is_null());
    for key in ["simulation_error_ratio", "simulation_error_ratio_nearest"] {
        assert!(results[1][key].as_f64().is_some_and(|r| r > 0.0), "{key}: {}", results[1]);
    }
    let steps = results[1]["simulation"]["error_by_step_simulated"].as_array().unwrap();
    assert!(!steps.is_empty() && steps.len() <= 30);

    let o = asom(&["info", &model]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("A-SOM 16 x 16") && stdout(&o).contains("prefix        25 %"), "{}", stdout(&o));
    assert!(stdout(&o).contains("departure     readings of 2 to 6 frames"), "{}", stdout(&o));
    assert!(stdout(&o).contains("augment       trained on 1 copy of each training sequence besides it (amplitude 1 ± 0.2"), "{}", stdout(&o));
    // As a flag too, as every other command takes its model; named twice, refused.
    let flagged = asom(&["info", "--model", &model]);
    assert!(flagged.status.success() && stdout(&flagged) == stdout(&o), "{}", stderr(&flagged));
    let twice = asom(&["info", &model, "--model", &model]);
    assert!(!twice.status.success() && stderr(&twice).contains("cannot be used with"), "{}", stderr(&twice));
    let neither = asom(&["info"]);
    assert!(!neither.status.success() && stderr(&neither).contains("MODEL"), "{}", stderr(&neither));
}

#[test]
fn a_bad_config_names_the_file_and_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let config = write(dir.path(), "bad.toml", "[asom]\nsigma = -3.0\n");
    let o = asom(&["demo", "--config", &config]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("bad.toml") && e.contains("asom.sigma"), "{e}");
}

#[test]
fn a_corrupt_model_file_is_refused_with_its_name() {
    let dir = tempfile::tempdir().unwrap();
    let model = write(dir.path(), "corrupt.asom", "ASOMMODL\x01\x00");
    let o = asom(&["eval", "--model", &model]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("corrupt.asom") && e.contains("truncated"), "{e}");
    let o = asom(&["info", "/nonexistent/model.asom"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("/nonexistent/model.asom"));
    // Checked before it is sent: no recognizer needed to hear why.
    let o = asom(&["swap-model", "--model", &model, "--timeout", "1"]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("corrupt.asom") && e.contains("truncated") && !e.contains("no recognizer answered"), "{e}");
}

#[test]
fn reproduce_writes_results_for_every_run() {
    let dir = tempfile::tempdir().unwrap();
    // With readouts beyond the paper's, which the validation folds are fitted without.
    let config = write(dir.path(), "small.toml", &format!("{SMALL}simulated_readouts = [0.3]\nprefix_readouts = [0.2]\n"));
    let out = dir.path().join("rep");
    let o = asom(&[
        "reproduce", "--datasets", "synthetic", "--seeds", "1,2", "--folds", "2", "--protocols", "paper,cross-subject",
        "--subjects", "3", "--repetitions", "2", "--config", &config, "--out-dir", out.to_str().unwrap(), "-v",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("fitting the figures' A-SOM again"), "the figures draw the model the tables fitted: {}", stderr(&o));
    let results: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let runs = results["runs"].as_array().unwrap();
    // 2 protocols x 2 architectures x 2 seeds.
    assert_eq!(runs.len(), 8);
    for run in runs {
        let tests = run["test"].as_array().unwrap();
        let expected = if run["architecture"] == "asom" { 11 } else { 1 };
        assert_eq!(tests.len(), expected, "{run}");
        if run["protocol"] == "paper" {
            assert_eq!(run["validation_accuracy"].as_array().unwrap().len(), 2);
        }
    }
    // Every fitted model is checkpointed; --resume fits nothing again and reports the same runs.
    let checkpoints = std::fs::read_to_string(out.join("progress.jsonl")).unwrap();
    // Paper runs: 2 validation folds (the paper's readout alone) and the chosen one fitted
    // again whole for the test; cross-subject runs: 3 subjects.
    assert_eq!(checkpoints.lines().count(), 2 * 2 * 2 + 2 * 2 + 2 * 2 * 3, "2 folds + the chosen one, or 3 subjects per run");
    let lines: Vec<serde_json::Value> = checkpoints.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let refits: Vec<&serde_json::Value> = lines.iter().filter(|c| c["key"].as_str().unwrap().ends_with("/test")).collect();
    assert_eq!(refits.len(), 2 * 2, "one refit per paper run");
    for refit in refits {
        // The whole model reads its validation fold as the fold's model with the paper's readout
        // alone did: the readouts it adds change nothing else.
        let fold_key = refit["key"].as_str().unwrap().trim_end_matches("/test");
        let fold = lines.iter().find(|c| c["key"] == fold_key).expect("the chosen fold's checkpoint");
        assert_eq!(refit["result"]["validation_accuracy"], fold["result"]["validation_accuracy"], "{fold_key}");
        assert!(fold["result"]["decisions"].as_array().unwrap().is_empty() && !refit["result"]["decisions"].as_array().unwrap().is_empty());
    }
    // The map figures drew the A-SOM kept from the tables' fit; resumed, they fit it again.
    let map_figures = ["fig2-simulated-vs-original-synthetic.png", "fig2-imagined-postures-synthetic.png", "asom-umatrix-synthetic.png"];
    let kept: Vec<Option<Vec<u8>>> = map_figures.iter().map(|f| std::fs::read(out.join(f)).ok()).collect();
    assert!(kept.iter().all(Option::is_some), "every map figure drawn from the kept model: {map_figures:?} in {}", out.display());
    let again = asom(&[
        "reproduce", "--datasets", "synthetic", "--seeds", "1,2", "--folds", "2", "--protocols", "paper,cross-subject",
        "--subjects", "3", "--repetitions", "2", "--config", &config, "--out-dir", out.to_str().unwrap(), "--resume", "-v",
    ]);
    assert!(again.status.success(), "{}", stderr(&again));
    assert!(stderr(&again).contains("resumed=20"), "{}", stderr(&again));
    assert!(stderr(&again).contains("fitting the figures' A-SOM again"), "{}", stderr(&again));
    for (f, kept) in map_figures.iter().zip(&kept) {
        assert!(std::fs::read(out.join(f)).ok() == *kept, "{f}: the kept model and the one fitted again draw the same picture");
    }
    let resumed: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(resumed["runs"], results["runs"]);
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("## Table 2, paper protocol") && md.contains("## Table 3, cross-subject protocol"), "{md}");
    assert!(md.contains("| synthetic |"), "{md}");
    // The prefix twin beside the simulation, for both architectures (the SOM on the same prefix).
    assert!(md.contains("| synthetic (prefix only, A-SOM) |") && md.contains("| synthetic (prefix only, SOM) |"), "{md}");
    // And the two averaged, for the A-SOM: at 0 % nothing is cut off, so it is the whole
    // sequence's decision.
    assert!(md.contains("| synthetic (simulation and prefix averaged, A-SOM) |"), "{md}");
    // Checkpoints written before the averaged reading existed resume: nothing is fitted
    // again, every other figure is the same, and the averaged row is left out.
    let older: Vec<String> = checkpoints
        .lines()
        .map(|l| {
            let mut c: serde_json::Value = serde_json::from_str(l).unwrap();
            c["result"].as_object_mut().unwrap().remove("averaged_decisions").expect("a checkpoint with averaged decisions");
            c.to_string()
        })
        .collect();
    std::fs::write(out.join("progress.jsonl"), older.join("\n") + "\n").unwrap();
    let from_older = asom(&[
        "reproduce", "--datasets", "synthetic", "--seeds", "1,2", "--folds", "2", "--protocols", "paper,cross-subject",
        "--subjects", "3", "--repetitions", "2", "--config", &config, "--out-dir", out.to_str().unwrap(), "--resume", "-v", "--no-figures",
    ]);
    assert!(from_older.status.success(), "{}", stderr(&from_older));
    assert!(stderr(&from_older).contains("resumed=20"), "{}", stderr(&from_older));
    let older_results: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    for (old, new) in older_results["runs"].as_array().unwrap().iter().zip(runs) {
        assert!(old["simulated_with_prefix"].as_array().unwrap().is_empty(), "{old}");
        assert_eq!((&old["test"], &old["prefix_only"]), (&new["test"], &new["prefix_only"]));
    }
    assert!(!std::fs::read_to_string(out.join("results.md")).unwrap().contains("prefix averaged"));
    for run in runs {
        assert_eq!(run["prefix_only"].as_array().unwrap().len(), 11, "{run}");
        let averaged = run["simulated_with_prefix"].as_array().unwrap();
        if run["architecture"] == "asom" {
            assert_eq!(averaged.len(), 11, "{run}");
            assert_eq!(averaged[0], run["test"][0], "{run}");
        } else {
            assert!(averaged.is_empty(), "{run}");
        }
    }
    // The figures: Fig. 3 per protocol, a confusion matrix per architecture and protocol, and
    // from the refitted A-SOM Fig. 2 and the U-matrix.
    let figures = [
        "fig3-prediction-error-paper.png",
        "fig3-prediction-error-cross-subject.png",
        "fig3-readings-synthetic-paper.png",
        "fig3-readings-synthetic-cross-subject.png",
        "confusion-synthetic-asom-paper.png",
        "confusion-synthetic-som-cross-subject.png",
        "fig2-simulated-vs-original-synthetic.png",
        "fig2-simulation-error-synthetic.png",
        "fig2-imagined-postures-synthetic.png",
        "asom-umatrix-synthetic.png",
    ];
    if std::path::Path::new("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf").exists() {
        for f in figures {
            let png = std::fs::read(out.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
            assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{f}");
        }
    } else {
        eprintln!("skipped: no DejaVu Sans font, so reproduce drew no figures");
    }
}

#[test]
fn reproduce_takes_a_config_per_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let config = write(dir.path(), "small.toml", &SMALL.replace("epochs = 6", "epochs = 3"));
    let out = dir.path().join("rep");
    let base = ["reproduce", "--datasets", "synthetic", "--seeds", "1", "--folds", "2", "--subjects", "3", "--repetitions", "1", "--no-figures"];
    let with = |extra: &[&str]| asom(&[&base[..], extra, &["--out-dir", out.to_str().unwrap()]].concat());
    let o = with(&["--architectures", "asom", "--dataset-config", &format!("synthetic={config}")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let results: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let used = results["configs"]["synthetic"].as_str().unwrap();
    assert!(used.contains("epochs = 3"), "the dataset's own config was used: {used}");
    // Malformed, unknown or unreadable per-dataset configs are refused before any fitting.
    let o = with(&["--dataset-config", "synthetic"]);
    assert!(!o.status.success() && stderr(&o).contains("is not DATASET=PATH"), "{}", stderr(&o));
    let o = with(&["--dataset-config", &format!("florence={config}")]);
    assert!(!o.status.success() && stderr(&o).contains("\"florence\", which is not among --datasets"), "{}", stderr(&o));
    let o = with(&["--dataset-config", "synthetic=/nonexistent/florence.toml"]);
    assert!(!o.status.success() && stderr(&o).contains("/nonexistent/florence.toml"), "{}", stderr(&o));
}

#[test]
fn a_settings_file_sets_flags_and_later_flags_override_it() {
    let dir = tempfile::tempdir().unwrap();
    let config = write(dir.path(), "small.toml", SMALL);
    let model = dir.path().join("m.asom").display().to_string();
    let settings = write(
        dir.path(),
        "train.toml",
        &format!("config = {config:?}\nout = {model:?}\nseed = 9\nsubjects = 3\ntest-subjects = [3]\nrepetitions = 1\njson = true\n"),
    );
    let o = asom(&["train", "--settings", &settings, "--seed", "4"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(summary["seed"], 4, "the flag after --settings wins");
    assert_eq!(summary["training_sequences"], 16);
    let bad = write(dir.path(), "bad.toml", "[recognizer]\nmodel = 1\n");
    let o = asom(&["recognizer", "--settings", &bad]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("bad.toml"), "{}", stderr(&o));
}

/// Recordings of `subjects` synthetic performers (Kinect v1), as the generic JSON Lines format.
fn synthetic_recordings(subjects: u32) -> String {
    let data = asom_data::synth::dataset(&asom_data::synth::SynthConfig { subjects, repetitions: 1, ..Default::default() });
    let mut lines = Vec::new();
    asom_data::generic::write_jsonl(&data, "kinect-v1", &mut lines).unwrap();
    String::from_utf8(lines).unwrap()
}

#[test]
fn the_wire_format_page_holds_every_builtin_layouts_joint_order() {
    let o = asom(&["layouts", "--markdown"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let page = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/wire-format.md")).unwrap();
    assert!(page.contains(&stdout(&o)), "docs/wire-format.md lacks the output of `asom layouts --markdown`: paste it in");
    let list = stdout(&asom(&["layouts"]));
    for name in ["kinect-v1 ", "kinect-v1-sdk", "kinect-v2", "azure-kinect", "mediapipe-pose", "florence", "zed-34", "zed-38"] {
        assert!(list.contains(name), "{list}");
    }
}

#[test]
fn python_derives_a_layout_files_id_as_asom_does() {
    if Command::new("python3").arg("--version").output().is_err() {
        assert!(std::env::var_os("ASOM_REQUIRE_PYTHON").is_none(), "ASOM_REQUIRE_PYTHON is set but there is no python3");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let text = asom_model::layout::builtin_files().find(|(f, _)| *f == "florence.toml").unwrap().1;
    let file = write(dir.path(), "mine.toml", &text.replace("id = 5\n", "").replace("name = \"florence\"", "name = \"mine\"").replace("\"head\"", "\"skull\""));
    let shown = stdout(&asom(&["layouts", &file]));
    let layout = asom_data::layouts::resolve(&file, None).unwrap();
    assert!(shown.starts_with(&format!("mine (id {},", layout.id)), "{shown}");
    let names = serde_json::to_string(&layout.joints).unwrap();
    let script = format!("import sys; sys.path.insert(0, 'examples/python'); import asom_wire; print(asom_wire.user_layout_id('person', {names}))");
    let o = Command::new("python3").args(["-c", &script]).current_dir(env!("CARGO_MANIFEST_DIR")).output().unwrap();
    assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), layout.id.to_string(), "{}", String::from_utf8_lossy(&o.stderr));
    // The Python module's built-in layouts, capacity and frame size are the Rust ones.
    let script = "import sys, ctypes; sys.path.insert(0, 'examples/python'); import asom_wire; \
                  print(asom_wire.MAX_JOINTS, ctypes.sizeof(asom_wire.SkeletonFrame), asom_wire.SkeletonFrame.type_name()); \
                  [print(name, i, n) for name, (i, n) in sorted(asom_wire.LAYOUTS.items(), key=lambda kv: kv[1][0])]";
    let o = Command::new("python3").args(["-c", script]).current_dir(env!("CARGO_MANIFEST_DIR")).output().unwrap();
    let mut expected = format!("{} {} asom.SkeletonFrame.v2\n", asom_proto::MAX_JOINTS, asom_proto::FRAME_BYTES);
    for l in asom_model::layout::builtin_layouts() {
        expected += &format!("{} {} {}\n", l.name, l.id, l.joint_count());
    }
    assert_eq!(String::from_utf8_lossy(&o.stdout), expected, "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn recordings_of_ones_own_say_what_to_do_when_a_split_or_a_class_does_not_fit() {
    let dir = tempfile::tempdir().unwrap();
    let config = write(dir.path(), "small.toml", SMALL);
    let recordings = synthetic_recordings(1);
    let one = write(dir.path(), "one.jsonl", &recordings);
    // One subject: a cross-subject split has nothing to train on, and says how to go on.
    let model = dir.path().join("m.asom");
    let o = asom(&["train", "--config", &config, "--dataset", &one, "--out", model.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--split all") && stderr(&o).contains("subject 1"), "{}", stderr(&o));
    let o = asom(&["train", "--config", &config, "--dataset", &one, "--split", "all", "--out", model.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    // A test file with only some of the model's classes is scored in the model's classes.
    let some: String = recordings.lines().filter(|l| l.contains("\"label\":\"clap\"") || l.contains("\"label\":\"high wave\"")).map(|l| format!("{l}\n")).collect();
    let some = write(dir.path(), "some.jsonl", &some);
    let o = asom(&["eval", "--model", model.to_str().unwrap(), "--dataset", &some, "--split", "all", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let other: String = recordings.lines().map(|l| l.replace("\"label\":\"clap\"", "\"label\":\"jump\"")).map(|l| format!("{l}\n")).collect();
    let other = write(dir.path(), "other.jsonl", &other);
    let o = asom(&["eval", "--model", model.to_str().unwrap(), "--dataset", &other, "--split", "all"]);
    assert!(!o.status.success() && stderr(&o).contains("classes the model does not know: [\"jump\"]"), "{}", stderr(&o));
    // A broken line is named once, not once per error layer.
    let broken = write(dir.path(), "broken.jsonl", &recordings.replacen("\"subject\":1", "\"subject\":\"one\"", 1));
    let o = asom(&["train", "--config", &config, "--dataset", &broken, "--split", "all", "--out", model.to_str().unwrap()]);
    assert!(!o.status.success());
    assert_eq!(stderr(&o).matches("broken.jsonl:1").count(), 1, "{}", stderr(&o));
}

#[test]
fn printing_into_a_closed_pipe_ends_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let config = write(dir.path(), "small.toml", SMALL);
    let data = write(dir.path(), "d.jsonl", &synthetic_recordings(1));
    let model = dir.path().join("m.asom");
    assert!(asom(&["train", "--config", &config, "--dataset", &data, "--split", "all", "--out", model.to_str().unwrap()]).status.success());
    for args in [vec!["info", model.to_str().unwrap()], vec!["layouts", "azure-kinect"]] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_asom"))
            .args(&args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take()); // the reader (`head`) is gone before anything is written
        let o = child.wait_with_output().unwrap();
        assert!(!stderr(&o).contains("panicked"), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn convert_writes_a_dataset_in_another_layout_with_chosen_classes_and_names() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("flo.jsonl");
    let o = asom(&["convert", "--subjects", "3", "--part", "test", "--layout", "florence", "--classes", "clap,high wave", "--rename", "high wave=wave", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("reading kinect-v1 frames as florence by joint name, mirrored"), "{}", stderr(&o));
    let (data, _) = asom_data::generic::load(&out).unwrap();
    assert_eq!((data.layout.name.as_str(), data.class_names.clone()), ("florence", vec!["clap".to_string(), "wave".to_string()]));
    assert!(!data.sequences.is_empty() && data.sequences.iter().all(|s| s.subject == 3));
    let o = asom(&["convert", "--subjects", "3", "--rename", "high wave", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("write OLD=NEW"), "{}", stderr(&o));
}

/// `asom calibrate` writes a model whose confidences are probabilities; the threshold on them
/// needs a calibrated model, and bad values are refused with the field's name.
#[test]
fn calibrate_makes_confidences_probabilities_and_refuses_what_needs_one() {
    let dir = tempfile::tempdir().unwrap();
    let config = write(dir.path(), "small.toml", SMALL);
    let model = dir.path().join("m.asom").display().to_string();
    let calibrated = dir.path().join("c.asom").display().to_string();
    let o = asom(&["train", "--config", &config, "--out", &model, "--subjects", "3", "--test-subjects", "3", "--repetitions", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Validation performers: subjects 4 and 5, whom the model never saw.
    let validation = ["--subjects", "5", "--test-subjects", "4,5", "--continuous-streams", "2"];
    let mut calibrate = vec!["calibrate", "--model", &model, "--out", &calibrated, "--unknown-confidence", "0.5"];
    calibrate.extend(validation);
    let o = asom(&calibrate);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("calibrated probabilities") && stdout(&o).contains("isotonic steps"), "{}", stdout(&o));
    let o = asom(&["info", &calibrated]);
    assert!(stdout(&o).contains("confidence    probability of being right (calibrated on"), "{}", stdout(&o));
    assert!(stdout(&o).contains("unknown_confidence = 0.5"), "{}", stdout(&o));
    let o = asom(&["info", &model]);
    assert!(stdout(&o).contains("confidence    margin"), "{}", stdout(&o));
    let o = asom(&["eval", "--model", &calibrated, "--continuous", "--subjects", "3", "--test-subjects", "3", "--repetitions", "1"]);
    assert!(o.status.success() && stdout(&o).contains("calibration error"), "{}{}", stdout(&o), stderr(&o));
    // Calibrated START ... END: fitted on the validation people's sequences; `asom eval`
    // reports the confidences of the partials and finals as published.
    let marked = dir.path().join("marked.asom").display().to_string();
    let o = asom(&["calibrate", "--marked", "--model", &model, "--out", &marked, "--subjects", "5", "--test-subjects", "4,5", "--repetitions", "1"]);
    assert!(o.status.success() && stdout(&o).contains("read START ... END"), "{}{}", stdout(&o), stderr(&o));
    let o = asom(&["eval", "--model", &marked, "--subjects", "3", "--test-subjects", "3", "--repetitions", "1"]);
    assert!(o.status.success() && stdout(&o).contains("START ... END partials and finals, as published"), "{}{}", stdout(&o), stderr(&o));

    // A probability threshold on a model whose confidence is a margin.
    let threshold = write(dir.path(), "unknown.toml", "[segment]\nunknown_confidence = 0.5\n");
    let o = asom(&["eval", "--model", &model, "--continuous", "--segment-config", &threshold]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("segment.unknown_confidence") && stderr(&o).contains("asom calibrate"), "{}", stderr(&o));
    let with_threshold = write(dir.path(), "train.toml", &format!("{SMALL}[segment]\nunknown_confidence = 0.5\n"));
    let o = asom(&["train", "--config", &with_threshold, "--out", &model, "--subjects", "3", "--repetitions", "1"]);
    assert!(!o.status.success() && stderr(&o).contains("segment.unknown_confidence"), "{}", stderr(&o));
    let mut calibrate = vec!["calibrate", "--model", &model, "--out", &calibrated, "--unknown-confidence", "1.5"];
    calibrate.extend(validation);
    let o = asom(&calibrate);
    assert!(!o.status.success() && stderr(&o).contains("within [0, 1)"), "{}", stderr(&o));
    // Recordings cut by hand (every sequence one action) are joined into streams per subject,
    // as a benchmark's are, not read as streams that begin mid-action.
    let recordings = dir.path().join("recordings.jsonl");
    let o = asom(&["convert", "--dataset", "synthetic", "--subjects", "5", "--split", "all", "--repetitions", "1", "--out", recordings.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = asom(&["eval", "--model", &model, "--continuous", "--dataset", recordings.to_str().unwrap(), "--test-subjects", "4,5", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("every sequence is one labelled action"), "{}", stderr(&o));
    let joined: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(joined["background_false_alarm"].as_f64().is_some(), "{joined}");
    // Synthetic recordings all start at rest, so joining them through rest changes nothing.
    let o = asom(&["eval", "--model", &model, "--continuous", "--dataset", recordings.to_str().unwrap(), "--test-subjects", "4,5", "--json", "--joining", "through-rest"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap(), joined);
    let o = asom(&["eval", "--model", &model, "--continuous", "--dataset", recordings.to_str().unwrap(), "--joining", "by-cut"]);
    assert!(!o.status.success() && stderr(&o).contains("keep-posture"), "{}", stderr(&o));

    // Nothing to fit on: a validation stream of a person who never moves gets no answer.
    let streams = dir.path().join("streams.jsonl");
    let o = asom(&["streams", "--out", streams.to_str().unwrap(), "--subjects", "4", "--test-subjects", "4", "--continuous-streams", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut rows: Vec<serde_json::Value> = std::fs::read_to_string(&streams).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let still = rows[0]["joints"].clone();
    let text: String = rows
        .iter_mut()
        .map(|r| {
            r["joints"] = still.clone();
            format!("{r}\n")
        })
        .collect();
    std::fs::write(&streams, text).unwrap();
    let o = asom(&["calibrate", "--model", &model, "--out", &calibrated, "--dataset", streams.to_str().unwrap(), "--split", "all"]);
    assert!(!o.status.success() && stderr(&o).contains("0 answers") && stderr(&o).contains("validation streams"), "{}", stderr(&o));
}
