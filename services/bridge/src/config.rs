//! The bridge role's configuration file and the routes it resolves to.
//!
//! ```toml
//! station = "lab-a"                   # this base station in key expressions (default: host name)
//! mode = "peer"                       # peer | client (client: through a Zenoh router)
//! listen = ["tcp/0.0.0.0:7447"]       # where other stations connect (peer mode)
//! connect = ["tcp/10.0.0.2:7447"]     # stations (or the router) to connect to
//! multicast_scouting = false          # find peers on the LAN by UDP multicast instead
//! lease_ms = 10000                    # a silent link is declared dead after this
//! reconnect_ms = 4000                 # longest wait between reconnection attempts
//!
//! [[out]]                             # local iceoryx2 → Zenoh, as srs/<station>/<snake>/<topic>
//! topics = ["state", "plan_request"]
//! snakes = [0, "4-7"]                 # default: the snake of the process (--snake)
//!
//! [[in]]                              # Zenoh → local iceoryx2
//! from = "lab-b"                      # a station, or "*" for any other station
//! topics = ["path"]
//! snakes = [0]
//! ```
//!
//! Zenoh peers do not forward for each other: two stations that exchange topics must be
//! connected directly (a `connect` on one side, gossip or multicast scouting), or both be
//! clients of one router.

use crate::keys::{data_key, validate_station};
use serde::Deserialize;
use srs_msgs::Topic;
use std::collections::BTreeMap;

/// How this station joins the Zenoh network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Talks to other stations directly (listens and/or connects).
    #[default]
    Peer,
    /// Talks only to a Zenoh router it connects to.
    Client,
}

impl Mode {
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
        }
    }
}

/// A snake id or an inclusive range `"a-b"`.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(untagged)]
pub enum SnakeSel {
    One(u16),
    Range(String),
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutSpec {
    pub topics: Vec<String>,
    #[serde(default)]
    pub snakes: Option<Vec<SnakeSel>>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InSpec {
    pub from: String,
    pub topics: Vec<String>,
    #[serde(default)]
    pub snakes: Option<Vec<SnakeSel>>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeConfig {
    #[serde(default)]
    pub station: Option<String>,
    #[serde(default)]
    pub mode: Mode,
    #[serde(default)]
    pub listen: Vec<String>,
    #[serde(default)]
    pub connect: Vec<String>,
    #[serde(default)]
    pub multicast_scouting: bool,
    /// Zenoh peers tell each other of further peers and connect to them.
    #[serde(default = "yes")]
    pub gossip: bool,
    #[serde(default = "default_lease_ms")]
    pub lease_ms: u64,
    #[serde(default = "default_reconnect_ms")]
    pub reconnect_ms: u64,
    #[serde(default, rename = "out")]
    pub outgoing: Vec<OutSpec>,
    #[serde(default, rename = "in")]
    pub incoming: Vec<InSpec>,
}

fn yes() -> bool {
    true
}
fn default_lease_ms() -> u64 {
    10_000
}
fn default_reconnect_ms() -> u64 {
    4_000
}

/// Where an incoming route takes samples from.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub enum Source {
    Station(String),
    /// Any station but this one.
    Any,
}

impl Source {
    pub fn as_str(&self) -> &str {
        match self {
            Source::Station(s) => s,
            Source::Any => "*",
        }
    }
    pub fn matches(&self, station: &str) -> bool {
        match self {
            Source::Station(s) => s == station,
            Source::Any => true,
        }
    }
}

/// One topic of one snake leaving this station.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OutRoute {
    pub topic: Topic,
    pub snake: u16,
    /// `srs/<station>/<snake>/<topic>`
    pub key: String,
}

/// One topic of one snake coming in.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InRoute {
    pub topic: Topic,
    pub snake: u16,
    pub from: Source,
    /// `srs/<from>/<snake>/<topic>`, `from` possibly `*`.
    pub key: String,
}

impl InRoute {
    /// The key of this route at one station (for history queries).
    pub fn key_at(&self, station: &str) -> String {
        data_key(station, self.snake, self.topic)
    }
}

