//! What the bridge tells `srs ps`: its routes with counters, and the remote stations it hears.
//!
//! The bridge answers `ControlOp::Ps` on its own request-response service with this as JSON, in
//! one `ControlResponse` (at most 4000 bytes): routes are grouped per topic and direction with
//! their snakes as ranges, so the answer stays small whatever the number of snakes.

use crate::config::{InRoute, Mode, OutRoute, Plan};
use serde_json::{Value, json};
use std::collections::BTreeMap;

/// Request-response service of a station's bridge in its prefix.
pub fn service_name(station: &str) -> String {
    format!("srs/bridge/{station}")
}

/// Counters of one route.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RouteCounters {
    /// Samples bridged (out: put on Zenoh; in: published locally).
    pub samples: u64,
    /// Out: local samples skipped because a bridge published them (no loops).
    pub skipped: u64,
    /// In: a (station, publisher, seq) already passed on.
    pub duplicates: u64,
    /// In: older than one already passed on.
    pub stale: u64,
    /// In: seq numbers skipped between the origin and here.
    pub lost: u64,
    /// In: refused (type, layout, station, snake mismatch, or another station owns the snake).
    pub refused: u64,
    /// Out: Zenoh refused the put (session closing).
    pub failed: u64,
}

impl RouteCounters {
    fn add(&mut self, o: &RouteCounters) {
        self.samples += o.samples;
        self.skipped += o.skipped;
        self.duplicates += o.duplicates;
        self.stale += o.stale;
        self.lost += o.lost;
        self.refused += o.refused;
        self.failed += o.failed;
    }
}

/// A remote station as this bridge knows it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StationInfo {
    /// Its liveliness token is present.
    pub alive: bool,
    /// When `alive` last changed, CLOCK_MONOTONIC ns.
    pub changed_ns: u64,
    /// Samples received from it (all routes, passed on or not).
    pub received: u64,
    pub last_rx_ns: u64,
}

/// The Zenoh session as the bridge sees it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Session {
    pub open: bool,
    pub zid: String,
    pub peers: usize,
    pub routers: usize,
    /// Why it is not open (yet).
    pub error: Option<String>,
}

#[derive(Debug, Clone)]
pub struct Status {
    pub station: String,
    pub mode: Mode,
    pub out: Vec<(OutRoute, RouteCounters)>,
    pub inbound: Vec<(InRoute, RouteCounters)>,
    pub stations: BTreeMap<String, StationInfo>,
    pub session: Session,
    /// Samples that arrived under this station's own name (a loop elsewhere), dropped.
    pub own: u64,
    pub last_refusal: String,
    /// Peers whose link Zenoh refused (TLS, password), and the last such refusal.
    pub peers_refused: u64,
    pub last_peer_refusal: String,
    /// The last [`RECENT_REFUSALS`] different refusals with their counts, the latest first.
    pub recent_peer_refusals: Vec<(String, u64)>,
    started_ns: u64,
}

/// How many different peer refusals the status keeps.
pub const RECENT_REFUSALS: usize = 4;

impl Status {
    pub fn new(plan: &Plan, now_ns: u64) -> Self {
        Self {
            station: plan.station.clone(),
            mode: plan.mode,
            out: plan
                .out
                .iter()
                .map(|r| (r.clone(), RouteCounters::default()))
                .collect(),
            inbound: plan
                .inbound
                .iter()
                .map(|r| (r.clone(), RouteCounters::default()))
                .collect(),
            stations: BTreeMap::new(),
            session: Session::default(),
            own: 0,
            last_refusal: String::new(),
            peers_refused: 0,
            last_peer_refusal: String::new(),
            recent_peer_refusals: Vec::new(),
            started_ns: now_ns,
        }
    }

    /// A station's liveliness token appeared (`alive`) or went.
    pub fn station_seen(&mut self, station: &str, alive: bool, now_ns: u64) {
        let s = self.stations.entry(station.to_owned()).or_default();
        if s.alive != alive || s.changed_ns == 0 {
            s.changed_ns = now_ns;
        }
        s.alive = alive;
    }

    /// Zenoh refused a peer's link, for `reason`.
    pub fn peer_refused(&mut self, reason: &str) {
        self.peers_refused += 1;
        self.last_peer_refusal = reason.to_owned();
        let r = &mut self.recent_peer_refusals;
        let count = match r.iter().position(|(m, _)| m == reason) {
            Some(i) => r.remove(i).1 + 1,
            None => 1,
        };
        r.insert(0, (reason.to_owned(), count));
        r.truncate(RECENT_REFUSALS);
    }

    /// A sample arrived from `station`.
    pub fn received_from(&mut self, station: &str, now_ns: u64) {
        let s = self.stations.entry(station.to_owned()).or_default();
        s.received += 1;
        s.last_rx_ns = now_ns;
    }

