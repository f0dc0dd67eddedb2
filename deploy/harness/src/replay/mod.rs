//! `srs replay`: publishes a recording's samples into a prefix with their recorded bytes and
//! headers, paced by log time; with `--replace`, holds back the recorded outputs of some roles
//! of a pipeline, runs those roles live on the recorded clock and taps what they publish, for
//! `--diff` (docs/recording.md, "Replay").
//!
//! At `--speed 0` with replaced roles the replay goes in lockstep: samples in log-time order,
//! and before each input, it waits (at most `stall`) until the live roles have published as
//! many outputs as the recording holds before that input. The live role then sees its inputs in
//! the order, and interleaved with its own outputs, as the recorded one did; a pure role gives
//! the recorded outputs.

mod lockstep;
mod roles;

use lockstep::{Taps, wait_outputs, wait_ready};

pub use roles::{Live, Replaced};

use anyhow::{Result, bail};
use srs_recorder::diff::{TopicDiff, diff};
use srs_recorder::replay::{
    Filter, Recording, Sample, add_to_seq, causal_order, due_after_ns, seq_of,
};
use srs_runtime::msgs::TopicName;
use srs_runtime::{RawPub, live_publishers, open_node, open_raw_pub, open_tap};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The pause after a replaced role published, before its next inputs go out (lockstep).
const SETTLE: Duration = Duration::from_millis(1);

/// The most samples of one service sent in one lockstep burst.
const BURST: usize = 4;

/// What to replay, where and how.
#[derive(Debug, Clone)]
pub struct Options {
    pub prefix: String,
    /// Times real time; 0: as fast as the live roles take them (lockstep).
    pub speed: f64,
    pub filter: Filter,
    pub looped: bool,
    /// The roles run live, and their pipeline.
    pub replace: Option<Replaced>,
    /// Fields the diff does not compare.
    pub diff_ignore: Vec<String>,
    /// Where the replaced roles' binaries are looked for first.
    pub bin_dirs: Vec<PathBuf>,
    /// The longest lockstep wait for a live output, and the wait for the last ones.
    pub stall: Duration,
    /// How long the replaced roles have to open their ports.
    pub ready_timeout: Duration,
}

/// A live producer already publishes a topic replay would publish.
#[derive(Debug, thiserror::Error)]
#[error(
    "refused: {service} already has {publishers} live publisher(s) in prefix {prefix:?}; replay \
     publishes it too. Replay into a fresh --prefix, stop that producer, or --replace its role"
)]
pub struct Refused {
    pub service: String,
    pub prefix: String,
    pub publishers: usize,
}

/// What a replay did.
#[derive(Debug, Clone, Default)]
pub struct Report {
    /// Samples published, over every pass.
    pub sent: u64,
    /// Recorded samples held back (the replaced roles' outputs), first pass.
    pub held: u64,
    pub passes: u32,
    /// Lockstep waits that timed out, said.
    pub stalls: Vec<String>,
    /// Per replaced topic, recorded against live (with `--replace`).
    pub diffs: Vec<TopicDiff>,
    pub interrupted: bool,
    pub seconds: f64,
    /// The replaced roles were running in the prefix already: replay used them.
    pub adopted: bool,
}

