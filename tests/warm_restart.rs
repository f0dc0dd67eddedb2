//! Warm restart (docs/run-state.md#checkpoints): a SIGKILLed role restarted by `srs up` costs a
//! gap, not the run. The ILC resumes its learned duties and iteration, the tracker its waypoint,
//! and a restarted planner answers the current request again so the path topic holds its path.
//!
//! A checkpoint is not trusted: one replaced with a state the role cannot have been in (a sim
//! pose outside the arena, ILC duties above 1, a tracker waypoint past its path) is refused, said so in the role's log, and the
//! restarted role starts cold.
//!
//! Messages are read in the test with raw iceoryx2 subscribers, whose samples name their
//! publisher: the first sample from a new publisher is the restarted process's first word.

use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use srs_e2e::*;
use srs_msgs::{
    GaitCommand, Heartbeat, Message, MocapFrame, Path, PathStatus, PlanRequest, RoleState,
    SnakeState, Steering, TrackStatus,
};
use srs_runtime::{Checkpoint, Sub, iox_config, now_ns, open_pubsub};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

fn test_node(prefix: &str) -> Node<ipc::Service> {
    NodeBuilder::new()
        .config(&iox_config(prefix).unwrap())
        .create::<ipc::Service>()
        .unwrap()
}

/// A subscriber that also tells which publisher sent each sample.
struct Tap<M: Message> {
    sub: Subscriber<ipc::Service, M, ()>,
}

impl<M: Message> Tap<M> {
    fn new(node: &Node<ipc::Service>) -> Self {
        let service = open_pubsub::<M>(node, 0).unwrap();
        Self {
            sub: service.subscriber_builder().create().unwrap(),
        }
    }
    fn recv(&self) -> Option<(UniquePublisherId, M)> {
        let s = self.sub.receive().unwrap()?;
        Some((s.origin(), *s.payload()))
    }
}

/// Role → (pid, state) of the newest heartbeat of each role.
#[derive(Default)]
struct Roles(BTreeMap<String, (u32, Option<RoleState>)>);

impl Roles {
    fn update(&mut self, hb: &mut Sub<Heartbeat>) {
        while let Some(h) = hb.recv().unwrap() {
            self.0
                .insert(h.role.as_str().to_owned(), (h.pid, h.state()));
        }
    }
    fn ready_pid(&self, role: &str) -> Option<u32> {
        self.0
            .get(role)
            .filter(|(_, s)| *s == Some(RoleState::Ready))
            .map(|(p, _)| *p)
    }
    /// The pid of `role` once a process other than `old` reports ready.
    fn wait_restart(&mut self, hb: &mut Sub<Heartbeat>, role: &str, old: u32) -> u32 {
        wait_for(Duration::from_secs(20), || {
            self.update(hb);
            self.ready_pid(role).filter(|p| *p != old)
        })
        .unwrap_or_else(|| panic!("{role} was not restarted"))
    }
}

/// [`wait_for`] polling every 2 ms, for timing a restart.
fn poll<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if let Some(v) = f() {
            return Some(v);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    None
}

fn stop(mut launcher: Proc, prefix: &str) {
    let status = launcher
        .interrupt_and_wait(Duration::from_secs(15))
        .expect("launcher did not stop");
    assert!(status.success(), "launcher exit: {status}");
    // The run's checkpoints go with it: its run directory is removed.
    let left = leftover_files(prefix);
    assert!(left.is_empty(), "files left behind: {left:?}");
}

