//! The bridge role's configuration file and the routes it resolves to.
//!
//! ```toml
//! station = "lab-a"                   # this base station in key expressions (default: host name)
//! mode = "peer"                       # peer | client (client: through a Zenoh router)
//! listen = ["tls/10.0.0.1:7447"]      # where other stations connect (peer mode; default none)
//! connect = ["tls/10.0.0.2:7447"]     # stations (or the router) to connect to
//! multicast_scouting = false          # find peers on the LAN by UDP multicast (default off)
//! gossip = false                      # dial the peers other peers tell of (default off)
//! lease_ms = 10000                    # a silent link is declared dead after this
//! keep_alive = 4                      # keep-alives per lease
//! reconnect_ms = 4000                 # longest wait between reconnection attempts
//!
//! [tls]                               # required once any endpoint is not loopback
//! root_ca = "certs/ca.pem"            # the CA every station's certificate is signed by
//! cert = "certs/lab-a.pem"            # this station's certificate (common name = station)
//! key = "certs/lab-a.key"             # its private key (owner-only file)
//!
//! [auth]                              # user/password, required with [tls]
//! user = "lab-a"                      # presented when this station connects
//! password_file = "certs/lab-a.password" # owner-only file holding the password
//! dictionary_file = "certs/passwords" # user:password lines checked when others connect here
//!
//! [[out]]                             # local iceoryx2 → Zenoh, as srs/<station>/<snake>/<topic>
//! topics = ["state", "plan_request"]
//! snakes = [0, "4-7"]                 # default: the snake of the process (--snake)
//!
//! [[in]]                              # Zenoh → local iceoryx2
//! from = "lab-b"                      # a station, or "*" for any other station
//! topics = ["path"]
//! allow_actuation = true              # needed for command, steering, path, plan_request
//! snakes = [0]
//! ```
//!
//! Relative file names are taken from the directory of the config file.
//!
//! Security: an endpoint that is not on the loopback interface needs `tls/` endpoints with
//! mutual TLS (`[tls]`) and user/password authentication (`[auth]`), or the config is refused.
//! A topic that moves the snake (see [`ACTUATION`]) comes in only from a named station, over TLS
//! (the certificate's common name is what names the sending station), and with
//! `allow_actuation = true`. Zenoh's access control then admits, per remote station, puts only
//! on the keys the `[[in]]` tables take from it (see [`Plan::zenoh_config`]).
//!
//! Zenoh peers do not forward for each other: two stations that exchange topics must be
//! connected directly (a `connect` on one side, gossip or multicast scouting), or both be
//! clients of one router.

use crate::keys::{data_key, station_token, validate_station};
use serde::Deserialize;
use serde_json::json;
use srs_msgs::Topic;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Topics that move the snake: bridged in only with `allow_actuation = true`, from a named
/// station, over TLS.
pub const ACTUATION: [Topic; 4] = [
    Topic::Command,
    Topic::Steering,
    Topic::Path,
    Topic::PlanRequest,
];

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
    /// Lets the actuation topics of this table in (see [`ACTUATION`]).
    #[serde(default)]
    pub allow_actuation: bool,
}

/// `[tls]`: mutual TLS with certificates of one CA.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsSpec {
    pub root_ca: PathBuf,
    pub cert: PathBuf,
    pub key: PathBuf,
    /// Check that a listening station's certificate names the host dialled (its SANs).
    #[serde(default = "yes")]
    pub verify_name: bool,
}

