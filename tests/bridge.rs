//! Three base stations on three hosts, bridged over Zenoh (issue 11), with mutual TLS,
//! user/password authentication and access control (issue 16). Each host is a network
//! namespace made here, wired to a switch namespace by a veth pair (10.77.0.0/24); each runs
//! its own pipeline under its own iceoryx2 prefix with `ip netns exec HOST srs up`:
//!
//! * a (10.77.0.1): snake 0 (sim on fig10a, sensing, tracker, ILC); its state and plan requests
//!   go out, paths come in from b;
//! * b (10.77.0.2): the planner for snake 0, and a monitor of snakes 0 and 1 from any station;
//! * c (10.77.0.3): snake 1 (sim, sensing, ILC), and the fleet monitor of snake 0.
//!
//! The planner on b plans for the snake on a; c sees both snakes. Then a's switch port goes
//! down for 6 s: a's snake goes on under its local controller (no dead man), b and c keep
//! exchanging snake 1, nothing of snake 0 crosses, the bridges see station a go and report it; a
//! plan request made on a during the cut is answered once the link is back (history query on
//! reconnection). Throughout, every bridged stream's header seq rises strictly (no duplicate,
//! nothing out of order) and arrives with the origin's seq and stamps.
//!
//! Determinism: every station has the same 1 s lease (keep-alive 4), each link has one dialling
//! side (no gossip), and what depends on a lease running out is polled and asserted only once
//! at least 1.5 leases have passed.
//!
//! A second test (`refused_peers_...`) puts peers that speak Zenoh directly, from a host of
//! their own, in front of a station that listens on TLS: plain TCP, no password, a wrong
//! password and a certificate of another CA are refused, with the refusal in the station's
//! `srs ps`; an authenticated station that publishes under another station's name is dropped
//! by access control; the allowed station's plan requests come through.

use iceoryx2::prelude::*;
use srs_e2e::*;
use srs_msgs::{
    GaitCommand, Heartbeat, Message, Path, PathStatus, PlanRequest, RoleState, SnakeState,
    Steering, Telemetry, Topic,
};
use srs_runtime::{Sub, SubStats, cleanup_prefix, iox_config, now_ns, open_pubsub};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path as FsPath, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const HOSTS: [&str; 3] = ["a", "b", "c"];
const CUT: Duration = Duration::from_secs(6);
/// Every station's Zenoh lease, and the keep-alives per lease.
const LEASE: Duration = Duration::from_secs(1);
const KEEP_ALIVE: u32 = 4;
/// Nothing that depends on a lease running out is asserted sooner than this.
const SETTLE: Duration = Duration::from_millis(LEASE.as_millis() as u64 * 3 / 2);
/// Between two polls of `srs ps` (each call is a process that opens iceoryx2 nodes).
const PS_EVERY: Duration = Duration::from_millis(300);

/// The tests of this file run one at a time: each starts a dozen processes, and both at once on
/// a 2-core machine starve station a's controller past the sim's 250 ms dead man.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    // A test that failed holding the lock leaves nothing the next one depends on.
    ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

/// Polls `f` every [`PS_EVERY`] until it returns `Some` or `timeout` passes: for conditions read
/// through `srs ps`, which cost a process each.
fn poll_ps<T>(timeout: Duration, f: impl FnMut() -> Option<T>) -> Option<T> {
    wait_every(PS_EVERY, timeout, f)
}

/// `ip ARGS`, its stderr on failure.
fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("running `ip {}`: {e}", args.join(" ")))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "`ip {}` failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// The namespaces of this test; deleted on drop (their veths go with them), even on a failure.
struct Lab {
    tag: String,
    made: Vec<String>,
    /// Host name and address.
    hosts: Vec<(&'static str, String)>,
}

impl Lab {
    fn ns(&self, host: &str) -> String {
        format!("{}-{host}", self.tag)
    }
    fn switch(&self) -> String {
        self.ns("sw")
    }

    fn addr(&self, host: &str) -> &str {
        &self
            .hosts
            .iter()
            .find(|h| h.0 == host)
            .expect("a host of the lab")
            .1
    }

