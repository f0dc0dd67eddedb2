//! Service ownership under `srs up` (docs/architecture.md#service-ownership): a service of the
//! pipeline that a foreign process created first with smaller settings stops the start, named
//! with the setting and that process's node (a Rust node of the test, or a Python creator with
//! the official binding), before any role starts, and once that process is dead its service goes;
//! a compatible one is simply used; and once the supervisor holds the services, a foreign process
//! can only open them with what they support, even while no role has them open, and the roles
//! keep working.

use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::EventCreateError;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError,
};
use srs_e2e::*;
use srs_msgs::{PlanRequest, Topic};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn srs_up(pipeline: &Path, prefix: &str) -> Command {
    let mut c = Command::new(bin("srs"));
    c.arg("up")
        .arg(pipeline)
        .args(["--prefix", prefix])
        .env("RUST_LOG", "info");
    c
}

/// `srs up` that must fail before any role starts; its stderr.
fn refused_up(pipeline: &Path, prefix: &str) -> String {
    let out = run(
        srs_up(pipeline, prefix).env("RUST_BACKTRACE", "0"),
        Duration::from_secs(60),
    );
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    eprintln!("srs up:\n{err}");
    assert!(!out.status.success(), "srs up started: {err}");
    assert!(!err.contains("role started"), "a role was started: {err}");
    err
}

fn service(topic: Topic) -> ServiceName {
    ServiceName::new(&topic.service_name(0)).unwrap()
}

/// `srs topics`: its line for `service`.
fn topics_line(prefix: &str, service: &str) -> (String, String) {
    let out = run(&mut srs(prefix, &["topics"]), Duration::from_secs(30));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let line = text
        .lines()
        .find(|l| l.starts_with(&format!("{service} ")))
        .unwrap_or_default()
        .to_owned();
    (line, text)
}

fn role_state(prefix: &str, role: &str) -> Option<String> {
    let ps = try_ps(prefix)?;
    ps["roles"]
        .as_array()?
        .iter()
        .find(|r| r["role"] == role)
        .and_then(|r| r["state"].as_str().map(str::to_owned))
}

fn pipeline_dir(prefix: &str) -> PathBuf {
    fresh_dir(prefix)
}

/// The planner alone, its plan requests from outside.
fn planner_pipeline(dir: &Path) -> PathBuf {
    PipelineBuilder::new("own")
        .external(&["plan_request"])
        .role(planner_role())
        .write(dir)
}

/// A foreign creator with the official Python binding: `srs/0/plan_request` with another
/// payload and one publisher, in the prefix of argv[1], held until killed.
const PYTHON_CREATOR: &str = r#"
import ctypes, sys, time
import iceoryx2 as iox2

class Foreign(ctypes.Structure):
    _fields_ = [("v", ctypes.c_uint64)]
    @staticmethod
    def type_name() -> str:
        return "foreign::U64"

cfg = iox2.config.default()
cfg.global_cfg.prefix = iox2.FileName.new(sys.argv[1])
node = (iox2.NodeBuilder.new().name(iox2.NodeName.new("python-creator"))
        .config(cfg).create(iox2.ServiceType.Ipc))
service = (node.service_builder(iox2.ServiceName.new("srs/0/plan_request"))
           .publish_subscribe(Foreign).max_publishers(1).create())
time.sleep(600)
"#;

