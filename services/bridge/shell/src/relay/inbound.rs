//! Zenoh → local iceoryx2: Zenoh's callbacks hand each sample over a channel to this thread,
//! which checks it (envelope, type and layout, station, snake, duplicates) and publishes the
//! payload bytes unchanged, so header seq and stamps arrive as they left the origin.
//!
//! Each remote publisher gets a local publisher of its own (named `bridge:in:<station>`): a
//! remote role that restarts starts its numbers afresh under a new id, and local subscribers
//! see a new publisher, as they would on its own host. The thread also holds this station's
//! liveliness token, follows the other stations' tokens, and when one appears (at start or
//! after a cut) asks it for the last sample of every topic with history that comes from it.

use super::{Gate, SLICE, Shared, iox};
use anyhow::{Result, anyhow};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use srs_bridge::dedup::Owners;
use srs_bridge::envelope::from_bytes;
use srs_bridge::keys::{
    STATION_TOKENS, in_port_name, parse_data_key, station_of_token, station_token,
};
use srs_bridge::{Dedup, InRoute, Layout, SourceKey, Verdict, admit, with_topic_type};
use srs_runtime::msgs::Message;
use srs_runtime::{now_ns, open_pubsub};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::sample::{Locality, SampleKind};

/// A remote station keeps a snake's topic while it sent within this time (see [`Owners`]).
const OWNER_HOLD: Duration = Duration::from_secs(2);
/// Local publishers of a route other than the newest are retired after this much silence.
const RETIRE_AFTER: Duration = Duration::from_secs(2);
/// Sources silent this long are forgotten by the duplicate filter.
const FORGET_AFTER: Duration = Duration::from_secs(600);

/// What Zenoh's callbacks hand to the thread.
pub enum InMsg {
    Sample {
        route: usize,
        key: String,
        payload: Vec<u8>,
        attachment: Option<Vec<u8>>,
    },
    Station {
        key: String,
        alive: bool,
    },
}

trait InPort {
    fn layout(&self) -> Layout<'static>;
    /// Publishes `payload` (checked to be this port's type) as sent by `publisher` at `station`.
    fn publish(
        &mut self,
        station: &str,
        publisher: u128,
        payload: &[u8],
        now: Instant,
    ) -> Result<()>;
    /// Hands history to new local subscribers; retires publishers of sources gone quiet.
    fn refresh(&mut self, now: Instant);
}

struct LocalPub<M: Message> {
    station: String,
    publisher: u128,
    port: Publisher<ipc::Service, M, ()>,
    last: Instant,
}

struct TypedIn<M: Message> {
    route: InRoute,
    service: PubSubFactory<ipc::Service, M, ()>,
    notifier: Notifier<ipc::Service>,
    pubs: Vec<LocalPub<M>>,
}

impl<M: Message> TypedIn<M> {
    fn new(node: &Node<ipc::Service>, route: &InRoute) -> Result<Self> {
        let service = open_pubsub::<M>(node, route.snake)?;
        let notifier = iox::event(node, route.topic, route.snake)?
            .notifier_builder()
            .create()
            .map_err(|e| {
                anyhow!(
                    "creating a notifier on {}: {e:?}",
                    route.topic.event_name(route.snake)
                )
            })?;
        Ok(Self {
            route: route.clone(),
            service,
            notifier,
            pubs: Vec::new(),
        })
    }

    fn create(&mut self, station: &str) -> Result<Publisher<ipc::Service, M, ()>> {
        let name = iox::port_name(&in_port_name(station))?;
        match self.service.publisher_builder().name(&name).create() {
            Ok(p) => Ok(p),
            Err(first) if !self.pubs.is_empty() => {
                // The service's publisher slots are taken: give up the least recently used.
                let lru = (0..self.pubs.len())
                    .min_by_key(|&i| self.pubs[i].last)
                    .expect("not empty");
                self.pubs.remove(lru);
                self.service.publisher_builder().name(&name).create().map_err(|e| {
                    anyhow!(
                        "creating a publisher on {} for station {station}: {e:?} (before retiring one: {first:?})",
                        self.route.topic.service_name(self.route.snake)
                    )
                })
            }
            Err(e) => Err(anyhow!(
                "creating a publisher on {} for station {station}: {e:?} (is a local role publishing this topic too?)",
                self.route.topic.service_name(self.route.snake)
            )),
        }
    }
}

