//! The receiving side: frames from shared memory (iceoryx2) and from Zenoh's callbacks to the
//! worker that owns their stream, the capture sources' start and stop, and how far the input
//! has been read.
//!
//! A subscriber takes from its publishers in turn (iceoryx2 0.10 alternates between those with
//! samples waiting; `a_stop_waits_for_its_sources_frames_behind_a_busy_publisher` pins it), so
//! a flood does not hold another publisher's frames back for long. But frames wait in shared
//! memory (up to the subscriber buffer per publisher) for as long as the publishers outrun
//! this thread, and two things must not be decided while they wait: that their stream went
//! silent (idle expiry would end it in the middle, and its later frames would begin a second
//! sequence), and that their source stopped (its stop would overtake its last frames).
//! [`ReadClock`] says up to when everything published has been read: the start of the last
//! pass that found shared memory empty. The workers measure silence up to it; a source's stop
//! is handed on once the clock passes the moment the stop came in. Neither waits longer than
//! [`READ_LAG_LIMIT`], so a reader that never catches up still ends streams.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, RwLock};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use asom_link::iceoryx;
use asom_proto::{now_ns, IngestEventKind, Keys, SkeletonFrame};
use tracing::{info, warn};

use crate::queue::{Control, Offered, WorkQueue};

/// Frames a worker's queue holds: as many as a recognizer used to hold in shared memory and
/// its queues together, so that a replay sent all at once loses no more than before.
const WORKER_QUEUE: usize = 2 * iceoryx::FRAME_QUEUE;
/// With nothing to read, the receive thread sleeps until a publisher notifies the wake-up
/// service, or this long: a publisher that does not notify is read this late at most, and
/// an idle daemon wakes 200 times a second instead of thousands.
const UNNOTIFIED_POLL: Duration = Duration::from_millis(5);
/// How often the receive thread looks at the stop flag when it has no iceoryx2 to wait on.
const STOP_CHECK: Duration = Duration::from_millis(20);
/// Frames taken from shared memory in one pass at most, so that events are not starved.
const FRAMES_PER_PASS: usize = 1024;
/// How far behind now the input is taken to be read at most: a stream silent this much longer
/// than its timeout expires, and a source's stop is handed on this late, even while shared
/// memory is never empty (a flood this thread cannot keep up with).
pub const READ_LAG_LIMIT: Duration = Duration::from_secs(10);

/// Up to when every frame published has been handed to the workers (see the module's top).
pub struct ReadClock {
    base: Instant,
    /// Nanoseconds after `base`.
    read_until_ns: AtomicU64,
    /// False with Zenoh frames only: nothing waits unread on our side, the clock is now.
    shared_memory: bool,
}

impl ReadClock {
    pub fn new(shared_memory: bool) -> Self {
        ReadClock { base: Instant::now(), read_until_ns: AtomicU64::new(0), shared_memory }
    }

    /// Everything published before `at` has been handed over.
    fn read_up_to(&self, at: Instant) {
        let ns = at.saturating_duration_since(self.base).as_nanos() as u64;
        self.read_until_ns.fetch_max(ns, Ordering::Release);
    }

    /// Up to when the input has been read, as seen at `now`: never after now, never more than
    /// [`READ_LAG_LIMIT`] before it.
    pub fn read_until(&self, now: Instant) -> Instant {
        if !self.shared_memory {
            return now;
        }
        let read = self.base + Duration::from_nanos(self.read_until_ns.load(Ordering::Acquire));
        let floor = now.checked_sub(READ_LAG_LIMIT).unwrap_or(self.base);
        read.min(now).max(floor)
    }
}

/// How frames reach the workers: one bounded queue per worker ([`WorkQueue`], fair among
/// its streams), a stream always to the same one, and (when recognizers share the namespace)
/// only the streams this one serves.
#[derive(Clone)]
pub(crate) struct Handoff {
    pub workers: Vec<Arc<WorkQueue>>,
    share: Option<Arc<RwLock<crate::share::Membership>>>,
    pub clock: Arc<ReadClock>,
}

