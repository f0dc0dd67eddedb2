//! Local iceoryx2 → Zenoh: one subscriber per outgoing route, each sample put on its key with
//! its envelope as soon as its event arrives.
//!
//! Samples a bridge published (its port is named `bridge:in:…`) are skipped by their iceoryx2
//! origin, so nothing that came in ever goes out again. The last sample of a topic with history
//! (world, plan request, path, command) is kept and served to Zenoh queries: a station that
//! (re)connects asks for it, as a late iceoryx2 subscriber gets a publisher's history.

use super::{Gate, SLICE, Shared, iox};
use anyhow::{Result, anyhow};
use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::waitset::WaitSetRunResult;
use srs_bridge::envelope::bytes_of;
use srs_bridge::keys::{Direction, out_port_name, parse_port_name};
use srs_bridge::{Envelope, Layout, OutRoute, with_topic_type};
use srs_runtime::msgs::{Message, Topic};
use srs_runtime::{Attached, WaitMode, open_pubsub};
use std::collections::HashMap;
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::handlers::FifoChannelHandler;
use zenoh::key_expr::KeyExpr;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::query::{Query, Queryable};

/// The last sample of a topic with history, for queries.
struct Cached {
    key: KeyExpr<'static>,
    payload: Vec<u8>,
    attachment: Vec<u8>,
    encoding: Encoding,
}

struct Cx<'a> {
    shared: &'a Shared,
    cache: &'a mut HashMap<usize, Cached>,
    gate: &'a mut Gate,
}

trait OutPort {
    /// Puts every waiting sample on Zenoh (or drops it while there is no session yet).
    fn drain(&mut self, cx: &mut Cx<'_>) -> Result<()>;
    fn declare(&mut self, session: &zenoh::Session) -> Result<()>;
}

/// Zenoh QoS per topic: never block (a cut link must not stall the other topics; what matters
/// for late joiners is recovered by the history query), control first.
fn zenoh_qos(topic: Topic) -> Priority {
    match topic {
        Topic::Command | Topic::Steering => Priority::RealTime,
        Topic::Telemetry | Topic::Mocap | Topic::State => Priority::InteractiveHigh,
        _ => Priority::DataHigh,
    }
}

struct TypedOut<M: Message> {
    idx: usize,
    route: OutRoute,
    service: PubSubFactory<ipc::Service, M, ()>,
    sub: Subscriber<ipc::Service, M, ()>,
    zpub: Option<zenoh::pubsub::Publisher<'static>>,
    /// Whether a publisher (by iceoryx2 id) is a bridge's.
    bridged: HashMap<u128, bool>,
    layout: Layout<'static>,
}

impl<M: Message> TypedOut<M> {
    fn new(
        node: &Node<ipc::Service>,
        idx: usize,
        route: &OutRoute,
        station: &str,
        listen: bool,
    ) -> Result<(Self, Option<Listener<ipc::Service>>)> {
        let service = open_pubsub::<M>(node, route.snake)?;
        let sub = service
            .subscriber_builder()
            .buffer_size(route.topic.qos().subscriber_buffer)
            .name(&iox::port_name(&out_port_name(station))?)
            .create()
            .map_err(|e| {
                anyhow!(
                    "creating a subscriber on {}: {e:?}",
                    route.topic.service_name(route.snake)
                )
            })?;
        let listener = if listen {
            Some(
                iox::event(node, route.topic, route.snake)?
                    .listener_builder()
                    .create()
                    .map_err(|e| {
                        anyhow!(
                            "creating a listener on {}: {e:?}",
                            route.topic.event_name(route.snake)
                        )
                    })?,
            )
        } else {
            None
        };
        Ok((
            Self {
                idx,
                route: route.clone(),
                service,
                sub,
                zpub: None,
                bridged: HashMap::new(),
                layout: Layout::of::<M>(),
            },
            listener,
        ))
    }

