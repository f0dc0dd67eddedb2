//! Service ownership (docs/architecture.md#service-ownership): the settings the station gives
//! every service of a topic, the services created and held for a pipeline's life (a service
//! exists while a node holds its port factory, so a process that comes later can only open it
//! with settings it supports), and what an existing service with other settings breaks, named
//! with the nodes that hold it.
//!
//! The ports ([`crate::open_pubsub`], [`crate::open_event`]) build their services from
//! [`station_pubsub`] and [`station_event`], so the supervisor's services and the roles' ports
//! cannot disagree.

use crate::error::OpenError;
use crate::ports::{open_event, open_pubsub};
use core::fmt;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use iceoryx2::service::ServiceDynamicDetails;
use iceoryx2::service::static_config::event::StaticConfig as EventConfig;
use iceoryx2::service::static_config::message_type_details::{TypeDetail, TypeVariant};
use iceoryx2::service::static_config::publish_subscribe::StaticConfig as PubSubConfig;
use srs_msgs::{Message, Topic, TopicName};
use std::any::Any;

/// The node name of a supervisor (`<role>.<implementation>.<snake>` of its shell).
pub const SUPERVISOR_NODE: &str = "supervisor.launcher.";

/// The settings the station gives a topic's publish-subscribe service: the topic's QoS, a
/// subscriber buffer deep enough for a tap, and safe overflow (a slow reader loses its oldest
/// samples; publishers never wait).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StationPubSub {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
    pub subscriber_buffer: usize,
    pub history: usize,
    pub safe_overflow: bool,
}

pub fn station_pubsub(topic: Topic) -> StationPubSub {
    let q = topic.qos();
    StationPubSub {
        max_publishers: q.max_publishers,
        max_subscribers: q.max_subscribers,
        max_nodes: q.max_nodes,
        subscriber_buffer: q.subscriber_buffer.max(q.tap_buffer),
        history: q.history,
        safe_overflow: true,
    }
}

/// The settings of a topic's event service (`<service>/event`): the port limits of its QoS.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StationEvent {
    pub max_notifiers: usize,
    pub max_listeners: usize,
    pub max_nodes: usize,
}

pub fn station_event(topic: Topic) -> StationEvent {
    let q = topic.qos();
    StationEvent {
        max_notifiers: q.max_publishers,
        max_listeners: q.max_subscribers,
        max_nodes: q.max_nodes,
    }
}

/// The value of one setting of a service.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Value {
    /// A capacity: a service with at least what is needed will do (how iceoryx2 checks it).
    AtLeast(usize),
    /// Must be the same (a type name, the overflow behaviour).
    Exactly(String),
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::AtLeast(n) => write!(f, "{n}"),
            Value::Exactly(s) => f.write_str(s),
        }
    }
}

/// The settings of a service that iceoryx2 compares when a port opens it, by name.
pub type Settings = Vec<(&'static str, Value)>;

fn type_settings(out: &mut Settings, what: &'static [&'static str; 3], t: &TypeDetail) {
    let name = t.type_name().to_string();
    out.push((what[0], Value::Exactly(name)));
    out.push((what[1], Value::Exactly(t.size().to_string())));
    out.push((what[2], Value::AtLeast(t.alignment())));
}

fn pubsub_settings(
    s: StationPubSub,
    header: &TypeDetail,
    user_header: &TypeDetail,
    payload: &TypeDetail,
) -> Settings {
    let mut v = Vec::new();
    type_settings(
        &mut v,
        &["payload type", "payload size", "payload alignment"],
        payload,
    );
    type_settings(
        &mut v,
        &[
            "user header type",
            "user header size",
            "user header alignment",
        ],
        user_header,
    );
    type_settings(
        &mut v,
        &[
            "iceoryx2 header type",
            "iceoryx2 header size",
            "iceoryx2 header alignment",
        ],
        header,
    );
    v.extend([
        ("max_publishers", Value::AtLeast(s.max_publishers)),
        ("max_subscribers", Value::AtLeast(s.max_subscribers)),
        ("max_nodes", Value::AtLeast(s.max_nodes)),
        (
            "subscriber_max_buffer_size",
            Value::AtLeast(s.subscriber_buffer),
        ),
        ("history_size", Value::AtLeast(s.history)),
        ("safe_overflow", Value::Exactly(s.safe_overflow.to_string())),
    ]);
    v
}

/// What the station needs of the publish-subscribe service of `M`.
pub fn required_pubsub<M: Message>() -> Settings {
    pubsub_settings(
        station_pubsub(M::TOPIC),
        &TypeDetail::new::<iceoryx2::service::header::publish_subscribe::Header>(
            TypeVariant::FixedSize,
        ),
        &TypeDetail::new::<()>(TypeVariant::FixedSize),
        &TypeDetail::new::<M>(TypeVariant::FixedSize),
    )
}