impl Handoff {
    /// The hand-off (reading shared memory or not: [`ReadClock::new`]); each worker takes
    /// from its queue.
    pub fn new(workers: usize, share: Option<Arc<RwLock<crate::share::Membership>>>, shared_memory: bool) -> (Self, Vec<Arc<WorkQueue>>) {
        let queues: Vec<_> = (0..workers).map(|_| Arc::new(WorkQueue::new(WORKER_QUEUE))).collect();
        (Handoff { workers: queues.clone(), share, clock: Arc::new(ReadClock::new(shared_memory)) }, queues)
    }

    fn worker_of(&self, stream: u64) -> usize {
        (stream % self.workers.len() as u64) as usize
    }

    /// Frames of streams another live recognizer serves are not ours: skipped, not counted.
    pub fn mine(&self, stream: u64) -> bool {
        self.share.as_ref().is_none_or(|m| m.read().unwrap_or_else(|p| p.into_inner()).owns(stream))
    }

    /// Offers a frame received now to its stream's worker, never waiting.
    pub fn offer(&self, frame: SkeletonFrame) -> Offered {
        self.workers[self.worker_of(frame.stream_id)].offer(frame, now_ns())
    }

    /// Queues a control for a worker after its frames; false when the worker has gone.
    pub fn control(&self, worker: usize, control: Control) -> bool {
        self.workers[worker].control(control)
    }
}

/// The receiving thread: owns the iceoryx2 ports (not `Send`), takes frames from shared
/// memory and hands each to its stream's worker, then sleeps until a publisher notifies the
/// wake-up service (or [`UNNOTIFIED_POLL`] passes). It never waits for a worker: a frame
/// that finds its worker's queue full, or its stream holding most of it, is shed
/// ([`crate::queue`]): a reader that waited on a flooding stream's worker would fall behind
/// every other publisher.
pub(crate) fn receive_loop(handoff: &Handoff, iceoryx_config: Option<&iceoryx2::config::Config>, keys: &Keys, node_name: &str, stop: &AtomicBool) -> Result<()> {
    let Some(config) = iceoryx_config else {
        // Zenoh frames only: their callbacks hand them over; wait for the signal.
        while !stop.load(Ordering::Relaxed) {
            std::thread::sleep(STOP_CHECK);
        }
        return Ok(());
    };
    let ports = iceoryx::open(config, keys, node_name).map_err(|e| anyhow!(e))?;
    let mut receiver = Receiver::new(&ports)?;
    while !stop.load(Ordering::Relaxed) {
        let Some(drained) = receiver.pass(handoff) else { return Ok(()) };
        if drained {
            receiver.sleep();
        }
    }
    // The sources whose stop was still waiting did stop.
    receiver.stops.hand_on(Instant::now() + READ_LAG_LIMIT, handoff);
    Ok(())
}

/// The iceoryx2 ports the receive thread reads, and the stops it holds back.
struct Receiver {
    frames: iceoryx::FrameSubscriber,
    events: iceoryx::EventSubscriber,
    wake: iceoryx::WakeListener,
    stops: PendingStops,
    receive_errors: u64,
}

impl Receiver {
    fn new(ports: &iceoryx::Ports) -> Result<Self> {
        Ok(Receiver {
            frames: ports.frames.subscriber_builder().create().map_err(|e| anyhow!("creating the frame subscriber: {e:?}"))?,
            events: ports.events.subscriber_builder().create().map_err(|e| anyhow!("creating the event subscriber: {e:?}"))?,
            wake: ports.wake.listener_builder().create().map_err(|e| anyhow!("creating the wake-up listener: {e:?}"))?,
            stops: PendingStops::default(),
            receive_errors: 0,
        })
    }

