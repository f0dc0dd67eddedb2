//! Starts a pipeline's roles in dependency order under one iceoryx2 prefix, gates each start on
//! the role's first ready heartbeat, forwards child logs with the role name, reaps and restarts
//! children that exit (policy, backoff, intensity limit → safe state), kills a ready role whose
//! heartbeat falls silent, serves `srs ps|restart|stop|start|swap` over iceoryx2
//! request-response, and on SIGINT/SIGTERM/SIGHUP/SIGQUIT stops the roles in reverse order and
//! removes what they left in shared memory (docs/supervision.md). A role that cannot be started (its
//! binary gone or not executable mid-redeploy) is a failed restart like a crash: it never takes
//! the supervisor or the other roles down.

use crate::pipeline::{Intensity, Pipeline, RoleSpec, restart_delay};
use anyhow::{Context, Result, anyhow};
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use serde_json::json;
use srs_runtime::msgs::{
    CONTROL_SERVICE, ControlOp, ControlRequest, ControlResponse, Heartbeat, RoleState,
};
use srs_runtime::{
    CommonArgs, Ctx, Flow, PrefixLock, Shell, WaitMode, check_services, cleanup_dead_nodes,
    cleanup_prefix, create_service, iox_config, validate_prefix,
};
use std::io::{BufRead, BufReader, Read};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How often the loop looks for exited roles. SIGCHLD wakes it only when the signal lands on
/// its thread (not so in `srs navigate`, whose launcher runs beside the watcher), so this
/// bounds the time from a crash to its restart; a pass costs a few µs per role.
const TICK: Duration = Duration::from_millis(5);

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

/// How a pipeline run ended: what `srs navigate`, `srs chaos` and `srs up` report.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RunOutcome {
    /// Restarts of all roles (asked-for ones not counted).
    pub restarts: u32,
    /// The first time the run entered the safe state, if it did.
    pub safe_state: Option<SafeState>,
}

/// Why the pipeline went to the safe state (a role given up by the intensity limit).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SafeState {
    pub role: String,
    /// Restarts within the window that broke the limit.
    pub restarts: u32,
    /// From the first to the last of those restarts, s.
    pub within_s: f64,
    /// When it happened, s since the pipeline started.
    pub at_s: f64,
    /// `role R given up after N restarts in S s`.
    pub message: String,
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

type Request = ActiveRequest<ipc::Service, ControlRequest, (), ControlResponse, ()>;

/// One process serving a role.
struct Running {
    child: Child,
    pid: u32,
    implementation: String,
    started: Instant,
    ready: bool,
    /// When its first ready heartbeat came (how long it was ready decides the backoff).
    ready_at: Option<Instant>,
    last_heartbeat: Instant,
    state: Option<RoleState>,
    errors: u64,
    last_error: String,
    /// msgs in/out at the last rate sample, and the rates then [Hz].
    rate_at: Instant,
    counts: (u64, u64),
    hz: (f64, f64),
}

impl Running {
    fn heartbeat(&mut self, hb: &Heartbeat, now: Instant) {
        self.last_heartbeat = now;
        self.state = hb.state();
        self.errors = hb.errors;
        self.last_error = hb.last_error.as_str().to_owned();
        let dt = now.duration_since(self.rate_at).as_secs_f64();
        if dt >= 1.0 {
            self.hz = (
                hb.msgs_in.saturating_sub(self.counts.0) as f64 / dt,
                hb.msgs_out.saturating_sub(self.counts.1) as f64 / dt,
            );
            self.counts = (hb.msgs_in, hb.msgs_out);
            self.rate_at = now;
        }
    }
}

/// Why a role is not running.
#[derive(Debug, Clone, PartialEq)]
enum Hold {
    /// `srs stop`, until `srs start`.
    Stopped,
    /// Stopped by the safe state.
    Safe,
    /// Given up: too many restarts (the reason).
    Failed(String),
}