/// What an existing publish-subscribe service has.
pub fn existing_pubsub(c: &PubSubConfig) -> Settings {
    let t = c.message_type_details();
    pubsub_settings(
        StationPubSub {
            max_publishers: c.max_publishers(),
            max_subscribers: c.max_subscribers(),
            max_nodes: c.max_nodes(),
            subscriber_buffer: c.subscriber_max_buffer_size(),
            history: c.history_size(),
            safe_overflow: c.has_safe_overflow(),
        },
        &t.header,
        &t.user_header,
        &t.payload,
    )
}

fn event_settings(e: StationEvent) -> Settings {
    vec![
        ("max_notifiers", Value::AtLeast(e.max_notifiers)),
        ("max_listeners", Value::AtLeast(e.max_listeners)),
        ("max_nodes", Value::AtLeast(e.max_nodes)),
    ]
}

/// What the station needs of the event service of `topic`.
pub fn required_event(topic: Topic) -> Settings {
    event_settings(station_event(topic))
}

/// What an existing event service has.
pub fn existing_event(c: &EventConfig) -> Settings {
    event_settings(StationEvent {
        max_notifiers: c.max_notifiers(),
        max_listeners: c.max_listeners(),
        max_nodes: c.max_nodes(),
    })
}

/// One setting of an existing service that a port of the station cannot open it with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mismatch {
    pub setting: &'static str,
    pub existing: Value,
    pub needed: Value,
}

impl fmt::Display for Mismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.existing, &self.needed) {
            (Value::AtLeast(_), Value::AtLeast(_)) => {
                write!(
                    f,
                    "{} {} < {} needed",
                    self.setting, self.existing, self.needed
                )
            }
            _ => write!(
                f,
                "{} {:?}, {:?} needed",
                self.setting,
                self.existing.to_string(),
                self.needed.to_string()
            ),
        }
    }
}

/// The settings of `existing` that fall short of `needed` (empty: compatible). A setting the
/// existing service does not list is not compared.
pub fn mismatches(existing: &Settings, needed: &Settings) -> Vec<Mismatch> {
    needed
        .iter()
        .filter_map(|(setting, want)| {
            let (_, have) = existing.iter().find(|(s, _)| s == setting)?;
            let short = match (have, want) {
                (Value::AtLeast(h), Value::AtLeast(w)) => h < w,
                (h, w) => h != w,
            };
            short.then(|| Mismatch {
                setting,
                existing: have.clone(),
                needed: want.clone(),
            })
        })
        .collect()
}

/// A node attached to a service.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct NodeRef {
    /// `?` when its details cannot be read.
    pub name: String,
    pub pid: Option<u32>,
    /// `alive`, `dead` (its process is gone, its resources not yet cleaned), `inaccessible`,
    /// `undefined`.
    pub state: &'static str,
}

impl NodeRef {
    /// Whether this is a supervisor's node (by its name).
    pub fn is_supervisor(&self) -> bool {
        self.name.starts_with(SUPERVISOR_NODE)
    }
}

impl fmt::Display for NodeRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.name)?;
        match self.pid {
            Some(p) => write!(f, " (pid {p}")?,
            None => write!(f, " (pid ?")?,
        }
        if self.state != "alive" {
            write!(f, ", {}", self.state)?;
        }
        f.write_str(")")
    }
}

/// The nodes attached to a service, from its dynamic details, sorted.
pub fn attached_nodes(d: Option<&ServiceDynamicDetails<ipc::Service>>) -> Vec<NodeRef> {
    let mut v: Vec<NodeRef> = d
        .iter()
        .flat_map(|d| d.nodes.iter())
        .map(|n| {
            let (state, details) = match n {
                NodeState::Alive(v) => ("alive", v.details().as_ref()),
                NodeState::Dead(v) => ("dead", v.details().as_ref()),
                NodeState::Inaccessible(_) => ("inaccessible", None),
                NodeState::Undefined(_) => ("undefined", None),
            };
            NodeRef {
                name: details.map_or("?".into(), |d| d.name().as_str().to_owned()),
                pid: n
                    .node_id()
                    .pid::<ipc::Service>()
                    .ok()
                    .map(|p| p.value() as u32),
                state,
            }
        })
        .collect();
    v.sort();
    v
}

/// A service that exists with settings the station's ports cannot open it with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Incompatible {
    pub service: String,
    pub mismatches: Vec<Mismatch>,
    /// The nodes attached to it: whoever created it is among them while it exists.
    pub owners: Vec<NodeRef>,
}

