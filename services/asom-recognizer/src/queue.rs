//! A worker's input queue: bounded, fair among streams, and in order with the controls.
//!
//! One stream that sends far more than the worker can read (a capture loop gone wrong, a
//! replay sent all at once next to live streams) must not make the others wait or lose
//! frames. Two rules see to it:
//! - **Turns**: the worker takes one frame of each stream with frames waiting in turn, so a
//!   frame of a quiet stream waits behind at most one frame of each other stream, not behind
//!   the whole backlog of a busy one.
//! - **Shedding**: a stream holding [`HOG_SHARE`] of the queue while the worker has other
//!   streams has its further frames dropped until it falls below, so the rest of the queue
//!   stays free for the others. A stream alone (a replay sent as fast as possible) may fill
//!   the whole queue; a frame of another stream that then finds it full takes the place of
//!   the hog's newest queued frame (as if that one had been shed), so a stream that begins
//!   beside a flood loses nothing, its first frame (START) included.
//!
//! Offers never wait: a full queue drops a frame. The receiving side must never stall on
//! one stream: a reader waiting for a flooding stream's worker would fall behind every other
//! publisher in shared memory, and Zenoh's callbacks must not block. Every kind of drop is
//! counted as shed.
//!
//! Controls (a capture source stopped, a new model, shutdown) keep their place among the
//! frames: every frame queued before one is read before it, every frame queued after, after.
//!
//! No I/O; the worker and the receiving threads share it behind a mutex, and a frame is a
//! few hundred bytes moved by value.

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

use asom_model::Pipeline;
use asom_proto::SkeletonFrame;

/// The share of a worker's queue one stream may hold while the worker serves other streams.
/// Three quarters: two streams of a replay sent at once hold about half each and are never
/// shed; a flooding stream leaves a quarter of the queue to everyone else.
pub const HOG_SHARE: f64 = 0.75;

/// What the worker takes from its queue.
#[allow(clippy::large_enum_variant)]
pub enum Input {
    /// A frame, when it was received (ns since the Unix epoch), and whether its stream was
    /// shed since its queued frames began: they are late, and a flood's partial predictions
    /// would crowd the other streams' off the Zenoh link, so it gets none until it catches up.
    Frame(SkeletonFrame, u64, Backlogged),
    Control(Control),
}

/// What the worker is told between frames.
pub enum Control {
    /// A capture source stopped: its streams end.
    SourceStopped(u64),
    /// A new model (and its id) for new sequences.
    Swap(Arc<Pipeline>, u64),
    /// No more input: close every stream and stop.
    Shutdown,
}

/// Whether a frame's stream was shed while this frame waited (see [`Input::Frame`]).
pub type Backlogged = bool;

/// What became of a frame offered to the queue.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Offered {
    Queued,
    /// Dropped: its stream holds [`HOG_SHARE`] of the queue while others are served.
    Shed,
    /// Dropped: the queue is full.
    Full,
    /// The worker has gone.
    Closed,
}

/// The frames queued between two controls, by stream, and the streams in turn.
#[derive(Default)]
struct Round {
    frames: HashMap<u64, VecDeque<(SkeletonFrame, u64)>>,
    turns: VecDeque<u64>,
    then: Option<Control>,
}

#[derive(Default)]
struct State {
    rounds: VecDeque<Round>,
    frames: usize,
    /// Frames queued per stream, over all rounds.
    by_stream: HashMap<u64, usize>,
    /// Streams shed while they had frames queued, until those are read.
    shed_streams: std::collections::HashSet<u64>,
    closed: bool,
    /// The worker is waiting for input: only then is it woken (a wake-up is a system call,
    /// too dear for every frame of a busy worker).
    worker_waiting: bool,
}

impl State {
    /// The round new frames go to: the last one, unless a control ends it.
    fn open_round(&mut self) -> &mut Round {
        if self.rounds.back().is_none_or(|r| r.then.is_some()) {
            self.rounds.push_back(Round::default());
        }
        self.rounds.back_mut().expect("just ensured")
    }

    fn push(&mut self, frame: SkeletonFrame, received_ns: u64) {
        let stream = frame.stream_id;
        let round = self.open_round();
        let waiting = round.frames.entry(stream).or_default();
        if waiting.is_empty() {
            round.turns.push_back(stream);
        }
        waiting.push_back((frame, received_ns));
        self.frames += 1;
        *self.by_stream.entry(stream).or_default() += 1;
    }

