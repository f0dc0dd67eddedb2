//! Which points of a NatNet frame are which snake's markers, head to tail, in our world.
//!
//! Resolved against the server's MODELDEF once (names → indices and streaming ids), then applied
//! to every frame. Sensing takes the markers head to tail (it averages the front and back
//! halves for the body axis), as the simulator publishes them: for module i, head to tail, its
//! head end then its tail end.

use crate::codec::{self, DataSet, FrameOfData, ModelDef, Version};
use crate::config::{self, AxisMap, SnakeConfig, Source};
use srs_msgs::MAX_MARKERS;

/// The model does not have what the configuration names.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    #[error("snake {snake}: the server has no marker set {name:?} (it has: {known})")]
    NoMarkerSet {
        snake: u16,
        name: String,
        known: String,
    },
    #[error("snake {snake}: marker set {set:?} has no marker {marker:?} (it has: {known})")]
    NoMarker {
        snake: u16,
        set: String,
        marker: String,
        known: String,
    },
    #[error("snake {snake}: the server has no rigid body {name:?} (it has: {known})")]
    NoRigidBody {
        snake: u16,
        name: String,
        known: String,
    },
    #[error("snake {snake}: {source}")]
    Markers {
        snake: u16,
        source: codec::DecodeError,
    },
    #[error("snake {snake}: {n} points, more than a mocap frame holds ({MAX_MARKERS})")]
    TooMany { snake: u16, n: usize },
    #[error("snake {snake}: {n} points, fewer than min_markers = {min}")]
    TooFew { snake: u16, n: usize, min: usize },
}

/// Why a frame gives no points for a snake (the frame is dropped for it, and counted).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Gap {
    #[error("snake {snake}: {what} is not in the frame")]
    Missing { snake: u16, what: String },
    #[error("snake {snake}: marker set {set:?} has {got} markers, the model {expected}")]
    Shape {
        snake: u16,
        set: String,
        got: usize,
        expected: usize,
    },
    #[error("snake {snake}: {visible} of {total} points visible, {needed} needed")]
    Occluded {
        snake: u16,
        visible: usize,
        total: usize,
        needed: usize,
    },
}

impl Gap {
    /// The frame no longer matches the model (re-request MODELDEF).
    pub fn model_changed(&self) -> bool {
        matches!(self, Gap::Shape { .. } | Gap::Missing { .. })
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Resolved {
    /// Indices into the named marker set's markers, head to tail.
    MarkerSet {
        name: String,
        order: Vec<usize>,
        count: usize,
    },
    /// (streaming id, name, labeled-marker member ids head to tail) per body, head to tail.
    RigidMarkers {
        bodies: Vec<(i32, String, Vec<i32>)>,
    },
    /// (streaming id, name) per body.
    RigidPivots { bodies: Vec<(i32, String)> },
}

#[derive(Debug, Clone, PartialEq)]
struct SnakeMap {
    snake: u16,
    resolved: Resolved,
    total: usize,
    min: usize,
}

/// One snake's points of a frame (world, head to tail), or why there are none.
pub type Points = Result<Vec<[f64; 2]>, Gap>;

/// The configuration resolved against one MODELDEF.
#[derive(Debug, Clone, PartialEq)]
pub struct Mapping {
    snakes: Vec<SnakeMap>,
}

fn list<'a>(names: impl Iterator<Item = &'a str>) -> String {
    let v: Vec<String> = names.map(|n| format!("{n:?}")).collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join(", ")
    }
}

/// Labeled-marker bit 0: occluded this frame (NatNet SDK `sMarker::params`).
const MARKER_OCCLUDED: u16 = 0x01;

/// Motive reports a marker set member it cannot see as non-finite or at the origin exactly.
fn visible(p: [f32; 3]) -> bool {
    p.iter().all(|v| v.is_finite()) && p != [0.0; 3]
}

impl Mapping {
    pub fn resolve(
        snakes: &[SnakeConfig],
        model: &ModelDef,
        version: Version,
    ) -> Result<Self, MapError> {
        let mut out = Vec::with_capacity(snakes.len());
        for s in snakes {
            let resolved = match s.source {
                Source::MarkerSet => resolve_marker_set(s, model)?,
                Source::RigidBodies => resolve_bodies(s, model, version)?,
            };
            let total = match &resolved {
                Resolved::MarkerSet { order, .. } => order.len(),
                Resolved::RigidMarkers { bodies } => bodies.iter().map(|b| b.2.len()).sum(),
                Resolved::RigidPivots { bodies } => bodies.len(),
            };
            if total > MAX_MARKERS {
                return Err(MapError::TooMany {
                    snake: s.id,
                    n: total,
                });
            }
            let min = s.min_markers.unwrap_or(total);
            if total < min.max(2) {
                return Err(MapError::TooFew {
                    snake: s.id,
                    n: total,
                    min: min.max(2),
                });
            }
            out.push(SnakeMap {
                snake: s.id,
                resolved,
                total,
                min,
            });
        }
        Ok(Self { snakes: out })
    }