/// `[auth]`: Zenoh user/password authentication.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthSpec {
    #[serde(default)]
    pub user: Option<String>,
    #[serde(default)]
    pub password_file: Option<PathBuf>,
    #[serde(default)]
    pub dictionary_file: Option<PathBuf>,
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
    /// Zenoh peers tell each other of further peers and connect to them. Off by default: a
    /// station dials only the endpoints it lists, so each link has one dialling side.
    #[serde(default)]
    pub gossip: bool,
    #[serde(default = "default_lease_ms")]
    pub lease_ms: u64,
    /// Keep-alives sent per lease.
    #[serde(default = "default_keep_alive")]
    pub keep_alive: u32,
    #[serde(default = "default_reconnect_ms")]
    pub reconnect_ms: u64,
    #[serde(default)]
    pub tls: Option<TlsSpec>,
    #[serde(default)]
    pub auth: Option<AuthSpec>,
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
fn default_keep_alive() -> u32 {
    4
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
    pub keep_alive: u32,
    pub reconnect_ms: u64,
    pub tls: Option<TlsSpec>,
    pub auth: Option<AuthSpec>,
    /// The password of `auth.user`, once [`Plan::load_secrets`] has read it.
    pub password: Option<Secret>,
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
        let mut remote = None;
        for (list, name) in [(&self.listen, "listen"), (&self.connect, "connect")] {
            for (i, e) in list.iter().enumerate() {
                let field = format!("{name}[{i}]");
                let ep = check_endpoint(e).map_err(|m| invalid(&field, m))?;
                if ep.tls && self.tls.is_none() {
                    return Err(invalid(
                        "tls",
                        format!(
                            "missing: {field} {e:?} is a tls/ endpoint, which needs [tls] root_ca, cert and key"
                        ),
                    ));
                }
                if self.tls.is_some() && !ep.tls {
                    return Err(invalid(
                        &field,
                        format!(
                            "{e:?}: with [tls] every endpoint is tls/ (plain TCP would bypass the certificates)"
                        ),
                    ));
                }
                if !ep.loopback && remote.is_none() {
                    remote = Some(format!("{field} {e:?} is not on the loopback interface"));
                }
            }
        }
        if self.multicast_scouting && remote.is_none() {
            remote = Some("multicast_scouting = true reaches the network".to_owned());
        }
        self.check_security(remote.as_deref())?;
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
            ("keep_alive", u64::from(self.keep_alive), 1, 16),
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
            let topics = topics(&s.topics, &field)?;
            check_actuation(s, &topics, &field, self.tls.is_some(), self.mode)?;
            for topic in topics {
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
            keep_alive: self.keep_alive,
            reconnect_ms: self.reconnect_ms,
            tls: self.tls.clone(),
            auth: self.auth.clone(),
            password: None,
            out,
            inbound,
        })
    }

    /// Takes relative file names (`[tls]`, `[auth]`) from `dir`, the config file's directory.
    pub fn relative_to(mut self, dir: &Path) -> Self {
        let fix = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = dir.join(&*p);
            }
        };
        if let Some(t) = &mut self.tls {
            fix(&mut t.root_ca);
            fix(&mut t.cert);
            fix(&mut t.key);
        }
        if let Some(a) = &mut self.auth {
            for p in [&mut a.password_file, &mut a.dictionary_file]
                .into_iter()
                .flatten()
            {
                fix(p);
            }
        }
        self
    }

    /// `remote`: why the station reaches beyond this host, if it does. Then mutual TLS and
    /// user/password authentication are required: a password to dial, a dictionary to be dialled.
    fn check_security(&self, remote: Option<&str>) -> Result<(), ConfigError> {
        if let Some(a) = &self.auth {
            if a.user.is_some() != a.password_file.is_some() {
                return Err(invalid(
                    if a.user.is_some() {
                        "auth.password_file"
                    } else {
                        "auth.user"
                    },
                    "auth.user and auth.password_file go together (the user this station presents when it connects)",
                ));
            }
            if let Some(u) = &a.user {
                validate_station(u).map_err(|e| invalid("auth.user", e.to_string()))?;
            }
            if a.user.is_none() && a.dictionary_file.is_none() {
                return Err(invalid(
                    "auth",
                    "is empty: give user and password_file, dictionary_file, or both",
                ));
            }
        }
        let Some(why) = remote else {
            return Ok(());
        };
        if self.tls.is_none() {
            return Err(invalid(
                "tls",
                format!(
                    "missing: {why}, so mutual TLS is required: tls/ endpoints and a [tls] table with root_ca, cert and key (make them with `srs-bridge certs`)"
                ),
            ));
        }
        let Some(auth) = &self.auth else {
            return Err(invalid(
                "auth",
                format!(
                    "missing: {why}, so user/password authentication is required: an [auth] table with user and password_file (to connect) and dictionary_file (to be connected to)"
                ),
            ));
        };
        let dials = !self.connect.is_empty() || self.multicast_scouting || self.gossip;
        if dials && auth.user.is_none() {
            return Err(invalid(
                "auth.user",
                format!(
                    "missing: {why} and this station connects to others, so it needs auth.user and auth.password_file"
                ),
            ));
        }
        let accepts =
            self.mode == Mode::Peer && (!self.listen.is_empty() || self.multicast_scouting);
        if accepts && auth.dictionary_file.is_none() {
            return Err(invalid(
                "auth.dictionary_file",
                format!(
                    "missing: {why} and other stations connect to this one, so it needs auth.dictionary_file (the user:password lines it accepts)"
                ),
            ));
        }
        Ok(())
    }
}

