//! Issue 15: what would a stated answer lag buy? Today the answer about frame t goes out at
//! frame t (the current prediction). With a lag of L frames, it would go out at frame t + L,
//! with what the recognizer knows then. This example scores that contract offline, from the
//! decisions `asom eval --continuous --decisions FILE` writes (every frame's answer and
//! every segment found), for each lag asked for.
//!
//! The answer about frame t, given at u = t + L: if t lies inside a found segment whose onset
//! was confirmed by u (`confirm` frames after its first, which is `segment.pre_roll +
//! segment.onset_frames - 1`), the answer given at u, or the segment's final if it had ended
//! by u. Otherwise it is the answer given at t (no action, or an ended action lingering).
//! Frame accuracy and background false alarms are then counted as `asom eval` counts them,
//! pooled over every stream of every file.
//!
//! ```sh
//! asom eval --model M --dataset synthetic ... --continuous --decisions d.jsonl
//! cargo run --profile test -p asom-experiments --example answer_lag -- 4 0,2,4,8 d.jsonl [more.jsonl ...]
//! ```

use std::collections::BTreeMap;

use serde::Deserialize;

/// One line of a decisions file: a frame's answer, or a segment found.
#[derive(Deserialize)]
#[serde(untagged)]
enum Line {
    // First: a frame's fields are all optional but its stream, so it would match a segment too.
    Segment { stream: String, segment: (usize, usize), #[serde(rename = "final")] final_class: Option<usize> },
    Frame { stream: String, truth: Option<usize>, asserted: Option<usize> },
}

#[derive(Default)]
struct Stream {
    truth: Vec<Option<usize>>,
    asserted: Vec<Option<usize>>,
    segments: Vec<((usize, usize), Option<usize>)>,
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usage = "answer_lag CONFIRM LAGS FILE...: CONFIRM frames from a segment's first to the one confirming it, LAGS e.g. 0,2,4";
    let confirm: usize = args.get(1).and_then(|a| a.parse().ok()).expect(usage);
    let lags: Vec<usize> = args.get(2).expect(usage).split(',').map(|l| l.parse().expect(usage)).collect();
    let mut streams: Vec<Stream> = Vec::new();
    for path in &args[3..] {
        let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let mut of_file: BTreeMap<String, Stream> = BTreeMap::new();
        for (n, line) in text.lines().enumerate() {
            match serde_json::from_str::<Line>(line).unwrap_or_else(|e| panic!("{path}:{}: {e}", n + 1)) {
                Line::Frame { stream, truth, asserted } => {
                    let s = of_file.entry(stream).or_default();
                    s.truth.push(truth);
                    s.asserted.push(asserted);
                }
                Line::Segment { stream, segment, final_class } => of_file.entry(stream).or_default().segments.push((segment, final_class)),
            }
        }
        streams.extend(of_file.into_values());
    }
    println!("| answer lag (frames) | frame accuracy % | background false alarm |");
    println!("|---|---|---|");
    for &lag in &lags {
        let (mut right, mut actions, mut alarms, mut background) = (0usize, 0usize, 0usize, 0usize);
        for s in &streams {
            for t in 0..s.truth.len() {
                let answer = lagged_answer(s, t, lag, confirm);
                match s.truth[t] {
                    Some(label) => {
                        actions += 1;
                        right += usize::from(answer == Some(label));
                    }
                    None => {
                        background += 1;
                        alarms += usize::from(answer.is_some());
                    }
                }
            }
        }
        println!("| {lag} | {:.2} | {:.3} |", 100.0 * right as f64 / actions.max(1) as f64, alarms as f64 / background.max(1) as f64);
    }
}

/// The class asserted about frame `t` when the answer may wait `lag` frames.
fn lagged_answer(s: &Stream, t: usize, lag: usize, confirm: usize) -> Option<usize> {
    let u = (t + lag).min(s.truth.len() - 1);
    if lag == 0 {
        return s.asserted[t];
    }
    for &((first, end), final_class) in &s.segments {
        if first <= t && t < end && first + confirm <= u {
            return if u < end { s.asserted[u] } else { final_class };
        }
    }
    s.asserted[t]
}
