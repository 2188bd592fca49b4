//! The streaming service end to end, as real processes on loopback: `asom recognizer`,
//! `asom ingest` and `asom record` / `asom status` talking over iceoryx2 and Zenoh.
//!
//! Each test has its own Zenoh port and its own iceoryx2 prefix, so tests run side by side.

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

#[path = "support/webdriver.rs"]
mod webdriver;

const SMALL: &str = "[preprocess]\nattention = \"all\"\n[asom]\nrows = 16\ncols = 16\nepochs = 6\n[som]\nrows = 20\ncols = 20\nepochs = 80\n";
/// Synthetic data of 4 subjects; subject 4 is the test split (8 actions x 3 repetitions).
const DATA: [&str; 4] = ["--subjects", "4", "--test-subjects", "4"];
const TEST_SEQUENCES: usize = 24;

fn asom() -> Command {
    Command::new(env!("CARGO_BIN_EXE_asom"))
}

fn run(cmd: &mut Command) -> Output {
    run_with_pid(cmd).0
}

/// [`run`], also giving the process id (the demo's and the load test's iceoryx2 prefixes
/// carry it).
fn run_with_pid(cmd: &mut Command) -> (Output, u32) {
    let child = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("asom runs");
    let pid = child.id();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{cmd:?} failed: {}", String::from_utf8_lossy(&o.stderr));
    (o, pid)
}

/// A model trained once for the whole test binary, and `asom eval`'s offline decisions.
struct Trained {
    dir: PathBuf,
    model: String,
    /// predicted class of test sequence i, whole sequence observed
    offline: Vec<u64>,
}

fn trained() -> &'static Trained {
    static TRAINED: OnceLock<Trained> = OnceLock::new();
    TRAINED.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        std::fs::write(dir.join("small.toml"), SMALL).unwrap();
        let model = dir.join("m.asom").display().to_string();
        run(asom().args(["train", "--config", dir.join("small.toml").to_str().unwrap(), "--out", &model]).args(DATA));
        let decisions = dir.join("decisions.jsonl");
        run(asom().args(["eval", "--model", &model, "--decisions", decisions.to_str().unwrap()]).args(DATA));
        let offline = offline_decisions(&decisions);
        Trained { dir, model, offline }
    })
}

/// The whole-sequence decision of every test sequence in an `asom eval --decisions` file.
fn offline_decisions(path: &Path) -> Vec<u64> {
    let offline: Vec<u64> = std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["predicted"]["0"].as_u64().unwrap())
        .collect();
    assert_eq!(offline.len(), TEST_SEQUENCES);
    offline
}