/// A checked configuration: who this station is, how it reaches the others, what it bridges.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub station: String,
    pub mode: Mode,
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    pub multicast_scouting: bool,
    pub gossip: bool,
    pub lease_ms: u64,
    pub reconnect_ms: u64,
    pub out: Vec<OutRoute>,
    pub inbound: Vec<InRoute>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("bridge config: {0}")]
    Parse(String),
    #[error("bridge config: {field}: {message}")]
    Invalid { field: String, message: String },
}

fn invalid(field: impl Into<String>, message: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field: field.into(),
        message: message.into(),
    }
}

impl BridgeConfig {
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))
    }

    /// Checks every field and expands the routes. `default_station` stands in for a missing
    /// `station` (the host name), `default_snake` for missing `snakes` (the process's --snake).
    pub fn resolve(
        &self,
        default_station: Option<&str>,
        default_snake: u16,
    ) -> Result<Plan, ConfigError> {
        let station = match (&self.station, default_station) {
            (Some(s), _) => s.clone(),
            (None, Some(h)) => h.to_owned(),
            (None, None) => {
                return Err(invalid(
                    "station",
                    "missing, and the host name is no valid station name: set station = \"…\"",
                ));
            }
        };
        validate_station(&station).map_err(|e| invalid("station", e.to_string()))?;
        for (i, e) in self.listen.iter().enumerate() {
            check_endpoint(e).map_err(|m| invalid(format!("listen[{i}]"), m))?;
        }
        for (i, e) in self.connect.iter().enumerate() {
            check_endpoint(e).map_err(|m| invalid(format!("connect[{i}]"), m))?;
        }
        match self.mode {
            Mode::Client if self.connect.is_empty() && !self.multicast_scouting => {
                return Err(invalid(
                    "connect",
                    "client mode needs the router's endpoint (or multicast_scouting = true)",
                ));
            }
            Mode::Client if !self.listen.is_empty() => {
                return Err(invalid(
                    "listen",
                    "a client does not listen; use mode = \"peer\" to accept other stations",
                ));
            }
            Mode::Peer
                if self.listen.is_empty()
                    && self.connect.is_empty()
                    && !self.multicast_scouting =>
            {
                return Err(invalid(
                    "listen",
                    "a peer needs listen or connect endpoints, or multicast_scouting = true, to meet other stations",
                ));
            }
            _ => {}
        }
        for (field, v, lo, hi) in [
            ("lease_ms", self.lease_ms, 500, 3_600_000),
            ("reconnect_ms", self.reconnect_ms, 100, 3_600_000),
        ] {
            if !(lo..=hi).contains(&v) {
                return Err(invalid(field, format!("{v} is outside {lo}..={hi}")));
            }
        }
        if self.outgoing.is_empty() && self.incoming.is_empty() {
            return Err(invalid(
                "out",
                "nothing to bridge: give at least one [[out]] or [[in]] table",
            ));
        }
        // (topic, snake) → where it was first listed, to refuse one listed twice or both ways.
        let mut seen: BTreeMap<(Topic, u16), String> = BTreeMap::new();
        let mut out = Vec::new();
        for (i, o) in self.outgoing.iter().enumerate() {
            let field = format!("out[{i}]");
            let snakes = snakes(&o.snakes, default_snake, &field)?;
            for topic in topics(&o.topics, &field)? {
                for &snake in &snakes {
                    claim(&mut seen, topic, snake, &field)?;
                    out.push(OutRoute {
                        topic,
                        snake,
                        key: data_key(&station, snake, topic),
                    });
                }
            }
        }
        let mut inbound = Vec::new();
        for (i, s) in self.incoming.iter().enumerate() {
            let field = format!("in[{i}]");
            let from = if s.from == "*" {
                Source::Any
            } else {
                validate_station(&s.from)
                    .map_err(|e| invalid(format!("{field}.from"), e.to_string()))?;
                if s.from == station {
                    return Err(invalid(
                        format!("{field}.from"),
                        format!(
                            "{:?} is this station: a station does not bridge to itself",
                            s.from
                        ),
                    ));
                }
                Source::Station(s.from.clone())
            };
            let snakes = snakes(&s.snakes, default_snake, &field)?;
            for topic in topics(&s.topics, &field)? {
                for &snake in &snakes {
                    claim(&mut seen, topic, snake, &field)?;
                    inbound.push(InRoute {
                        topic,
                        snake,
                        key: data_key(from.as_str(), snake, topic),
                        from: from.clone(),
                    });
                }
            }
        }
        Ok(Plan {
            station,
            mode: self.mode,
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            multicast_scouting: self.multicast_scouting,
            gossip: self.gossip,
            lease_ms: self.lease_ms,
            reconnect_ms: self.reconnect_ms,
            out,
            inbound,
        })
    }
}