/// Replays `rec` as `o` says until done or `stop`; `progress(done, total)` now and then.
pub fn replay(
    rec: &Recording,
    o: &Options,
    stop: &AtomicBool,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Report> {
    let started = Instant::now();
    let selected = o.filter.select(rec);
    if selected.is_empty() {
        bail!("nothing to replay: no sample passes --start/--end/--topics/--snakes");
    }
    let held = |s: &Sample| o.replace.as_ref().is_some_and(|r| r.produces(&s.name));
    // With live roles, each recorded output right after the input it came from.
    let selected: Vec<&Sample> = if o.replace.is_some() {
        let input = |i: usize| {
            o.replace
                .as_ref()
                .is_some_and(|r| r.consumes(&selected[i].name))
        };
        causal_order(&selected, &|i| held(selected[i]), &input)
            .into_iter()
            .map(|i| selected[i])
            .collect()
    } else {
        selected
    };
    let mut out_names: Vec<TopicName> = selected.iter().map(|s| s.name).collect();
    out_names.sort();
    out_names.dedup();
    let (held_names, pub_names): (Vec<TopicName>, Vec<TopicName>) = out_names
        .into_iter()
        .partition(|n| o.replace.as_ref().is_some_and(|r| r.produces(n)));
    if let Some(r) = &o.replace {
        if held_names.is_empty() {
            let roles: Vec<&str> = r.roles.iter().map(|r| r.name.as_str()).collect();
            bail!(
                "--replace {}: the selection holds none of the topics they publish, so there is \
                 nothing to hold back or compare",
                roles.join(",")
            );
        }
        for f in &o.diff_ignore {
            let known = held_names.iter().any(|n| {
                srs_recorder::schema::def_of(n.topic)
                    .leaves()
                    .iter()
                    .any(|(p, _, _)| p == f)
            });
            if !known {
                bail!("--diff-ignore {f}: no such field in the replaced topics (e.g. pose.x)");
            }
        }
    }
    let node = open_node(&o.prefix, "srs-replay")?;
    // Refuse before publishing anything: a live producer of a topic replay sends would
    // interleave with it. The replaced roles' topics: when every one of them already has a live
    // producer, those are the replaced roles (adopted, not started); when only some do, refused.
    for n in &pub_names {
        refuse_if_produced(&node, n, &o.prefix)?;
    }
    let mut producing = 0;
    for n in &held_names {
        producing += usize::from(live_publishers(&node, *n)? > 0);
    }
    let adopt = !held_names.is_empty() && producing == held_names.len();
    if !adopt {
        for n in &held_names {
            refuse_if_produced(&node, n, &o.prefix)?;
        }
    }
    let mut taps = Taps {
        taps: held_names
            .iter()
            .map(|n| open_tap(&node, *n))
            .collect::<Result<_, _>>()?,
        got: BTreeMap::new(),
    };
    let mut pubs: BTreeMap<TopicName, Box<dyn RawPub>> = BTreeMap::new();
    for n in &pub_names {
        pubs.insert(*n, open_raw_pub(&node, *n)?);
    }
    let live = match &o.replace {
        Some(r) if !adopt => {
            let live = Live::start(r, &o.prefix, o.bin_dirs.clone())?;
            wait_ready(&node, &held_names, &live, o.ready_timeout, stop)?;
            Some(live)
        }
        _ => None,
    };
    let mut report = Report {
        held: selected.iter().filter(|s| held(s)).count() as u64,
        adopted: adopt,
        ..Report::default()
    };
    // Per service: how far each pass numbers on.
    let mut span: BTreeMap<TopicName, (u64, u64)> = BTreeMap::new();
    for s in &selected {
        let q = seq_of(s.name.topic, &s.bytes);
        let e = span.entry(s.name).or_insert((q, q));
        e.0 = e.0.min(q);
        e.1 = e.1.max(q);
    }
    let replacing = o.replace.is_some();
    let lockstep = o.speed == 0.0 && replacing;
    let total = selected.len() as u64;
    let first_log = selected.iter().map(|s| s.log_ns).min().unwrap_or(0);
    let mut expected: BTreeMap<TopicName, usize> = BTreeMap::new();
    // Outputs the live roles never gave (after a stall), so later waits do not stall again.
    let mut missing: BTreeMap<TopicName, usize> = BTreeMap::new();
    let mut pending: Vec<TopicName> = Vec::new();
    let mut burst: BTreeMap<TopicName, usize> = BTreeMap::new();
    let mut settled = 0usize;
    let mut done = 0u64;
    let mut last_progress = Instant::now();
    'passes: loop {
        let pass = u64::from(report.passes);
        let t0 = Instant::now();
        for (i, s) in selected.iter().enumerate() {
            if stop.load(Ordering::Relaxed) {
                report.interrupted = true;
                break 'passes;
            }
            if held(s) {
                if pass == 0 {
                    *expected.entry(s.name).or_default() += 1;
                }
                continue;
            }
            let step = lockstep && pass == 0;
            if step && pending.is_empty() {
                let waited = wait_outputs(&mut taps, &expected, &mut missing, o.stall, stop)?;
                if let Some(w) = waited {
                    let n = s.name.service_name();
                    report.stalls.push(format!("before input #{i} ({n}): {w}"));
                }
                let outputs: usize = expected.values().sum();
                if outputs > settled {
                    // The role has published; let it finish its pass and wait again.
                    settled = outputs;
                    std::thread::sleep(SETTLE);
                }
            } else if !step && let Some(due) = due_after_ns(first_log, s.log_ns, o.speed) {
                let at = t0 + Duration::from_nanos(due);
                while Instant::now() < at && !stop.load(Ordering::Relaxed) {
                    taps.drain()?;
                    let left = at.saturating_duration_since(Instant::now());
                    std::thread::sleep(left.min(Duration::from_millis(5)));
                }
            }
            let p = pubs
                .get_mut(&s.name)
                .expect("a publisher per published name");
            if pass == 0 {
                p.send_quiet(&s.bytes)?;
            } else {
                let (lo, hi) = span[&s.name];
                let mut b = s.bytes.clone();
                add_to_seq(s.name.topic, &mut b, pass * (hi - lo + 1));
                p.send_quiet(&b)?;
            }
            if !pending.contains(&s.name) {
                pending.push(s.name);
            }
            // In lockstep the inputs between two outputs go out together: sent, then notified,
            // so an event-mode role reads them in one pass, as the recorded role had them all
            // when it computed its next output. At most BURST per service: the subscriber's
            // buffer is small (8) and it keeps the newest (counted on the roles' inputs only).
            if o.replace.as_ref().is_some_and(|r| r.consumes(&s.name)) {
                *burst.entry(s.name).or_default() += 1;
            }
            let more = step
                && selected.get(i + 1).is_some_and(|n| !held(n))
                && burst.values().all(|&k| k < BURST);
            if !more {
                for n in pending.drain(..) {
                    pubs.get_mut(&n).expect("sent on it").notify()?;
                }
                if step && burst.values().any(|&k| k >= BURST) {
                    std::thread::sleep(SETTLE * 5);
                }
                burst.clear();
            }
            report.sent += 1;
            done += 1;
            taps.drain()?;
            if last_progress.elapsed() > Duration::from_millis(100) {
                progress(done, total);
                last_progress = Instant::now();
            }
        }
        report.passes += 1;
        if !o.looped {
            break;
        }
    }
    progress(done, total);
    if replacing && !report.interrupted {
        // The outputs of the last inputs.
        if let Some(w) = wait_outputs(&mut taps, &expected, &mut missing, o.stall, stop)? {
            report.stalls.push(format!("after the last input: {w}"));
        }
    }
    if let Some(live) = live {
        live.stop()?;
    }
    taps.drain()?;
    if o.replace.is_some() {
        let ignore: Vec<&str> = o.diff_ignore.iter().map(String::as_str).collect();
        for n in &held_names {
            let recorded: Vec<(f64, &[u8])> = selected
                .iter()
                .filter(|s| s.name == *n)
                .map(|s| {
                    let t = s.log_ns.saturating_sub(rec.start_ns) as f64 * 1e-9;
                    (t, s.bytes.as_slice())
                })
                .collect();
            let got: Vec<&[u8]> = taps
                .got
                .get(n)
                .map(|v| v.iter().map(Vec::as_slice).collect())
                .unwrap_or_default();
            report
                .diffs
                .push(diff(n.topic, &n.service_name(), &recorded, &got, &ignore));
        }
    }
    report.seconds = started.elapsed().as_secs_f64();
    Ok(report)
}

fn refuse_if_produced(
    node: &iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    n: &TopicName,
    prefix: &str,
) -> Result<()> {
    let publishers = live_publishers(node, *n)?;
    if publishers > 0 {
        return Err(Refused {
            service: n.service_name(),
            prefix: prefix.to_owned(),
            publishers,
        }
        .into());
    }
    Ok(())
}

/// Checks the options against each other before anything runs.
pub fn check(o: &Options, diff: bool) -> Result<()> {
    if diff && o.replace.is_none() {
        bail!("--diff compares replaced roles' outputs: give --replace ROLE,… --pipeline FILE");
    }
    if diff && o.looped {
        bail!("--diff with --loop: the diff compares one pass; leave out --loop");
    }
    if !(o.speed.is_finite() && o.speed >= 0.0) {
        bail!("--speed must be 0 or a positive finite number");
    }
    Ok(())
}