struct RoleRun {
    spec: RoleSpec,
    binary: PathBuf,
    running: Option<Running>,
    /// A swap in progress: the new implementation, started; it replaces `running` once ready.
    incoming: Option<(RoleSpec, PathBuf, Running)>,
    /// When the role may be started (again); `None` while running or finished for good.
    start_at: Option<Instant>,
    backoff: Duration,
    restarts: u32,
    finished: bool,
    hold: Option<Hold>,
    /// The exit in progress was asked for (restart, stop, safe state): no backoff, not counted.
    manual_exit: bool,
    intensity: Intensity,
    /// When the last process exited (for the restart time), and that time once measured.
    exited_at: Option<Instant>,
    last_restart_ms: Option<f64>,
    /// How the last process ended, or why it could not be started (`srs ps`).
    last_exit: Option<String>,
}

/// A swap waiting for its new implementation to become ready.
struct PendingSwap {
    role: usize,
    request: Request,
    old: String,
    since: Instant,
}

/// Runs one pipeline until a termination signal.
pub struct Launcher {
    pipeline: Pipeline,
    options: LauncherOptions,
    roles: Vec<RoleRun>,
    order: Vec<usize>,
    /// Processes on their way out (swapped out): reaped without a restart.
    retiring: Vec<(String, Running, Instant)>,
    /// Why the pipeline is in the safe state.
    safe: Option<String>,
    /// The first safe state of the run, for the outcome.
    first_safe: Option<SafeState>,
    epoch: Instant,
}

