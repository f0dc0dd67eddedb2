//! Live inspection of a running prefix: its topics with their ports, its nodes, the messages of
//! one topic (decoded, `echo`) or their timing (`hz`), and the firmware-in-the-loop robot's
//! faults. The CLI (`srs topics`, `echo`, `hz`, `nodes`, `fil`) prints what these return.

use anyhow::{Result, anyhow, bail};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as StaticPattern;
use iceoryx2_bb_container::string::String as _;
use srs_runtime::msgs::*;
use srs_runtime::{NodeRef, attached_nodes, iox_config, open_pubsub};

mod echo;
pub use echo::{Rate, Seen, echo, hz, to_text};

struct NodeCount {
    alive: usize,
    dead: usize,
}

fn count_nodes(cfg: &Config) -> Result<NodeCount> {
    let mut c = NodeCount { alive: 0, dead: 0 };
    Node::<ipc::Service>::list(cfg, |s| {
        match s {
            NodeState::Alive(_) => c.alive += 1,
            NodeState::Dead(_) => c.dead += 1,
            _ => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow!("listing nodes: {e:?}"))?;
    Ok(c)
}

/// A node for the CLI, after checking that something runs in the prefix at all.
pub fn cli_node(prefix: &str) -> Result<(Config, Node<ipc::Service>)> {
    let cfg = iox_config(prefix)?;
    if count_nodes(&cfg)?.alive == 0 {
        bail!(
            "nothing is running in prefix {:?}: no live iceoryx2 node there (start a pipeline with `srs up`, or pass the --prefix it runs under)",
            prefix
        );
    }
    let node = NodeBuilder::new()
        .name(&NodeName::new("srs-cli").map_err(|e| anyhow!("{e:?}"))?)
        .config(&cfg)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("creating the CLI's node: {e:?}"))?;
    Ok((cfg, node))
}

/// One service of a prefix, as `srs topics` lists it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicRow {
    pub name: String,
    /// The messaging pattern's name (`PublishSubscribe`, `Event`, ...).
    pub pattern: String,
    /// Payload type name and size, `-` for other patterns than publish-subscribe.
    pub ty: String,
    pub size: String,
    /// Of an SRS topic: its publishers, subscribers and bridge ports.
    pub ports: Option<Ports>,
    pub nodes: usize,
    /// Who holds the service: `supervisor (pid N)` when the prefix's supervisor does (it created
    /// the pipeline's services before the roles), else every node attached, `name (pid N)`.
    pub owner: String,
}

/// The owner column of `srs topics` for the nodes attached to a service.
pub fn owner(nodes: &[NodeRef], supervisor_pid: Option<u32>) -> String {
    // By name and by the pid in the prefix's lock file: any process may name its node
    // `supervisor.launcher.*`, only the supervisor holds the lock.
    if let Some(s) = nodes
        .iter()
        .find(|n| n.is_supervisor() && n.pid.is_some() && n.pid == supervisor_pid)
    {
        return format!("supervisor (pid {})", s.pid.unwrap_or_default());
    }
    if nodes.is_empty() {
        return "-".to_owned();
    }
    let v: Vec<String> = nodes.iter().map(ToString::to_string).collect();
    v.join(", ")
}

/// The ports of a topic; the bridge's among them, said (`in from ...`, `out as ...`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ports {
    pub publishers: usize,
    pub subscribers: usize,
    pub bridged: String,
}

/// The services of `prefix`, sorted by name, after checking that something runs there.
pub fn topics(prefix: &str) -> Result<Vec<TopicRow>> {
    let (cfg, node) = cli_node(prefix)?;
    let supervisor = srs_runtime::supervisor_pid(prefix);
    let mut rows = Vec::new();
    ipc::Service::list(&cfg, |d| {
        let name = d.static_details.name().as_str().to_owned();
        let pattern = format!("{:?}", d.static_details.messaging_pattern());
        let attached = attached_nodes(d.dynamic_details.as_ref());
        let (nodes, owner) = (attached.len(), owner(&attached, supervisor));
        let (ty, size) = match d.static_details.messaging_pattern() {
            StaticPattern::PublishSubscribe(ps) => {
                let p = &ps.message_type_details().payload;
                (
                    String::from_utf8_lossy(p.type_name().as_bytes()).into_owned(),
                    p.size().to_string(),
                )
            }
            _ => ("-".to_owned(), "-".to_owned()),
        };
        rows.push((name, pattern, ty, size, nodes, owner));
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow!("listing services: {e:?}"))?;
    rows.sort();
    Ok(rows
        .into_iter()
        .map(|(name, pattern, ty, size, nodes, owner)| {
            let ports = TopicName::parse(&name, 0).ok().and_then(|t| {
                if !pattern.starts_with("PublishSubscribe") {
                    return None;
                }
                srs_runtime::msgs::with_payload!(t.topic, M => port_counts::<M>(&node, t.snake))
            });
            let pattern = pattern.split('(').next().unwrap_or("").to_owned();
            TopicRow {
                name,
                pattern,
                ty,
                size,
                ports,
                nodes,
                owner,
            }
        })
        .collect())
}

/// Publisher and subscriber counts, and the bridge's ports among them: srs-bridge names its
/// publishers `bridge:in:<remote station>` and its subscribers `bridge:out:<own station>`.
fn port_counts<M: Message>(node: &Node<ipc::Service>, snake: u16) -> Option<Ports> {
    let s = open_pubsub::<M>(node, snake).ok()?;
    let d = s.dynamic_config();
    let mut bridged = Vec::new();
    d.list_publishers(|p| {
        if let Some(st) = p.publisher_name.as_str().strip_prefix("bridge:in:") {
            bridged.push(format!("in from {st}"));
        }
        CallbackProgression::Continue
    });
    d.list_subscribers(|p| {
        if let Some(st) = p.subscriber_name.as_str().strip_prefix("bridge:out:") {
            bridged.push(format!("out as srs/{st}/{snake}/{}", M::TOPIC.as_str()));
        }
        CallbackProgression::Continue
    });
    bridged.dedup();
    // Our own node does not hold ports here, so the counts are the pipeline's.
    Some(Ports {
        publishers: d.number_of_publishers(),
        subscribers: d.number_of_subscribers(),
        bridged: bridged.join(", "),
    })
}

/// One iceoryx2 node of a prefix: name, pid, state, executable (`?` where it cannot be read).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct NodeRow {
    pub name: String,
    pub pid: String,
    pub state: &'static str,
    pub exe: String,
}

