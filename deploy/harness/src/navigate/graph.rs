//! Who produces which topic of the navigation pipeline: the roles the run waits for, the roles
//! the fault injector may kill, and the topic that shows a restarted role is back.
//!
//! Read from the pipeline's declared graph (`publishes` of each role), so a pipeline where the
//! pose comes from a mocap role, not the sim, has that role watched and killed in its place.

use srs_msgs::Topic;
use srs_supervisor::Pipeline;

/// The topics the navigation run records, in the order their producers are started: the pose
/// first (the simulator's link, or a mocap role), the controller's command last.
const WATCHED: [Topic; 5] = [
    Topic::Mocap,
    Topic::Path,
    Topic::State,
    Topic::Steering,
    Topic::Command,
];

/// Why the watched topics' producers could not be read from a pipeline.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProducersError {
    #[error(
        "pipeline {pipeline:?} declares no graph: navigation needs each role's `publishes` to know \
         who produces mocap, path, state, steering and command"
    )]
    NoGraph { pipeline: String },
    #[error("pipeline {pipeline:?}: no role publishes {topic:?}, which navigation records")]
    NoProducer {
        pipeline: String,
        topic: &'static str,
    },
}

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
    /// The producers of the watched topics in `pipeline`, by its declared graph. A pipeline that
    /// declares none, or where no role publishes a watched topic, is refused naming the topic.
    pub fn of_pipeline(pipeline: &Pipeline) -> Result<Self, ProducersError> {
        if !pipeline.declares_graph() {
            return Err(ProducersError::NoGraph {
                pipeline: pipeline.name.clone(),
            });
        }
        WATCHED
            .iter()
            .map(|&topic| {
                let role =
                    pipeline
                        .producer_of(topic)
                        .ok_or_else(|| ProducersError::NoProducer {
                            pipeline: pipeline.name.clone(),
                            topic: topic.as_str(),
                        })?;
                Ok(Producer {
                    topic: topic.as_str().into(),
                    role: role.name.clone(),
                    streaming: topic.is_streamed(),
                })
            })
            .collect::<Result<_, _>>()
            .map(Self)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(name: &str) -> Pipeline {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../pipelines");
        Pipeline::load(&dir.join(name)).unwrap()
    }

    #[test]
    fn the_navigation_pipeline_s_producers_come_from_its_graph() {
        let p = Producers::of_pipeline(&shipped("navigate.toml")).unwrap();
        assert_eq!(
            p.roles(),
            ["link", "planner", "sensing", "tracker", "controller"]
        );
        assert_eq!(p.output_of("link"), Some("mocap"));
        assert_eq!(
            p.output_of("planner"),
            None,
            "the path is latched: its heartbeat"
        );
        assert_eq!(p.producer_of("command"), Some("controller"));
        // Over NatNet the pose comes from the mocap role, not the sim.
        let n = Producers::of_pipeline(&shipped("navigate-natnet.toml")).unwrap();
        assert_eq!(n.producer_of("mocap"), Some("mocap"));
    }

    #[test]
    fn a_pipeline_without_a_producer_or_a_graph_is_refused_naming_it() {
        let mut p = shipped("navigate.toml");
        p.roles.retain(|r| r.name != "tracker");
        p.external.push("steering".into());
        let e = Producers::of_pipeline(&p).unwrap_err().to_string();
        assert!(e.contains("\"steering\"") && e.contains("navigate"), "{e}");
        let bare =
            Pipeline::parse("name = \"bare\"\n[[role]]\nname = \"link\"\nbinary = \"srs-sim\"\n")
                .unwrap();
        let e = Producers::of_pipeline(&bare).unwrap_err().to_string();
        assert!(e.contains("declares no graph"), "{e}");
    }
}