    /// Drops the newest queued frame of `stream` (it holds more than its share and a frame
    /// of another stream needs the room); false when it has none queued.
    fn drop_newest(&mut self, stream: u64) -> bool {
        let Some(round) = self.rounds.iter_mut().rev().find(|r| r.frames.contains_key(&stream)) else { return false };
        let waiting = round.frames.get_mut(&stream).expect("found above");
        waiting.pop_back();
        if waiting.is_empty() {
            round.frames.remove(&stream);
            round.turns.retain(|&s| s != stream);
        }
        self.forget_one(stream);
        self.mark_shed(stream);
        true
    }

    /// One frame of `stream` left the queue (read or dropped): the counts follow.
    fn forget_one(&mut self, stream: u64) {
        self.frames -= 1;
        if let std::collections::hash_map::Entry::Occupied(mut left) = self.by_stream.entry(stream) {
            *left.get_mut() -= 1;
            if *left.get() == 0 {
                left.remove();
            }
        }
    }

    /// A frame of `stream` was dropped: the frames it still has queued are late (backlogged).
    fn mark_shed(&mut self, stream: u64) {
        if self.by_stream.contains_key(&stream) {
            self.shed_streams.insert(stream);
        }
    }

    /// The stream holding the most queued frames, if it holds at least `limit`.
    fn hog(&self, limit: usize) -> Option<u64> {
        self.by_stream.iter().filter(|&(_, &n)| n >= limit).max_by_key(|&(_, &n)| n).map(|(&s, _)| s)
    }

    /// The next input in order, the next stream's turn within the first round.
    fn pop(&mut self) -> Option<Input> {
        let round = self.rounds.front_mut()?;
        let Some(stream) = round.turns.pop_front() else {
            // The first round's frames are read: its control, if a control ends it (a round
            // without one is the last, still open: nothing more to read).
            let control = round.then.take()?;
            self.rounds.pop_front();
            return Some(Input::Control(control));
        };
        let waiting = round.frames.get_mut(&stream).expect("a stream in turn has frames");
        let (frame, received_ns) = waiting.pop_front().expect("a stream in turn has frames");
        if waiting.is_empty() {
            round.frames.remove(&stream);
        } else {
            round.turns.push_back(stream);
        }
        self.forget_one(stream);
        let backlogged = self.shed_streams.contains(&stream);
        if backlogged && !self.by_stream.contains_key(&stream) {
            self.shed_streams.remove(&stream);
        }
        Some(Input::Frame(frame, received_ns, backlogged))
    }
}

/// One worker's queue; the receiving side offers, the worker takes.
pub struct WorkQueue {
    state: Mutex<State>,
    /// Signalled when something is queued.
    filled: Condvar,
    capacity: usize,
    hog_limit: usize,
    /// The worker's live streams, as it last said ([`WorkQueue::set_live_streams`]).
    live_streams: AtomicUsize,
    shed: AtomicU64,
}

impl WorkQueue {
    /// A queue of at most `capacity` frames (controls come on top; they are few).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        WorkQueue {
            state: Mutex::new(State::default()),
            filled: Condvar::new(),
            capacity,
            hog_limit: ((capacity as f64 * HOG_SHARE).ceil() as usize).max(1),
            live_streams: AtomicUsize::new(0),
            shed: AtomicU64::new(0),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Whether a frame of `stream` is to be shed now.
    fn sheds(&self, state: &State, stream: u64) -> bool {
        let held = state.by_stream.get(&stream).copied().unwrap_or(0);
        let others = state.by_stream.len() > 1 || self.live_streams.load(Ordering::Relaxed) > 1;
        held >= self.hog_limit && others
    }

    /// Offers a frame received at `received_ns`; a frame not queued is counted as shed.
    pub fn offer(&self, frame: SkeletonFrame, received_ns: u64) -> Offered {
        let mut state = self.lock();
        let dropped = if state.closed {
            return Offered::Closed;
        } else if self.sheds(&state, frame.stream_id) {
            Some(Offered::Shed)
        } else if state.frames >= self.capacity {
            // A hog that filled the queue alone gives up its newest frame to another stream.
            match state.hog(self.hog_limit).filter(|&h| h != frame.stream_id) {
                Some(hog) if state.drop_newest(hog) => {
                    self.shed.fetch_add(1, Ordering::Relaxed);
                    None
                }
                _ => Some(Offered::Full),
            }
        } else {
            None
        };
        if let Some(dropped) = dropped {
            self.shed.fetch_add(1, Ordering::Relaxed);
            state.mark_shed(frame.stream_id);
            return dropped;
        }
        state.push(frame, received_ns);
        let wake = state.worker_waiting;
        drop(state);
        if wake {
            self.filled.notify_one();
        }
        Offered::Queued
    }