/// A spawned process, killed when the test ends however it ends.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Proc {
    fn signal(&self, signal: i32) {
        // SAFETY: kill(2) on a child we own.
        unsafe {
            libc::kill(self.0.id() as libc::pid_t, signal);
        }
    }

    fn wait_exit(&mut self, limit: Duration) -> std::process::ExitStatus {
        let until = Instant::now() + limit;
        loop {
            if let Some(s) = self.0.try_wait().unwrap() {
                return s;
            }
            assert!(Instant::now() < until, "process did not exit within {limit:?}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// A free loopback port and a fresh iceoryx2 prefix for one test.
struct Net {
    endpoint: String,
    prefix: String,
    dir: PathBuf,
}

/// After the test's processes (dropped before it): none of the test's iceoryx2 files stay.
impl Drop for Net {
    fn drop(&mut self) {
        let config = asom_link::IceoryxArgs { iceoryx_prefix: Some(self.prefix.clone()), ..Default::default() }.config().unwrap();
        match asom_link::iceoryx::remove_domain(&config) {
            Ok(asom_link::iceoryx::DomainRemoval::Removed { .. }) => {}
            Ok(in_use) => eprintln!("{}: iceoryx2 files left, {in_use:?}", self.prefix),
            Err(e) => eprintln!("{}: iceoryx2 files left: {e}", self.prefix),
        }
    }
}

/// The iceoryx2 files of a prefix (`asom_link::iceoryx::domain_files`).
fn iceoryx_files(prefix: &str) -> Vec<PathBuf> {
    let config = asom_link::IceoryxArgs { iceoryx_prefix: Some(prefix.to_string()), ..Default::default() }.config().unwrap();
    asom_link::iceoryx::domain_files(&config)
}

fn net(name: &str) -> Net {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let dir = trained().dir.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    Net { endpoint: format!("tcp/127.0.0.1:{port}"), prefix: format!("asomt_{}_{name}", std::process::id()), dir }
}

impl Net {
    fn recognizer(&self, extra: &[&str]) -> Proc {
        self.recognizer_of(&trained().model, extra)
    }

    fn recognizer_of(&self, model: &str, extra: &[&str]) -> Proc {
        let log = std::fs::File::create(self.dir.join("recognizer.log")).unwrap();
        let child = asom()
            .args(["recognizer", "--model", model, "--id", "t", "--listen", &self.endpoint, "--iceoryx-prefix", &self.prefix])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap();
        Proc(child)
    }

    /// `asom record` of final recognitions, waiting until it has seen the recognizer.
    fn record(&self, file: &str) -> (Proc, PathBuf) {
        self.record_with(file, &["--finals-only"])
    }

    /// `asom record` with these extra flags, waiting until it has seen the recognizer.
    fn record_with(&self, file: &str, extra: &[&str]) -> (Proc, PathBuf) {
        let out = self.dir.join(file);
        let child = asom()
            .args(["record", "--exit-with-recognizer", "--connect", &self.endpoint, "--duration", "120"])
            .args(extra)
            .args(["--out", out.to_str().unwrap()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let until = Instant::now() + Duration::from_secs(30);
        while !std::fs::read_to_string(&out).unwrap_or_default().contains("\"alive\":true") {
            assert!(Instant::now() < until, "record never saw the recognizer");
            std::thread::sleep(Duration::from_millis(50));
        }
        (Proc(child), out)
    }

    /// `asom dashboard` with these flags on a free loopback port, and the URL its first line
    /// says it serves at.
    fn dashboard(&self, flags: &[&str]) -> (Proc, String) {
        let mut dashboard = Proc(
            asom()
                .arg("dashboard")
                .args(flags)
                .args(["--http", "127.0.0.1:0"])
                .stdout(Stdio::piped())
                .stderr(std::fs::File::create(self.dir.join("dashboard.log")).unwrap())
                .spawn()
                .unwrap(),
        );
        let mut line = String::new();
        std::io::BufReader::new(dashboard.0.stdout.take().unwrap()).read_line(&mut line).unwrap();
        let url = line.trim().strip_prefix("dashboard: ").unwrap_or_else(|| panic!("unexpected first line {line:?}")).to_string();
        (dashboard, url)
    }

    fn ingest(&self, extra: &[&str]) -> Command {
        let mut c = asom();
        c.args(["ingest", "--iceoryx-prefix", &self.prefix]).args(extra).stdout(Stdio::null());
        c
    }

    fn replay(&self) -> Output {
        run(self.ingest(&["--source", "replay", "--concurrency", "8"]).args(DATA))
    }

    fn status(&self) -> serde_json::Value {
        let o = run(asom().args(["status", "--connect", &self.endpoint]));
        let all: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        all[0].clone()
    }

    /// Waits until the recognizer has taken `frames` frames in all (it publishes a fresh status
    /// every 100 ms).
    /// The test split's sequences as `asom ingest` stdin lines (`lines`, stream `base + i`
    /// for sequence i) into a recognizer started with `extra`: nothing rejected, and every
    /// final is the offline decision `offline[i]`.
    fn finals_through_stdin(&self, extra: &[&str], lines: &[u8], base: u64, offline: &[u64]) {
        let mut recognizer = self.recognizer(extra);
        let (mut record, out) = self.record("finals.jsonl");
        let mut ingest = self.ingest(&["--source", "stdin"]).stdin(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap();
        std::io::Write::write_all(ingest.stdin.as_mut().unwrap(), lines).unwrap();
        drop(ingest.stdin.take());
        assert!(ingest.wait().unwrap().success());
        let status = self.wait_accepted(total_frames());
        assert_eq!(status["counters"]["frames_rejected"], serde_json::json!({}), "{}", status["counters"]);
        recognizer.signal(libc::SIGTERM);
        assert!(recognizer.wait_exit(Duration::from_secs(10)).success());
        assert!(record.wait_exit(Duration::from_secs(10)).success());
        let all = finals(&out);
        assert_eq!(all.len(), TEST_SEQUENCES);
        for p in all {
            let index = (p["stream_id"].as_u64().unwrap() - base) as usize;
            assert_eq!(p["kind"], "final_end", "{p}");
            assert_eq!(p["action"].as_u64().unwrap(), offline[index], "sequence {index}: live and offline differ");
        }
    }

    fn wait_accepted(&self, frames: u64) -> serde_json::Value {
        let until = Instant::now() + Duration::from_secs(30);
        loop {
            let s = self.status();
            if s["counters"]["frames_accepted"].as_u64().unwrap() >= frames {
                return s;
            }
            assert!(Instant::now() < until, "recognizer stuck at {}", s["counters"]);
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// The Zenoh config of a test's own peer connecting to `endpoint`: the project's loopback
/// defaults (multicast scouting off, no listener).
fn peer_of(endpoint: &str) -> zenoh::Config {
    asom_link::ZenohArgs { connect: vec![endpoint.to_string()], ..Default::default() }.config(asom_link::Role::Client).unwrap()
}

fn finals(path: &Path) -> Vec<serde_json::Value> {
    let file = std::fs::File::open(path).unwrap();
    std::io::BufReader::new(file)
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(&l.unwrap()).unwrap())
        .filter_map(|v| v.get("prediction").cloned())
        .collect()
}

/// Stream i of a replay is test sequence i: every final recognition must be the offline one.
fn assert_matches_offline(finals: &[serde_json::Value], base: u64) {
    let mine: Vec<&serde_json::Value> = finals
        .iter()
        .filter(|p| (base..base + TEST_SEQUENCES as u64).contains(&p["stream_id"].as_u64().unwrap()))
        .collect();
    let told = |p: &&serde_json::Value| format!("{}:{}:{}", p["stream_id"], p["kind"], p["frames_observed"]);
    assert_eq!(mine.len(), TEST_SEQUENCES, "one final recognition per replayed sequence (stream:kind:frames) {:?}", mine.iter().map(told).collect::<Vec<_>>());
    for p in mine {
        let index = (p["stream_id"].as_u64().unwrap() - base) as usize;
        assert_eq!(p["kind"], "final_end", "{p}");
        assert_eq!(p["frames_simulated"], 0);
        assert_eq!(p["action"].as_u64().unwrap(), trained().offline[index], "sequence {index}: streamed and offline decisions differ");
    }
}

fn total_frames() -> u64 {
    test_split().frame_count() as u64
}

/// The test split, loaded the way the ingest loads it.
fn test_split() -> asom_model::Dataset {
    let args = asom_data::select::DataArgs {
        dataset: "synthetic".into(),
        data_dir: None,
        coordinates: asom_data::select::CoordinatesArg::Real3d,
        split: asom_data::select::SplitArg::CrossSubject,
        split_seed: 1,
        test_subjects: vec![4],
        joining: Default::default(),
        synthetic: asom_data::select::SyntheticArgs { data_seed: 7, subjects: 4, repetitions: 3, continuous_streams: 2, synthetic_actions: 8 },
    };
    args.train_test().unwrap().1
}

#[test]
fn a_replay_through_the_service_decides_as_asom_eval_and_loses_no_frame() {
    let net = net("replay");
    let recognizer = net.recognizer(&[]);
    let (mut record, out) = net.record("finals.jsonl");
    net.replay();
    let status = net.wait_accepted(total_frames());
    let counters = &status["counters"];
    assert_eq!(counters["frames_accepted"].as_u64().unwrap(), total_frames(), "{counters}");
    assert_eq!(counters["frames_missing"], 0, "frames lost at nominal rate: {counters}");
    assert_eq!(counters["frames_rejected"], serde_json::json!({}));
    assert_eq!(counters["finals_published"].as_u64().unwrap(), TEST_SEQUENCES as u64);
    assert_eq!(status["model"]["classes"].as_array().unwrap().len(), 8);
    assert_eq!(status["model"]["members"], 1, "one model answers: {}", status["model"]);
    recognizer.signal(libc::SIGTERM);
    let mut recognizer = recognizer;
    assert!(recognizer.wait_exit(Duration::from_secs(10)).success(), "recognizer exits cleanly on SIGTERM");
    assert!(record.wait_exit(Duration::from_secs(10)).success(), "record exits when the recognizer leaves");
    assert_matches_offline(&finals(&out), 0);
}

#[test]
fn bad_frames_and_payloads_are_counted_while_other_streams_carry_on() {
    let net = net("bad");
    let recognizer = net.recognizer(&["--zenoh-frames"]);
    let (mut record, out) = net.record("finals.jsonl");

    // A hostile Zenoh publisher sends junk while the replay runs.
    let endpoint = net.endpoint.clone();
    let junk = std::thread::spawn(move || {
        use zenoh::Wait;
        let session = zenoh::open(peer_of(&endpoint)).wait().unwrap();
        std::thread::sleep(Duration::from_millis(500));
        let keys = asom_proto::Keys::default();
        let mut good = asom_proto::SkeletonFrame::new(900, 0, asom_proto::LayoutId::KinectV1);
        for (j, p) in good.positions.iter_mut().enumerate() {
            let j = j as f32;
            *p = [0.4 * j.sin(), 0.5 * (1.3 * j).cos(), 2.5 + 0.01 * j]; // no three joints on a line
        }
        let mut sent = Vec::new();
        for i in 0..20u64 {
            session.put(keys.frames(900), vec![0xAB; (i * 37 % 700) as usize]).wait().unwrap(); // wrong length
            let mut nan = good;
            nan.stream_id = 901;
            nan.sequence = i;
            nan.positions[4][1] = f32::NAN;
            session.put(keys.frames(901), nan.to_bytes().to_vec()).wait().unwrap();
            let mut layout = good;
            layout.stream_id = 902;
            layout.layout_id = asom_proto::LayoutId::Florence as u32;
            layout.joint_count = 15;
            session.put(keys.frames(902), layout.to_bytes().to_vec()).wait().unwrap();
            let mut unknown = good;
            unknown.stream_id = 903;
            unknown.layout_id = 77;
            session.put(keys.frames(903), unknown.to_bytes().to_vec()).wait().unwrap();
            // A layout file's id the recognizer was not given, and a lost body.
            let mut user = good;
            user.stream_id = 905;
            user.layout_id = 0x8000_0077;
            session.put(keys.frames(905), user.to_bytes().to_vec()).wait().unwrap();
            let mut lost = good;
            lost.stream_id = 906;
            lost.positions = [[0.0; 3]; asom_proto::MAX_JOINTS];
            session.put(keys.frames(906), lost.to_bytes().to_vec()).wait().unwrap();
            sent.push(i);
            std::thread::sleep(Duration::from_millis(20));
        }
        // Out of order and repeated sequence numbers on one stream (two accepted, two not).
        for s in [5u64, 6, 6, 2] {
            let mut f = good;
            f.stream_id = 904;
            f.sequence = s;
            session.put(keys.frames(904), f.to_bytes().to_vec()).wait().unwrap();
            std::thread::sleep(Duration::from_millis(20));
        }
        // A whole sequence from a publisher still on version 1 of the frame (584 bytes).
        for f in sequence_frames(0, 907) {
            session.put(keys.frames(907), v1_bytes(&f)).wait().unwrap();
        }
        std::thread::sleep(Duration::from_millis(300));
        session.close().wait().unwrap();
    });
    net.replay();
    junk.join().unwrap();
    let v1_frames = sequence_frames(0, 907).len() as u64;
    let status = net.wait_accepted(total_frames() + 2 + v1_frames);
    let c = &status["counters"];
    assert_eq!(c["payloads_rejected"], 20, "{c}");
    assert_eq!(c["frames_rejected"]["non_finite"], 20, "{c}");
    assert_eq!(c["frames_rejected"]["layout_mismatch"], 40, "{c}");
    assert_eq!(c["frames_rejected"]["unknown_layout"], 20, "{c}");
    assert_eq!(c["frames_rejected"]["not_tracked"], 20, "{c}");
    assert_eq!(c["frames_rejected"]["duplicate"], 1, "{c}");
    assert_eq!(c["frames_rejected"]["out_of_order"], 1, "{c}");
    assert_eq!(c["frames_accepted"].as_u64().unwrap(), total_frames() + 2 + v1_frames, "{c}");
    let mut recognizer = recognizer;
    recognizer.signal(libc::SIGTERM);
    assert!(recognizer.wait_exit(Duration::from_secs(10)).success());
    assert!(record.wait_exit(Duration::from_secs(10)).success());
    let all = finals(&out);
    assert_matches_offline(&all, 0);
    let v1: Vec<_> = all.iter().filter(|p| p["stream_id"] == 907).collect();
    assert_eq!(v1.len(), 1, "one final for the version 1 sequence: {v1:?}");
    assert_eq!((v1[0]["kind"].as_str(), v1[0]["frames_observed"].as_u64()), (Some("final_end"), Some(v1_frames)));
    assert_eq!(v1[0]["action"].as_u64().unwrap(), trained().offline[0], "version 1 frames decided as asom eval decides their sequence");
    // Stream 904 has no START / END: a continuous stream, whose two accepted frames never
    // moved. No action began in it, so shutdown has no final to give it (before continuous
    // streams, it got one for the "sequence" of its two frames).
    assert!(!all.iter().any(|p| p["stream_id"] == 904), "a final for a stream in which no action began");
}

/// A continuous stream nobody cut into sequences, through `asom ingest` (JSON Lines on stdin,
/// no START / END): the recognizer finds the same segments and gives every frame the answer
/// `asom eval --continuous` gives it offline.
#[test]
fn a_continuous_stream_through_the_ingest_gets_the_answers_asom_eval_gives_it() {
    let (_, confidence) = continuous_online_equals_offline("continuous", &trained().model);
    assert_eq!(confidence, "margin");
}

/// The same with a calibrated model that answers "unknown" below a probability: the same
/// states and, to the bit, the same confidences (probabilities) on every frame.
#[test]
fn a_calibrated_models_confidences_and_unknowns_through_the_ingest_are_asom_evals() {
    let dir = tempfile::tempdir().unwrap();
    let calibrated = dir.path().join("calibrated.asom");
    // Validation performers of subjects 5 and 6, whom the model (subjects 1-3) never saw.
    let o = run(asom().args(["calibrate", "--model", &trained().model, "--out", calibrated.to_str().unwrap(), "--unknown-confidence", "0.6"]).args([
        "--subjects", "6", "--test-subjects", "5,6", "--continuous-streams", "2", "--json",
    ]));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(summary["readings"].as_u64().unwrap() >= 50 && summary["auroc"].as_f64().unwrap() > 0.5, "{summary}");
    let (states, confidence) = continuous_online_equals_offline("calibrated", calibrated.to_str().unwrap());
    assert_eq!(confidence, "probability", "the status says what the confidence is");
    assert!(states.iter().any(|s| s == "unknown") && states.iter().any(|s| s == "action"), "{states:?}");
}

/// The same with a model whose departure readout names each segment's first frames, read with
/// configs/demo.toml's onset settings (one-frame onsets, a pre-roll of 4): the live
/// recognizer's answers and segments are `asom eval --continuous`'s.
#[test]
fn a_continuous_stream_named_by_its_departure_through_the_ingest_gets_asom_evals_answers() {
    let dir = tempfile::tempdir().unwrap();
    let (config, model) = (dir.path().join("departure.toml"), dir.path().join("departure.asom"));
    let departure = "[departure]\nframes = 12\nunit = \"whole\"\ntiming = \"pooled\"\n[segment]\nonset_frames = 1\npre_roll = 4\n";
    std::fs::write(&config, format!("{SMALL}{departure}")).unwrap();
    run(asom().args(["train", "--config", config.to_str().unwrap(), "--out", model.to_str().unwrap()]).args(DATA));
    let info: serde_json::Value = serde_json::from_slice(&run(asom().args(["info", model.to_str().unwrap(), "--json"])).stdout).unwrap();
    assert_eq!(info["departure_frames"], 12, "{info}");
    let (states, _) = continuous_online_equals_offline("departure", model.to_str().unwrap());
    assert!(states.iter().any(|s| s == "action"), "{states:?}");
}

/// With answers four frames late (`segment.answer_lag = 4`, through `--segment-config`, as
/// configs/demo.toml has it): every frame's partial, named by that frame, is the answer
/// `asom eval --continuous` gives it, the finals are its finals, and some frames answered
/// "no action" without the lag now name an action.
#[test]
fn a_continuous_stream_answered_four_frames_late_through_the_ingest_gets_asom_evals_answers() {
    let dir = tempfile::tempdir().unwrap();
    let lagged = dir.path().join("lagged.toml");
    std::fs::write(&lagged, "[segment]\nonset_frames = 1\npre_roll = 4\nanswer_lag = 4\n").unwrap();
    let now = dir.path().join("now.toml");
    std::fs::write(&now, "[segment]\nonset_frames = 1\npre_roll = 4\n").unwrap();
    let data = [&DATA[..], &["--continuous-streams", "1"]].concat();
    let (late, _, partials) = continuous_online_equals_offline_of("lagged", &trained().model, &data, &["--segment-config", lagged.to_str().unwrap()]);
    let (prompt, _, _) = continuous_online_equals_offline_of("unlagged", &trained().model, &data, &["--segment-config", now.to_str().unwrap()]);
    assert_eq!(partials, late.len(), "with the lag every frame has a partial of its own");
    assert_eq!(late.len(), prompt.len());
    assert!(late.iter().zip(&prompt).any(|(l, p)| l == "action" && p == "no_action"), "the lag named no frame sooner");
}

/// A Florence 3D actor's recordings joined into a stream (real data: a seated "stand up"
/// follows its "sit down"), read with configs/segment-florence.toml (a seat held still ends an
/// action, one-frame onsets, lingering finals): the recognizer finds the segments and gives
/// the answers `asom eval --continuous` gives. Skipped without `ASOM_DATA_DIR`.
#[test]
fn a_florence_stream_read_with_its_segment_file_through_the_ingest_gets_asom_evals_answers() {
    if std::env::var_os("ASOM_DATA_DIR").is_none() {
        eprintln!("skipped: no ASOM_DATA_DIR");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (config, model) = (dir.path().join("florence.toml"), dir.path().join("florence.asom"));
    let reduced = "[preprocess]\nattention = \"all\"\nmirror = \"canonical\"\n[asom]\nepochs = 5\n[ordered]\nembedding = \"posture\"\nk_max = 10\n[som]\nepochs = 60\nsigma = 1e6\n[output]\nclassifier = \"softmax\"\n";
    std::fs::write(&config, reduced).unwrap();
    run(asom().args(["train", "--config", config.to_str().unwrap(), "--dataset", "florence", "--test-subjects", "8,9,10", "--out", model.to_str().unwrap()]));
    let segment_file = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/segment-florence.toml");
    let reading = ["--segment-config", segment_file];
    continuous_online_equals_offline_of("florence", model.to_str().unwrap(), &["--dataset", "florence", "--test-subjects", "8"], &reading);
}

/// Streams one continuous test stream through ingest and recognizer and checks every frame's
/// answer, state and confidence and every segment against `asom eval --continuous`; returns
/// the states seen and what the status says the confidence is.
fn continuous_online_equals_offline(name: &str, model: &str) -> (Vec<String>, String) {
    let data = [&DATA[..], &["--continuous-streams", "1"]].concat();
    let (states, confidence, _) = continuous_online_equals_offline_of(name, model, &data, &[]);
    (states, confidence)
}

/// The same for the streams `data` (`asom streams` flags, one stream) read with `reading`
/// (flags that both `asom eval` and `asom recognizer` take, e.g. `--segment-config`); also
/// returns how many partials came.
fn continuous_online_equals_offline_of(name: &str, model: &str, data: &[&str], reading: &[&str]) -> (Vec<String>, String, usize) {
    let net = net(name);
    let streams = net.dir.join("streams.jsonl");
    run(asom().args(["streams", "--out", streams.to_str().unwrap()]).args(data));
    let decisions = net.dir.join("continuous-decisions.jsonl");
    let eval = ["eval", "--model", model, "--continuous", "--split", "all", "--dataset", streams.to_str().unwrap()];
    run(asom().args(eval).args(reading).args(["--decisions", decisions.to_str().unwrap()]));
    let offline: Vec<serde_json::Value> =
        std::fs::read_to_string(&decisions).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let answers: Vec<&serde_json::Value> = offline.iter().filter(|d| d.get("frame").is_some()).collect();
    let segments: Vec<(u64, serde_json::Value)> =
        offline.iter().filter_map(|d| Some((d.get("segment")?[0].as_u64()?, d["final"].clone()))).collect();
    // The same frames as ingest lines: one stream, no marks.
    let lines: String = std::fs::read_to_string(&streams)
        .unwrap()
        .lines()
        .map(|l| {
            let row: serde_json::Value = serde_json::from_str(l).unwrap();
            format!("{}\n", serde_json::json!({ "stream": 1, "layout": row["layout"], "joints": row["joints"] }))
        })
        .collect();
    assert_eq!(lines.lines().count(), answers.len());

    let mut recognizer = net.recognizer_of(model, reading);
    // Every prediction, not only the finals.
    let (mut record, out) = net.record_with("all-predictions.jsonl", &[]);
    let mut ingest = net.ingest(&["--source", "stdin"]).stdin(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap();
    std::io::Write::write_all(ingest.stdin.as_mut().unwrap(), lines.as_bytes()).unwrap();
    drop(ingest.stdin.take());
    assert!(ingest.wait().unwrap().success());
    let status = net.wait_accepted(answers.len() as u64);
    recognizer.signal(libc::SIGTERM);
    assert!(recognizer.wait_exit(Duration::from_secs(10)).success());
    assert!(record.wait_exit(Duration::from_secs(10)).success());

    let mut live: Vec<serde_json::Value> = finals(&out).into_iter().filter(|p| p["stream_id"] == 1).collect();
    live.sort_by_key(|p| p["frame_sequence"].as_u64().unwrap());
    // A frame's answer is its partial, or the final of the segment it ended (without an
    // answer lag an ending frame has no partial of its own; with one, every frame has).
    let mut by_frame: std::collections::BTreeMap<u64, &serde_json::Value> = std::collections::BTreeMap::new();
    for kind in ["final_segment", "partial"] {
        for p in live.iter().filter(|p| p["kind"] == kind) {
            by_frame.insert(p["frame_sequence"].as_u64().unwrap(), p);
        }
    }
    let per_frame: Vec<&serde_json::Value> = by_frame.into_values().collect();
    assert_eq!(per_frame.len(), answers.len(), "one answer per frame");

    for (i, (p, offline)) in per_frame.iter().zip(&answers).enumerate() {
        assert_eq!(p["frame_sequence"].as_u64().unwrap(), i as u64);
        let asserted = if p["state"] == "action" { p["action"].clone() } else { serde_json::Value::Null };
        assert_eq!(asserted, offline["asserted"], "frame {i}: {p}");
        if p["state"] == "no_action" {
            assert!(offline["named"].is_null(), "frame {i}: {p}");
        } else {
            assert_eq!((&p["action"], p["confidence"].as_f64()), (&offline["named"], offline["confidence"].as_f64()), "frame {i}: {p}");
        }
    }
    let live_segments: Vec<(u64, serde_json::Value)> = live
        .iter()
        .filter(|p| p["kind"] == "final_segment" || p["kind"] == "final_source_stopped" || p["kind"] == "final_expired")
        .map(|p| (p["segment_onset_sequence"].as_u64().unwrap(), if p["state"] == "action" { p["action"].clone() } else { serde_json::Value::Null }))
        .collect();
    assert_eq!(live_segments, segments, "the same segments with the same finals");
    assert!(segments.len() >= 3, "{segments:?}");
    let states = per_frame.iter().map(|p| p["state"].as_str().unwrap().to_string()).collect();
    let partials = live.iter().filter(|p| p["kind"] == "partial").count();
    (states, status["model"]["confidence"].as_str().unwrap_or_default().to_string(), partials)
}


#[test]
fn either_process_restarts_after_kill_9_without_clean_up() {
    let net = net("restart");
    let mut recognizer = net.recognizer(&[]);
    let (_record, _) = net.record("first.jsonl");
    // A consumer that stays through everything: it must see the token go and come back.
    let follower_out = net.dir.join("follower.jsonl");
    let _follower = Proc(
        asom()
            .args(["record", "--finals-only", "--connect", &net.endpoint, "--duration", "120", "--out", follower_out.to_str().unwrap()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );

    // Ingest killed mid-stream: its open streams expire, the next ingest connects as if new.
    let mut ingest = Proc(net.ingest(&["--source", "synthetic", "--streams", "4", "--duration", "30"]).args(DATA).spawn().unwrap());
    let until = Instant::now() + Duration::from_secs(20);
    while net.status()["counters"]["frames_accepted"].as_u64().unwrap() < 40 {
        assert!(Instant::now() < until, "the first ingest never got going");
        std::thread::sleep(Duration::from_millis(100));
    }
    ingest.signal(libc::SIGKILL);
    ingest.wait_exit(Duration::from_secs(5));
    let until = Instant::now() + Duration::from_secs(10);
    while !net.status()["streams"].as_array().unwrap().is_empty() {
        assert!(Instant::now() < until, "orphaned streams never expired");
        std::thread::sleep(Duration::from_millis(200));
    }
    assert_eq!(net.status()["counters"]["streams_expired"], 4);
    let before = net.status()["counters"]["frames_accepted"].as_u64().unwrap();
    let (mut record, out) = net.record("after-ingest-restart.jsonl");
    run(net.ingest(&["--source", "replay", "--concurrency", "8", "--stream-base", "100"]).args(DATA));
    net.wait_accepted(before + total_frames());

    // Recognizer killed: a new one starts on the same prefix and port, and the next ingest
    // reaches it.
    recognizer.signal(libc::SIGKILL);
    recognizer.wait_exit(Duration::from_secs(5));
    assert!(record.wait_exit(Duration::from_secs(15)).success(), "record sees the killed recognizer's token go");
    assert_matches_offline(&finals(&out), 100);
    let mut recognizer = net.recognizer(&[]);
    let (mut record, out) = net.record("after-recognizer-restart.jsonl");
    run(net.ingest(&["--source", "replay", "--concurrency", "8", "--stream-base", "200"]).args(DATA));
    net.wait_accepted(total_frames());
    recognizer.signal(libc::SIGTERM);
    assert!(recognizer.wait_exit(Duration::from_secs(10)).success());
    assert!(record.wait_exit(Duration::from_secs(10)).success());
    assert_matches_offline(&finals(&out), 200);
    // The follower saw up, down (kill -9), up (restart), down (SIGTERM), and never crashed.
    wait_until(Duration::from_secs(10), "the follower to see the last token go", || {
        std::fs::read_to_string(&follower_out).unwrap_or_default().matches("\"alive\":false").count() >= 2
    });
    let text = std::fs::read_to_string(&follower_out).unwrap();
    let states: Vec<bool> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| v.get("alive").and_then(|a| a.as_bool()))
        .collect();
    assert_eq!(states, vec![true, false, true, false], "{text}");
    // ...and it received every final of both replays, before and after the restart.
    let followed = finals(&follower_out);
    for base in [100u64, 200] {
        let n = followed.iter().filter(|p| (base..base + TEST_SEQUENCES as u64).contains(&p["stream_id"].as_u64().unwrap())).count();
        assert_eq!(n, TEST_SEQUENCES, "the follower missed finals of the replay at {base}");
    }
    // The killed processes' files were reclaimed by the next start on the prefix, and the
    // clean exits removed their own: only the domain's node counter is left, and it goes
    // with the domain.
    let left = iceoryx_files(&net.prefix);
    assert!(left.len() == 1 && left[0].to_string_lossy().ends_with(".global_mgmt"), "left after kill -9, restart and clean exits: {left:?}");
    let config = asom_link::IceoryxArgs { iceoryx_prefix: Some(net.prefix.clone()), ..Default::default() }.config().unwrap();
    assert_eq!(asom_link::iceoryx::remove_domain(&config).unwrap(), asom_link::iceoryx::DomainRemoval::Removed { dead_nodes: 0 });
    assert_eq!(iceoryx_files(&net.prefix), Vec::<PathBuf>::new());
}

#[test]
fn the_demo_runs_its_live_part_as_processes_and_exits_cleanly() {
    let net = net("demo");
    let port = net.endpoint.rsplit(':').next().unwrap().to_string();
    let out = net.dir.join("out");
    let config = trained().dir.join("small.toml");
    let (o, pid) = run_with_pid(asom()
        .args(["demo", "--config", config.to_str().unwrap(), "--subjects", "4", "--train-subjects", "3", "--repetitions", "2"])
        .args(["--out-dir", out.to_str().unwrap(), "--streams", "3", "--live-seconds", "3", "--port", &port]));
    assert_eq!(iceoryx_files(&format!("asom_demo_{pid}")), Vec::<PathBuf>::new(), "the demo left iceoryx2 files");
    let text = String::from_utf8_lossy(&o.stdout);
    // Off a terminal the watch prints one line per final recognition, then its summary.
    assert!(text.contains("recognizer demo is up"), "{text}");
    assert!(text.matches("stream ").count() >= 3, "{text}");
    assert!(text.contains("watch: ") && text.contains("final recognitions"), "{text}");
    assert!(text.contains("every process exited cleanly"), "{text}");
    // The second run reuses the models.
    let again = run(asom()
        .args(["demo", "--config", config.to_str().unwrap(), "--subjects", "4", "--train-subjects", "3", "--repetitions", "2"])
        .args(["--out-dir", out.to_str().unwrap(), "--no-live", "-v"]));
    assert!(String::from_utf8_lossy(&again.stderr).contains("reusing"), "{}", String::from_utf8_lossy(&again.stderr));
}

/// The Python examples (examples/python) against the real recognizer: a publisher sending
/// frames with `iceoryx2` from PyPI, a subscriber decoding predictions with `eclipse-zenoh`.
/// CI installs both (`.ci/run`) and sets ASOM_REQUIRE_PYTHON=1; elsewhere the test says it
/// was skipped when they are missing.
#[test]
fn python_examples_publish_frames_and_decode_predictions() {
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/python");
    let have = Command::new("python3").args(["-c", "import iceoryx2, zenoh"]).output().is_ok_and(|o| o.status.success());
    if !have {
        assert!(std::env::var_os("ASOM_REQUIRE_PYTHON").is_none(), "ASOM_REQUIRE_PYTHON is set but python3 cannot import iceoryx2 and zenoh");
        eprintln!("skipped: python3 with the iceoryx2 and eclipse-zenoh packages is not installed (pip install iceoryx2==0.10.0 eclipse-zenoh==1.10.2)");
        return;
    }
    let net = net("python");
    let mut recognizer = net.recognizer(&[]);
    let (_record, _) = net.record("ready.jsonl"); // returns once the recognizer is up
    let subscriber = Command::new("python3")
        .arg(examples.join("subscriber.py"))
        .args(["--connect", &net.endpoint, "--finals", "1", "--timeout", "60", "--postures"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let subscriber = Proc(subscriber);
    std::thread::sleep(Duration::from_secs(2)); // let the subscriber's session meet the recognizer
    let o = Command::new("python3")
        .arg(examples.join("publisher.py"))
        .args(["--prefix-iceoryx", &net.prefix, "--stream", "77", "--frames", "40"])
        .output()
        .unwrap();
    assert!(o.status.success(), "publisher.py: {}", String::from_utf8_lossy(&o.stderr));
    let status = net.wait_accepted(40);
    assert_eq!(status["counters"]["frames_rejected"], serde_json::json!({}), "{}", status["counters"]);
    let mut subscriber = subscriber;
    assert!(subscriber.wait_exit(Duration::from_secs(30)).success(), "subscriber.py saw no final recognition");
    let mut text = String::new();
    std::io::Read::read_to_string(subscriber.0.stdout.as_mut().unwrap(), &mut text).unwrap();
    let mut predictions: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    // Last, the model's postures as asom_wire.decode_postures read them.
    let postures = predictions.pop().unwrap();
    let model = asom_model::Pipeline::load(Path::new(&trained().model)).unwrap();
    let grid = model.first_layer_grid();
    assert_eq!(postures["postures"]["map_rows"], grid.rows, "{postures}");
    assert_eq!(postures["postures"]["map_cols"], grid.cols, "{postures}");
    assert_eq!(postures["postures"]["layout"], "kinect-v1", "{postures}");
    assert_eq!(postures["postures"]["joints"].as_array().unwrap().len(), model.neuron_postures().joints.len(), "{postures}");
    let last = predictions.last().unwrap();
    assert_eq!(last["stream_id"], 77);
    assert_eq!(last["kind"], "final_end");
    assert_eq!(last["frames_observed"], 40);
    assert_eq!(last["scores"].as_array().unwrap().len(), 8);
    assert!(predictions.iter().any(|p| p["kind"] == "partial" && p["frames_simulated"].as_u64().unwrap() > 0));
    recognizer.signal(libc::SIGTERM);
    assert!(recognizer.wait_exit(Duration::from_secs(10)).success());
}

/// Joints lost as a tracker loses them (at the origin, confidence 0, in half-second bursts),
/// sent through `asom ingest`'s stdin to a recognizer started with `--min-confidence 0.5`:
/// every final is what `asom eval --dropout burst:0.3 --min-confidence 0.5` decides on the
/// same frames (the fill rule, live as offline).
#[test]
fn joints_sent_with_a_low_confidence_are_filled_live_as_asom_eval_fills_them() {
    let net = net("fill");
    let mut test = test_split();
    let confidence = asom_data::dropout::lose_joints(&mut test.sequences, asom_data::dropout::Dropout::Burst(0.3), 5);
    let decisions = net.dir.join("decisions.jsonl");
    let lossy = ["--dropout", "burst:0.3", "--dropout-seed", "5", "--min-confidence", "0.5"];
    run(asom().args(["eval", "--model", &trained().model, "--decisions", decisions.to_str().unwrap()]).args(lossy).args(DATA));
    let offline = offline_decisions(&decisions);
    // The fill matters here: read as sent, the same frames decide otherwise.
    let as_sent = net.dir.join("as-sent.jsonl");
    run(asom().args(["eval", "--model", &trained().model, "--decisions", as_sent.to_str().unwrap()]).args(&lossy[..4]).args(DATA));
    assert_ne!(offline_decisions(&as_sent), offline, "filling changed no decision: the test could not tell");
    let mut lines = String::new();
    for (i, (s, conf)) in test.sequences.iter().zip(&confidence).enumerate() {
        let last = s.sequence.frames.len() - 1;
        for (k, (joints, c)) in s.sequence.frames.iter().zip(conf).enumerate() {
            let joints: Vec<[f32; 3]> = joints.iter().map(|p| [p.x, p.y, p.z]).collect();
            let line = serde_json::json!({ "stream": 700 + i, "layout": "kinect-v1", "joints": joints, "confidence": c, "start": k == 0, "end": k == last });
            lines.push_str(&format!("{line}\n"));
        }
    }
    assert!(confidence.iter().flatten().flatten().any(|&c| c == 0.0), "joints were lost");

    net.finals_through_stdin(&["--min-confidence", "0.5"], lines.as_bytes(), 700, &offline);
}

/// MediaPipe Pose landmarks (written here: the test split re-expressed in MediaPipe's 33
/// landmarks with its y-down axes) through `examples/python/mediapipe_bridge.py` into `asom
/// ingest`'s stdin and a recognizer of a Kinect v1 model that accepts `mediapipe-pose`: every
/// final is what `asom eval` decides on the same frames written as recordings of that layout.
#[test]
fn mediapipe_landmarks_through_the_bridge_are_recognised_as_asom_eval_recognises_them() {
    let bridge = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/python/mediapipe_bridge.py");
    if Command::new("python3").arg("--version").output().is_err() {
        assert!(std::env::var_os("ASOM_REQUIRE_PYTHON").is_none(), "ASOM_REQUIRE_PYTHON is set but there is no python3");
        return;
    }
    let net = net("mediapipe");
    let test = test_split();
    let mediapipe = asom_model::JointLayout::builtin("mediapipe-pose").unwrap();
    let mapping = asom_model::layout::JointMapping::between(&test.layout, &mediapipe).unwrap();
    let test = test.remapped(&mapping, mediapipe);
    let mut landmarks = String::new();
    for (i, s) in test.sequences.iter().enumerate() {
        for joints in &s.sequence.frames {
            let y_down: Vec<[f32; 4]> = joints.iter().map(|p| [p.x, -p.y, -p.z, 0.9]).collect();
            landmarks.push_str(&format!("{}\n", serde_json::json!({"stream": 500 + i, "landmarks": y_down})));
        }
    }
    let landmarks_file = net.dir.join("landmarks.jsonl");
    std::fs::write(&landmarks_file, landmarks).unwrap();
    let recordings_file = net.dir.join("mediapipe.jsonl");
    let mut recordings = Vec::new();
    asom_data::generic::write_jsonl(&test, "mediapipe-pose", &mut recordings).unwrap();
    std::fs::write(&recordings_file, recordings).unwrap();
    let decisions = net.dir.join("decisions.jsonl");
    run(asom().args(["eval", "--model", &trained().model, "--dataset", recordings_file.to_str().unwrap(), "--split", "all"]).args(["--decisions", decisions.to_str().unwrap()]));
    let offline = offline_decisions(&decisions);

    let converted = Command::new("python3").arg(&bridge).args(["--landmarks", landmarks_file.to_str().unwrap(), "--marked"]).output().unwrap();
    assert!(converted.status.success(), "mediapipe_bridge.py: {}", String::from_utf8_lossy(&converted.stderr));
    net.finals_through_stdin(&["--accept-layout", "mediapipe-pose"], &converted.stdout, 500, &offline);
}

#[test]
fn a_stalled_consumer_cannot_hold_the_recognizer_back() {
    let net = net("stalled");
    let mut recognizer = net.recognizer(&[]);
    // A consumer that takes one sample and then never returns from its callback: its Zenoh
    // session stops reading, its queue at the recognizer fills, and the recognizer drops for
    // it (congestion control Drop) instead of waiting.
    let endpoint = net.endpoint.clone();
    let (stalled_tx, stalled_rx) = std::sync::mpsc::channel::<()>();
    let stalled = std::thread::spawn(move || {
        use zenoh::Wait;
        let session = zenoh::open(peer_of(&endpoint)).wait().unwrap();
        let gate = std::sync::Mutex::new(Some(stalled_tx));
        let _subscriber = session
            .declare_subscriber("asom/**")
            .callback(move |_sample| {
                if let Some(tx) = gate.lock().unwrap().take() {
                    let _ = tx.send(());
                }
                std::thread::sleep(Duration::from_secs(3600));
            })
            .wait()
            .unwrap();
        std::thread::sleep(Duration::from_secs(3600));
    });
    let (mut record, out) = net.record("finals.jsonl");
    net.replay();
    stalled_rx.recv_timeout(Duration::from_secs(30)).expect("the stalled consumer got its first sample");
    let status = net.wait_accepted(total_frames());
    assert_eq!(status["counters"]["frames_missing"], 0, "{}", status["counters"]);
    recognizer.signal(libc::SIGTERM);
    assert!(recognizer.wait_exit(Duration::from_secs(15)).success(), "shutdown is not held up by the stalled consumer");
    assert!(record.wait_exit(Duration::from_secs(10)).success());
    assert_matches_offline(&finals(&out), 0);
    drop(stalled); // the thread sleeps on; the test process exits under it
}

#[test]
fn the_load_test_measures_every_hop_and_plots_latency() {
    let net = net("load");
    let port = net.endpoint.rsplit(':').next().unwrap().to_string();
    let out = net.dir.join("out");
    let (o, pid) = run_with_pid(asom()
        .args(["loadtest", "--model", &trained().model, "--streams", "6", "--fps", "30", "--seconds", "2", "--port", &port])
        .args(["--out-dir", out.to_str().unwrap(), "--json"]));
    assert_eq!(iceoryx_files(&format!("asom_load_{pid}")), Vec::<PathBuf>::new(), "the load test left iceoryx2 files");
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let hops = &report["hops"];
    let sent = hops["frames_sent_by_ingest"].as_u64().unwrap();
    // 6 streams x 30 fps x 2 s, give or take the last frame period.
    assert!((350..=361).contains(&sent), "{hops}");
    assert_eq!(hops["frames_received_by_recognizer"], sent, "{hops}");
    assert_eq!(hops["lost_ingest_to_recognizer"], 0);
    assert_eq!(hops["frames_missing_at_recognizer"], 0);
    assert_eq!(hops["lost_recognizer_to_subscriber"], 0, "{hops}");
    assert!(hops["predictions_received"].as_u64().unwrap() >= sent);
    assert!(report["latency_ms"]["p50"].as_f64().unwrap() > 0.0);
    assert!(report["recognizer"]["peak_rss_mib"].as_f64().unwrap() > 1.0);
    // The engine alone was measured in-process on the very frames the ingest then sent.
    assert_eq!(report["engine"]["frames"].as_u64().unwrap(), sent, "{}", report["engine"]);
    let engine = report["engine_us_per_frame"].as_f64().unwrap();
    let paced = report["engine"]["paced_us_per_frame"].as_f64().unwrap();
    let cpu = report["recognizer_cpu_us_per_frame"].as_f64().unwrap();
    assert!(engine > 0.0 && paced > 0.0 && cpu > 0.0, "{report}");
    assert!((report["overhead_ratio"].as_f64().unwrap() - cpu / engine).abs() < 1e-9 * cpu / engine);
    assert!((report["overhead_ratio_paced"].as_f64().unwrap() - cpu / paced).abs() < 1e-9 * cpu / paced);
    // Where the recognizer's time went, from its own clocks (status counters).
    assert!(report["recognizer_engine_us_per_frame"].as_f64().unwrap() > 0.0, "{report}");
    assert!(report["recognizer_publish_us_per_frame"].as_f64().unwrap() > 0.0, "{report}");
    let threads = report["recognizer_threads_us_per_frame"].as_object().unwrap();
    assert!(threads.keys().any(|name| name.starts_with("engine-")), "the workers' CPU by thread: {threads:?}");
    let cores = report["recognizer_cores"].as_f64().unwrap();
    assert!(cores > 0.0 && cores <= report["engine"]["threads"].as_f64().unwrap(), "{report}");
    assert!(out.join("loadtest.json").exists());
    // The figures need a font (CI installs fonts-dejavu-core); without one they are skipped
    // with a warning and the report above still stands.
    if Path::new("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf").exists() || std::env::var_os("ASOM_FONT").is_some() {
        for figure in ["latency.png", "memory.png"] {
            let png = std::fs::read(out.join(figure)).unwrap();
            assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{figure}");
        }
    } else {
        eprintln!("skipped: no DejaVu Sans font, so the load test drew no figures");
    }
    // With a flood beside the load: the flood is sent and shed, every frame of the load
    // still gets its predictions (the flood's are neither counted nor timed), and nothing
    // is left in shared memory.
    let (o, pid) = run_with_pid(asom()
        .args(["loadtest", "--model", &trained().model, "--streams", "6", "--fps", "30", "--seconds", "2", "--port", &port])
        .args(["--flood", "iceoryx", "--out-dir", out.to_str().unwrap(), "--json"]));
    assert_eq!(iceoryx_files(&format!("asom_load_{pid}")), Vec::<PathBuf>::new(), "the flooded load test left iceoryx2 files");
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let flood = &report["flood"];
    assert_eq!(flood["kind"], "iceoryx", "{flood}");
    assert!(flood["sent"].as_u64().unwrap() > 10_000, "{flood}");
    assert!(flood["frames_shed"].as_u64().unwrap() > 0, "{flood}");
    let sent = report["hops"]["frames_sent_by_ingest"].as_u64().unwrap();
    assert!(report["hops"]["predictions_received"].as_u64().unwrap() >= sent, "{}", report["hops"]);
}

fn free_endpoint() -> String {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    format!("tcp/127.0.0.1:{port}")
}

/// `asom router`, returned once it accepts connections.
fn router(endpoint: &str) -> Proc {
    let p = Proc(asom().args(["router", "--listen", endpoint]).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap());
    let address = endpoint.trim_start_matches("tcp/").to_string();
    wait_until(Duration::from_secs(20), "the router to listen", || std::net::TcpStream::connect(&address).is_ok());
    p
}

fn finals_of_file(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| v.get("prediction").cloned())
        .collect()
}

fn wait_until(limit: Duration, what: &str, done: impl FnMut() -> bool) {
    wait_until_or(limit, what, done, String::new);
}

/// [`wait_until`], failing with `context()` (say, the logs of the processes waited for), so
/// that a timeout on a loaded CI machine says where it stood.
fn wait_until_or(limit: Duration, what: &str, mut done: impl FnMut() -> bool, context: impl Fn() -> String) {
    let until = Instant::now() + limit;
    while !done() {
        assert!(Instant::now() < until, "timed out waiting for {what}\n{}", context());
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The last `lines` lines of a log file (or why it could not be read).
fn log_tail(path: &Path, lines: usize) -> String {
    match std::fs::read_to_string(path) {
        Ok(text) => {
            let all: Vec<&str> = text.lines().collect();
            format!("--- {} (last {} of {} lines)\n{}", path.display(), lines.min(all.len()), all.len(), all[all.len().saturating_sub(lines)..].join("\n"))
        }
        Err(e) => format!("--- {}: {e}", path.display()),
    }
}

/// Waits until `count()` reaches `target`, failing only when it stands still for `stall`: a
/// liveness check that a loaded machine slows down but does not fail (a starved consumer
/// stands still however long one waits).
fn wait_while_progressing(stall: Duration, what: &str, target: usize, mut count: impl FnMut() -> usize) {
    let (mut seen, mut since) = (count(), Instant::now());
    while seen < target {
        assert!(since.elapsed() < stall, "{what}: stood still at {seen} of {target} for {stall:?}");
        std::thread::sleep(Duration::from_millis(100));
        let now = count();
        if now > seen {
            (seen, since) = (now, Instant::now());
        }
    }
}

/// A frame as a version 1 publisher sends it (docs/wire-format.md): the same header, then
/// the positions and confidences of 33 joint slots.
fn v1_bytes(frame: &asom_proto::SkeletonFrame) -> Vec<u8> {
    use asom_proto::{HEADER_BYTES, MAX_JOINTS, V1_MAX_JOINTS};
    let v2 = frame.to_bytes();
    let confidence = HEADER_BYTES + 12 * MAX_JOINTS;
    let mut v1 = v2[..HEADER_BYTES + 12 * V1_MAX_JOINTS].to_vec();
    v1.extend_from_slice(&v2[confidence..confidence + 4 * V1_MAX_JOINTS]);
    assert_eq!(v1.len(), asom_proto::FRAME_V1_BYTES);
    v1
}

/// Frames of test sequence `index` as a capture process publishes them on `stream`.
fn sequence_frames(index: usize, stream: u64) -> Vec<asom_proto::SkeletonFrame> {
    let split = test_split();
    let frames = &split.sequences[index].sequence.frames;
    frames
        .iter()
        .enumerate()
        .map(|(k, joints)| {
            let mut f = asom_proto::SkeletonFrame::new(stream, k as u64, asom_proto::LayoutId::KinectV1);
            for (slot, j) in f.positions.iter_mut().zip(joints) {
                *slot = j.to_array();
            }
            f.source_id = 77;
            f.flags = if k == 0 { asom_proto::SkeletonFrame::START } else { 0 }
                | if k + 1 == frames.len() { asom_proto::SkeletonFrame::END } else { 0 };
            f
        })
        .collect()
}

/// A publisher that never notifies the wake-up service (an older or hand-written one) is
/// still read, and decides as `asom eval`; traces go out only while someone subscribes.
#[test]
fn an_unnotified_publisher_is_read_and_traces_go_only_to_their_subscribers() {
    use iceoryx2::prelude::*;
    let net = net("unnotified");
    let mut recognizer = net.recognizer(&[]);
    let (mut record, out) = net.record("finals.jsonl");
    let config = asom_link::IceoryxArgs { iceoryx_prefix: Some(net.prefix.clone()), ..Default::default() }.config().unwrap();
    let ports = asom_link::iceoryx::open(&config, &asom_proto::Keys::default(), "unnotified-publisher").unwrap();
    let publisher = ports.frames.publisher_builder().create().unwrap();
    wait_until(Duration::from_secs(30), "the recognizer's frame subscriber", || ports.frames.dynamic_config().number_of_subscribers() > 0);
    let send = |frames: &[asom_proto::SkeletonFrame]| {
        for f in frames {
            publisher.send_copy(*f).unwrap();
            std::thread::sleep(Duration::from_millis(2));
        }
    };
    let first = sequence_frames(0, 900);
    send(&first);
    let status = net.wait_accepted(first.len() as u64);
    let counters = &status["counters"];
    assert!(counters["predictions_published"].as_u64().unwrap() >= first.len() as u64, "{counters}");
    assert_eq!(counters["traces_published"], 0, "nobody subscribes to traces: {counters}");

    // Someone subscribes to traces: they start to flow (the first may go by before the
    // subscription reaches the recognizer, so sequences are sent until one arrives).
    let session = zenoh::Wait::wait(zenoh::open(peer_of(&net.endpoint))).unwrap();
    let traces = zenoh::Wait::wait(session.declare_subscriber(asom_proto::Keys::default().all_traces())).unwrap();
    let mut stream = 901;
    let mut sent = first.len() as u64;
    let until = Instant::now() + Duration::from_secs(30);
    while traces.try_recv().ok().flatten().is_none() {
        assert!(Instant::now() < until, "no trace reached a trace subscriber");
        let frames = sequence_frames(1, stream);
        send(&frames);
        sent += frames.len() as u64;
        stream += 1;
    }
    let status = net.wait_accepted(sent);
    assert!(status["counters"]["traces_published"].as_u64().unwrap() > 0, "{}", status["counters"]);
    recognizer.signal(libc::SIGTERM);
    assert!(recognizer.wait_exit(Duration::from_secs(10)).success());
    assert!(record.wait_exit(Duration::from_secs(10)).success());
    let finals = finals(&out);
    let of_first: Vec<_> = finals.iter().filter(|p| p["stream_id"] == 900).collect();
    assert_eq!(of_first.len(), 1, "{finals:?}");
    assert_eq!(of_first[0]["kind"], "final_end");
    assert_eq!(of_first[0]["action"].as_u64().unwrap(), trained().offline[0], "live and offline differ");
}

/// Two recognizers behind a router share the streams (each served exactly once), a stream
/// moves to the survivor when its recognizer is killed, and everyone resumes after the router
/// itself is killed and restarted.
#[test]
fn recognizers_behind_a_router_share_streams_take_over_and_survive_a_router_restart() {
    let dir = trained().dir.join("router");
    std::fs::create_dir_all(&dir).unwrap();
    let hub = free_endpoint();
    let _router = router(&hub);
    let mut router_proc = Some(_router);
    let recognizer = |id: &str| {
        let log = std::fs::File::create(dir.join(format!("recognizer-{id}.log"))).unwrap();
        Proc(
            asom()
                .args(["recognizer", "--model", &trained().model, "--id", id, "--zenoh-mode", "client", "--connect", &hub])
                .args(["--no-iceoryx", "--zenoh-frames", "--share-with-peers", "--idle-timeout", "1"])
                .stdout(Stdio::null())
                .stderr(log)
                .spawn()
                .unwrap(),
        )
    };
    let mut a = recognizer("a");
    let mut b = recognizer("b");
    let out = dir.join("finals.jsonl");
    let _record = Proc(
        asom()
            .args(["record", "--finals-only", "--connect", &hub, "--duration", "120", "--out", out.to_str().unwrap()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    wait_until(Duration::from_secs(30), "record to see both recognizers", || {
        let text = std::fs::read_to_string(&out).unwrap_or_default();
        text.contains("\"recognizer\":\"a\"") && text.contains("\"recognizer\":\"b\"")
    });
    std::thread::sleep(Duration::from_secs(1)); // the recognizers see each other too
    let ingest = |extra: &[&str]| {
        let mut c = asom();
        c.args(["ingest", "--transport", "zenoh", "--connect", &hub]).args(extra).stdout(Stdio::null()).stderr(Stdio::null());
        c
    };

    // 1. Sharing: every replayed sequence is recognised exactly once, by one of the two.
    run(ingest(&["--source", "replay", "--concurrency", "8"]).args(DATA));
    wait_until(Duration::from_secs(20), "24 finals", || finals_of_file(&out).iter().filter(|p| p["kind"] == "final_end").count() >= TEST_SEQUENCES);
    std::thread::sleep(Duration::from_millis(500));
    assert_matches_offline(&finals_of_file(&out), 0);
    let mut statuses: Vec<serde_json::Value> = Vec::new();
    wait_until(Duration::from_secs(20), "both recognizers to answer status", || {
        statuses = serde_json::from_slice(&run(asom().args(["status", "--connect", &hub])).stdout).unwrap();
        statuses.len() == 2
    });
    let accepted: Vec<u64> = statuses.iter().map(|s| s["counters"]["frames_accepted"].as_u64().unwrap()).collect();
    assert!(accepted.iter().all(|&n| n > 0), "both recognizers served streams: {accepted:?}");
    assert_eq!(accepted.iter().sum::<u64>(), total_frames(), "no frame served twice or lost: {accepted:?}");

    // 2. Take-over: kill one mid-stream; its streams go on at the other.
    let mut long = Proc(ingest(&["--source", "synthetic", "--streams", "8", "--duration", "8", "--stream-base", "500"]).args(DATA).spawn().unwrap());
    std::thread::sleep(Duration::from_secs(2));
    a.signal(libc::SIGKILL);
    a.wait_exit(Duration::from_secs(5));
    let killed_at = asom_proto::now_ns();
    assert!(long.wait_exit(Duration::from_secs(30)).success());
    std::thread::sleep(Duration::from_secs(2));
    let all = finals_of_file(&out);
    for stream in 500..508u64 {
        let later = all.iter().filter(|p| p["stream_id"] == stream && p["kind"] == "final_end" && p["capture_time_ns"].as_u64().unwrap() > killed_at + 1_500_000_000);
        assert!(later.count() >= 1, "stream {stream} was not served after its recognizer died");
    }
    let mut seen = std::collections::HashSet::new();
    for p in all.iter().filter(|p| p["kind"] == "final_end") {
        assert!(seen.insert((p["stream_id"].as_u64(), p["frame_sequence"].as_u64())), "a sequence was recognised twice: {p}");
    }

    // 3. The router dies and comes back: recognizer, ingest and record reconnect by themselves.
    let mut again = Proc(ingest(&["--source", "synthetic", "--streams", "4", "--duration", "10", "--stream-base", "600"]).args(DATA).spawn().unwrap());
    std::thread::sleep(Duration::from_millis(1500));
    let mut r = router_proc.take().unwrap();
    r.signal(libc::SIGKILL);
    r.wait_exit(Duration::from_secs(5));
    std::thread::sleep(Duration::from_millis(500));
    let _router_again = router(&hub);
    let restarted_at = asom_proto::now_ns();
    assert!(again.wait_exit(Duration::from_secs(30)).success());
    std::thread::sleep(Duration::from_secs(2));
    let all = finals_of_file(&out);
    let resumed = all.iter().filter(|p| (600..604).contains(&p["stream_id"].as_u64().unwrap()) && p["capture_time_ns"].as_u64().unwrap() > restarted_at + 2_000_000_000).count();
    assert!(resumed >= 4, "after the router restart only {resumed} finals arrived");
    b.signal(libc::SIGTERM);
    assert!(b.wait_exit(Duration::from_secs(10)).success());
}

/// The dashboard in a real browser, the way a remote operator uses it: recognizer and
/// dashboard both clients of a router (no direct link), synthetic streams of new subjects
/// over iceoryx2, headless Chromium on the dashboard's page. The page must list the streams,
/// show a prediction that updates, and draw the observed trajectory and its simulated
/// continuation (checked in the canvas pixels, not in the page's own counters); a screenshot
/// is saved. Then the recognizer stops and the page must say so.
#[test]
fn the_dashboard_shows_live_streams_predictions_and_trajectories_in_a_browser() {
    let Some((chromium, chromedriver)) = webdriver::browser() else {
        assert!(
            std::env::var_os("ASOM_REQUIRE_BROWSER").is_none(),
            "ASOM_REQUIRE_BROWSER is set but /usr/bin/chromium or /usr/bin/chromedriver is missing"
        );
        eprintln!("skipped: the dashboard browser test needs Debian's chromium and chromium-driver");
        return;
    };
    let net = net("dashboard");
    let hub = free_endpoint();
    let _router = router(&hub);
    let log = std::fs::File::create(net.dir.join("recognizer.log")).unwrap();
    let mut recognizer = Proc(
        asom()
            .args(["recognizer", "--model", &trained().model, "--id", "dash", "--zenoh-mode", "client", "--connect", &hub])
            .args(["--iceoryx-prefix", &net.prefix, "--trace-activity"])
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap(),
    );
    let (mut dashboard, url) = net.dashboard(&["--zenoh-mode", "client", "--connect", &hub]);
    assert!(url.starts_with("http://127.0.0.1:"), "{url}");
    let _ingest = Proc(
        net.ingest(&["--source", "synthetic", "--streams", "4", "--duration", "60"]).args(DATA).stderr(Stdio::null()).spawn().unwrap(),
    );
    // And one continuous performer (stream 500, no START / END): its timeline holds "no action".
    let _continuous = Proc(
        net.ingest(&["--source", "synthetic", "--continuous", "--streams", "1", "--stream-base", "500", "--duration", "60"])
            .args(DATA)
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );

    let browser = webdriver::Browser::start(&chromium, &chromedriver, &net.dir.join("chromium-profile"));
    browser.open(&url);
    let page = || {
        browser.eval(
            r##"const p = document.getElementById("prediction");
               return { rows: document.querySelectorAll("#streams tbody tr").length,
                        stream: p.dataset.stream, sequence: p.dataset.frameSequence,
                        action: document.getElementById("action").textContent,
                        recognizer: (document.querySelector(".recognizer .name") || {}).textContent || "",
                        alive: !!document.querySelector(".recognizer.alive"),
                        model: (document.querySelector(".recognizer dd") || {}).textContent || "",
                        errors: window.asomDashboard.errors };"##,
        )
    };
    wait_until(Duration::from_secs(40), "the page to list a stream", || page()["rows"].as_u64().unwrap_or(0) >= 1);
    // The stream shown may be the continuous performer between two actions ("no action"):
    // wait for a predicted action.
    let classes = ["high wave", "two hand wave", "clap", "punch", "forward kick", "side kick", "bend", "jog"];
    wait_until(Duration::from_secs(30), "the page to name a predicted action", || classes.contains(&page()["action"].as_str().unwrap_or("")));
    let first = page();
    wait_until(Duration::from_secs(20), "the prediction to update", || {
        let now = page();
        now["stream"] != first["stream"] || now["sequence"] != first["sequence"]
    });
    // The selected stream's last minute is drawn: spans of predictions, and the truth.
    wait_until(Duration::from_secs(20), "the timeline to be drawn", || {
        browser.eval(r##"return Number(document.getElementById("timeline").dataset.spans);"##).as_u64().unwrap_or(0) >= 2
    });
    wait_until(Duration::from_secs(30), "the continuous stream to be listed, answering no action at times", || {
        browser.eval(r##"return window.asomDashboard.snapshot.streams.some((s) => s.stream_id === 500);"##) == true
    });
    // Hostile peers on the router: junk on the prediction and trace keys, a trace pointing
    // off its own map. Each is counted and shown; the page goes on updating.
    {
        use zenoh::Wait;
        let config = asom_link::ZenohArgs { connect: vec![hub.clone()], zenoh_mode: Some(asom_link::ZenohMode::Client), ..Default::default() }
            .config(asom_link::Role::Client)
            .unwrap();
        let session = zenoh::open(config).wait().unwrap();
        std::thread::sleep(Duration::from_millis(500)); // the router tells it who subscribes
        let keys = asom_proto::Keys::new("asom").unwrap();
        for i in 0..20u64 {
            session.put(keys.prediction(7000 + i), vec![0xFF; i as usize * 13]).wait().unwrap();
            session.put(keys.trace(7000 + i), vec![1, 2, 3]).wait().unwrap();
        }
        let off_map = asom_proto::SimulatedTrace {
            stream_id: 0, frame_sequence: 1, model_id: 0, map_rows: 2, map_cols: 2, observed: vec![0, 99], simulated: vec![], activity: None,
        };
        session.put(keys.trace(0), asom_proto::encode(&off_map, asom_proto::WireFormat::Bincode)).wait().unwrap();
        // A fake recognizer whose status replies are garbage.
        let reply_key = keys.recognizer_status("fake");
        let _fake = session
            .declare_queryable(reply_key.clone())
            .callback(move |query| {
                let _ = query.reply(reply_key.clone(), b"{not json".to_vec()).wait();
            })
            .wait()
            .unwrap();
        wait_until(Duration::from_secs(20), "the page to count the junk", || {
            let r = browser.eval("return window.asomDashboard.snapshot.received;");
            r["undecodable"].as_u64().unwrap_or(0) >= 40
                && r["traces_refused"].as_u64().unwrap_or(0) >= 1
                && r["bad_status_replies"].as_u64().unwrap_or(0) >= 1
        });
        drop(_fake);
        session.close().wait().unwrap();
    }
    assert!(
        browser.eval(r##"return document.getElementById("received").textContent;"##).as_str().unwrap().contains("undecodable"),
        "the page says what it refused"
    );
    let after_junk = page();
    wait_until(Duration::from_secs(20), "the prediction to update after the junk", || {
        let now = page();
        now["stream"] != after_junk["stream"] || now["sequence"] != after_junk["sequence"]
    });
    // A canvas read back: its pixels of the observed colour (--observed, #1f77b4) and of the
    // simulated colour (--simulated, #ff7f0e), and its data attributes.
    let pixels = |canvas: &str| {
        browser.eval(&format!(
            r##"const c = document.getElementById("{canvas}");
               const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
               let observed = 0, simulated = 0;
               const near = (i, r, g, b) => Math.abs(d[i] - r) + Math.abs(d[i + 1] - g) + Math.abs(d[i + 2] - b) < 30;
               for (let i = 0; i < d.length; i += 4) {{
                 if (near(i, 31, 119, 180)) observed++;
                 else if (near(i, 255, 127, 14)) simulated++;
               }}
               return {{ ...c.dataset, observed, simulated }};"##
        ))
    };
    let mut drawn = serde_json::Value::Null;
    wait_until(Duration::from_secs(20), "the observed and simulated trajectory to be drawn", || {
        drawn = pixels("map");
        drawn["observed"].as_u64().unwrap_or(0) > 100 && drawn["simulated"].as_u64().unwrap_or(0) > 20
    });
    // What the map imagines: the model's postures fetched once, two stick figures drawn in
    // the observed and simulated colours, and the imagined one moving.
    let imagined = || {
        let mut p = pixels("imagined");
        for key in ["steps", "step"] {
            p[key] = p[key].as_str().and_then(|v| v.parse::<u64>().ok()).into();
        }
        p
    };
    let mut figure = serde_json::Value::Null;
    wait_until(Duration::from_secs(30), "the imagined continuation to be drawn as stick figures", || {
        figure = imagined();
        figure["postures"] == "drawn" && figure["steps"].as_u64().unwrap_or(0) >= 2 && figure["observed"].as_u64().unwrap_or(0) > 50 && figure["simulated"].as_u64().unwrap_or(0) > 50
    });
    let (first_step, mut steps_seen) = (figure["step"].clone(), std::collections::BTreeSet::new());
    wait_until(Duration::from_secs(20), "the imagined figure to move", || {
        let now = imagined();
        steps_seen.insert(now["step"].to_string());
        now["postures"] == "drawn" && now["step"] != first_step && steps_seen.len() >= 3
    });
    let received = browser.eval("return window.asomDashboard.snapshot.received;");
    assert_eq!(received["postures_refused"], 0, "{received}");
    assert!(received["postures"].as_u64().unwrap() >= 1, "{received}");
    let now = page();
    assert_eq!(now["recognizer"], "dash", "{now}");
    assert_eq!(now["alive"], true);
    // The card names the model from the recognizer's status: one model, so no vote.
    let model = now["model"].as_str().unwrap_or_default();
    assert!(model.starts_with("asom, 8 actions, map ") && !model.contains("voting"), "{now}");
    let shot = browser.screenshot();
    assert_eq!(&shot[..8], b"\x89PNG\r\n\x1a\n");
    let file = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dashboard.png");
    std::fs::write(&file, &shot).unwrap();
    eprintln!("dashboard screenshot ({} bytes, trajectory pixels {drawn}): {}", shot.len(), file.display());

    // The recognizer goes: its token is withdrawn and the page shows it gone.
    recognizer.signal(libc::SIGTERM);
    assert!(recognizer.wait_exit(Duration::from_secs(10)).success());
    wait_until(Duration::from_secs(20), "the page to show the recognizer gone", || {
        browser.eval(r##"return !!document.querySelector(".recognizer.gone");"##) == true
    });
    assert_eq!(page()["errors"], serde_json::json!([]), "no script errors on the page");
    drop(browser);
    dashboard.signal(libc::SIGTERM);
    assert!(dashboard.wait_exit(Duration::from_secs(10)).success(), "the dashboard stops cleanly on SIGTERM");
}

/// The ingest keeps running while its recognizer is killed and replaced: the new recognizer
/// takes the same running ingest's frames (no restart of the capture side, no clean-up).
#[test]
fn a_running_ingest_reaches_the_recognizer_that_replaces_a_killed_one() {
    let net = net("ingest-through-restart");
    let mut first = net.recognizer(&[]);
    let mut ingest = Proc(net.ingest(&["--source", "synthetic", "--streams", "4", "--duration", "14"]).args(DATA).stderr(Stdio::null()).spawn().unwrap());
    wait_until(Duration::from_secs(20), "the first recognizer to take frames", || {
        net.status()["counters"]["frames_accepted"].as_u64().unwrap_or(0) >= 60
    });
    first.signal(libc::SIGKILL);
    first.wait_exit(Duration::from_secs(5));
    std::thread::sleep(Duration::from_millis(500));
    assert!(ingest.0.try_wait().unwrap().is_none(), "the ingest must keep running while no recognizer is up");
    let mut second = net.recognizer(&[]);
    // The status queryable answers once the new one is up; its frames come from the same ingest.
    wait_until(Duration::from_secs(20), "the new recognizer to take the running ingest's frames", || {
        let s = net.status();
        s["counters"]["frames_accepted"].as_u64().unwrap_or(0) >= 60 && s["uptime_ms"].as_u64().unwrap_or(u64::MAX) < 60_000
    });
    let streams: Vec<u64> = net.status()["streams"].as_array().unwrap().iter().filter_map(|s| s["stream_id"].as_u64()).collect();
    assert!(!streams.is_empty() && streams.iter().all(|s| *s < 4), "the same four streams go on: {streams:?}");
    assert!(ingest.wait_exit(Duration::from_secs(30)).success(), "the ingest finished its run normally");
    second.signal(libc::SIGTERM);
    assert!(second.wait_exit(Duration::from_secs(10)).success());
}

/// Past saturation frames are dropped oldest-first and counted; when the load falls the
/// service is whole again: the next replay is recognised exactly as offline, with no frame
/// missing.
/// Told to shed, a recognizer that falls behind (a replay sent all at once) skips the
/// partials of frames that waited, loses nothing and still decides every sequence as
/// `asom eval` does.
#[test]
fn a_recognizer_behind_sheds_late_partials_and_keeps_every_final() {
    let net = net("shed");
    let mut recognizer = net.recognizer(&["--workers", "1", "--shed-partials-after-ms", "1"]);
    let (mut record, out) = net.record("finals.jsonl");
    run(net.ingest(&["--source", "replay", "--concurrency", "8", "--fast"]).args(DATA));
    let status = net.wait_accepted(total_frames());
    let counters = &status["counters"];
    assert!(counters["partials_shed"].as_u64().unwrap() > 0, "nothing was late: {counters}");
    assert_eq!(counters["frames_missing"], 0, "{counters}");
    assert_eq!(counters["frames_accepted"].as_u64().unwrap(), total_frames());
    recognizer.signal(libc::SIGTERM);
    assert!(recognizer.wait_exit(Duration::from_secs(10)).success());
    assert!(record.wait_exit(Duration::from_secs(10)).success());
    assert_matches_offline(&finals(&out), 0);
}

#[test]
fn after_an_overload_the_recognizer_recovers_completely() {
    let net = net("overload");
    // One engine thread, a prediction on every frame, and 100 streams x 6 s of frames =
    // 18,000 sent at once: more than the 8,192 its queue holds.
    let recognizer = net.recognizer(&["--workers", "1"]);
    run(net.ingest(&["--source", "synthetic", "--streams", "100", "--duration", "6", "--fast"]).args(DATA).stderr(Stdio::null()));
    let mut overloaded = serde_json::Value::Null;
    wait_until(Duration::from_secs(60), "the flood to be worked off", || {
        overloaded = net.status();
        overloaded["streams"].as_array().is_some_and(|s| s.is_empty())
    });
    let counter = |name: &str| overloaded["counters"][name].as_u64().unwrap();
    let missing = counter("frames_missing");
    // Where the burst overflowed depends on when the reader woke: frames it had seen of a
    // stream leave a gap (missing) or are shed from the queue; when the burst was over before
    // it read at all (a loaded machine), only the last shared-memory buffer's worth arrived,
    // each stream's first seen frame leaving no gap to count. Either way not all arrived.
    assert!(counter("frames_received") < 18_000, "the flood should have overflowed: {}", overloaded["counters"]);
    let buffer = asom_link::iceoryx::FRAME_QUEUE as u64;
    assert!(missing > 0 || counter("frames_shed") > 0 || counter("frames_received") <= buffer, "{}", overloaded["counters"]);
    // Load falls to a normal replay: every sequence decided as offline, nothing more missing.
    let (mut record, out) = net.record("after-overload.jsonl");
    let before = overloaded["counters"]["frames_accepted"].as_u64().unwrap();
    net.replay();
    let after = net.wait_accepted(before + total_frames());
    assert_eq!(after["counters"]["frames_missing"].as_u64().unwrap(), missing, "no frame lost once the load fell");
    recognizer.signal(libc::SIGTERM);
    assert!(record.wait_exit(Duration::from_secs(15)).success());
    assert_matches_offline(&finals(&out), 0);
}

/// A model swapped in while a replay runs at its nominal rate: `asom swap-model` sends a new
/// file, a file truncated in place and a newer-format one are refused with the reason while
/// the model serves on, SIGHUP takes the first model back from its file. No frame is lost
/// or refused, every sequence is read by one model from START to END with the decision
/// `asom eval` gives it with that model, and the status and model token name the model last
/// swapped in.
#[test]
fn a_model_swapped_while_streams_run_loses_no_frame_and_each_sequence_keeps_its_model() {
    use zenoh::Wait;
    let net = net("swap");
    let first = trained();
    let other = net.dir.join("other.asom");
    run(asom().args(["train", "--config", first.dir.join("small.toml").to_str().unwrap(), "--seed", "2", "--out", other.to_str().unwrap()]).args(DATA));
    let decisions = net.dir.join("other-decisions.jsonl");
    run(asom().args(["eval", "--model", other.to_str().unwrap(), "--decisions", decisions.to_str().unwrap()]).args(DATA));
    let other_offline = offline_decisions(&decisions);
    let id_of = |path: &Path| asom_model::model_file::model_id(&std::fs::read(path).unwrap()).to_string();
    let (first_id, other_id) = (id_of(Path::new(&first.model)), id_of(&other));
    assert_ne!(first_id, other_id);
    let served = net.dir.join("served.asom");
    std::fs::copy(&first.model, &served).unwrap();

    let mut recognizer = net.recognizer_of(served.to_str().unwrap(), &[]);
    let (mut record, out) = net.record_with("all.jsonl", &[]);
    let mut replay = net.ingest(&["--source", "replay", "--concurrency", "8"]).args(DATA).stderr(Stdio::null()).spawn().unwrap();
    wait_until(Duration::from_secs(30), "the first frames", || net.status()["counters"]["frames_accepted"].as_u64().unwrap() > 0);
    let swapped = run(asom().args(["swap-model", "--connect", &net.endpoint, "--model", other.to_str().unwrap()]));
    let swapped: serde_json::Value = serde_json::from_slice(&swapped.stdout).unwrap();
    assert_eq!((&swapped[0]["previous_model_id"], &swapped[0]["model"]["model_id"]), (&first_id.clone().into(), &other_id.clone().into()), "{swapped}");
    wait_until(Duration::from_secs(30), "a sequence read by the new model", || {
        finals_of_file(&out).iter().any(|p| p["model_id"] == other_id.as_str())
    });

    // A file truncated in place, and bytes of a newer format: refused, the model serves on.
    let bytes = std::fs::read(&other).unwrap();
    std::fs::write(&served, &bytes[..bytes.len() / 2]).unwrap();
    recognizer.signal(libc::SIGHUP);
    wait_until(Duration::from_secs(30), "the truncated file refused", || net.status()["counters"]["model_swaps_refused"] == 1);
    let mut newer = bytes.clone();
    newer[8..12].copy_from_slice(&(asom_model::model_file::FORMAT_VERSION + 1).to_le_bytes());
    let session = zenoh::open(peer_of(&net.endpoint)).wait().unwrap();
    let key = asom_proto::Keys::new("asom").unwrap().recognizer_swap("t");
    let replies = session.get(&key).payload(newer).timeout(Duration::from_secs(10)).wait().unwrap();
    let refusal = replies.recv().expect("the recognizer answers").into_result().expect_err("a newer format was taken");
    let why = refusal.payload().try_to_string().unwrap().into_owned();
    assert!(why.contains("recognizer t") && why.contains("newer"), "{why}");
    assert_eq!(net.status()["model"]["model_id"], other_id.as_str());

    std::fs::copy(&first.model, &served).unwrap();
    recognizer.signal(libc::SIGHUP);
    wait_until(Duration::from_secs(30), "the first model back", || net.status()["counters"]["models_swapped"] == 2);
    assert!(replay.wait().unwrap().success());
    let status = net.wait_accepted(total_frames());
    let counters = &status["counters"];
    assert_eq!(counters["frames_accepted"].as_u64().unwrap(), total_frames(), "{counters}");
    assert_eq!(counters["frames_missing"], 0, "{counters}");
    assert_eq!(counters["frames_rejected"], serde_json::json!({}), "{counters}");
    assert_eq!(counters["model_swaps_refused"], 2, "{counters}");
    assert_eq!(status["model"]["model_id"], first_id.as_str());
    let tokens = liveliness_keys(&session, &asom_proto::Keys::new("asom").unwrap().recognizer_models("t"));
    let first_hex = format!("{:016x}", first_id.parse::<u64>().unwrap());
    assert_eq!(tokens, [format!("asom/alive/model/t/{first_hex}")], "one model token, the served model's");
    session.close().wait().unwrap();
    recognizer.signal(libc::SIGTERM);
    assert!(recognizer.wait_exit(Duration::from_secs(10)).success());
    assert!(record.wait_exit(Duration::from_secs(10)).success());

    // Stream i is test sequence i: all its predictions from one model, its final that model's.
    let predictions = finals_of_file(&out);
    let mut models = std::collections::BTreeMap::<u64, std::collections::BTreeSet<String>>::new();
    for p in &predictions {
        models.entry(p["stream_id"].as_u64().unwrap()).or_default().insert(p["model_id"].as_str().unwrap().to_string());
    }
    assert_eq!(models.len(), TEST_SEQUENCES);
    assert!(models.values().all(|m| m.len() == 1), "a sequence read by two models: {models:?}");
    let finals: Vec<&serde_json::Value> = predictions.iter().filter(|p| p["kind"] == "final_end").collect();
    assert_eq!(finals.len(), TEST_SEQUENCES);
    let mut by_model = std::collections::BTreeMap::<&str, usize>::new();
    for p in finals {
        let index = p["stream_id"].as_u64().unwrap() as usize;
        let model = p["model_id"].as_str().unwrap();
        let offline = if model == first_id { first.offline[index] } else { other_offline[index] };
        assert_eq!(p["action"].as_u64().unwrap(), offline, "sequence {index} on model {model}: live and offline differ");
        *by_model.entry(model).or_default() += 1;
    }
    assert_eq!(by_model.len(), 2, "both models read sequences: {by_model:?}");
}

impl Net {
    /// `asom record --frames FILE` with these extra flags; returned once it has subscribed.
    fn record_frames(&self, file: &str, extra: &[&str]) -> (Proc, PathBuf) {
        let out = self.dir.join(file);
        let child = asom()
            .args(["record", "--frames", out.to_str().unwrap(), "--iceoryx-prefix", &self.prefix, "--duration", "120"])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(self.dir.join(format!("{file}.log"))).unwrap())
            .spawn()
            .unwrap();
        let log = self.dir.join(format!("{file}.log"));
        wait_until(Duration::from_secs(30), "the recorder to subscribe", || std::fs::read_to_string(&log).unwrap_or_default().contains("recording the frames"));
        (Proc(child), out)
    }
}

/// The frames of live streams recorded to the generic JSON Lines format read back as exactly
/// the sequences sent, under the label and subject given; a recorder killed mid-stream
/// leaves a file whose every complete line reads back (a torn last line skipped).
#[test]
fn recorded_frames_read_back_as_the_sequences_sent_even_after_a_kill() {
    let net = net("record-frames");
    let (mut recorder, file) = net.record_frames("new.jsonl", &["--label", "new action", "--subject", "9", "--sequence-prefix", "t-"]);
    run(net.ingest(&["--source", "replay", "--concurrency", "8", "--fast"]).args(DATA));
    let lines = || std::fs::read_to_string(&file).unwrap().lines().count() as u64;
    wait_until(Duration::from_secs(30), "every frame recorded", || lines() >= total_frames());
    recorder.signal(libc::SIGTERM);
    assert!(recorder.wait_exit(Duration::from_secs(10)).success());
    assert_eq!(lines(), total_frames());
    let (recorded, report) = asom_data::generic::load(&file).unwrap();
    assert_eq!(report.torn_last_lines_skipped, 0);
    assert_eq!(recorded.class_names, ["new action"]);
    let sent = test_split();
    assert_eq!(recorded.sequences.len(), sent.sequences.len());
    for s in &recorded.sequences {
        let index: usize = s.sequence.id.trim_start_matches("t-s").trim_end_matches("-1").parse().unwrap();
        assert_eq!(s.subject, 9);
        assert_eq!(s.sequence.frames, sent.sequences[index].sequence.frames, "{}: not the frames sent", s.sequence.id);
    }

    // Killed while frames flow: what it wrote reads back, each sequence a prefix of the sent one.
    let (mut recorder, file) = net.record_frames("killed.jsonl", &["--label", "new action", "--sequence-prefix", "t-"]);
    let mut replay = net.ingest(&["--source", "replay", "--concurrency", "8"]).args(DATA).stderr(Stdio::null()).spawn().unwrap();
    wait_until(Duration::from_secs(30), "some frames recorded", || std::fs::read_to_string(&file).unwrap().lines().count() > 100);
    recorder.signal(libc::SIGKILL);
    recorder.wait_exit(Duration::from_secs(10));
    assert!(replay.wait().unwrap().success());
    let (recorded, _) = asom_data::generic::load(&file).expect("a killed recording reads back");
    assert!(!recorded.sequences.is_empty());
    for s in &recorded.sequences {
        let index: usize = s.sequence.id.trim_start_matches("t-s").trim_end_matches("-1").parse().unwrap();
        let sent = &sent.sequences[index].sequence.frames;
        assert_eq!(s.sequence.frames[..], sent[..s.sequence.frames.len()], "{}", s.sequence.id);
    }
}

/// Teaching the robot a new action, as docs/deploy.md walks through it: a model that knows
/// seven actions serves; performers of an eighth are recorded live with `asom record
/// --frames` (one run a person), `asom train` learns from those recordings together with the
/// old data, `asom eval` scores the new model on the person held out, and `asom swap-model`
/// puts it into service: the held-out person's new action, streamed, is answered by the new
/// model exactly as `asom eval` answers it, and recognised as the new action.
#[test]
fn a_new_action_recorded_live_is_trained_evaluated_and_swapped_into_service() {
    let net = net("teach");
    let small = trained().dir.join("small.toml");
    let small = small.to_str().unwrap();
    let file = |name: &str| net.dir.join(name).display().to_string();
    let known = "high wave,two hand wave,clap,punch,forward kick,side kick,bend";
    let convert = |classes: &str, split: &[&str], out: &str| {
        run(asom().args(["convert", "--dataset", "synthetic", "--subjects", "4", "--part", "test", "--classes", classes, "--out", &file(out)]).args(split));
    };
    convert(known, &["--split", "all"], "known.jsonl");
    run(asom().args(["train", "--config", small, "--dataset", &file("known.jsonl"), "--test-subjects", "4", "--out", &file("old.asom")]));
    let mut recognizer = net.recognizer_of(&file("old.asom"), &[]);
    let mut taught = std::fs::read_to_string(file("known.jsonl")).unwrap();
    for subject in 1..=4 {
        let performer = format!("jog-{subject}.jsonl");
        convert("jog", &["--test-subjects", &subject.to_string()], &performer);
        let frames = std::fs::read_to_string(file(&performer)).unwrap().lines().count();
        let recording = format!("rec-{subject}.jsonl");
        let (mut recorder, out) = net.record_frames(&recording, &["--label", "new action", "--subject", &subject.to_string()]);
        run(&mut net.ingest(&["--source", "replay", "--dataset", &file(&performer), "--split", "all", "--fast"]));
        wait_until(Duration::from_secs(30), "the performer recorded", || std::fs::read_to_string(&out).unwrap().lines().count() >= frames);
        recorder.signal(libc::SIGTERM);
        assert!(recorder.wait_exit(Duration::from_secs(10)).success());
        taught.push_str(&std::fs::read_to_string(&out).unwrap());
    }
    std::fs::write(file("taught.jsonl"), taught).unwrap();
    let data = ["--dataset", &file("taught.jsonl"), "--test-subjects", "4"];
    run(asom().args(["train", "--config", small, "--out", &file("new.asom")]).args(data));
    run(asom().args(["eval", "--model", &file("new.asom"), "--decisions", &file("decisions.jsonl")]).args(data));
    let info: serde_json::Value = serde_json::from_slice(&run(asom().args(["info", &file("new.asom"), "--json"])).stdout).unwrap();
    let new_action = info["classes"].as_array().unwrap().iter().position(|c| c == "new action").expect("the new model knows the new action") as u64;
    // asom eval's answer for each of the held-out person's recorded new-action sequences.
    let offline: Vec<u64> = std::fs::read_to_string(file("decisions.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|d| d["label"] == new_action)
        .map(|d| d["predicted"]["0"].as_u64().unwrap())
        .collect();
    assert_eq!(offline.len(), 3, "subject 4 performed the new action three times");
    assert!(offline.iter().filter(|&&p| p == new_action).count() >= 2, "asom eval does not recognise the new action: {offline:?}");

    run(asom().args(["swap-model", "--connect", &net.endpoint, "--model", &file("new.asom")]));
    let (mut record, out) = net.record("finals.jsonl");
    run(&mut net.ingest(&["--source", "replay", "--dataset", &file("rec-4.jsonl"), "--split", "all"]));
    wait_until(Duration::from_secs(30), "three finals", || finals_of_file(&out).len() >= 3);
    recognizer.signal(libc::SIGTERM);
    assert!(recognizer.wait_exit(Duration::from_secs(10)).success());
    assert!(record.wait_exit(Duration::from_secs(10)).success());
    let new_id = asom_model::model_file::model_id(&std::fs::read(file("new.asom")).unwrap()).to_string();
    let mut live: Vec<(u64, u64)> = finals(&out).iter().map(|p| (p["stream_id"].as_u64().unwrap(), p["action"].as_u64().unwrap())).collect();
    live.sort_unstable();
    assert!(finals(&out).iter().all(|p| p["model_id"] == new_id.as_str()), "answered by the new model");
    assert_eq!(live.into_iter().map(|(_, a)| a).collect::<Vec<_>>(), offline, "live and offline differ");
}

/// The keys of the liveliness tokens under `key` that `session` can see.
fn liveliness_keys(session: &zenoh::Session, key: &str) -> Vec<String> {
    use zenoh::Wait;
    let replies = session.liveliness().get(key).timeout(Duration::from_secs(3)).wait().unwrap();
    replies.iter().filter_map(|r| r.into_result().ok().map(|s| s.key_expr().to_string())).collect()
}

/// Certificates for a TLS test, written under `dir`: a CA, the router's certificate for
/// 127.0.0.1 signed by it, and another CA nobody trusts. Generated per run, never committed.
fn certificates(dir: &Path) {
    use rcgen::{BasicConstraints, CertificateParams, IsCa, KeyPair};
    let ca = |name: &str| {
        let key = KeyPair::generate().unwrap();
        let mut params = CertificateParams::new(Vec::<String>::new()).unwrap();
        params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        params.distinguished_name.push(rcgen::DnType::CommonName, name);
        let cert = params.self_signed(&key).unwrap();
        std::fs::write(dir.join(format!("{name}.pem")), cert.pem()).unwrap();
        (cert, key)
    };
    let (site_ca, site_key) = ca("ca");
    ca("untrusted-ca");
    let router_key = KeyPair::generate().unwrap();
    let router = CertificateParams::new(vec!["127.0.0.1".to_string()]).unwrap().signed_by(&router_key, &site_ca, &site_key).unwrap();
    std::fs::write(dir.join("router-cert.pem"), router.pem()).unwrap();
    std::fs::write(dir.join("router-key.pem"), router_key.serialize_pem()).unwrap();
}

/// A deploy config with its site-specific parts replaced by this test's: the router's address
/// (loopback), and the certificate and credential files under `dir`.
fn deploy_config(name: &str, dir: &Path, endpoint: &str) -> PathBuf {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/zenoh").join(name)).unwrap();
    let at = |file: &str| dir.join(file).display().to_string();
    let text = text
        .replace("tls/0.0.0.0:7447", endpoint)
        .replace("tls/router.example.lan:7447", endpoint)
        .replace("/etc/zenoh/tls/router-cert.pem", &at("router-cert.pem"))
        .replace("/etc/zenoh/tls/router-key.pem", &at("router-key.pem"))
        .replace("/etc/zenoh/credentials.txt", &at("credentials.txt"))
        .replace("/etc/asom/tls/ca.pem", &at("ca.pem"));
    assert!(!text.contains("/etc/") && !text.contains("example.lan") && !text.contains("0.0.0.0"), "{name}: a site-specific part left: {text}");
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// A Zenoh client of the router at `endpoint` with this user (None: no credentials), over
/// TLS trusting `ca` (None: plain TCP); it gives up after 3 s instead of retrying forever.
fn client_of(endpoint: &str, dir: &Path, user: Option<(&str, &str)>, ca: Option<&str>) -> zenoh::Result<zenoh::Session> {
    use zenoh::Wait;
    let tls = ca.map_or(String::new(), |ca| format!("link: {{ tls: {{ root_ca_certificate: {:?} }} }},", dir.join(ca).display().to_string()));
    let auth = user.map_or(String::new(), |(u, p)| format!("auth: {{ usrpwd: {{ user: {u:?}, password: {p:?} }} }},"));
    let text = format!(
        "{{ mode: \"client\", connect: {{ endpoints: [{endpoint:?}], timeout_ms: 3000, exit_on_failure: true }}, listen: {{ endpoints: [] }}, scouting: {{ multicast: {{ enabled: false }} }}, transport: {{ {tls} {auth} }} }}"
    );
    zenoh::open(zenoh::Config::from_json5(&text).unwrap()).wait()
}

/// The deploy configs started for real, on loopback: the router (TLS only, passwords, the
/// ACL), a recognizer and a dashboard user as its clients. The dashboard user gets every
/// final; a client without TLS, with a wrong password or trusting another CA is refused; a
/// user the ACL gives nothing hears nothing; the subscribe-only dashboard user can neither
/// feed frames, nor fake a recognizer's liveliness token or status queryable, nor swap the
/// model, while the operator may.
#[test]
fn the_deploy_configs_let_in_only_whom_they_name_and_only_for_what_they_allow() {
    use zenoh::Wait;
    let net = net("security");
    let dir = &net.dir;
    certificates(dir);
    std::fs::write(dir.join("credentials.txt"), "recognizer-robot1:change-me\ndashboard:change-me-too\noperator:op-pass\nstranger:str-pass\n").unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let endpoint = format!("tls/127.0.0.1:{port}");
    let recognizer_config = deploy_config("recognizer-client.json5", dir, &endpoint);
    let dashboard_config = deploy_config("dashboard-client.json5", dir, &endpoint);
    let log = std::fs::File::create(dir.join("recognizer.log")).unwrap();
    let mut recognizer = Proc(
        asom()
            .args(["recognizer", "--model", &trained().model, "--id", "robot1", "--zenoh-frames", "--iceoryx-prefix", &net.prefix])
            .args(["--zenoh-config", recognizer_config.to_str().unwrap()])
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap(),
    );
    // The recognizer and a status query were started first: their configs make them wait for
    // the router (the recognizer for ever, the query 10 s).
    let mut early_status = Proc(asom().args(["status", "--zenoh-config", dashboard_config.to_str().unwrap()]).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap());
    std::thread::sleep(Duration::from_secs(1));
    let router_config = deploy_config("router.json5", dir, &endpoint);
    let _router = Proc(asom().args(["router", "--zenoh-config", router_config.to_str().unwrap()]).stdout(Stdio::null()).stderr(std::fs::File::create(dir.join("router.log")).unwrap()).spawn().unwrap());
    wait_until(Duration::from_secs(20), "the router to listen", || std::net::TcpStream::connect(("127.0.0.1", port)).is_ok());
    let operator = client_of(&endpoint, dir, Some(("operator", "op-pass")), Some("ca.pem")).expect("the operator connects");
    let status_of = |session: &zenoh::Session| -> Vec<serde_json::Value> {
        let replies = session.get("asom/status/recognizer/*").timeout(Duration::from_secs(3)).wait().unwrap();
        replies.iter().filter_map(|r| r.into_result().ok()).map(|s| serde_json::from_slice(&s.payload().to_bytes()).unwrap()).collect()
    };
    // Started before the router, the recognizer connects at its next retry; on a timeout
    // (once in a full CI run, 2026-12-24) both logs say how far it got.
    let logs = || format!("{}\n{}", log_tail(&dir.join("recognizer.log"), 40), log_tail(&dir.join("router.log"), 40));
    wait_until_or(Duration::from_secs(30), "the recognizer behind the router", || !status_of(&operator).is_empty(), logs);
    assert!(early_status.wait_exit(Duration::from_secs(20)).success(), "a status query started before the router");

    // Refused at the door.
    assert!(client_of(&endpoint.replace("tls/", "tcp/"), dir, Some(("dashboard", "change-me-too")), None).is_err(), "plain TCP to a TLS router");
    assert!(client_of(&endpoint, dir, Some(("dashboard", "wrong")), Some("ca.pem")).is_err(), "a wrong password");
    assert!(client_of(&endpoint, dir, None, Some("ca.pem")).is_err(), "no credentials");
    assert!(client_of(&endpoint, dir, Some(("dashboard", "change-me-too")), Some("untrusted-ca.pem")).is_err(), "a router certificate from a CA it does not trust");
    // In, but given nothing by the ACL.
    let stranger = client_of(&endpoint, dir, Some(("stranger", "str-pass")), Some("ca.pem")).expect("a known user connects");
    let overheard = stranger.declare_subscriber("asom/**").wait().unwrap();
    // The subscribe-only dashboard user tries to feed frames and to pass for a recognizer.
    let dashboard = client_of(&endpoint, dir, Some(("dashboard", "change-me-too")), Some("ca.pem")).unwrap();
    let fake_token = dashboard.liveliness().declare_token("asom/alive/recognizer/fake").wait().unwrap();
    // Counted in the callback: a channel left full would stall the operator's session.
    let heard = std::sync::Arc::new(std::sync::Mutex::new((0u64, false)));
    let hearing = heard.clone();
    let _predictions = operator
        .declare_subscriber("asom/prediction/*")
        .callback(move |s| {
            let mut h = hearing.lock().unwrap();
            h.0 += 1;
            h.1 |= s.key_expr().as_str() == "asom/prediction/12345";
        })
        .wait()
        .unwrap();
    dashboard.put("asom/prediction/12345", "a fake prediction").wait().unwrap();
    let fake_status = dashboard.declare_queryable("asom/status/recognizer/fake").callback(|q| {
        let _ = q.reply("asom/status/recognizer/fake", "{}").wait();
    });
    let _fake_status = fake_status.wait().unwrap();
    let (mut record, out) = {
        let out = dir.join("finals.jsonl");
        let child = asom()
            .args(["record", "--exit-with-recognizer", "--finals-only", "--duration", "120", "--out", out.to_str().unwrap()])
            .args(["--zenoh-config", dashboard_config.to_str().unwrap()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        wait_until(Duration::from_secs(30), "the dashboard user to see the recognizer", || std::fs::read_to_string(&out).unwrap_or_default().contains("\"alive\":true"));
        (Proc(child), out)
    };
    for (k, frame) in sequence_frames(0, 999).iter().enumerate() {
        dashboard.put("asom/frames/999", frame.to_bytes().to_vec()).wait().unwrap();
        if k == 0 {
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    net.replay();
    wait_until(Duration::from_secs(60), "every final", || finals_of_file(&out).len() >= TEST_SEQUENCES);

    // Its status refreshes every 100 ms: wait until it counts every replayed frame.
    let until = Instant::now() + Duration::from_secs(30);
    while !status_of(&operator).iter().any(|s| s["counters"]["frames_accepted"].as_u64() >= Some(total_frames())) {
        assert!(Instant::now() < until, "the status never counted every frame: {:?}", status_of(&operator));
        std::thread::sleep(Duration::from_millis(200));
    }
    let statuses = status_of(&operator);
    assert_eq!(statuses.len(), 1, "a faked status queryable answered: {statuses:?}");
    let counters = &statuses[0]["counters"];
    assert_eq!(counters["frames_received"].as_u64().unwrap(), total_frames(), "the dashboard user's frames got in: {counters}");
    let tokens = liveliness_keys(&operator, "asom/alive/recognizer/*");
    assert_eq!(tokens, ["asom/alive/recognizer/robot1"], "a faked liveliness token was seen");
    assert!(overheard.try_recv().unwrap().is_none(), "a user the ACL names nowhere heard something");
    let (heard, faked) = *heard.lock().unwrap();
    assert!(heard > 0 && !faked, "the operator heard {heard} predictions, the dashboard user's among them: {faked}");
    let swap = asom().args(["swap-model", "--zenoh-config", dashboard_config.to_str().unwrap(), "--model", &trained().model, "--timeout", "3"]).output().unwrap();
    assert!(!swap.status.success(), "the dashboard user swapped the model");
    let operator_config = dir.join("operator.json5");
    std::fs::write(&operator_config, std::fs::read_to_string(&dashboard_config).unwrap().replace("\"dashboard\"", "\"operator\"").replace("change-me-too", "op-pass")).unwrap();
    run(asom().args(["swap-model", "--zenoh-config", operator_config.to_str().unwrap(), "--model", &trained().model]));
    drop(fake_token);
    recognizer.signal(libc::SIGTERM);
    assert!(recognizer.wait_exit(Duration::from_secs(10)).success());
    assert!(record.wait_exit(Duration::from_secs(10)).success());
    assert_matches_offline(&finals_of_file(&out), 0);
}

/// The first stream id of a flood, far from a replay's (0 to 23).
const FLOOD_STREAM: &str = "1000000";

/// Held by each flood test: a flood takes about two cores (the flooder, and an engine thread
/// reading as fast as it can), so two at once would starve every other test on the machine.
static ONE_FLOOD_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_flood_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_FLOOD_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

/// A process's resident memory in MiB (Linux `/proc`; 0 once it is gone).
fn resident_mib(pid: u32) -> f64 {
    asom_experiments::measure::resident_mib(pid).unwrap_or(0.0)
}

/// Runs `during` while sampling process `pid`'s resident memory every 20 ms: (before, peak)
/// in MiB, and what `during` returned.
fn memory_during<T>(pid: u32, during: impl FnOnce() -> T) -> (f64, f64, T) {
    let before = resident_mib(pid);
    let done = std::sync::atomic::AtomicBool::new(false);
    std::thread::scope(|scope| {
        let sampler = scope.spawn(|| {
            let mut peak = before;
            while !done.load(std::sync::atomic::Ordering::Relaxed) {
                peak = peak.max(resident_mib(pid));
                std::thread::sleep(Duration::from_millis(20));
            }
            peak
        });
        // Set however `during` ends: a panic in it must not leave the sampler running.
        struct Done<'a>(&'a std::sync::atomic::AtomicBool);
        impl Drop for Done<'_> {
            fn drop(&mut self) {
                self.0.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        }
        let out = {
            let _done = Done(&done);
            during()
        };
        (before, sampler.join().unwrap(), out)
    })
}

/// A replay at its nominal rate beside a flood that `flood` starts (and stops when dropped):
/// every replayed sequence is decided while the flood goes on (a starved stream would be
/// decided only once it stopped), read whole (no frame lost) and decided as `asom eval`
/// decides it, and the recognizer's memory grows by less than `FLOOD_MEMORY_MIB` while the
/// flood lasts. Returns the status after.
fn a_replay_beside(net: &Net, recognizer_flags: &[&str], flood: impl FnOnce(&Net) -> Box<dyn std::any::Any>) -> serde_json::Value {
    /// What the queues, the flooding stream's state and Zenoh's buffers may add: a worker
    /// queue holds 8,192 frames of 1,184 bytes (10 MB: v2 frames of 70 joints), the rest is the
    /// allocator's slack.
    const FLOOD_MEMORY_MIB: f64 = 64.0;
    let mut recognizer = net.recognizer(recognizer_flags);
    let (mut record, out) = net.record("finals.jsonl");
    let pid = recognizer.0.id();
    let (before, peak, status) = memory_during(pid, || {
        let flooding = flood(net);
        std::thread::sleep(Duration::from_millis(500));
        net.replay();
        let replayed = |p: &&serde_json::Value| p["stream_id"].as_u64().is_some_and(|s| s < TEST_SEQUENCES as u64);
        // Liveness, not speed: each replayed sequence decided within a minute of the one
        // before (under CI load on two cores a whole replay beside a flood took longer than
        // one minute once), while the flood goes on.
        wait_while_progressing(Duration::from_secs(60), "the replayed sequences decided while the flood goes on", TEST_SEQUENCES, || {
            finals_of_file(&out).iter().filter(replayed).count()
        });
        drop(flooding);
        // A second for the status answers the flood used up (500 a second) to come back.
        std::thread::sleep(Duration::from_secs(1));
        net.status()
    });
    eprintln!("{}: resident {before:.1} MiB before the flood, at most {peak:.1} MiB during it; {}", net.prefix, status["counters"]);
    assert!(peak - before < FLOOD_MEMORY_MIB, "the recognizer grew from {before:.1} to {peak:.1} MiB under the flood");
    recognizer.signal(libc::SIGTERM);
    assert!(recognizer.wait_exit(Duration::from_secs(20)).success());
    assert!(record.wait_exit(Duration::from_secs(20)).success());
    let all = finals(&out);
    assert_matches_offline(&all, 0);
    let split = test_split();
    for p in all.iter().filter(|p| p["stream_id"].as_u64().unwrap() < TEST_SEQUENCES as u64) {
        let index = p["stream_id"].as_u64().unwrap() as usize;
        assert_eq!(p["frames_observed"].as_u64().unwrap(), split.sequences[index].sequence.frames.len() as u64, "sequence {index} lost frames beside the flood");
    }
    status
}

/// An `asom ingest` flooding one stream at 100,000 frames a second (a capture loop gone
/// wrong; a camera sends 30), stopped with SIGTERM when dropped.
fn flooding_ingest(net: &Net, transport: &str) -> Box<dyn std::any::Any> {
    struct Stopped(Proc);
    impl Drop for Stopped {
        fn drop(&mut self) {
            self.0.signal(libc::SIGTERM);
            assert!(self.0.wait_exit(Duration::from_secs(20)).success(), "the flooding ingest exits cleanly");
        }
    }
    let mut ingest = net.ingest(&["--source", "synthetic", "--streams", "1", "--fps", "100000", "--duration", "600", "--stream-base", FLOOD_STREAM]);
    ingest.args(["--transport", transport, "--connect", &net.endpoint]).stderr(Stdio::null());
    Box::new(Stopped(Proc(ingest.spawn().unwrap())))
}

/// One stream flooding the shared-memory input is shed; the replay beside it loses nothing.
#[test]
fn a_stream_flooding_iceoryx2_is_shed_while_a_replay_beside_it_loses_nothing() {
    let _flood = one_flood_at_a_time();
    let net = net("flood-iceoryx");
    let status = a_replay_beside(&net, &[], |net| flooding_ingest(net, "iceoryx2"));
    assert!(status["counters"]["frames_shed"].as_u64().unwrap() > 0, "no flood: {}", status["counters"]);
}

/// One stream flooding the Zenoh frame input is shed; the replay beside it (over shared
/// memory, to the same workers) loses nothing.
#[test]
fn a_stream_flooding_zenoh_is_shed_while_a_replay_beside_it_loses_nothing() {
    let _flood = one_flood_at_a_time();
    let net = net("flood-zenoh");
    let status = a_replay_beside(&net, &["--zenoh-frames"], |net| flooding_ingest(net, "zenoh"));
    assert!(status["counters"]["frames_shed"].as_u64().unwrap() > 0, "no flood: {}", status["counters"]);
}

/// Status queries sent at 20,000 a second, never waiting for an answer: the replay beside
/// them loses nothing, the recognizer stays within its memory bound, and answers a status
/// query once they stop.
#[test]
fn a_flood_of_status_queries_leaves_the_streams_and_the_memory_alone() {
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    use zenoh::Wait;
    let _flood = one_flood_at_a_time();
    let net = net("flood-status");
    let (sent, answered) = (std::sync::Arc::new(AtomicU64::new(0)), std::sync::Arc::new(AtomicU64::new(0)));
    struct Querier(std::sync::Arc<AtomicBool>, Option<std::thread::JoinHandle<()>>);
    impl Drop for Querier {
        fn drop(&mut self) {
            self.0.store(true, Ordering::Relaxed);
            self.1.take().unwrap().join().unwrap();
        }
    }
    let (counted_sent, counted_answers) = (sent.clone(), answered.clone());
    let status = a_replay_beside(&net, &[], move |net| {
        let session = zenoh::open(peer_of(&net.endpoint)).wait().unwrap();
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let stopping = stop.clone();
        let key = asom_proto::Keys::default().all_recognizer_status();
        let thread = std::thread::spawn(move || {
            while !stopping.load(Ordering::Relaxed) {
                for _ in 0..200 {
                    let answers = counted_answers.clone();
                    let asked = session.get(&key).timeout(Duration::from_secs(2)).callback(move |reply| {
                        if reply.result().is_ok() {
                            answers.fetch_add(1, Ordering::Relaxed);
                        }
                    });
                    if asked.wait().is_ok() {
                        counted_sent.fetch_add(1, Ordering::Relaxed);
                    }
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            session.close().wait().unwrap();
        });
        Box::new(Querier(stop, Some(thread)))
    });
    let (sent, answered) = (sent.load(Ordering::Relaxed), answered.load(Ordering::Relaxed));
    eprintln!("status queries: {sent} sent, {answered} answered");
    assert!(sent > 10_000, "the flood sent {sent} queries");
    assert!(answered <= sent);
    // Beyond 500 answers a second the recognizer drops them, and counts them.
    let dropped = status["counters"]["status_queries_dropped"].as_u64().unwrap();
    assert!(dropped > 0 && dropped + answered <= sent, "{dropped} dropped, {answered} answered of {sent}");
}

/// Threads of process `pid` (Linux `/proc`).
fn thread_count(pid: u32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/task")).map_or(0, |d| d.count())
}

/// One HTTP/1.1 request on a new connection, `Connection: close`: the status line and body.
fn http_request(addr: &str, path: &str) -> std::io::Result<(String, String)> {
    use std::io::{Read, Write};
    let mut stream = std::net::TcpStream::connect(addr)?;
    stream.set_read_timeout(Some(Duration::from_secs(60)))?;
    write!(stream, "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n")?;
    let mut reply = String::new();
    stream.read_to_string(&mut reply)?;
    let (head, body) = reply.split_once("\r\n\r\n").unwrap_or((&reply, ""));
    Ok((head.lines().next().unwrap_or_default().to_string(), body.to_string()))
}

/// The dashboard under a flood of HTTP clients: 300 connections that never send a request
/// and 4 clients asking for the state as fast as they are answered, on a new connection
/// each time, while a replay feeds it. No thread per connection (one each would add 300),
/// its memory within a bound; it closes the silent connections, answers the flooding
/// clients meanwhile, and a client that asks then gets the live streams.
#[test]
fn a_flood_of_http_clients_leaves_the_dashboard_bounded_and_answering() {
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    const FLOOD_MEMORY_MIB: f64 = 64.0;
    let _flood = one_flood_at_a_time();
    let net = net("flood-http");
    let _recognizer = net.recognizer(&[]);
    let (mut dashboard, url) = net.dashboard(&["--connect", &net.endpoint, "--status-every-ms", "200"]);
    let addr = url.strip_prefix("http://").and_then(|u| u.strip_suffix('/')).unwrap_or_else(|| panic!("{url}")).to_string();
    let pid = dashboard.0.id();
    std::thread::sleep(Duration::from_millis(500));
    let threads_before = thread_count(pid);
    let (stop, answered) = (AtomicBool::new(false), AtomicU64::new(0));
    let (before, peak, (threads_during, silent_closed, asked)) = memory_during(pid, || {
        std::thread::scope(|scope| {
            let silent: Vec<_> = (0..300).filter_map(|_| std::net::TcpStream::connect(&addr).ok()).collect();
            for _ in 0..4 {
                scope.spawn(|| {
                    while !stop.load(Ordering::Relaxed) {
                        if http_request(&addr, "/api/state").is_ok_and(|(status, _)| status.contains(" 200 ")) {
                            answered.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                });
            }
            net.replay();
            let threads_during = thread_count(pid);
            // The first silent connection is closed by the dashboard (end of file), not by us.
            let mut first = &silent[0];
            first.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
            let silent_closed = std::io::Read::read(&mut first, &mut [0u8; 64]).is_ok_and(|n| n == 0);
            let asked = http_request(&addr, "/api/state").unwrap();
            stop.store(true, Ordering::Relaxed);
            (threads_during, silent_closed, asked)
        })
    });
    let answered = answered.load(Ordering::Relaxed);
    eprintln!("dashboard: {threads_before} threads before, {threads_during} during; resident {before:.1} -> at most {peak:.1} MiB; {answered} floods answered");
    // Zenoh starts a few threads of its own once data flows.
    assert!(threads_during < threads_before + 16, "threads grew from {threads_before} to {threads_during} under the flood");
    assert!(peak - before < FLOOD_MEMORY_MIB, "the dashboard grew from {before:.1} to {peak:.1} MiB");
    assert!(silent_closed, "a connection that sent nothing was kept open");
    assert!(answered > 100, "the flooding clients were answered {answered} times");
    assert!(asked.0.contains(" 200 "), "{asked:?}");
    let state: serde_json::Value = serde_json::from_str(&asked.1).unwrap();
    assert!(state["stream_count"].as_u64().unwrap() > 0, "the dashboard lost the live streams: {state}");
    dashboard.signal(libc::SIGTERM);
    assert!(dashboard.wait_exit(Duration::from_secs(20)).success());
}
