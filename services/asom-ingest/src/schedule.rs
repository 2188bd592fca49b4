//! When each frame goes out.
//!
//! Every stream slot sends one frame per frame period; slots are staggered evenly inside the
//! period (slot i of C starts i/C periods late) so that C streams at f fps give a steady
//! C x f frames per second rather than bursts of C frames: a burst would queue at the
//! recognizer and show up as latency that a real set of cameras does not cause.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::time::Duration;

use asom_model::{Frame, JointLayout};
use asom_proto::{SkeletonFrame, MAX_JOINTS};

/// One sequence to send on a stream, or a stretch of a continuous stream.
#[derive(Clone, Debug)]
pub struct Take {
    pub stream_id: u64,
    pub frames: Vec<Frame>,
    /// Ground truth when known (replay, synthetic), else -1.
    pub label: i32,
    /// Per-frame ground truth (continuous streams: -1 where no action); empty: `label`.
    pub frame_labels: Vec<i32>,
    /// The first frame carries START and the last END (a sequence); false: a continuous
    /// stretch, no marks.
    pub marked: bool,
}

impl Take {
    /// A whole sequence, START to END.
    pub fn sequence(stream_id: u64, frames: Vec<Frame>, label: i32) -> Self {
        Take { stream_id, frames, label, frame_labels: Vec::new(), marked: true }
    }
}

/// What a stream slot sends, one sequence after another.
pub trait Feed {
    fn next_take(&mut self) -> Option<Take>;
}

/// A fixed list of sequences.
pub struct ListFeed(pub std::collections::VecDeque<Take>);

impl Feed for ListFeed {
    fn next_take(&mut self) -> Option<Take> {
        self.0.pop_front()
    }
}

struct Slot {
    feed: Box<dyn Feed + Send>,
    current: Option<Take>,
    position: usize,
    /// Frames this slot has sent (its clock).
    sent: u64,
    /// Per-stream frame counters: sequence numbers keep increasing across takes of a stream.
    next_sequence: std::collections::HashMap<u64, u64>,
}

/// The frames of all slots in send order, with the time each is due.
pub struct Schedule {
    slots: Vec<Slot>,
    period: Duration,
    /// (due in nanoseconds from the start, slot) of each slot's next frame.
    queue: BinaryHeap<Reverse<(u64, usize)>>,
    /// The frames' layout id and joint count.
    layout: (u32, u32),
    source_id: u64,
    body_id: u32,
}

/// A frame and when it is due, from the start of the schedule.
#[derive(Debug, Clone)]
pub struct Due {
    pub at: Duration,
    pub frame: SkeletonFrame,
}

#[derive(Debug, PartialEq, Eq)]
pub enum ScheduleError {
    Fps(String),
    Layout { joints: usize },
}

impl std::fmt::Display for ScheduleError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ScheduleError::Fps(v) => write!(f, "fps {v}: give a rate in (0, {MAX_FPS}]"),
            ScheduleError::Layout { joints } => write!(f, "{joints} joints is more than a frame holds ({MAX_JOINTS})"),
        }
    }
}

impl std::error::Error for ScheduleError {}

/// The highest rate a schedule keeps: far above any camera's, for floods that test the
/// recognizer's limits (docs/performance.md).
pub const MAX_FPS: f64 = 1_000_000.0;

impl Schedule {
    pub fn new(feeds: Vec<Box<dyn Feed + Send>>, fps: f64, layout: &JointLayout, source_id: u64) -> Result<Self, ScheduleError> {
        if !(fps.is_finite() && fps > 0.0 && fps <= MAX_FPS) {
            return Err(ScheduleError::Fps(fps.to_string()));
        }
        let period = Duration::from_secs_f64(1.0 / fps);
        let count = feeds.len().max(1) as u64;
        let mut queue = BinaryHeap::new();
        let slots: Vec<Slot> = feeds
            .into_iter()
            .map(|feed| Slot { feed, current: None, position: 0, sent: 0, next_sequence: Default::default() })
            .collect();
        for i in 0..slots.len() {
            let offset = period.as_nanos() as u64 * i as u64 / count;
            queue.push(Reverse((offset, i)));
        }
        Ok(Schedule { slots, period, queue, layout: (layout.id, layout.joint_count() as u32), source_id, body_id: 0 })
    }