    /// Totals over every incoming route.
    pub fn inbound_totals(&self) -> RouteCounters {
        let mut t = RouteCounters::default();
        for (_, c) in &self.inbound {
            t.add(c);
        }
        t
    }

    /// Why the bridge is degraded, if it is: no session, or a station an [[in]] table names is
    /// not there.
    pub fn degraded(&self, expected: &[String]) -> Option<String> {
        if !self.session.open {
            return Some(match &self.session.error {
                Some(e) => format!("no Zenoh session: {e}"),
                None => "opening the Zenoh session".into(),
            });
        }
        let missing: Vec<&str> = expected
            .iter()
            .filter(|s| !self.stations.get(*s).is_some_and(|i| i.alive))
            .map(String::as_str)
            .collect();
        (!missing.is_empty()).then(|| format!("station(s) not reachable: {}", missing.join(", ")))
    }

    /// The answer to `srs ps`, at most `max_bytes` of JSON (stations are cut first).
    pub fn to_json(&self, now_ns: u64, max_bytes: usize) -> String {
        let ago = |t: u64| {
            if t == 0 {
                Value::Null
            } else {
                json!(round3(now_ns.saturating_sub(t) as f64 * 1e-9))
            }
        };
        let mut routes = Vec::new();
        for (topic, snakes, c) in group(
            self.out
                .iter()
                .map(|(r, c)| ((r.topic, String::new()), r.snake, c)),
        ) {
            routes.push(
                json!({"dir": "out", "topic": topic.0.as_str(), "snakes": snakes,
                "key": format!("srs/{}/<snake>/{}", self.station, topic.0.as_str()),
                "samples": c.samples, "skipped": c.skipped, "failed": c.failed}),
            );
        }
        for (topic, snakes, c) in group(
            self.inbound
                .iter()
                .map(|(r, c)| ((r.topic, r.from.as_str().to_owned()), r.snake, c)),
        ) {
            routes.push(
                json!({"dir": "in", "topic": topic.0.as_str(), "snakes": snakes, "from": topic.1,
                "key": format!("srs/{}/<snake>/{}", topic.1, topic.0.as_str()),
                "samples": c.samples, "duplicates": c.duplicates, "stale": c.stale,
                "lost": c.lost, "refused": c.refused}),
            );
        }
        let stations: Vec<Value> = self
            .stations
            .iter()
            .map(|(name, s)| {
                json!({"station": name, "alive": s.alive, "changed_s_ago": ago(s.changed_ns),
                       "received": s.received, "last_rx_s_ago": ago(s.last_rx_ns)})
            })
            .collect();
        let t = self.inbound_totals();
        let mut v = json!({
            "station": self.station, "mode": self.mode.as_str(),
            "uptime_s": round3(now_ns.saturating_sub(self.started_ns) as f64 * 1e-9),
            "session": {"open": self.session.open, "zid": self.session.zid, "peers": self.session.peers,
                        "routers": self.session.routers, "error": self.session.error},
            "stations": stations, "routes": routes,
            "duplicates": t.duplicates + t.stale, "refused": t.refused, "own": self.own,
            "last_refusal": self.last_refusal,
            "peers_refused": self.peers_refused, "last_peer_refusal": self.last_peer_refusal,
            "recent_peer_refusals": self.recent_peer_refusals.iter()
                .map(|(m, n)| json!({"reason": m, "count": n})).collect::<Vec<_>>(),
        });
        let mut text = v.to_string();
        let total = self.stations.len();
        let mut keep = total;
        while text.len() > max_bytes && keep > 0 {
            keep /= 2;
            if let Some(a) = v["stations"].as_array_mut() {
                a.truncate(keep);
            }
            v["stations_omitted"] = json!(total - keep);
            text = v.to_string();
        }
        if text.len() > max_bytes {
            v["routes"] = json!([]);
            v["routes_omitted"] = json!(true);
            v["last_refusal"] = json!("");
            v["last_peer_refusal"] = json!("");
            v["recent_peer_refusals"] = json!([]);
            text = v.to_string();
        }
        text
    }
}

fn round3(x: f64) -> f64 {
    (x * 1e3).round() / 1e3
}

/// Routes grouped by key (in first-seen order), with their snakes as ranges and summed counters.
fn group<'a, K: PartialEq + Clone>(
    items: impl Iterator<Item = (K, u16, &'a RouteCounters)>,
) -> Vec<(K, String, RouteCounters)> {
    let mut groups: Vec<(K, Vec<u16>, RouteCounters)> = Vec::new();
    for (k, snake, c) in items {
        match groups.iter_mut().find(|g| g.0 == k) {
            Some(g) => {
                g.1.push(snake);
                g.2.add(c);
            }
            None => groups.push((k, vec![snake], *c)),
        }
    }
    groups
        .into_iter()
        .map(|(k, s, c)| (k, ranges(&s), c))
        .collect()
}

