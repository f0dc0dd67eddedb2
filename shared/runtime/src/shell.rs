//! The process shell: node, heartbeat, readiness, signals and the receive loop.

use crate::args::{CommonArgs, LogFormat, WaitMode};
use crate::clock::now_ns;
use crate::error::OpenError;
use crate::ports::{Counters, Pub, Refresh, Sub, open_node};
use crate::waitset::Attached;
use anyhow::{Context, Result, anyhow};
use iceoryx2::node::NodeWaitFailure;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use iceoryx2_bb_posix::file_descriptor::{FileDescriptor, FileDescriptorBased};
use iceoryx2_bb_posix::file_descriptor_set::SynchronousMultiplexing;
use srs_msgs::{FixedStr, Heartbeat, Message, RoleState};
use std::cell::RefCell;
use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

const HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);

/// Logs to stderr in the chosen format, level from `RUST_LOG` (default `info`). iceoryx2's own
/// log level comes from `IOX2_LOG_LEVEL` (default error: its warnings are expected events here,
/// such as a service that does not exist yet).
pub fn init_tracing(format: LogFormat) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_writer(std::io::stderr);
    // A second init (tests, or a CLI that embeds a role) keeps the first subscriber.
    let _ = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().try_init(),
    };
    iceoryx2::prelude::set_log_level_from_env_or(LogLevel::Error);
}

/// What the step closure tells the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// The process shell of one role.
pub struct Shell {
    node: Node<ipc::Service>,
    args: CommonArgs,
    role: String,
    implementation: String,
    heartbeat: Pub<Heartbeat>,
    counters: Rc<Counters>,
    listeners: Vec<Listener<ipc::Service>>,
    started: Instant,
    state: RoleState,
    errors: u64,
    last_error: String,
    tick: Duration,
    /// A termination request seen before the loop started (see `signal_flag`).
    stop_requested: bool,
    refresh: RefCell<Vec<Refresh>>,
    /// Event mode: the pass number at which each listener last fired (see `Ctx::has_news`).
    fired_at: Vec<u64>,
    passes: u64,
}

/// What the step closure sees of the shell on each pass.
pub struct Ctx<'a> {
    shell: &'a mut Shell,
    /// When this pass started.
    pub now: Instant,
    wake: Option<Instant>,
    /// Every subscriber is to be looked at on this pass (see `has_news`).
    sweep: bool,
}

impl Ctx<'_> {
    /// Records a bad input or a recoverable failure: logged, counted and reported in the
    /// heartbeat; the loop goes on.
    pub fn report_error(&mut self, err: &anyhow::Error) {
        self.shell.report_error(err);
    }
    pub fn set_state(&mut self, state: RoleState) {
        self.shell.state = state;
    }
    pub fn snake(&self) -> u16 {
        self.shell.args.snake
    }
    pub fn now_ns(&self) -> u64 {
        now_ns()
    }
    /// Whether `sub` may have messages on this pass: in event mode, false while its listener has
    /// not fired since the last pass, so a relay for hundreds of snakes drains only the topics
    /// that woke it. Always true in poll mode, for a subscriber without a listener, and on the
    /// heartbeat's pass once every 100 ms (history handed to a late joiner comes without a
    /// notification).
    pub fn has_news<M: Message>(&self, sub: &Sub<M>) -> bool {
        let s = &*self.shell;
        self.sweep
            || sub
                .wake_index()
                .is_none_or(|k| s.fired_at.get(k).is_none_or(|&p| p == s.passes))
    }

    /// Asks for the next pass no later than `at` (sooner than the tick), e.g. the next send time
    /// of a schedule.
    pub fn wake_at(&mut self, at: Instant) {
        self.wake = Some(self.wake.map_or(at, |w| w.min(at)));
    }
}

