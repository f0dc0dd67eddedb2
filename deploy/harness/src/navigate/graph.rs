//! Who produces which topic of the navigation pipeline: the roles the run waits for, the roles
//! the fault injector may kill, and the topic that shows a restarted role is back.
//!
//! [`Producers::of_pipeline`] is THE single place that knows it. Today it is a table; once the
//! pipeline files declare `publishes`/`subscribes` per role, build it from the pipeline's graph
//! there and nothing else changes.

use srs_supervisor::Pipeline;

/// One topic the navigation run watches and the role that publishes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Producer {
    pub topic: String,
    pub role: String,
    /// Published continuously (so its next message shows a restarted role is back); a topic
    /// published only on request (the planner's path) does not, the role's heartbeat does.
    pub streaming: bool,
}

/// The producers of the topics the navigation run watches, in the order the pipeline starts
/// their roles' dependencies: the simulator's link first.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Producers(pub Vec<Producer>);

impl Producers {
    /// The producers of the watched topics in `pipeline`.
    ///
    /// THE SINGLE PLACE TO SWITCH TO THE PIPELINE GRAPH: replace the table below by the
    /// pipeline's declared `publishes` of each role (the roles and their order stay the
    /// watched topics' producers, the link first).
    pub fn of_pipeline(_pipeline: &Pipeline) -> Self {
        let table = [
            ("mocap", "link", true),
            ("path", "planner", false),
            ("state", "sensing", true),
            ("steering", "tracker", true),
            ("command", "controller", true),
        ];
        Self(
            table
                .iter()
                .map(|&(topic, role, streaming)| Producer {
                    topic: topic.into(),
                    role: role.into(),
                    streaming,
                })
                .collect(),
        )
    }

    /// The roles that must be ready before the plan is requested, in order.
    pub fn roles(&self) -> Vec<String> {
        let mut roles: Vec<String> = Vec::new();
        for p in &self.0 {
            if !roles.contains(&p.role) {
                roles.push(p.role.clone());
            }
        }
        roles
    }

    /// The role that publishes `topic`.
    pub fn producer_of(&self, topic: &str) -> Option<&str> {
        self.0
            .iter()
            .find(|p| p.topic == topic)
            .map(|p| p.role.as_str())
    }

    /// The streaming topic whose next message shows `role` is back (`None`: its heartbeat).
    pub fn output_of(&self, role: &str) -> Option<&str> {
        self.0
            .iter()
            .find(|p| p.role == role && p.streaming)
            .map(|p| p.topic.as_str())
    }
}
