//! Service ownership with real iceoryx2 services, each test in its own prefix: a service held by
//! `create_service` can only be opened by a process that comes later, and one created first by
//! another program with smaller settings is reported naming the setting and its node.

mod common;

use common::PrefixGuard;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError,
};
use srs_runtime::msgs::{PlanRequest, Topic, TopicName};
use srs_runtime::{CheckError, OpenError, check_services, create_service, iox_config, open_node};
use srs_runtime::{open_event, open_pubsub};

fn foreign_node(prefix: &str) -> Node<ipc::Service> {
    open_node(prefix, "foreign-creator").unwrap()
}

fn plan_request_name() -> ServiceName {
    ServiceName::new(&Topic::PlanRequest.service_name(0)).unwrap()
}

#[test]
fn a_foreign_service_with_fewer_publishers_is_named_with_its_node() {
    let guard = PrefixGuard::new("svc_foreign");
    let foreign = foreign_node(&guard.0);
    let _theirs = foreign
        .service_builder(&plan_request_name())
        .publish_subscribe::<PlanRequest>()
        .max_publishers(1)
        .create()
        .unwrap();
    let cfg = iox_config(&guard.0).unwrap();
    let names = [TopicName {
        topic: Topic::PlanRequest,
        snake: 0,
    }];
    let err = check_services(&cfg, &names).unwrap_err();
    let CheckError::Incompatible(found) = &err else {
        panic!("{err}")
    };
    assert_eq!(found.len(), 1, "{err}");
    assert_eq!(found[0].service, "srs/0/plan_request");
    let text = err.to_string();
    let pid = std::process::id();
    assert!(
        text.contains("max_publishers 1 < 2 needed")
            && text.contains(&format!("foreign-creator (pid {pid})")),
        "{text}"
    );
    // A role's port is refused with the same report, iceoryx2's error kept.
    let ours = open_node(&guard.0, "planner.astar.0").unwrap();
    let err = match open_pubsub::<PlanRequest>(&ours, 0) {
        Ok(_) => panic!("opened a service with one publisher for two"),
        Err(e) => e,
    };
    assert!(matches!(err, OpenError::Incompatible { .. }), "{err:?}");
    let text = err.to_string();
    assert!(
        text.contains("max_publishers 1 < 2 needed")
            && text.contains("DoesNotSupportRequestedAmountOfPublishers"),
        "{text}"
    );
    // Holding it as the supervisor does is refused the same way.
    assert!(matches!(
        create_service(&ours, Topic::PlanRequest, 0),
        Err(OpenError::Incompatible { .. })
    ));
    drop((ours, _theirs, foreign));
}

#[test]
fn a_compatible_service_already_there_is_fine() {
    let guard = PrefixGuard::new("svc_compatible");
    let earlier = open_node(&guard.0, "earlier").unwrap();
    let _theirs = open_pubsub::<PlanRequest>(&earlier, 0).unwrap();
    let _ev = open_event(&earlier, Topic::PlanRequest, 0).unwrap();
    let cfg = iox_config(&guard.0).unwrap();
    let name = TopicName {
        topic: Topic::PlanRequest,
        snake: 0,
    };
    check_services(&cfg, &[name]).unwrap();
    let node = open_node(&guard.0, "supervisor.launcher.0").unwrap();
    let held = create_service(&node, Topic::PlanRequest, 0).unwrap();
    assert_eq!(held.name(), name);
    drop((held, node, _ev, _theirs, earlier));
}

#[test]
fn a_held_service_can_only_be_opened_with_what_it_supports() {
    let guard = PrefixGuard::new("svc_held");
    let node = open_node(&guard.0, "supervisor.launcher.0").unwrap();
    let held = create_service(&node, Topic::PlanRequest, 0).unwrap();
    let foreign = foreign_node(&guard.0);
    let create = foreign
        .service_builder(&plan_request_name())
        .publish_subscribe::<PlanRequest>()
        .max_publishers(1)
        .create();
    assert!(
        matches!(create, Err(PublishSubscribeCreateError::AlreadyExists)),
        "{:?}",
        create.err()
    );
    let open = foreign
        .service_builder(&plan_request_name())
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
    let ev = ServiceName::new(&Topic::PlanRequest.event_name(0)).unwrap();
    assert!(foreign.service_builder(&ev).event().create().is_err());
    // Once released (and nobody else holds it), it is gone.
    drop(held);
    let cfg = iox_config(&guard.0).unwrap();
    assert!(
        !ipc::Service::does_exist(
            &plan_request_name(),
            &cfg,
            MessagingPattern::PublishSubscribe
        )
        .unwrap()
    );
    drop((foreign, node));
}
