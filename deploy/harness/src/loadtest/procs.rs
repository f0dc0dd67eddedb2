//! CPU time and memory of the processes of a run, sampled from /proc.

use super::report::ProcessReport;
use serde::Serialize;
use srs_msgs::Heartbeat;
use srs_runtime::now_ns;

/// One look at a process (or thread) in /proc.
#[derive(Debug, Clone, Copy, Serialize)]
struct ProcSample {
    t_ns: u64,
    cpu_s: f64,
    hwm_kib: u64,
    rss_kib: u64,
}

/// utime + stime (clock ticks) of a /proc/<pid>/stat line; the command name may hold spaces and
/// parentheses, so the fields are counted from the last `)`.
fn parse_stat(text: &str) -> Option<(u64, u64)> {
    let rest = &text[text.rfind(')')? + 1..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // Field 3 (state) is f[0]; utime and stime are fields 14 and 15.
    Some((f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?))
}

/// A `Key:   123 kB` line of /proc/<pid>/status, in KiB.
fn status_kib(status: &str, key: &str) -> Option<u64> {
    status
        .lines()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix(':'))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
}

fn clock_ticks() -> f64 {
    // SAFETY: sysconf has no preconditions.
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if t > 0 { t as f64 } else { 100.0 }
}

/// What is watched: a process, or one thread of this process (the embedded supervisor).
#[derive(Debug, Clone, Copy)]
pub(super) enum Target {
    Pid(u32),
    OwnThread(i32),
}

struct Watched {
    name: String,
    pid: u32,
    target: Target,
    samples: Vec<ProcSample>,
}

#[derive(Default)]
pub(super) struct Watch {
    procs: Vec<Watched>,
    ticks: f64,
}

impl Watch {
    pub(super) fn new() -> Self {
        Self {
            procs: Vec::new(),
            ticks: clock_ticks(),
        }
    }

    pub(super) fn add(&mut self, name: &str, target: Target) {
        let pid = match target {
            Target::Pid(p) => p,
            Target::OwnThread(_) => std::process::id(),
        };
        if !self.procs.iter().any(|w| w.name == name && w.pid == pid) {
            self.procs.push(Watched {
                name: name.to_owned(),
                pid,
                target,
                samples: Vec::new(),
            });
        }
    }

    pub(super) fn sample(&mut self) {
        for w in &mut self.procs {
            let (stat, status) = match w.target {
                Target::Pid(p) => (format!("/proc/{p}/stat"), format!("/proc/{p}/status")),
                Target::OwnThread(tid) => (
                    format!("/proc/self/task/{tid}/stat"),
                    "/proc/self/status".into(),
                ),
            };
            let t_ns = now_ns();
            let (Ok(stat), Ok(status)) = (
                std::fs::read_to_string(stat),
                std::fs::read_to_string(status),
            ) else {
                continue;
            };
            let (Some((u, s)), Some(hwm)) = (parse_stat(&stat), status_kib(&status, "VmHWM"))
            else {
                // A zombie has no memory map left: nothing more to learn.
                continue;
            };
            w.samples.push(ProcSample {
                t_ns,
                cpu_s: (u + s) as f64 / self.ticks,
                hwm_kib: hwm,
                rss_kib: status_kib(&status, "VmRSS").unwrap_or(0),
            });
        }
    }

    pub(super) fn reports(&self, window: (u64, u64)) -> Vec<ProcessReport> {
        self.procs
            .iter()
            .map(|w| ProcessReport {
                name: w.name.clone(),
                pid: w.pid,
                cpu_s: w.samples.last().map_or(0.0, |s| s.cpu_s),
                cpu_pct: cpu_pct(&w.samples, window),
                peak_rss_kib: w.samples.iter().map(|s| s.hwm_kib).max().unwrap_or(0),
                samples: w.samples.len(),
                self_reported: None,
            })
            .collect()
    }
}

/// CPU share within `[start, end]` from the first and last samples inside it.
fn cpu_pct(samples: &[ProcSample], (start, end): (u64, u64)) -> Option<f64> {
    let inside: Vec<&ProcSample> = samples
        .iter()
        .filter(|s| s.t_ns >= start && s.t_ns <= end)
        .collect();
    let (a, b) = (inside.first()?, inside.last()?);
    let dt = (b.t_ns - a.t_ns) as f64 * 1e-9;
    (dt > 0.2).then(|| (b.cpu_s - a.cpu_s) / dt * 100.0)
}

/// What a heartbeat's process is called in the tables: the echo chain's two by their role, the
/// station's per-snake roles with their snake ("sensing 3", "controller (pid) 3").
pub(super) fn process_name(hb: &Heartbeat) -> Option<String> {
    let snake = hb.header.snake;
    Some(match (hb.role.as_str(), hb.implementation.as_str()) {
        ("link", _) => "link (source)".into(),
        ("supervisor", _) => return None,
        ("controller", "echo") => "controller (echo)".into(),
        ("sensing", _) => format!("sensing {snake}"),
        (role, implementation) => format!("{role} ({implementation}) {snake}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn stat_fields_count_from_the_last_parenthesis() {
        let line = "4242 (srs (load) gen) S 1 4242 4242 0 -1 4194560 100 0 0 0 250 75 0 0 20 0 3 0 \
                    900 1000000 300";
        assert_eq!(parse_stat(line), Some((250, 75)));
        assert_eq!(parse_stat("garbage"), None);
        let status = "Name:\tsrs\nVmPeak:\t  9000 kB\nVmHWM:\t   4321 kB\nVmRSS:\t  1234 kB\n";
        assert_eq!(status_kib(status, "VmHWM"), Some(4321));
        assert_eq!(status_kib(status, "VmRSS"), Some(1234));
        assert_eq!(status_kib(status, "VmSwap"), None);
    }

    fn heartbeat(role: &str, implementation: &str, snake: u16) -> Heartbeat {
        use srs_msgs::{FixedStr, Message};
        let mut hb = Heartbeat::zeroed();
        hb.role = FixedStr::new_marked(role);
        hb.implementation = FixedStr::new_marked(implementation);
        hb.header.snake = snake;
        hb
    }

    #[test]
    fn processes_are_named_by_role_and_snake() {
        let name = |r, i, k| process_name(&heartbeat(r, i, k));
        assert_eq!(name("link", "loadgen", 0).unwrap(), "link (source)");
        assert_eq!(name("controller", "echo", 0).unwrap(), "controller (echo)");
        assert_eq!(name("sensing", "sensing", 3).unwrap(), "sensing 3");
        assert_eq!(name("controller", "pid", 3).unwrap(), "controller (pid) 3");
        assert_eq!(name("supervisor", "launcher", 0), None);
    }

    #[test]
    fn this_process_is_sampled() {
        let mut w = Watch::new();
        w.add("me", Target::Pid(std::process::id()));
        w.add("me", Target::Pid(std::process::id()));
        w.sample();
        let spin = Instant::now();
        while spin.elapsed() < Duration::from_millis(300) {
            std::hint::black_box(0u64);
        }
        w.sample();
        assert_eq!(w.procs.len(), 1);
        let r = &w.reports((0, u64::MAX))[0];
        assert_eq!(r.samples, 2);
        assert!(r.peak_rss_kib > 0);
        let pct = r.cpu_pct.expect("two samples 300 ms apart");
        assert!(pct > 20.0, "a busy loop shows CPU: {pct}");
    }
}