    /// One pass: frames, then events, then the stops the frames read have caught up with.
    /// `Some(true)` when shared memory was found empty, `Some(false)` when more may be
    /// waiting, `None` when the workers have gone.
    fn pass(&mut self, handoff: &Handoff) -> Option<bool> {
        let started = Instant::now();
        let drained = self.hand_frames(handoff)?;
        if drained {
            handoff.clock.read_up_to(started);
        }
        self.read_events();
        self.stops.hand_on(handoff.clock.read_until(Instant::now()), handoff);
        Some(drained)
    }

    /// Hands the frames waiting in shared memory to their workers, at most
    /// [`FRAMES_PER_PASS`]: as [`Receiver::pass`] says.
    fn hand_frames(&mut self, handoff: &Handoff) -> Option<bool> {
        for _ in 0..FRAMES_PER_PASS {
            match self.frames.receive() {
                Ok(Some(sample)) => {
                    let frame: SkeletonFrame = *sample;
                    drop(sample);
                    if handoff.mine(frame.stream_id) && handoff.offer(frame) == Offered::Closed {
                        return None;
                    }
                }
                Ok(None) => return Some(true),
                Err(e) => {
                    self.count_error(format_args!("iceoryx2 receive failed: {e:?}"));
                    return Some(true);
                }
            }
        }
        Some(false)
    }

    /// Logs the capture sources' start and stop; a stop waits in [`PendingStops`].
    fn read_events(&mut self) {
        while let Ok(Some(sample)) = self.events.receive() {
            let event = *sample;
            match event.kind() {
                Some(IngestEventKind::Started) => {
                    info!(source = format!("{:#x}", event.source_id), pid = event.pid, "capture source started")
                }
                Some(IngestEventKind::Stopped) => {
                    info!(source = format!("{:#x}", event.source_id), pid = event.pid, "capture source stopped");
                    self.stops.0.push((event.source_id, Instant::now()));
                }
                None => warn!(kind = event.kind, "unknown ingest event ignored"),
            }
        }
    }

    /// Until a publisher says it sent something, or [`UNNOTIFIED_POLL`].
    fn sleep(&mut self) {
        // Notifications for what was just read wake the wait at once; harmless.
        if let Err(e) = self.wake.timed_wait(|_| {}, UNNOTIFIED_POLL) {
            self.count_error(format_args!("waiting on the iceoryx2 wake-up service failed: {e:?}"));
            std::thread::sleep(UNNOTIFIED_POLL);
        }
    }

    /// Counts a failure of iceoryx2, logging the 1st, 2nd, 4th, 8th ... (a broken port would
    /// otherwise log on every pass).
    fn count_error(&mut self, what: std::fmt::Arguments<'_>) {
        self.receive_errors += 1;
        if self.receive_errors.is_power_of_two() {
            warn!("{what} ({} times)", self.receive_errors);
        }
    }
}

/// Stops of capture sources (the source, when its event came in) not yet handed on: a source
/// sends its stop after its last frames, but those may still wait in shared memory behind
/// another publisher's.
#[derive(Default)]
struct PendingStops(Vec<(u64, Instant)>);

