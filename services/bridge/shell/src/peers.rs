//! Peers that Zenoh refused, made visible.
//!
//! Zenoh tells the application nothing when it refuses an incoming link (a TLS handshake with
//! no certificate or one of another CA, plain TCP on a TLS port, a missing or wrong password):
//! it only logs it, at `warn` (TLS) or `debug` (the session handshake). This module installs the
//! process's tracing subscriber with, beside the usual formatted log, a layer that takes those
//! events from Zenoh's link and transport code and queues them; the shell loop counts them in
//! the bridge's status and reports them in its heartbeat, so that `srs ps` shows them.

use srs_runtime::LogFormat;
use std::collections::VecDeque;
use std::sync::Mutex;
use tracing::field::{Field, Visit};
use tracing::{Event, Level, Metadata, Subscriber};
use tracing_subscriber::Layer;
use tracing_subscriber::filter::{EnvFilter, FilterFn};
use tracing_subscriber::layer::{Context, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;

/// Refusals not yet taken by the shell loop (the oldest are dropped past this many).
const QUEUE: usize = 64;

static REFUSED: Mutex<VecDeque<String>> = Mutex::new(VecDeque::new());

/// Where Zenoh logs a refused or failed link, and from which level on.
fn watched(meta: &Metadata<'_>) -> bool {
    let t = meta.target();
    let l = *meta.level();
    (t.starts_with("zenoh_link_tls") && l <= Level::WARN)
        || (t == "zenoh_transport::unicast::establishment::accept" && l <= Level::DEBUG)
}

/// A watched event that is no refusal (the success notes logged at the same level).
fn benign(msg: &str) -> bool {
    msg.starts_with("New transport link") || msg.starts_with("Accepted TLS connection")
}

/// Zenoh's TLS accept loop appends a hint meant for file-limit errors to every error, and its
/// errors end in ` at <source file>:<line>.`: both go.
fn tidy(msg: &str) -> String {
    let mut t = msg.trim_end_matches(". Hint: increase the system open file limit.");
    if let Some(i) = t.rfind(" at /")
        && t[i..].ends_with('.')
        && t[i..].contains(".rs:")
    {
        t = &t[..i];
    }
    t.to_owned()
}

struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        }
    }
    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.0 = value.to_owned();
        }
    }
}

struct Capture;

impl<S: Subscriber> Layer<S> for Capture {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let mut m = Message(String::new());
        event.record(&mut m);
        if m.0.is_empty() || benign(&m.0) {
            return;
        }
        let text = tidy(&m.0);
        let mut q = REFUSED.lock().unwrap_or_else(|p| p.into_inner());
        if q.len() == QUEUE {
            q.pop_front();
        }
        q.push_back(text);
    }
}

/// The refusals logged since the last call, oldest first.
pub fn take() -> Vec<String> {
    REFUSED
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .drain(..)
        .collect()
}

/// Installs the subscriber: the log as every role writes it (RUST_LOG, default `info`), and the
/// capture of Zenoh's refusals whatever RUST_LOG says.
pub fn init_tracing(format: LogFormat) {
    // Zenoh logs its whole configuration, password included, at debug when a session opens:
    // that target stays at info whatever RUST_LOG asks.
    let filter = || {
        EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| EnvFilter::new("info"))
            .add_directive(
                "zenoh::api::session=info"
                    .parse()
                    .expect("a valid directive"),
            )
    };
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let fmt = tracing_subscriber::fmt::layer()
        .with_ansi(ansi)
        .with_writer(std::io::stderr);
    let log: Box<dyn Layer<_> + Send + Sync> = match format {
        LogFormat::Text => Box::new(fmt.with_filter(filter())),
        LogFormat::Json => Box::new(fmt.json().with_filter(filter())),
    };
    let _ = tracing_subscriber::registry()
        .with(log)
        .with(Capture.with_filter(FilterFn::new(watched)))
        .try_init();
    // The rest of what every role sets up (iceoryx2's log level); its subscriber stays unused.
    srs_runtime::init_tracing(format);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_lose_zenoh_source_locations_and_hints() {
        assert_eq!(
            tidy(
                "UsrPwd extension - Recv OpenSyn. Invalid password. at /root/.cargo/registry/src/x/zenoh-transport-1.10.2/src/unicast/establishment/ext/auth/usrpwd.rs:424."
            ),
            "UsrPwd extension - Recv OpenSyn. Invalid password."
        );
        assert_eq!(
            tidy(
                "invalid peer certificate: BadSignature. Hint: increase the system open file limit."
            ),
            "invalid peer certificate: BadSignature"
        );
        assert_eq!(tidy("plain"), "plain");
    }
}