    /// Whether the sample's publisher is a bridge's (found by its port name).
    fn is_bridged(&mut self, origin: UniquePublisherId) -> bool {
        let id = origin.value();
        if let Some(&b) = self.bridged.get(&id) {
            return b;
        }
        let mut found = None;
        self.service.dynamic_config().list_publishers(|d| {
            if d.publisher_id == origin {
                found = Some(matches!(
                    parse_port_name(d.publisher_name.as_str()),
                    Some((Direction::In, _))
                ));
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        // A publisher gone already is not remembered either way.
        let b = found.unwrap_or(false);
        if found.is_some() {
            if self.bridged.len() > 1024 {
                self.bridged.clear();
            }
            self.bridged.insert(id, b);
        }
        b
    }

    fn encoding(&self) -> Encoding {
        Encoding::APPLICATION_OCTET_STREAM.with_schema(self.layout.type_name)
    }
}

impl<M: Message> OutPort for TypedOut<M> {
    fn declare(&mut self, session: &zenoh::Session) -> Result<()> {
        let p = session
            .declare_publisher(self.route.key.clone())
            .encoding(self.encoding())
            .congestion_control(CongestionControl::Drop)
            .priority(zenoh_qos(self.route.topic))
            // Not express: Zenoh batches only under back-pressure, so a burst (every snake's
            // sample at once) shares batches instead of overflowing its two-batch queue,
            // and a lone sample still leaves at once.
            .wait()
            .map_err(|e| anyhow!("declaring the Zenoh publisher {}: {e}", self.route.key))?;
        self.zpub = Some(p);
        Ok(())
    }

    fn drain(&mut self, cx: &mut Cx<'_>) -> Result<()> {
        while let Some(sample) = self.sub.receive().map_err(|e| {
            anyhow!(
                "receiving on {}: {e:?}",
                self.route.topic.service_name(self.route.snake)
            )
        })? {
            let origin = sample.origin();
            if self.is_bridged(origin) {
                cx.shared.status().out[self.idx].1.skipped += 1;
                continue;
            }
            let payload = bytes_of(sample.payload()).to_vec();
            drop(sample);
            let attachment = Envelope::new(&cx.shared.plan.station, self.layout, origin.value())
                .encode()
                .map_err(|e| anyhow!("envelope for {}: {e}", self.route.key))?;
            if self.route.topic.qos().history > 0 {
                cx.cache.insert(
                    self.idx,
                    Cached {
                        key: KeyExpr::new(self.route.key.clone())
                            .map_err(|e| anyhow!("key {}: {e}", self.route.key))?,
                        payload: payload.clone(),
                        attachment: attachment.clone(),
                        encoding: self.encoding(),
                    },
                );
            }
            let Some(p) = &self.zpub else {
                // No session yet: counted, not reported (the bridge is degraded meanwhile).
                cx.shared.status().out[self.idx].1.failed += 1;
                continue;
            };
            let sent = p.put(payload).attachment(attachment).wait();
            let mut st = cx.shared.status();
            match sent {
                Ok(()) => st.out[self.idx].1.samples += 1,
                Err(e) => {
                    st.out[self.idx].1.failed += 1;
                    drop(st);
                    let msg = format!("putting {}: {e}; sample dropped", self.route.key);
                    cx.gate.report(cx.shared, &self.route.key, msg);
                }
            }
        }
        Ok(())
    }
}

/// Answers history queries from the cache: every cached key the query's key expression covers.
fn answer(q: &Query, cache: &HashMap<usize, Cached>) -> Result<usize> {
    let mut n = 0;
    for c in cache.values() {
        if c.key.intersects(q.key_expr()) {
            q.reply(c.key.clone(), c.payload.clone())
                .attachment(c.attachment.clone())
                .encoding(c.encoding.clone())
                .wait()
                .map_err(|e| anyhow!("answering a history query for {}: {e}", c.key))?;
            n += 1;
        }
    }
    Ok(n)
}

/// The outbound relay thread; `ready` gets the outcome of making its ports.
pub fn run(
    shared: Arc<Shared>,
    wait: WaitMode,
    poll_interval: Duration,
    ready: mpsc::SyncSender<Result<(), String>>,
) -> Result<()> {
    let made = (|| -> Result<_> {
        let node = iox::node(
            &shared.prefix,
            &format!("bridge-out.{}", shared.plan.station),
        )?;
        let mut ports: Vec<Box<dyn OutPort>> = Vec::new();
        let mut listeners = Vec::new();
        for (idx, route) in shared.plan.out.iter().enumerate() {
            let listen = wait == WaitMode::Event;
            let (port, listener): (Box<dyn OutPort>, _) = with_topic_type!(route.topic, M => {
                let (p, l) = TypedOut::<M>::new(&node, idx, route, &shared.plan.station, listen)?;
                (Box::new(p), l)
            });
            ports.push(port);
            listeners.extend(listener);
        }
        Ok((node, ports, listeners))
    })();
    let (_node, mut ports, listeners) = match made {
        Ok(v) => {
            let _ = ready.send(Ok(()));
            v
        }
        Err(e) => {
            let _ = ready.send(Err(format!("{e:#}")));
            return Err(e);
        }
    };
    let mut cache = HashMap::new();
    let mut gate = Gate::default();
    let mut queryable: Option<Queryable<FifoChannelHandler<Query>>> = None;
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("creating the WaitSet: {e:?}"))?;
    let attached = Attached::new(&waitset, &listeners)?;
    let mut next_sweep = Instant::now();
    while !shared.stopping() {
        if queryable.is_none()
            && let Some(session) = shared.session.get()
        {
            for p in &mut ports {
                p.declare(session)?;
            }
            let key = format!("srs/{}/**", shared.plan.station);
            queryable = Some(
                session
                    .declare_queryable(key.clone())
                    .wait()
                    .map_err(|e| anyhow!("declaring the Zenoh queryable {key}: {e}"))?,
            );
        }
        let mut cx = Cx {
            shared: &shared,
            cache: &mut cache,
            gate: &mut gate,
        };
        if wait == WaitMode::Poll || listeners.is_empty() {
            // Publishers in poll mode do not notify: look at every port each interval.
            for p in &mut ports {
                p.drain(&mut cx)?;
            }
            std::thread::sleep(if wait == WaitMode::Poll {
                poll_interval.max(Duration::from_micros(50))
            } else {
                SLICE
            });
        } else {
            let mut failure = None;
            let res = waitset
                .wait_and_process_once_with_timeout(
                    |id| {
                        if let Some(k) = attached.listener(&id) {
                            let _ = listeners[k].try_wait(|_| {});
                            if let Err(e) = ports[k].drain(&mut cx) {
                                failure = Some(e);
                                return CallbackProgression::Stop;
                            }
                        }
                        CallbackProgression::Continue
                    },
                    SLICE,
                )
                .map_err(|e| anyhow!("waiting on the WaitSet: {e:?}"))?;
            if let Some(e) = failure {
                return Err(e);
            }
            if res == WaitSetRunResult::TerminationRequest {
                // The shell loop sees the signal too and stops this thread.
                std::thread::sleep(Duration::from_millis(10));
            }
            // History handed to a new subscriber comes without an event: sweep now and then.
            if Instant::now() >= next_sweep {
                for p in &mut ports {
                    p.drain(&mut cx)?;
                }
                next_sweep = Instant::now() + SLICE;
            }
        }
        if let Some(q) = &queryable {
            while let Ok(Some(query)) = q.try_recv() {
                if let Err(e) = answer(&query, &cache) {
                    gate.report(&shared, "history query", format!("{e:#}"));
                }
            }
        }
    }
    Ok(())
}
