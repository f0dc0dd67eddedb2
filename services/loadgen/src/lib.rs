//! Pure parts of the load generator: the open-loop send schedule, latency and sequence
//! accounting, the payload size classes and the reports its processes write.
//!
//! Latency is measured from the *intended* send time of each telemetry sample (its `origin_ns`),
//! not from when it actually went out, so a stalled sender shows up as latency instead of hiding
//! itself (coordinated omission).

pub mod payload;
pub mod report;

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

/// An open-loop schedule: sample k is due at `start + k / rate`, whatever happened before.
#[derive(Debug, Clone, Copy)]
pub struct Schedule {
    start_ns: u64,
    period_ns: u64,
    next: u64,
    /// Samples in all; `None` runs for ever.
    limit: Option<u64>,
}

/// A send rate a [`Schedule`] cannot keep.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("rate must be in (0, 1e6] Hz, got {0}")]
pub struct RateError(pub f64);

impl Schedule {
    pub fn new(start_ns: u64, rate_hz: f64) -> Result<Self, RateError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 1.0e6) {
            return Err(RateError(rate_hz));
        }
        Ok(Self {
            start_ns,
            period_ns: (1.0e9 / rate_hz).round().max(1.0) as u64,
            next: 0,
            limit: None,
        })
    }

    /// Stops after `count` samples.
    pub fn with_limit(mut self, count: u64) -> Self {
        self.limit = Some(count);
        self
    }

    /// The schedule of one of `n` senders that share a rate, shifted by `k / n` of a period so
    /// that they do not all fire at the same instant (independent robots are not in phase).
    pub fn spread(mut self, k: u64, n: u64) -> Self {
        self.start_ns += self.period_ns * k / n.max(1);
        self
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Intended send times of every sample due by `now_ns` and not yet taken.
    pub fn due(&mut self, now_ns: u64) -> impl Iterator<Item = u64> + '_ {
        core::iter::from_fn(move || {
            if self.done() {
                return None;
            }
            let t = self.next_due();
            (t <= now_ns).then(|| {
                self.next += 1;
                t
            })
        })
    }

    /// Time of the next due sample (meaningless once [`Schedule::done`]).
    pub fn next_due(&self) -> u64 {
        self.start_ns + self.next * self.period_ns
    }

    /// Whether every sample of a limited schedule was taken.
    pub fn done(&self) -> bool {
        self.limit.is_some_and(|l| self.next >= l)
    }

    /// Intended time of the last sample of a limited schedule.
    pub fn last_ns(&self) -> Option<u64> {
        self.limit
            .map(|l| self.start_ns + l.saturating_sub(1) * self.period_ns)
    }

    pub fn taken(&self) -> u64 {
        self.next
    }

    /// Whether `t_ns` is the intended time of a sample already taken: an origin this schedule
    /// sent, not some other stamp (a controller's tick before its first input carries its own).
    pub fn is_intended(&self, t_ns: u64) -> bool {
        t_ns >= self.start_ns
            && (t_ns - self.start_ns).is_multiple_of(self.period_ns)
            && (t_ns - self.start_ns) / self.period_ns < self.next
    }
}

/// What a command that came back says about the telemetry it answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answer {
    /// The first command for an origin newer than any answered before: timed end to end.
    First,
    /// An origin already answered (or older than one): a controller that also commands at its
    /// own rate repeats the origin of its last input between samples.
    Repeat,
    /// Not an origin this source sent (a tick before the controller's first input).
    Foreign,
}

/// Classifies a command of origin `origin` for a stream whose newest origin answered so far is
/// `answered` (0: none), against the stream's schedule (`None` before sending began).
pub fn classify(origin: u64, answered: u64, schedule: Option<&Schedule>) -> Answer {
    match schedule {
        Some(s) if s.is_intended(origin) => {
            if origin > answered {
                Answer::First
            } else {
                Answer::Repeat
            }
        }
        _ => Answer::Foreign,
    }
}

/// The last few (origin, time) pairs of one stream, to match a later message of the same
/// origin with an earlier one (a state with the telemetry it came from, a command with its
/// state). Fixed capacity: the oldest pair is forgotten.
#[derive(Debug, Clone)]
pub struct OriginRing {
    buf: Vec<(u64, u64)>,
    capacity: usize,
    /// Where the next pair goes.
    head: usize,
}

impl OriginRing {
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            buf: Vec::with_capacity(capacity),
            capacity,
            head: 0,
        }
    }

    pub fn push(&mut self, origin: u64, t_ns: u64) {
        if self.buf.len() < self.capacity {
            self.buf.push((origin, t_ns));
        } else {
            self.buf[self.head] = (origin, t_ns);
        }
        self.head = (self.head + 1) % self.capacity;
    }

    /// The time stored with `origin`, newest first (the match is usually the last pair).
    pub fn find(&self, origin: u64) -> Option<u64> {
        let n = self.buf.len();
        (1..=n)
            .map(|back| self.buf[(self.head + n - back) % n])
            .find(|&(o, _)| o == origin)
            .map(|(_, t)| t)
    }
}

