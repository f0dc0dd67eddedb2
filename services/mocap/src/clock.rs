//! The mocap clock on ours.
//!
//! NatNet 3+ stamps each frame with the server's high-resolution clock (SERVERINFO's
//! `high_res_clock_frequency` ticks): mid-exposure of the cameras and transmit. On our clock the
//! frame arrives at transmit + offset + network delay, with the delay never negative, so a
//! sliding minimum of arrival − transmit over a window estimates the offset (plus the smallest
//! delay, which loopback and a lab switch keep well under a millisecond) and follows drift
//! between the two hosts' clocks. The capture time on our clock is then mid-exposure + offset:
//! the server's own processing latency (transmit − mid-exposure) is measured by the server and
//! kept out of the estimate.
//!
//! A server clock that steps forward (a new minimum) is taken at once; one that steps back (a
//! restarted Motive) looks like late arrivals, so `jump_frames` arrivals in a row more than
//! `jump_ns` late restart the estimate.

use std::collections::VecDeque;

#[derive(Debug, Clone)]
pub struct ClockSync {
    window_ns: u64,
    jump_ns: i128,
    jump_frames: u32,
    /// (arrival ns, arrival − transmit ns), increasing in both: the front is the window's minimum.
    mins: VecDeque<(u64, i128)>,
    late_in_a_row: u32,
    resets: u64,
}

/// What one observation did to the estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Observed {
    Tracking,
    /// The first sample, or the estimate started over after a step of the server clock.
    Reset,
}

impl ClockSync {
    pub fn new(window_s: f64, jump_s: f64, jump_frames: u32) -> Self {
        Self {
            window_ns: (window_s * 1e9) as u64,
            jump_ns: (jump_s * 1e9) as i128,
            jump_frames: jump_frames.max(1),
            mins: VecDeque::new(),
            late_in_a_row: 0,
            resets: 0,
        }
    }

    /// One frame sent at `server_ns` (server clock) that arrived at `local_ns` (ours).
    pub fn observe(&mut self, server_ns: u64, local_ns: u64) -> Observed {
        let delta = i128::from(local_ns) - i128::from(server_ns);
        let mut observed = Observed::Tracking;
        match self.offset() {
            None => observed = Observed::Reset,
            Some(o) if delta - o > self.jump_ns => {
                self.late_in_a_row += 1;
                if self.late_in_a_row >= self.jump_frames {
                    self.mins.clear();
                    self.resets += 1;
                    observed = Observed::Reset;
                }
            }
            Some(_) => self.late_in_a_row = 0,
        }
        if observed == Observed::Reset {
            self.late_in_a_row = 0;
        }
        while self.mins.back().is_some_and(|&(_, d)| d >= delta) {
            self.mins.pop_back();
        }
        self.mins.push_back((local_ns, delta));
        let horizon = local_ns.saturating_sub(self.window_ns);
        while self.mins.len() > 1 && self.mins.front().is_some_and(|&(t, _)| t < horizon) {
            self.mins.pop_front();
        }
        observed
    }

    /// Our clock minus the server's, ns (None before the first frame).
    pub fn offset(&self) -> Option<i128> {
        self.mins.front().map(|&(_, d)| d)
    }

    /// A server time on our clock, ns.
    pub fn to_local(&self, server_ns: u64) -> Option<u64> {
        self.offset()
            .and_then(|o| u64::try_from(i128::from(server_ns) + o).ok())
    }

    /// Forget the estimate (a new session with the server).
    pub fn reset(&mut self) {
        self.mins.clear();
        self.late_in_a_row = 0;
    }

    /// Times the estimate started over on a step of the server clock.
    pub fn resets(&self) -> u64 {
        self.resets
    }
}

/// Server clock ticks to ns, exactly (u128 arithmetic), saturating.
pub fn ticks_to_ns(ticks: u64, frequency: u64) -> Option<u64> {
    if frequency == 0 {
        return None;
    }
    u64::try_from(u128::from(ticks) * 1_000_000_000 / u128::from(frequency)).ok()
}

/// ns to server clock ticks (the inverse, for the server side), saturating.
pub fn ns_to_ticks(ns: u64, frequency: u64) -> u64 {
    u64::try_from(u128::from(ns) * u128::from(frequency) / 1_000_000_000).unwrap_or(u64::MAX)
}
