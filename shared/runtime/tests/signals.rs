//! A role's own signals (SIGUSR1/2 for fault injection) reach its flag and do not end the
//! receive loop; iceoryx2 would otherwise take them over, or end the loop on the interrupted
//! sleep. Each wait mode, in its own prefix.

use srs_runtime::msgs::Telemetry;
mod common;

use common::PrefixGuard;
use srs_runtime::{CommonArgs, Flow, Shell, WaitMode};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

fn signal_reaches_the_role(wait: WaitMode, tag: &str, subscribe: bool) {
    let guard = PrefixGuard::new(&format!("signals_{tag}"));
    let args = CommonArgs {
        prefix: guard.0.clone(),
        wait,
        ..CommonArgs::default()
    };
    let mut shell = Shell::new("test", tag, &args).unwrap();
    shell.set_tick(Duration::from_millis(5));
    // With a subscriber the event loop sleeps in a WaitSet, without one in the node's wait.
    let _sub = subscribe.then(|| shell.subscriber::<Telemetry>().unwrap());
    let flag = shell.signal_flag(libc::SIGUSR1).unwrap();
    // Sent to the loop's thread while it sleeps, so the sleep is what the signal cuts short.
    // SAFETY: pthread_self has no preconditions.
    let me = unsafe { libc::pthread_self() } as usize;
    let sender = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(30));
        // SAFETY: signalling a live thread of this process (the loop runs for ≥ 30 ms more)
        // with a signal this process handles.
        unsafe { libc::pthread_kill(me as libc::pthread_t, libc::SIGUSR1) };
    });
    let start = Instant::now();
    let mut passes_after = 0;
    shell
        .run(|ctx| {
            if flag.load(Ordering::Relaxed) {
                passes_after += 1;
            }
            ctx.wake_at(ctx.now + Duration::from_millis(5));
            let done = passes_after >= 3 || start.elapsed() > Duration::from_secs(5);
            Ok(if done { Flow::Stop } else { Flow::Continue })
        })
        .unwrap();
    sender.join().unwrap();
    assert!(
        passes_after >= 3,
        "{tag}: the flag was seen on {passes_after} passes after the signal"
    );
}

/// One test for the three loops, one after the other: signal-hook raises every flag registered
/// for a signal, so loops run side by side would see each other's.
#[test]
fn every_loop_survives_a_role_signal() {
    signal_reaches_the_role(WaitMode::Poll, "poll", false);
    signal_reaches_the_role(WaitMode::Event, "event", true);
    signal_reaches_the_role(WaitMode::Event, "source", false);
}