impl Launcher {
    pub fn new(pipeline: Pipeline, options: LauncherOptions) -> Result<Self> {
        validate_prefix(&options.common.prefix)?;
        let order = pipeline.start_order()?;
        let roles = pipeline
            .roles
            .iter()
            .map(|spec| {
                Ok(RoleRun {
                    binary: resolve_binary(spec, &pipeline.base_dir, &options.bin_dirs)?,
                    spec: spec.clone(),
                    running: None,
                    incoming: None,
                    start_at: None,
                    backoff: Duration::ZERO,
                    restarts: 0,
                    finished: false,
                    hold: None,
                    manual_exit: false,
                    intensity: Intensity::default(),
                    exited_at: None,
                    last_restart_ms: None,
                    last_exit: None,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            pipeline,
            options,
            roles,
            order,
            retiring: Vec::new(),
            safe: None,
            first_safe: None,
            epoch: Instant::now(),
        })
    }

    /// Runs until SIGINT/SIGTERM, then stops everything and cleans up.
    pub fn run(self) -> Result<RunOutcome> {
        self.run_until(&StopHandle::default())
    }

    /// Like [`Launcher::run`], also stopping when `stop` is triggered.
    pub fn run_until(mut self, stop: &StopHandle) -> Result<RunOutcome> {
        // The supervisor listens with events whatever the roles use, so it never spins.
        let mut own = self.options.common.clone();
        own.wait = WaitMode::Event;
        // One supervisor per prefix, before anything of the prefix is touched. With the lock
        // held nobody else runs it, so whatever an earlier run left is stale.
        let lock = PrefixLock::acquire(&own.prefix, &srs_runtime::this_command())?;
        let stale = lock.remove_stale();
        if let Some(dead) = lock.inherited() {
            // Its iceoryx2 leftovers too: dead nodes, and the management segment once no node
            // is left. Only here: at a clean start a caller's own node (srs navigate's
            // watcher) may be in the making, and the segment must not go from under it.
            cleanup_prefix(&own.prefix);
            tracing::warn!(previous = dead, dir = %lock.dir().path().display(), files = ?stale,
                "removed what an earlier run of this prefix left (it died without cleaning up)");
        } else if !stale.is_empty() {
            tracing::info!(dir = %lock.dir().path().display(), files = ?stale,
                "removed what an earlier run of this prefix left");
        }
        // A service that only dead nodes hold (its creator crashed) goes with them first.
        let dead = cleanup_dead_nodes(&own.prefix);
        if dead > 0 {
            tracing::info!(
                nodes = dead,
                "removed the resources of dead nodes of the prefix"
            );
        }
        // Every service of the pipeline, with the station's settings, before any role starts
        // (docs/architecture.md#service-ownership): one that exists with other settings (a
        // foreign program created it first) is reported now, not as a role's failure later.
        let services = self.pipeline.owned_services(own.snake);
        check_services(&iox_config(&own.prefix)?, &services).with_context(|| {
            format!(
                "pipeline {:?} not started in prefix {:?}",
                self.pipeline.name, own.prefix
            )
        })?;
        let mut shell = Shell::new("supervisor", "launcher", &own)?;
        // Held for the pipeline's life: a process that comes later can only open them.
        let held = services
            .iter()
            .map(|n| create_service(shell.node(), n.topic, n.snake))
            .collect::<Result<Vec<_>, _>>()
            .with_context(|| {
                format!("creating the services of pipeline {:?}", self.pipeline.name)
            })?;
        tracing::info!(services = held.len(), "created the pipeline's services");
        shell.set_tick(TICK);
        let mut heartbeats = shell.subscriber::<Heartbeat>()?;
        let control = control_server(&shell)?;
        let hangup = stop_signals(&mut shell)?;
        tracing::info!(pipeline = %self.pipeline.name, prefix = %own.prefix,
            roles = self.roles.len(), "starting pipeline");
        // Index into `order` of the next role to start for the first time.
        let mut next_first = 0usize;
        let mut next_cleanup = Instant::now();
        // Here, not in `self`: a pending request is tied to this thread's node.
        let mut swaps: Vec<PendingSwap> = Vec::new();
        let result = shell.run(|ctx| {
            if stop.requested() {
                return Ok(Flow::Stop);
            }
            if let Some((name, _)) = hangup.iter().find(|(_, f)| f.load(Ordering::Relaxed)) {
                tracing::info!(signal = name, "stopping the pipeline");
                return Ok(Flow::Stop);
            }
            while let Some(hb) = heartbeats.recv()? {
                self.on_heartbeat(&hb);
            }
            while let Some(req) = control
                .receive()
                .map_err(|e| anyhow!("receiving a control request: {e:?}"))?
            {
                self.on_request(req, ctx, &mut swaps);
            }
            self.reap_and_schedule(ctx);
            // Start roles in order, one at a time, each once its predecessors are ready.
            if next_first < self.order.len() {
                let i = self.order[next_first];
                let deps_ready = self.roles[i].spec.depends_on.iter().all(|d| {
                    self.roles
                        .iter()
                        .any(|r| &r.spec.name == d && r.running.as_ref().is_some_and(|c| c.ready))
                });
                let role = &self.roles[i];
                if role.running.is_some() || role.finished || role.hold.is_some() {
                    next_first += 1;
                } else if deps_ready {
                    self.start(i, ctx);
                    next_first += 1;
                }
            }
            let now = Instant::now();
            for i in 0..self.roles.len() {
                let due = self.roles[i].start_at.is_some_and(|t| now >= t);
                if due {
                    self.start(i, ctx);
                }
            }
            self.check_timeouts();
            self.finish_swaps(&mut swaps);
            if now >= next_cleanup {
                // Nodes of processes that died without the launcher seeing it (a role's own
                // children, a tool killed mid-call) are removed too.
                next_cleanup = now + Duration::from_secs(2);
                cleanup_dead_nodes(&self.options.common.prefix);
            }
            Ok(Flow::Continue)
        });
        // The ports hold the supervisor's node: release them before looking for leftovers.
        drop(heartbeats);
        drop(control);
        let restarts = self.roles.iter().map(|r| r.restarts).sum();
        self.stop_all();
        drop(held);
        cleanup_prefix(&self.options.common.prefix);
        lock.release();
        result.map(|()| RunOutcome {
            restarts,
            safe_state: self.first_safe.take(),
        })
    }

    fn on_heartbeat(&mut self, hb: &Heartbeat) {
        let now = Instant::now();
        // By pid, not by the role name the binary reports: `sensing-3` of a pipeline is an
        // srs-sensing that calls itself `sensing`, and a child's pid is its own until reaped.
        let Some(role) = self.roles.iter_mut().find(|r| {
            r.running.as_ref().is_some_and(|x| x.pid == hb.pid)
                || r.incoming.as_ref().is_some_and(|(_, _, x)| x.pid == hb.pid)
        }) else {
            return;
        };
        let run = match (&mut role.running, &mut role.incoming) {
            (Some(r), _) if r.pid == hb.pid => r,
            (_, Some((_, _, r))) if r.pid == hb.pid => r,
            _ => return,
        };
        run.heartbeat(hb, now);
        if !run.ready && hb.state() == Some(RoleState::Ready) {
            run.ready = true;
            run.ready_at = Some(now);
            let since_exit = role.exited_at.take().map(|t| now.duration_since(t));
            if let Some(d) = since_exit {
                role.last_restart_ms = Some(d.as_secs_f64() * 1e3);
            }
            tracing::info!(role = %role.spec.name, implementation = %run.implementation,
                pid = run.pid, after_s = run.started.elapsed().as_secs_f64(),
                restart_ms = since_exit.map(|d| d.as_secs_f64() * 1e3), "role ready");
        }
    }

    fn spawn(&self, name: &str, spec: &RoleSpec, binary: &Path) -> Result<Running> {
        let mut cmd = Command::new(binary);
        let common = CommonArgs {
            config: None,
            snake: spec.snake.unwrap_or(self.options.common.snake),
            ..self.options.common.clone()
        };
        let base = self.pipeline.base_dir.display().to_string();
        cmd.args(common.to_args())
            .args(spec.args.iter().map(|a| {
                let mut a = a
                    .replace("{pipeline_dir}", &base)
                    .replace("{prefix}", &self.options.common.prefix);
                for (k, v) in &self.options.vars {
                    a = a.replace(&format!("{{{k}}}"), v);
                }
                a
            }))
            .envs(self.options.env.iter().map(|(k, v)| (k, v)))
            .env("SRS_ROLE", name)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        if let Some(cfg) = &spec.config {
            cmd.arg("--config").arg(self.pipeline.base_dir.join(cfg));
        }
        let launcher = std::process::id() as libc::pid_t;
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                // Own process group: a Ctrl-C in the terminal reaches only the launcher, which
                // then stops the roles in order.
                libc::setpgid(0, 0);
                // Never orphan a role: SIGKILL, because a SIGSTOPped role never acts on a
                // SIGTERM and would hold its node for ever. The kernel sends it when the
                // *thread* that forked exits: `srs up` forks from its main thread, `srs
                // navigate`/`chaos`/`loadtest` from the launcher thread, which lives until the
                // pipeline has stopped, so neither fires early.
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // The launcher died between fork and prctl: nobody would signal us.
                if libc::getppid() != launcher {
                    libc::_exit(1);
                }
                Ok(())
            });
        }
        let mut child = cmd
            .spawn()
            .with_context(|| format!("starting role {name}: {}", binary.display()))?;
        let pid = child.id();
        forward(name, child.stdout.take());
        forward(name, child.stderr.take());
        tracing::info!(role = %name, implementation = spec.implementation(),
            binary = %binary.display(), pid, "role started");
        let now = Instant::now();
        Ok(Running {
            child,
            pid,
            implementation: spec.implementation().to_owned(),
            started: now,
            ready: false,
            ready_at: None,
            last_heartbeat: now,
            state: None,
            errors: 0,
            last_error: String::new(),
            rate_at: now,
            counts: (0, 0),
            hz: (0.0, 0.0),
        })
    }

    /// Starts role `i`, resolving its binary again (a redeploy may have moved it). A start that
    /// fails is a failed restart: counted, backed off, and past the intensity limit the role
    /// is given up; nothing else stops.
    fn start(&mut self, i: usize, ctx: &mut Ctx<'_>) {
        self.roles[i].start_at = None;
        let role = &self.roles[i];
        let started = resolve_binary(&role.spec, &self.pipeline.base_dir, &self.options.bin_dirs)
            .and_then(|binary| {
                let run = self.spawn(&role.spec.name, &role.spec, &binary)?;
                Ok((binary, run))
            });
        match started {
            Ok((binary, run)) => {
                let role = &mut self.roles[i];
                role.binary = binary;
                role.running = Some(run);
            }
            Err(e) => {
                let why = format!("{e:#}");
                tracing::error!(role = %role.spec.name, error = %why, "role could not be started");
                self.restart_or_give_up(i, why, None, ctx);
            }
        }
    }

    /// Role `i` exited (`why`) after being ready for `ready_for`, or could not be started:
    /// schedules its restart with backoff, or gives it up past the intensity limit.
    fn restart_or_give_up(
        &mut self,
        i: usize,
        why: String,
        ready_for: Option<Duration>,
        ctx: &mut Ctx<'_>,
    ) {
        let sup = &self.pipeline.supervision;
        let t = self.epoch.elapsed().as_secs_f64();
        let role = &mut self.roles[i];
        role.last_exit = Some(why.clone());
        if role.intensity.exceeded(t, sup.max_restarts, sup.within_s) {
            let (n, span) = role.intensity.window();
            let reason = format!(
                "role {} given up after {n} restarts in {span:.1} s (limit {} within {} s)",
                role.spec.name, sup.max_restarts, sup.within_s
            );
            tracing::error!(role = %role.spec.name, last_exit = %why, "{reason}");
            role.hold = Some(Hold::Failed(reason.clone()));
            // A later `srs start` is no restart to time.
            role.exited_at = None;
            if role.spec.optional {
                tracing::error!(role = %role.spec.name, "an optional role: the pipeline runs on without it");
                ctx.report_error(&anyhow!("{reason} (optional: the pipeline runs on)"));
                return;
            }
            if self.first_safe.is_none() {
                self.first_safe = Some(SafeState {
                    role: role.spec.name.clone(),
                    restarts: n,
                    within_s: span,
                    at_s: t,
                    message: reason.clone(),
                });
            }
            self.enter_safe_state(&reason, ctx);
            return;
        }
        let healthy = Duration::from_secs_f64(sup.healthy_after_s);
        let (delay, next) = restart_delay(role.backoff, ready_for, healthy);
        role.backoff = next;
        role.restarts += 1;
        role.start_at = Some(Instant::now() + delay);
        tracing::warn!(role = %role.spec.name, why = %why,
            ready_s = ready_for.map(|d| d.as_secs_f64()), restart_in_ms = delay.as_millis() as u64,
            restarts = role.restarts, "restarting role");
    }

    /// Reaps exited children (waitpid: a zombie keeps its node lock and never looks dead),
    /// cleans their iceoryx2 resources, and schedules restarts by policy with backoff; a role
    /// restarted more often than the intensity limit allows is given up: safe state.
    fn reap_and_schedule(&mut self, ctx: &mut Ctx<'_>) {
        let mut any_exited = false;
        let mut crashed = Vec::new();
        for (i, role) in self.roles.iter_mut().enumerate() {
            if let Some((_, _, run)) = role.incoming.as_mut()
                && let Ok(Some(status)) = run.child.try_wait()
            {
                any_exited = true;
                tracing::warn!(role = %role.spec.name, implementation = %run.implementation,
                    status = %describe(status), "swap: the new implementation exited");
                role.incoming = None;
            }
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
            let now = Instant::now();
            let uptime = run.started.elapsed();
            let ready_for = run.ready_at.map(|t| now.duration_since(t));
            role.running = None;
            role.exited_at = Some(now);
            if std::mem::take(&mut role.manual_exit) {
                if role.hold.is_some() {
                    // A start after a stop is no restart to time.
                    role.exited_at = None;
                }
                if role.hold.is_none() {
                    role.start_at = Some(Instant::now());
                    tracing::info!(role = %role.spec.name, "role stopped on request; starting it again");
                } else {
                    tracing::info!(role = %role.spec.name, hold = ?role.hold, "role stopped on request");
                }
                continue;
            }
            let why = describe(status);
            if !role.spec.restart.restarts(status.success()) {
                role.finished = true;
                tracing::warn!(role = %role.spec.name, status = %why,
                    policy = ?role.spec.restart, "role exited; not restarted");
                role.last_exit = Some(why);
                continue;
            }
            tracing::warn!(role = %role.spec.name, status = %why,
                uptime_s = uptime.as_secs_f64(), "role exited");
            crashed.push((i, why, ready_for));
        }
        for (i, why, ready_for) in crashed {
            self.restart_or_give_up(i, why, ready_for, ctx);
        }
        let before = self.retiring.len();
        self.retiring
            .retain_mut(|(name, run, deadline)| match run.child.try_wait() {
                Ok(Some(status)) => {
                    tracing::info!(role = %name, implementation = %run.implementation,
                    status = %describe(status), "swapped-out implementation stopped");
                    false
                }
                _ if Instant::now() > *deadline => {
                    tracing::warn!(role = %name, implementation = %run.implementation,
                    "swapped-out implementation did not stop in time; killing it");
                    let _ = run.child.kill();
                    let _ = run.child.wait();
                    false
                }
                _ => true,
            });
        if any_exited || self.retiring.len() != before {
            cleanup_dead_nodes(&self.options.common.prefix);
        }
    }

    /// Stops the roles that command the link (no command → the robot's dead man vents it),
    /// reports, and holds them until `srs start`.
    fn enter_safe_state(&mut self, reason: &str, ctx: &mut Ctx<'_>) {
        tracing::error!(reason, safe_stop = ?self.pipeline.safe_stop(), "safe state");
        ctx.report_error(&anyhow!("safe state: {reason}"));
        ctx.set_state(RoleState::Degraded);
        self.safe = Some(reason.to_owned());
        for name in self.pipeline.safe_stop() {
            if let Some(i) = self.index(&name) {
                let role = &mut self.roles[i];
                if role.hold.is_none() {
                    role.hold = Some(Hold::Safe);
                }
                role.start_at = None;
                if let Some(run) = &role.running {
                    role.manual_exit = true;
                    terminate(run.pid);
                }
            }
        }
    }

    fn index(&self, name: &str) -> Option<usize> {
        self.roles.iter().position(|r| r.spec.name == name)
    }

    /// Ready timeouts (of first starts and of swaps) and heartbeat silence of ready roles.
    fn check_timeouts(&mut self) {
        let silence = Duration::from_secs_f64(self.pipeline.supervision.heartbeat_timeout_s);
        for role in &mut self.roles {
            let timeout = Duration::from_secs_f64(role.spec.ready_timeout);
            if let Some((_, _, run)) = role.incoming.as_mut()
                && !run.ready
                && run.started.elapsed() > timeout
            {
                tracing::error!(role = %role.spec.name, implementation = %run.implementation,
                    "swap: the new implementation never reported ready; killing it");
                let _ = run.child.kill();
            }
            let Some(run) = role.running.as_mut() else {
                continue;
            };
            if !run.ready && run.started.elapsed() > timeout {
                tracing::error!(role = %role.spec.name, timeout_s = role.spec.ready_timeout,
                    "role never reported ready; killing it");
                let _ = run.child.kill();
            } else if run.ready && run.last_heartbeat.elapsed() > silence {
                // Hung or stopped (SIGSTOP): it holds its node, so only silence tells.
                tracing::error!(role = %role.spec.name, pid = run.pid,
                    silent_ms = run.last_heartbeat.elapsed().as_millis() as u64,
                    "role's heartbeat fell silent; killing it");
                let _ = run.child.kill();
                // Once: the next pass reaps it.
                run.last_heartbeat = Instant::now();
            }
        }
    }

    /// A swap whose new implementation is ready retires the old one and answers the request.
    fn finish_swaps(&mut self, swaps: &mut Vec<PendingSwap>) {
        let mut k = 0;
        while k < swaps.len() {
            let sw = &swaps[k];
            let role = &mut self.roles[sw.role];
            let done = match &role.incoming {
                Some((_, _, run)) if run.ready => true,
                Some(_) => {
                    k += 1;
                    continue;
                }
                None => false,
            };
            let sw = swaps.remove(k);
            let role = &mut self.roles[sw.role];
            let response = if done {
                let Some((spec, binary, run)) = role.incoming.take() else {
                    continue;
                };
                let new_pid = run.pid;
                if let Some(old) = role.running.replace(run) {
                    terminate(old.pid);
                    self.retiring.push((
                        role.spec.name.clone(),
                        old,
                        Instant::now() + self.options.stop_timeout,
                    ));
                }
                role.spec = spec;
                role.binary = binary;
                let text = format!(
                    "{}: {} → {} (pid {new_pid}) in {:.0} ms",
                    role.spec.name,
                    sw.old,
                    role.spec.implementation(),
                    sw.since.elapsed().as_secs_f64() * 1e3
                );
                tracing::info!(swap = %text, "swapped");
                ControlResponse::new(true, &text)
            } else {
                ControlResponse::new(
                    false,
                    &format!(
                        "{}: the new implementation did not come up; {} keeps running (see the supervisor log)",
                        role.spec.name, sw.old
                    ),
                )
            };
            respond(sw.request, response);
        }
    }

    fn on_request(&mut self, req: Request, ctx: &mut Ctx<'_>, swaps: &mut Vec<PendingSwap>) {
        let r = *req.payload();
        let name = r.role.as_str().to_owned();
        let op = ControlOp::from_u8(r.op);
        let found = self.index(&name);
        let response = match (op, found) {
            (None, _) => ControlResponse::new(false, &format!("unknown control op {}", r.op)),
            (Some(ControlOp::Ps), _) => ControlResponse::new(true, &self.ps().to_string()),
            (Some(_), None) => ControlResponse::new(
                false,
                &format!(
                    "unknown role {name:?}; the roles of pipeline {:?} are {}",
                    self.pipeline.name,
                    self.roles
                        .iter()
                        .map(|r| r.spec.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ),
            (Some(op), Some(i)) => match self.control(op, i, r.implementation.as_str(), ctx) {
                Ok(Some(text)) => ControlResponse::new(true, &text),
                Ok(None) => {
                    // A swap: answered once the new implementation is ready.
                    swaps.push(PendingSwap {
                        role: i,
                        request: req,
                        old: self.roles[i].spec.implementation().to_owned(),
                        since: Instant::now(),
                    });
                    return;
                }
                Err(e) => ControlResponse::new(false, &format!("{e:#}")),
            },
        };
        respond(req, response);
    }

    /// Carries out one control op; `Ok(None)`: a swap was started and answers later.
    fn control(
        &mut self,
        op: ControlOp,
        i: usize,
        implementation: &str,
        ctx: &mut Ctx<'_>,
    ) -> Result<Option<String>> {
        let safe_roles = self.pipeline.safe_stop();
        let role = &mut self.roles[i];
        let name = role.spec.name.clone();
        match op {
            ControlOp::Ps => unreachable!("answered before"),
            ControlOp::Restart | ControlOp::Stop => {
                let Some(run) = &role.running else {
                    anyhow::bail!("{name} is not running ({})", status_word(role));
                };
                role.manual_exit = true;
                role.start_at = None;
                if op == ControlOp::Stop {
                    role.hold = Some(Hold::Stopped);
                }
                terminate(run.pid);
                Ok(Some(format!(
                    "{name}: {} (pid {}) {}",
                    run.implementation,
                    run.pid,
                    if op == ControlOp::Stop {
                        "stopping; `srs start` starts it again"
                    } else {
                        "restarting"
                    }
                )))
            }
            ControlOp::Start => {
                if role.running.is_some() {
                    anyhow::bail!("{name} is already running");
                }
                role.hold = None;
                role.finished = false;
                role.intensity.clear();
                role.backoff = Duration::ZERO;
                role.start_at = Some(Instant::now());
                let text = format!("{name}: starting {}", role.spec.implementation());
                // The safe state ends once nothing is held by it or given up.
                if self.safe.is_some()
                    && self
                        .roles
                        .iter()
                        .all(|r| matches!(r.hold, None | Some(Hold::Stopped)))
                {
                    self.safe = None;
                    ctx.set_state(RoleState::Ready);
                    tracing::info!("safe state cleared");
                } else if self.safe.is_some() && safe_roles.contains(&name) {
                    tracing::warn!(role = %name, "started while the pipeline is in the safe state");
                }
                Ok(Some(text))
            }
            ControlOp::Swap => {
                let Some(spec) = role.spec.with_implementation(implementation) else {
                    anyhow::bail!(
                        "role {name} has no implementation {implementation:?}; it can run {}",
                        role.spec.implementations().join(", ")
                    );
                };
                if implementation == role.spec.implementation() {
                    anyhow::bail!("{name} already runs {implementation}");
                }
                if role.incoming.is_some() {
                    anyhow::bail!("{name}: a swap is already in progress");
                }
                let binary =
                    resolve_binary(&spec, &self.pipeline.base_dir, &self.options.bin_dirs)?;
                if self.roles[i].running.is_none() {
                    // Nothing to hand over from: the new implementation just takes the place.
                    let role = &mut self.roles[i];
                    let old = role.spec.implementation().to_owned();
                    role.spec = spec;
                    role.binary = binary;
                    return Ok(Some(format!(
                        "{name}: {old} → {implementation} (not running; `srs start {name}` starts it)"
                    )));
                }
                let run = self.spawn(&name, &spec, &binary)?;
                self.roles[i].incoming = Some((spec, binary, run));
                Ok(None)
            }
        }
    }

    /// The roles as `srs ps` shows them.
    fn ps(&self) -> serde_json::Value {
        let roles: Vec<_> = self
            .order
            .iter()
            .map(|&i| {
                let r = &self.roles[i];
                let run = r.running.as_ref();
                json!({
                    "role": r.spec.name,
                    "implementation": r.spec.implementation(),
                    "implementations": r.spec.implementations(),
                    "pid": run.map(|x| x.pid),
                    "state": status_word(r),
                    "uptime_s": run.map(|x| x.started.elapsed().as_secs_f64()),
                    // Since the ready heartbeat: what makes a run healthy (restart_delay).
                    "ready_s": run.and_then(|x| x.ready_at).map(|t| t.elapsed().as_secs_f64()),
                    "restarts": r.restarts,
                    "last_restart_ms": r.last_restart_ms,
                    "msgs_in_hz": run.map(|x| x.hz.0),
                    "msgs_out_hz": run.map(|x| x.hz.1),
                    "errors": run.map(|x| x.errors),
                    "last_error": run.map(|x| x.last_error.clone()),
                    "swapping_to": r.incoming.as_ref().map(|(s, _, _)| s.implementation()),
                    // Why it is not running: given up (the limit), and how it last ended or
                    // why it could not be started (binary path and OS error).
                    "reason": match &r.hold {
                        Some(Hold::Failed(why)) => Some(why.as_str()),
                        _ => None,
                    },
                    "last_exit": r.last_exit,
                })
            })
            .collect();
        json!({"pipeline": self.pipeline.name, "safe_state": self.safe, "roles": roles})
    }

    fn stop_all(&mut self) {
        for &i in self.order.iter().rev() {
            let role = &mut self.roles[i];
            role.start_at = None;
            let incoming = role.incoming.take().map(|(_, _, r)| r);
            for mut run in role.running.take().into_iter().chain(incoming) {
                terminate(run.pid);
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
        for (_, mut run, _) in self.retiring.drain(..) {
            let _ = run.child.kill();
            let _ = run.child.wait();
        }
    }
}

fn status_word(r: &RoleRun) -> String {
    match (&r.hold, &r.running) {
        (Some(Hold::Failed(_)), _) => "failed".into(),
        (Some(Hold::Safe), None) => "held (safe state)".into(),
        (Some(Hold::Stopped), None) => "stopped".into(),
        (Some(_), Some(_)) => "stopping".into(),
        (None, Some(run)) if !run.ready => "starting".into(),
        (None, Some(run)) => run.state.map_or("running", |s| s.as_str()).into(),
        (None, None) if r.finished => "exited".into(),
        (None, None) => "waiting".into(),
    }
}

fn terminate(pid: u32) {
    // SAFETY: signalling our own child by pid; it has not been reaped yet.
    unsafe { libc::kill(pid as i32, libc::SIGTERM) };
}

fn respond(req: Request, response: ControlResponse) {
    if let Err(e) = req.send_copy(response) {
        // The client gave up waiting; nothing else depends on the answer.
        tracing::warn!(error = ?e, "control response not delivered");
    }
}

fn control_server(
    shell: &Shell,
) -> Result<Server<ipc::Service, ControlRequest, (), ControlResponse, ()>> {
    let name = ServiceName::new(CONTROL_SERVICE).map_err(|e| anyhow!("{e:?}"))?;
    shell
        .node()
        .service_builder(&name)
        .request_response::<ControlRequest, ControlResponse>()
        .open_or_create()
        .map_err(|e| anyhow!("{e:?}"))
        .context("creating the control service (is another supervisor running in this prefix?)")?
        .server_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))
        .context("creating the control server")
}

/// Flags for the signals that stop the pipeline besides SIGINT/SIGTERM (which end the shell's
/// loop itself): SIGHUP (the terminal closed; its default would kill the launcher without its
/// cleanup) and SIGQUIT (which iceoryx2 would otherwise swallow).
fn stop_signals(shell: &mut Shell) -> Result<Vec<(&'static str, Arc<AtomicBool>)>> {
    [("SIGHUP", libc::SIGHUP), ("SIGQUIT", libc::SIGQUIT)]
        .into_iter()
        .map(|(name, sig)| Ok((name, shell.signal_flag(sig)?)))
        .collect()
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
        return match std::fs::metadata(&p) {
            Ok(m) if m.is_file() => Ok(p),
            Ok(_) => Err(anyhow!(
                "role {:?}: binary {} is not a file",
                spec.name,
                p.display()
            )),
            Err(e) => Err(anyhow!("role {:?}: binary {}: {e}", spec.name, p.display())),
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
