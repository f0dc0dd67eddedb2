//! The sweep's search: doubling the snakes until the budget breaks, then bisecting (pure).

/// Doubling from the first count until the budget breaks, then bisecting `refine` times.
#[derive(Debug, Clone)]
pub struct Search {
    next: Option<u16>,
    max: u16,
    refine_left: u32,
    pub held: Option<u16>,
    pub broken: Option<u16>,
}

impl Search {
    pub fn new(first: u16, max: u16, refine: u32) -> Self {
        Self {
            next: Some(first.clamp(1, max.max(1))),
            max: max.max(1),
            refine_left: refine,
            held: None,
            broken: None,
        }
    }

    /// The next count to try.
    pub fn next(&self) -> Option<u16> {
        self.next
    }

    /// Records the outcome of the count just tried and picks the next.
    pub fn record(&mut self, n: u16, held: bool) {
        if held {
            self.held = Some(self.held.map_or(n, |h| h.max(n)));
        } else {
            self.broken = Some(self.broken.map_or(n, |b| b.min(n)));
        }
        self.next = match (self.held, self.broken) {
            (Some(h), None) if h < self.max => Some(h.saturating_mul(2).min(self.max)),
            (Some(_), None) => None,
            (None, Some(_)) => None,
            (Some(h), Some(b)) => {
                let mid = h + (b - h) / 2;
                if self.refine_left == 0 || mid <= h {
                    None
                } else {
                    self.refine_left -= 1;
                    Some(mid)
                }
            }
            (None, None) => unreachable!("just recorded"),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn search_doubles_then_bisects() {
        let mut s = Search::new(1, 1024, 2);
        let limit = 300; // holds up to 300 snakes
        let mut tried = Vec::new();
        while let Some(n) = s.next() {
            tried.push(n);
            s.record(n, n <= limit);
        }
        assert_eq!(tried, [1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 384, 320]);
        assert_eq!((s.held, s.broken), (Some(256), Some(320)));
        let mut s = Search::new(4, 16, 3);
        while let Some(n) = s.next() {
            s.record(n, true);
        }
        assert_eq!((s.held, s.broken), (Some(16), None));
        let mut s = Search::new(1, 8, 3);
        s.record(1, false);
        assert_eq!((s.next(), s.held), (None, None));
    }
}
