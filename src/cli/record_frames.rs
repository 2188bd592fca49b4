//! `asom record --frames FILE`: the raw frames of live streams, as a recordings file.
//!
//! Frames are read as the recognizer reads them (iceoryx2 on this machine, or Zenoh with
//! `--zenoh-frames`) and written in the generic JSON Lines format (docs/data-formats.md), one
//! line a frame, so `asom train`, `asom eval` and `asom calibrate` read the recording as they
//! read any other. Each sequence gets a name: a START begins a new one, so does a new body on
//! the stream; a stream without marks is one continuous sequence. Every line is written whole
//! and the file is flushed after each batch of frames, so a recording that is interrupted (a
//! crash, a kill) keeps every complete line; the loaders report a torn last line and skip it.

use std::collections::HashMap;
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use asom_link::{IceoryxArgs, KeyArgs, Role, ZenohArgs};
use asom_model::{JointLayout, Vec3};
use asom_proto::SkeletonFrame;
use clap::Args;
use tracing::{info, warn};

/// What `asom record --frames` writes on every line besides the joints.
#[derive(Args, Clone, Debug, Default)]
pub struct FrameRecordArgs {
    /// Record the raw frames of the live streams to this JSON Lines file (docs/data-formats.md)
    /// instead of predictions: recordings to train on (`asom train --dataset FILE`).
    #[arg(long, value_name = "FILE")]
    pub frames: Option<PathBuf>,
    /// The action every recorded frame is labelled with (the class `asom train` learns). Empty:
    /// frames of no action, e.g. a continuous recording to label later.
    #[arg(long, default_value = "", requires = "frames")]
    pub label: String,
    /// The person recorded, for cross-subject splits (`--test-subjects`).
    #[arg(long, default_value_t = 0, requires = "frames")]
    pub subject: u32,
    /// Sequence names begin with this (default: `rec<unix milliseconds>-`): recordings made
    /// at different times can share one file.
    #[arg(long, requires = "frames")]
    pub sequence_prefix: Option<String>,
    /// Layout files for frames of your own layouts (their id has the top bit set); frames of
    /// built-in layouts are named by the layout's name.
    #[arg(long = "layout-file", value_name = "FILE", requires = "frames")]
    pub layout_files: Vec<PathBuf>,
    /// Take the frames from Zenoh (`<prefix>/frames/*`) instead of iceoryx2.
    #[arg(long, requires = "frames")]
    pub zenoh_frames: bool,
    #[command(flatten)]
    pub iceoryx: IceoryxArgs,
}

/// How frames become rows: each stream's current sequence name, and the layouts by id.
pub struct FrameRows {
    label: String,
    subject: u32,
    prefix: String,
    /// By wire id: the name rows give the layout (a built-in's name, or the file's path).
    layouts: HashMap<u32, (JointLayout, String)>,
    /// Per stream: (body, sequence name) of the sequence being recorded.
    open: HashMap<u64, (u32, String)>,
    /// Sequences begun per stream, for their names.
    begun: HashMap<u64, u64>,
    pub written: u64,
    pub skipped: HashMap<&'static str, u64>,
}

impl FrameRows {
    pub fn new(label: &str, subject: u32, prefix: &str, layout_files: &[PathBuf]) -> Result<Self> {
        let mut layouts: HashMap<u32, (JointLayout, String)> =
            asom_model::layout::builtin_layouts().into_iter().map(|l| (l.id, (l.clone(), l.name))).collect();
        for path in layout_files {
            let spec = path.display().to_string();
            let layout = asom_data::layouts::resolve(&spec, None).with_context(|| format!("--layout-file {spec}"))?;
            layouts.insert(layout.id, (layout, spec));
        }
        Ok(FrameRows {
            label: label.to_string(),
            subject,
            prefix: prefix.to_string(),
            layouts,
            open: HashMap::new(),
            begun: HashMap::new(),
            written: 0,
            skipped: HashMap::new(),
        })
    }

    /// Writes the frame's row; a frame that is not valid or of an unknown layout is counted
    /// and skipped (logged the first time for each reason).
    pub fn write(&mut self, frame: &SkeletonFrame, out: &mut impl Write) -> Result<()> {
        let (joints, layout_name) = match self.readable(frame) {
            Ok(read) => read,
            Err((reason, detail)) => {
                let n = self.skipped.entry(reason).or_default();
                *n += 1;
                if *n == 1 {
                    warn!(stream = frame.stream_id, reason, "frame not recorded: {detail}");
                }
                return Ok(());
            }
        };
        let sequence = self.sequence_of(frame);
        asom_data::generic::write_row(out, &sequence, &self.label, self.subject, &layout_name, &joints)?;
        self.written += 1;
        if frame.is_end() {
            self.open.remove(&frame.stream_id);
        }
        Ok(())
    }