/// First and last sequence number seen on a stream (0 before any): what its publisher sent
/// between the two, for a publisher that reports no count of its own.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SeqSpan {
    pub first: u64,
    pub last: u64,
}

impl SeqSpan {
    pub fn see(&mut self, seq: u64) {
        if self.first == 0 || seq < self.first {
            self.first = seq;
        }
        self.last = self.last.max(seq);
    }

    /// Messages numbered from the first to the last seen.
    pub fn count(&self) -> u64 {
        if self.first == 0 {
            0
        } else {
            self.last - self.first + 1
        }
    }
}

/// A robot following its gait, for telemetry the real sensing and controller work on: gait
/// clock ωt at `frequency_hz` after `t_s` seconds, and module i bent `amplitude ·
/// sin(ωt − i·phase_delay)` (the serpenoid of the paper's Eq. 1), for `modules` modules.
pub fn gait_sample(
    t_s: f64,
    modules: usize,
    frequency_hz: f64,
    amplitude: f64,
    phase_delay: f64,
) -> (f64, [f64; srs_msgs::MAX_MODULES]) {
    let wt = core::f64::consts::TAU * frequency_hz * t_s;
    let mut angle = [0.0; srs_msgs::MAX_MODULES];
    for (i, a) in angle.iter_mut().enumerate().take(modules) {
        *a = amplitude * (wt - i as f64 * phase_delay).sin();
    }
    (wt.rem_euclid(core::f64::consts::TAU), angle)
}

/// A latency histogram in ns, 1 ns to 60 s at 3 significant digits.
pub fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("static bounds are valid")
}

/// Quantiles of the percentile spectrum written with every histogram (for plots).
pub const SPECTRUM: [f64; 12] = [
    0.0, 0.25, 0.5, 0.75, 0.9, 0.95, 0.99, 0.995, 0.999, 0.9995, 0.9999, 1.0,
];

/// Percentiles of one histogram, in µs, for reports.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Percentiles {
    pub count: u64,
    pub mean_us: f64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    /// (quantile, µs) at each of [`SPECTRUM`].
    pub spectrum: Vec<[f64; 2]>,
}

impl Percentiles {
    pub fn of(h: &Histogram<u64>) -> Self {
        let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
        let empty = h.is_empty();
        Self {
            count: h.len(),
            mean_us: if empty { 0.0 } else { h.mean() / 1000.0 },
            p50_us: us(0.5),
            p90_us: us(0.9),
            p99_us: us(0.99),
            p999_us: us(0.999),
            max_us: h.max() as f64 / 1000.0,
            spectrum: if empty {
                Vec::new()
            } else {
                SPECTRUM.iter().map(|&q| [q, us(q)]).collect()
            },
        }
    }
}

/// Records `now − then` in a histogram; a clock that went backwards (another host's stamp)
/// counts as 1 ns rather than wrapping around.
pub fn record(h: &mut Histogram<u64>, then_ns: u64, now_ns: u64) {
    let _ = h.record(now_ns.saturating_sub(then_ns).max(1));
}

/// Sequence accounting of one stream from one publisher, by its per-message sequence number,
/// with the meaning of the runtime's `SubStats`: a gap is lost, a repeat duplicated, a step back
/// out of order.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SeqTracker {
    pub received: u64,
    pub lost: u64,
    pub duplicated: u64,
    pub out_of_order: u64,
    last: Option<u64>,
}

impl SeqTracker {
    pub fn see(&mut self, seq: u64) {
        self.received += 1;
        match self.last {
            None => self.last = Some(seq),
            Some(last) if seq == last => self.duplicated += 1,
            Some(last) if seq < last => self.out_of_order += 1,
            Some(last) => {
                self.lost += seq - last - 1;
                self.last = Some(seq);
            }
        }
    }
}

