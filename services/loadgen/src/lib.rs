//! Pure parts of the load generator: the open-loop send schedule and latency accounting.
//!
//! Latency is measured from the *intended* send time of each telemetry sample (its `origin_ns`),
//! not from when it actually went out, so a stalled sender shows up as latency instead of hiding
//! itself (coordinated omission).

use hdrhistogram::Histogram;
use serde::Serialize;

/// An open-loop schedule: sample k is due at `start + k / rate`, whatever happened before.
#[derive(Debug, Clone, Copy)]
pub struct Schedule {
    start_ns: u64,
    period_ns: u64,
    next: u64,
}

impl Schedule {
    pub fn new(start_ns: u64, rate_hz: f64) -> Result<Self, String> {
        if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 1.0e6) {
            return Err(format!("rate must be in (0, 1e6] Hz, got {rate_hz}"));
        }
        Ok(Self {
            start_ns,
            period_ns: (1.0e9 / rate_hz).round().max(1.0) as u64,
            next: 0,
        })
    }

    /// Intended send times of every sample due by `now_ns` and not yet taken.
    pub fn due(&mut self, now_ns: u64) -> impl Iterator<Item = u64> + '_ {
        core::iter::from_fn(move || {
            let t = self.start_ns + self.next * self.period_ns;
            (t <= now_ns).then(|| {
                self.next += 1;
                t
            })
        })
    }

    /// Time of the next due sample.
    pub fn next_due(&self) -> u64 {
        self.start_ns + self.next * self.period_ns
    }

    pub fn taken(&self) -> u64 {
        self.next
    }
}

/// A latency histogram in ns, 1 ns to 60 s at 3 significant digits.
pub fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("static bounds are valid")
}

/// Percentiles of one histogram, in µs, for reports.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Percentiles {
    pub count: u64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

impl Percentiles {
    pub fn of(h: &Histogram<u64>) -> Self {
        let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
        Self {
            count: h.len(),
            p50_us: us(0.5),
            p90_us: us(0.9),
            p99_us: us(0.99),
            p999_us: us(0.999),
            max_us: h.max() as f64 / 1000.0,
        }
    }
}

/// Records `now − then` in a histogram; a clock that went backwards (another host's stamp)
/// counts as 1 ns rather than wrapping around.
pub fn record(h: &mut Histogram<u64>, then_ns: u64, now_ns: u64) {
    let _ = h.record(now_ns.saturating_sub(then_ns).max(1));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_is_open_loop() {
        let mut s = Schedule::new(1_000, 1000.0).unwrap();
        assert_eq!(s.due(1_000).collect::<Vec<_>>(), vec![1_000]);
        assert_eq!(s.due(1_500_000).count(), 1);
        // A stall makes every sample due by then come at once, each with its own intended time.
        let late: Vec<u64> = s.due(12_001_000).collect();
        assert_eq!(late.len(), 11);
        assert_eq!(late[0], 2_001_000);
        assert_eq!(late[10], 12_001_000);
        assert_eq!(s.taken(), 13);
        assert!(Schedule::new(0, 0.0).is_err());
        assert!(Schedule::new(0, f64::NAN).is_err());
    }

    #[test]
    fn percentiles_come_from_the_histogram() {
        let mut h = histogram();
        for v in 1..=1000u64 {
            record(&mut h, 0, v * 1000);
        }
        record(&mut h, 10, 5);
        let p = Percentiles::of(&h);
        assert_eq!(p.count, 1001);
        assert!((p.p50_us - 500.0).abs() < 1.0, "{p:?}");
        assert!((p.max_us - 1000.0).abs() < 1.0);
    }
}
