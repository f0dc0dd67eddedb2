//! Live inspection of a running prefix: topics, echo, hz, nodes.

use anyhow::{Result, anyhow, bail};
use clap::Args;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as StaticPattern;
use iceoryx2_bb_container::string::String as _;
use srs_runtime::msgs::*;
use srs_runtime::{iox_config, open_pubsub};

#[derive(Debug, Clone, Args)]
pub struct LiveArgs {
    /// iceoryx2 prefix of the pipeline to inspect.
    #[arg(long, default_value = "srs_", env = "SRS_PREFIX", value_parser = srs_runtime::parse_prefix)]
    pub prefix: String,
    /// Snake for topic names given without one.
    #[arg(long, default_value_t = 0, env = "SRS_SNAKE")]
    pub snake: u16,
}

/// The prefix of a running pipeline, for the commands that look at or act on all of it (no
/// snake: they are not per snake).
#[derive(Debug, Clone, Args)]
pub struct PrefixArgs {
    /// iceoryx2 prefix of the pipeline.
    #[arg(long, default_value = "srs_", env = "SRS_PREFIX", value_parser = srs_runtime::parse_prefix)]
    pub prefix: String,
}

/// Calls `$body` with `M` bound to the payload type of `$topic`.
macro_rules! with_type {
    ($topic:expr, $m:ident => $body:expr) => {
        match $topic {
            Topic::Telemetry => {
                type $m = Telemetry;
                $body
            }
            Topic::Mocap => {
                type $m = MocapFrame;
                $body
            }
            Topic::State => {
                type $m = SnakeState;
                $body
            }
            Topic::World => {
                type $m = World;
                $body
            }
            Topic::PlanRequest => {
                type $m = PlanRequest;
                $body
            }
            Topic::Path => {
                type $m = srs_runtime::msgs::Path;
                $body
            }
            Topic::Steering => {
                type $m = Steering;
                $body
            }
            Topic::Command => {
                type $m = GaitCommand;
                $body
            }
            Topic::Heartbeat => {
                type $m = Heartbeat;
                $body
            }
        }
    };
}

mod echo;
pub use echo::{echo, hz};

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

pub fn topics(live: &PrefixArgs) -> Result<()> {
    let (cfg, node) = cli_node(&live.prefix)?;
    let mut rows = Vec::new();
    ipc::Service::list(&cfg, |d| {
        let name = d.static_details.name().as_str().to_owned();
        let pattern = format!("{:?}", d.static_details.messaging_pattern());
        let nodes = d.dynamic_details.as_ref().map_or(0, |x| x.nodes.len());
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
        rows.push((name, pattern, ty, size, nodes));
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow!("listing services: {e:?}"))?;
    rows.sort();
    println!(
        "{:<28} {:<17} {:<22} {:>6} {:>5} {:>5} {:>5}  BRIDGED",
        "SERVICE", "PATTERN", "TYPE", "BYTES", "PUBS", "SUBS", "NODES"
    );
    for (name, pattern, ty, size, nodes) in rows {
        let counts = TopicName::parse(&name, 0).ok().and_then(|t| {
            if !pattern.starts_with("PublishSubscribe") {
                return None;
            }
            with_type!(t.topic, M => port_counts::<M>(&node, t.snake))
        });
        let (pubs, subs, bridged) = counts
            .map_or(("-".into(), "-".into(), String::new()), |(p, s, b)| {
                (p.to_string(), s.to_string(), b)
            });
        let pattern = pattern.split('(').next().unwrap_or("").to_owned();
        println!(
            "{name:<28} {pattern:<17} {ty:<22} {size:>6} {pubs:>5} {subs:>5} {nodes:>5}  {bridged}"
        );
    }
    Ok(())
}

/// Publisher and subscriber counts, and the bridge's ports among them: srs-bridge names its
/// publishers `bridge:in:<remote station>` and its subscribers `bridge:out:<own station>`.
fn port_counts<M: Message>(
    node: &Node<ipc::Service>,
    snake: u16,
) -> Option<(usize, usize, String)> {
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
    Some((
        d.number_of_publishers(),
        d.number_of_subscribers(),
        bridged.join(", "),
    ))
}

pub fn nodes(live: &PrefixArgs) -> Result<()> {
    let cfg = iox_config(&live.prefix)?;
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
        rows.push((name, pid, state, exe));
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow!("listing nodes: {e:?}"))?;
    if rows.is_empty() {
        bail!(
            "no iceoryx2 nodes in prefix {:?} (start a pipeline with `srs up`, or pass the --prefix it runs under)",
            live.prefix
        );
    }
    rows.sort();
    println!("{:<28} {:>8} {:<8} EXECUTABLE", "NODE", "PID", "STATE");
    for (name, pid, state, exe) in rows {
        println!("{name:<28} {pid:>8} {state:<8} {exe}");
    }
    Ok(())
}

/// A fault for the firmware-in-the-loop robot (`srs-sim --fil-link`).
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum FilFault {
    /// Pull the robot's serial cable out, or plug it back in if it is out.
    Cut,
    /// A burst of line noise both ways (its size is the robot's --fil-noise-bytes).
    Noise,
}

/// Sends the fault's signal to the robot of `live.snake`, found by its node name.
pub fn fil(live: &LiveArgs, fault: FilFault) -> Result<()> {
    let cfg = iox_config(&live.prefix)?;
    let wanted = format!("robot.fil.{}", live.snake);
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
            live.prefix
        );
    };
    let signal = match fault {
        FilFault::Cut => libc::SIGUSR1,
        FilFault::Noise => libc::SIGUSR2,
    };
    // SAFETY: kill(2) with a pid read from a live node of this prefix.
    if unsafe { libc::kill(pid as libc::pid_t, signal) } != 0 {
        bail!(
            "signalling the robot (pid {pid}): {}",
            std::io::Error::last_os_error()
        );
    }
    println!("{fault:?} sent to the robot, pid {pid}; its log tells what it did");
    Ok(())
}
