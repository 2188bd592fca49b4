//! Several recognizers sharing the streams of one namespace.
//!
//! Every recognizer started with `--share-with-peers` follows the others' liveliness tokens
//! and takes a stream if it ranks highest for it among the live recognizers (rendezvous
//! hashing: the rank is a hash of recognizer id and stream id). All of them agree on the owner
//! as soon as they see the same members; when one goes, only its streams move, each to the
//! survivor that ranks next, and they go on there mid-sequence.

use std::collections::BTreeSet;

/// The live recognizers as this one sees them.
#[derive(Clone, Debug)]
pub struct Membership {
    me: String,
    others: BTreeSet<String>,
}

/// FNV-1a over the id's bytes and the stream id, finished with a 64-bit mix so that
/// neighbouring stream ids rank independently.
fn rank(id: &str, stream: u64) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in id.bytes().chain(stream.to_le_bytes()) {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h ^= h >> 33;
    h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
    h ^ (h >> 33)
}

impl Membership {
    pub fn new(me: &str) -> Self {
        Membership { me: me.into(), others: BTreeSet::new() }
    }

    /// A recognizer appeared (`alive`) or went away.
    pub fn update(&mut self, id: &str, alive: bool) {
        if id == self.me {
            return;
        }
        if alive {
            self.others.insert(id.into());
        } else {
            self.others.remove(id);
        }
    }

    pub fn members(&self) -> usize {
        self.others.len() + 1
    }

    /// Whether this recognizer serves `stream`.
    pub fn owns(&self, stream: u64) -> bool {
        let mine = rank(&self.me, stream);
        // Ties (vanishingly rare) go to the smaller id, the same way on every member.
        self.others.iter().all(|o| {
            let theirs = rank(o, stream);
            mine > theirs || (mine == theirs && self.me.as_str() < o.as_str())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_stream_has_exactly_one_owner_and_only_the_lost_ones_move() {
        let ids = ["r1", "r2", "r3"];
        let views: Vec<Membership> = ids
            .iter()
            .map(|me| {
                let mut m = Membership::new(me);
                for o in ids {
                    m.update(o, true);
                }
                m
            })
            .collect();
        let owner = |views: &[Membership], s: u64| -> Vec<usize> { (0..views.len()).filter(|&i| views[i].owns(s)).collect() };
        let mut counts = [0; 3];
        for s in 0..3000 {
            let o = owner(&views, s);
            assert_eq!(o.len(), 1, "stream {s}");
            counts[o[0]] += 1;
        }
        assert!(counts.iter().all(|&c| c > 850), "shares are even: {counts:?}");
        // r3 goes: its streams move, the others stay where they were.
        let survivors: Vec<Membership> = views[..2]
            .iter()
            .cloned()
            .map(|mut m| {
                m.update("r3", false);
                m
            })
            .collect();
        for s in 0..3000 {
            let before = owner(&views, s)[0];
            let after = owner(&survivors, s);
            assert_eq!(after.len(), 1);
            if before < 2 {
                assert_eq!(after[0], before, "stream {s} moved although its recognizer stayed");
            }
        }
        let mut alone = Membership::new("r1");
        alone.update("r1", false); // its own token is never removed
        assert!((0..100).all(|s| alone.owns(s)));
        assert_eq!(alone.members(), 1);
    }
}
