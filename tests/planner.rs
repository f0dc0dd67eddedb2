//! The real `srs-planner` binary under a private prefix: a plan request for fig10a is answered
//! with an `Ok` path that ends at the goal; an impossible one (goal inside an obstacle) and a
//! malformed one are answered with `Failed` and the reason; Ctrl-C leaves nothing behind.

use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use srs_e2e::*;
use srs_msgs::{Heartbeat, Message, Path, PathStatus, PlanRequest, PlannerKind, RoleState};
use srs_runtime::{Sub, cleanup_prefix, iox_config, now_ns, open_pubsub};
use srs_scenario::Scenario;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const FIG10A: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../deploy/scenarios/fig10a.toml"
);

struct Client {
    publisher: Publisher<ipc::Service, PlanRequest, ()>,
    paths: Sub<Path>,
    seq: u64,
}

impl Client {
    /// Sends `req` with its header stamped; returns what was sent.
    fn send(&mut self, mut req: PlanRequest) -> PlanRequest {
        self.seq += 1;
        req.header.seq = self.seq;
        req.header.stamp_ns = now_ns();
        req.header.origin_ns = req.header.stamp_ns;
        let sample = self.publisher.loan_uninit().expect("loan a request sample");
        sample.write_payload(req).send().expect("send the request");
        req
    }

    /// The path answering `request_id`, skipping any other.
    fn answer(&mut self, request_id: u64, timeout: Duration) -> Path {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            while let Some(p) = self.paths.recv().expect("receive a path") {
                if p.request_id == request_id {
                    return p;
                }
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        panic!("no path for request {request_id} within {timeout:?}");
    }
}

/// Cleans the prefix when dropped, so a failing assertion leaves no shared memory behind either
/// (declared first: dropped after the planner process and the client's node).
struct CleanPrefix(String);

impl Drop for CleanPrefix {
    fn drop(&mut self) {
        cleanup_prefix(&self.0);
    }
}

#[test]
fn planner_service_answers_every_request() {
    let prefix = unique_prefix("planner");
    let _clean = CleanPrefix(prefix.clone());
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let log = std::fs::File::create(dir.join("planner.log")).unwrap();
    let mut planner = Proc::spawn(
        "srs-planner",
        Command::new(bin("srs-planner"))
            .args(["--prefix", &prefix, "--time-limit", "5"])
            .stdout(Stdio::null())
            .stderr(log),
    );
    let pid = planner.pid();

    let scenario = Scenario::load(FIG10A).unwrap();
    {
        let cfg = iox_config(&prefix).unwrap();
        let node = NodeBuilder::new()
            .name(&NodeName::new("e2e-planner-client").unwrap())
            .config(&cfg)
            .create::<ipc::Service>()
            .unwrap();
        let mut heartbeats = Sub::<Heartbeat>::open(&node, 0).unwrap();
        let requests = open_pubsub::<PlanRequest>(&node, 0).unwrap();
        let mut client = Client {
            publisher: requests.publisher_builder().create().unwrap(),
            paths: Sub::<Path>::open(&node, 0).unwrap(),
            seq: 0,
        };
        // Ready is announced after the planner's ports exist, so a request sent now reaches it.
        wait_for(Duration::from_secs(20), || {
            while let Ok(Some(h)) = heartbeats.recv() {
                if h.role.as_str() == "planner" && h.state() == Some(RoleState::Ready) {
                    return Some(());
                }
            }
            None
        })
        .expect("the planner never reported ready");

        // 1. fig10a: a path that ends within the goal tolerances.
        let req = client.send(srs_planner::msgs::request_from_scenario(&scenario, 101).unwrap());
        let p = client.answer(101, Duration::from_secs(20));
        assert_eq!(p.status(), PathStatus::Ok, "reason: {}", p.reason.as_str());
        assert_eq!(p.planner, PlannerKind::Astar as u8);
        assert!(p.n_nodes >= 2 && p.length > 0.0, "{:?}", p.to_json());
        let first = p.nodes()[0].pose;
        assert!((first.x - req.start.x).hypot(first.y - req.start.y) < 1e-9);
        let end = p.nodes().last().unwrap().pose;
        let d = (end.x - req.goal.x).hypot(end.y - req.goal.y);
        let dh = srs_msgs::wrap_angle(end.theta - req.goal.theta).abs();
        assert!(
            d <= req.position_tolerance + 1e-9,
            "ends {d} m from the goal"
        );
        assert!(
            dh <= req.heading_tolerance + 1e-9,
            "ends {dh} rad off the goal heading"
        );
        assert_eq!(p.header.origin_ns, req.header.origin_ns);
        assert!(p.header.seq >= 1);

        // 2. The goal inside an obstacle: Failed, with the reason.
        let mut bad = srs_planner::msgs::request_from_scenario(&scenario, 102).unwrap();
        let o = bad.world.obstacles()[0];
        bad.goal = srs_msgs::Pose::new(o.x, o.y, bad.goal.theta);
        client.send(bad);
        let p = client.answer(102, Duration::from_secs(20));
        assert_eq!(p.status(), PathStatus::Failed);
        assert_eq!(p.n_nodes, 0);
        assert!(
            p.reason.as_str().starts_with("goal_in_collision:"),
            "reason: {}",
            p.reason.as_str()
        );

        // 3. A malformed request (an unknown planner kind) is answered too, naming the field.
        let mut bad = srs_planner::msgs::request_from_scenario(&scenario, 103).unwrap();
        bad.planner = 200;
        client.send(bad);
        let p = client.answer(103, Duration::from_secs(20));
        assert_eq!(p.status(), PathStatus::Failed);
        assert!(
            p.reason.as_str().starts_with("invalid: planner"),
            "reason: {}",
            p.reason.as_str()
        );

        // The service survived all three and still answers.
        let mut again = srs_planner::msgs::request_from_scenario(&scenario, 104).unwrap();
        again.set_planner(PlannerKind::Paper);
        client.send(again);
        let p = client.answer(104, Duration::from_secs(20));
        assert_eq!(p.planner, PlannerKind::Paper as u8);
        assert_ne!(p.status(), PathStatus::None);
    }

    let status = planner
        .interrupt_and_wait(Duration::from_secs(10))
        .expect("srs-planner did not stop on SIGINT");
    assert!(status.success(), "srs-planner exit: {status}");
    assert!(!process_exists(pid), "srs-planner {pid} still exists");
    cleanup_prefix(&prefix);
    let left = leftover_files(&prefix);
    assert!(left.is_empty(), "iceoryx2 files left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
