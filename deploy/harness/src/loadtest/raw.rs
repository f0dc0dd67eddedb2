//! The baseline of a step: plain iceoryx2 between `srs-loadgen raw-pub` and `raw-sub`, with
//! the step's streams, rate, payload, wait mode and QoS, no runtime in between.

use super::account::{account, totals};
use super::procs::{Target, Watch};
use super::report::{RawResult, Spec};
use super::step::{Env, leftovers, read_json};
use anyhow::{Context, Result, bail};
use srs_loadgen::report::{RawPubReport, RawSubReport};
use srs_runtime::cleanup_prefix;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A child that dies with us (PR_SET_PDEATHSIG) and is killed and reaped when dropped.
struct Kid(Child);

impl Kid {
    fn spawn(cmd: &mut Command, what: &str) -> Result<Self> {
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        cmd.stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .map(Kid)
            .with_context(|| format!("starting {what}"))
    }
    fn pid(&self) -> u32 {
        self.0.id()
    }
}

impl Drop for Kid {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

fn signal(pid: u32, sig: i32) {
    // SAFETY: signalling a child of ours that has not been reaped.
    unsafe { libc::kill(pid as i32, sig) };
}

/// The baseline: raw-sub, then raw-pub, until raw-pub has sent everything; then raw-sub stops.
/// Whatever happened, what the two left in the prefix is removed.
pub(super) fn run_raw(env: &Env, spec: &Spec, dir: &Path, prefix: &str) -> Result<RawResult> {
    // The children are reaped (killed first if need be) when this returns.
    let result = run_raw_processes(env, spec, dir, prefix);
    cleanup_prefix(prefix);
    result.map(|r| RawResult {
        leftovers: leftovers(prefix),
        ..r
    })
}

fn run_raw_processes(env: &Env, spec: &Spec, dir: &Path, prefix: &str) -> Result<RawResult> {
    let common = env.common(prefix, spec.wait).to_args();
    let sub_report = dir.join("raw-sub.json");
    let pub_report = dir.join("raw-pub.json");
    let n = spec.snakes.to_string();
    let payload = spec.payload_bytes.to_string();
    let mut sub = Kid::spawn(
        Command::new(&env.plan.loadgen)
            .args(&common)
            .args([
                "raw-sub",
                "--services",
                &n,
                "--payload",
                &payload,
                "--report",
            ])
            .arg(&sub_report),
        "srs-loadgen raw-sub",
    )?;
    let mut cmd = Command::new(&env.plan.loadgen);
    cmd.args(&common).args([
        "raw-pub",
        "--services",
        &n,
        "--payload",
        &payload,
        "--rate",
        &spec.rate_hz.to_string(),
        "--duration",
        &env.plan.duration_s.to_string(),
        "--report",
    ]);
    cmd.arg(&pub_report);
    if env.plan.aligned {
        cmd.arg("--aligned");
    }
    let mut publ = Kid::spawn(&mut cmd, "srs-loadgen raw-pub")?;
    let mut watch = Watch::new();
    watch.add("raw-pub", Target::Pid(publ.pid()));
    watch.add("raw-sub", Target::Pid(sub.pid()));
    let started = Instant::now();
    let deadline = started + Duration::from_secs_f64(120.0 + 2.0 * env.plan.duration_s);
    let pub_status = loop {
        env.check_interrupt()?;
        watch.sample();
        env.set_phase(spec, "raw iceoryx2", started);
        if let Some(s) = publ.0.try_wait()? {
            break s;
        }
        if let Some(s) = sub.0.try_wait()? {
            bail!("raw-sub exited early ({s})");
        }
        if Instant::now() > deadline {
            bail!("raw-pub did not finish within {:?}", deadline - started);
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    if !pub_status.success() {
        bail!("raw-pub failed ({pub_status}); see its log above");
    }
    signal(sub.pid(), libc::SIGINT);
    let stop = Instant::now() + Duration::from_secs(10);
    let sub_status = loop {
        if let Some(s) = sub.0.try_wait()? {
            break s;
        }
        if Instant::now() > stop {
            bail!("raw-sub did not stop within 10 s of SIGINT");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    if !sub_status.success() {
        bail!("raw-sub failed ({sub_status}); see its log above");
    }
    let p: RawPubReport = read_json(&pub_report)?;
    let s: RawSubReport = read_json(&sub_report)?;
    let topics = account(&p.sent, &s.received);
    let mut processes = watch.reports((p.load.start_ns, p.load.end_ns));
    for (proc_, usage) in processes.iter_mut().zip([p.usage, s.usage]) {
        proc_.self_reported = Some(usage);
    }
    Ok(RawResult {
        hop: s.hop,
        hop_transport: s.hop_transport,
        send_lag: p.send_lag,
        payload_type: p.load.payload_type,
        totals: totals(&topics),
        topics,
        processes,
        leftovers: Vec::new(),
    })
}