    /// Frames per second over all slots while every slot is busy.
    pub fn streams(&self) -> usize {
        self.slots.len()
    }

    /// The next frame in time order, or `None` when every feed is exhausted.
    pub fn next_due(&mut self) -> Option<Due> {
        loop {
            let Reverse((at, index)) = self.queue.pop()?;
            let slot = &mut self.slots[index];
            if slot.current.as_ref().is_none_or(|t| slot.position >= t.frames.len()) {
                slot.current = slot.feed.next_take();
                slot.position = 0;
                // Empty takes carry nothing to send: skip them.
                while slot.current.as_ref().is_some_and(|t| t.frames.is_empty()) {
                    slot.current = slot.feed.next_take();
                }
                if slot.current.is_none() {
                    continue; // this slot is done; it leaves the queue
                }
            }
            let take = slot.current.as_ref().expect("checked above");
            let joints = &take.frames[slot.position];
            let sequence = slot.next_sequence.entry(take.stream_id).or_insert(0);
            let mut frame = SkeletonFrame::of_layout(take.stream_id, *sequence, self.layout.0, self.layout.1);
            *sequence += 1;
            frame.source_id = self.source_id;
            frame.body_id = self.body_id;
            frame.true_label = take.frame_labels.get(slot.position).copied().unwrap_or(take.label);
            let n = joints.len().min(MAX_JOINTS);
            frame.joint_count = n as u32;
            for (slot_joint, j) in frame.positions.iter_mut().zip(&joints[..n]) {
                *slot_joint = j.to_array();
            }
            if take.marked && slot.position == 0 {
                frame.flags |= SkeletonFrame::START;
            }
            if take.marked && slot.position + 1 == take.frames.len() {
                frame.flags |= SkeletonFrame::END;
            }
            slot.position += 1;
            slot.sent += 1;
            let next = at + self.period.as_nanos() as u64;
            self.queue.push(Reverse((next, index)));
            return Some(Due { at: Duration::from_nanos(at), frame });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use asom_proto::LayoutId;
    use asom_model::Vec3;

    fn take(stream: u64, frames: usize) -> Take {
        Take::sequence(stream, vec![vec![Vec3::new(stream as f32, 0.0, 1.0); 20]; frames], stream as i32)
    }

    #[test]
    fn slots_are_staggered_and_sequences_flagged() {
        let feeds: Vec<Box<dyn Feed + Send>> = vec![
            Box::new(ListFeed(vec![take(10, 3), take(11, 1)].into())),
            Box::new(ListFeed(vec![take(20, 2)].into())),
        ];
        let mut s = Schedule::new(feeds, 10.0, &JointLayout::kinect_v1(), 99).unwrap();
        let mut got = Vec::new();
        while let Some(d) = s.next_due() {
            got.push((d.at.as_millis() as u64, d.frame.stream_id, d.frame.sequence, d.frame.flags, d.frame.true_label));
        }
        let (start, end, both) = (SkeletonFrame::START, SkeletonFrame::END, SkeletonFrame::START | SkeletonFrame::END);
        assert_eq!(
            got,
            vec![
                (0, 10, 0, start, 10),
                (50, 20, 0, start, 20),
                (100, 10, 1, 0, 10),
                (150, 20, 1, end, 20),
                (200, 10, 2, end, 10),
                (300, 11, 0, both, 11),
            ]
        );
    }

    #[test]
    fn frames_are_valid_and_rates_are_checked() {
        let feeds: Vec<Box<dyn Feed + Send>> = vec![Box::new(ListFeed(vec![take(1, 2), take(2, 0)].into()))];
        let mut s = Schedule::new(feeds, 30.0, &JointLayout::kinect_v1(), 1).unwrap();
        let first = s.next_due().unwrap();
        assert_eq!(first.frame.validate(), Ok(LayoutId::KinectV1 as u32));
        assert_eq!(first.frame.source_id, 1);
        assert!(s.next_due().is_some());
        assert!(s.next_due().is_none(), "an empty take sends nothing");
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 2e6] {
            assert!(Schedule::new(Vec::new(), bad, &JointLayout::kinect_v1(), 1).is_err());
        }
    }
}
