//! Two threads on one training loop (issue 21): where they meet, how a waiting side waits,
//! how either side's leaving (a panic included) releases the other, and the chooser that
//! decides, chunk by chunk, whether a loop runs on one thread or split between two. The
//! splits themselves live beside their maps ([`crate::som`]'s phase I and phase II loops,
//! [`crate::asom`]'s training loop); each computes every value as its one-thread loop does.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Every this many chunks both ways are timed again: the machine's load changes.
const TRY_AGAIN_EVERY: usize = 32;

/// The longest wait between two timings, in chunks: each timing the split loses doubles the
/// wait, up to this.
const TRY_AGAIN_AT_MOST_EVERY: usize = 256;

/// Chooses, chunk by chunk, between one thread and the split. It times one chunk on one
/// thread and the next one split, and keeps the faster until the next such pair:
/// [`TRY_AGAIN_EVERY`] chunks later if the split won, and otherwise twice as long as the last
/// wait (up to [`TRY_AGAIN_AT_MOST_EVERY`]), since a timed split beside a busy core is the
/// expensive part (each of its meetings waits for the scheduler to run the helper). A kept
/// split chunk slower per step than the pair's one-thread chunk starts a new pair at once. One
/// thread goes first: a step costs less as training's radius shrinks, so the later chunk of a
/// pair looks cheaper, and it is the split's that must prove itself (at the start of the benchmark fold, a first chunk of 2,048 steps split took 125 us a
/// step, the next on one thread 101).
/// With the second core busy elsewhere the split waits on a thread the scheduler has not run
/// (the benchmark fold beside a CPU hog: 37 s split, 19 s on one thread); idle, it is
/// 1.3-1.5x faster. Only speed depends on the choice, never a bit of the result.
#[derive(Default)]
pub(crate) struct Chooser {
    /// Seconds per step of the last pair, [one thread, split].
    per_step: [f64; 2],
    chunks: usize,
    /// The chunk that begins the next pair.
    pair: usize,
    /// Chunks from the last pair to the next (0 before the first pair).
    wait: usize,
}

impl Chooser {
    pub(crate) fn next_is_split(&self) -> bool {
        match self.chunks.checked_sub(self.pair) {
            Some(0) => false,
            Some(1) => true,
            _ => self.per_step[1] < self.per_step[0],
        }
    }

    pub(crate) fn record(&mut self, split: bool, seconds_per_step: f64) {
        match self.chunks.checked_sub(self.pair) {
            Some(k @ (0 | 1)) => {
                self.per_step[usize::from(split)] = seconds_per_step;
                if k == 1 {
                    let split_won = self.per_step[1] < self.per_step[0];
                    self.wait = if split_won { TRY_AGAIN_EVERY } else { (2 * self.wait).clamp(TRY_AGAIN_EVERY, TRY_AGAIN_AT_MOST_EVERY) };
                    self.pair += self.wait;
                }
            }
            // A kept split slower than the pair's one thread has lost (steps only get cheaper
            // as the radius shrinks): beside a busy core one win by chance kept the split for
            // 32 chunks at up to 10x the cost of one thread. Time both ways again at once.
            _ if split && seconds_per_step > self.per_step[0] => self.pair = self.chunks + 1,
            _ => {}
        }
        self.chunks += 1;
    }

    /// `steps` in chunks of `chunk` steps (without a chunk size, all of them as one chunk on
    /// one thread): `run(the chunk's first step number, its steps, split or not)` for each, as
    /// this chooser says, and timed for it unless it is a call's last chunk with fewer than
    /// half a chunk's steps (an epoch's remainder): switching ways and starting the helper
    /// weigh more on each of its steps, which made the split lose timings it wins on whole
    /// chunks (the A-SOM's: a last chunk of 441 steps split at 11.3 us a step against 6.2-6.8
    /// on whole ones, and 10.5 on one thread). An epoch shorter than a chunk is still timed
    /// whole if it has half a chunk's steps.
    pub(crate) fn run_in_chunks<S>(&mut self, steps: &[S], chunk: Option<usize>, mut run: impl FnMut(usize, &[S], bool)) {
        let size = chunk.unwrap_or(steps.len()).max(1);
        for (k, part) in steps.chunks(size).enumerate() {
            let split = chunk.is_some() && self.next_is_split();
            let started = std::time::Instant::now();
            run(k * size, part, split);
            if 2 * part.len() >= size {
                self.record(split, started.elapsed().as_secs_f64() / part.len() as f64);
            }
        }
    }
}

/// Spins before a waiting thread starts yielding its core (a busy machine may have put the
/// other thread to sleep; spinning on would only keep it from running).
const SPINS_BEFORE_YIELDING: u32 = 1 << 14;

/// The other thread left before the meeting (it panicked; the scope passes the panic on).
pub(crate) struct Abandoned;

/// The nearer of two parts' nearest neurons; on a tie the one numbered first, as
/// [`crate::map::argmin`] over the whole map would choose.
pub(crate) fn nearer(a: (usize, f32), b: (usize, f32)) -> usize {
    if b.1 < a.1 || (b.1 == a.1 && b.0 < a.0) { b.0 } else { a.0 }
}

/// The larger of two parts' best activities (eq. 6's winner); on a tie the
/// one numbered first, as [`crate::map::argmax`] over the whole map would choose.
pub(crate) fn larger(a: (usize, f32), b: (usize, f32)) -> usize {
    if b.1 > a.1 || (b.1 == a.1 && b.0 < a.0) { b.0 } else { a.0 }
}

