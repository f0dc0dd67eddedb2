//! The pipeline of a step, through the embedded launcher in a private prefix: the echo chain's
//! file or the station chain generated per snake, followed by its heartbeats and /proc until the
//! link has reported.

use super::account::{account, origins, station_accounts, totals};
use super::procs::{Target, Watch, process_name};
use super::report::{Chain, PipelineResult, Spec};
use super::station::station_pipeline;
use super::step::{Env, leftovers, read_json};
use anyhow::{Context, Result, anyhow, bail};
use srs_loadgen::report::{EchoReport, SourceReport};
use srs_msgs::Heartbeat;
use srs_runtime::{Sub, cleanup_prefix, iox_config, now_ns};
use srs_supervisor::{Launcher, LauncherOptions, Pipeline, StopHandle};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicI32, Ordering};
use std::time::{Duration, Instant};

/// The pipeline of a step: the echo chain's file, or the station chain generated for the step's
/// snakes and written into its directory.
fn step_pipeline(env: &Env, spec: &Spec, dir: &Path) -> Result<Pipeline> {
    match (spec.chain, &env.plan.station) {
        (Chain::Echo, _) => Ok(Pipeline::load(&env.plan.pipeline)?),
        (Chain::Station, None) => bail!("no station template loaded"),
        (Chain::Station, Some(template)) => {
            let text = station_pipeline(template, spec.snakes, &env.plan.bin_dir)?;
            let path = dir.join("pipeline.toml");
            env.host.write(&path, &text)?;
            Pipeline::load(&path).with_context(|| format!("the generated {}", path.display()))
        }
    }
}

/// The pipeline through the launcher, embedded: until the link has sent everything and
/// reported; then the launcher stops the chain and cleans the prefix up.
pub(super) fn run_pipeline(
    env: &Env,
    spec: &Spec,
    dir: &Path,
    prefix: &str,
) -> Result<PipelineResult> {
    let pipeline = step_pipeline(env, spec, dir)?;
    let dir_abs =
        std::fs::canonicalize(dir).with_context(|| format!("resolving {}", dir.display()))?;
    let launcher = Launcher::new(
        pipeline,
        LauncherOptions {
            common: env.common(prefix, spec.wait),
            bin_dirs: vec![env.plan.bin_dir.clone()],
            stop_timeout: Duration::from_secs(10),
            vars: vec![
                ("snakes".into(), spec.snakes.to_string()),
                ("rate".into(), spec.rate_hz.to_string()),
                ("duration".into(), env.plan.duration_s.to_string()),
                ("payload".into(), spec.payload_bytes.to_string()),
                ("aligned".into(), env.plan.aligned.to_string()),
                ("out".into(), dir_abs.display().to_string()),
            ],
            env: vec![(
                "RUST_LOG".into(),
                std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()),
            )],
        },
    )?;
    let source_report = dir.join("source.json");
    let echo_report = dir.join("echo.json");
    let stop = StopHandle::default();
    let launcher_stop = stop.clone();
    let tid = Arc::new(AtomicI32::new(0));
    let tid_w = Arc::clone(&tid);
    let started = Instant::now();
    let launch_ns = now_ns();
    let thread = std::thread::Builder::new()
        .name("supervisor".into())
        .spawn(move || {
            // SAFETY: gettid has no preconditions.
            tid_w.store(unsafe { libc::gettid() }, Ordering::Relaxed);
            launcher.run_until(&launcher_stop)
        })
        .context("starting the launcher thread")?;
    let launcher_done = || thread.is_finished();
    let watched = watch_pipeline(
        env,
        spec,
        prefix,
        &source_report,
        &tid,
        started,
        &launcher_done,
    );
    stop.stop();
    let joined = thread.join();
    // The launcher cleans up as it stops, but on Ctrl-C it may do so while the watcher's node
    // still exists; now nothing of this prefix is alive.
    cleanup_prefix(prefix);
    let restarts = joined
        .map_err(|_| anyhow!("the launcher thread panicked"))?
        .context("the launcher failed")?
        .restarts;
    let watch = watched?;
    let src: SourceReport = read_json(&source_report)?;
    let echo: Option<EchoReport> = match spec.chain {
        Chain::Echo => Some(
            read_json(&echo_report)
                .context("the relay wrote no report (did it crash? see its log above)")?,
        ),
        Chain::Station => None,
    };
    let (sent, received) = match &echo {
        Some(echo) => (
            src.sent.iter().chain(&echo.sent).cloned().collect(),
            src.received.iter().chain(&echo.received).cloned().collect(),
        ),
        None => station_accounts(&src)?,
    };
    let topics = account(&sent, &received);
    let mut processes = watch.reports((src.load.start_ns, src.load.end_ns));
    for p in &mut processes {
        p.self_reported = match p.name.as_str() {
            "link (source)" => Some(src.usage),
            "controller (echo)" => echo.as_ref().map(|e| e.usage),
            _ => None,
        };
    }
    let startup_s = src.load.start_ns.saturating_sub(launch_ns) as f64 * 1e-9;
    let tap = src.tap.as_ref();
    Ok(PipelineResult {
        chain: spec.chain,
        source_to_relay: echo.as_ref().map(|e| e.hop.clone()),
        source_to_relay_transport: echo.as_ref().map(|e| e.hop_transport.clone()),
        intended_to_state: tap.map(|t| t.intended_to_state.clone()),
        link_to_sensing: tap.map(|t| t.telemetry_to_state.clone()),
        sensing_to_controller: tap.map(|t| t.state_to_command.clone()),
        origins: origins(&src),
        relay_to_sink: src.hop,
        end_to_end: src.end_to_end,
        end_to_end_published: src.end_to_end_published,
        send_lag: src.send_lag,
        payload_type: src.load.payload_type,
        totals: totals(&topics),
        topics,
        processes,
        startup_s,
        restarts,
        leftovers: leftovers(prefix),
    })
}