/// An `[[in]]` table takes an actuation topic only with `allow_actuation = true`, from a named
/// station, over TLS (only a certificate authenticates which station sent it).
fn check_actuation(
    spec: &InSpec,
    topics: &[Topic],
    field: &str,
    tls: bool,
    mode: Mode,
) -> Result<(), ConfigError> {
    let mut any = false;
    for (k, t) in topics.iter().enumerate() {
        if !ACTUATION.contains(t) {
            continue;
        }
        any = true;
        let f = format!("{field}.topics[{k}]");
        let name = t.as_str();
        if !spec.allow_actuation {
            return Err(invalid(
                f,
                format!(
                    "{name:?} moves the snake: it is bridged in only with allow_actuation = true in this [[in]] table"
                ),
            ));
        }
        if spec.from == "*" {
            return Err(invalid(
                format!("{field}.from"),
                format!(
                    "\"*\" cannot bring in {name:?}, which moves the snake: name the one station it comes from"
                ),
            ));
        }
        if mode == Mode::Client {
            return Err(invalid(
                f,
                format!(
                    "{name:?} moves the snake: a client receives it through the router, whose certificate is all it sees, so it cannot tell which station sent it; bridge it between peers"
                ),
            ));
        }
        if !tls {
            return Err(invalid(
                f,
                format!(
                    "{name:?} moves the snake: it comes in only over TLS ([tls] and tls/ endpoints), since only the certificate's common name authenticates station {:?}",
                    spec.from
                ),
            ));
        }
    }
    if spec.allow_actuation && !any {
        return Err(invalid(
            format!("{field}.allow_actuation"),
            "is true but none of the table's topics moves the snake (command, steering, path, plan_request)",
        ));
    }
    Ok(())
}

/// Reads a secret file (password, dictionary) that only its owner may read: a regular file, no
/// symlink, owned by this user, no group or other permissions.
pub fn read_private_file(path: &Path) -> Result<String, String> {
    use std::io::Read;
    use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
    let shown = path.display();
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .open(path)
        .map_err(|e| format!("{shown}: {e}"))?;
    let m = f.metadata().map_err(|e| format!("{shown}: {e}"))?;
    if !m.is_file() {
        return Err(format!("{shown}: not a regular file"));
    }
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    if m.uid() != me {
        return Err(format!(
            "{shown}: owned by uid {}, not by this user (uid {me})",
            m.uid()
        ));
    }
    if m.mode() & 0o077 != 0 {
        return Err(format!(
            "{shown}: mode {:04o} lets others read it; it must be readable by its owner only (chmod 600)",
            m.mode() & 0o7777
        ));
    }
    const MAX: u64 = 64 * 1024;
    if m.len() > MAX {
        return Err(format!(
            "{shown}: {} bytes, more than the {MAX} a secret file may hold",
            m.len()
        ));
    }
    let mut text = String::new();
    f.read_to_string(&mut text)
        .map_err(|e| format!("{shown}: {e}"))?;
    Ok(text)
}

/// A password kept out of `Debug` output.
#[derive(Clone, PartialEq, Eq)]
pub struct Secret(pub String);

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Secret(…)")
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

/// A checked endpoint.
struct Endpoint {
    tls: bool,
    loopback: bool,
}

