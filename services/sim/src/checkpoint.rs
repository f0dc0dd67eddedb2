//! The simulator's warm-restart checkpoint (docs/run-state.md#checkpoints): the pose and the clock
//! of one snake, saved by the running process and read back by its successor.
//!
//! A checkpoint is a file anyone with write access to the run directory could have replaced, so
//! [`decode`] trusts nothing in it: it must be of this format's [`VERSION`], of this role, snake
//! and scenario (name and a hash of the scenario file's content), and its values must be ones
//! this simulator could have reached: finite, the centroid inside the scenario's arena (without
//! an arena, within [`MAX_SPEED_M_S`] × the sim time run of the start), the sim time ≥ 0 and the
//! stamp no further ahead of the clock than that sim time allows. Anything else is a
//! [`CheckpointError`] naming the field and the value; the caller starts cold.
//!
//! The snake is put back at rest, so no velocity or curvature is saved (nothing to bound).

use crate::Pose;
use serde::{Deserialize, Serialize};
use srs_scenario::Arena;

/// The format of [`SimCheckpoint`]; a file of any other version is refused.
pub const VERSION: u32 = 1;
/// The role name in the checkpoint (and its file name, `link-sim-<snake>`).
pub const ROLE: &str = "link-sim";
/// No gait moves the centroid this fast (the calibrated gaits of the scenarios make 0.12 m/s):
/// where a snake without an arena can have got to in the sim time run.
pub const MAX_SPEED_M_S: f64 = 1.0;
/// Slack on that reach, m: the centroid shifts while the body settles into its first bend.
const REACH_SLACK_M: f64 = 1.0;
/// A sim stamp may run ahead of the clock by the sim time run (faster than real time), plus
/// 1 ms per restart; this covers the restarts and clock adjustments, s.
const CLOCK_SLACK_S: f64 = 10.0;

/// Which scenario a run simulates (its name and a hash of the file).
pub use srs_msgs::files::FileId as ScenarioId;

/// What a restarted simulator needs to carry on: the pose and the clock, and whose they are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimCheckpoint {
    pub version: u32,
    pub role: String,
    pub snake: u16,
    pub scenario: ScenarioId,
    /// Centroid pose, m, m, rad.
    #[serde(deserialize_with = "f64_or_nan")]
    pub x: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub y: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub theta: f64,
    /// Sim time run since the pipeline started, over every restart, s.
    #[serde(deserialize_with = "f64_or_nan")]
    pub time_s: f64,
    /// Stamp of the last message sent, ns (a successor's clock carries on after it).
    pub stamp_ns: u64,
}

/// serde_json writes a non-finite number as null: it is read back as NaN, for the validation to
/// name the field.
fn f64_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// What the starting simulator knows of its run, to check a checkpoint against.
#[derive(Debug, Clone, PartialEq)]
pub struct SimRun {
    pub snake: u16,
    pub scenario: ScenarioId,
    pub arena: Option<Arena>,
    /// The scenario's start pose (the origin without one).
    pub start: Pose,
    /// The clock now (`srs_runtime::now_ns`, monotonic), ns.
    pub now_ns: u64,
}

impl SimRun {
    /// A checkpoint of this run at `pose`, `time_s` into it, last stamp `stamp_ns`.
    pub fn checkpoint(&self, pose: Pose, time_s: f64, stamp_ns: u64) -> SimCheckpoint {
        SimCheckpoint {
            version: VERSION,
            role: ROLE.to_owned(),
            snake: self.snake,
            scenario: self.scenario.clone(),
            x: pose.x,
            y: pose.y,
            theta: pose.theta,
            time_s,
            stamp_ns,
        }
    }
}

/// Why a checkpoint was refused: `checkpoint link-sim-0: pose x = 42 m is outside the arena
/// [0, 4] m`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("checkpoint {ROLE}-{snake}: {why}")]
pub struct CheckpointError {
    /// The snake of the process that refused it.
    pub snake: u16,
    pub why: Refusal,
}