/// Follows the pipeline by its heartbeats (pids) and /proc until the link has reported and
/// exited. The node here is dropped before returning, so the launcher can remove the prefix.
fn watch_pipeline(
    env: &Env,
    spec: &Spec,
    prefix: &str,
    source_report: &Path,
    tid: &AtomicI32,
    started: Instant,
    launcher_done: &dyn Fn() -> bool,
) -> Result<Watch> {
    use iceoryx2::prelude::*;
    let node = NodeBuilder::new()
        .name(&NodeName::new("loadtest").map_err(|e| anyhow!("{e:?}"))?)
        .config(&iox_config(prefix)?)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("{e:?}"))
        .context("creating the load test's node")?;
    // The heartbeat service is one for every snake (the header says which).
    let mut heartbeats = Sub::<Heartbeat>::open(&node, 0)?;
    let mut watch = Watch::new();
    let deadline = started + Duration::from_secs_f64(180.0 + 2.0 * env.plan.duration_s);
    let mut link_pid: Option<u32> = None;
    let mut next_ps = Instant::now() + Duration::from_secs(1);
    loop {
        let t = tid.load(Ordering::Relaxed);
        if t != 0 {
            watch.add("supervisor (thread of srs)", Target::OwnThread(t));
        }
        while let Some(hb) = heartbeats.recv()? {
            if hb.role.as_str() == "link" {
                link_pid = Some(hb.pid);
            }
            if let Some(name) = process_name(&hb) {
                watch.add(&name, Target::Pid(hb.pid));
            }
        }
        watch.sample();
        env.set_phase(spec, "pipeline", started);
        env.check_interrupt()?;
        if let Some(pid) = link_pid
            && std::fs::metadata(format!("/proc/{pid}")).is_err()
        {
            if source_report.is_file() {
                return Ok(watch);
            }
            bail!("the link (pid {pid}) exited without a report; see its log above");
        }
        if launcher_done() {
            bail!("the launcher stopped before the link reported (see the log above)");
        }
        if Instant::now() >= next_ps {
            // A role that died before its first heartbeat is known only to the supervisor.
            next_ps = Instant::now() + Duration::from_secs(1);
            if let Some(role) = env.host.ps(prefix).as_deref().and_then(exited_role)
                && !source_report.is_file()
            {
                bail!("role {role} exited before the link reported; see its log above");
            }
        }
        if Instant::now() > deadline {
            bail!(
                "the link did not finish within {:.0} s",
                (deadline - started).as_secs_f64()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A role that `srs ps` (its JSON) shows exited or given up, if any.
fn exited_role(ps: &str) -> Option<String> {
    let ps: serde_json::Value = serde_json::from_str(ps).ok()?;
    ps["roles"].as_array()?.iter().find_map(|r| {
        matches!(r["state"].as_str(), Some("exited" | "failed"))
            .then(|| r["role"].as_str().unwrap_or("?").to_owned())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_exited_role_is_found_in_ps() {
        let ps = r#"{"roles": [{"role": "link", "state": "running"},
                               {"role": "sensing-1", "state": "exited"}]}"#;
        assert_eq!(exited_role(ps).as_deref(), Some("sensing-1"));
        assert_eq!(
            exited_role(r#"{"roles": [{"role": "x", "state": "failed"}]}"#).as_deref(),
            Some("x")
        );
        assert_eq!(
            exited_role(r#"{"roles": [{"role": "link", "state": "running"}]}"#),
            None
        );
        assert_eq!(exited_role("not json"), None);
    }
}