    /// Queues a control after every frame queued so far; false when the worker has gone.
    pub fn control(&self, control: Control) -> bool {
        let mut state = self.lock();
        if state.closed {
            return false;
        }
        state.open_round().then = Some(control);
        let wake = state.worker_waiting;
        drop(state);
        if wake {
            self.filled.notify_one();
        }
        true
    }

    /// The next input, waiting at most `timeout` for one.
    pub fn take(&self, timeout: Duration) -> Option<Input> {
        let mut state = self.lock();
        if state.rounds.iter().all(|r| r.turns.is_empty() && r.then.is_none()) {
            state.worker_waiting = true;
            state = self.filled.wait_timeout(state, timeout).unwrap_or_else(|p| p.into_inner()).0;
            state.worker_waiting = false;
        }
        state.pop()
    }

    /// The worker says how many streams it reads now (a stream alone is never shed).
    pub fn set_live_streams(&self, streams: usize) {
        self.live_streams.store(streams, Ordering::Relaxed);
    }

    /// The worker has stopped: offers fail from now on.
    pub fn close(&self) {
        self.lock().closed = true;
    }

    /// Frames dropped so far, shed or finding the queue full.
    pub fn shed(&self) -> u64 {
        self.shed.load(Ordering::Relaxed)
    }

    /// Whether a frame of `stream` is queued (handed over, not yet read).
    pub fn holds(&self, stream: u64) -> bool {
        self.lock().by_stream.contains_key(&stream)
    }

