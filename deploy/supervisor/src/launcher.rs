//! Starts a pipeline's roles in dependency order under one iceoryx2 prefix, gates each start on
//! the role's first ready heartbeat, forwards child logs with the role name, reaps and restarts
//! children that exit, and on SIGINT/SIGTERM stops them in reverse order and removes what they
//! left in shared memory.

use crate::pipeline::{Pipeline, RoleSpec};
use anyhow::{Context, Result, anyhow};
use srs_runtime::msgs::{Heartbeat, RoleState};
use srs_runtime::{CommonArgs, Flow, Shell, WaitMode, cleanup_dead_nodes, cleanup_prefix};
use std::io::{BufRead, BufReader, Read};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

const BACKOFF_MIN: Duration = Duration::from_millis(100);
const BACKOFF_MAX: Duration = Duration::from_secs(5);
/// A role that ran this long without exiting starts its next restart from the minimum backoff.
const HEALTHY_AFTER: Duration = Duration::from_secs(10);

#[derive(Debug, Clone)]
pub struct LauncherOptions {
    /// Prefix, snake, wait mode and log format every role is started with.
    pub common: CommonArgs,
    /// Where role binaries are looked for before PATH (usually the directory of `srs`).
    pub bin_dirs: Vec<PathBuf>,
    /// Time a role has to exit after SIGTERM before it is killed.
    pub stop_timeout: Duration,
    /// `{name}` in role arguments is replaced by the value (besides `{pipeline_dir}` and
    /// `{prefix}`, the iceoryx2 prefix, for paths that must not clash between pipelines).
    pub vars: Vec<(String, String)>,
    /// Extra environment of every role (e.g. a quieter RUST_LOG for an embedded pipeline).
    pub env: Vec<(String, String)>,
}

/// Asks a running launcher to stop from another thread (a tool that embeds a pipeline).
#[derive(Debug, Clone, Default)]
pub struct StopHandle(std::sync::Arc<std::sync::atomic::AtomicBool>);

impl StopHandle {
    pub fn stop(&self) {
        self.0.store(true, std::sync::atomic::Ordering::Relaxed);
    }
    fn requested(&self) -> bool {
        self.0.load(std::sync::atomic::Ordering::Relaxed)
    }
}

struct Running {
    child: Child,
    pid: u32,
    started: Instant,
    ready: bool,
}

struct RoleRun {
    spec: RoleSpec,
    binary: PathBuf,
    running: Option<Running>,
    /// When the role may be started (again); `None` while running or finished for good.
    start_at: Option<Instant>,
    backoff: Duration,
    restarts: u32,
    finished: bool,
}

/// Runs one pipeline until a termination signal.
pub struct Launcher {
    pipeline: Pipeline,
    options: LauncherOptions,
    roles: Vec<RoleRun>,
    order: Vec<usize>,
}