/// CPU time (user + system) and peak RSS of this process so far, from getrusage.
pub fn self_usage() -> report::Usage {
    // SAFETY: getrusage fills the struct we own.
    let mut ru: libc::rusage = unsafe { core::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    report::Usage {
        pid: std::process::id(),
        cpu_s: tv(ru.ru_utime) + tv(ru.ru_stime),
        max_rss_kib: ru.ru_maxrss as u64,
    }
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
    fn limited_and_spread_schedules() {
        let mut s = Schedule::new(0, 100.0).unwrap().with_limit(3).spread(1, 4);
        assert_eq!(s.period_ns(), 10_000_000);
        assert_eq!(s.last_ns(), Some(2_500_000 + 20_000_000));
        assert_eq!(s.due(2_499_999).count(), 0);
        let all: Vec<u64> = s.due(u64::MAX / 2).collect();
        assert_eq!(all, vec![2_500_000, 12_500_000, 22_500_000]);
        assert!(s.done());
        assert_eq!(s.due(u64::MAX / 2).count(), 0);
    }

    #[test]
    fn intended_times_are_the_ones_taken() {
        let mut s = Schedule::new(1_000, 1000.0).unwrap().spread(1, 2);
        // Starts half a period late: 501_000, 1_501_000, …
        assert!(!s.is_intended(501_000), "nothing taken yet");
        assert_eq!(s.due(1_501_000).count(), 2);
        assert!(s.is_intended(501_000) && s.is_intended(1_501_000));
        assert!(!s.is_intended(2_501_000), "not taken yet");
        assert!(!s.is_intended(1_000), "before the start");
        assert!(
            !s.is_intended(501_001),
            "off the grid: someone else's stamp"
        );
    }

    #[test]
    fn answers_count_an_origin_once() {
        let mut s = Schedule::new(0, 1000.0).unwrap();
        assert_eq!(classify(0, 0, None), Answer::Foreign, "before sending");
        assert_eq!(s.due(2_000_000).count(), 3);
        let (a, b) = (1_000_000, 2_000_000);
        assert_eq!(classify(a, 0, Some(&s)), Answer::First);
        assert_eq!(
            classify(a, a, Some(&s)),
            Answer::Repeat,
            "a tick repeats it"
        );
        assert_eq!(
            classify(0, a, Some(&s)),
            Answer::Repeat,
            "older than answered"
        );
        assert_eq!(classify(b, a, Some(&s)), Answer::First, "b skips nothing");
        assert_eq!(classify(1_234_567, a, Some(&s)), Answer::Foreign);
        assert_eq!(
            classify(3_000_000, a, Some(&s)),
            Answer::Foreign,
            "not sent yet"
        );
    }

    #[test]
    fn origin_ring_finds_the_newest_and_forgets_the_oldest() {
        let mut r = OriginRing::new(3);
        assert_eq!(r.find(1), None);
        r.push(1, 10);
        r.push(2, 20);
        assert_eq!((r.find(1), r.find(2)), (Some(10), Some(20)));
        r.push(3, 30);
        r.push(4, 40);
        assert_eq!(r.find(1), None, "overwritten");
        assert_eq!(
            (r.find(2), r.find(3), r.find(4)),
            (Some(20), Some(30), Some(40))
        );
        // The same origin twice (a restarted stream): the newer pair wins.
        r.push(3, 31);
        assert_eq!((r.find(3), r.find(2)), (Some(31), None));
        let mut one = OriginRing::new(0);
        one.push(5, 50);
        one.push(6, 60);
        assert_eq!((one.find(5), one.find(6)), (None, Some(60)));
    }

    #[test]
    fn seq_span_counts_first_to_last() {
        let mut s = SeqSpan::default();
        assert_eq!(s.count(), 0);
        for q in [3, 4, 7, 5] {
            s.see(q);
        }
        assert_eq!((s.first, s.last, s.count()), (3, 7, 5));
    }

    #[test]
    fn gait_sample_follows_the_serpenoid() {
        let (phase, a) = gait_sample(0.25, 4, 1.0, 0.5, core::f64::consts::FRAC_PI_2);
        assert!((phase - core::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((a[0] - 0.5).abs() < 1e-12 && a[1].abs() < 1e-12 && (a[2] + 0.5).abs() < 1e-12);
        assert_eq!(a[4..], [0.0; 4], "only the modules asked for");
        let (wrapped, _) = gait_sample(1.5, 4, 1.0, 0.5, 0.0);
        assert!((wrapped - core::f64::consts::PI).abs() < 1e-9, "{wrapped}");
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
        assert!((p.mean_us - 500.0).abs() < 1.0, "{p:?}");
        assert_eq!(p.spectrum.len(), SPECTRUM.len());
        assert!(p.spectrum.windows(2).all(|w| w[0][1] <= w[1][1]));
        let empty = Percentiles::of(&histogram());
        assert_eq!((empty.count, empty.mean_us), (0, 0.0));
        assert!(empty.spectrum.is_empty());
    }

    #[test]
    fn seq_tracker_counts_gaps_repeats_and_steps_back() {
        let mut t = SeqTracker::default();
        for s in [1, 2, 5, 5, 3, 6] {
            t.see(s);
        }
        assert_eq!(
            (t.received, t.lost, t.duplicated, t.out_of_order),
            (6, 2, 1, 1)
        );
    }

    #[test]
    fn usage_of_this_process() {
        let u = self_usage();
        assert_eq!(u.pid, std::process::id());
        assert!(u.max_rss_kib > 0 && u.cpu_s >= 0.0);
    }
}
