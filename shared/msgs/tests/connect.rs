//! A process built against another version of a payload is refused when it opens the service.

use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use srs_msgs::{Header, MAX_MODULES, Message, Pose, SnakeState, Telemetry, Topic};

/// The same layout as `Telemetry`, declared as an older version.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("srs::Telemetry/v0")]
struct TelemetryV0 {
    bytes: [u64; core::mem::size_of::<Telemetry>() / 8],
}

/// The current name with a different layout (a change made without a version bump).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("srs::Telemetry/v1")]
struct TelemetryGrown {
    bytes: [u64; core::mem::size_of::<Telemetry>() / 8 + 1],
}

/// `SnakeState` with `speed` and `gait_phase` swapped: same size, alignment and versioned base
/// name. Before fingerprints iceoryx2 connected it and it read the speed as the gait phase.
#[derive(Debug, Clone, Copy, srs_msgs::Layout)]
#[repr(C)]
#[layout("srs::SnakeState/v1")]
struct SnakeStateSwapped {
    header: Header,
    pose: Pose,
    gait_phase: f64,
    speed: f64,
    period: u32,
    n_modules: u8,
    pose_valid: u8,
    amplitudes_valid: u8,
    _reserved: u8,
    angle: [f64; MAX_MODULES],
    amp_pos: [f64; MAX_MODULES],
    amp_neg: [f64; MAX_MODULES],
}

fn config(prefix: &str) -> Config {
    let mut cfg = Config::global_config().clone();
    cfg.global.prefix = FileName::new(prefix.as_bytes()).unwrap();
    cfg
}

#[test]
fn other_versions_are_refused_at_connect() {
    let prefix = format!("msgs_connect_{}_", std::process::id());
    let cfg = config(&prefix);
    let node = NodeBuilder::new()
        .config(&cfg)
        .create::<ipc::Service>()
        .unwrap();
    let name = ServiceName::new(&Topic::Telemetry.service_name(0)).unwrap();
    let service = node
        .service_builder(&name)
        .publish_subscribe::<Telemetry>()
        .open_or_create()
        .unwrap();
    let _publisher = service.publisher_builder().create().unwrap();

    let old = node
        .service_builder(&name)
        .publish_subscribe::<TelemetryV0>()
        .open();
    assert!(
        matches!(old, Err(PublishSubscribeOpenError::IncompatibleTypes)),
        "{old:?}"
    );
    let grown = node
        .service_builder(&name)
        .publish_subscribe::<TelemetryGrown>()
        .open();
    assert!(
        matches!(grown, Err(PublishSubscribeOpenError::IncompatibleTypes)),
        "{grown:?}"
    );
    // The matching version connects and receives.
    let same = node
        .service_builder(&name)
        .publish_subscribe::<Telemetry>()
        .open()
        .unwrap();
    let sub = same.subscriber_builder().create().unwrap();
    _publisher.send_copy(Telemetry::new(0, 4).unwrap()).unwrap();
    assert_eq!(sub.receive().unwrap().unwrap().payload().n_modules, 4);
    let _ = Telemetry::zeroed();
    drop((sub, same, _publisher, service, node));
    // SAFETY: this test's prefix is its own and its only node is gone.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&cfg) }.unwrap();
}

#[test]
fn a_reordered_layout_is_refused_at_connect() {
    assert_eq!(size_of::<SnakeStateSwapped>(), size_of::<SnakeState>());
    assert_eq!(align_of::<SnakeStateSwapped>(), align_of::<SnakeState>());
    let prefix = format!("msgs_reorder_{}_", std::process::id());
    let cfg = config(&prefix);
    let node = NodeBuilder::new()
        .config(&cfg)
        .create::<ipc::Service>()
        .unwrap();
    let name = ServiceName::new(&Topic::State.service_name(0)).unwrap();
    let service = node
        .service_builder(&name)
        .publish_subscribe::<SnakeState>()
        .open_or_create()
        .unwrap();
    let swapped = node
        .service_builder(&name)
        .publish_subscribe::<SnakeStateSwapped>()
        .open();
    assert!(
        matches!(swapped, Err(PublishSubscribeOpenError::IncompatibleTypes)),
        "{swapped:?}"
    );
    drop((service, node));
    // SAFETY: this test's prefix is its own and its only node is gone.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&cfg) }.unwrap();
}
