//! The process shell: node, heartbeat, readiness, signals and the receive loop.

use crate::args::{CommonArgs, LogFormat, WaitMode};
use crate::clock::now_ns;
use crate::ports::{Counters, Pub, Refresh, Sub, iox_config};
use anyhow::{Context, Result, anyhow};
use iceoryx2::node::NodeWaitFailure;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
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
}

/// What the step closure sees of the shell on each pass.
pub struct Ctx<'a> {
    shell: &'a mut Shell,
    /// When this pass started.
    pub now: Instant,
    wake: Option<Instant>,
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
    /// Asks for the next pass no later than `at` (sooner than the tick), e.g. the next send time
    /// of a schedule.
    pub fn wake_at(&mut self, at: Instant) {
        self.wake = Some(self.wake.map_or(at, |w| w.min(at)));
    }
}

impl Shell {
    /// Creates the node `<role>-<snake>` in the prefix of `args` and the heartbeat publisher.
    pub fn new(role: &str, implementation: &str, args: &CommonArgs) -> Result<Self> {
        let cfg = iox_config(&args.prefix)?;
        let node_name = format!("{role}.{implementation}.{}", args.snake);
        let node = NodeBuilder::new()
            .name(
                &NodeName::new(&node_name)
                    .map_err(|e| anyhow!("bad node name {node_name:?}: {e:?}"))?,
            )
            .config(&cfg)
            .create::<ipc::Service>()
            .map_err(|e| anyhow!("{e:?}"))
            .with_context(|| {
                format!(
                    "creating iceoryx2 node {node_name} in prefix {:?}",
                    args.prefix
                )
            })?;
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

    pub fn publisher<M: Message>(&self) -> Result<Pub<M>> {
        self.publisher_for(self.args.snake)
    }

    pub fn publisher_for<M: Message>(&self, snake: u16) -> Result<Pub<M>> {
        let p = Pub::new(
            &self.node,
            snake,
            self.args.wait == WaitMode::Event,
            Rc::clone(&self.counters),
        )?;
        self.refresh.borrow_mut().push(p.refresher());
        Ok(p)
    }

    pub fn subscriber<M: Message>(&mut self) -> Result<Sub<M>> {
        self.subscriber_for(self.args.snake)
    }

    /// A subscriber whose arrivals wake the loop in event mode.
    pub fn subscriber_for<M: Message>(&mut self, snake: u16) -> Result<Sub<M>> {
        let (sub, listener) = Sub::with_listener(
            &self.node,
            snake,
            self.args.wait == WaitMode::Event,
            Rc::clone(&self.counters),
        )?;
        self.listeners.extend(listener);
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
        let mut ctx = Ctx {
            shell: self,
            now,
            wake: None,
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
            if self.pass(step, next_hb)?.0 == Flow::Stop {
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
            } else if terminated(self.node.wait(interval)) {
                return Ok(());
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
        let _guards = listeners
            .iter()
            .map(|l| {
                waitset
                    .attach_notification(l)
                    .map_err(|e| anyhow!("attaching a listener to the WaitSet: {e:?}"))
            })
            .collect::<Result<Vec<_>>>()?;
        loop {
            let (flow, deadline) = self.pass(step, next_hb)?;
            if flow == Flow::Stop {
                return Ok(());
            }
            let timeout = deadline.saturating_duration_since(Instant::now());
            let drain = |_id: WaitSetAttachmentId<ipc::Service>| CallbackProgression::Continue;
            let res = if listeners.is_empty() {
                // Nothing to listen to (a pure source): sleep, still answering signals.
                if terminated(self.node.wait(timeout)) {
                    WaitSetRunResult::TerminationRequest
                } else {
                    WaitSetRunResult::AllEventsHandled
                }
            } else {
                waitset
                    .wait_and_process_once_with_timeout(drain, timeout)
                    .map_err(|e| anyhow!("waiting on the WaitSet: {e:?}"))?
            };
            // The WaitSet is level-triggered: consume the notifications or it wakes at once again.
            for l in &listeners {
                let _ = l.try_wait(|_| {});
            }
            // An `Interrupt` is any other signal (a fault-injection SIGUSR1, a SIGCHLD): go on;
            // a SIGINT/SIGTERM behind it is seen by the next wait, which checks first.
            if res == WaitSetRunResult::TerminationRequest {
                return Ok(());
            }
        }
    }
}

/// Only SIGINT/SIGTERM end the loop. iceoryx2 reports any other signal that cuts a sleep short
/// as `Interrupt`, and checks for a termination request before every sleep.
fn terminated(r: Result<(), NodeWaitFailure>) -> bool {
    matches!(r, Err(NodeWaitFailure::TerminationRequest))
}