impl<M: Message> InPort for TypedIn<M> {
    fn layout(&self) -> Layout<'static> {
        Layout::of::<M>()
    }

    fn publish(
        &mut self,
        station: &str,
        publisher: u128,
        payload: &[u8],
        now: Instant,
    ) -> Result<()> {
        let msg: M = from_bytes(payload)
            .ok_or_else(|| anyhow!("{} bytes are no {}", payload.len(), self.layout()))?;
        let i = match self
            .pubs
            .iter()
            .position(|p| p.publisher == publisher && p.station == station)
        {
            Some(i) => i,
            None => {
                let port = self.create(station)?;
                tracing::info!(topic = %self.route.topic.service_name(self.route.snake), station,
                    publisher = format!("{publisher:032x}"), "bridging a new remote publisher");
                self.pubs.push(LocalPub {
                    station: station.to_owned(),
                    publisher,
                    port,
                    last: now,
                });
                self.pubs.len() - 1
            }
        };
        let p = &mut self.pubs[i];
        p.port.send_copy(msg).map_err(|e| {
            anyhow!(
                "publishing on {}: {e:?}",
                self.route.topic.service_name(self.route.snake)
            )
        })?;
        p.last = now;
        self.notifier.notify().map_err(|e| {
            anyhow!(
                "notifying {}: {e:?}",
                self.route.topic.event_name(self.route.snake)
            )
        })?;
        Ok(())
    }

    fn refresh(&mut self, now: Instant) {
        for p in &self.pubs {
            let _ = p.port.update_connections();
        }
        if self.pubs.len() > 1 {
            let newest = self.pubs.iter().map(|p| p.last).max().expect("not empty");
            self.pubs
                .retain(|p| p.last == newest || now.duration_since(p.last) < RETIRE_AFTER);
        }
    }
}

/// What this thread keeps declared on Zenoh.
struct Declared {
    _token: zenoh::liveliness::LivelinessToken,
    _stations: zenoh::pubsub::Subscriber<()>,
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
}

fn declare(
    session: &zenoh::Session,
    shared: &Shared,
    tx: &mpsc::Sender<InMsg>,
) -> Result<Declared> {
    let own = &shared.plan.station;
    let token = session
        .liveliness()
        .declare_token(station_token(own))
        .wait()
        .map_err(|e| anyhow!("declaring the liveliness token of station {own}: {e}"))?;
    let t = tx.clone();
    let stations = session
        .liveliness()
        .declare_subscriber(STATION_TOKENS)
        .history(true)
        .callback(move |s| {
            let _ = t.send(InMsg::Station {
                key: s.key_expr().as_str().to_owned(),
                alive: s.kind() == SampleKind::Put,
            });
        })
        .wait()
        .map_err(|e| anyhow!("following the stations' liveliness tokens: {e}"))?;
    let mut subs = Vec::new();
    for (route, r) in shared.plan.inbound.iter().enumerate() {
        let t = tx.clone();
        subs.push(
            session
                .declare_subscriber(r.key.clone())
                // Our own puts never come back to us.
                .allowed_origin(Locality::Remote)
                .callback(move |s| {
                    let _ = t.send(InMsg::Sample {
                        route,
                        key: s.key_expr().as_str().to_owned(),
                        payload: s.payload().to_bytes().into_owned(),
                        attachment: s.attachment().map(|a| a.to_bytes().into_owned()),
                    });
                })
                .wait()
                .map_err(|e| anyhow!("subscribing to {}: {e}", r.key))?,
        );
    }
    Ok(Declared {
        _token: token,
        _stations: stations,
        _subs: subs,
    })
}

/// Asks `station` for the last sample of every topic with history that this bridge takes from
/// it; the answers come through the channel like live samples (and duplicates are dropped).
fn query_history(
    session: &zenoh::Session,
    shared: &Shared,
    station: &str,
    tx: &mpsc::Sender<InMsg>,
) -> Result<()> {
    for (route, r) in shared.plan.inbound.iter().enumerate() {
        if r.topic.qos().history == 0 || !r.from.matches(station) {
            continue;
        }
        let t = tx.clone();
        let key = r.key_at(station);
        session
            .get(key.clone())
            .timeout(Duration::from_secs(5))
            .callback(move |reply| {
                if let Ok(s) = reply.result() {
                    let _ = t.send(InMsg::Sample {
                        route,
                        key: s.key_expr().as_str().to_owned(),
                        payload: s.payload().to_bytes().into_owned(),
                        attachment: s.attachment().map(|a| a.to_bytes().into_owned()),
                    });
                }
            })
            .wait()
            .map_err(|e| anyhow!("asking station {station} for {key}: {e}"))?;
    }
    Ok(())
}

struct State {
    dedup: Dedup,
    owners: Owners,
    gate: Gate,
}