/// A topic of a snake has one source: listed once, in one direction.
fn claim(
    seen: &mut BTreeMap<(Topic, u16), String>,
    topic: Topic,
    snake: u16,
    field: &str,
) -> Result<(), ConfigError> {
    if let Some(first) = seen.get(&(topic, snake)) {
        return Err(invalid(
            field,
            format!(
                "{} is already bridged by {first}: a topic of a snake comes from one place, so it is listed once, either out or in",
                topic.service_name(snake)
            ),
        ));
    }
    seen.insert((topic, snake), field.to_owned());
    Ok(())
}

fn topics(names: &[String], field: &str) -> Result<Vec<Topic>, ConfigError> {
    if names.is_empty() {
        return Err(invalid(format!("{field}.topics"), "is empty"));
    }
    names
        .iter()
        .enumerate()
        .map(|(k, n)| {
            let f = || format!("{field}.topics[{k}]");
            let t: Topic = n.parse().map_err(|e: srs_msgs::TopicError| invalid(f(), e.to_string()))?;
            if t.is_global() {
                return Err(invalid(
                    f(),
                    format!(
                        "{n:?} is host-local: each station's supervisor reads its own heartbeats, and remote ones would be taken for local roles"
                    ),
                ));
            }
            Ok(t)
        })
        .collect()
}

fn snakes(sel: &Option<Vec<SnakeSel>>, default: u16, field: &str) -> Result<Vec<u16>, ConfigError> {
    let Some(sel) = sel else {
        return Ok(vec![default]);
    };
    if sel.is_empty() {
        return Err(invalid(format!("{field}.snakes"), "is empty"));
    }
    let mut v = Vec::new();
    for (k, s) in sel.iter().enumerate() {
        let f = format!("{field}.snakes[{k}]");
        match s {
            SnakeSel::One(n) => v.push(*n),
            SnakeSel::Range(r) => {
                let bad = || {
                    invalid(
                        &f,
                        format!("{r:?} is neither a snake id nor a range \"a-b\""),
                    )
                };
                let (a, b) = r.split_once('-').ok_or_else(bad)?;
                let a: u16 = a.trim().parse().map_err(|_| bad())?;
                let b: u16 = b.trim().parse().map_err(|_| bad())?;
                if a > b {
                    return Err(invalid(&f, format!("range {r:?} runs backwards")));
                }
                v.extend(a..=b);
            }
        }
    }
    let n = v.len();
    v.sort_unstable();
    v.dedup();
    if v.len() != n {
        return Err(invalid(format!("{field}.snakes"), "lists a snake twice"));
    }
    Ok(v)
}

/// Only TCP is built into the bridge (a smaller build; every lab network carries it).
fn check_endpoint(e: &str) -> Result<(), String> {
    let Some(addr) = e.strip_prefix("tcp/") else {
        return Err(format!(
            "{e:?}: only tcp/<host>:<port> endpoints are supported by this build"
        ));
    };
    let addr = addr.split('#').next().unwrap_or(addr);
    let (host, port) = addr
        .rsplit_once(':')
        .ok_or_else(|| format!("{e:?}: expected tcp/<host>:<port>"))?;
    if host.is_empty() || port.parse::<u16>().is_err() {
        return Err(format!(
            "{e:?}: expected tcp/<host>:<port> with a port 0..=65535"
        ));
    }
    Ok(())
}