/// A nearest neuron in one atomic word: the net input's bits above, the neuron below.
pub(crate) fn packed((neuron, z): (usize, f32)) -> u64 {
    (u64::from(z.to_bits()) << 32) | neuron as u64
}

/// [`packed`]'s neuron and net input.
pub(crate) fn unpacked(word: u64) -> (usize, f32) {
    ((word & u64::from(u32::MAX)) as usize, f32::from_bits((word >> 32) as u32))
}

/// Waits until `progress` has reached `stage`: spinning first, then yielding the core.
pub(crate) fn wait_until(progress: &AtomicUsize, abandoned: &AtomicBool, stage: usize) -> Result<(), Abandoned> {
    let mut spins = 0;
    loop {
        if progress.load(Ordering::Acquire) >= stage {
            return Ok(());
        }
        // A side that finished every step leaves too: only what it had not reached before
        // leaving is abandoned (its progress is visible once its leaving is).
        if abandoned.load(Ordering::Acquire) {
            return if progress.load(Ordering::Acquire) >= stage { Ok(()) } else { Err(Abandoned) };
        }
        if spins < SPINS_BEFORE_YIELDING {
            std::hint::spin_loop();
            spins += 1;
        } else {
            std::thread::yield_now();
        }
    }
}

/// Tells the other side, however this side leaves (a panic included), to stop waiting.
pub(crate) struct Leaving<'a>(pub(crate) &'a AtomicBool);

impl Drop for Leaving<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_chooser_times_both_ways_side_by_side_and_keeps_the_faster() {
        // Where each pair of timings begins: every TRY_AGAIN_EVERY chunks while the split
        // wins; while it loses, after 1, 2, 4, ... times that, up to TRY_AGAIN_AT_MOST_EVERY.
        let losing_pairs = vec![0, 32, 96, 224, 480, 736, 992];
        let winning_pairs: Vec<usize> = (0..1000).step_by(TRY_AGAIN_EVERY).collect();
        for (split_cost, kept, pairs) in [(2.0, false, losing_pairs), (0.5, true, winning_pairs)] {
            let mut chooser = Chooser::default();
            for k in 0..1000 {
                let split = chooser.next_is_split();
                let expected = if pairs.contains(&k) {
                    false
                } else if k > 0 && pairs.contains(&(k - 1)) {
                    true
                } else {
                    kept
                };
                assert_eq!(split, expected, "chunk {k}, the split costing {split_cost}");
                chooser.record(split, if split { split_cost } else { 1.0 });
            }
        }
        // A split that wins again after losing is timed every TRY_AGAIN_EVERY chunks again.
        let mut chooser = Chooser::default();
        let mut pairs = vec![0];
        for k in 0..600 {
            let split = chooser.next_is_split();
            let cost = if k < 300 { 2.0 } else { 0.5 };
            chooser.record(split, if split { cost } else { 1.0 });
            if pairs.last() != Some(&chooser.pair) {
                pairs.push(chooser.pair);
            }
        }
        assert_eq!(pairs[..7], [0, 32, 96, 224, 480, 512, 544], "pairs begin at {pairs:?}");
    }

    #[test]
    fn a_kept_split_slower_than_the_pairs_one_thread_is_timed_again_at_once() {
        // The split wins the first pair (0.9 against 1.0), then its chunks cost `kept_cost`.
        for (kept_cost, next_pair) in [(0.95, 32), (1.5, 3)] {
            let mut chooser = Chooser::default();
            for k in 0..3 {
                let split = chooser.next_is_split();
                assert_eq!(split, k > 0, "chunk {k}");
                chooser.record(split, if k == 0 { 1.0 } else if k == 1 { 0.9 } else { kept_cost });
            }
            assert_eq!(chooser.pair, next_pair, "a kept split at {kept_cost} a step");
        }
        // The new pair: one thread first, then the split; losing it doubles the wait.
        let mut chooser = Chooser::default();
        let mut ways = Vec::new();
        for k in 0..8 {
            let split = chooser.next_is_split();
            ways.push(split);
            let cost = match k {
                0 | 3 => 1.0,
                1 => 0.9,
                _ => 1.5,
            };
            chooser.record(split, if split { cost } else { 1.0 });
        }
        assert_eq!(ways, [false, true, true, false, true, false, false, false]);
        assert_eq!(chooser.pair, 3 + 64, "the lost pair waits twice the shortest wait");
    }

    #[test]
    fn a_short_last_chunk_runs_as_chosen_but_is_not_timed() {
        let mut chooser = Chooser::default();
        let steps: Vec<usize> = (0..10).collect();
        let mut runs = Vec::new();
        chooser.run_in_chunks(&steps, Some(6), |first, part, split| runs.push((first, part.len(), split)));
        // The first pair: one thread on six steps, then split on four (timed); then a pair again.
        assert_eq!(runs, [(0, 6, false), (6, 4, true)]);
        assert_eq!(chooser.chunks, 2, "both timed");
        let mut runs = Vec::new();
        chooser.run_in_chunks(&steps[..8], Some(6), |first, part, _| runs.push((first, part.len())));
        assert_eq!(runs, [(0, 6), (6, 2)]);
        assert_eq!(chooser.chunks, 3, "a last chunk under half a chunk is not timed");
        let mut runs = Vec::new();
        chooser.run_in_chunks(&steps[..3], None, |first, part, split| runs.push((first, part.len(), split)));
        assert_eq!(runs, [(0, 3, false)], "without a chunk size, one thread");
    }
}