impl Shell {
    /// Creates the node `<role>.<implementation>.<snake>` in the prefix of `args` and the heartbeat
    /// publisher.
    pub fn new(role: &str, implementation: &str, args: &CommonArgs) -> Result<Self, OpenError> {
        let node_name = format!("{role}.{implementation}.{}", args.snake);
        let node = open_node(&args.prefix, &node_name)?;
        let counters = Rc::new(Counters::default());
        let heartbeat = Pub::new(
            &node,
            args.snake,
            args.wait == WaitMode::Event,
            Rc::clone(&counters),
        )?;
        Ok(Self {
            node,
            args: args.clone(),
            role: role.to_owned(),
            implementation: implementation.to_owned(),
            heartbeat,
            counters,
            listeners: Vec::new(),
            started: Instant::now(),
            state: RoleState::Starting,
            errors: 0,
            last_error: String::new(),
            tick: HEARTBEAT_PERIOD,
            stop_requested: false,
            refresh: RefCell::new(Vec::new()),
            fired_at: Vec::new(),
            passes: 0,
        })
    }

    /// A flag raised by `signal` (e.g. `libc::SIGUSR1`), for a role's own signals (fault
    /// injection, reload). iceoryx2 installs its handlers for every non-fatal signal on its
    /// first signal check and would replace one registered earlier, so that check is made here
    /// first; a SIGINT/SIGTERM it finds stops [`Shell::run`] at once.
    pub fn signal_flag(&mut self, signal: i32) -> Result<Arc<AtomicBool>> {
        if terminated(self.node.wait(Duration::ZERO)) {
            self.stop_requested = true;
        }
        let flag = Arc::new(AtomicBool::new(false));
        signal_hook::flag::register(signal, Arc::clone(&flag))
            .with_context(|| format!("installing a handler for signal {signal}"))?;
        Ok(flag)
    }

    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }
    pub fn args(&self) -> &CommonArgs {
        &self.args
    }

    /// The step runs at least this often even without messages (default 100 ms).
    pub fn set_tick(&mut self, tick: Duration) {
        self.tick = tick.min(HEARTBEAT_PERIOD);
    }

    pub fn publisher<M: Message>(&self) -> Result<Pub<M>, OpenError> {
        self.publisher_for(self.args.snake)
    }

    pub fn publisher_for<M: Message>(&self, snake: u16) -> Result<Pub<M>, OpenError> {
        let p = Pub::new(
            &self.node,
            snake,
            self.args.wait == WaitMode::Event,
            Rc::clone(&self.counters),
        )?;
        self.refresh.borrow_mut().push(p.refresher());
        Ok(p)
    }

    pub fn subscriber<M: Message>(&mut self) -> Result<Sub<M>, OpenError> {
        self.subscriber_for(self.args.snake)
    }

    /// A subscriber whose arrivals wake the loop in event mode.
    pub fn subscriber_for<M: Message>(&mut self, snake: u16) -> Result<Sub<M>, OpenError> {
        let (mut sub, listener) = Sub::with_listener(
            &self.node,
            snake,
            self.args.wait == WaitMode::Event,
            Rc::clone(&self.counters),
        )?;
        if let Some(l) = listener {
            sub.set_wake_index(self.listeners.len());
            self.listeners.push(l);
        }
        Ok(sub)
    }

    fn report_error(&mut self, err: &anyhow::Error) {
        self.errors += 1;
        self.last_error = format!("{err:#}");
        tracing::warn!(role = %self.role, error = %self.last_error, "recoverable error");
    }

    fn publish_heartbeat(&mut self) -> Result<()> {
        // Late subscribers get the history of quiet publishers within a heartbeat period.
        self.refresh.borrow_mut().retain(|r| r());
        let mut hb = Heartbeat::zeroed();
        hb.role = FixedStr::new_marked(&self.role);
        hb.implementation = FixedStr::new_marked(&self.implementation);
        hb.pid = std::process::id();
        hb.state = self.state as u8;
        hb.uptime_ns = self.started.elapsed().as_nanos() as u64;
        hb.msgs_in = self.counters.msgs_in.get();
        hb.msgs_out = self.counters.msgs_out.get();
        hb.errors = self.errors;
        hb.last_error = FixedStr::new_marked(&self.last_error);
        self.heartbeat.send(hb)?;
        if self.state == RoleState::Ready {
            // WATCHDOG=1 is a no-op outside systemd, like READY=1.
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
        }
        Ok(())
    }

    /// Runs `step` until SIGINT/SIGTERM or `Flow::Stop`. The step is called after every wake-up
    /// (message, tick or heartbeat) and must drain its subscribers. An `Err` from the step ends the
    /// process (the supervisor restarts it); report bad input with [`Ctx::report_error`] instead.
    pub fn run<F>(mut self, mut step: F) -> Result<()>
    where
        F: FnMut(&mut Ctx<'_>) -> Result<Flow>,
    {
        self.state = RoleState::Ready;
        self.publish_heartbeat()?;
        let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
        tracing::info!(role = %self.role, implementation = %self.implementation,
            snake = self.args.snake, prefix = %self.args.prefix, wait = self.args.wait.as_str(), "ready");
        let mut next_hb = Instant::now() + HEARTBEAT_PERIOD;
        let result = match self.args.wait {
            _ if self.stop_requested => Ok(()),
            WaitMode::Poll => self.run_poll(&mut step, &mut next_hb),
            WaitMode::Event => self.run_event(&mut step, &mut next_hb),
        };
        self.state = RoleState::Stopping;
        let _ = self.publish_heartbeat();
        let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
        tracing::info!(role = %self.role, "stopped");
        result
    }

    /// One pass of the step, then the heartbeat if due. Returns the flow and the deadline of
    /// the next pass.
    fn pass<F>(&mut self, step: &mut F, next_hb: &mut Instant) -> Result<(Flow, Instant)>
    where
        F: FnMut(&mut Ctx<'_>) -> Result<Flow>,
    {
        let now = Instant::now();
        let sweep = self.args.wait == WaitMode::Poll || self.passes == 0 || now >= *next_hb;
        let mut ctx = Ctx {
            shell: self,
            now,
            wake: None,
            sweep,
        };
        let flow = step(&mut ctx)?;
        let wake = ctx.wake;
        if now >= *next_hb {
            self.publish_heartbeat()?;
            *next_hb = now + HEARTBEAT_PERIOD;
        }
        let deadline = (*next_hb).min(now + self.tick);
        Ok((flow, wake.map_or(deadline, |w| w.min(deadline))))
    }

    fn run_poll<F>(&mut self, step: &mut F, next_hb: &mut Instant) -> Result<()>
    where
        F: FnMut(&mut Ctx<'_>) -> Result<Flow>,
    {
        let interval = self.args.poll_interval();
        let mut next_signal_check = Instant::now();
        loop {
            let (flow, deadline) = self.pass(step, next_hb)?;
            if flow == Flow::Stop {
                return Ok(());
            }
            if interval.is_zero() {
                // Spinning: look for signals once a millisecond, not on every pass.
                let now = Instant::now();
                if now >= next_signal_check {
                    if terminated(self.node.wait(Duration::ZERO)) {
                        return Ok(());
                    }
                    next_signal_check = now + Duration::from_millis(1);
                }
                std::hint::spin_loop();
            } else {
                // A wake-up asked for (a send time) sooner than the poll interval is kept.
                let sleep = interval.min(deadline.saturating_duration_since(Instant::now()));
                if terminated(self.node.wait(sleep)) {
                    return Ok(());
                }
            }
        }
    }

    fn run_event<F>(&mut self, step: &mut F, next_hb: &mut Instant) -> Result<()>
    where
        F: FnMut(&mut Ctx<'_>) -> Result<Flow>,
    {
        let listeners = std::mem::take(&mut self.listeners);
        let waitset = WaitSetBuilder::new()
            .create::<ipc::Service>()
            .map_err(|e| anyhow!("creating the WaitSet: {e:?}"))?;
        // The WaitSet's own timeout is whole milliseconds (epoll), rounded up: a source due in
        // 0.3 ms would send 0.7 ms late. A timerfd armed to the nanosecond wakes it on time.
        let timer = WakeTimer::new()?;
        let _timer_guard = waitset
            .attach_notification(&timer)
            .map_err(|e| anyhow!("attaching the wake timer to the WaitSet: {e:?}"))?;
        let attached = Attached::new(&waitset, &listeners)?;
        self.fired_at = vec![0; listeners.len()];
        let mut fired = Vec::new();
        loop {
            let (flow, deadline) = self.pass(step, next_hb)?;
            if flow == Flow::Stop {
                return Ok(());
            }
            timer.arm(deadline.saturating_duration_since(Instant::now()))?;
            fired.clear();
            let res = waitset
                .wait_and_process_once(|id| {
                    fired.push(id);
                    CallbackProgression::Continue
                })
                .map_err(|e| anyhow!("waiting on the WaitSet: {e:?}"))?;
            // The WaitSet is level-triggered: consume the notifications or it wakes at once again.
            // (The timer needs no read: arming it again resets its expiry count.)
            self.passes += 1;
            for id in &fired {
                if let Some(k) = attached.listener(id) {
                    let _ = listeners[k].try_wait(|_| {});
                    self.fired_at[k] = self.passes;
                }
            }
            // An `Interrupt` is any other signal (a fault-injection SIGUSR1, a SIGCHLD): go on;
            // a SIGINT/SIGTERM behind it is seen by the next wait, which checks first.
            if res == WaitSetRunResult::TerminationRequest {
                return Ok(());
            }
        }
    }
}

/// A non-blocking CLOCK_MONOTONIC timerfd, the WaitSet's nanosecond alarm clock.
#[derive(Debug)]
struct WakeTimer {
    fd: FileDescriptor,
}

impl WakeTimer {
    fn new() -> Result<Self> {
        // SAFETY: plain syscall; the descriptor is owned (and closed) by `FileDescriptor`.
        let raw = unsafe {
            libc::timerfd_create(
                libc::CLOCK_MONOTONIC,
                libc::TFD_NONBLOCK | libc::TFD_CLOEXEC,
            )
        };
        let fd = FileDescriptor::new(raw)
            .ok_or_else(|| anyhow!("timerfd_create: {}", std::io::Error::last_os_error()))?;
        Ok(Self { fd })
    }

    /// Fires once, `after` from now (at once for zero).
    fn arm(&self, after: Duration) -> Result<()> {
        // A zero it_value disarms: the earliest expiry is 1 ns.
        let after = after.max(Duration::from_nanos(1));
        let spec = libc::itimerspec {
            it_interval: libc::timespec {
                tv_sec: 0,
                tv_nsec: 0,
            },
            it_value: libc::timespec {
                tv_sec: after.as_secs() as libc::time_t,
                tv_nsec: after.subsec_nanos() as libc::c_long,
            },
        };
        // SAFETY: our descriptor; `spec` outlives the call; the old value is not asked for.
        let rc = unsafe { libc::timerfd_settime(self.raw(), 0, &spec, std::ptr::null_mut()) };
        if rc != 0 {
            return Err(anyhow!(
                "timerfd_settime: {}",
                std::io::Error::last_os_error()
            ));
        }
        Ok(())
    }

    fn raw(&self) -> i32 {
        // SAFETY: the handle is only passed to syscalls while `self` owns it.
        unsafe { self.fd.native_handle() }
    }
}

impl FileDescriptorBased for WakeTimer {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.fd
    }
}

impl SynchronousMultiplexing for WakeTimer {}

/// Only SIGINT/SIGTERM end the loop. iceoryx2 reports any other signal that cuts a sleep short
/// as `Interrupt`, and checks for a termination request before every sleep.
fn terminated(r: Result<(), NodeWaitFailure>) -> bool {
    matches!(r, Err(NodeWaitFailure::TerminationRequest))
}
