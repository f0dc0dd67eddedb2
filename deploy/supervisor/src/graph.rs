//! The graph a pipeline declares: which topics each role publishes and subscribes, checked at
//! load (every subscription has a producer or is external, one producer per topic, cycles only
//! through history topics) and read by the tools that need to know who produces what.
//!
//! ```toml
//! external = ["plan_request"]     # subscribed, produced outside the pipeline (`srs navigate`)
//! [[role]]
//! name = "sensing"
//! publishes = ["state"]           # srs/<the role's snake>/state
//! subscribes = ["telemetry", "mocap"]
//! [[role]]
//! name = "link"
//! publishes = ["srs/*/telemetry"] # every snake the role serves (`--snakes N`, a bridge)
//! subscribes = ["srs/*/command"]
//! ```
//!
//! A topic is written as in `srs echo`: `state` (the snake the role serves: its `snake`, else
//! the pipeline's `--snake`), `srs/3/state` (snake 3), or `srs/*/state` (every snake, for a
//! role that loops over snakes). The heartbeat is not declared: every role publishes it.
//!
//! A role that only watches a topic for a measurement (the load generator's `--tap-state`)
//! lists it in `taps`: it needs a producer like a subscription, but closes no loop.
//!
//! An alternative serves the same role, so it declares the same topics or none (it inherits
//! the role's).
//!
//! **History topics.** A topic whose QoS keeps history ([`srs_runtime::msgs::Qos::history`] > 0: the
//! command, world, path and plan request) hands its last sample to a subscriber that connects
//! later, and its subscribers read past samples: the ILC resumes from the command it published
//! before a restart, the link answers the command of the previous cycle. A loop of roles
//! closes only through such a topic: every other cycle is refused, since each role in it
//! would wait for an input that only exists once it has run.

mod render;
pub use render::{EXTERNAL, Layout, Placed};

use crate::pipeline::{Pipeline, PipelineError, RoleSpec};
use srs_runtime::msgs::{Topic, TopicName};
use std::collections::BTreeSet;
use std::fmt;

/// Which snake's service of a topic a role opens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Snake {
    /// The snake the pipeline is run for (`srs up --snake`).
    Pipeline,
    /// One snake by id.
    Id(u16),
    /// Every snake (a role that loops over snakes).
    Every,
}

/// A topic of one snake (or of every snake), as a graph declares it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TopicRef {
    pub topic: Topic,
    pub snake: Snake,
}

impl From<Topic> for TopicRef {
    /// The topic of the pipeline's snake.
    fn from(topic: Topic) -> Self {
        Self {
            topic,
            snake: Snake::Pipeline,
        }
    }
}

impl fmt::Display for TopicRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.snake {
            Snake::Pipeline => write!(f, "{}", self.topic),
            Snake::Id(k) => write!(f, "srs/{k}/{}", self.topic),
            Snake::Every => write!(f, "srs/*/{}", self.topic),
        }
    }
}

impl TopicRef {
    /// Parses `state`, `srs/3/state` or `srs/*/state`; `own` is the snake a bare name means.
    pub fn parse(s: &str, own: Snake) -> Result<Self, String> {
        let parts: Vec<&str> = s.split('/').collect();
        let (topic, snake) =
            match parts.as_slice() {
                [t] => (*t, own),
                ["srs", "*", t] => (*t, Snake::Every),
                ["srs", n, t] => (
                    *t,
                    Snake::Id(n.parse::<u16>().map_err(|_| {
                        format!("bad snake {n:?} in {s:?}: expected 0..=65535 or *")
                    })?),
                ),
                _ => {
                    return Err(format!(
                        "malformed topic {s:?}: expected `<topic>`, `srs/<snake>/<topic>` or \
                     `srs/*/<topic>`"
                    ));
                }
            };
        let topic: Topic = topic.parse().map_err(|e| format!("{e}"))?;
        if topic.is_global() {
            return Err(format!(
                "{topic} is not declared: every role publishes heartbeats"
            ));
        }
        Ok(Self { topic, snake })
    }

    /// Whether a port on `self` and one on `other` can be the same service.
    pub fn overlaps(&self, other: &TopicRef) -> bool {
        self.topic == other.topic
            && (self.snake == other.snake
                || self.snake == Snake::Every
                || other.snake == Snake::Every)
    }

    /// Whether a subscriber of this topic reads past samples (see the module docs).
    pub fn is_history(&self) -> bool {
        is_history(self.topic)
    }
}