impl fmt::Display for Incompatible {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let m: Vec<String> = self.mismatches.iter().map(ToString::to_string).collect();
        write!(
            f,
            "service {} exists with settings the station cannot use: {}; ",
            self.service,
            m.join(", ")
        )?;
        if self.owners.is_empty() {
            f.write_str("no node holds it")
        } else {
            let o: Vec<String> = self.owners.iter().map(ToString::to_string).collect();
            write!(f, "held by node {}", o.join(", "))
        }
    }
}

impl std::error::Error for Incompatible {}

fn details(
    cfg: &Config,
    name: &str,
    pattern: MessagingPattern,
) -> Result<Option<iceoryx2::service::ServiceDetails<ipc::Service>>, OpenError> {
    let service = crate::ports::service_name(name)?;
    ipc::Service::details(&service, cfg, pattern).map_err(|cause| OpenError::Details {
        service: name.to_owned(),
        cause,
    })
}

/// How the publish-subscribe service of `M` for `snake` falls short, if it exists and does.
pub fn diagnose_pubsub<M: Message>(
    cfg: &Config,
    snake: u16,
) -> Result<Option<Incompatible>, OpenError> {
    let service = M::TOPIC.service_name(snake);
    let Some(d) = details(cfg, &service, MessagingPattern::PublishSubscribe)? else {
        return Ok(None);
    };
    let existing = existing_pubsub(d.static_details.publish_subscribe());
    let mismatches = mismatches(&existing, &required_pubsub::<M>());
    Ok((!mismatches.is_empty()).then(|| Incompatible {
        service,
        mismatches,
        owners: attached_nodes(d.dynamic_details.as_ref()),
    }))
}

/// How the event service of `topic` for `snake` falls short, if it exists and does.
pub fn diagnose_event(
    cfg: &Config,
    topic: Topic,
    snake: u16,
) -> Result<Option<Incompatible>, OpenError> {
    let service = topic.event_name(snake);
    let Some(d) = details(cfg, &service, MessagingPattern::Event)? else {
        return Ok(None);
    };
    let existing = existing_event(d.static_details.event());
    let mismatches = mismatches(&existing, &required_event(topic));
    Ok((!mismatches.is_empty()).then(|| Incompatible {
        service,
        mismatches,
        owners: attached_nodes(d.dynamic_details.as_ref()),
    }))
}

/// Services of a pipeline that exist with settings the station cannot use.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    #[error("{}", list(.0))]
    Incompatible(Vec<Incompatible>),
    #[error(transparent)]
    Open(#[from] OpenError),
}

fn list(v: &[Incompatible]) -> String {
    let lines: Vec<String> = v.iter().map(|i| format!("  {i}")).collect();
    format!(
        "{} service(s) of the pipeline already exist with other settings than the station's \
         (stop the process that holds them, or run under another --prefix):\n{}",
        v.len(),
        lines.join("\n")
    )
}

/// Checks the publish-subscribe and event services of `names` in the prefix of `cfg` without
/// opening anything: every one that exists with settings the station cannot use is reported.
pub fn check_services(cfg: &Config, names: &[TopicName]) -> Result<(), CheckError> {
    let mut bad = Vec::new();
    for n in names {
        let ps = srs_msgs::with_payload!(n.topic, M => diagnose_pubsub::<M>(cfg, n.snake))?;
        bad.extend(ps);
        bad.extend(diagnose_event(cfg, n.topic, n.snake)?);
    }
    if bad.is_empty() {
        Ok(())
    } else {
        Err(CheckError::Incompatible(bad))
    }
}

/// The publish-subscribe and event service of one topic, held: they exist, with the station's
/// settings, as long as this lives.
pub struct HeldService {
    name: TopicName,
    _pubsub: Box<dyn Any>,
    _event: iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
}

impl HeldService {
    pub fn name(&self) -> TopicName {
        self.name
    }
}

impl fmt::Debug for HeldService {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "HeldService({})", self.name.service_name())
    }
}

/// Creates (or opens, when a compatible one exists) the publish-subscribe service of `topic`
/// for `snake` and its event service, with the settings every port uses, and holds both.
pub fn create_service(
    node: &Node<ipc::Service>,
    topic: Topic,
    snake: u16,
) -> Result<HeldService, OpenError> {
    fn open<M: Message>(node: &Node<ipc::Service>, snake: u16) -> Result<Box<dyn Any>, OpenError> {
        Ok(Box::new(open_pubsub::<M>(node, snake)?))
    }
    let pubsub = srs_msgs::with_payload!(topic, M => open::<M>(node, snake))?;
    Ok(HeldService {
        name: TopicName { topic, snake },
        _pubsub: pubsub,
        _event: open_event(node, topic, snake)?,
    })
}

#[cfg(test)]
mod tests;