/// The nodes of `prefix`, sorted by name; an error when there are none.
pub fn nodes(prefix: &str) -> Result<Vec<NodeRow>> {
    let cfg = iox_config(prefix)?;
    let mut rows = Vec::new();
    Node::<ipc::Service>::list(&cfg, |s| {
        let (state, details) = match &s {
            NodeState::Alive(v) => ("alive", v.details().clone()),
            NodeState::Dead(v) => ("dead", v.details().clone()),
            NodeState::Inaccessible(_) => ("inaccessible", None),
            NodeState::Undefined(_) => ("undefined", None),
        };
        let (name, pid, exe) = details.map_or(("?".into(), "?".into(), "?".into()), |d| {
            (
                d.name().as_str().to_owned(),
                d.process_id().value().to_string(),
                d.executable().to_string(),
            )
        });
        rows.push(NodeRow {
            name,
            pid,
            state,
            exe,
        });
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow!("listing nodes: {e:?}"))?;
    if rows.is_empty() {
        bail!(
            "no iceoryx2 nodes in prefix {:?} (start a pipeline with `srs up`, or pass the --prefix it runs under)",
            prefix
        );
    }
    rows.sort();
    Ok(rows)
}

/// Sends `signal` to the firmware-in-the-loop robot (`srs-sim --fil-link`) of `snake`, found by
/// its node name; its pid.
pub fn signal_fil_robot(prefix: &str, snake: u16, signal: libc::c_int) -> Result<libc::pid_t> {
    let cfg = iox_config(prefix)?;
    let wanted = format!("robot.fil.{snake}");
    let mut pid = None;
    Node::<ipc::Service>::list(&cfg, |s| {
        if let NodeState::Alive(v) = &s
            && let Some(d) = v.details()
            && d.name().as_str() == wanted
        {
            pid = Some(d.process_id().value());
        }
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow!("listing nodes: {e:?}"))?;
    let Some(pid) = pid else {
        bail!(
            "no firmware-in-the-loop robot (node {wanted:?}) alive in prefix {:?}; start one with \
             `srs up deploy/pipelines/radio-fil.toml`",
            prefix
        );
    };
    // SAFETY: kill(2) with a pid read from a live node of this prefix.
    if unsafe { libc::kill(pid as libc::pid_t, signal) } != 0 {
        bail!(
            "signalling the robot (pid {pid}): {}",
            std::io::Error::last_os_error()
        );
    }
    Ok(pid)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(name: &str, pid: u32) -> NodeRef {
        NodeRef {
            name: name.into(),
            pid: Some(pid),
            state: "alive",
        }
    }

    #[test]
    fn the_owner_is_the_supervisor_when_it_holds_the_service() {
        let nodes = [
            node("sensing.sensing.0", 7),
            node("supervisor.launcher.0", 3),
        ];
        assert_eq!(owner(&nodes, Some(3)), "supervisor (pid 3)");
        // The name alone is not enough: a foreign node may take it.
        assert_eq!(
            owner(&nodes, Some(4)),
            "sensing.sensing.0 (pid 7), supervisor.launcher.0 (pid 3)"
        );
        assert_eq!(
            owner(&nodes, None),
            "sensing.sensing.0 (pid 7), supervisor.launcher.0 (pid 3)"
        );
        let foreign = [node("foreign-creator", 9), node("planner.astar.0", 8)];
        assert_eq!(
            owner(&foreign, Some(3)),
            "foreign-creator (pid 9), planner.astar.0 (pid 8)"
        );
        assert_eq!(owner(&[], None), "-");
    }
}