/// A topic whose subscribers read past samples: a loop may close through it.
pub fn is_history(topic: Topic) -> bool {
    topic.qos().history > 0
}

/// One edge of the graph: `from` publishes `topic`, `to` subscribes it (`from` is `None` for
/// an external topic).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Edge {
    pub from: Option<usize>,
    pub topic: TopicRef,
    pub to: usize,
}

impl RoleSpec {
    /// The snake a bare topic name of this role means.
    pub fn own_snake(&self) -> Snake {
        self.snake.map_or(Snake::Pipeline, Snake::Id)
    }

    /// Whether the role declares its topics (`publishes` or `subscribes`).
    pub fn declares_graph(&self) -> bool {
        self.publishes.is_some() || self.subscribes.is_some()
    }

    fn refs(&self, names: &Option<Vec<String>>) -> Vec<TopicRef> {
        names
            .iter()
            .flatten()
            .filter_map(|s| TopicRef::parse(s, self.own_snake()).ok())
            .collect()
    }

    /// The topics this role publishes (whichever implementation serves it).
    pub fn publishes(&self) -> Vec<TopicRef> {
        self.refs(&self.publishes)
    }

    /// The topics this role subscribes (its taps included).
    pub fn subscribes(&self) -> Vec<TopicRef> {
        let mut v = self.refs(&self.subscribes);
        v.extend(self.taps());
        v
    }

    /// The topics this role only watches (`taps`).
    pub fn taps(&self) -> Vec<TopicRef> {
        self.taps
            .iter()
            .filter_map(|s| TopicRef::parse(s, self.own_snake()).ok())
            .collect()
    }
}

impl RoleSpec {
    /// The role's declarations as the lines of a pipeline file (`publishes`, `subscribes`,
    /// `taps`; nothing for a role that declares none), for a tool that writes a pipeline from
    /// another: copied to a role with `snake = k`, bare names mean snake k (the load test's
    /// station chain, one copy per snake, stays valid).
    pub fn graph_toml(&self) -> String {
        let list = |v: &[String]| serde_json::to_string(v).expect("strings serialize");
        let mut s = String::new();
        for (key, v) in [
            ("publishes", &self.publishes),
            ("subscribes", &self.subscribes),
        ] {
            if let Some(v) = v {
                s.push_str(&format!("{key} = {}\n", list(v)));
            }
        }
        if !self.taps.is_empty() {
            s.push_str(&format!("taps = {}\n", list(&self.taps)));
        }
        s
    }
}

impl Pipeline {
    /// The `external = [...]` line of a pipeline file (empty for none), see
    /// [`RoleSpec::graph_toml`].
    pub fn external_toml(&self) -> String {
        if self.external.is_empty() {
            return String::new();
        }
        let v = serde_json::to_string(&self.external).expect("strings serialize");
        format!("external = {v}\n")
    }

    /// Whether the file declares its graph (every role does, or none: a pipeline without
    /// `publishes`/`subscribes` anywhere still runs, unchecked).
    pub fn declares_graph(&self) -> bool {
        self.roles.iter().any(RoleSpec::declares_graph)
    }

    /// The topics marked external, as declared (bare names: the pipeline's snake).
    pub fn externals(&self) -> Vec<TopicRef> {
        self.external
            .iter()
            .filter_map(|s| TopicRef::parse(s, Snake::Pipeline).ok())
            .collect()
    }

    /// Whether `topic` is produced outside the pipeline.
    pub fn is_external(&self, topic: impl Into<TopicRef>) -> bool {
        let t = topic.into();
        self.externals().iter().any(|e| e.overlaps(&t))
    }

    /// The role that publishes `topic` (a `Topic` alone: the pipeline's snake).
    pub fn producer_of(&self, topic: impl Into<TopicRef>) -> Option<&RoleSpec> {
        let t = topic.into();
        self.roles
            .iter()
            .find(|r| r.publishes().iter().any(|p| p.overlaps(&t)))
    }

    /// The roles that subscribe `topic`, in file order.
    pub fn subscribers_of(&self, topic: impl Into<TopicRef>) -> Vec<&RoleSpec> {
        let t = topic.into();
        self.roles
            .iter()
            .filter(|r| r.subscribes().iter().any(|s| s.overlaps(&t)))
            .collect()
    }

