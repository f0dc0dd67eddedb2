//! Typed publish/subscribe ports over iceoryx2 with the header and event plumbing done once.

use crate::clock::now_ns;
use crate::error::{OpenError, ReceiveError, SendError};
use crate::services::{diagnose_event, diagnose_pubsub, station_event, station_pubsub};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use srs_msgs::{Header, Message, Plain, Topic};
use std::cell::Cell;
use std::rc::Rc;

/// An iceoryx2 config whose `global.prefix` isolates this pipeline (or test) from every other.
pub fn iox_config(prefix: &str) -> Result<Config, OpenError> {
    // Before the first `global_config()`, which warns that no config file exists (expected here).
    crate::prefix::validate_prefix(prefix)?;
    iceoryx2::prelude::set_log_level_from_env_or(LogLevel::Error);
    let mut cfg = Config::global_config().clone();
    cfg.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(|cause| OpenError::PrefixName {
            prefix: prefix.to_owned(),
            cause,
        })?;
    Ok(cfg)
}

/// Creates the iceoryx2 node `name` in `prefix` (see [`iox_config`]).
pub fn open_node(prefix: &str, name: &str) -> Result<Node<ipc::Service>, OpenError> {
    let cfg = iox_config(prefix)?;
    let node_name = NodeName::new(name).map_err(|cause| OpenError::NodeName {
        name: name.to_owned(),
        cause,
    })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&cfg)
        .create::<ipc::Service>()
        .map_err(|e| {
            OpenError::iceoryx(
                format!("creating iceoryx2 node {name} in prefix {prefix:?}"),
                e,
            )
        })
}

/// Opens (or creates) the pub/sub service of a topic with the settings every port must share
/// ([`crate::station_pubsub`]). A service that exists with other settings is refused with
/// [`OpenError::Incompatible`], which names what falls short and the nodes that hold it.
pub fn open_pubsub<M: Message>(
    node: &Node<ipc::Service>,
    snake: u16,
) -> Result<PubSubFactory<ipc::Service, M, ()>, OpenError> {
    let name = M::TOPIC.service_name(snake);
    let s = station_pubsub(M::TOPIC);
    node.service_builder(&service_name(&name)?)
        .publish_subscribe::<M>()
        .max_publishers(s.max_publishers)
        .max_subscribers(s.max_subscribers)
        .max_nodes(s.max_nodes)
        .subscriber_max_buffer_size(s.subscriber_buffer)
        .history_size(s.history)
        .enable_safe_overflow(s.safe_overflow)
        .open_or_create()
        .map_err(|e| {
            let action = format!(
                "opening service {name} as {} ({} bytes)",
                srs_msgs::type_name_of::<M>(),
                core::mem::size_of::<M>(),
            );
            match e {
                PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(_) => {
                    let found = diagnose_pubsub::<M>(node.config(), snake).ok().flatten();
                    OpenError::refused(action, found, e)
                }
                _ => OpenError::iceoryx(action, e),
            }
        })
}

pub(crate) fn service_name(name: &str) -> Result<ServiceName, OpenError> {
    ServiceName::new(name).map_err(|cause| OpenError::ServiceName {
        name: name.to_owned(),
        cause,
    })
}