/// The rule a checkpoint broke.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    #[error("not a checkpoint of this format: {0}")]
    Format(String),
    #[error("version {0}; this build reads version {VERSION}")]
    Version(String),
    #[error("role {0:?}; this process is {ROLE:?}")]
    Role(String),
    #[error("snake {got}; this process simulates snake {expected}")]
    Snake { got: u16, expected: u16 },
    #[error("scenario {got}; this run's is {expected}")]
    Scenario {
        got: ScenarioId,
        expected: ScenarioId,
    },
    #[error("{field} = {value} is not finite")]
    NotFinite { field: &'static str, value: f64 },
    #[error("time_s = {0} s is negative")]
    NegativeTime(f64),
    #[error("pose {axis} = {value} m is outside the arena [{min}, {max}] m")]
    OutsideArena {
        axis: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error(
        "pose ({x}, {y}) m is {distance:.3} m from the start; in {time_s} s of sim time the snake \
         gets no farther than {reach:.3} m"
    )]
    OutOfReach {
        x: f64,
        y: f64,
        distance: f64,
        time_s: f64,
        reach: f64,
    },
    #[error(
        "stamp_ns = {stamp_ns} is {ahead_s:.3} s ahead of the clock now; {time_s} s of sim time \
         allow at most {allowed_s:.3} s"
    )]
    Stamp {
        stamp_ns: u64,
        ahead_s: f64,
        time_s: f64,
        allowed_s: f64,
    },
}

/// The checkpoint in `value` (the JSON the runtime's checkpoint file holds), if it belongs to
/// `run` and holds a state this simulator could have been in.
pub fn decode(value: serde_json::Value, run: &SimRun) -> Result<SimCheckpoint, CheckpointError> {
    let refused = |why| CheckpointError {
        snake: run.snake,
        why,
    };
    srs_msgs::files::check_version(&value, VERSION)
        .map_err(|v| refused(Refusal::Version(v.found)))?;
    let c: SimCheckpoint =
        serde_json::from_value(value).map_err(|e| refused(Refusal::Format(e.to_string())))?;
    c.validate(run)?;
    Ok(c)
}

impl SimCheckpoint {
    /// Whether this checkpoint belongs to `run` and is physically possible there.
    pub fn validate(&self, run: &SimRun) -> Result<(), CheckpointError> {
        self.check(run).map_err(|why| CheckpointError {
            snake: run.snake,
            why,
        })
    }

    fn check(&self, run: &SimRun) -> Result<(), Refusal> {
        if self.version != VERSION {
            return Err(Refusal::Version(self.version.to_string()));
        }
        if self.role != ROLE {
            return Err(Refusal::Role(self.role.clone()));
        }
        if self.snake != run.snake {
            return Err(Refusal::Snake {
                got: self.snake,
                expected: run.snake,
            });
        }
        if self.scenario != run.scenario {
            return Err(Refusal::Scenario {
                got: self.scenario.clone(),
                expected: run.scenario.clone(),
            });
        }
        for (field, value) in [
            ("pose x", self.x),
            ("pose y", self.y),
            ("pose theta", self.theta),
            ("time_s", self.time_s),
        ] {
            if !value.is_finite() {
                return Err(Refusal::NotFinite { field, value });
            }
        }
        if self.time_s < 0.0 {
            return Err(Refusal::NegativeTime(self.time_s));
        }
        match &run.arena {
            Some(a) => {
                for (axis, value, min, max) in [
                    ("x", self.x, a.min[0], a.max[0]),
                    ("y", self.y, a.min[1], a.max[1]),
                ] {
                    if !(min..=max).contains(&value) {
                        return Err(Refusal::OutsideArena {
                            axis,
                            value,
                            min,
                            max,
                        });
                    }
                }
            }
            None => {
                let distance = (self.x - run.start.x).hypot(self.y - run.start.y);
                let reach = MAX_SPEED_M_S * self.time_s + REACH_SLACK_M;
                if distance > reach {
                    return Err(Refusal::OutOfReach {
                        x: self.x,
                        y: self.y,
                        distance,
                        time_s: self.time_s,
                        reach,
                    });
                }
            }
        }
        let ahead_s = (self.stamp_ns as f64 - run.now_ns as f64) * 1e-9;
        let allowed_s = self.time_s + CLOCK_SLACK_S;
        if ahead_s > allowed_s {
            return Err(Refusal::Stamp {
                stamp_ns: self.stamp_ns,
                ahead_s,
                time_s: self.time_s,
                allowed_s,
            });
        }
        Ok(())
    }

