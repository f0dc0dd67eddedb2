//! One hop through the runtime's receive loop, poll vs event, between two real processes with
//! the same payload (Telemetry, 224 B, one way; GaitCommand, 320 B, back).
//!
//! `cargo bench -p srs-loadgen-shell --bench hop [-- --rate HZ --seconds S]`

use serde_json::Value;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

fn arg(name: &str, default: f64) -> f64 {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn report(path: &Path) -> Value {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    serde_json::from_str(&text).expect("report is JSON")
}

fn main() {
    let bin = env!("CARGO_BIN_EXE_srs-loadgen");
    let rate = arg("--rate", 1000.0);
    let seconds = arg("--seconds", 5.0);
    let dir = std::env::temp_dir().join(format!("srs-hop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let modes: [(&str, &str, &str); 3] = [
        ("poll, spin", "poll", "0"),
        ("poll, 200 µs sleep", "poll", "200"),
        ("event (WaitSet)", "event", "0"),
    ];
    let mut rows = Vec::new();
    for (label, wait, interval) in modes {
        let prefix = format!("hop_{}_{wait}_{interval}_", std::process::id());
        let common = [
            "--prefix",
            &prefix,
            "--wait",
            wait,
            "--poll-interval-us",
            interval,
        ];
        let echo_report = dir.join(format!("echo-{wait}-{interval}.json"));
        let src_report = dir.join(format!("source-{wait}-{interval}.json"));
        let mut echo = Command::new(bin)
            .args(common)
            .args(["echo", "--report"])
            .arg(&echo_report)
            .stderr(Stdio::null())
            .spawn()
            .expect("starting echo");
        std::thread::sleep(Duration::from_millis(500));
        let status = Command::new(bin)
            .args(common)
            .args([
                "source",
                "--rate",
                &rate.to_string(),
                "--duration",
                &seconds.to_string(),
                "--wait-for-peers",
                "--report",
            ])
            .arg(&src_report)
            .stderr(Stdio::null())
            .status()
            .expect("running source");
        assert!(status.success(), "source failed in mode {label}");
        // SAFETY: signalling the child we started.
        unsafe { libc::kill(echo.id() as i32, libc::SIGINT) };
        echo.wait().expect("echo exit");
        srs_runtime::cleanup_prefix(&prefix);
        rows.push((label, report(&echo_report), report(&src_report)));
    }
    println!("\nhop latency, {rate} Hz for {seconds} s per mode, two processes (µs)");
    println!(
        "{:<20} {:>9} {:>9} {:>9} {:>9} {:>10} {:>10} {:>7} {:>6}",
        "wait mode",
        "tel p50",
        "tel p99",
        "cmd p50",
        "cmd p99",
        "rtt p50",
        "rtt p99",
        "sent",
        "lost"
    );
    for (label, echo, src) in &rows {
        let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
        let sum = |v: &Value, key: &str| {
            v.as_array()
                .map(|a| a.iter().filter_map(|t| t[key].as_u64()).sum::<u64>())
                .unwrap_or(0)
        };
        println!(
            "{:<20} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>10.1} {:>10.1} {:>7} {:>6}",
            label,
            f(&echo["hop_transport"]["p50_us"]),
            f(&echo["hop_transport"]["p99_us"]),
            f(&src["hop"]["p50_us"]),
            f(&src["hop"]["p99_us"]),
            f(&src["end_to_end"]["p50_us"]),
            f(&src["end_to_end"]["p99_us"]),
            sum(&src["sent"], "sent"),
            sum(&echo["received"], "lost") + sum(&src["received"], "lost"),
        );
    }
    println!("tel = telemetry stamp → echo received; cmd = command stamp → source received;");
    println!("rtt = intended send time of the telemetry → its command back at the source.");
    let _ = std::fs::remove_dir_all(&dir);
}