impl PendingStops {
    /// Hands on, to every worker after the frames queued so far, each stop that came in
    /// before `read_until` (every frame published before it has been read).
    fn hand_on(&mut self, read_until: Instant, handoff: &Handoff) {
        self.0.retain(|&(source, came)| {
            if came > read_until {
                return true;
            }
            for w in 0..handoff.workers.len() {
                handoff.control(w, Control::SourceStopped(source));
            }
            false
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::queue::Input;
    use asom_proto::IngestEvent;

    /// The clock is never after now, never further behind than the limit, and only moves on.
    #[test]
    fn the_read_clock_stays_between_the_limit_and_now() {
        let clock = ReadClock::new(true);
        let now = clock.base + Duration::from_secs(100);
        assert_eq!(clock.read_until(now), now - READ_LAG_LIMIT, "never read: the limit");
        clock.read_up_to(clock.base + Duration::from_secs(95));
        assert_eq!(clock.read_until(now), clock.base + Duration::from_secs(95));
        clock.read_up_to(clock.base + Duration::from_secs(93));
        assert_eq!(clock.read_until(now), clock.base + Duration::from_secs(95), "it does not go back");
        assert_eq!(clock.read_until(clock.base + Duration::from_secs(94)), clock.base + Duration::from_secs(94), "never after now");
        let zenoh_only = ReadClock::new(false);
        assert_eq!(zenoh_only.read_until(now), now);
    }

    fn frame(source: u64, stream: u64, sequence: u64) -> SkeletonFrame {
        let mut f = SkeletonFrame::of_layout(stream, sequence, 1, 20);
        f.source_id = source;
        f
    }

    /// Behind a publisher with more frames waiting than one pass reads, another source's last
    /// frames and its stop: those frames are read in turn with the busy publisher's (not after
    /// its 2,560), the stop is handed on only once shared memory was found empty, and the
    /// worker reads it after every frame.
    #[test]
    fn a_stop_waits_for_its_sources_frames_behind_a_busy_publisher() {
        let prefix = format!("asomt_{}_receive_stop", std::process::id());
        let config = asom_link::IceoryxArgs { iceoryx_prefix: Some(prefix.clone()), ..Default::default() }.config().unwrap();
        let _domain = asom_link::iceoryx::PerRunDomain::new(&prefix).unwrap();
        let keys = Keys::default();
        let ports = iceoryx::open(&config, &keys, "receive-test").unwrap();
        let mut receiver = Receiver::new(&ports).unwrap();
        let busy = ports.frames.publisher_builder().create().unwrap();
        let other = ports.frames.publisher_builder().create().unwrap();
        let events = ports.events.publisher_builder().create().unwrap();
        // The busy publisher first. Two passes and a half of its frames.
        let busy_frames = 5 * FRAMES_PER_PASS as u64 / 2;
        for s in 0..busy_frames {
            busy.send_copy(frame(1, 10, s)).unwrap();
        }
        for s in 0..6 {
            other.send_copy(frame(2, 20, s)).unwrap();
        }
        events.send_copy(IngestEvent::new(2, IngestEventKind::Stopped)).unwrap();

        let (handoff, queues) = Handoff::new(1, None, true);
        assert_eq!(receiver.pass(&handoff), Some(false), "a pass reads {FRAMES_PER_PASS} frames of the busy publisher");
        assert_eq!(receiver.stops.0.len(), 1, "the stop came in and waits");
        assert_eq!(receiver.pass(&handoff), Some(false), "the busy publisher's next {FRAMES_PER_PASS}");
        assert_eq!(receiver.stops.0.len(), 1, "not yet known to be read up to the stop");
        assert_eq!(receiver.pass(&handoff), Some(true), "the busy publisher's last frames, the other's, then none");
        assert!(receiver.stops.0.is_empty(), "handed on once shared memory was empty");

        let mut order = Vec::new();
        while let Some(input) = queues[0].take(Duration::ZERO) {
            order.push(match input {
                Input::Frame(f, ..) => (f.stream_id, f.sequence),
                Input::Control(Control::SourceStopped(source)) => (u64::MAX, source),
                Input::Control(_) => panic!("no other control"),
            });
        }
        assert_eq!(order.len() as u64, busy_frames + 7);
        assert_eq!(order.last(), Some(&(u64::MAX, 2)), "the stop after every frame: {:?}", &order[order.len() - 3..]);
        let last_other = order.iter().position(|&f| f == (20, 5)).expect("the other publisher's last frame");
        assert!(last_other < 16, "the other publisher's frames waited behind the busy one's: {:?}", &order[..16]);
        for stream in [10, 20] {
            let frames: Vec<u64> = order.iter().filter(|f| f.0 == stream).map(|f| f.1).collect();
            assert!(frames.windows(2).all(|w| w[0] + 1 == w[1]), "stream {stream}'s frames in its publisher's order");
        }
    }
}