    pub fn pose(&self) -> Pose {
        Pose {
            x: self.x,
            y: self.y,
            theta: self.theta,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const NOW: u64 = 1_800_000_000_000_000_000;

    fn run() -> SimRun {
        SimRun {
            snake: 0,
            scenario: ScenarioId::of_file("fig10a", b"name = \"fig10a\"\n"),
            arena: Some(Arena {
                min: [0.0, 0.0],
                max: [4.0, 3.0],
            }),
            start: Pose {
                x: 0.5,
                y: 0.6,
                theta: 0.0,
            },
            now_ns: NOW,
        }
    }

    fn good(run: &SimRun) -> SimCheckpoint {
        run.checkpoint(
            Pose {
                x: 1.2,
                y: 0.7,
                theta: 0.3,
            },
            12.5,
            NOW - 1_000_000,
        )
    }

    fn json(c: &SimCheckpoint) -> serde_json::Value {
        serde_json::to_value(c).unwrap()
    }

    /// The message of refusing `c` in `run`.
    fn refused(c: &SimCheckpoint, run: &SimRun) -> String {
        decode(json(c), run).unwrap_err().to_string()
    }

    #[test]
    fn a_checkpoint_of_this_run_is_taken() {
        let r = run();
        let c = good(&r);
        assert_eq!(decode(json(&c), &r).unwrap(), c);
    }

    #[test]
    fn a_pose_outside_the_arena_is_refused() {
        let r = run();
        let mut c = good(&r);
        c.x = 42.0;
        c.y = -17.0;
        assert_eq!(
            refused(&c, &r),
            "checkpoint link-sim-0: pose x = 42 m is outside the arena [0, 4] m"
        );
        c.x = 4.0;
        assert_eq!(
            refused(&c, &r),
            "checkpoint link-sim-0: pose y = -17 m is outside the arena [0, 3] m"
        );
    }

    #[test]
    fn without_an_arena_the_pose_must_be_within_reach_of_the_start() {
        let mut r = run();
        r.arena = None;
        let mut c = good(&r);
        c.time_s = 2.0;
        decode(json(&c), &r).unwrap();
        c.x = 42.0;
        c.y = -17.0;
        assert_eq!(
            refused(&c, &r),
            "checkpoint link-sim-0: pose (42, -17) m is 45.078 m from the start; in 2 s of sim \
             time the snake gets no farther than 3.000 m"
        );
        c.time_s = 60.0;
        decode(json(&c), &r).unwrap();
    }

    #[test]
    fn non_finite_values_are_refused() {
        let r = run();
        for (field, set) in [
            (
                "pose x",
                (|c: &mut SimCheckpoint| c.x = f64::NAN) as fn(&mut _),
            ),
            ("pose y", |c| c.y = f64::INFINITY),
            ("pose theta", |c| c.theta = f64::NEG_INFINITY),
            ("time_s", |c| c.time_s = f64::NAN),
        ] {
            let mut c = good(&r);
            set(&mut c);
            // JSON has no NaN or infinity: serde writes null, read back as NaN.
            let e = decode(json(&c), &r).unwrap_err();
            assert!(
                matches!(e.why, Refusal::NotFinite { field: f, value } if f == field && value.is_nan()),
                "{e}"
            );
            let e = c.validate(&r).unwrap_err();
            assert!(
                matches!(e.why, Refusal::NotFinite { field: f, .. } if f == field),
                "{e}"
            );
        }
        let mut v = json(&good(&r));
        v["theta"] = serde_json::Value::Null;
        assert_eq!(
            decode(v, &r).unwrap_err().to_string(),
            "checkpoint link-sim-0: pose theta = NaN is not finite"
        );
        let mut v = json(&good(&r));
        v["x"] = "0".into();
        assert!(matches!(decode(v, &r).unwrap_err().why, Refusal::Format(_)));
    }

    #[test]
    fn another_run_snake_role_or_version_is_refused() {
        let r = run();
        let mut c = good(&r);
        c.snake = 3;
        assert_eq!(
            refused(&c, &r),
            "checkpoint link-sim-0: snake 3; this process simulates snake 0"
        );
        let mut c = good(&r);
        c.scenario = ScenarioId::of_file("fig9", b"name = \"fig9\"\n");
        let e = refused(&c, &r);
        assert!(
            e.starts_with("checkpoint link-sim-0: scenario \"fig9\" (fnv1a64:")
                && e.contains("this run's is \"fig10a\" (fnv1a64:"),
            "{e}"
        );
        // The same name, another content (an edited scenario).
        let mut c = good(&r);
        c.scenario = ScenarioId::of_file("fig10a", b"name = \"fig10a\"\n# moved\n");
        assert!(matches!(
            decode(json(&c), &r).unwrap_err().why,
            Refusal::Scenario { .. }
        ));
        let mut c = good(&r);
        c.role = "controller".into();
        assert_eq!(
            refused(&c, &r),
            "checkpoint link-sim-0: role \"controller\"; this process is \"link-sim\""
        );
        let mut v = json(&good(&r));
        v["version"] = 2.into();
        assert_eq!(
            decode(v.clone(), &r).unwrap_err().to_string(),
            "checkpoint link-sim-0: version 2; this build reads version 1"
        );
        // The format before versions: x, y, theta and stamp_ns only.
        let old = serde_json::json!({"x": 1.0, "y": 1.0, "theta": 0.0, "stamp_ns": 5});
        assert_eq!(
            decode(old, &r).unwrap_err().to_string(),
            "checkpoint link-sim-0: version missing; this build reads version 1"
        );
        v["version"] = 1.into();
        v["extra"] = 1.into();
        assert!(matches!(decode(v, &r).unwrap_err().why, Refusal::Format(_)));
    }

    #[test]
    fn time_and_clock_must_be_possible() {
        let r = run();
        let mut c = good(&r);
        c.time_s = -1.0;
        assert_eq!(
            refused(&c, &r),
            "checkpoint link-sim-0: time_s = -1 s is negative"
        );
        // Ahead of the clock by the sim time run (faster than real time) is fine.
        let mut c = good(&r);
        c.stamp_ns = NOW + 20_000_000_000;
        decode(json(&c), &r).unwrap();
        c.stamp_ns = u64::MAX;
        let e = refused(&c, &r);
        assert!(
            e.starts_with("checkpoint link-sim-0: stamp_ns = 18446744073709551615 is"),
            "{e}"
        );
    }

    proptest! {
        /// Inside the arena and of this run: taken, and decoded to the same state.
        #[test]
        fn any_pose_in_the_arena_round_trips(
            x in 0.0f64..=4.0, y in 0.0f64..=3.0, th in -100.0f64..100.0, t in 0.0f64..1e6,
        ) {
            let r = run();
            let c = r.checkpoint(Pose { x, y, theta: th }, t, NOW);
            let text = serde_json::to_string(&c).unwrap();
            let back = decode(serde_json::from_str(&text).unwrap(), &r).unwrap();
            // serde_json's fast float parser may be one ulp off.
            for (a, b) in [(back.x, x), (back.y, y), (back.theta, th), (back.time_s, t)] {
                prop_assert!((a - b).abs() <= 4.0 * f64::EPSILON * b.abs(), "{} vs {}", a, b);
            }
            prop_assert_eq!((back.snake, back.stamp_ns, &back.scenario), (0, NOW, &c.scenario));
        }

        /// Outside it on either axis: refused, naming that axis and value.
        #[test]
        fn any_pose_outside_the_arena_is_refused(
            x in -1e9f64..1e9, y in -1e9f64..1e9,
        ) {
            let r = run();
            prop_assume!(!(0.0..=4.0).contains(&x) || !(0.0..=3.0).contains(&y));
            let c = r.checkpoint(Pose { x, y, theta: 0.0 }, 1.0, NOW);
            let e = decode(json(&c), &r).unwrap_err();
            let named = match e.why {
                Refusal::OutsideArena { axis: "x", value, .. } => value == x,
                Refusal::OutsideArena { axis: "y", value, .. } => value == y,
                _ => false,
            };
            prop_assert!(named, "{}", e);
        }
    }
}
