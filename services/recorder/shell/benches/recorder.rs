//! The recorder under load (not a timed test): one `srs-recorder` process taking N snakes at
//! their real rates, N = 1, 4, 16, 32, 64 and doubling past that until it loses messages.
//!
//! The load is the station's own publishers, not a second generator: `srs-sim --snakes 0..N`
//! (per snake telemetry at 60 Hz and mocap at 120 Hz, the sim's sensor rates) and `srs-loadgen
//! echo --snakes N` (a gait command for every telemetry sample, 60 Hz: twice the controller's
//! 30 Hz), and every process's heartbeat. Per N it prints the recorder's CPU % (utime + stime
//! from /proc/<pid>/stat over the window), MB per minute per snake (file size / duration / N),
//! the messages recorded, those sent while it was subscribed (recorded + the seq gaps' losses),
//! the losses, the sim's achieved rate, and at the end the largest N with 0 loss.
//!
//! `cargo bench -p srs-recorder-shell --bench recorder [-- --seconds S --snakes 1,4,16 --max N]`
//! (release, as the lead runs it); a quick check in debug: `cargo build -p srs-sim-shell -p
//! srs-loadgen-shell -p srs-recorder-shell && cargo bench --profile dev -p srs-recorder-shell
//! --bench recorder -- --seconds 3 --snakes 1,2 --max 2`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    let i = args.iter().position(|a| a == name)?;
    args.get(i + 1).cloned()
}

/// The binaries beside the recorder's, built in the same profile if one is missing.
fn bins() -> (PathBuf, PathBuf, PathBuf) {
    let recorder = PathBuf::from(env!("CARGO_BIN_EXE_srs-recorder"));
    let dir = recorder.parent().expect("target/<profile>").to_owned();
    let (sim, loadgen) = (dir.join("srs-sim"), dir.join("srs-loadgen"));
    if !(sim.is_file() && loadgen.is_file()) {
        let profile = match dir.file_name().and_then(|n| n.to_str()) {
            Some("debug") | None => "dev".to_owned(),
            Some(p) => p.to_owned(),
        };
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let ok = Command::new(cargo)
            .args(["build", "--profile", &profile, "--bins"])
            .args(["-p", "srs-sim-shell", "-p", "srs-loadgen-shell"])
            .status()
            .is_ok_and(|s| s.success());
        assert!(ok, "building srs-sim and srs-loadgen ({profile}) failed");
    }
    (recorder, sim, loadgen)
}

/// utime + stime of a process, in clock ticks.
fn cpu_ticks(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name is in parentheses and may hold spaces: fields count from after it.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
}

fn spawn(bin: &Path, args: &[&str]) -> Child {
    Command::new(bin)
        .args(args)
        .env("RUST_LOG", "error")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("starting {}: {e}", bin.display()))
}

