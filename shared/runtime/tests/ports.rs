//! The zero-copy ports and the event loop's wake-ups, each test in its own prefix.

use srs_runtime::msgs::Telemetry;
mod common;

use common::PrefixGuard;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use srs_runtime::msgs::Message;
use srs_runtime::{CommonArgs, Flow, IoxOpenError, OpenError, Shell, WaitMode, open_pubsub};
use std::time::{Duration, Instant};

/// The test's arguments, and the guard that cleans its prefix up after the shell is gone.
fn args(tag: &str, wait: WaitMode) -> (PrefixGuard, CommonArgs) {
    let guard = PrefixGuard::new(&format!("ports_{tag}"));
    let args = CommonArgs {
        prefix: guard.0.clone(),
        wait,
        ..CommonArgs::default()
    };
    (guard, args)
}

#[test]
fn a_message_written_in_place_is_read_in_place() {
    let (_guard, a) = args("inplace", WaitMode::Poll);
    let mut shell = Shell::new("test", "inplace", &a).unwrap();
    let mut sub = shell.subscriber::<Telemetry>().unwrap();
    let mut publ = shell.publisher::<Telemetry>().unwrap();
    publ.send_in_place(|t| {
        t.n_modules = 4;
        t.angle[0] = 0.5;
        t.header.origin_ns = 123;
    })
    .unwrap();
    // Without an origin of its own the message is its own origin, as with `send`.
    publ.send_in_place(|t| t.n_modules = 2).unwrap();
    let first = sub.recv_ref().unwrap().expect("the first message");
    assert_eq!((first.n_modules, first.angle[0]), (4, 0.5));
    assert_eq!((first.header.seq, first.header.origin_ns), (1, 123));
    drop(first);
    let second = sub.recv_ref().unwrap().expect("the second message");
    assert_eq!((second.n_modules, second.header.seq), (2, 2));
    assert_eq!(second.header.origin_ns, second.header.stamp_ns);
    drop(second);
    assert!(sub.recv_ref().unwrap().is_none());
    let s = sub.stats();
    assert_eq!((s.received, s.lost, s.publishers), (2, 0, 1));
    drop((sub, publ, shell));
}

/// Asked-for wake-ups come no earlier than asked (the timer cannot fire early), and once they
/// stop, neither the timer nor a consumed notification keeps the level-triggered WaitSet awake.
#[test]
fn the_event_loop_wakes_when_asked_and_otherwise_sleeps() {
    let (_guard, a) = args("wake", WaitMode::Event);
    let mut shell = Shell::new("test", "wake", &a).unwrap();
    let _sub = shell.subscriber::<Telemetry>().unwrap();
    let mut publ = shell.publisher::<Telemetry>().unwrap();
    let start = Instant::now();
    let mut asked: Option<Instant> = None;
    let (mut early, mut timed, mut idle_passes) = (0, 0, 0);
    let mut sent = false;
    shell
        .run(|ctx| {
            let t = ctx.now.duration_since(start);
            if let Some(at) = asked.take() {
                if ctx.now < at {
                    early += 1;
                }
                timed += 1;
            }
            if timed < 20 {
                // 1.5 ms: a millisecond-rounding timeout would come at 2 ms, this one on time.
                let at = ctx.now + Duration::from_micros(1500);
                asked = Some(at);
                ctx.wake_at(at);
            } else if !sent {
                // One notification for the loop to consume; then only the 100 ms tick is due.
                publ.send(Telemetry::new(0, 4)?)?;
                sent = true;
            } else {
                idle_passes += 1;
            }
            let done = idle_passes >= 3 || t > Duration::from_secs(10);
            Ok(if done { Flow::Stop } else { Flow::Continue })
        })
        .unwrap();
    let elapsed = start.elapsed();
    assert_eq!(early, 0, "a pass came before the time it asked for");
    assert_eq!(timed, 20);
    // Three idle passes are the notification's wake and two ticks (≥ 100 ms apart); a loop that
    // spun on an unconsumed event would have had them all at once.
    assert!(
        elapsed >= Duration::from_millis(150),
        "idle passes came at once: {elapsed:?}"
    );
}