impl Launcher {
    pub fn new(pipeline: Pipeline, options: LauncherOptions) -> Result<Self> {
        let order = pipeline.start_order()?;
        let roles = pipeline
            .roles
            .iter()
            .map(|spec| {
                Ok(RoleRun {
                    binary: resolve_binary(spec, &pipeline.base_dir, &options.bin_dirs)?,
                    spec: spec.clone(),
                    running: None,
                    start_at: None,
                    backoff: BACKOFF_MIN,
                    restarts: 0,
                    finished: false,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            pipeline,
            options,
            roles,
            order,
        })
    }

    /// Runs until SIGINT/SIGTERM, then stops everything and cleans up. Returns the number of
    /// restarts that happened.
    pub fn run(self) -> Result<u32> {
        self.run_until(&StopHandle::default())
    }

    /// Like [`Launcher::run`], also stopping when `stop` is triggered.
    pub fn run_until(mut self, stop: &StopHandle) -> Result<u32> {
        // The supervisor listens with events whatever the roles use, so it never spins.
        let mut own = self.options.common.clone();
        own.wait = WaitMode::Event;
        let mut shell = Shell::new("supervisor", "launcher", &own)?;
        shell.set_tick(Duration::from_millis(20));
        let mut heartbeats = shell.subscriber::<Heartbeat>()?;
        tracing::info!(pipeline = %self.pipeline.name, prefix = %own.prefix,
            roles = self.roles.len(), "starting pipeline");
        // Index into `order` of the next role to start for the first time.
        let mut next_first = 0usize;
        let result = shell.run(|_ctx| {
            if stop.requested() {
                return Ok(Flow::Stop);
            }
            while let Some(hb) = heartbeats.recv()? {
                self.on_heartbeat(&hb);
            }
            self.reap_and_schedule();
            // Start roles in order, one at a time, each once its predecessors are ready.
            if next_first < self.order.len() {
                let i = self.order[next_first];
                let deps_ready = self.roles[i].spec.depends_on.iter().all(|d| {
                    self.roles
                        .iter()
                        .any(|r| &r.spec.name == d && r.running.as_ref().is_some_and(|c| c.ready))
                });
                if deps_ready && self.roles[i].running.is_none() && !self.roles[i].finished {
                    self.start(i)?;
                    next_first += 1;
                }
            }
            let now = Instant::now();
            for i in 0..self.roles.len() {
                let due = self.roles[i].start_at.is_some_and(|t| now >= t);
                if due {
                    self.start(i)?;
                }
            }
            self.check_ready_timeouts();
            Ok(Flow::Continue)
        });
        // The ports hold the supervisor's node: release them before looking for leftovers.
        drop(heartbeats);
        let restarts = self.roles.iter().map(|r| r.restarts).sum();
        self.stop_all();
        cleanup_prefix(&self.options.common.prefix);
        result.map(|()| restarts)
    }

    fn on_heartbeat(&mut self, hb: &Heartbeat) {
        let Some(role) = self
            .roles
            .iter_mut()
            .find(|r| r.spec.name == hb.role.as_str())
        else {
            return;
        };
        let Some(run) = role.running.as_mut() else {
            return;
        };
        if hb.pid == run.pid && !run.ready && hb.state() == Some(RoleState::Ready) {
            run.ready = true;
            tracing::info!(role = %role.spec.name, implementation = role.spec.implementation(),
                pid = run.pid, after_s = run.started.elapsed().as_secs_f64(), "role ready");
        }
    }

    fn start(&mut self, i: usize) -> Result<()> {
        let role = &mut self.roles[i];
        role.start_at = None;
        let mut cmd = Command::new(&role.binary);
        let common = CommonArgs {
            config: None,
            ..self.options.common.clone()
        };
        let base = self.pipeline.base_dir.display().to_string();
        cmd.args(common.to_args())
            .args(role.spec.args.iter().map(|a| {
                let mut a = a
                    .replace("{pipeline_dir}", &base)
                    .replace("{prefix}", &self.options.common.prefix);
                for (k, v) in &self.options.vars {
                    a = a.replace(&format!("{{{k}}}"), v);
                }
                a
            }))
            .envs(self.options.env.iter().map(|(k, v)| (k, v)))
            .env("SRS_ROLE", &role.spec.name)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        if let Some(cfg) = &role.spec.config {
            cmd.arg("--config").arg(self.pipeline.base_dir.join(cfg));
        }
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                // Own process group: a Ctrl-C in the terminal reaches only the launcher, which
                // then stops the roles in order. Parent death: never orphan a role.
                libc::setpgid(0, 0);
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        let mut child = cmd.spawn().with_context(|| {
            format!(
                "starting role {} ({})",
                role.spec.name,
                role.binary.display()
            )
        })?;
        let pid = child.id();
        forward(&role.spec.name, child.stdout.take());
        forward(&role.spec.name, child.stderr.take());
        tracing::info!(role = %role.spec.name, binary = %role.binary.display(), pid, "role started");
        role.running = Some(Running {
            child,
            pid,
            started: Instant::now(),
            ready: false,
        });
        Ok(())
    }

    /// Reaps exited children (waitpid: a zombie keeps its node lock and never looks dead),
    /// cleans their iceoryx2 resources, and schedules restarts by policy with backoff.
    fn reap_and_schedule(&mut self) {
        let mut any_exited = false;
        for role in &mut self.roles {
            let Some(run) = role.running.as_mut() else {
                continue;
            };
            let status = match run.child.try_wait() {
                Ok(Some(s)) => s,
                Ok(None) => continue,
                Err(e) => {
                    tracing::error!(role = %role.spec.name, error = %e, "waitpid failed");
                    continue;
                }
            };
            any_exited = true;
            let uptime = run.started.elapsed();
            role.running = None;
            if uptime >= HEALTHY_AFTER {
                role.backoff = BACKOFF_MIN;
            }
            let success = status.success();
            if role.spec.restart.restarts(success) {
                role.restarts += 1;
                role.start_at = Some(Instant::now() + role.backoff);
                tracing::warn!(role = %role.spec.name, status = %describe(status),
                    uptime_s = uptime.as_secs_f64(), restart_in_ms = role.backoff.as_millis() as u64,
                    restarts = role.restarts, "role exited; restarting");
                role.backoff = (role.backoff * 2).min(BACKOFF_MAX);
            } else {
                role.finished = true;
                tracing::warn!(role = %role.spec.name, status = %describe(status),
                    policy = ?role.spec.restart, "role exited; not restarted");
            }
        }
        if any_exited {
            cleanup_dead_nodes(&self.options.common.prefix);
        }
    }

    fn check_ready_timeouts(&mut self) {
        for role in &mut self.roles {
            let timeout = Duration::from_secs_f64(role.spec.ready_timeout);
            if let Some(run) = role.running.as_mut()
                && !run.ready
                && run.started.elapsed() > timeout
            {
                tracing::error!(role = %role.spec.name, timeout_s = role.spec.ready_timeout,
                    "role never reported ready; killing it");
                let _ = run.child.kill();
            }
        }
    }

    fn stop_all(&mut self) {
        for &i in self.order.iter().rev() {
            let role = &mut self.roles[i];
            role.start_at = None;
            let Some(mut run) = role.running.take() else {
                continue;
            };
            // SAFETY: signalling our own child by pid; it has not been reaped yet.
            unsafe { libc::kill(run.pid as i32, libc::SIGTERM) };
            let deadline = Instant::now() + self.options.stop_timeout;
            let status = loop {
                match run.child.try_wait() {
                    Ok(Some(s)) => break Some(s),
                    Ok(None) if Instant::now() < deadline => {
                        std::thread::sleep(Duration::from_millis(10))
                    }
                    _ => {
                        tracing::warn!(role = %role.spec.name, "did not stop in time; killing it");
                        let _ = run.child.kill();
                        break run.child.wait().ok();
                    }
                }
            };
            tracing::info!(role = %role.spec.name, status = %status.map(describe).unwrap_or_default(), "role stopped");
        }
    }
}

fn describe(s: ExitStatus) -> String {
    match (s.code(), s.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(sig)) => format!("killed by signal {sig}"),
        _ => format!("{s}"),
    }
}

fn forward(role: &str, stream: Option<impl Read + Send + 'static>) {
    let Some(stream) = stream else { return };
    let role = role.to_owned();
    std::thread::spawn(move || {
        for line in BufReader::new(stream).lines() {
            match line {
                Ok(l) => eprintln!("{role:>12} | {l}"),
                Err(_) => break,
            }
        }
    });
}

fn resolve_binary(spec: &RoleSpec, base_dir: &Path, bin_dirs: &[PathBuf]) -> Result<PathBuf> {
    let b = Path::new(&spec.binary);
    if b.components().count() > 1 || b.is_absolute() {
        let p = if b.is_absolute() {
            b.to_owned()
        } else {
            base_dir.join(b)
        };
        return if p.is_file() {
            Ok(p)
        } else {
            Err(anyhow!(
                "role {:?}: binary {} does not exist",
                spec.name,
                p.display()
            ))
        };
    }
    let path_dirs = std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .unwrap_or_default();
    bin_dirs
        .iter()
        .chain(path_dirs.iter())
        .map(|d| d.join(b))
        .find(|p| p.is_file())
        .ok_or_else(|| {
            anyhow!(
                "role {:?}: binary {:?} not found in {} or on PATH (build it with `cargo build --workspace`)",
                spec.name,
                spec.binary,
                bin_dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ")
            )
        })
}
