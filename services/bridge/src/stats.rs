//! Latency and loss of `srs-bridge bench`, local hop vs bridged, from what the receivers saw.
//!
//! Latency is receive time minus the *intended* send time of the open-loop schedule (so a stall
//! of the sender shows instead of hiding itself); loss is counted in a window of sequence
//! numbers every snake was sent, after the bridge carried the first sample of every snake.

use hdrhistogram::Histogram;
use std::collections::HashSet;
use std::fmt::Write as _;

/// One received sample: snake, header seq, latency (ns).
pub type Rx = (u16, u64, u64);

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Summary {
    pub count: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Loss {
    /// Samples sent in the window (snakes × seq numbers).
    pub expected: u64,
    /// Distinct ones received.
    pub received: u64,
    pub duplicates: u64,
}

impl Loss {
    pub fn lost(&self) -> u64 {
        self.expected.saturating_sub(self.received)
    }
    pub fn fraction(&self) -> f64 {
        if self.expected == 0 {
            0.0
        } else {
            self.lost() as f64 / self.expected as f64
        }
    }
}

/// Latency summary and loss of the samples whose seq lies in `window` (inclusive), for snakes
/// `0..snakes`.
pub fn evaluate(rx: &[Rx], window: (u64, u64), snakes: u16) -> (Summary, Loss) {
    let mut h = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3).expect("valid bounds");
    let mut seen = HashSet::new();
    let mut dups = 0;
    for &(snake, seq, lat) in rx {
        if snake >= snakes || seq < window.0 || seq > window.1 {
            continue;
        }
        if !seen.insert((snake, seq)) {
            dups += 1;
            continue;
        }
        let _ = h.record(lat.clamp(1, 60_000_000_000));
    }
    let us = |ns: u64| ns as f64 * 1e-3;
    let summary = if h.is_empty() {
        Summary::default()
    } else {
        Summary {
            count: h.len(),
            p50_us: us(h.value_at_quantile(0.5)),
            p99_us: us(h.value_at_quantile(0.99)),
            max_us: us(h.max()),
        }
    };
    let per_snake = if window.1 >= window.0 {
        window.1 - window.0 + 1
    } else {
        0
    };
    (
        summary,
        Loss {
            expected: per_snake * u64::from(snakes),
            received: seen.len() as u64,
            duplicates: dups,
        },
    )
}

/// One line of the bench table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub snakes: u16,
    pub rate_hz: f64,
    pub local: Summary,
    pub local_loss: Loss,
    pub bridged: Summary,
    pub bridged_loss: Loss,
}

fn ratio(a: f64, b: f64) -> String {
    if b > 0.0 {
        format!("{:.1}×", a / b)
    } else {
        "-".into()
    }
}

/// The table `srs-bridge bench` prints.
pub fn table(rows: &[Row]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>6} {:>6} | {:>9} {:>9} {:>9} {:>7} | {:>10} {:>9} {:>9} {:>7} | {:>7} {:>7}",
        "snakes",
        "Hz",
        "local p50",
        "p99",
        "max",
        "loss",
        "bridge p50",
        "p99",
        "max",
        "loss",
        "p50 ×",
        "p99 ×"
    );
    let _ = writeln!(
        s,
        "{:>6} {:>6} | {:>9} {:>9} {:>9} {:>7} | {:>10} {:>9} {:>9} {:>7} |",
        "", "", "µs", "µs", "µs", "", "µs", "µs", "µs", ""
    );
    for r in rows {
        let loss = |l: &Loss| format!("{}/{}", l.lost(), l.expected);
        let _ = writeln!(
            s,
            "{:>6} {:>6.0} | {:>9.1} {:>9.1} {:>9.1} {:>7} | {:>10.1} {:>9.1} {:>9.1} {:>7} | {:>7} {:>7}",
            r.snakes,
            r.rate_hz,
            r.local.p50_us,
            r.local.p99_us,
            r.local.max_us,
            loss(&r.local_loss),
            r.bridged.p50_us,
            r.bridged.p99_us,
            r.bridged.max_us,
            loss(&r.bridged_loss),
            ratio(r.bridged.p50_us, r.local.p50_us),
            ratio(r.bridged.p99_us, r.local.p99_us),
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_loss_and_duplicates_in_the_window() {
        // Two snakes, window 10..=14: snake 0 complete, snake 1 misses 12; a duplicate and
        // samples outside the window or of another snake do not count.
        let mut rx: Vec<Rx> = (10..=14).map(|s| (0, s, 1000 * s)).collect();
        rx.extend([10, 11, 13, 14].map(|s| (1, s, 2000)));
        rx.push((1, 13, 2000));
        rx.extend([(0, 9, 5), (0, 15, 5), (2, 12, 5)]);
        let (sum, loss) = evaluate(&rx, (10, 14), 2);
        assert_eq!(
            loss,
            Loss {
                expected: 10,
                received: 9,
                duplicates: 1
            }
        );
        assert_eq!(loss.lost(), 1);
        assert!((loss.fraction() - 0.1).abs() < 1e-12);
        assert_eq!(sum.count, 9);
        assert!((sum.max_us - 14.0).abs() < 0.1, "{sum:?}");
        assert!(sum.p50_us >= 2.0 && sum.p50_us <= 12.1, "{sum:?}");
    }

    #[test]
    fn nothing_received_is_total_loss() {
        let (sum, loss) = evaluate(&[], (1, 60), 16);
        assert_eq!(sum.count, 0);
        assert_eq!(loss.expected, 960);
        assert_eq!(loss.fraction(), 1.0);
    }

    #[test]
    fn table_shows_the_ratio() {
        let s = |p50, p99| Summary {
            count: 10,
            p50_us: p50,
            p99_us: p99,
            max_us: p99,
        };
        let l = Loss {
            expected: 600,
            received: 600,
            duplicates: 0,
        };
        let t = table(&[Row {
            snakes: 16,
            rate_hz: 60.0,
            local: s(40.0, 80.0),
            local_loss: l,
            bridged: s(400.0, 1200.0),
            bridged_loss: l,
        }]);
        assert!(t.contains("10.0×") && t.contains("15.0×"), "{t}");
        assert!(t.contains("0/600"), "{t}");
    }
}