    /// Snakes in configuration order.
    pub fn snakes(&self) -> impl Iterator<Item = u16> + '_ {
        self.snakes.iter().map(|s| s.snake)
    }

    /// Each snake's points in this frame (world frame, head to tail), or why there are none.
    pub fn extract(&self, frame: &FrameOfData, axes: &AxisMap) -> Vec<(u16, Points)> {
        self.snakes
            .iter()
            .map(|s| (s.snake, s.extract(frame, axes)))
            .collect()
    }
}

fn resolve_marker_set(s: &SnakeConfig, model: &ModelDef) -> Result<Resolved, MapError> {
    let name = s.name.clone().unwrap_or_default();
    let sets = || {
        model.datasets.iter().filter_map(|d| match d {
            DataSet::MarkerSet(m) => Some(m),
            _ => None,
        })
    };
    let def = sets()
        .find(|m| m.name == name)
        .ok_or_else(|| MapError::NoMarkerSet {
            snake: s.id,
            name: name.clone(),
            known: list(sets().map(|m| m.name.as_str())),
        })?;
    let mut order: Vec<usize> = if s.markers.is_empty() {
        (0..def.marker_names.len()).collect()
    } else {
        s.markers
            .iter()
            .map(|m| {
                def.marker_names
                    .iter()
                    .position(|n| n == m)
                    .ok_or_else(|| MapError::NoMarker {
                        snake: s.id,
                        set: name.clone(),
                        marker: m.clone(),
                        known: list(def.marker_names.iter().map(String::as_str)),
                    })
            })
            .collect::<Result<_, _>>()?
    };
    if s.reverse {
        order.reverse();
    }
    Ok(Resolved::MarkerSet {
        name,
        order,
        count: def.marker_names.len(),
    })
}

fn resolve_bodies(s: &SnakeConfig, model: &ModelDef, v: Version) -> Result<Resolved, MapError> {
    let defs = || {
        model.datasets.iter().filter_map(|d| match d {
            DataSet::RigidBody(b) => Some(b),
            _ => None,
        })
    };
    let mut found = Vec::with_capacity(s.bodies.len());
    for name in &s.bodies {
        let def = defs()
            .find(|b| &b.name == name)
            .ok_or_else(|| MapError::NoRigidBody {
                snake: s.id,
                name: name.clone(),
                known: list(defs().map(|b| b.name.as_str())),
            })?;
        found.push(def);
    }
    Ok(match s.points {
        config::Points::Pivot => Resolved::RigidPivots {
            bodies: found.iter().map(|b| (b.id, b.name.clone())).collect(),
        },
        config::Points::Markers => {
            let mut bodies = Vec::with_capacity(found.len());
            for b in found {
                let m = codec::rigid_body_markers(b, v).map_err(|source| MapError::Markers {
                    snake: s.id,
                    source,
                })?;
                // Motive labels a rigid body's markers (body id << 16) | k, k = 1.. in model order.
                let mut members: Vec<i32> = (1..=m.offsets.len() as i32).collect();
                if s.reverse {
                    members.reverse();
                }
                bodies.push((b.id, b.name.clone(), members));
            }
            Resolved::RigidMarkers { bodies }
        }
    })
}

impl SnakeMap {
    fn extract(&self, frame: &FrameOfData, axes: &AxisMap) -> Points {
        let snake = self.snake;
        let mut pts: Vec<[f32; 3]> = Vec::with_capacity(self.total);
        match &self.resolved {
            Resolved::MarkerSet { name, order, count } => {
                let set = frame
                    .marker_sets
                    .iter()
                    .find(|m| &m.name == name)
                    .ok_or_else(|| Gap::Missing {
                        snake,
                        what: format!("marker set {name:?}"),
                    })?;
                if set.markers.len() != *count {
                    return Err(Gap::Shape {
                        snake,
                        set: name.clone(),
                        got: set.markers.len(),
                        expected: *count,
                    });
                }
                pts.extend(
                    order
                        .iter()
                        .map(|&i| set.markers[i])
                        .filter(|p| visible(*p)),
                );
            }
            Resolved::RigidMarkers { bodies } => {
                for (id, name, members) in bodies {
                    if !frame.rigid_bodies.iter().any(|b| b.id == *id) {
                        return Err(Gap::Missing {
                            snake,
                            what: format!("rigid body {name:?} (id {id})"),
                        });
                    }
                    for &k in members {
                        let want = (*id << 16) | k;
                        if let Some(m) = frame.labeled_markers.iter().find(|m| m.id == want)
                            && m.params & MARKER_OCCLUDED == 0
                            && visible(m.position)
                        {
                            pts.push(m.position);
                        }
                    }
                }
            }
            Resolved::RigidPivots { bodies } => {
                for (id, name) in bodies {
                    let b = frame
                        .rigid_bodies
                        .iter()
                        .find(|b| b.id == *id)
                        .ok_or_else(|| Gap::Missing {
                            snake,
                            what: format!("rigid body {name:?} (id {id})"),
                        })?;
                    if b.tracking_valid() && visible(b.position) {
                        pts.push(b.position);
                    }
                }
            }
        }
        if pts.len() < self.min {
            return Err(Gap::Occluded {
                snake,
                visible: pts.len(),
                total: self.total,
                needed: self.min,
            });
        }
        Ok(pts.into_iter().map(|p| axes.to_world(p)).collect())
    }
}