    /// The frame's joints and the name its row gives its layout, or why it cannot be recorded.
    fn readable(&self, frame: &SkeletonFrame) -> Result<(Vec<Vec3>, String), (&'static str, String)> {
        let layout_id = frame.validate().map_err(|e| (e.code(), e.to_string()))?;
        let (layout, name) = self
            .layouts
            .get(&layout_id)
            .ok_or_else(|| ("unknown_layout", format!("layout id {layout_id:#x}: give its file with --layout-file")))?;
        if layout.joint_count() != frame.joint_count as usize {
            return Err(("joint_count", format!("{} joints for layout {}", frame.joint_count, layout.name)));
        }
        Ok((frame.joints().iter().map(|p| Vec3::from_array(*p)).collect(), name.clone()))
    }

    /// The name of the sequence the frame belongs to: a new one at a START, for a new body,
    /// or after an END.
    fn sequence_of(&mut self, frame: &SkeletonFrame) -> String {
        match self.open.get(&frame.stream_id) {
            Some((body, name)) if *body == frame.body_id && !frame.is_start() => name.clone(),
            _ => {
                let n = self.begun.entry(frame.stream_id).or_default();
                *n += 1;
                let name = format!("{}s{}-{}", self.prefix, frame.stream_id, n);
                self.open.insert(frame.stream_id, (frame.body_id, name.clone()));
                name
            }
        }
    }
}

/// Records until the deadline or SIGINT / SIGTERM; the file is complete to its last line.
pub fn record(args: &FrameRecordArgs, path: &std::path::Path, keys: &KeyArgs, zenoh: &ZenohArgs, deadline: Option<Instant>) -> Result<()> {
    let keys = keys.keys()?;
    let prefix = args.sequence_prefix.clone().unwrap_or_else(|| format!("rec{}-", asom_proto::now_ns() / 1_000_000));
    let rows = FrameRows::new(&args.label, args.subject, &prefix, &args.layout_files)?;
    let file = std::fs::OpenOptions::new().create(true).append(true).open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut recording = Recording { rows, out: std::io::BufWriter::new(file) };
    let stop = Arc::new(AtomicBool::new(false));
    let runtime = asom_link::runtime(1)?;
    let on_signal = stop.clone();
    runtime.spawn(async move {
        asom_link::wait_for_signal().await;
        on_signal.store(true, Ordering::SeqCst);
    });
    let done = || stop.load(Ordering::Relaxed) || deadline.is_some_and(|d| Instant::now() >= d);
    let ready = |from: &str| {
        info!(file = %path.display(), label = args.label, subject = args.subject, "recording frames");
        eprintln!("recording the frames of {from} to {}; Ctrl-C stops", path.display());
    };
    if args.zenoh_frames {
        recording.take_from_zenoh(&runtime, zenoh, &keys, ready, done)?;
    } else {
        recording.take_from_iceoryx(&args.iceoryx, &keys, ready, done)?;
    }
    recording.out.flush().with_context(|| format!("writing {}", path.display()))?;
    let skipped: u64 = recording.rows.skipped.values().sum();
    eprintln!("recorded {} frames to {} ({} skipped)", recording.rows.written, path.display(), skipped);
    Ok(())
}

/// How long the reader sleeps with nothing to read, at most.
const IDLE_WAIT: Duration = Duration::from_millis(20);

/// Rows going into a file.
struct Recording<W: Write> {
    rows: FrameRows,
    out: W,
}

impl<W: Write> Recording<W> {
    /// Frames from iceoryx2 until `done`; `ready` is told once the subscriber is up.
    fn take_from_iceoryx(&mut self, iceoryx: &IceoryxArgs, keys: &asom_proto::Keys, ready: impl FnOnce(&str), done: impl Fn() -> bool) -> Result<()> {
        let config = iceoryx.config()?;
        let ports = asom_link::iceoryx::open(&config, keys, &format!("asom-record-{}", std::process::id())).map_err(|e| anyhow!(e))?;
        let frames = ports.frames.subscriber_builder().create().map_err(|e| anyhow!("creating the frame subscriber: {e:?}"))?;
        let wake = ports.wake.listener_builder().create().map_err(|e| anyhow!("creating the wake-up listener: {e:?}"))?;
        ready(&format!("iceoryx2 service {}", keys.frame_service()));
        while !done() {
            let mut any = false;
            while let Some(sample) = frames.receive().map_err(|e| anyhow!("receiving frames: {e:?}"))? {
                let frame: SkeletonFrame = *sample;
                drop(sample);
                self.rows.write(&frame, &mut self.out)?;
                any = true;
            }
            if any {
                self.out.flush()?;
            } else if wake.timed_wait(|_| {}, IDLE_WAIT).is_err() {
                std::thread::sleep(IDLE_WAIT);
            }
        }
        Ok(())
    }

