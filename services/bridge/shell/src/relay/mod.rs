//! The data plane: two relay threads beside the shell loop, and the thread that opens the Zenoh
//! session.
//!
//! iceoryx2 ports stay on the thread that made them, and Zenoh delivers on its own threads, so
//! each direction runs on a thread of its own with its own iceoryx2 node: `outbound` sleeps in an
//! iceoryx2 WaitSet on the events of the topics that leave and puts each sample on Zenoh at once;
//! `inbound` sleeps on a channel that Zenoh's callbacks feed and publishes each sample into
//! iceoryx2 at once. Neither waits for the shell's tick, so the bridge adds no polling delay. The
//! shell loop keeps the control plane: heartbeat and state, errors, and `srs ps`.
//!
//! The Zenoh session is opened on a thread too: opening can wait (a client for its router), and
//! the bridge must stay up and report meanwhile. A bridge that exited over a network outage would
//! count towards the supervisor's restart limit, whose safe state stops the snake.

pub mod inbound;
pub mod iox;
pub mod outbound;

use anyhow::{Result, anyhow};
use srs_bridge::Plan;
use srs_bridge::status::Status;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, MutexGuard, OnceLock, mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// How often a relay thread looks up from waiting (stop flag, session, connection refresh).
pub const SLICE: Duration = Duration::from_millis(100);
/// The same recoverable error is reported (heartbeat, log) at most this often.
const REPORT_EVERY: Duration = Duration::from_secs(5);

/// What the shell loop and the relay threads share.
pub struct Shared {
    pub plan: Plan,
    pub prefix: String,
    status: Mutex<Status>,
    pub session: OnceLock<zenoh::Session>,
    stop: AtomicBool,
    errors: mpsc::Sender<String>,
}

impl Shared {
    pub fn new(plan: Plan, prefix: String, errors: mpsc::Sender<String>) -> Self {
        let status = Mutex::new(Status::new(&plan, srs_runtime::now_ns()));
        Self {
            plan,
            prefix,
            status,
            session: OnceLock::new(),
            stop: AtomicBool::new(false),
            errors,
        }
    }

    pub fn status(&self) -> MutexGuard<'_, Status> {
        // A relay that panicked holding the lock leaves counters that are still worth reading.
        self.status.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Hands a recoverable error to the shell loop (heartbeat, log).
    pub fn report(&self, msg: String) {
        let _ = self.errors.send(msg);
    }

    pub fn stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
    }

    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// Lets one report per key through every [`REPORT_EVERY`], counting the ones held back.
#[derive(Default)]
pub struct Gate {
    last: HashMap<String, (Instant, u64)>,
}

impl Gate {
    /// `Some(held back since the last one)` when this report may go out now.
    pub fn pass(&mut self, key: &str, now: Instant) -> Option<u64> {
        match self.last.get_mut(key) {
            Some((t, held)) if now.duration_since(*t) < REPORT_EVERY => {
                *held += 1;
                None
            }
            Some((t, held)) => {
                let n = *held;
                *t = now;
                *held = 0;
                Some(n)
            }
            None => {
                self.last.insert(key.to_owned(), (now, 0));
                Some(0)
            }
        }
    }

    /// Reports `msg` through `shared` unless one for `key` went out recently.
    pub fn report(&mut self, shared: &Shared, key: &str, msg: String) {
        if let Some(held) = self.pass(key, Instant::now()) {
            if held > 0 {
                shared.report(format!("{msg} (and {held} more like it)"));
            } else {
                shared.report(msg);
            }
        }
    }
}

/// Starts a relay thread and waits until it has made its ports (or failed to).
pub fn spawn(
    name: &str,
    f: impl FnOnce(mpsc::SyncSender<Result<(), String>>) -> Result<()> + Send + 'static,
) -> Result<JoinHandle<Result<()>>> {
    let (tx, rx) = mpsc::sync_channel(1);
    let handle = std::thread::Builder::new()
        .name(name.to_owned())
        .spawn(move || f(tx))
        .map_err(|e| anyhow!("starting thread {name}: {e}"))?;
    match rx.recv_timeout(Duration::from_secs(30)) {
        Ok(Ok(())) => Ok(handle),
        Ok(Err(e)) => {
            let _ = handle.join();
            Err(anyhow!("{name}: {e}"))
        }
        Err(_) => match handle.join() {
            Ok(Err(e)) => Err(e.context(format!("{name} failed while starting"))),
            Ok(Ok(())) => Err(anyhow!("{name} ended while starting")),
            Err(_) => Err(anyhow!("{name} panicked while starting")),
        },
    }
}

/// Opens the Zenoh session, retrying every few seconds while it fails (a listen port in use, no
/// router), until it is open or the bridge stops.
pub fn open_session(shared: &Shared) {
    let mut attempt = 0u32;
    while !shared.stopping() {
        attempt += 1;
        let cfg = shared.plan.zenoh_config().to_string();
        let result = zenoh::Config::from_json5(&cfg)
            // Not the configuration itself in the message: it holds the password.
            .map_err(|e| anyhow!("the Zenoh configuration is invalid: {e}"))
            .and_then(|c| zenoh::open(c).wait().map_err(|e| anyhow!("{e}")));
        match result {
            Ok(session) => {
                let zid = session.zid().to_string();
                tracing::info!(station = %shared.plan.station, zid = %zid, mode = shared.plan.mode.as_str(),
                    listen = ?shared.plan.listen, connect = ?shared.plan.connect, "Zenoh session open");
                {
                    let mut st = shared.status();
                    st.session.open = true;
                    st.session.zid = zid;
                    st.session.error = None;
                }
                if shared.session.set(session).is_err() {
                    tracing::warn!("a Zenoh session was already set");
                }
                return;
            }
            Err(e) => {
                let msg = format!("opening the Zenoh session (attempt {attempt}): {e:#}");
                shared.status().session.error = Some(msg.clone());
                shared.report(msg);
                let until = Instant::now() + Duration::from_secs(3);
                while Instant::now() < until && !shared.stopping() {
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gate_holds_back_repeats() {
        let mut g = Gate::default();
        let t0 = Instant::now();
        assert_eq!(g.pass("k", t0), Some(0));
        assert_eq!(g.pass("k", t0 + Duration::from_secs(1)), None);
        assert_eq!(g.pass("k", t0 + Duration::from_secs(2)), None);
        assert_eq!(g.pass("other", t0 + Duration::from_secs(2)), Some(0));
        assert_eq!(
            g.pass("k", t0 + REPORT_EVERY + Duration::from_secs(1)),
            Some(2)
        );
    }
}