#[test]
fn ilc_resumes_its_learned_duties_after_sigkill() {
    let guard = PrefixGuard::new("warm_ilc");
    let prefix = guard.prefix.clone();
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let pipeline = write_ilc_pipeline(&dir, "warm-ilc");
    let log = dir.join("pipeline.log");
    let launcher = launch_logged(&pipeline, &prefix, &["--clock", "source"], &log);
    {
        let node = test_node(&prefix);
        let mut hb = Sub::<Heartbeat>::open(&node, 0).unwrap();
        let commands = Tap::<GaitCommand>::new(&node);
        let mut roles = Roles::default();
        // Six learning periods (1 Hz gait at 4×) after the open loop and the observation.
        let (old, recorded) = wait_for(Duration::from_secs(60), || {
            let mut newest = None;
            while let Some(c) = commands.recv() {
                newest = Some(c);
            }
            newest.filter(|(_, c)| c.iteration >= 6)
        })
        .expect("the ILC never reached 6 iterations");
        let pid = wait_for(Duration::from_secs(10), || {
            roles.update(&mut hb);
            roles.ready_pid("controller")
        })
        .expect("no controller heartbeat");
        signal(pid, libc::SIGKILL);
        let killed = Instant::now();

        // The last command of the old process, and the first ones of its successor.
        let mut last_old = recorded;
        let mut last_old_at = killed;
        let mut new = Vec::new();
        let end = Instant::now() + Duration::from_secs(20);
        while new.len() < 3 && Instant::now() < end {
            while let Some((origin, c)) = commands.recv() {
                if origin == old {
                    last_old = c;
                    last_old_at = Instant::now();
                } else {
                    new.push((Instant::now(), c));
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        assert!(!new.is_empty(), "no command from a restarted controller");
        let new_pid = roles.wait_restart(&mut hb, "controller", pid);
        let (first_at, first) = new[0];
        eprintln!(
            "ILC: recorded iteration {} (seq {}), last before the kill {} (seq {}), first after \
             the restart {} (seq {}); command gap {:.0} ms; duties before {:?}, after {:?}",
            recorded.iteration,
            recorded.header.seq,
            last_old.iteration,
            last_old.header.seq,
            first.iteration,
            first.header.seq,
            (first_at - last_old_at.min(first_at)).as_secs_f64() * 1e3,
            &last_old.duty_pos[..4],
            &first.duty_pos[..4],
        );
        assert_ne!(new_pid, pid);
        assert!(
            first.iteration >= recorded.iteration,
            "restarted from scratch"
        );
        // The checkpoint is written before each send, so it is at most one command ahead; the
        // first period after the restart is not learned from.
        assert!(
            (last_old.iteration..=last_old.iteration + 1).contains(&first.iteration),
            "iteration {} after {}",
            first.iteration,
            last_old.iteration
        );
        let duties = |c: &GaitCommand| -> Vec<f64> {
            c.duty_pos[..4]
                .iter()
                .chain(&c.duty_neg[..4])
                .copied()
                .collect()
        };
        if first.iteration == last_old.iteration {
            for (a, b) in duties(&last_old).iter().zip(duties(&first)) {
                assert!((a - b).abs() < 1e-6, "duty {a} became {b}");
            }
        }
        assert!(
            duties(&first).iter().any(|d| *d < 0.999),
            "duties back at 1.0: {:?}",
            duties(&first)
        );
        assert!(
            first.header.seq > last_old.header.seq,
            "seq {} after {}",
            first.header.seq,
            last_old.header.seq
        );
        // And it goes on learning.
        wait_for(Duration::from_secs(20), || {
            while let Some((_, c)) = commands.recv() {
                if c.iteration > first.iteration + 1 {
                    return Some(());
                }
            }
            None
        })
        .expect("the resumed ILC stopped learning");
    }
    stop(launcher, &prefix);
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(
        text.contains("resumed ILC at iteration") && text.contains("source=\"checkpoint\""),
        "no resume in the log:\n{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A plan requester like `srs navigate`'s, which also keeps the request's history deliverable.
struct Requester {
    publisher: Publisher<ipc::Service, PlanRequest, ()>,
}

impl Requester {
    fn send(&self, mut req: PlanRequest) {
        req.header.seq = 1;
        req.header.stamp_ns = now_ns();
        req.header.origin_ns = req.header.stamp_ns;
        let sample = self.publisher.loan_uninit().unwrap();
        sample.write_payload(req).send().unwrap();
    }
    /// iceoryx2 hands a new subscriber (a restarted planner) the history only when the publisher
    /// sends or updates its connections.
    fn serve_history(&self) {
        self.publisher.update_connections().unwrap();
    }
}

/// The simulator role on fig10a at 4× real time.
fn fig10a_sim() -> RoleBuilder {
    sim_link("fig10a.toml").args(&["--speed", "4"])
}

#[test]
fn tracker_and_planner_resume_the_navigation() {
    let guard = PrefixGuard::new("warm_nav");
    let prefix = guard.prefix.clone();
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    // The test publishes the plan requests.
    let pipeline = PipelineBuilder::new("warm-navigate")
        .external(&["plan_request"])
        .role(fig10a_sim())
        .role(sensing_role())
        .role(planner_role())
        .role(tracker_role())
        .role(ilc_role("navigate-ilc.toml"))
        .write(&dir);
    let log = dir.join("pipeline.log");
    let launcher = launch_logged(&pipeline, &prefix, &["--clock", "source"], &log);
    {
        let node = test_node(&prefix);
        let mut hb = Sub::<Heartbeat>::open(&node, 0).unwrap();
        let mut states = Sub::<SnakeState>::open(&node, 0).unwrap();
        let steering = Tap::<Steering>::new(&node);
        let paths = Tap::<Path>::new(&node);
        let requester = Requester {
            publisher: open_pubsub::<PlanRequest>(&node, 0)
                .unwrap()
                .publisher_builder()
                .create()
                .unwrap(),
        };
        let mut roles = Roles::default();
        let all = ["link", "sensing", "planner", "tracker", "controller"];
        wait_for(Duration::from_secs(60), || {
            roles.update(&mut hb);
            let pose = states.latest().unwrap().is_some_and(|s| s.pose_valid != 0);
            (pose && all.iter().all(|r| roles.ready_pid(r).is_some())).then_some(())
        })
        .expect("the pipeline never got ready");
        let scenario =
            srs_scenario::Scenario::load(deploy_dir().join("scenarios/fig10a.toml")).unwrap();
        let request_id = 42;
        requester.send(srs_planner::msgs::request_from_scenario(&scenario, request_id).unwrap());
        let (planner_origin, path) = wait_for(Duration::from_secs(20), || {
            std::iter::from_fn(|| paths.recv()).find(|(_, p)| p.request_id == request_id)
        })
        .expect("no path");
        assert_eq!(path.status(), PathStatus::Ok, "{}", path.reason.as_str());

        // 1. The tracker, killed on its way to waypoint 2 or later.
        let (tracker_origin, before) = wait_for(Duration::from_secs(30), || {
            let mut newest = None;
            while let Some(s) = steering.recv() {
                newest = Some(s);
            }
            newest.filter(|(_, s)| {
                s.request_id == request_id
                    && s.waypoint >= 2
                    && TrackStatus::from_u8(s.status) == TrackStatus::Tracking
            })
        })
        .expect("the tracker never reached waypoint 2");
        roles.update(&mut hb);
        let tracker = roles.ready_pid("tracker").expect("no tracker heartbeat");
        signal(tracker, libc::SIGKILL);
        let killed = Instant::now();
        let mut last_old = before;
        let (first_at, after) = poll(Duration::from_secs(20), || {
            while let Some((origin, s)) = steering.recv() {
                if origin == tracker_origin {
                    last_old = s;
                } else {
                    return Some((Instant::now(), s));
                }
            }
            None
        })
        .expect("no steering from a restarted tracker");
        roles.wait_restart(&mut hb, "tracker", tracker);
        eprintln!(
            "tracker: waypoint {} when killed (last sent {}), first steering after the restart \
             at waypoint {} of {} ({:?}), {:.0} ms after the kill",
            before.waypoint,
            last_old.waypoint,
            after.waypoint,
            after.n_waypoints,
            TrackStatus::from_u8(after.status),
            (first_at - killed).as_secs_f64() * 1e3
        );
        assert_eq!(after.request_id, request_id);
        assert_ne!(TrackStatus::from_u8(after.status), TrackStatus::Idle);
        assert!(
            after.waypoint >= last_old.waypoint,
            "tracker restarted at waypoint {} after {}",
            after.waypoint,
            last_old.waypoint
        );

        // 2. The planner: its path history died with it; the restarted one answers the
        // request again, and the tracker carries on along the path it has.
        roles.update(&mut hb);
        let planner = roles.ready_pid("planner").expect("no planner heartbeat");
        signal(planner, libc::SIGKILL);
        let killed = Instant::now();
        roles.wait_restart(&mut hb, "planner", planner);
        let late = Tap::<Path>::new(&node);
        let (origin, again) = poll(Duration::from_secs(20), || {
            requester.serve_history();
            std::iter::from_fn(|| late.recv()).last()
        })
        .expect("the path topic holds no path after the planner restart");
        eprintln!(
            "planner: path of request {} ({:?}, {} nodes) back on the path topic {:.0} ms after \
             the kill",
            again.request_id,
            again.status(),
            again.n_nodes,
            (Instant::now() - killed).as_secs_f64() * 1e3
        );
        assert_ne!(origin, planner_origin, "a path of the killed planner");
        assert_eq!(again.request_id, request_id);
        assert_eq!(again.status(), PathStatus::Ok);
        let (resumed_origin, later) = wait_for(Duration::from_secs(10), || {
            let mut newest = None;
            while let Some(s) = steering.recv() {
                newest = Some(s);
            }
            newest
        })
        .expect("no steering after the planner restart");
        assert_eq!(later.request_id, request_id);
        assert!(
            later.waypoint >= after.waypoint,
            "the re-sent path restarted the tracking: waypoint {} after {}",
            later.waypoint,
            after.waypoint
        );

        // 3. The tracker once more, its checkpoint forged to a waypoint past the path's end: it
        // is refused, and the restarted tracker takes up the planner's path from its start,
        // skipping the waypoints the snake has passed (not steering for the goal at once).
        roles.update(&mut hb);
        let tracker = roles.ready_pid("tracker").expect("no tracker heartbeat");
        forge_and_kill(&prefix, "tracker", tracker, |v| v["waypoint"] = 99.into());
        roles.wait_restart(&mut hb, "tracker", tracker);
        let (_, cold) = wait_for(Duration::from_secs(20), || {
            std::iter::from_fn(|| steering.recv()).find(|(o, s)| {
                *o != tracker_origin
                    && *o != resumed_origin
                    && TrackStatus::from_u8(s.status) == TrackStatus::Tracking
            })
        })
        .expect("the restarted tracker never tracked the planner's path");
        eprintln!(
            "tracker: checkpoint forged to waypoint 99; the restarted tracker tracks request {} \
             at waypoint {} of {} (was at {})",
            cold.request_id, cold.waypoint, cold.n_waypoints, later.waypoint
        );
        assert_eq!(cold.request_id, request_id);
        assert!(
            cold.waypoint + 1 < cold.n_waypoints,
            "the restarted tracker steers for the last waypoint {} of {}",
            cold.waypoint,
            cold.n_waypoints
        );
    }
    stop(launcher, &prefix);
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(
        text.contains("resumed tracking at waypoint"),
        "no resume in the log:\n{text}"
    );
    assert_refused(
        &log,
        &prefix,
        ("tracker", "tracker"),
        "checkpoint tracker-0: waypoint 99 is past the path's last waypoint",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Replaces the checkpoint of `role` (snake 0) with its current content changed by `forge`,
/// while the process that writes it is stopped, then kills that process. The forged state goes
/// through `srs_runtime::Checkpoint::save`, so it is in whatever envelope the runtime writes.
fn forge_and_kill(prefix: &str, role: &str, pid: u32, forge: impl FnOnce(&mut serde_json::Value)) {
    let checkpoint = Checkpoint::new(prefix, role, 0);
    let mut state = wait_for(Duration::from_secs(20), || {
        checkpoint.load::<serde_json::Value>().ok().flatten()
    })
    .unwrap_or_else(|| panic!("no checkpoint at {}", checkpoint.path().display()));
    // Stopped, it cannot save over the forgery before it dies.
    signal(pid, libc::SIGSTOP);
    state = checkpoint
        .load::<serde_json::Value>()
        .unwrap()
        .unwrap_or(state);
    forge(&mut state);
    checkpoint.save(&state).unwrap();
    signal(pid, libc::SIGKILL);
}

/// The log lines of `role` that refuse its checkpoint.
fn refusals(log: &std::path::Path, role: &str) -> Vec<String> {
    log_lines(log, role, "refused the checkpoint")
}

/// That the pipeline log has a warning of `role` refusing the checkpoint of `checkpoint_role`
/// (snake 0), naming its file and `reason`.
fn assert_refused(
    log: &std::path::Path,
    prefix: &str,
    (role, checkpoint_role): (&str, &str),
    reason: &str,
) {
    let file = Checkpoint::new(prefix, checkpoint_role, 0);
    let file = file.path().display().to_string();
    let lines = refusals(log, role);
    eprintln!("{}", lines.join("\n"));
    assert!(
        lines
            .iter()
            .any(|l| l.contains("WARN") && l.contains(&file) && l.contains(reason)),
        "no refusal of {file} ({reason}) in the {role}'s log:\n{}",
        std::fs::read_to_string(log).unwrap_or_default()
    );
}

#[test]
fn a_sim_checkpoint_outside_the_arena_is_refused() {
    let guard = PrefixGuard::new("warm_forged_sim");
    let prefix = guard.prefix.clone();
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    // The sim alone: nothing commands it.
    let pipeline = PipelineBuilder::new("forged-sim")
        .external(&["command"])
        .role(fig10a_sim())
        .write(&dir);
    let scenario =
        srs_scenario::Scenario::load(deploy_dir().join("scenarios/fig10a.toml")).unwrap();
    let (arena, start) = (scenario.arena.unwrap(), scenario.start.unwrap());
    let log = dir.join("pipeline.log");
    let launcher = launch_logged(&pipeline, &prefix, &["--clock", "source"], &log);
    {
        let node = test_node(&prefix);
        let mut hb = Sub::<Heartbeat>::open(&node, 0).unwrap();
        let mocap = Tap::<MocapFrame>::new(&node);
        let mut roles = Roles::default();
        let pid = wait_for(Duration::from_secs(30), || {
            roles.update(&mut hb);
            roles.ready_pid("link")
        })
        .expect("no sim heartbeat");
        let (first_origin, _) =
            wait_for(Duration::from_secs(20), || mocap.recv()).expect("no mocap");
        // A genuine checkpoint is resumed from.
        wait_for(Duration::from_secs(20), || {
            Checkpoint::new(&prefix, "link-sim", 0)
                .load::<serde_json::Value>()
                .ok()
                .flatten()
        })
        .expect("no sim checkpoint");
        signal(pid, libc::SIGKILL);
        let pid = roles.wait_restart(&mut hb, "link", pid);
        wait_for(Duration::from_secs(10), || {
            let resumed = log_lines(&log, "link", "resumed from the checkpoint");
            (!resumed.is_empty()).then_some(())
        })
        .expect("the sim did not resume from its own checkpoint");
        assert!(
            refusals(&log, "link").is_empty(),
            "a genuine checkpoint was refused"
        );
        // Then one forged to a pose outside the arena is not.
        let (old, _) = wait_for(Duration::from_secs(20), || {
            std::iter::from_fn(|| mocap.recv()).find(|(o, _)| *o != first_origin)
        })
        .expect("no mocap from the resumed sim");
        forge_and_kill(&prefix, "link-sim", pid, |v| {
            v["x"] = 42.0.into();
            v["y"] = (-17.0).into();
        });
        roles.wait_restart(&mut hb, "link", pid);
        let (_, first) = wait_for(Duration::from_secs(20), || {
            std::iter::from_fn(|| mocap.recv()).find(|(o, _)| *o != old && *o != first_origin)
        })
        .expect("no mocap from the restarted sim");
        let markers = &first.markers[..usize::from(first.n_markers)];
        let n = markers.len() as f64;
        let (cx, cy) = (
            markers.iter().map(|m| m[0]).sum::<f64>() / n,
            markers.iter().map(|m| m[1]).sum::<f64>() / n,
        );
        eprintln!(
            "sim: checkpoint forged to (42, -17); the restarted sim's first markers are centred \
             at ({cx:.3}, {cy:.3}), the scenario starts at ({}, {})",
            start.x, start.y
        );
        assert!(
            markers.iter().all(|m| arena.contains(*m)),
            "the restarted sim is outside the arena: {markers:?}"
        );
        assert!(
            (cx - start.x).hypot(cy - start.y) < 0.3,
            "the restarted sim is not at the scenario's start: ({cx}, {cy})"
        );
    }
    stop(launcher, &prefix);
    assert_refused(
        &log,
        &prefix,
        ("link", "link-sim"),
        "checkpoint link-sim-0: pose x = 42 m is outside the arena [0, 4] m",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn forged_ilc_duties_are_refused() {
    let guard = PrefixGuard::new("warm_forged_ilc");
    let prefix = guard.prefix.clone();
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let pipeline = write_ilc_pipeline(&dir, "forged-ilc");
    let log = dir.join("pipeline.log");
    let launcher = launch_logged(&pipeline, &prefix, &["--clock", "source"], &log);
    {
        let node = test_node(&prefix);
        let mut hb = Sub::<Heartbeat>::open(&node, 0).unwrap();
        let commands = Tap::<GaitCommand>::new(&node);
        let mut roles = Roles::default();
        // Learned something: a warm restart would resume at iteration 2 or later.
        let (old, _) = wait_for(Duration::from_secs(60), || {
            std::iter::from_fn(|| commands.recv()).find(|(_, c)| c.iteration >= 2)
        })
        .expect("the ILC never reached 2 iterations");
        let pid = wait_for(Duration::from_secs(10), || {
            roles.update(&mut hb);
            roles.ready_pid("controller")
        })
        .expect("no controller heartbeat");
        forge_and_kill(&prefix, "controller", pid, |v| {
            v["duty_pos"][0] = 7.5.into();
        });
        roles.wait_restart(&mut hb, "controller", pid);
        let (_, first) = wait_for(Duration::from_secs(20), || {
            std::iter::from_fn(|| commands.recv()).find(|(origin, _)| *origin != old)
        })
        .expect("no command from the restarted controller");
        eprintln!(
            "ILC: checkpoint forged to duty_pos[0] = 7.5; the restarted ILC's first command: \
             iteration {}, duties {:?} / {:?}",
            first.iteration,
            &first.duty_pos[..4],
            &first.duty_neg[..4]
        );
        assert_eq!(first.iteration, 0, "the forged checkpoint was resumed");
        assert!(
            first.duty_pos[..4]
                .iter()
                .chain(&first.duty_neg[..4])
                .all(|d| (0.0..=1.0).contains(d)),
            "duties outside [0, 1] were sent"
        );
    }
    stop(launcher, &prefix);
    assert_refused(
        &log,
        &prefix,
        ("controller", "controller"),
        "checkpoint controller-0: duty_pos[0] is 7.5: outside [0, 1]",
    );
    let _ = std::fs::remove_dir_all(&dir);
}
