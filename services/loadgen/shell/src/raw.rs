//! `raw-pub` and `raw-sub`: the baseline, plain iceoryx2 publish-subscribe between two
//! processes with nothing of the runtime in between, in the same wait mode, with the topics' QoS
//! and the same payload size, so the runtime's cost per hop can be given as a ratio to it.
//!
//! The payload is a slice of `MaybeUninit<u8>` with the stamps in a user header: the publisher
//! writes only the header and the 8-byte tail into the loaned sample and the subscriber reads
//! them in place, so nothing is copied whatever the size (what zero copy promises).

use anyhow::{Context, Result, anyhow, bail};
use iceoryx2::node::NodeWaitFailure;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::waitset::WaitSetRunResult;
use srs_loadgen::report::{Load, RawPubReport, RawSubReport, Received, Sent};
use srs_loadgen::{Percentiles, Schedule, SeqTracker, histogram, record, self_usage};
use srs_runtime::msgs::{Topic, type_name_of};
use srs_runtime::{CommonArgs, WaitMode, iox_config, now_ns};
use std::collections::HashMap;
use std::mem::MaybeUninit;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Stamps of a raw sample.
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("srs::loadgen::RawHeader/v1")]
pub struct RawHeader {
    pub seq: u64,
    /// Intended send time, CLOCK_MONOTONIC ns.
    pub intended_ns: u64,
    /// Publish time, CLOCK_MONOTONIC ns.
    pub sent_ns: u64,
}

/// A byte that need not be initialised: only header and tail are written.
type Byte = MaybeUninit<u8>;
type Service = PubSubFactory<ipc::Service, [Byte], RawHeader>;
type RawPublisher = Publisher<ipc::Service, [Byte], RawHeader>;

const HEADER_BYTES: usize = core::mem::size_of::<RawHeader>();
/// After the last sample the publisher keeps its ports this long, for the subscriber to drain.
const LINGER: Duration = Duration::from_millis(300);

/// Slice length that makes a raw sample `payload` bytes of user data, header included.
pub fn slice_len(payload: usize) -> Result<usize> {
    if payload < HEADER_BYTES + 8 {
        bail!(
            "raw payload of {payload} bytes: at least {} (stamps and tail)",
            HEADER_BYTES + 8
        );
    }
    Ok(payload - HEADER_BYTES)
}

fn name(k: u64) -> Result<ServiceName> {
    let n = format!("loadgen/raw/{k}");
    ServiceName::new(&n).map_err(|e| anyhow!("bad service name {n:?}: {e:?}"))
}

fn event_name(k: u64) -> Result<ServiceName> {
    let n = format!("loadgen/raw/{k}/event");
    ServiceName::new(&n).map_err(|e| anyhow!("bad service name {n:?}: {e:?}"))
}

fn node(common: &CommonArgs, name: &str) -> Result<Node<ipc::Service>> {
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| anyhow!("{e:?}"))?)
        .config(&iox_config(&common.prefix)?)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("{e:?}"))
        .with_context(|| format!("creating node {name} in prefix {:?}", common.prefix))
}

/// The telemetry topic's QoS, so the baseline pays for the same buffers.
fn open(node: &Node<ipc::Service>, k: u64) -> Result<Service> {
    let q = Topic::Telemetry.qos();
    node.service_builder(&name(k)?)
        .publish_subscribe::<[Byte]>()
        .user_header::<RawHeader>()
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .subscriber_max_buffer_size(q.subscriber_buffer)
        .history_size(q.history)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| anyhow!("{e:?}"))
        .with_context(|| format!("opening raw service loadgen/raw/{k}"))
}