/// Opens (or creates) the event service that wakes the subscribers of a topic in event mode
/// (`srs/<snake>/<topic>/event`), with the port limits of the topic's QoS
/// ([`crate::station_event`]); refused as [`open_pubsub`] is.
pub fn open_event(
    node: &Node<ipc::Service>,
    topic: Topic,
    snake: u16,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, OpenError> {
    let name = topic.event_name(snake);
    let s = station_event(topic);
    node.service_builder(&service_name(&name)?)
        .event()
        .max_notifiers(s.max_notifiers)
        .max_listeners(s.max_listeners)
        .max_nodes(s.max_nodes)
        .open_or_create()
        .map_err(|e| {
            let action = format!("opening event service {name}");
            match e {
                EventOpenOrCreateError::EventOpenError(_) => {
                    let found = diagnose_event(node.config(), topic, snake).ok().flatten();
                    OpenError::refused(action, found, e)
                }
                _ => OpenError::iceoryx(action, e),
            }
        })
}

/// Message counters shared by a shell and the ports it made (reported in the heartbeat).
#[derive(Debug, Default)]
pub(crate) struct Counters {
    pub msgs_in: Cell<u64>,
    pub msgs_out: Cell<u64>,
}

/// Updates one publisher's connections; false once the publisher is gone.
pub(crate) type Refresh = Box<dyn Fn() -> bool>;

/// A publisher that stamps the header (snake, seq, stamp, origin) and, in event mode, wakes
/// the subscribers.
pub struct Pub<M: Message> {
    /// Shared (weakly) with the shell, which updates its connections at the heartbeat rate.
    publisher: Rc<Publisher<ipc::Service, M, ()>>,
    notifier: Option<Notifier<ipc::Service>>,
    _service: PubSubFactory<ipc::Service, M, ()>,
    snake: u16,
    seq: u64,
    counters: Rc<Counters>,
}

impl<M: Message> Pub<M> {
    pub(crate) fn new(
        node: &Node<ipc::Service>,
        snake: u16,
        notify: bool,
        counters: Rc<Counters>,
    ) -> Result<Self, OpenError> {
        let service = open_pubsub::<M>(node, snake)?;
        let publisher = service.publisher_builder().create().map_err(|e| {
            OpenError::iceoryx(
                format!("creating a publisher on {}", M::TOPIC.service_name(snake)),
                e,
            )
        })?;
        let notifier = if notify {
            let ev = open_event(node, M::TOPIC, snake)?;
            Some(ev.notifier_builder().create().map_err(|e| {
                OpenError::iceoryx(
                    format!("creating a notifier on {}", M::TOPIC.event_name(snake)),
                    e,
                )
            })?)
        } else {
            None
        };
        Ok(Self {
            publisher: Rc::new(publisher),
            notifier,
            _service: service,
            snake,
            seq: 0,
            counters,
        })
    }

    /// Connects subscribers that appeared since the last send and hands them the history (the
    /// last world, path, plan request or command): iceoryx2 does that only on a send, and a
    /// quiet publisher (a world sent once, a path per request) would never reach a late
    /// joiner. Returns false once the `Pub` is gone.
    pub(crate) fn refresher(&self) -> Refresh {
        let weak = Rc::downgrade(&self.publisher);
        Box::new(move || match weak.upgrade() {
            Some(p) => {
                if let Err(e) = p.update_connections() {
                    tracing::debug!(error = ?e, topic = %M::TOPIC, "updating connections");
                }
                true
            }
            None => false,
        })
    }

    /// Publishes `msg` stamped now; `origin_ns` is kept when set, else it becomes the stamp.
    pub fn send(&mut self, msg: M) -> Result<u64, SendError> {
        self.send_at(msg, now_ns())
    }

    /// Publishes `msg` with the given stamp (sim time in a faster-than-real-time run).
    pub fn send_at(&mut self, msg: M, stamp_ns: u64) -> Result<u64, SendError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|cause| SendError::Loan {
                topic: M::TOPIC,
                cause,
            })?;
        let mut sample = sample.write_payload(msg);
        self.stamp(sample.payload_mut().header_mut(), stamp_ns);
        self.deliver(sample)
    }

    /// Publishes a message written in place in the loaned shared-memory sample, stamped now:
    /// nothing of the payload is copied, so a megabyte costs what a header does. `fill` sees
    /// the bytes an earlier message of this service left in the sample (or zeros) and must set
    /// every field the receivers read; the header is set here, after `fill`.
    pub fn send_in_place(&mut self, fill: impl FnOnce(&mut M)) -> Result<u64, SendError>
    where
        M: Plain,
    {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|cause| SendError::Loan {
                topic: M::TOPIC,
                cause,
            })?;
        // SAFETY: the sample lies in the service's shared-memory segment, whose bytes are zero
        // from the OS or left by an earlier `M`; as `M: Plain`, any bytes are a valid `M`.
        let mut sample = unsafe { sample.assume_init() };
        let msg = sample.payload_mut();
        msg.header_mut().origin_ns = 0;
        fill(msg);
        self.stamp(msg.header_mut(), now_ns());
        self.deliver(sample)
    }

    fn stamp(&mut self, h: &mut Header, stamp_ns: u64) {
        self.seq += 1;
        h.snake = self.snake;
        h.seq = self.seq;
        h.stamp_ns = stamp_ns;
        if h.origin_ns == 0 {
            h.origin_ns = stamp_ns;
        }
    }

    fn deliver(&mut self, sample: SampleMut<ipc::Service, M, ()>) -> Result<u64, SendError> {
        sample.send().map_err(|cause| SendError::Send {
            topic: M::TOPIC,
            cause,
        })?;
        if let Some(n) = &self.notifier {
            n.notify().map_err(|cause| SendError::Notify {
                topic: M::TOPIC,
                cause,
            })?;
        }
        self.counters.msgs_out.set(self.counters.msgs_out.get() + 1);
        Ok(self.seq)
    }

    /// Sequence number of the last message sent (0 before the first).
    pub fn seq(&self) -> u64 {
        self.seq
    }

    /// Continue numbering after `seq`, e.g. from a predecessor's last message on a warm restart.
    pub fn resume_seq(&mut self, seq: u64) {
        self.seq = self.seq.max(seq);
    }
}

/// Received, lost, duplicated and out-of-order counts of one subscriber, by header seq.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SubStats {
    pub received: u64,
    /// Sequence numbers skipped: sent but never received here (overwritten or dropped).
    pub lost: u64,
    pub duplicated: u64,
    pub out_of_order: u64,
    /// Distinct publishers heard from: a restarted or swapped role is a new one, whose
    /// sequence starts afresh (so its first number is no gap).
    pub publishers: u64,
}