fn on_sample(
    shared: &Shared,
    ports: &mut [Box<dyn InPort>],
    st: &mut State,
    route: usize,
    key: &str,
    payload: &[u8],
    attachment: Option<&[u8]>,
) {
    let now = Instant::now();
    let t = now_ns();
    let plan_route = &shared.plan.inbound[route];
    let k = match parse_data_key(key) {
        Ok(k) if k.topic == plan_route.topic && k.snake == plan_route.snake => k,
        Ok(_) => return, // cannot happen: the subscription's key fixes topic and snake
        Err(e) => {
            shared.status().inbound[route].1.refused += 1;
            st.gate.report(shared, key, format!("{key} refused: {e}"));
            return;
        }
    };
    if k.station == shared.plan.station {
        // Our own name coming back: a loop somewhere else. Never published.
        shared.status().own += 1;
        return;
    }
    shared.status().received_from(k.station, t);
    let port = &mut ports[route];
    let admitted =
        admit(k.station, k.snake, attachment, payload, &port.layout()).map_err(|r| r.to_string());
    let admitted = admitted.and_then(|a| {
        st.owners
            .claim(k.topic, k.snake, k.station, t, OWNER_HOLD.as_nanos() as u64)
            .map(|()| a)
            .map_err(|e| e.to_string())
    });
    let a = match admitted {
        Ok(a) => a,
        Err(reason) => {
            let msg = format!("{key} refused: {reason}");
            {
                let mut s = shared.status();
                s.inbound[route].1.refused += 1;
                s.last_refusal = msg.clone();
            }
            st.gate.report(shared, key, msg);
            return;
        }
    };
    let source = SourceKey {
        station: k.station.to_owned(),
        topic: k.topic,
        snake: k.snake,
        publisher: a.publisher,
    };
    let verdict = st.dedup.check(&source, a.stamps.seq, t);
    match verdict {
        Verdict::Duplicate => shared.status().inbound[route].1.duplicates += 1,
        Verdict::Stale => shared.status().inbound[route].1.stale += 1,
        Verdict::First | Verdict::New { .. } => {
            match port.publish(k.station, a.publisher, payload, now) {
                Ok(()) => {
                    let mut s = shared.status();
                    let c = &mut s.inbound[route].1;
                    c.samples += 1;
                    if let Verdict::New { lost } = verdict {
                        c.lost += lost;
                    }
                }
                Err(e) => st.gate.report(shared, key, format!("{e:#}")),
            }
        }
    }
}

/// The inbound relay thread; `ready` gets the outcome of making its ports.
pub fn run(
    shared: Arc<Shared>,
    rx: mpsc::Receiver<InMsg>,
    tx: mpsc::Sender<InMsg>,
    ready: mpsc::SyncSender<Result<(), String>>,
) -> Result<()> {
    let made = (|| -> Result<_> {
        let node = iox::node(
            &shared.prefix,
            &format!("bridge-in.{}", shared.plan.station),
        )?;
        let mut ports: Vec<Box<dyn InPort>> = Vec::new();
        for route in &shared.plan.inbound {
            ports.push(
                with_topic_type!(route.topic, M => Box::new(TypedIn::<M>::new(&node, route)?)),
            );
        }
        Ok((node, ports))
    })();
    let (_node, mut ports) = match made {
        Ok(v) => {
            let _ = ready.send(Ok(()));
            v
        }
        Err(e) => {
            let _ = ready.send(Err(format!("{e:#}")));
            return Err(e);
        }
    };
    let mut st = State {
        dedup: Dedup::default(),
        owners: Owners::default(),
        gate: Gate::default(),
    };
    let mut declared: Option<Declared> = None;
    let mut next_refresh = Instant::now();
    while !shared.stopping() {
        if declared.is_none()
            && let Some(session) = shared.session.get()
        {
            declared = Some(declare(session, &shared, &tx)?);
        }
        match rx.recv_timeout(SLICE) {
            Ok(InMsg::Sample {
                route,
                key,
                payload,
                attachment,
            }) => on_sample(
                &shared,
                &mut ports,
                &mut st,
                route,
                &key,
                &payload,
                attachment.as_deref(),
            ),
            Ok(InMsg::Station { key, alive }) => {
                let Some(station) = station_of_token(&key) else {
                    continue;
                };
                if station == shared.plan.station {
                    continue;
                }
                shared.status().station_seen(station, alive, now_ns());
                if alive {
                    tracing::info!(station, "remote station is up");
                    if let Some(session) = shared.session.get()
                        && let Err(e) = query_history(session, &shared, station, &tx)
                    {
                        st.gate.report(&shared, "history", format!("{e:#}"));
                    }
                } else {
                    tracing::warn!(station, "remote station lost (its liveliness token went)");
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        let now = Instant::now();
        if now >= next_refresh {
            for p in &mut ports {
                p.refresh(now);
            }
            st.dedup
                .forget_idle(now_ns(), FORGET_AFTER.as_nanos() as u64);
            next_refresh = now + SLICE;
        }
    }
    drop(declared);
    Ok(())
}