    /// `hosts` (name, last octet of 10.77.0.x) on one switch; namespaces are named
    /// `srsbr<pid><test>-<host>`. Panics with what is missing when it cannot.
    fn new(test: &str, hosts: &[(&'static str, u8)]) -> Lab {
        let mut lab = Lab {
            tag: format!("srsbr{}{test}", std::process::id()),
            made: Vec::new(),
            hosts: hosts
                .iter()
                .map(|&(h, n)| (h, format!("10.77.0.{n}")))
                .collect(),
        };
        let need = |r: Result<(), String>| {
            r.unwrap_or_else(|e| {
                panic!(
                    "the bridge test makes its hosts as network namespaces and needs root and iproute2 (`ip netns`): {e}"
                )
            })
        };
        for h in hosts.iter().map(|h| h.0).chain(["sw"]) {
            let ns = lab.ns(h);
            need(ip(&["netns", "add", &ns]));
            lab.made.push(ns);
        }
        let sw = lab.switch();
        need(ip(&["-n", &sw, "link", "add", "br0", "type", "bridge"]));
        need(ip(&["-n", &sw, "link", "set", "br0", "up"]));
        for &(h, n) in hosts {
            let ns = lab.ns(h);
            let port = format!("v{h}");
            need(ip(&[
                "-n", &sw, "link", "add", &port, "type", "veth", "peer", "name", "eth0", "netns",
                &ns,
            ]));
            need(ip(&["-n", &sw, "link", "set", &port, "master", "br0"]));
            need(ip(&["-n", &sw, "link", "set", &port, "up"]));
            let addr = format!("10.77.0.{n}/24");
            need(ip(&["-n", &ns, "addr", "add", &addr, "dev", "eth0"]));
            need(ip(&["-n", &ns, "link", "set", "eth0", "up"]));
            need(ip(&["-n", &ns, "link", "set", "lo", "up"]));
        }
        lab
    }

    /// Takes host `h`'s switch port down (`up = false`) or back up.
    fn link(&self, h: &str, up: bool) {
        ip(&[
            "-n",
            &self.switch(),
            "link",
            "set",
            &format!("v{h}"),
            if up { "up" } else { "down" },
        ])
        .unwrap();
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        for ns in self.made.iter().rev() {
            if let Err(e) = ip(&["netns", "del", ns]) {
                eprintln!("cleaning up: {e}");
            }
        }
    }
}

/// Removes a prefix's shared memory when dropped (after the pipelines and monitors).
struct CleanPrefix(String);
impl Drop for CleanPrefix {
    fn drop(&mut self) {
        cleanup_prefix(&self.0);
    }
}

/// The settings every station of a test shares: the lease, and quick reconnection.
fn common() -> String {
    format!(
        "lease_ms = {}\nkeep_alive = {KEEP_ALIVE}\nreconnect_ms = 500\n",
        LEASE.as_millis()
    )
}

/// `srs-bridge certs` for `stations` of the lab (their addresses in their certificates).
fn make_certs(out: &FsPath, lab: &Lab, stations: &[&str]) -> PathBuf {
    let mut cmd = Command::new(bin("srs-bridge"));
    cmd.arg("certs").arg("--out").arg(out);
    for st in stations {
        cmd.arg("--station").arg(format!("{st}={}", lab.addr(st)));
    }
    let made = run(&mut cmd, Duration::from_secs(30));
    assert!(
        made.status.success(),
        "srs-bridge certs: {}",
        String::from_utf8_lossy(&made.stderr)
    );
    out.to_owned()
}

/// The `[tls]` and `[auth]` tables of station `st` with the files `srs-bridge certs` made.
fn secure(certs: &FsPath, st: &str) -> String {
    let c = certs.display();
    format!(
        "[tls]\nroot_ca = \"{c}/ca.pem\"\ncert = \"{c}/{st}.pem\"\nkey = \"{c}/{st}.key\"\n\
         [auth]\nuser = \"{st}\"\npassword_file = \"{c}/{st}.password\"\ndictionary_file = \"{c}/passwords\"\n"
    )
}

/// The pipeline logs of `hosts` in `dir`, for a failure's message.
fn host_logs(dir: &FsPath, hosts: &[&str]) -> String {
    hosts
        .iter()
        .map(|h| {
            format!(
                "--- {h}.log\n{}",
                std::fs::read_to_string(dir.join(format!("{h}.log"))).unwrap_or_default()
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Stops each `srs up` (they must exit 0), then checks that no prefix left iceoryx2 files.
fn stop_and_check(ups: Vec<&mut Proc>, prefixes: &[String], logs: impl Fn() -> String) {
    for p in ups {
        let status = p.interrupt_and_wait(Duration::from_secs(15));
        assert!(
            status.is_some_and(|s| s.success()),
            "{} did not stop cleanly\n{}",
            p.name,
            logs()
        );
    }
    for p in prefixes {
        cleanup_prefix(p);
        let left = leftover_files(p);
        assert!(
            left.is_empty(),
            "iceoryx2 files of {p} left behind: {left:?}"
        );
    }
}

/// The topics a station's bridge publishes (its `[[in]]`) and subscribes (its `[[out]]`).
struct Bridged<'a> {
    publishes: &'a [&'a str],
    subscribes: &'a [&'a str],
}

/// Writes station `host`'s pipeline: `roles`, then the bridge with config `bridge`.
fn write_station(
    dir: &FsPath,
    host: &str,
    roles: Vec<RoleBuilder>,
    external: &[&str],
    bridged: Bridged,
    bridge: &str,
) -> PathBuf {
    let cfg = dir.join(format!("bridge-{host}.toml"));
    std::fs::write(&cfg, bridge).unwrap();
    let mut p = PipelineBuilder::new(&format!("station-{host}")).external(external);
    for r in roles {
        p = p.role(r);
    }
    p.role(
        RoleBuilder::new("bridge", "srs-bridge")
            .implementation("zenoh")
            .config(&cfg.display().to_string())
            .publishes(bridged.publishes)
            .subscribes(bridged.subscribes),
    )
    .write(dir)
}

/// Stops the monitors on a failure too, so that their nodes leave the prefixes.
struct StopOnDrop(Arc<AtomicBool>);
impl Drop for StopOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

/// One received sample as the test saw it.
#[derive(Debug, Clone, Copy)]
struct Rec {
    /// When it arrived, s since the test's epoch.
    t: f64,
    seq: u64,
    origin_ns: u64,
    /// When the publisher sent it (its header stamp).
    stamp_ns: u64,
    /// Per topic: request id (plan request, path, steering), `vented` (telemetry), enable (command).
    tag: u64,
}

#[derive(Debug, Default, Clone)]
struct Stream {
    recs: Vec<Rec>,
    stats: SubStats,
}

/// Everything the monitors saw, by "<host> <topic>/<snake>"; and the ready roles per host.
#[derive(Debug, Default)]
struct Seen {
    streams: BTreeMap<String, Stream>,
    ready: BTreeMap<String, BTreeSet<String>>,
}

type Shared = Arc<Mutex<Seen>>;

fn key(host: &str, topic: Topic, snake: u16) -> String {
    format!("{host} {}/{snake}", topic.as_str())
}

trait Poll {
    fn poll(&mut self, seen: &Shared, epoch: Instant);
}

struct Watch<M: Message> {
    sub: Sub<M>,
    key: String,
    tag: fn(&M) -> u64,
}

impl<M: Message> Poll for Watch<M> {
    fn poll(&mut self, seen: &Shared, epoch: Instant) {
        let mut got = Vec::new();
        while let Ok(Some(m)) = self.sub.recv() {
            got.push(Rec {
                t: epoch.elapsed().as_secs_f64(),
                seq: m.header().seq,
                origin_ns: m.header().origin_ns,
                stamp_ns: m.header().stamp_ns,
                tag: (self.tag)(&m),
            });
        }
        let mut s = seen.lock().unwrap();
        let e = s.streams.entry(self.key.clone()).or_default();
        e.recs.extend(got);
        e.stats = self.sub.stats();
    }
}

struct Ready {
    sub: Sub<Heartbeat>,
    host: String,
}

impl Poll for Ready {
    fn poll(&mut self, seen: &Shared, _epoch: Instant) {
        while let Ok(Some(h)) = self.sub.recv() {
            if h.state() == Some(RoleState::Ready) {
                seen.lock()
                    .unwrap()
                    .ready
                    .entry(self.host.clone())
                    .or_default()
                    .insert(h.role.as_str().to_owned());
            }
        }
    }
}

fn watch<M: Message>(
    node: &Node<ipc::Service>,
    host: &str,
    snake: u16,
    tag: fn(&M) -> u64,
) -> Box<dyn Poll> {
    Box::new(Watch::<M> {
        sub: Sub::open(node, snake).unwrap(),
        key: key(host, M::TOPIC, snake),
        tag,
    })
}

/// Opens the subscribers a host's monitor drains.
type MakePolls = fn(&Node<ipc::Service>, &str) -> Vec<Box<dyn Poll>>;

/// A thread with its own node in `prefix` draining the subscribers `make` opens, every 2 ms.
fn monitor(
    prefix: String,
    host: &'static str,
    seen: Shared,
    stop: Arc<AtomicBool>,
    epoch: Instant,
    make: MakePolls,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let cfg = iox_config(&prefix).unwrap();
        let node = NodeBuilder::new()
            .name(&NodeName::new(&format!("e2e-bridge-monitor-{host}")).unwrap())
            .config(&cfg)
            .create::<ipc::Service>()
            .unwrap();
        let mut polls = make(&node, host);
        polls.push(Box::new(Ready {
            sub: Sub::open(&node, 0).unwrap(),
            host: host.to_owned(),
        }));
        while !stop.load(Ordering::Relaxed) {
            for p in &mut polls {
                p.poll(&seen, epoch);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    })
}

fn none<M>(_: &M) -> u64 {
    0
}

/// A path's request id and status in one tag.
fn path_tag(p: &Path) -> u64 {
    (p.request_id << 8) | u64::from(p.status)
}

fn is_path(r: &Rec, id: u64) -> bool {
    r.tag >> 8 == id
}

fn make_a(node: &Node<ipc::Service>, h: &str) -> Vec<Box<dyn Poll>> {
    vec![
        watch::<SnakeState>(node, h, 0, none),
        watch::<Path>(node, h, 0, path_tag),
        watch::<Steering>(node, h, 0, |s| s.request_id),
        watch::<Telemetry>(node, h, 0, |t| u64::from(t.vented)),
        watch::<GaitCommand>(node, h, 0, |c| u64::from(c.enable)),
    ]
}

fn make_b(node: &Node<ipc::Service>, h: &str) -> Vec<Box<dyn Poll>> {
    vec![
        watch::<PlanRequest>(node, h, 0, |r| r.request_id),
        watch::<Path>(node, h, 0, path_tag),
        watch::<SnakeState>(node, h, 0, none),
        watch::<SnakeState>(node, h, 1, none),
    ]
}

fn make_c(node: &Node<ipc::Service>, h: &str) -> Vec<Box<dyn Poll>> {
    vec![
        watch::<SnakeState>(node, h, 0, none),
        watch::<SnakeState>(node, h, 1, none),
    ]
}

fn stream(seen: &Shared, host: &str, topic: Topic, snake: u16) -> Stream {
    seen.lock()
        .unwrap()
        .streams
        .get(&key(host, topic, snake))
        .cloned()
        .unwrap_or_default()
}

/// Samples of a stream that arrived in `[from, to)` (s since the epoch).
fn count_between(s: &Stream, from: f64, to: f64) -> usize {
    s.recs.iter().filter(|r| r.t >= from && r.t < to).count()
}

/// A publisher of plan requests in `prefix`, waking event-mode subscribers like a role would.
struct Requester {
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, PlanRequest, ()>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    seq: u64,
    _node: Node<ipc::Service>,
}

impl Requester {
    fn new(prefix: &str) -> Requester {
        let cfg = iox_config(prefix).unwrap();
        let node = NodeBuilder::new()
            .name(&NodeName::new("e2e-bridge-requester").unwrap())
            .config(&cfg)
            .create::<ipc::Service>()
            .unwrap();
        let publisher = open_pubsub::<PlanRequest>(&node, 0)
            .unwrap()
            .publisher_builder()
            .create()
            .unwrap();
        let q = Topic::PlanRequest.qos();
        let notifier = node
            .service_builder(&ServiceName::new(&Topic::PlanRequest.event_name(0)).unwrap())
            .event()
            .max_notifiers(q.max_publishers)
            .max_listeners(q.max_subscribers)
            .max_nodes(q.max_nodes)
            .open_or_create()
            .unwrap()
            .notifier_builder()
            .create()
            .unwrap();
        Requester {
            publisher,
            notifier,
            seq: 0,
            _node: node,
        }
    }

    fn send(&mut self, mut req: PlanRequest) -> PlanRequest {
        self.seq += 1;
        req.header.seq = self.seq;
        req.header.stamp_ns = now_ns();
        req.header.origin_ns = req.header.stamp_ns;
        self.publisher.send_copy(req).unwrap();
        self.notifier.notify().unwrap();
        req
    }
}

/// `srs ps --json` at the lowest CPU priority: the test's observer must not take the CPU from
/// the station's roles (on 2 loaded cores a 250 ms stall of the sim trips its dead man).
fn srs_ps(prefix: &str) -> std::process::Output {
    let mut cmd = Command::new("nice");
    cmd.args(["-n", "19"])
        .arg(bin("srs"))
        .args(["ps", "--json", "--prefix", prefix]);
    run(&mut cmd, Duration::from_secs(30))
}

fn ps_json(prefix: &str) -> serde_json::Value {
    let out = srs_ps(prefix);
    assert!(
        out.status.success(),
        "srs ps: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("ps --json is JSON")
}

/// `srs ps --json`, or null while nothing answers yet (the pipeline is starting).
fn try_ps_json(prefix: &str) -> serde_json::Value {
    let out = srs_ps(prefix);
    if !out.status.success() {
        return serde_json::Value::Null;
    }
    serde_json::from_slice(&out.stdout).expect("ps --json is JSON")
}

fn bridge_station<'a>(ps: &'a serde_json::Value, station: &str) -> Option<&'a serde_json::Value> {
    ps["bridges"][0]["stations"]
        .as_array()?
        .iter()
        .find(|s| s["station"] == station)
}

fn role_state(ps: &serde_json::Value, role: &str) -> String {
    ps["roles"]
        .as_array()
        .and_then(|r| r.iter().find(|x| x["role"] == role))
        .and_then(|r| r["state"].as_str())
        .unwrap_or("?")
        .to_owned()
}

/// Header seq strictly rising: no duplicate, nothing out of order, as one publisher sent it.
fn assert_rising(what: &str, s: &Stream) {
    assert_eq!(s.stats.duplicated, 0, "{what}: duplicates {:?}", s.stats);
    assert_eq!(
        s.stats.out_of_order, 0,
        "{what}: out of order {:?}",
        s.stats
    );
    assert_eq!(s.stats.publishers, 1, "{what}: one publisher {:?}", s.stats);
    for w in s.recs.windows(2) {
        assert!(
            w[1].seq > w[0].seq,
            "{what}: seq {} after {}",
            w[1].seq,
            w[0].seq
        );
    }
}

#[test]
fn three_stations_bridge_over_zenoh_and_survive_a_cut_link() {
    let _serial = one_at_a_time();
    let started = Instant::now();
    for b in [
        "srs",
        "srs-bridge",
        "srs-sim",
        "srs-sensing",
        "srs-tracker",
        "srs-ilc",
        "srs-planner",
    ] {
        bin(b);
    }
    let lab = Lab::new("s", &[("a", 1), ("b", 2), ("c", 3)]);
    let dir = std::env::temp_dir().join(format!("{}-files", lab.tag));
    std::fs::create_dir_all(&dir).unwrap();
    let certs = make_certs(&dir.join("certs"), &lab, &HOSTS);
    let d = deploy_dir();
    let d = d.display();
    let prefixes: Vec<String> = HOSTS
        .iter()
        .map(|h| unique_prefix(&format!("bridge_{h}")))
        .collect();
    let _clean: Vec<CleanPrefix> = prefixes.iter().cloned().map(CleanPrefix).collect();
    let bridge_common = common();
    // The test asks for the plans; the path comes back over the bridge from b's planner.
    let a = write_station(
        &dir,
        "a",
        vec![
            sim_link("fig10a.toml"),
            sensing_role(),
            tracker_role(),
            ilc_role("navigate-ilc.toml"),
        ],
        &["plan_request"],
        Bridged {
            publishes: &["path"],
            subscribes: &["state", "plan_request"],
        },
        &format!(
            "station = \"a\"\nlisten = [\"tls/10.77.0.1:7447\"]\nconnect = [\"tls/10.77.0.2:7447\"]\n{bridge_common}{}\
             [[out]]\ntopics = [\"state\", \"plan_request\"]\n[[in]]\nfrom = \"b\"\ntopics = [\"path\"]\nallow_actuation = true\n",
            secure(&certs, "a")
        ),
    );
    let b = write_station(
        &dir,
        "b",
        vec![planner_role()],
        &[],
        Bridged {
            publishes: &["plan_request", "srs/0/state", "srs/1/state"],
            subscribes: &["path"],
        },
        &format!(
            "station = \"b\"\nlisten = [\"tls/10.77.0.2:7447\"]\n{bridge_common}{}\
             [[out]]\ntopics = [\"path\"]\n[[in]]\nfrom = \"a\"\ntopics = [\"plan_request\"]\nallow_actuation = true\n\
             [[in]]\nfrom = \"*\"\ntopics = [\"state\"]\nsnakes = [0, 1]\n",
            secure(&certs, "b")
        ),
    );
    // Nothing steers c's straight gait.
    let c = write_station(
        &dir,
        "c",
        vec![
            sim_link("ilc-straight.toml"),
            sensing_role(),
            ilc_role("ilc-straight.toml"),
        ],
        &["steering"],
        Bridged {
            publishes: &["srs/0/state"],
            subscribes: &["state"],
        },
        &format!(
            "station = \"c\"\nlisten = [\"tls/10.77.0.3:7447\"]\nconnect = [\"tls/10.77.0.1:7447\", \"tls/10.77.0.2:7447\"]\n{bridge_common}{}\
             [[out]]\ntopics = [\"state\"]\n[[in]]\nfrom = \"*\"\ntopics = [\"state\"]\nsnakes = [0]\n",
            secure(&certs, "c")
        ),
    );

    // Each station's pipeline inside its host.
    let mut ups = Vec::new();
    for (i, (h, pipeline)) in HOSTS.iter().zip([&a, &b, &c]).enumerate() {
        let log = std::fs::File::create(dir.join(format!("{h}.log"))).unwrap();
        let mut cmd = Command::new("ip");
        cmd.args(["netns", "exec", &lab.ns(h)])
            .arg(bin("srs"))
            .arg("up")
            .arg(pipeline)
            .args(["--prefix", &prefixes[i]])
            .env("RUST_LOG", "info")
            .stdout(log.try_clone().unwrap())
            .stderr(log);
        if *h == "c" {
            cmd.args(["--snake", "1"]);
        }
        ups.push(Proc::spawn(&format!("srs up on {h}"), &mut cmd));
    }
    let logs = || host_logs(&dir, &HOSTS);

    let epoch = Instant::now();
    let seen: Shared = Arc::default();
    let stop = Arc::new(AtomicBool::new(false));
    let _stop_monitors = StopOnDrop(Arc::clone(&stop));
    let monitors: Vec<_> = [
        ("a", make_a as fn(&_, &_) -> _),
        ("b", make_b),
        ("c", make_c),
    ]
    .into_iter()
    .enumerate()
    .map(|(i, (h, make))| {
        monitor(
            prefixes[i].clone(),
            h,
            Arc::clone(&seen),
            Arc::clone(&stop),
            epoch,
            make,
        )
    })
    .collect();
    let now = || epoch.elapsed().as_secs_f64();

    let needed: [(&str, &[&str]); 3] = [
        ("a", &["link", "sensing", "tracker", "controller", "bridge"]),
        ("b", &["planner", "bridge"]),
        ("c", &["link", "sensing", "controller", "bridge"]),
    ];
    let all_ready = wait_for(Duration::from_secs(60), || {
        let s = seen.lock().unwrap();
        needed
            .iter()
            .all(|(h, roles)| {
                roles
                    .iter()
                    .all(|r| s.ready.get(*h).is_some_and(|x| x.contains(*r)))
            })
            .then_some(())
    });
    assert!(
        all_ready.is_some(),
        "roles not ready within 60 s: {:?}\n{}",
        seen.lock().unwrap().ready,
        logs()
    );

    // The bridges find each other: both snakes' state crosses to the monitors.
    let t_ready = now();
    let crossed = wait_for(Duration::from_secs(30), || {
        let n = |h, s| count_between(&stream(&seen, h, Topic::State, s), t_ready, f64::MAX);
        (n("c", 0) > 10 && n("b", 0) > 10 && n("b", 1) > 10).then_some(())
    });
    assert!(
        crossed.is_some(),
        "state did not cross between the stations\n{}",
        logs()
    );
    let connect_s = now() - t_ready;

    // The planner on b plans for the snake on a.
    let scenario = srs_scenario::Scenario::load(format!("{d}/scenarios/fig10a.toml")).unwrap();
    let mut requester = Requester::new(&prefixes[0]);
    let req1 = requester.send(srs_planner::msgs::request_from_scenario(&scenario, 1).unwrap());
    let t_req1 = now();
    let path1 = wait_for(Duration::from_secs(30), || {
        stream(&seen, "a", Topic::Path, 0)
            .recs
            .iter()
            .find(|r| is_path(r, 1))
            .copied()
    })
    .unwrap_or_else(|| panic!("no path for request 1 came back to a\n{}", logs()));
    let plan_round_trip_s = path1.t - t_req1;
    assert_eq!(
        path1.tag & 0xff,
        PathStatus::Ok as u64,
        "path 1 failed\n{}",
        logs()
    );
    // Through two bridges and the planner, the path keeps the request's origin stamp.
    assert_eq!(path1.origin_ns, req1.header.origin_ns);
    let tracking = wait_for(Duration::from_secs(20), || {
        stream(&seen, "a", Topic::Steering, 0)
            .recs
            .iter()
            .any(|r| r.tag == 1)
            .then_some(())
    });
    assert!(
        tracking.is_some(),
        "a's tracker never steered on path 1\n{}",
        logs()
    );

    // What the CLI shows: bridged topics with their stations, and the remote stations.
    let topics = run(&mut srs(&prefixes[2], &["topics"]), Duration::from_secs(30));
    let text = String::from_utf8_lossy(&topics.stdout);
    let line = text
        .lines()
        .find(|l| l.starts_with("srs/0/state "))
        .unwrap_or("");
    assert!(line.contains("in from a"), "srs topics on c:\n{text}");
    let topics_a = run(&mut srs(&prefixes[0], &["topics"]), Duration::from_secs(30));
    let text_a = String::from_utf8_lossy(&topics_a.stdout);
    assert!(
        text_a
            .lines()
            .any(|l| l.starts_with("srs/0/plan_request ")
                && l.contains("out as srs/a/0/plan_request")),
        "srs topics on a:\n{text_a}"
    );
    let ps_c = ps_json(&prefixes[2]);
    for st in ["a", "b"] {
        assert_eq!(
            bridge_station(&ps_c, st).map(|s| s["alive"].clone()),
            Some(serde_json::json!(true)),
            "station {st} in c's srs ps: {ps_c}"
        );
    }
    let ps_text = run(&mut srs(&prefixes[2], &["ps"]), Duration::from_secs(30));
    let ps_text = String::from_utf8_lossy(&ps_text.stdout);
    eprintln!("srs topics on c:\n{text}\nsrs ps on c:\n{ps_text}");
    assert!(
        ps_text.contains("bridge c (peer") && ps_text.contains("REMOTE STATION"),
        "{ps_text}"
    );

    // Cut a off the switch.
    std::thread::sleep(Duration::from_secs(2));
    let t_cut = now();
    lab.link("a", false);
    std::thread::sleep(Duration::from_secs(1));
    let req2 = requester.send(srs_planner::msgs::request_from_scenario(&scenario, 2).unwrap());
    // Once the lease has run out (polled; asserted no sooner than 1.5 leases after the cut), the
    // others have seen station a go and a misses b.
    let cut_seen = poll_ps(CUT - Duration::from_secs(1), || {
        if now() - t_cut < SETTLE.as_secs_f64() {
            return None;
        }
        // One `srs ps` a pass: a's only once c has seen a go.
        let ps_c = ps_json(&prefixes[2]);
        let c_lost_a = bridge_station(&ps_c, "a").map(|s| s["alive"].clone())
            == Some(serde_json::json!(false));
        if !c_lost_a {
            return None;
        }
        let ps_a = ps_json(&prefixes[0]);
        (role_state(&ps_a, "bridge") == "degraded").then_some((ps_c, ps_a))
    });
    let (ps_c_cut, ps_a_cut) =
        cut_seen.unwrap_or_else(|| (ps_json(&prefixes[2]), ps_json(&prefixes[0])));
    let cut_seen_s = now() - t_cut;
    let rest = CUT.as_secs_f64() - (now() - t_cut);
    std::thread::sleep(Duration::from_secs_f64(rest.max(0.0)));
    let t_restore = now();
    lab.link("a", true);

    assert_eq!(
        bridge_station(&ps_c_cut, "a").map(|s| s["alive"].clone()),
        Some(serde_json::json!(false)),
        "c should see station a lost during the cut: {ps_c_cut}"
    );
    assert_eq!(
        role_state(&ps_a_cut, "bridge"),
        "degraded",
        "a's bridge misses b: {ps_a_cut}"
    );
    // The bridge being degraded holds nothing else: a's roles all keep running.
    for r in ["link", "sensing", "tracker", "controller"] {
        assert_eq!(
            role_state(&ps_a_cut, r),
            "ready",
            "{r} on a during the cut: {ps_a_cut}"
        );
    }

    // The link is back: a's snake reaches c again, and the request made during the cut is
    // planned on b and its path reaches a.
    let back = wait_for(Duration::from_secs(30), || {
        stream(&seen, "c", Topic::State, 0)
            .recs
            .iter()
            .find(|r| r.t > t_restore)
            .map(|r| r.t)
    })
    .unwrap_or_else(|| {
        panic!(
            "snake 0 never reached c again after the link came back\n{}",
            logs()
        )
    });
    let reconnect_s = back - t_restore;
    let path2 = wait_for(Duration::from_secs(30), || {
        stream(&seen, "a", Topic::Path, 0)
            .recs
            .iter()
            .find(|r| is_path(r, 2))
            .copied()
    })
    .unwrap_or_else(|| {
        panic!(
            "the request made during the cut was never answered\n{}",
            logs()
        )
    });
    assert_eq!(path2.origin_ns, req2.header.origin_ns);
    assert!(path2.t > t_restore);
    let steered2 = wait_for(Duration::from_secs(20), || {
        stream(&seen, "a", Topic::Steering, 0)
            .recs
            .iter()
            .any(|r| r.tag == 2)
            .then_some(())
    });
    assert!(
        steered2.is_some(),
        "a's tracker never took path 2\n{}",
        logs()
    );
    // Both bridges report ready again once they hear each other (polled).
    let back_ready = poll_ps(Duration::from_secs(20), || {
        let c = ps_json(&prefixes[2]);
        let a = ps_json(&prefixes[0]);
        (role_state(&a, "bridge") == "ready" && role_state(&c, "bridge") == "ready")
            .then_some((c, a))
    });
    let (ps_c_back, ps_a_back) =
        back_ready.unwrap_or_else(|| (ps_json(&prefixes[2]), ps_json(&prefixes[0])));

    stop.store(true, Ordering::Relaxed);
    for m in monitors {
        m.join().unwrap();
    }
    let s = |h, t, n| stream(&seen, h, t, n);

    // a ran on by itself: state on, commands on, never vented by the dead man.
    let state_a = s("a", Topic::State, 0);
    let during = count_between(&state_a, t_cut, t_restore);
    assert!(
        during as f64 > 40.0 * CUT.as_secs_f64(),
        "a's state during the cut: {during} samples"
    );
    let commands = s("a", Topic::Command, 0);
    assert!(
        count_between(&commands, t_cut, t_restore) > 20,
        "a's controller stopped during the cut"
    );
    // The sim vents (its dead man) when no valid command came within 250 ms, whatever the
    // command's enable: a cut must not cause that.
    let tel = s("a", Topic::Telemetry, 0);
    let dead_man: Vec<f64> = tel
        .recs
        .iter()
        .filter(|r| r.t > path1.t + 1.0 && r.tag != 0)
        .map(|r| r.t)
        .collect();
    // Where the time went, for the message: the longest pause between the controller's
    // commands and between the sim's telemetry (send stamps) in the second before a vent.
    let longest_pause = |st: &Stream, t: f64| {
        let stamps: Vec<u64> = st
            .recs
            .iter()
            .filter(|r| r.t > t - 1.0 && r.t <= t)
            .map(|r| r.stamp_ns)
            .collect();
        stamps
            .windows(2)
            .map(|w| w[1].saturating_sub(w[0]) as f64 * 1e-6)
            .fold(0.0, f64::max)
    };
    assert!(
        dead_man.is_empty(),
        "a's snake was vented by the dead man at {dead_man:?} s (cut {t_cut:.1}–{t_restore:.1}); \
         in the second before, the longest pause between commands sent was {:.0} ms, between telemetry samples {:.0} ms",
        longest_pause(&commands, dead_man[0]),
        longest_pause(&tel, dead_man[0])
    );

    // Nothing of snake 0 crossed during the cut; snake 1 went on between b and c.
    let c0 = s("c", Topic::State, 0);
    assert_eq!(
        count_between(&c0, t_cut + 0.5, t_restore),
        0,
        "snake 0 reached c during the cut"
    );
    let b1 = s("b", Topic::State, 1);
    assert!(
        count_between(&b1, t_cut, t_restore) as f64 > 40.0 * CUT.as_secs_f64(),
        "snake 1 stopped reaching b during the cut"
    );

    // No duplicates: every stream's seq rises strictly, bridged ones included.
    for (h, n) in [("a", 0), ("b", 0), ("b", 1), ("c", 0), ("c", 1)] {
        assert_rising(&format!("{h} state/{n}"), &s(h, Topic::State, n));
    }
    // The bridged samples are the origin's, header and all.
    // (a's own monitor may miss a sample when the machine is loaded: it counts it as lost, and
    // only that many of c's may be missing from a's record.)
    let origin: BTreeMap<u64, u64> = state_a.recs.iter().map(|r| (r.seq, r.origin_ns)).collect();
    let mut unseen_at_a = 0;
    for r in &c0.recs {
        match origin.get(&r.seq) {
            Some(&o) => assert_eq!(o, r.origin_ns, "c's snake-0 seq {} is not a's", r.seq),
            None => unseen_at_a += 1,
        }
    }
    assert!(
        unseen_at_a <= state_a.stats.lost,
        "{unseen_at_a} of c's snake-0 samples are unknown at a, which lost only {} ({:?})",
        state_a.stats.lost,
        state_a.stats
    );
    let lost_in_cut = c0.stats.lost;
    // One request, one answer, one path each way, though the link went down and queries
    // re-sent the last of each after it came back.
    let reqs_b = s("b", Topic::PlanRequest, 0);
    let paths_b = s("b", Topic::Path, 0);
    let paths_a = s("a", Topic::Path, 0);
    for id in [1, 2] {
        let n = reqs_b.recs.iter().filter(|r| r.tag == id).count();
        assert_eq!(n, 1, "plan request {id} at b: {:?}", reqs_b.recs);
        for (h, st) in [("b", &paths_b), ("a", &paths_a)] {
            let n = st.recs.iter().filter(|r| is_path(r, id)).count();
            assert_eq!(n, 1, "paths for {id} at {h}: {:?}", st.recs);
        }
    }
    assert_eq!(paths_a.stats.duplicated + paths_a.stats.out_of_order, 0);
    // The bridges counted what they held back, and refused nothing.
    for (h, ps) in [("a", &ps_a_back), ("c", &ps_c_back)] {
        assert_eq!(ps["bridges"][0]["refused"], 0, "{h}: {ps}");
        assert_eq!(role_state(ps, "bridge"), "ready", "{h} after the cut: {ps}");
    }

    drop(requester);
    stop_and_check(ups.iter_mut().collect(), &prefixes, logs);
    eprintln!(
        "bridge e2e: bridges connected {connect_s:.2} s after ready; plan a→b→a {:.0} ms; \
         cut seen by c and a within {cut_seen_s:.2} s (lease {} ms); \
         after a {:.0} s cut, snake 0 back at c in {reconnect_s:.2} s, path 2 at a {:.2} s after the restore; \
         {lost_in_cut} of snake 0's state lost at c during the cut; a's bridge dropped {} duplicate(s); test {:.1} s",
        plan_round_trip_s * 1e3,
        LEASE.as_millis(),
        CUT.as_secs_f64(),
        path2.t - t_restore,
        ps_a_back["bridges"][0]["duplicates"],
        started.elapsed().as_secs_f64()
    );
    // Kept on a failure, with the three pipelines' logs.
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs `f` on a thread inside network namespace `ns`. Zenoh's runtime threads are made by the
/// first session this process opens and stay in that thread's namespace, so every Zenoh session
/// of this test process is opened (and closed) from one host, through this.
fn in_netns<T: Send>(ns: &str, f: impl FnOnce() -> T + Send) -> T {
    use std::os::fd::AsRawFd;
    let path = format!("/run/netns/{ns}");
    std::thread::scope(|sc| {
        sc.spawn(|| {
            let fd = std::fs::File::open(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
            // SAFETY: setns on an fd we own; it changes only this thread's network namespace.
            let r = unsafe { libc::setns(fd.as_raw_fd(), libc::CLONE_NEWNET) };
            assert_eq!(r, 0, "setns {path}: {}", std::io::Error::last_os_error());
            f()
        })
        .join()
        .expect("the thread in the namespace panicked")
    })
}

/// What a peer presents: its TLS files (CA it trusts, its certificate and key) and user/password.
struct Peer<'a> {
    endpoint: String,
    tls: Option<(PathBuf, PathBuf, PathBuf)>,
    usrpwd: Option<(&'a str, String)>,
}

impl Peer<'_> {
    /// Opens a Zenoh session that must connect within 3 s (or fails with Zenoh's error).
    fn open(&self) -> Result<zenoh::Session, String> {
        use zenoh::Wait;
        let mut z = serde_json::json!({
            "mode": "peer",
            "listen": {"endpoints": []},
            "connect": {"endpoints": [self.endpoint], "timeout_ms": 3000, "exit_on_failure": true,
                        "retry": {"period_init_ms": 250, "period_max_ms": 500}},
            "scouting": {"multicast": {"enabled": false}, "gossip": {"enabled": false}},
            "transport": {"link": {"tx": {"lease": LEASE.as_millis() as u64, "keep_alive": KEEP_ALIVE}}},
        });
        if let Some((ca, cert, key)) = &self.tls {
            z["transport"]["link"]["tls"] = serde_json::json!({
                "root_ca_certificate": ca, "connect_certificate": cert, "connect_private_key": key,
                "enable_mtls": true,
            });
        }
        if let Some((u, p)) = &self.usrpwd {
            z["transport"]["auth"] = serde_json::json!({"usrpwd": {"user": u, "password": p}});
        }
        let cfg = zenoh::Config::from_json5(&z.to_string()).map_err(|e| format!("config: {e}"))?;
        zenoh::open(cfg).wait().map_err(|e| e.to_string())
    }
}

fn in_route<'a>(ps: &'a serde_json::Value, topic: &str) -> &'a serde_json::Value {
    ps["bridges"][0]["routes"]
        .as_array()
        .and_then(|r| r.iter().find(|r| r["dir"] == "in" && r["topic"] == topic))
        .unwrap_or(&serde_json::Value::Null)
}

fn received_from(ps: &serde_json::Value, station: &str) -> u64 {
    bridge_station(ps, station)
        .and_then(|s| s["received"].as_u64())
        .unwrap_or(0)
}

fn make_plan_requests(node: &Node<ipc::Service>, h: &str) -> Vec<Box<dyn Poll>> {
    vec![watch::<PlanRequest>(node, h, 0, |r| r.request_id)]
}

#[test]
fn refused_peers_show_in_srs_ps_and_the_allowed_one_gets_through() {
    let _serial = one_at_a_time();
    for b in ["srs", "srs-bridge"] {
        bin(b);
    }
    let lab = Lab::new("r", &[("a", 1), ("b", 2), ("x", 9)]);
    let dir = std::env::temp_dir().join(format!("{}-files", lab.tag));
    std::fs::create_dir_all(&dir).unwrap();
    // One CA for the stations (c is an authenticated station that plays foul, from host x), and
    // another CA whose certificate says "a".
    let certs = dir.join("certs");
    let mut cmd = Command::new(bin("srs-bridge"));
    cmd.arg("certs").arg("--out").arg(&certs).args([
        "--station",
        "a=10.77.0.1",
        "--station",
        "b=10.77.0.2",
        "--station",
        "c=10.77.0.9",
    ]);
    assert!(run(&mut cmd, Duration::from_secs(30)).status.success());
    let other_ca = make_certs(&dir.join("other-ca"), &lab, &["a"]);
    let password = |st: &str| {
        std::fs::read_to_string(certs.join(format!("{st}.password")))
            .unwrap()
            .trim()
            .to_owned()
    };
    let files = |ca: &FsPath, dir: &FsPath, st: &str| {
        (
            ca.join("ca.pem"),
            dir.join(format!("{st}.pem")),
            dir.join(format!("{st}.key")),
        )
    };

    let prefixes: Vec<String> = ["a", "b"]
        .iter()
        .map(|h| unique_prefix(&format!("bridge_sec_{h}")))
        .collect();
    let _clean: Vec<CleanPrefix> = prefixes.iter().cloned().map(CleanPrefix).collect();
    let b = write_station(
        &dir,
        "b",
        vec![],
        &[],
        Bridged {
            publishes: &["plan_request", "srs/*/telemetry"],
            subscribes: &[],
        },
        &format!(
            "station = \"b\"\nlisten = [\"tls/10.77.0.2:7447\"]\n{}{}\
             [[in]]\nfrom = \"a\"\ntopics = [\"plan_request\"]\nallow_actuation = true\n\
             [[in]]\nfrom = \"*\"\ntopics = [\"telemetry\"]\n",
            common(),
            secure(&certs, "b")
        ),
    );
    // The test publishes the plan requests.
    let a = write_station(
        &dir,
        "a",
        vec![],
        &["plan_request"],
        Bridged {
            publishes: &[],
            subscribes: &["plan_request"],
        },
        &format!(
            "station = \"a\"\nconnect = [\"tls/10.77.0.2:7447\"]\n{}{}[[out]]\ntopics = [\"plan_request\"]\n",
            common(),
            secure(&certs, "a")
        ),
    );
    let up = |h: &str, pipeline: &FsPath, prefix: &str| {
        let log = std::fs::File::create(dir.join(format!("{h}.log"))).unwrap();
        Proc::spawn(
            &format!("srs up on {h}"),
            Command::new("ip")
                .args(["netns", "exec", &lab.ns(h)])
                .arg(bin("srs"))
                .arg("up")
                .arg(pipeline)
                .args(["--prefix", prefix])
                .env("RUST_LOG", "info")
                .stdout(log.try_clone().unwrap())
                .stderr(log),
        )
    };
    let logs = || host_logs(&dir, &["a", "b"]);
    let mut up_b = up("b", &b, &prefixes[1]);
    let epoch = Instant::now();
    let seen: Shared = Arc::default();
    let stop = Arc::new(AtomicBool::new(false));
    let _stop_monitor = StopOnDrop(Arc::clone(&stop));
    let monitor_b = monitor(
        prefixes[1].clone(),
        "b",
        Arc::clone(&seen),
        Arc::clone(&stop),
        epoch,
        make_plan_requests,
    );
    let ps_b = || try_ps_json(&prefixes[1]);
    let open = poll_ps(Duration::from_secs(60), || {
        let ps = ps_b();
        (ps["bridges"][0]["session"]["open"] == true).then_some(())
    });
    assert!(
        open.is_some(),
        "b's bridge never opened its session\n{}",
        logs()
    );

    // Each refused peer: what it is told, and what b's bridge shows.
    let ep = "tls/10.77.0.2:7447".to_owned();
    let attempts: Vec<(&str, Peer, &str)> = vec![
        (
            "plain TCP",
            Peer {
                endpoint: "tcp/10.77.0.2:7447".into(),
                tls: None,
                usrpwd: None,
            },
            // rustls reads Zenoh's first bytes as a TLS record: InvalidContentType or
            // UnknownProtocolVersion, depending on those bytes.
            "received corrupt message",
        ),
        (
            "certificate of another CA",
            Peer {
                endpoint: ep.clone(),
                tls: Some(files(&certs, &other_ca, "a")),
                usrpwd: Some(("a", password("a"))),
            },
            // Same CA name, other key: rustls finds the issuer and fails its signature.
            "invalid peer certificate",
        ),
        (
            "no credentials",
            Peer {
                endpoint: ep.clone(),
                tls: Some(files(&certs, &certs, "c")),
                usrpwd: None,
            },
            "UsrPwd extension - Recv InitSyn. Expected extension.",
        ),
        (
            "wrong password",
            Peer {
                endpoint: ep.clone(),
                tls: Some(files(&certs, &certs, "c")),
                usrpwd: Some(("c", "not-the-password".into())),
            },
            "Invalid password",
        ),
    ];
    let mut report = Vec::new();
    for (what, peer, want) in &attempts {
        let before = ps_b()["bridges"][0]["peers_refused"].as_u64().unwrap_or(0);
        let told = in_netns(&lab.ns("x"), || match peer.open() {
            Ok(s) => {
                let _ = zenoh::Wait::wait(s.close());
                None
            }
            Err(e) => Some(e),
        });
        let told = told.unwrap_or_else(|| panic!("{what}: the peer was let in\n{}", logs()));
        let shown = poll_ps(Duration::from_secs(10), || {
            let ps = ps_b();
            let b = &ps["bridges"][0];
            // Recent kinds, not only the last: a peer that gives up mid-handshake adds its own.
            let recent = b["recent_peer_refusals"]
                .as_array()
                .cloned()
                .unwrap_or_default();
            let hit = recent
                .iter()
                .filter_map(|r| r["reason"].as_str())
                .find(|r| r.contains(want))
                .map(str::to_owned);
            hit.filter(|_| b["peers_refused"].as_u64().unwrap_or(0) > before)
        })
        .unwrap_or_else(|| {
            panic!(
                "{what}: b's bridge does not show the refusal ({want}): {}\n{}",
                ps_b(),
                logs()
            )
        });
        report.push(format!(
            "{what}:\n  the peer is told: {told}\n  b's srs ps shows: {shown}"
        ));
    }
    let ps = ps_b();
    assert_eq!(
        received_from(&ps, "a") + received_from(&ps, "c"),
        0,
        "a refused peer's data reached b: {ps}"
    );
    let ps_text = run(&mut srs(&prefixes[1], &["ps"]), Duration::from_secs(30));
    let ps_text = String::from_utf8_lossy(&ps_text.stdout).into_owned();
    assert!(
        ps_text
            .lines()
            .any(|l| l.starts_with("bridge ") && l.contains("Zenoh refused a peer: ")),
        "srs ps on b:\n{ps_text}"
    );

    // c is a station of the CA with its password, so it gets a session; but access control
    // lets it write only its own keys of what b takes in: its telemetry (any station's) crosses
    // and is refused by the envelope check, its plan requests as "a" never reach b's relay.
    let impostor = Peer {
        endpoint: ep.clone(),
        tls: Some(files(&certs, &certs, "c")),
        usrpwd: Some(("c", password("c"))),
    };
    let forged = in_netns(&lab.ns("x"), || {
        use zenoh::Wait;
        let s = impostor.open().expect("an authenticated station connects");
        let t0 = Instant::now();
        let mut sent = 0u64;
        let crossed = poll_ps(Duration::from_secs(20), || {
            s.put("srs/a/0/plan_request", vec![0u8; 64]).wait().unwrap();
            s.put("srs/c/0/telemetry", vec![0u8; 64]).wait().unwrap();
            sent += 1;
            let ps = ps_b();
            (t0.elapsed() >= SETTLE && received_from(&ps, "c") > 0).then_some(ps)
        });
        s.close().wait().unwrap();
        (crossed, sent)
    });
    let (crossed, sent) = forged;
    let ps = crossed.unwrap_or_else(|| {
        panic!(
            "c's own telemetry never reached b's relay (control): {}\n{}",
            ps_b(),
            logs()
        )
    });
    assert_eq!(
        received_from(&ps, "a"),
        0,
        "c's puts under a's name reached b: {ps}"
    );
    assert_eq!(in_route(&ps, "plan_request")["refused"], 0, "{ps}");
    assert_eq!(in_route(&ps, "plan_request")["samples"], 0, "{ps}");
    assert!(
        in_route(&ps, "telemetry")["refused"].as_u64().unwrap_or(0) > 0,
        "{ps}"
    );
    report.push(format!(
        "authenticated c putting under a's name ({sent} puts): {} received from a at b; its own telemetry: {} refused by the envelope check",
        received_from(&ps, "a"),
        in_route(&ps, "telemetry")["refused"]
    ));

    // The allowed station: a's plan request crosses to b.
    let mut up_a = up("a", &a, &prefixes[0]);
    let a_open = poll_ps(Duration::from_secs(60), || {
        let ps = ps_b();
        bridge_station(&ps, "a")
            .is_some_and(|s| s["alive"] == true)
            .then_some(())
    });
    assert!(a_open.is_some(), "b never heard station a\n{}", logs());
    let mut requester = Requester::new(&prefixes[0]);
    let got = wait_for(Duration::from_secs(20), || {
        let mut r = PlanRequest::zeroed();
        r.request_id = 7;
        let req = requester.send(r);
        let s = stream(&seen, "b", Topic::PlanRequest, 0);
        s.recs
            .iter()
            .find(|r| r.tag == 7)
            .map(|r| (r.origin_ns, req))
    });
    assert!(
        got.is_some(),
        "a's plan request never reached b\n{}",
        logs()
    );
    let reqs = stream(&seen, "b", Topic::PlanRequest, 0);
    assert!(
        reqs.recs.iter().all(|r| r.tag == 7),
        "b published plan requests that a did not send: {:?}",
        reqs.recs
    );

    stop.store(true, Ordering::Relaxed);
    monitor_b.join().unwrap();
    drop(requester);
    stop_and_check(vec![&mut up_a, &mut up_b], &prefixes, logs);
    eprintln!("refusals:\n{}", report.join("\n"));
    let _ = std::fs::remove_dir_all(&dir);
}