/// TCP (loopback) and TLS are built into the bridge.
fn check_endpoint(e: &str) -> Result<Endpoint, String> {
    let (tls, addr) = if let Some(a) = e.strip_prefix("tcp/") {
        (false, a)
    } else if let Some(a) = e.strip_prefix("tls/") {
        (true, a)
    } else {
        return Err(format!(
            "{e:?}: only tcp/<host>:<port> and tls/<host>:<port> endpoints are supported by this build"
        ));
    };
    let addr = addr.split('#').next().unwrap_or(addr);
    let (host, port) = addr
        .rsplit_once(':')
        .ok_or_else(|| format!("{e:?}: expected tcp/<host>:<port> or tls/<host>:<port>"))?;
    if host.is_empty() || port.parse::<u16>().is_err() {
        return Err(format!(
            "{e:?}: expected <host>:<port> with a port 0..=65535"
        ));
    }
    Ok(Endpoint {
        tls,
        loopback: is_loopback(host),
    })
}

/// `127.0.0.0/8`, `::1` and `localhost`; anything else (a name, `0.0.0.0`) may reach the network.
fn is_loopback(host: &str) -> bool {
    let h = host.trim_start_matches('[').trim_end_matches(']');
    h == "localhost"
        || h.parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

impl Plan {
    /// The Zenoh session configuration (JSON5, which JSON is) for this plan; the password is
    /// in it once [`Plan::load_secrets`] has run.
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
        let mut z = json!({
            "mode": self.mode.as_str(),
            "listen": {"endpoints": self.listen},
            "connect": connect,
            "scouting": {
                "multicast": {"enabled": self.multicast_scouting},
                "gossip": {"enabled": self.gossip},
            },
            // The same lease on every station: a cut link is noticed after one lease (the
            // remote's), with `keep_alive` keep-alives per lease.
            "transport": {"link": {"tx": {"lease": self.lease_ms, "keep_alive": self.keep_alive}}},
            "access_control": self.access_control(),
        });
        if let Some(t) = &self.tls {
            let (ca, cert, key) = (
                t.root_ca.display().to_string(),
                t.cert.display().to_string(),
                t.key.display().to_string(),
            );
            z["transport"]["link"]["protocols"] = json!(["tls"]);
            z["transport"]["link"]["tls"] = json!({
                "root_ca_certificate": ca,
                "listen_certificate": cert,
                "listen_private_key": key,
                "connect_certificate": cert,
                "connect_private_key": key,
                "enable_mtls": true,
                "verify_name_on_connect": t.verify_name,
            });
        }
        if let Some(a) = &self.auth {
            let mut u = json!({});
            if let (Some(user), Some(pw)) = (&a.user, &self.password) {
                u["user"] = json!(user);
                u["password"] = json!(pw.0);
            }
            if let Some(d) = &a.dictionary_file {
                u["dictionary_file"] = json!(d.display().to_string());
            }
            z["transport"]["auth"] = json!({"usrpwd": u});
        }
        z
    }

    /// Zenoh access control: everything is denied but what this plan needs. Any peer may
    /// subscribe and query (what goes out is what the `[[out]]` tables publish anyway); only
    /// what the `[[in]]` tables take may be written here (puts, history replies, queryables,
    /// liveliness tokens), and with TLS a named station's keys only by the peer whose
    /// certificate bears its name as common name.
    pub fn access_control(&self) -> serde_json::Value {
        const ALL: [&str; 9] = [
            "put",
            "delete",
            "declare_subscriber",
            "query",
            "reply",
            "declare_queryable",
            "liveliness_token",
            "liveliness_query",
            "declare_liveliness_subscriber",
        ];
        let mut rules = vec![
            json!({"id": "egress", "messages": ALL, "flows": ["egress"], "permission": "allow",
                   "key_exprs": ["srs/**"]}),
            json!({"id": "read", "flows": ["ingress"], "permission": "allow",
                   "messages": ["declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query"],
                   "key_exprs": ["srs/**"]}),
        ];
        let mut subjects = vec![json!({"id": "any"})];
        let mut policies = vec![json!({"rules": ["egress", "read"], "subjects": ["any"]})];
        // Keys written by each source: a named station (bound to its certificate with TLS), or any.
        let mut writes: BTreeMap<&Source, Vec<String>> = BTreeMap::new();
        for r in &self.inbound {
            writes.entry(&r.from).or_default().push(r.key.clone());
        }
        for (n, (from, keys)) in writes.into_iter().enumerate() {
            let id = format!("in{n}");
            let station = from.as_str();
            rules.push(
                json!({"id": format!("{id}-data"), "flows": ["ingress"], "permission": "allow",
                "messages": ["put", "reply"], "key_exprs": keys}),
            );
            rules.push(
                json!({"id": format!("{id}-decl"), "flows": ["ingress"], "permission": "allow",
                "messages": ["declare_queryable", "liveliness_token"],
                "key_exprs": [format!("srs/{station}/**"), station_token(station)]}),
            );
            let subject = match from {
                // A client sees only its router's certificate: there, the router's own access
                // control is what binds a station to its keys.
                Source::Station(s) if self.tls.is_some() && self.mode == Mode::Peer => {
                    subjects.push(json!({"id": format!("cn-{s}"), "cert_common_names": [s]}));
                    format!("cn-{s}")
                }
                _ => "any".to_owned(),
            };
            policies.push(json!({"rules": [format!("{id}-data"), format!("{id}-decl")], "subjects": [subject]}));
        }
        json!({
            "enabled": true,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        })
    }

    /// Reads the password file of `[auth]` (owner-only), and checks that the dictionary and the
    /// TLS key are owner-only too.
    pub fn load_secrets(&mut self) -> Result<(), ConfigError> {
        if let Some(t) = &self.tls {
            read_private_file(&t.key).map_err(|e| invalid("tls.key", e))?;
            for (f, p) in [("tls.root_ca", &t.root_ca), ("tls.cert", &t.cert)] {
                std::fs::metadata(p).map_err(|e| invalid(f, format!("{}: {e}", p.display())))?;
            }
        }
        if let Some(a) = &self.auth {
            if let Some(d) = &a.dictionary_file {
                let text = read_private_file(d).map_err(|e| invalid("auth.dictionary_file", e))?;
                for (n, l) in text.lines().enumerate() {
                    let l = l.trim();
                    if !l.is_empty()
                        && !l
                            .split_once(':')
                            .is_some_and(|(u, p)| !u.trim().is_empty() && !p.trim().is_empty())
                    {
                        return Err(invalid(
                            "auth.dictionary_file",
                            format!("{} line {}: expected user:password", d.display(), n + 1),
                        ));
                    }
                }
            }
            if let Some(p) = &a.password_file {
                let text = read_private_file(p).map_err(|e| invalid("auth.password_file", e))?;
                let pw = text.trim_end_matches(['\n', '\r']);
                if pw.is_empty() || pw.contains('\n') {
                    return Err(invalid(
                        "auth.password_file",
                        format!("{}: expected the password alone on one line", p.display()),
                    ));
                }
                self.password = Some(Secret(pw.to_owned()));
            }
        }
        Ok(())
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
listen = ["tls/10.77.0.1:7447"]
connect = ["tls/10.77.0.2:7447"]
[tls]
root_ca = "ca.pem"
cert = "a.pem"
key = "a.key"
[auth]
user = "a"
password_file = "a.password"
dictionary_file = "passwords"
[[out]]
topics = ["state", "plan_request"]
snakes = [0, "2-3"]
[[in]]
from = "b"
topics = ["path"]
allow_actuation = true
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
        let p =
            resolve("connect = [\"tcp/127.0.0.1:1\"]\n[[out]]\ntopics = [\"state\"]\n").unwrap();
        assert_eq!(p.station, "host");
        assert_eq!(p.out[0].key, "srs/host/5/state");
        let e =
            BridgeConfig::parse("connect = [\"tcp/127.0.0.1:1\"]\n[[out]]\ntopics = [\"state\"]\n")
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
                "topics = [\"path\"]\nallow_actuation = true",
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
                "connect = [\"tls/10.77.0.2:7447\"]",
                "connect = [\"udp/10.77.0.2:7447\"]",
                "connect[0]: \"udp/10.77.0.2:7447\": only tcp/<host>:<port> and tls/",
            ),
            (
                "connect = [\"tls/10.77.0.2:7447\"]",
                "connect = [\"tls/10.77.0.2\"]",
                "connect[0]",
            ),
            (
                "listen = [\"tls/10.77.0.1:7447\"]",
                "listen = [\"tls/10.77.0.1:99999\"]",
                "listen[0]",
            ),
            (
                "connect = [\"tls/10.77.0.2:7447\"]",
                "connect = [\"tcp/10.77.0.2:7447\"]",
                "connect[0]: \"tcp/10.77.0.2:7447\": with [tls] every endpoint is tls/",
            ),
            (
                "topics = [\"state\"]\nsnakes = [\"8-9\"]",
                "topics = [\"state\", \"command\"]\nsnakes = [\"8-9\"]",
                "in[1].topics[1]: \"command\" moves the snake: it is bridged in only with allow_actuation = true",
            ),
            (
                "topics = [\"state\"]\nsnakes = [\"8-9\"]",
                "topics = [\"steering\"]\nallow_actuation = true\nsnakes = [\"8-9\"]",
                "in[1].from: \"*\" cannot bring in \"steering\"",
            ),
            (
                "topics = [\"state\"]\nsnakes = [\"8-9\"]",
                "topics = [\"state\"]\nallow_actuation = true\nsnakes = [\"8-9\"]",
                "in[1].allow_actuation: is true but none",
            ),
            (
                "user = \"a\"\n",
                "",
                "auth.user: auth.user and auth.password_file go together",
            ),
            (
                "keep_alive = 4",
                "keep_alive = 0",
                "keep_alive: 0 is outside",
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
        let ok = OK.replace("station = \"a\"", "station = \"a\"\nkeep_alive = 4");
        for (from, to, want) in cases {
            assert!(ok.contains(from), "{from}");
            let e = resolve(&ok.replacen(from, to, 1)).unwrap_err().to_string();
            assert!(e.contains(want), "{to}: got {e}");
        }
        let e = resolve("station = \"a\"\n[[out]]\ntopics = [\"state\"]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("a peer needs listen or connect"), "{e}");
        // Beyond loopback: TLS, then user/password, each named when missing.
        let plain =
            "station = \"a\"\nlisten = [\"tcp/0.0.0.0:7447\"]\n[[out]]\ntopics = [\"state\"]\n";
        let e = resolve(plain).unwrap_err().to_string();
        assert_eq!(
            e,
            "bridge config: tls: missing: listen[0] \"tcp/0.0.0.0:7447\" is not on the loopback interface, so mutual TLS is required: tls/ endpoints and a [tls] table with root_ca, cert and key (make them with `srs-bridge certs`)"
        );
        let tls = "[tls]\nroot_ca = \"ca\"\ncert = \"c\"\nkey = \"k\"\n";
        let no_auth = format!(
            "station = \"a\"\nlisten = [\"tls/10.0.0.1:7447\"]\n{tls}[[out]]\ntopics = [\"state\"]\n"
        );
        let e = resolve(&no_auth).unwrap_err().to_string();
        assert!(e.starts_with("bridge config: auth: missing: listen[0] \"tls/10.0.0.1:7447\" is not on the loopback interface, so user/password authentication is required"), "{e}");
        let dials = format!(
            "station = \"a\"\nconnect = [\"tls/10.0.0.2:7447\"]\n{tls}[auth]\ndictionary_file = \"d\"\n[[out]]\ntopics = [\"state\"]\n"
        );
        let e = resolve(&dials).unwrap_err().to_string();
        assert!(e.starts_with("bridge config: auth.user: missing:"), "{e}");
        let listens = format!(
            "station = \"a\"\nlisten = [\"tls/10.0.0.1:7447\"]\n{tls}[auth]\nuser = \"a\"\npassword_file = \"p\"\n[[out]]\ntopics = [\"state\"]\n"
        );
        let e = resolve(&listens).unwrap_err().to_string();
        assert!(
            e.starts_with("bridge config: auth.dictionary_file: missing:"),
            "{e}"
        );
        let multicast =
            "station = \"a\"\nmulticast_scouting = true\n[[out]]\ntopics = [\"state\"]\n";
        let e = resolve(multicast).unwrap_err().to_string();
        assert!(
            e.contains("tls: missing: multicast_scouting = true reaches the network"),
            "{e}"
        );
        let tls_without =
            "station = \"a\"\nlisten = [\"tls/127.0.0.1:7447\"]\n[[out]]\ntopics = [\"state\"]\n";
        let e = resolve(tls_without).unwrap_err().to_string();
        assert!(
            e.contains("tls: missing: listen[0] \"tls/127.0.0.1:7447\" is a tls/ endpoint"),
            "{e}"
        );
        // Loopback needs neither; but an actuation topic needs TLS wherever it comes from.
        let lo = "station = \"a\"\nlisten = [\"tcp/127.0.0.1:7447\"]\nconnect = [\"tcp/[::1]:7448\", \"tcp/localhost:7449\"]\n[[in]]\nfrom = \"b\"\ntopics = [\"state\"]\n";
        resolve(lo).unwrap();
        let e = resolve(&lo.replace("[\"state\"]", "[\"path\"]\nallow_actuation = true"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("in[0].topics[0]: \"path\" moves the snake: it comes in only over TLS"),
            "{e}"
        );
        let client = format!(
            "station = \"a\"\nmode = \"client\"\nconnect = [\"tls/10.0.0.2:7447\"]\n{tls}[auth]\nuser = \"a\"\npassword_file = \"p\"\n[[in]]\nfrom = \"b\"\ntopics = [\"command\"]\nallow_actuation = true\n"
        );
        let e = resolve(&client).unwrap_err().to_string();
        assert!(e.contains("in[0].topics[0]: \"command\" moves the snake: a client receives it through the router"), "{e}");
        let e = resolve("station = \"a\"\nconnect = [\"tcp/127.0.0.1:1\"]\n")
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
        let mut p = resolve(&OK.replace(
            "station = \"a\"",
            "station = \"a\"\nlease_ms = 1000\nkeep_alive = 4\nreconnect_ms = 500",
        ))
        .unwrap();
        p.password = Some(Secret("pw".into()));
        let z = p.zenoh_config();
        assert_eq!(z["mode"], "peer");
        assert_eq!(z["listen"]["endpoints"][0], "tls/10.77.0.1:7447");
        assert_eq!(z["connect"]["endpoints"][0], "tls/10.77.0.2:7447");
        assert_eq!(z["connect"]["retry"]["period_max_ms"], 500);
        assert_eq!(z["connect"]["retry"]["period_init_ms"], 500);
        assert_eq!(z["transport"]["link"]["tx"]["lease"], 1000);
        assert_eq!(z["transport"]["link"]["tx"]["keep_alive"], 4);
        assert_eq!(z["scouting"]["multicast"]["enabled"], false);
        assert_eq!(z["scouting"]["gossip"]["enabled"], false);
        let link = &z["transport"]["link"];
        assert_eq!(link["protocols"], json!(["tls"]));
        assert_eq!(link["tls"]["enable_mtls"], true);
        assert_eq!(link["tls"]["root_ca_certificate"], "ca.pem");
        assert_eq!(link["tls"]["connect_private_key"], "a.key");
        let u = &z["transport"]["auth"]["usrpwd"];
        assert_eq!(
            (u["user"].as_str(), u["password"].as_str()),
            (Some("a"), Some("pw"))
        );
        assert_eq!(u["dictionary_file"], "passwords");
        // Access control: b's certificate alone may write b's path; any station its own state.
        let acl = &z["access_control"];
        assert_eq!(acl["enabled"], true);
        assert_eq!(acl["default_permission"], "deny");
        let rule = |id: &str| {
            acl["rules"]
                .as_array()
                .unwrap()
                .iter()
                .find(|r| r["id"] == id)
                .cloned()
                .unwrap()
        };
        assert_eq!(rule("in0-data")["key_exprs"], json!(["srs/b/0/path"]));
        assert_eq!(
            rule("in1-data")["key_exprs"],
            json!(["srs/*/8/state", "srs/*/9/state"])
        );
        assert_eq!(rule("in0-data")["messages"], json!(["put", "reply"]));
        let policies = acl["policies"].as_array().unwrap();
        assert!(
            policies.contains(&json!({"rules": ["in0-data", "in0-decl"], "subjects": ["cn-b"]})),
            "{acl}"
        );
        assert!(
            policies.contains(&json!({"rules": ["in1-data", "in1-decl"], "subjects": ["any"]})),
            "{acl}"
        );
        assert!(
            acl["subjects"]
                .as_array()
                .unwrap()
                .contains(&json!({"id": "cn-b", "cert_common_names": ["b"]}))
        );
        // What zenoh itself accepts.
        zenoh::Config::from_json5(&z.to_string()).unwrap();
        let c = resolve("station = \"c\"\nmode = \"client\"\nconnect = [\"tcp/127.0.0.1:7447\"]\n[[out]]\ntopics = [\"state\"]\n").unwrap();
        let z = c.zenoh_config();
        assert_eq!(z["mode"], "client");
        assert_eq!(z["connect"]["timeout_ms"], -1);
        assert!(z["transport"]["link"].get("tls").is_none());
        zenoh::Config::from_json5(&z.to_string()).unwrap();
    }

    /// Zenoh builds its access control from the rules at open (it refuses bad ones only then).
    #[test]
    fn zenoh_opens_with_the_access_control() {
        let p = resolve("station = \"a\"\nlisten = [\"tcp/127.0.0.1:0\"]\n[[in]]\nfrom = \"b\"\ntopics = [\"state\"]\n[[in]]\nfrom = \"*\"\ntopics = [\"telemetry\"]\n").unwrap();
        let cfg = zenoh::Config::from_json5(&p.zenoh_config().to_string()).unwrap();
        let s = zenoh::Wait::wait(zenoh::open(cfg)).unwrap();
        zenoh::Wait::wait(s.close()).unwrap();
    }

    #[test]
    fn secrets_are_owner_only() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("srs-bridge-secrets-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir(&dir).unwrap();
        let f = dir.join("pw");
        std::fs::write(&f, "s3cret\n").unwrap();
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = read_private_file(&f).unwrap_err();
        assert!(
            e.ends_with(
                "mode 0644 lets others read it; it must be readable by its owner only (chmod 600)"
            ),
            "{e}"
        );
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(read_private_file(&f).unwrap(), "s3cret\n");
        let link = dir.join("link");
        std::os::unix::fs::symlink(&f, &link).unwrap();
        let e = read_private_file(&link).unwrap_err();
        assert!(e.contains("link"), "{e}");
        // Through the plan: the password comes from the file, and a bad dictionary is named.
        std::fs::write(dir.join("dict"), "a:x\nnonsense\n").unwrap();
        std::fs::set_permissions(dir.join("dict"), std::fs::Permissions::from_mode(0o600)).unwrap();
        let text = "station = \"a\"\nconnect = [\"tcp/127.0.0.1:1\"]\n[auth]\nuser = \"a\"\npassword_file = \"pw\"\n[[out]]\ntopics = [\"state\"]\n";
        let mut p = BridgeConfig::parse(text)
            .unwrap()
            .relative_to(&dir)
            .resolve(None, 0)
            .unwrap();
        p.load_secrets().unwrap();
        assert_eq!(p.password, Some(Secret("s3cret".into())));
        assert_eq!(format!("{:?}", p.password), "Some(Secret(…))");
        let text = text.replace("[auth]\n", "[auth]\ndictionary_file = \"dict\"\n");
        let mut p = BridgeConfig::parse(&text)
            .unwrap()
            .relative_to(&dir)
            .resolve(None, 0)
            .unwrap();
        let e = p.load_secrets().unwrap_err().to_string();
        assert!(
            e.contains("auth.dictionary_file") && e.contains("line 2: expected user:password"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