    /// Every topic published or subscribed in the pipeline, sorted, each once.
    pub fn topics(&self) -> Vec<TopicRef> {
        let set: BTreeSet<TopicRef> = self
            .roles
            .iter()
            .flat_map(|r| r.publishes().into_iter().chain(r.subscribes()))
            .chain(self.externals())
            .collect();
        set.into_iter().collect()
    }

    /// The snakes the pipeline serves when run for `snake`: that one and each role's own.
    pub fn snakes(&self, snake: u16) -> BTreeSet<u16> {
        std::iter::once(snake)
            .chain(self.roles.iter().filter_map(|r| r.snake))
            .collect()
    }

    /// The services of the pipeline run for `snake`, each once: the heartbeat and every topic
    /// of the graph (published, subscribed, tapped, external), `srs/*/…` for each snake of
    /// [`Pipeline::snakes`] (a role's `--snakes N` beyond those is in its arguments, which the
    /// supervisor does not read: the role creates those services itself). Alternatives
    /// declare the same topics as their role, so they add none.
    pub fn services(&self, snake: u16) -> Vec<TopicName> {
        let snakes = self.snakes(snake);
        let mut set = BTreeSet::from([TopicName {
            topic: Topic::Heartbeat,
            snake,
        }]);
        for t in self.topics() {
            let of = |k: u16| TopicName {
                topic: t.topic,
                snake: k,
            };
            match t.snake {
                Snake::Pipeline => {
                    set.insert(of(snake));
                }
                Snake::Id(k) => {
                    set.insert(of(k));
                }
                Snake::Every => set.extend(snakes.iter().map(|&k| of(k))),
            }
        }
        set.into_iter().collect()
    }

    /// The services the supervisor creates and holds: [`Pipeline::services`], or the
    /// heartbeat's alone when the file says `create_services = false`.
    pub fn owned_services(&self, snake: u16) -> Vec<TopicName> {
        let all = self.supervision.create_services;
        let mut v = self.services(snake);
        v.retain(|n| all || n.topic == Topic::Heartbeat);
        v
    }

    /// Every producer → subscriber edge, by role index, in file order of the subscribers.
    pub fn edges(&self) -> Vec<Edge> {
        let mut edges = Vec::new();
        for (to, r) in self.roles.iter().enumerate() {
            for s in r.subscribes() {
                let mut found = false;
                for (from, p) in self.roles.iter().enumerate() {
                    if p.publishes().iter().any(|t| t.overlaps(&s)) {
                        edges.push(Edge {
                            from: Some(from),
                            topic: s,
                            to,
                        });
                        found = true;
                    }
                }
                if !found && self.is_external(s) {
                    edges.push(Edge {
                        from: None,
                        topic: s,
                        to,
                    });
                }
            }
        }
        edges
    }

    fn graph_error(&self, role: &str, topic: &str, message: impl Into<String>) -> PipelineError {
        PipelineError::Graph {
            path: None,
            pipeline: self.name.clone(),
            role: role.to_owned(),
            topic: topic.to_owned(),
            message: message.into(),
        }
    }