/// A subscriber that copies samples out and accounts for gaps per publisher.
pub struct Sub<M: Message> {
    subscriber: Subscriber<ipc::Service, M, ()>,
    _service: PubSubFactory<ipc::Service, M, ()>,
    last_seq: Vec<(UniquePublisherIdKey, u64)>,
    stats: SubStats,
    counters: Rc<Counters>,
    /// Position of its listener among the shell's, in event mode.
    wake_index: Option<usize>,
}

type UniquePublisherIdKey = iceoryx2::identifiers::UniquePublisherId;

/// A received sample, in place in shared memory.
pub struct Received<M: Message>(Sample<ipc::Service, M, ()>);

impl<M: Message> core::ops::Deref for Received<M> {
    type Target = M;
    fn deref(&self) -> &M {
        self.0.payload()
    }
}

impl<M: Message> Sub<M> {
    /// A subscriber outside a shell (tools such as `srs echo`), without event wake-ups.
    pub fn open(node: &Node<ipc::Service>, snake: u16) -> Result<Self, OpenError> {
        Ok(Self::with_listener(node, snake, false, Rc::default())?.0)
    }

    /// A tap's subscriber (the recorder, the live view): as [`Sub::open`], with the topic's
    /// deeper `tap_buffer`.
    pub fn open_tap(node: &Node<ipc::Service>, snake: u16) -> Result<Self, OpenError> {
        Ok(Self::create(node, snake, false, Rc::default(), M::TOPIC.qos().tap_buffer)?.0)
    }

    pub(crate) fn with_listener(
        node: &Node<ipc::Service>,
        snake: u16,
        listen: bool,
        counters: Rc<Counters>,
    ) -> Result<(Self, Option<Listener<ipc::Service>>), OpenError> {
        let buffer = M::TOPIC.qos().subscriber_buffer;
        Self::create(node, snake, listen, counters, buffer)
    }

    fn create(
        node: &Node<ipc::Service>,
        snake: u16,
        listen: bool,
        counters: Rc<Counters>,
        buffer: usize,
    ) -> Result<(Self, Option<Listener<ipc::Service>>), OpenError> {
        let service = open_pubsub::<M>(node, snake)?;
        let builder = service.subscriber_builder().buffer_size(buffer);
        let subscriber = builder.create().map_err(|e| {
            OpenError::iceoryx(
                format!("creating a subscriber on {}", M::TOPIC.service_name(snake)),
                e,
            )
        })?;
        let listener = if listen {
            let ev = open_event(node, M::TOPIC, snake)?;
            Some(ev.listener_builder().create().map_err(|e| {
                OpenError::iceoryx(
                    format!("creating a listener on {}", M::TOPIC.event_name(snake)),
                    e,
                )
            })?)
        } else {
            None
        };
        Ok((
            Self {
                subscriber,
                _service: service,
                last_seq: Vec::new(),
                stats: SubStats::default(),
                counters,
                wake_index: None,
            },
            listener,
        ))
    }

    /// The next sample, if any, copied out.
    pub fn recv(&mut self) -> Result<Option<M>, ReceiveError> {
        Ok(self.recv_ref()?.map(|s| *s))
    }

    /// The next sample, if any, read in place in shared memory (no copy of the payload); the
    /// publisher's chunk returns to it when the `Received` is dropped.
    pub fn recv_ref(&mut self) -> Result<Option<Received<M>>, ReceiveError> {
        let Some(sample) = self.subscriber.receive().map_err(|cause| ReceiveError {
            topic: M::TOPIC,
            cause,
        })?
        else {
            return Ok(None);
        };
        self.account(sample.origin(), sample.payload().header().seq);
        Ok(Some(Received(sample)))
    }

    /// Drains the queue and returns the newest sample, if any arrived.
    pub fn latest(&mut self) -> Result<Option<M>, ReceiveError> {
        let mut last = None;
        while let Some(m) = self.recv()? {
            last = Some(m);
        }
        Ok(last)
    }

    fn account(&mut self, origin: UniquePublisherIdKey, seq: u64) {
        self.stats.received += 1;
        self.counters.msgs_in.set(self.counters.msgs_in.get() + 1);
        match self.last_seq.iter_mut().find(|(o, _)| *o == origin) {
            Some((_, last)) => {
                if seq == *last {
                    self.stats.duplicated += 1;
                } else if seq < *last {
                    self.stats.out_of_order += 1;
                } else {
                    self.stats.lost += seq - *last - 1;
                    *last = seq;
                }
            }
            None => {
                self.stats.publishers += 1;
                self.last_seq.push((origin, seq));
            }
        }
    }

    pub fn stats(&self) -> SubStats {
        self.stats
    }

    pub(crate) fn set_wake_index(&mut self, k: usize) {
        self.wake_index = Some(k);
    }

    pub(crate) fn wake_index(&self) -> Option<usize> {
        self.wake_index
    }
}