fn stop(child: &mut Child) {
    // SAFETY: a signal to a child this bench started.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let end = Instant::now() + Duration::from_secs(20);
    while Instant::now() < end {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
}

struct Row {
    snakes: u32,
    cpu_pct: f64,
    mb_min_snake: f64,
    recorded: u64,
    sent: u64,
    lost: u64,
    telemetry_hz: f64,
}

fn measure(n: u32, seconds: f64, dir: &Path) -> Row {
    let (recorder, sim, loadgen) = bins();
    let prefix = format!("recbench_{}_{n}_", std::process::id());
    let out = dir.join(format!("n{n}.mcap"));
    let snakes = format!("0..{n}");
    let count = n.to_string();
    let mut rec = spawn(
        &recorder,
        &[
            "--prefix",
            &prefix,
            "--out",
            out.to_str().expect("utf-8 path"),
        ],
    );
    std::thread::sleep(Duration::from_millis(300));
    let mut echo = spawn(&loadgen, &["--prefix", &prefix, "echo", "--snakes", &count]);
    let mut source = spawn(&sim, &["--prefix", &prefix, "--snakes", &snakes]);
    // Every service discovered (every 250 ms) and subscribed before the window opens.
    std::thread::sleep(Duration::from_millis(1500));
    let (t0, c0) = (Instant::now(), cpu_ticks(rec.id()).unwrap_or(0));
    std::thread::sleep(Duration::from_secs_f64(seconds));
    let (wall, c1) = (t0.elapsed().as_secs_f64(), cpu_ticks(rec.id()).unwrap_or(0));
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    stop(&mut source);
    stop(&mut echo);
    std::thread::sleep(Duration::from_millis(200));
    stop(&mut rec);
    srs_runtime::cleanup_prefix(&prefix);
    let bytes = std::fs::read(&out).unwrap_or_default();
    let info =
        srs_recorder::read::inspect(&bytes).unwrap_or_else(|e| panic!("{}: {e}", out.display()));
    let sum = |f: fn(&srs_recorder::ChannelStats) -> u64| {
        info.channels.values().map(|c| f(&c.stats)).sum::<u64>()
    };
    let (recorded, lost) = (sum(|s| s.messages), sum(|s| s.lost));
    let telemetry: u64 = info
        .channels
        .iter()
        .filter(|(k, _)| k.ends_with("/telemetry"))
        .map(|(_, c)| c.stats.messages)
        .sum();
    let duration = info.duration_s().max(1e-9);
    let _ = std::fs::remove_file(&out);
    Row {
        snakes: n,
        cpu_pct: (c1.saturating_sub(c0)) as f64 / hz / wall * 100.0,
        mb_min_snake: bytes.len() as f64 / 1e6 / (duration / 60.0) / f64::from(n),
        recorded,
        sent: recorded + lost,
        lost,
        telemetry_hz: telemetry as f64 / duration / f64::from(n),
    }
}

fn main() {
    let seconds: f64 = arg("--seconds")
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    let max: u32 = arg("--max").and_then(|s| s.parse().ok()).unwrap_or(512);
    let mut steps: Vec<u32> = arg("--snakes")
        .map(|s| s.split(',').filter_map(|v| v.parse().ok()).collect())
        .unwrap_or_else(|| vec![1, 4, 16, 32, 64]);
    steps.retain(|&n| n >= 1 && n <= max);
    let dir = std::env::temp_dir().join(format!("srs-recbench-{}", std::process::id()));
    // A new owner-only directory: one already there (planted at a guessable pid) is refused.
    std::os::unix::fs::DirBuilderExt::mode(&mut std::fs::DirBuilder::new(), 0o700)
        .create(&dir)
        .unwrap_or_else(|e| panic!("creating {}: {e}", dir.display()));
    println!(
        "\nrecorder bench: {seconds} s per step, one srs-recorder; per snake telemetry 60 Hz + \
         mocap 120 Hz (srs-sim) + command per telemetry (srs-loadgen echo) + heartbeats"
    );
    println!(
        "{:>6} {:>8} {:>13} {:>10} {:>10} {:>7} {:>13}",
        "SNAKES", "CPU_%", "MB/MIN/SNAKE", "RECORDED", "SENT", "LOST", "TEL_HZ/SNAKE"
    );
    let mut best = None;
    let mut i = 0;
    loop {
        let n = match steps.get(i) {
            Some(&n) => n,
            // Past the list: doubling while nothing is lost, up to --max.
            None if best == steps.last().copied() && n_next(&steps) <= max => {
                let n = n_next(&steps);
                steps.push(n);
                n
            }
            None => break,
        };
        i += 1;
        let r = measure(n, seconds, &dir);
        println!(
            "{:>6} {:>8.1} {:>13.3} {:>10} {:>10} {:>7} {:>13.1}",
            r.snakes, r.cpu_pct, r.mb_min_snake, r.recorded, r.sent, r.lost, r.telemetry_hz
        );
        if r.lost == 0 && r.recorded > 0 {
            best = Some(r.snakes);
        } else {
            break;
        }
    }
    match best {
        Some(n) => println!("largest N with 0 loss: {n}"),
        None => println!("largest N with 0 loss: none"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn n_next(steps: &[u32]) -> u32 {
    steps.last().map_or(1, |&n| n.saturating_mul(2))
}