    /// Checks the declared graph (nothing when the file declares none): names parse, all
    /// roles declare, alternatives agree, every subscription has a producer or is external,
    /// one producer per topic, and no loop outside the history topics.
    pub fn check_graph(&self) -> Result<(), PipelineError> {
        if !self.declares_graph() {
            if let Some(e) = self.external.first() {
                return Err(self.graph_error(
                    "",
                    e,
                    "marked external, but no role declares publishes/subscribes",
                ));
            }
            return Ok(());
        }
        for e in &self.external {
            TopicRef::parse(e, Snake::Pipeline)
                .map_err(|m| self.graph_error("", e, format!("external: {m}")))?;
        }
        for r in &self.roles {
            if !r.declares_graph() {
                return Err(self.graph_error(
                    &r.name,
                    "",
                    "declares no publishes/subscribes, while other roles do: every role \
                     declares its topics (an empty list for none)",
                ));
            }
            for (field, names) in [
                ("publishes", r.publishes.as_deref().unwrap_or_default()),
                ("subscribes", r.subscribes.as_deref().unwrap_or_default()),
                ("taps", &r.taps),
            ] {
                for s in names {
                    TopicRef::parse(s, r.own_snake())
                        .map_err(|m| self.graph_error(&r.name, s, format!("{field}: {m}")))?;
                }
            }
            for (alt_name, alt) in &r.alternatives {
                for (field, own, theirs) in [
                    ("publishes", r.publishes(), &alt.publishes),
                    ("subscribes", r.subscribes(), &alt.subscribes),
                ] {
                    let Some(theirs) = theirs else { continue };
                    let mut parsed = BTreeSet::new();
                    for s in theirs {
                        parsed.insert(TopicRef::parse(s, r.own_snake()).map_err(|m| {
                            self.graph_error(&r.name, s, format!("alternative {alt_name}: {m}"))
                        })?);
                    }
                    let own: BTreeSet<TopicRef> = own.into_iter().collect();
                    if let Some(t) = own.symmetric_difference(&parsed).next() {
                        return Err(self.graph_error(
                            &r.name,
                            &t.to_string(),
                            format!(
                                "alternative {alt_name:?} {field} {}, the role {}: an \
                                 alternative declares the same topics as the role, or none",
                                list(&parsed),
                                list(&own)
                            ),
                        ));
                    }
                }
            }
        }
        // One producer per topic (alternatives are one role: they run in its place).
        for (i, a) in self.roles.iter().enumerate() {
            for t in a.publishes() {
                let second = self.roles[i + 1..].iter().find_map(|b| {
                    b.publishes()
                        .into_iter()
                        .find(|u| u.overlaps(&t))
                        .map(|u| (b, u))
                });
                if let Some((b, u)) = second {
                    return Err(self.graph_error(
                        &b.name,
                        &u.to_string(),
                        format!("published by roles {:?} and {:?}: a topic has one producer (an alternative of the role, swapped in, replaces it)", a.name, b.name),
                    ));
                }
            }
        }
        for r in &self.roles {
            for s in r.subscribes() {
                let produced = self
                    .roles
                    .iter()
                    .any(|p| p.publishes().iter().any(|t| t.overlaps(&s)));
                if !produced && !self.is_external(s) {
                    return Err(self.graph_error(
                        &r.name,
                        &s.to_string(),
                        format!(
                            "subscribed, but no role publishes it: add its producer, or mark \
                             it `external = [\"{}\"]` if a tool or a bridge brings it in",
                            s
                        ),
                    ));
                }
            }
        }
        self.check_cycles()
    }

    /// A loop of roles through topics without history is refused (module docs).
    fn check_cycles(&self) -> Result<(), PipelineError> {
        let n = self.roles.len();
        let edges: Vec<Edge> = self
            .edges()
            .into_iter()
            .filter(|e| e.from.is_some() && !e.topic.is_history())
            .filter(|e| !self.roles[e.to].taps().contains(&e.topic))
            .collect();
        // Depth-first search with colours; the path is kept to name the loop.
        #[derive(Clone, Copy, PartialEq)]
        enum Mark {
            New,
            Open,
            Done,
        }
        fn visit(
            v: usize,
            edges: &[Edge],
            mark: &mut [Mark],
            path: &mut Vec<(usize, TopicRef)>,
        ) -> Option<Vec<(usize, TopicRef)>> {
            mark[v] = Mark::Open;
            for e in edges.iter().filter(|e| e.from == Some(v)) {
                path.push((v, e.topic));
                match mark[e.to] {
                    Mark::Open => {
                        let start = path.iter().position(|(r, _)| *r == e.to).unwrap_or(0);
                        return Some(path[start..].to_vec());
                    }
                    Mark::New => {
                        if let Some(c) = visit(e.to, edges, mark, path) {
                            return Some(c);
                        }
                    }
                    Mark::Done => {}
                }
                path.pop();
            }
            mark[v] = Mark::Done;
            None
        }
        let mut mark = vec![Mark::New; n];
        for v in 0..n {
            if mark[v] == Mark::New
                && let Some(cycle) = visit(v, &edges, &mut mark, &mut Vec::new())
            {
                let (first, topic) = cycle[0];
                let mut route = String::new();
                for (r, t) in &cycle {
                    route.push_str(&format!("{} -{t}-> ", self.roles[*r].name));
                }
                route.push_str(&self.roles[first].name);
                return Err(self.graph_error(
                    &self.roles[first].name,
                    &topic.to_string(),
                    format!(
                        "loop without a history topic: {route} (a loop closes only through a \
                         topic whose subscribers read past samples: {})",
                        Topic::ALL
                            .iter()
                            .filter(|t| is_history(**t))
                            .map(|t| t.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
        Ok(())
    }
}

fn list(set: &BTreeSet<TopicRef>) -> String {
    let v: Vec<String> = set.iter().map(TopicRef::to_string).collect();
    format!("[{}]", v.join(", "))
}

#[cfg(test)]
mod tests;