/// In event mode a pass tells which subscribers woke it; in poll mode every one may have news.
#[test]
fn a_pass_knows_which_subscribers_woke_it() {
    for wait in [WaitMode::Event, WaitMode::Poll] {
        let (_guard, a) = args(&format!("news_{}", wait.as_str()), wait);
        let mut shell = Shell::new("test", "news", &a).unwrap();
        let mut quiet = shell.subscriber_for::<Telemetry>(0).unwrap();
        let mut busy = shell.subscriber_for::<Telemetry>(1).unwrap();
        let mut publ = shell.publisher_for::<Telemetry>(1).unwrap();
        let mut passes = 0;
        let mut seen = None;
        shell
            .run(|ctx| {
                passes += 1;
                if passes == 1 {
                    publ.send(Telemetry::new(1, 4)?)?;
                    return Ok(Flow::Continue);
                }
                let news = (ctx.has_news(&quiet), ctx.has_news(&busy));
                let got = (quiet.recv()?.is_some(), busy.recv()?.is_some());
                seen = Some((news, got));
                Ok(Flow::Stop)
            })
            .unwrap();
        let (news, got) = seen.expect("a second pass");
        assert_eq!(got, (false, true), "{wait:?}");
        let want = if wait == WaitMode::Event {
            (false, true)
        } else {
            (true, true)
        };
        assert_eq!(news, want, "{wait:?}");
    }
}

/// Running out of file descriptors (about twenty per snake for a relay) is named in the error,
/// where iceoryx2 says only `InternalFailure` or `UnableToCreateServiceTag`. In a child process
/// (this test binary again), so the lowered limit reaches no other test.
#[test]
fn running_out_of_files_is_named() {
    const CHILD: &str = "SRS_RT_FD_CHILD";
    if let Ok(prefix) = std::env::var(CHILD) {
        let lim = libc::rlimit {
            rlim_cur: 128,
            rlim_max: 128,
        };
        // SAFETY: setrlimit reads the struct we own.
        assert_eq!(unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &lim) }, 0);
        let a = CommonArgs {
            prefix,
            wait: WaitMode::Event,
            ..CommonArgs::default()
        };
        let mut shell = Shell::new("test", "fd", &a).unwrap();
        let mut subs = Vec::new();
        for snake in 0..1000 {
            match shell.subscriber_for::<Telemetry>(snake) {
                Ok(s) => subs.push(s),
                Err(e) => {
                    let typed = matches!(e, OpenError::FileLimit { .. });
                    println!("CHILD ERROR: {e:#} [FileLimit: {typed}]");
                    return;
                }
            }
        }
        panic!("1000 subscribers within 128 files");
    }
    let guard = PrefixGuard::new("ports_fd");
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["running_out_of_files_is_named", "--exact", "--nocapture"])
        .env(CHILD, &guard.0)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .find(|l| l.starts_with("CHILD ERROR"))
        .unwrap_or_else(|| panic!("the child did not fail to open: {stdout}"));
    assert!(
        line.contains("`ulimit -n`") && line.contains("128"),
        "the limit is not named: {line}"
    );
    assert!(
        line.contains("[FileLimit: true]"),
        "not an OpenError::FileLimit: {line}"
    );
}

/// A service of the same name but another payload type is refused with iceoryx2's own error,
/// kept in the `OpenError` (not flattened into a string), and the message names the service.
#[test]
fn a_type_mismatch_is_a_typed_open_error() {
    let (_guard, a) = args("mismatch", WaitMode::Poll);
    let shell = Shell::new("test", "mismatch", &a).unwrap();
    let name = ServiceName::new(&Telemetry::TOPIC.service_name(0)).unwrap();
    let _other = shell
        .node()
        .service_builder(&name)
        .publish_subscribe::<u64>()
        .create()
        .unwrap();
    let err = match open_pubsub::<Telemetry>(shell.node(), 0) {
        Ok(_) => panic!("opened srs/0/telemetry as Telemetry over a u64 service"),
        Err(e) => e,
    };
    assert!(
        matches!(
            err.iceoryx_error(),
            Some(IoxOpenError::PubSub(
                PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                    PublishSubscribeOpenError::IncompatibleTypes
                )
            ))
        ),
        "{err:?}"
    );
    let text = err.to_string();
    assert!(
        text.contains("srs/0/telemetry") && text.contains("IncompatibleTypes"),
        "{text}"
    );
}