    /// Frames from Zenoh until `done`; `ready` is told once the subscriber is up.
    fn take_from_zenoh(
        &mut self,
        runtime: &tokio::runtime::Runtime,
        zenoh: &ZenohArgs,
        keys: &asom_proto::Keys,
        ready: impl FnOnce(&str),
        done: impl Fn() -> bool,
    ) -> Result<()> {
        use zenoh::Wait;
        let _context = runtime.enter();
        let session = zenoh::open(zenoh.config(Role::Client)?).wait().map_err(|e| anyhow!("opening Zenoh: {e}"))?;
        let subscriber = session
            .declare_subscriber(keys.all_frames())
            .with(zenoh::handlers::FifoChannel::new(65_536))
            .wait()
            .map_err(|e| anyhow!("subscribing to {}: {e}", keys.all_frames()))?;
        ready(&keys.all_frames());
        let mut bad = 0u64;
        while !done() {
            let Ok(Some(sample)) = subscriber.recv_timeout(IDLE_WAIT) else { continue };
            let mut next = Some(sample);
            while let Some(sample) = next {
                match SkeletonFrame::from_bytes(&sample.payload().to_bytes()) {
                    Ok(frame) => self.rows.write(&frame, &mut self.out)?,
                    Err(e) => {
                        bad += 1;
                        if bad.is_power_of_two() {
                            warn!(bad, "undecodable frame payload on {}: {e}", sample.key_expr());
                        }
                    }
                }
                next = subscriber.try_recv().ok().flatten();
            }
            self.out.flush()?;
        }
        session.close().wait().map_err(|e| anyhow!("closing Zenoh: {e}"))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use asom_proto::LayoutId;

    fn frame(stream: u64, sequence: u64, flags: u32, body: u32) -> SkeletonFrame {
        let mut f = SkeletonFrame::new(stream, sequence, LayoutId::KinectV1);
        for (k, p) in f.positions.iter_mut().take(20).enumerate() {
            *p = [k as f32 * 0.01, 1.0 + k as f32 * 0.02, 2.5];
        }
        f.flags = flags;
        f.body_id = body;
        f
    }

    /// START begins a sequence, END ends it, a new body begins one, a stream without marks is
    /// one sequence; bad frames are counted, not written; rows read back as recordings.
    #[test]
    fn frames_become_named_sequences_that_read_back_as_recordings() {
        let mut rows = FrameRows::new("wave", 3, "t-", &[]).unwrap();
        let mut out = Vec::new();
        let (start, end) = (SkeletonFrame::START, SkeletonFrame::END);
        for f in [frame(1, 0, start, 0), frame(2, 0, 0, 0), frame(1, 1, 0, 0), frame(1, 2, end, 0), frame(1, 3, start, 0), frame(2, 1, 0, 0), frame(2, 2, 0, 5)] {
            rows.write(&f, &mut out).unwrap();
        }
        let mut bad = frame(1, 4, 0, 0);
        bad.positions[0][0] = f32::NAN;
        rows.write(&bad, &mut out).unwrap();
        assert_eq!((rows.written, rows.skipped.values().sum::<u64>()), (7, 1));
        let text = String::from_utf8(out).unwrap();
        let (data, _) = asom_data::generic::parse_jsonl(&text, "rec.jsonl").unwrap();
        let names: Vec<(&str, usize)> = data.sequences.iter().map(|s| (s.sequence.id.as_str(), s.sequence.frames.len())).collect();
        assert_eq!(names, [("t-s1-1", 3), ("t-s2-1", 2), ("t-s1-2", 1), ("t-s2-2", 1)]);
        assert_eq!(data.class_names, ["wave"]);
        assert!(data.sequences.iter().all(|s| s.subject == 3));
        assert_eq!(data.sequences[0].sequence.frames[0][19], Vec3::new(19.0 * 0.01, 1.0 + 19.0 * 0.02, 2.5), "joints exactly as sent");
    }
}