fn open_event(
    node: &Node<ipc::Service>,
    k: u64,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>> {
    let q = Topic::Telemetry.qos();
    node.service_builder(&event_name(k)?)
        .event()
        .max_notifiers(q.max_publishers)
        .max_listeners(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .open_or_create()
        .map_err(|e| anyhow!("{e:?}"))
        .with_context(|| format!("opening raw event service loadgen/raw/{k}/event"))
}

fn terminated(r: Result<(), NodeWaitFailure>) -> bool {
    matches!(r, Err(NodeWaitFailure::TerminationRequest))
}

#[derive(Debug, Clone)]
pub struct RawPubOpts {
    pub services: u64,
    pub rate: f64,
    pub duration: f64,
    pub payload: usize,
    pub spread: bool,
    pub peer_timeout: f64,
    pub report: Option<PathBuf>,
}

/// Publishes on `services` raw services at `rate` each, paced the way iceoryx2's own examples
/// pace a publisher: `node.wait` (nanosleep) until the next sample is due.
pub fn raw_pub(common: &CommonArgs, o: &RawPubOpts) -> Result<()> {
    let len = slice_len(o.payload)?;
    if o.services == 0 {
        bail!("--services must be at least 1");
    }
    if !(o.duration.is_finite() && o.duration > 0.0) {
        bail!("--duration {}: must be positive", o.duration);
    }
    let count = ((o.duration * o.rate).round() as u64).max(1);
    Schedule::new(0, o.rate).map_err(anyhow::Error::msg)?;
    let node = node(common, "loadgen.raw-pub")?;
    let event = common.wait == WaitMode::Event;
    let mut services = Vec::new();
    let mut ports: Vec<(RawPublisher, Option<Notifier<ipc::Service>>)> = Vec::new();
    for k in 0..o.services {
        let svc = open(&node, k)?;
        let publisher = svc
            .publisher_builder()
            .initial_max_slice_len(len)
            .create()
            .map_err(|e| anyhow!("creating a raw publisher on loadgen/raw/{k}: {e:?}"))?;
        let notifier = if event {
            Some(
                open_event(&node, k)?
                    .notifier_builder()
                    .create()
                    .map_err(|e| anyhow!("creating a raw notifier: {e:?}"))?,
            )
        } else {
            None
        };
        ports.push((publisher, notifier));
        services.push(svc);
    }
    // The subscriber first, or the first samples go nowhere.
    let since = Instant::now();
    while let Some(k) = services
        .iter()
        .position(|s| s.dynamic_config().number_of_subscribers() == 0)
    {
        if since.elapsed().as_secs_f64() > o.peer_timeout {
            bail!(
                "no subscriber on loadgen/raw/{k} after {} s (is raw-sub running in prefix {:?}?)",
                o.peer_timeout,
                common.prefix
            );
        }
        if terminated(node.wait(Duration::from_millis(10))) {
            bail!("interrupted while waiting for the subscriber");
        }
    }
    let start_ns = now_ns() + 20_000_000;
    let mut scheds = (0..o.services)
        .map(|k| {
            let s = Schedule::new(start_ns, o.rate)
                .map_err(anyhow::Error::msg)?
                .with_limit(count);
            Ok(if o.spread { s.spread(k, o.services) } else { s })
        })
        .collect::<Result<Vec<_>>>()?;
    let end_ns = scheds.iter().filter_map(|s| s.last_ns()).max().unwrap_or(0);
    let mut seq = vec![0u64; ports.len()];
    let mut lag = histogram();
    let interval = common.poll_interval();
    let mut next_signal_check = Instant::now();
    'run: loop {
        let now = now_ns();
        for (k, s) in scheds.iter_mut().enumerate() {
            for due in s.due(now) {
                let (publisher, notifier) = &ports[k];
                let t = now_ns();
                let mut sample = publisher
                    .loan_slice_uninit(len)
                    .map_err(|e| anyhow!("loaning a raw sample: {e:?}"))?;
                seq[k] += 1;
                *sample.user_header_mut() = RawHeader {
                    seq: seq[k],
                    intended_ns: due,
                    sent_ns: t,
                };
                let payload = sample.payload_mut();
                let n = payload.len();
                for (dst, b) in payload[n - 8..].iter_mut().zip(due.to_le_bytes()) {
                    dst.write(MaybeUninit::new(b));
                }
                // SAFETY: the elements are `MaybeUninit<u8>`, valid whatever their content.
                let sample = unsafe { sample.assume_init() };
                sample
                    .send()
                    .map_err(|e| anyhow!("sending a raw sample: {e:?}"))?;
                if let Some(n) = notifier {
                    n.notify().map_err(|e| anyhow!("notifying: {e:?}"))?;
                }
                record(&mut lag, due, t);
            }
        }
        let Some(next) = scheds
            .iter()
            .filter(|s| !s.done())
            .map(|s| s.next_due())
            .min()
        else {
            break;
        };
        let wait = if event {
            Duration::from_nanos(next.saturating_sub(now_ns()))
        } else {
            interval
        };
        if wait.is_zero() {
            let now = Instant::now();
            if now >= next_signal_check {
                if terminated(node.wait(Duration::ZERO)) {
                    break 'run;
                }
                next_signal_check = now + Duration::from_millis(1);
            }
            std::hint::spin_loop();
        } else if terminated(node.wait(wait)) {
            break 'run;
        }
    }
    let _ = node.wait(LINGER);
    crate::write_report(
        &o.report,
        &RawPubReport {
            load: Load {
                streams: o.services,
                rate_hz: o.rate,
                payload_bytes: HEADER_BYTES + len,
                payload_type: format!(
                    "[{}; {len}] + {}",
                    type_name_of::<Byte>(),
                    type_name_of::<RawHeader>()
                ),
                wait: common.wait.as_str().to_owned(),
                poll_interval_us: common.poll_interval_us,
                spread: o.spread,
                start_ns,
                end_ns,
            },
            sent: seq
                .iter()
                .enumerate()
                .map(|(k, &s)| Sent {
                    topic: format!("loadgen/raw/{k}"),
                    sent: s,
                })
                .collect(),
            send_lag: Percentiles::of(&lag),
            usage: self_usage(),
        },
    )
}

#[derive(Debug, Clone)]
pub struct RawSubOpts {
    pub services: u64,
    pub payload: usize,
    pub report: Option<PathBuf>,
}

struct Stream {
    sub: Subscriber<ipc::Service, [Byte], RawHeader>,
    seq: SeqTracker,
    corrupt: u64,
}

struct Hists {
    hop: hdrhistogram::Histogram<u64>,
    transport: hdrhistogram::Histogram<u64>,
}

fn drain(s: &mut Stream, h: &mut Hists) -> Result<()> {
    while let Some(sample) = s
        .sub
        .receive()
        .map_err(|e| anyhow!("receiving a raw sample: {e:?}"))?
    {
        let now = now_ns();
        let hd = *sample.user_header();
        record(&mut h.hop, hd.intended_ns, now);
        record(&mut h.transport, hd.sent_ns, now);
        s.seq.see(hd.seq);
        let p = sample.payload();
        let mut tail = [0u8; 8];
        for (dst, b) in tail.iter_mut().zip(&p[p.len().saturating_sub(8)..]) {
            // SAFETY: raw-pub writes the last 8 bytes of every sample before sending it.
            *dst = unsafe { b.assume_init() };
        }
        if p.len() < 8 || u64::from_le_bytes(tail) != hd.intended_ns {
            s.corrupt += 1;
        }
    }
    Ok(())
}

/// Receives from `services` raw services until SIGINT/SIGTERM, then reports.
pub fn raw_sub(common: &CommonArgs, o: &RawSubOpts) -> Result<()> {
    slice_len(o.payload)?;
    if o.services == 0 {
        bail!("--services must be at least 1");
    }
    let node = node(common, "loadgen.raw-sub")?;
    let event = common.wait == WaitMode::Event;
    let mut streams = Vec::new();
    let mut listeners: Vec<Listener<ipc::Service>> = Vec::new();
    let mut _services = Vec::new();
    for k in 0..o.services {
        let svc = open(&node, k)?;
        streams.push(Stream {
            sub: svc
                .subscriber_builder()
                .create()
                .map_err(|e| anyhow!("creating a raw subscriber: {e:?}"))?,
            seq: SeqTracker::default(),
            corrupt: 0,
        });
        if event {
            listeners.push(
                open_event(&node, k)?
                    .listener_builder()
                    .create()
                    .map_err(|e| anyhow!("creating a raw listener: {e:?}"))?,
            );
        }
        _services.push(svc);
    }
    let mut h = Hists {
        hop: histogram(),
        transport: histogram(),
    };
    if event {
        let waitset = WaitSetBuilder::new()
            .create::<ipc::Service>()
            .map_err(|e| anyhow!("creating the WaitSet: {e:?}"))?;
        let guards = listeners
            .iter()
            .map(|l| {
                waitset
                    .attach_notification(l)
                    .map_err(|e| anyhow!("attaching a listener: {e:?}"))
            })
            .collect::<Result<Vec<_>>>()?;
        // Only the streams that signalled are looked at: O(events), not O(streams).
        let index: HashMap<WaitSetAttachmentId<ipc::Service>, usize> = guards
            .iter()
            .enumerate()
            .map(|(k, g)| (WaitSetAttachmentId::from_guard(g), k))
            .collect();
        let mut failure = None;
        loop {
            let res = waitset
                .wait_and_process_once_with_timeout(
                    |id| {
                        if let Some(&k) = index.get(&id) {
                            let _ = listeners[k].try_wait(|_| {});
                            if let Err(e) = drain(&mut streams[k], &mut h) {
                                failure = Some(e);
                                return CallbackProgression::Stop;
                            }
                        }
                        CallbackProgression::Continue
                    },
                    Duration::from_millis(100),
                )
                .map_err(|e| anyhow!("waiting on the WaitSet: {e:?}"))?;
            if let Some(e) = failure.take() {
                return Err(e);
            }
            if res == WaitSetRunResult::TerminationRequest {
                break;
            }
        }
    } else {
        let interval = common.poll_interval();
        let mut next_signal_check = Instant::now();
        loop {
            for s in streams.iter_mut() {
                drain(s, &mut h)?;
            }
            if interval.is_zero() {
                let now = Instant::now();
                if now >= next_signal_check {
                    if terminated(node.wait(Duration::ZERO)) {
                        break;
                    }
                    next_signal_check = now + Duration::from_millis(1);
                }
                std::hint::spin_loop();
            } else if terminated(node.wait(interval)) {
                break;
            }
        }
    }
    // What arrived between the last pass and the signal.
    for s in streams.iter_mut() {
        drain(s, &mut h)?;
    }
    crate::write_report(
        &o.report,
        &RawSubReport {
            wait: common.wait.as_str().to_owned(),
            received: streams
                .iter()
                .enumerate()
                .map(|(k, s)| Received {
                    topic: format!("loadgen/raw/{k}"),
                    received: s.seq.received,
                    lost: s.seq.lost,
                    duplicated: s.seq.duplicated,
                    out_of_order: s.seq.out_of_order,
                    publishers: u64::from(s.seq.received > 0),
                    corrupt: s.corrupt,
                })
                .collect(),
            hop: Percentiles::of(&h.hop),
            hop_transport: Percentiles::of(&h.transport),
            usage: self_usage(),
        },
    )
}
