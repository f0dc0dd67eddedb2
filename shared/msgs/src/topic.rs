//! Service names and the quality of service every port of a topic must agree on.
//!
//! iceoryx2 refuses to open a service with settings above the ones it was created with, so every
//! process takes them from here rather than choosing its own.

use core::fmt;
use core::str::FromStr;

/// The topics of docs/architecture.md#topics-and-message-contracts. All but the heartbeat exist
/// once per snake.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    Telemetry,
    Mocap,
    State,
    World,
    PlanRequest,
    Path,
    Steering,
    Command,
    Heartbeat,
}

/// Quality of service for one topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
    /// Samples a subscriber may hold unread; the oldest is overwritten past that (safe overflow).
    pub subscriber_buffer: usize,
    /// The same for a tap (the recorder, the live view): deep enough for a publisher's catch-up
    /// burst after a stall, so a recording loses nothing a role would have read. The service's
    /// largest buffer, it sizes every publisher's shared memory (docs/recording.md).
    pub tap_buffer: usize,
    /// Samples a late subscriber receives on connecting.
    pub history: usize,
}

impl Topic {
    pub const ALL: [Topic; 9] = [
        Topic::Telemetry,
        Topic::Mocap,
        Topic::State,
        Topic::World,
        Topic::PlanRequest,
        Topic::Path,
        Topic::Steering,
        Topic::Command,
        Topic::Heartbeat,
    ];

    pub const fn as_str(self) -> &'static str {
        match self {
            Topic::Telemetry => "telemetry",
            Topic::Mocap => "mocap",
            Topic::State => "state",
            Topic::World => "world",
            Topic::PlanRequest => "plan_request",
            Topic::Path => "path",
            Topic::Steering => "steering",
            Topic::Command => "command",
            Topic::Heartbeat => "heartbeat",
        }
    }

    /// Whether the topic is published continuously, at a rate: its next sample shows that a
    /// restarted producer is back. The others are latched: published once (the world) or once
    /// per request (a plan request, its path) and kept in the history for late joiners.
    pub const fn is_streamed(self) -> bool {
        !matches!(self, Topic::World | Topic::PlanRequest | Topic::Path)
    }

    /// Whether one service carries every snake (the header says which).
    pub const fn is_global(self) -> bool {
        matches!(self, Topic::Heartbeat)
    }

    /// The iceoryx2 service name: `srs/<snake>/<topic>`, or `srs/<topic>` for a global topic.
    pub fn service_name(self, snake: u16) -> String {
        if self.is_global() {
            format!("srs/{}", self.as_str())
        } else {
            format!("srs/{snake}/{}", self.as_str())
        }
    }

    /// Name of the event service that wakes subscribers of this topic in event mode.
    pub fn event_name(self, snake: u16) -> String {
        format!("{}/event", self.service_name(snake))
    }

    pub const fn qos(self) -> Qos {
        // Two publishers everywhere a role can be swapped while the old one still drains.
        let base = Qos {
            max_publishers: 2,
            max_subscribers: 16,
            max_nodes: 32,
            subscriber_buffer: 8,
            tap_buffer: 32,
            history: 0,
        };
        match self {
            // Late joiners (a restarted tracker, `srs echo`) need the current world and path.
            // Published once or once per request: no bursts, and the largest payloads.
            Topic::World | Topic::Path | Topic::PlanRequest => Qos {
                history: 1,
                tap_buffer: 8,
                ..base
            },
            // A restarted controller resumes from its own last command (warm restart).
            Topic::Command => Qos { history: 1, ..base },
            // Every process and the supervisor publish heartbeats into one service.
            Topic::Heartbeat => Qos {
                max_publishers: 64,
                max_subscribers: 16,
                max_nodes: 96,
                subscriber_buffer: 256,
                tap_buffer: 256,
                history: 0,
            },
            _ => base,
        }
    }
}

impl fmt::Display for Topic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TopicError {
    #[error("unknown topic {0:?}; known topics: {known}", known = known_topics())]
    Unknown(String),
    #[error("bad snake id {0:?} in topic name: expected a number 0..=65535")]
    BadSnake(String),
    #[error(
        "malformed topic name {0:?}: expected `<topic>`, `srs/<snake>/<topic>` or `srs/heartbeat`"
    )]
    Malformed(String),
}

fn known_topics() -> String {
    Topic::ALL
        .iter()
        .map(|t| t.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

impl FromStr for Topic {
    type Err = TopicError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Topic::ALL
            .iter()
            .copied()
            .find(|t| t.as_str() == s)
            .ok_or_else(|| TopicError::Unknown(s.to_owned()))
    }
}

/// A topic with its snake, parsed from what a user types: `state` (with a default snake),
/// `srs/0/state` or `srs/heartbeat`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TopicName {
    pub topic: Topic,
    pub snake: u16,
}

impl TopicName {
    pub fn parse(s: &str, default_snake: u16) -> Result<Self, TopicError> {
        let parts: Vec<&str> = s.split('/').collect();
        match parts.as_slice() {
            [t] => Ok(Self {
                topic: t.parse()?,
                snake: default_snake,
            }),
            ["srs", t] => {
                let topic: Topic = t.parse()?;
                if topic.is_global() {
                    Ok(Self {
                        topic,
                        snake: default_snake,
                    })
                } else {
                    Err(TopicError::Malformed(s.to_owned()))
                }
            }
            ["srs", n, t] => {
                let snake = n
                    .parse::<u16>()
                    .map_err(|_| TopicError::BadSnake((*n).to_owned()))?;
                Ok(Self {
                    topic: t.parse()?,
                    snake,
                })
            }
            _ => Err(TopicError::Malformed(s.to_owned())),
        }
    }

    pub fn service_name(&self) -> String {
        self.topic.service_name(self.snake)
    }
}