#[test]
fn srs_up_names_a_python_creator_and_starts_once_it_is_dead() {
    let guard = PrefixGuard::new("own_python");
    let prefix = guard.prefix.clone();
    let dir = pipeline_dir(&prefix);
    let pipeline = planner_pipeline(&dir);
    let mut py = Proc::spawn(
        "python creator",
        Command::new(venv_python())
            .args(["-c", PYTHON_CREATOR])
            .arg(&prefix),
    );
    let cfg = srs_runtime::iox_config(&prefix).unwrap();
    let name = service(Topic::PlanRequest);
    wait_for(Duration::from_secs(30), || {
        ipc::Service::does_exist(&name, &cfg, MessagingPattern::PublishSubscribe)
            .unwrap()
            .then_some(())
    })
    .expect("the Python creator never created srs/0/plan_request");

    let err = refused_up(&pipeline, &prefix);
    for want in [
        "srs/0/plan_request".to_owned(),
        format!(
            "payload type \"foreign::U64\", {:?} needed",
            srs_msgs::type_name_of::<PlanRequest>()
        ),
        "max_publishers 1 < 2 needed".to_owned(),
        format!("python-creator (pid {})", py.pid()),
    ] {
        assert!(err.contains(&want), "{want:?} not in: {err}");
    }

    // Killed, its node is dead: the next `srs up` removes what it left and starts.
    py.child.kill().unwrap();
    py.child.wait().unwrap();
    let mut up = launch(&pipeline, &prefix, &[]);
    wait_for(Duration::from_secs(30), || {
        (role_state(&prefix, "planner")? == "ready").then_some(())
    })
    .expect("the planner never became ready after the creator died");
    let status = up.interrupt_and_wait(Duration::from_secs(20));
    assert!(status.is_some_and(|s| s.success()), "srs up: {status:?}");
    drop((up, py));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn srs_up_names_a_foreign_service_with_fewer_publishers_and_starts_no_role() {
    let guard = PrefixGuard::new("own_foreign");
    let prefix = guard.prefix.clone();
    let dir = pipeline_dir(&prefix);
    let pipeline = planner_pipeline(&dir);
    let foreign = srs_runtime::open_node(&prefix, "foreign-creator").unwrap();
    let theirs = foreign
        .service_builder(&service(Topic::PlanRequest))
        .publish_subscribe::<PlanRequest>()
        .max_publishers(1)
        .create()
        .unwrap();

    let err = refused_up(&pipeline, &prefix);
    let me = std::process::id();
    for want in [
        "srs/0/plan_request",
        "max_publishers 1 < 2 needed",
        &format!("foreign-creator (pid {me})"),
    ] {
        assert!(err.contains(want), "{want:?} not in: {err}");
    }

    // A compatible service already there (an earlier run of ours left it, or a tool made it
    // with the station's settings) is simply used, and held by the supervisor from then on.
    drop(theirs);
    let compatible = srs_runtime::open_pubsub::<PlanRequest>(&foreign, 0).unwrap();
    let mut up = launch(&pipeline, &prefix, &[]);
    wait_for(Duration::from_secs(30), || {
        (role_state(&prefix, "planner")? == "ready").then_some(())
    })
    .expect("the planner never became ready");
    let (line, text) = topics_line(&prefix, "srs/0/plan_request");
    assert!(
        line.contains(&format!("supervisor (pid {})", up.pid())),
        "srs topics:\n{text}"
    );
    drop((compatible, foreign));
    let status = up.interrupt_and_wait(Duration::from_secs(20));
    assert!(status.is_some_and(|s| s.success()), "srs up: {status:?}");
    drop(up);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_foreign_process_can_only_open_the_services_of_a_running_pipeline() {
    let guard = PrefixGuard::new("own_held");
    let prefix = guard.prefix.clone();
    let dir = pipeline_dir(&prefix);
    let pipeline = PipelineBuilder::new("own_held")
        .external(&["steering", "plan_request"])
        .role(sim_link("ilc-straight.toml").args(&["--speed", "4"]))
        .role(sensing_role())
        .role(ilc_role("ilc-straight.toml"))
        .role(planner_role())
        .write(&dir);
    let mut up = launch_logged(&pipeline, &prefix, &[], &dir.join("up.log"));
    wait_for(Duration::from_secs(60), || {
        ready_pids(&prefix).filter(|p| p.len() == 4)
    })
    .expect("the pipeline never became ready");

    // Every service of the pipeline is the supervisor's.
    let out = run(&mut srs(&prefix, &["topics"]), Duration::from_secs(30));
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    eprintln!("srs topics:\n{text}");
    let owner = format!("supervisor (pid {})", up.pid());
    let services: Vec<&str> = text.lines().filter(|l| l.starts_with("srs/")).collect();
    assert!(services.len() >= 14, "srs topics:\n{text}");
    assert!(
        services.iter().all(|l| l.contains(&owner)),
        "srs topics:\n{text}"
    );

    // With its only role stopped, the plan request's service is still there: held.
    let stop = run(
        &mut srs(&prefix, &["stop", "planner"]),
        Duration::from_secs(30),
    );
    assert!(
        stop.status.success(),
        "{}",
        String::from_utf8_lossy(&stop.stderr)
    );
    wait_for(Duration::from_secs(20), || {
        (role_state(&prefix, "planner")? == "stopped").then_some(())
    })
    .expect("the planner never stopped");
    let (line, text) = topics_line(&prefix, "srs/0/plan_request");
    assert!(line.contains(&owner), "srs topics:\n{text}");

    let foreign = srs_runtime::open_node(&prefix, "foreign-creator").unwrap();
    let name = service(Topic::PlanRequest);
    let create = foreign
        .service_builder(&name)
        .publish_subscribe::<PlanRequest>()
        .max_publishers(1)
        .create();
    assert!(
        matches!(create, Err(PublishSubscribeCreateError::AlreadyExists)),
        "{:?}",
        create.err()
    );
    let open = foreign
        .service_builder(&name)
        .publish_subscribe::<PlanRequest>()
        .max_publishers(8)
        .open();
    assert!(
        matches!(
            open,
            Err(PublishSubscribeOpenError::DoesNotSupportRequestedAmountOfPublishers)
        ),
        "{:?}",
        open.err()
    );
    let event = ServiceName::new(&Topic::PlanRequest.event_name(0)).unwrap();
    let create = foreign
        .service_builder(&event)
        .event()
        .max_listeners(1)
        .create();
    assert!(
        matches!(create, Err(EventCreateError::AlreadyExists)),
        "{:?}",
        create.err()
    );
    // A service whose roles all run too: the state, with another payload type.
    let other = foreign
        .service_builder(&service(Topic::State))
        .publish_subscribe::<u64>()
        .open_or_create();
    assert!(other.is_err(), "opened srs/0/state as u64");

    // The roles keep working: the state goes on, the planner starts again on the held service.
    let s1 = last(&prefix, "state")["header"]["seq"].as_u64().unwrap();
    let s2 = last(&prefix, "state")["header"]["seq"].as_u64().unwrap();
    assert!(s2 > s1, "the state stopped: seq {s1} then {s2}");
    let start = run(
        &mut srs(&prefix, &["start", "planner"]),
        Duration::from_secs(30),
    );
    assert!(
        start.status.success(),
        "{}",
        String::from_utf8_lossy(&start.stderr)
    );
    wait_for(Duration::from_secs(60), || {
        ready_pids(&prefix).filter(|p| p.len() == 4)
    })
    .expect("the pipeline was not ready again after the planner's start");

    drop(foreign);
    let status = up.interrupt_and_wait(Duration::from_secs(20));
    assert!(status.is_some_and(|s| s.success()), "srs up: {status:?}");
    drop(up);
    let _ = std::fs::remove_dir_all(&dir);
}