    /// Frames queued now.
    pub fn len(&self) -> usize {
        self.lock().frames
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(stream: u64, sequence: u64) -> SkeletonFrame {
        SkeletonFrame::of_layout(stream, sequence, 1, 20)
    }

    fn next(q: &WorkQueue) -> Option<(u64, u64)> {
        match q.take(Duration::ZERO)? {
            Input::Frame(f, ..) => Some((f.stream_id, f.sequence)),
            Input::Control(Control::SourceStopped(s)) => Some((u64::MAX, s)),
            Input::Control(_) => Some((u64::MAX, u64::MAX)),
        }
    }

    /// A quiet stream's frame is read after one frame of the busy stream, not its backlog;
    /// each stream's frames stay in their order.
    #[test]
    fn streams_take_turns_and_keep_their_order() {
        let q = WorkQueue::new(100);
        for s in 0..5 {
            assert_eq!(q.offer(frame(1, s), 0), Offered::Queued);
        }
        q.offer(frame(2, 0), 0);
        q.offer(frame(2, 1), 0);
        let order: Vec<_> = std::iter::from_fn(|| next(&q)).collect();
        assert_eq!(order, [(1, 0), (2, 0), (1, 1), (2, 1), (1, 2), (1, 3), (1, 4)]);
        assert!(q.is_empty());
    }

    /// Every frame queued before a control is read before it, every frame after, after.
    #[test]
    fn controls_keep_their_place_among_the_frames() {
        let q = WorkQueue::new(100);
        q.offer(frame(1, 0), 0);
        q.offer(frame(2, 0), 0);
        assert!(q.control(Control::SourceStopped(7)));
        q.offer(frame(1, 1), 0);
        assert!(q.control(Control::SourceStopped(8)));
        let order: Vec<_> = std::iter::from_fn(|| next(&q)).collect();
        assert_eq!(order, [(1, 0), (2, 0), (u64::MAX, 7), (1, 1), (u64::MAX, 8)]);
    }

    /// A stream holding three quarters of the queue is shed while another is served, and
    /// queued again once it falls below; the other streams find room: in the free quarter,
    /// then in the hog's place while it holds its share, and only then is the queue full.
    #[test]
    fn a_hog_is_shed_while_others_are_served() {
        let q = WorkQueue::new(8);
        q.set_live_streams(2);
        let offered: Vec<_> = (0..10).map(|s| q.offer(frame(1, s), 0)).collect();
        assert_eq!(offered[..6], [Offered::Queued; 6]);
        assert_eq!(offered[6..], [Offered::Shed; 4]);
        assert_eq!(q.offer(frame(2, 0), 0), Offered::Queued);
        assert_eq!(q.offer(frame(2, 1), 0), Offered::Queued);
        assert_eq!(q.offer(frame(3, 0), 0), Offered::Queued, "in the place of the hog's newest");
        assert_eq!(q.offer(frame(4, 0), 0), Offered::Full, "the hog below its share gives way no more");
        assert_eq!(q.shed(), 6, "shed, given way and full all counted");
        // Below its share after one frame read: queued again.
        assert_eq!(next(&q), Some((1, 0)));
        assert_eq!(q.offer(frame(1, 10), 0), Offered::Queued);
        assert_eq!(next(&q), Some((2, 0)), "the other stream's turn");
    }

    /// The frames a shed stream had queued come out marked backlogged (no partials for
    /// them) until its backlog is read; another stream's do not.
    #[test]
    fn a_shed_streams_queued_frames_are_backlogged_until_read() {
        let q = WorkQueue::new(4);
        q.set_live_streams(2);
        let offered: Vec<_> = (0..4).map(|s| q.offer(frame(1, s), 0)).collect();
        assert_eq!(offered, [Offered::Queued, Offered::Queued, Offered::Queued, Offered::Shed]);
        q.offer(frame(2, 0), 0);
        let backlogged = |q: &WorkQueue| match q.take(Duration::ZERO) {
            Some(Input::Frame(f, _, late)) => (f.stream_id, late),
            _ => panic!("a frame"),
        };
        assert_eq!(backlogged(&q), (1, true));
        assert_eq!(backlogged(&q), (2, false));
        assert_eq!(backlogged(&q), (1, true));
        assert_eq!(backlogged(&q), (1, true));
        q.offer(frame(1, 4), 0);
        assert_eq!(backlogged(&q), (1, false), "caught up");
    }

    /// A stream alone is not shed: it may fill the whole queue, and only then loses frames.
    #[test]
    fn a_lone_stream_fills_the_queue() {
        let q = WorkQueue::new(8);
        q.set_live_streams(1);
        let offered: Vec<_> = (0..9).map(|s| q.offer(frame(1, s), 0)).collect();
        assert_eq!(offered[..8], [Offered::Queued; 8]);
        assert_eq!(offered[8], Offered::Full);
        let read: Vec<_> = std::iter::from_fn(|| next(&q)).map(|(_, s)| s).collect();
        assert_eq!(read, (0..8).collect::<Vec<_>>());
    }

    /// A stream that filled the queue alone makes room for another stream's frames: each
    /// takes the place of the hog's newest queued frame, which is counted as shed; the hog's
    /// remaining frames come out in order and backlogged, and it cannot grow back past its
    /// share while the other stream is served.
    #[test]
    fn a_stream_beside_a_lone_hog_takes_its_newest_frames_places() {
        let q = WorkQueue::new(8);
        q.set_live_streams(1);
        for s in 0..8 {
            assert_eq!(q.offer(frame(1, s), 0), Offered::Queued);
        }
        assert_eq!(q.offer(frame(2, 0), 0), Offered::Queued, "the newcomer's first frame");
        assert_eq!(q.offer(frame(2, 1), 0), Offered::Queued);
        assert_eq!(q.shed(), 2, "two of the hog's frames gave way");
        assert_eq!(q.offer(frame(1, 8), 0), Offered::Shed, "the hog holds its share beside another stream");
        q.set_live_streams(2);
        let order: Vec<_> = std::iter::from_fn(|| next(&q)).collect();
        assert_eq!(order, [(1, 0), (2, 0), (1, 1), (2, 1), (1, 2), (1, 3), (1, 4), (1, 5)]);
        // A control between the hog's frames: its newest frame, after the control, goes first.
        let q = WorkQueue::new(4);
        q.offer(frame(1, 0), 0);
        q.offer(frame(1, 1), 0);
        q.control(Control::SourceStopped(9));
        q.offer(frame(1, 2), 0);
        q.offer(frame(1, 3), 0);
        assert_eq!(q.offer(frame(2, 0), 0), Offered::Queued);
        let order: Vec<_> = std::iter::from_fn(|| next(&q)).collect();
        assert_eq!(order, [(1, 0), (1, 1), (u64::MAX, 9), (1, 2), (2, 0)]);
    }

    /// A full queue of streams within their shares refuses a frame: nobody's is taken.
    #[test]
    fn a_full_queue_without_a_hog_drops_the_newcomer() {
        let q = WorkQueue::new(4);
        for s in 0..2 {
            q.offer(frame(1, s), 0);
            q.offer(frame(2, s), 0);
        }
        assert_eq!(q.offer(frame(3, 0), 0), Offered::Full);
        assert_eq!(q.len(), 4);
    }

    /// Once the worker has gone, frames and controls are refused.
    #[test]
    fn a_closed_queue_refuses() {
        let q = WorkQueue::new(4);
        q.close();
        assert_eq!(q.offer(frame(1, 0), 0), Offered::Closed);
        assert!(!q.control(Control::Shutdown));
        assert_eq!(q.shed(), 0);
    }
}
