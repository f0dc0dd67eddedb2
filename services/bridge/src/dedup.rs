//! Duplicate suppression on the receiving side.
//!
//! A sample is identified by the station it was published at, the iceoryx2 publisher that sent
//! it there and its header seq (+1 per message of that publisher). Zenoh delivers each sample
//! once over a healthy link, but a history query after a reconnection answers with the last
//! sample of a topic, which may have arrived already; and two stations could both claim a snake.
//! Only a seq above the last one passed on from the same source goes through, so a local
//! subscriber sees every source's numbers strictly rising, exactly as if it sat at the origin.

use srs_msgs::Topic;
use std::collections::HashMap;

/// Where a sample comes from: one publisher at one station.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct SourceKey {
    pub station: String,
    pub topic: Topic,
    pub snake: u16,
    /// iceoryx2 id of the publisher at the origin station.
    pub publisher: u128,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The first sample of this source.
    First,
    /// Newer than the last one passed on; `lost` numbers were skipped in between.
    New { lost: u64 },
    /// The same seq again.
    Duplicate,
    /// Older than one already passed on.
    Stale,
}

impl Verdict {
    pub fn passes(self) -> bool {
        matches!(self, Verdict::First | Verdict::New { .. })
    }
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    seq: u64,
    seen_ns: u64,
}

#[derive(Debug, Default)]
pub struct Dedup {
    last: HashMap<SourceKey, Entry>,
}

impl Dedup {
    pub fn check(&mut self, key: &SourceKey, seq: u64, now_ns: u64) -> Verdict {
        match self.last.get_mut(key) {
            None => {
                self.last.insert(
                    key.clone(),
                    Entry {
                        seq,
                        seen_ns: now_ns,
                    },
                );
                Verdict::First
            }
            Some(e) if seq > e.seq => {
                let lost = seq - e.seq - 1;
                *e = Entry {
                    seq,
                    seen_ns: now_ns,
                };
                Verdict::New { lost }
            }
            Some(e) if seq == e.seq => Verdict::Duplicate,
            Some(_) => Verdict::Stale,
        }
    }

    /// Forgets sources silent for longer than `idle_ns` (publishers long gone); returns how many.
    /// Keep `idle_ns` far above any replay delay, or a late replay would pass again.
    pub fn forget_idle(&mut self, now_ns: u64, idle_ns: u64) -> usize {
        let before = self.last.len();
        self.last
            .retain(|_, e| now_ns.saturating_sub(e.seen_ns) <= idle_ns);
        before - self.last.len()
    }

    pub fn len(&self) -> usize {
        self.last.len()
    }

    pub fn is_empty(&self) -> bool {
        self.last.is_empty()
    }
}

/// Which station supplies each (topic, snake): with `from = "*"` two stations could both send
/// one snake's topic (snake ids collide across the fleet); the first one keeps it until it has
/// been silent for the hold time, and the other is refused rather than interleaved.
#[derive(Debug, Default)]
pub struct Owners {
    owner: HashMap<(Topic, u16), (String, u64)>,
}

/// Another station supplies the (topic, snake) a sample claimed: the station's name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("station {0} already supplies it (snake ids must be unique across stations)")]
pub struct AlreadySupplied(pub String);

impl Owners {
    /// Ok when `station` may supply (topic, snake) now; else the station that does.
    pub fn claim(
        &mut self,
        topic: Topic,
        snake: u16,
        station: &str,
        now_ns: u64,
        hold_ns: u64,
    ) -> Result<(), AlreadySupplied> {
        match self.owner.get_mut(&(topic, snake)) {
            Some((s, last)) if s == station => {
                *last = now_ns;
                Ok(())
            }
            Some((s, last)) if now_ns.saturating_sub(*last) <= hold_ns => {
                Err(AlreadySupplied(s.clone()))
            }
            _ => {
                self.owner
                    .insert((topic, snake), (station.to_owned(), now_ns));
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(station: &str, publisher: u128) -> SourceKey {
        SourceKey {
            station: station.into(),
            topic: Topic::State,
            snake: 0,
            publisher,
        }
    }

    #[test]
    fn only_rising_numbers_pass() {
        let mut d = Dedup::default();
        let a = key("a", 1);
        assert_eq!(d.check(&a, 10, 0), Verdict::First);
        assert_eq!(d.check(&a, 11, 1), Verdict::New { lost: 0 });
        assert_eq!(d.check(&a, 11, 2), Verdict::Duplicate);
        assert_eq!(d.check(&a, 9, 3), Verdict::Stale);
        assert_eq!(d.check(&a, 15, 4), Verdict::New { lost: 3 });
        assert!(!Verdict::Duplicate.passes() && !Verdict::Stale.passes());
        assert!(Verdict::First.passes() && Verdict::New { lost: 2 }.passes());
    }

    #[test]
    fn sources_are_separate() {
        let mut d = Dedup::default();
        // A restarted publisher starts at 1 again: a new source, not stale.
        assert_eq!(d.check(&key("a", 1), 500, 0), Verdict::First);
        assert_eq!(d.check(&key("a", 2), 1, 0), Verdict::First);
        assert_eq!(d.check(&key("a", 2), 2, 0), Verdict::New { lost: 0 });
        // The same publisher id under another station is another source.
        assert_eq!(d.check(&key("b", 1), 500, 0), Verdict::First);
        let mut other_topic = key("a", 1);
        other_topic.topic = Topic::Path;
        assert_eq!(d.check(&other_topic, 500, 0), Verdict::First);
        assert_eq!(d.len(), 4);
    }

    #[test]
    fn idle_sources_are_forgotten() {
        let mut d = Dedup::default();
        d.check(&key("a", 1), 1, 0);
        d.check(&key("a", 2), 1, 900);
        assert_eq!(d.forget_idle(1000, 500), 1);
        assert_eq!(d.len(), 1);
        assert_eq!(d.check(&key("a", 1), 1, 1000), Verdict::First);
        assert_eq!(d.check(&key("a", 2), 1, 1000), Verdict::Duplicate);
    }

    #[test]
    fn one_station_supplies_a_snake() {
        let mut o = Owners::default();
        let hold = 100;
        assert_eq!(o.claim(Topic::State, 0, "a", 0, hold), Ok(()));
        assert_eq!(
            o.claim(Topic::State, 0, "b", 50, hold),
            Err(AlreadySupplied("a".into()))
        );
        assert_eq!(o.claim(Topic::State, 1, "b", 50, hold), Ok(()));
        assert_eq!(o.claim(Topic::State, 0, "a", 120, hold), Ok(()));
        // a falls silent past the hold time: b takes over.
        assert_eq!(o.claim(Topic::State, 0, "b", 221, hold), Ok(()));
        assert_eq!(
            o.claim(Topic::State, 0, "a", 230, hold),
            Err(AlreadySupplied("b".into()))
        );
    }
}