impl Plan {
    /// The Zenoh session configuration (JSON5, which JSON is) for this plan.
    pub fn zenoh_config(&self) -> serde_json::Value {
        let mut connect = serde_json::json!({
            "endpoints": self.connect,
            "retry": {
                "period_init_ms": self.reconnect_ms.min(1000),
                "period_max_ms": self.reconnect_ms,
                "period_increase_factor": 2.0,
            },
        });
        if self.mode == Mode::Client {
            // Wait for the router rather than fail: the session is opened off the shell loop,
            // and a bridge that exited over a network outage would count towards the
            // supervisor's restart limit, whose safe state stops the snake.
            connect["timeout_ms"] = serde_json::json!(-1);
            connect["exit_on_failure"] = serde_json::json!(false);
        }
        serde_json::json!({
            "mode": self.mode.as_str(),
            "listen": {"endpoints": self.listen},
            "connect": connect,
            "scouting": {
                "multicast": {"enabled": self.multicast_scouting},
                "gossip": {"enabled": self.gossip},
            },
            // keep_alive 4: a keep-alive every lease/4, so a cut is noticed after one lease.
            "transport": {"link": {"tx": {"lease": self.lease_ms, "keep_alive": 4}}},
        })
    }

    /// Stations named by an [[in]] table (not `*`): a missing one degrades the bridge.
    pub fn expected_stations(&self) -> Vec<String> {
        let mut v: Vec<String> = self
            .inbound
            .iter()
            .filter_map(|r| match &r.from {
                Source::Station(s) => Some(s.clone()),
                Source::Any => None,
            })
            .collect();
        v.sort();
        v.dedup();
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = r#"
station = "a"
listen = ["tcp/10.77.0.1:7447"]
connect = ["tcp/10.77.0.2:7447"]
[[out]]
topics = ["state", "plan_request"]
snakes = [0, "2-3"]
[[in]]
from = "b"
topics = ["path"]
snakes = [0]
[[in]]
from = "*"
topics = ["state"]
snakes = ["8-9"]
"#;

    fn resolve(text: &str) -> Result<Plan, ConfigError> {
        BridgeConfig::parse(text)?.resolve(Some("host"), 5)
    }

    #[test]
    fn routes_expand_per_snake_and_topic() {
        let p = resolve(OK).unwrap();
        assert_eq!(p.station, "a");
        let out: Vec<&str> = p.out.iter().map(|r| r.key.as_str()).collect();
        assert_eq!(
            out,
            [
                "srs/a/0/state",
                "srs/a/2/state",
                "srs/a/3/state",
                "srs/a/0/plan_request",
                "srs/a/2/plan_request",
                "srs/a/3/plan_request"
            ]
        );
        let inb: Vec<&str> = p.inbound.iter().map(|r| r.key.as_str()).collect();
        assert_eq!(inb, ["srs/b/0/path", "srs/*/8/state", "srs/*/9/state"]);
        assert_eq!(p.inbound[1].key_at("c"), "srs/c/8/state");
        assert!(p.inbound[1].from.matches("zz") && !p.inbound[0].from.matches("c"));
        assert_eq!(p.expected_stations(), ["b"]);
        assert_eq!(p.mode, Mode::Peer);
        assert_eq!(p.lease_ms, 10_000);
    }

    #[test]
    fn defaults_come_from_the_process() {
        let p = resolve("connect = [\"tcp/h:1\"]\n[[out]]\ntopics = [\"state\"]\n").unwrap();
        assert_eq!(p.station, "host");
        assert_eq!(p.out[0].key, "srs/host/5/state");
        let e = BridgeConfig::parse("connect = [\"tcp/h:1\"]\n[[out]]\ntopics = [\"state\"]\n")
            .unwrap()
            .resolve(None, 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("station") && e.contains("host name"), "{e}");
    }

    #[test]
    fn bad_configs_name_the_field() {
        let cases: &[(&str, &str, &str)] = &[
            (
                "station = \"a\"",
                "station = \"a/b\"",
                "station: station name \"a/b\"",
            ),
            (
                "topics = [\"path\"]",
                "topics = [\"heartbeat\"]",
                "in[0].topics[0]: \"heartbeat\" is host-local",
            ),
            (
                "topics = [\"path\"]",
                "topics = [\"paht\"]",
                "in[0].topics[0]: unknown topic \"paht\"",
            ),
            (
                "topics = [\"path\"]",
                "topics = [\"state\"]",
                "already bridged by out[0]",
            ),
            (
                "from = \"b\"",
                "from = \"a\"",
                "in[0].from: \"a\" is this station",
            ),
            (
                "snakes = [0, \"2-3\"]",
                "snakes = [\"3-2\"]",
                "out[0].snakes[0]: range \"3-2\" runs backwards",
            ),
            (
                "snakes = [0, \"2-3\"]",
                "snakes = [\"x\"]",
                "out[0].snakes[0]: \"x\" is neither",
            ),
            (
                "snakes = [0, \"2-3\"]",
                "snakes = [2, \"2-3\"]",
                "out[0].snakes: lists a snake twice",
            ),
            (
                "snakes = [0, \"2-3\"]",
                "snakes = []",
                "out[0].snakes: is empty",
            ),
            (
                "connect = [\"tcp/10.77.0.2:7447\"]",
                "connect = [\"udp/10.77.0.2:7447\"]",
                "connect[0]: \"udp/10.77.0.2:7447\": only tcp/",
            ),
            (
                "connect = [\"tcp/10.77.0.2:7447\"]",
                "connect = [\"tcp/10.77.0.2\"]",
                "connect[0]",
            ),
            (
                "listen = [\"tcp/10.77.0.1:7447\"]",
                "listen = [\"tcp/10.77.0.1:99999\"]",
                "listen[0]",
            ),
            (
                "station = \"a\"",
                "station = \"a\"\nlease_ms = 10",
                "lease_ms: 10 is outside",
            ),
            (
                "station = \"a\"",
                "station = \"a\"\nmode = \"router\"",
                "unknown variant `router`",
            ),
            (
                "station = \"a\"",
                "station = \"a\"\nmode = \"client\"",
                "listen: a client does not listen",
            ),
            (
                "station = \"a\"",
                "station = \"a\"\ncolour = 1",
                "unknown field `colour`",
            ),
        ];
        for (from, to, want) in cases {
            assert!(OK.contains(from), "{from}");
            let e = resolve(&OK.replacen(from, to, 1)).unwrap_err().to_string();
            assert!(e.contains(want), "{to}: got {e}");
        }
        let e = resolve("station = \"a\"\n[[out]]\ntopics = [\"state\"]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("a peer needs listen or connect"), "{e}");
        let e = resolve("station = \"a\"\nconnect = [\"tcp/h:1\"]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("nothing to bridge"), "{e}");
        let e = resolve("station = \"a\"\nmode = \"client\"\n[[out]]\ntopics = [\"state\"]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("client mode needs the router"), "{e}");
    }

    #[test]
    fn shipped_configs_resolve() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../deploy/config");
        for f in ["bridge-station.toml", "bridge-monitor.toml"] {
            let text = std::fs::read_to_string(format!("{dir}/{f}")).unwrap();
            let p = BridgeConfig::parse(&text)
                .and_then(|c| c.resolve(Some("host"), 3))
                .unwrap_or_else(|e| panic!("{f}: {e}"));
            assert_eq!(p.station, "host", "{f}");
            zenoh::Config::from_json5(&p.zenoh_config().to_string()).unwrap();
        }
    }

    #[test]
    fn zenoh_config_carries_the_settings() {
        let p = resolve(&OK.replace(
            "station = \"a\"",
            "station = \"a\"\nlease_ms = 2000\nreconnect_ms = 500",
        ))
        .unwrap();
        let z = p.zenoh_config();
        assert_eq!(z["mode"], "peer");
        assert_eq!(z["listen"]["endpoints"][0], "tcp/10.77.0.1:7447");
        assert_eq!(z["connect"]["endpoints"][0], "tcp/10.77.0.2:7447");
        assert_eq!(z["connect"]["retry"]["period_max_ms"], 500);
        assert_eq!(z["connect"]["retry"]["period_init_ms"], 500);
        assert_eq!(z["transport"]["link"]["tx"]["lease"], 2000);
        assert_eq!(z["scouting"]["multicast"]["enabled"], false);
        // What zenoh itself accepts.
        zenoh::Config::from_json5(&z.to_string()).unwrap();
        let c = resolve("station = \"c\"\nmode = \"client\"\nconnect = [\"tcp/r:7447\"]\n[[out]]\ntopics = [\"state\"]\n").unwrap();
        let z = c.zenoh_config();
        assert_eq!(z["mode"], "client");
        assert_eq!(z["connect"]["timeout_ms"], -1);
        zenoh::Config::from_json5(&z.to_string()).unwrap();
    }
}