/// `[0, 1, 2, 5]` → `"0-2,5"`.
pub fn ranges(snakes: &[u16]) -> String {
    let mut v = snakes.to_vec();
    v.sort_unstable();
    v.dedup();
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < v.len() {
        let mut j = i;
        while j + 1 < v.len() && v[j + 1] == v[j] + 1 {
            j += 1;
        }
        out.push(if i == j {
            v[i].to_string()
        } else {
            format!("{}-{}", v[i], v[j])
        });
        i = j + 1;
    }
    out.join(",")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::BridgeConfig;

    fn plan(snakes: &str) -> Plan {
        BridgeConfig::parse(&format!(
            "station = \"a\"\nconnect = [\"tcp/127.0.0.1:1\"]\n[[out]]\ntopics = [\"state\"]\nsnakes = [\"{snakes}\"]\n[[in]]\nfrom = \"b\"\ntopics = [\"telemetry\"]\nsnakes = [\"{snakes}\"]\n"
        ))
        .unwrap()
        .resolve(None, 0)
        .unwrap()
    }

    #[test]
    fn ranges_compress() {
        assert_eq!(ranges(&[5, 0, 1, 2, 9, 10]), "0-2,5,9-10");
        assert_eq!(ranges(&[3]), "3");
        assert_eq!(ranges(&[]), "");
    }

    #[test]
    fn json_groups_routes_and_lists_stations() {
        let p = plan("0-63");
        let mut s = Status::new(&p, 1_000_000_000);
        s.out[3].1.samples = 5;
        s.out[4].1.samples = 7;
        s.inbound[0].1.duplicates = 2;
        s.inbound[1].1.refused = 1;
        s.session.open = true;
        s.station_seen("b", true, 2_000_000_000);
        s.received_from("b", 3_000_000_000);
        let v: Value = serde_json::from_str(&s.to_json(4_000_000_000, 4000)).unwrap();
        assert_eq!(v["station"], "a");
        let r = v["routes"].as_array().unwrap();
        assert_eq!(r.len(), 2, "{v}");
        assert_eq!(r[0]["dir"], "out");
        assert_eq!(r[0]["snakes"], "0-63");
        assert_eq!(r[0]["samples"], 12);
        assert_eq!(r[0]["key"], "srs/a/<snake>/state");
        assert_eq!(r[1]["from"], "b");
        assert_eq!(r[1]["duplicates"], 2);
        assert_eq!(v["duplicates"], 2);
        assert_eq!(v["refused"], 1);
        assert_eq!(v["stations"][0]["station"], "b");
        assert_eq!(v["stations"][0]["alive"], true);
        assert_eq!(v["stations"][0]["changed_s_ago"], 2.0);
        assert_eq!(v["stations"][0]["last_rx_s_ago"], 1.0);
        assert_eq!(s.degraded(&p.expected_stations()), None);
        s.station_seen("b", false, 5);
        assert!(s.degraded(&p.expected_stations()).unwrap().contains("b"));
        s.session.open = false;
        assert!(s.degraded(&[]).unwrap().contains("Zenoh session"));
    }

    #[test]
    fn peer_refusals_keep_the_latest_kinds() {
        let mut s = Status::new(&plan("0-1"), 0);
        for m in ["a", "b", "a", "c", "d", "e"] {
            s.peer_refused(m);
        }
        assert_eq!(s.peers_refused, 6);
        assert_eq!(s.last_peer_refusal, "e");
        let kinds: Vec<(&str, u64)> = s
            .recent_peer_refusals
            .iter()
            .map(|(m, n)| (m.as_str(), *n))
            .collect();
        assert_eq!(kinds, [("e", 1), ("d", 1), ("c", 1), ("a", 2)]);
        let v: Value = serde_json::from_str(&s.to_json(0, 4000)).unwrap();
        assert_eq!(
            v["recent_peer_refusals"][3],
            json!({"reason": "a", "count": 2})
        );
        // Long refusals still fit one answer.
        for k in 0..10 {
            s.peer_refused(&format!("{k}{}", "x".repeat(400)));
        }
        assert!(s.to_json(0, 4000).len() <= 4000);
    }

    #[test]
    fn json_stays_within_the_response() {
        let p = plan("0-1");
        let mut s = Status::new(&p, 0);
        for k in 0..500 {
            s.station_seen(&format!("station-{k:04}"), true, 1);
        }
        let text = s.to_json(10, 4000);
        assert!(text.len() <= 4000, "{}", text.len());
        let v: Value = serde_json::from_str(&text).unwrap();
        assert!(v["stations_omitted"].as_u64().unwrap() > 0);
        assert_eq!(v["routes"].as_array().unwrap().len(), 2);
    }
}
