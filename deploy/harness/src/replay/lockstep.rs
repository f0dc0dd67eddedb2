//! The waits of a replay through live roles: for their ports, and for their outputs.

use super::Live;
use anyhow::{Result, bail};
use srs_runtime::msgs::TopicName;
use srs_runtime::{Tap, live_publishers};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The live outputs of the replaced roles.
pub(super) struct Taps {
    pub taps: Vec<Box<dyn Tap>>,
    pub got: BTreeMap<TopicName, Vec<Vec<u8>>>,
}

impl Taps {
    pub fn drain(&mut self) -> Result<()> {
        for t in &mut self.taps {
            let v = self.got.entry(t.name()).or_default();
            t.drain(&mut |b, _| v.push(b.to_vec()))?;
        }
        Ok(())
    }
    fn count(&self, n: &TopicName) -> usize {
        self.got.get(n).map_or(0, Vec::len)
    }
}

/// Waits until every replaced output service has a publisher (the live roles opened their
/// ports: their subscribers come first), then a little for their first wait.
pub(super) fn wait_ready(
    node: &iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    held: &[TopicName],
    live: &Live,
    timeout: Duration,
    stop: &AtomicBool,
) -> Result<()> {
    let end = Instant::now() + timeout;
    loop {
        let mut ready = true;
        for n in held {
            ready &= live_publishers(node, *n)? > 0;
        }
        if ready {
            std::thread::sleep(Duration::from_millis(200));
            return Ok(());
        }
        if live.finished() {
            bail!("the launcher of the replaced roles stopped before they were up");
        }
        if stop.load(Ordering::Relaxed) {
            return Ok(());
        }
        if Instant::now() > end {
            let names: Vec<String> = held.iter().map(|n| n.service_name()).collect();
            bail!(
                "the replaced roles did not open {} within {:.0} s",
                names.join(", "),
                timeout.as_secs_f64()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits until the live outputs reach `expected` less what is `missing`; on a stall (no new
/// output for `stall`) adds the shortfall to `missing` and says what was short.
pub(super) fn wait_outputs(
    taps: &mut Taps,
    expected: &BTreeMap<TopicName, usize>,
    missing: &mut BTreeMap<TopicName, usize>,
    stall: Duration,
    stop: &AtomicBool,
) -> Result<Option<String>> {
    let short = |taps: &Taps, missing: &BTreeMap<TopicName, usize>| {
        expected
            .iter()
            .filter_map(|(n, &e)| {
                let want = e.saturating_sub(missing.get(n).copied().unwrap_or(0));
                let have = taps.count(n);
                (have < want).then_some((*n, have, want))
            })
            .collect::<Vec<_>>()
    };
    let mut last_change = Instant::now();
    let mut seen: usize = taps.got.values().map(Vec::len).sum();
    loop {
        taps.drain()?;
        let s = short(taps, missing);
        if s.is_empty() || stop.load(Ordering::Relaxed) {
            return Ok(None);
        }
        let now_seen: usize = taps.got.values().map(Vec::len).sum();
        if now_seen != seen {
            seen = now_seen;
            last_change = Instant::now();
        }
        if last_change.elapsed() > stall {
            let text: Vec<String> = s
                .iter()
                .map(|(n, have, want)| {
                    *missing.entry(*n).or_default() += want - have;
                    format!(
                        "{}: {have} of {want} outputs after {:.1} s",
                        n.service_name(),
                        stall.as_secs_f64()
                    )
                })
                .collect();
            return Ok(Some(text.join(", ")));
        }
        std::thread::sleep(Duration::from_micros(50));
    }
}
