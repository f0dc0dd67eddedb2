//! The mocap role's configuration file: which NatNet server, how its frame maps onto our planar
//! world, and which data set of the stream is which snake.
//!
//! ```toml
//! [server]
//! address = "192.168.1.10"    # the Motive host
//! command_port = 1510
//! transport = "auto"          # auto (as SERVERINFO says) | unicast | multicast
//! multicast_group = "239.255.42.99"
//! data_port = 1511            # multicast data port
//!
//! [axes]                      # world x, y (z up) from Motive's frame (y up by default)
//! x = "+x"
//! y = "-z"
//!
//! [[snake]]
//! id = 0
//! source = "marker_set"       # marker_set | rigid_bodies
//! name = "snake0"
//! ```

use serde::Deserialize;
use std::net::Ipv4Addr;

/// A bad configuration, naming the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("mocap config: {0}")]
    Parse(String),
    #[error("mocap config: {field}: {message}")]
    Invalid { field: String, message: String },
}

fn invalid(field: impl Into<String>, message: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field: field.into(),
        message: message.into(),
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MocapConfig {
    pub server: ServerConfig,
    #[serde(default)]
    pub stream: StreamConfig,
    #[serde(default)]
    pub axes: AxesConfig,
    #[serde(rename = "snake")]
    pub snakes: Vec<SnakeConfig>,
}

/// How frames reach us (NatNet: multicast from the server's data socket, or unicast to the
/// command socket that connected).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Transport {
    /// Whatever the server's SERVERINFO announces.
    #[default]
    Auto,
    Unicast,
    Multicast,
}

/// How strictly datagrams are decoded (the `natnet` crate's policies).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Policy {
    /// Tolerates extensions a newer Motive may append (trailing bytes, a nonzero terminator).
    #[default]
    Compatible,
    /// Rejects anything not exactly in the layout.
    Strict,
}

/// The config names the policy; the codec takes the `natnet` crate's (it knows no config).
impl From<Policy> for crate::codec::ParsePolicy {
    fn from(p: Policy) -> Self {
        match p {
            Policy::Compatible => Self::Compatible,
            Policy::Strict => Self::Strict,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServerConfig {
    /// IPv4 address of the NatNet server (the Motive host); datagrams from other hosts are
    /// counted and dropped.
    pub address: Ipv4Addr,
    #[serde(default = "default_command_port")]
    pub command_port: u16,
    #[serde(default)]
    pub transport: Transport,
    /// Used when `transport = "multicast"`; with `auto` the server's announcement wins.
    #[serde(default = "default_group")]
    pub multicast_group: Ipv4Addr,
    /// Multicast data port (same rule as the group).
    #[serde(default = "default_data_port")]
    pub data_port: u16,
    /// Local interface of both sockets (0.0.0.0: the system's choice).
    #[serde(default = "unspecified")]
    pub local_address: Ipv4Addr,
    /// Local port of the command socket, where unicast frames arrive (0: any free port).
    #[serde(default)]
    pub local_port: u16,
    /// Ask the server to stream this bitstream version (`"4.1"`, `"3.1"` …; unicast only,
    /// NatNet 3+); default: the server's own.
    #[serde(default)]
    pub bitstream: Option<String>,
    #[serde(default)]
    pub parse: Policy,
}

fn default_command_port() -> u16 {
    1510
}
fn default_data_port() -> u16 {
    1511
}
fn default_group() -> Ipv4Addr {
    Ipv4Addr::new(239, 255, 42, 99)
}
fn unspecified() -> Ipv4Addr {
    Ipv4Addr::UNSPECIFIED
}

/// Timing of the session, in seconds.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StreamConfig {
    /// Unicast keep-alive period (a unicast server stops streaming to a silent client).
    pub keepalive_s: f64,
    /// Period of NAT_CONNECT / NAT_REQUEST_MODELDEF retries while unanswered or silent.
    pub retry_s: f64,
    /// No frame for this long: the stream is reported silent (role degraded).
    pub silence_s: f64,
    /// Window of the clock-offset estimate (a sliding minimum of arrival − transmit time).
    pub clock_window_s: f64,
    /// Arrivals this much later than the estimate for `clock_jump_frames` frames in a row mean
    /// the server clock stepped back (a restarted Motive): the estimate starts over.
    pub clock_jump_s: f64,
    pub clock_jump_frames: u32,
}

impl Default for StreamConfig {
    fn default() -> Self {
        Self {
            keepalive_s: 1.0,
            retry_s: 1.0,
            silence_s: 0.5,
            clock_window_s: 5.0,
            clock_jump_s: 0.25,
            clock_jump_frames: 10,
        }
    }
}

/// The world from the mocap frame: `x`, `y` name the mocap axis (with sign) along world +x and
/// +y, then world = origin + scale · that; `up` is the mocap axis along world +z, which must be
/// x × y (a right-handed world; a mirrored one is refused). Motive streams y up by default
/// (ground plane x–z, right-handed): world x = +x, y = −z, up = +y.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AxesConfig {
    pub x: String,
    pub y: String,
    pub up: String,
    /// Metres per mocap unit (Motive streams metres unless set to millimetres).
    pub scale: f64,
    /// World position of the mocap origin, m.
    pub origin: [f64; 2],
}

impl Default for AxesConfig {
    fn default() -> Self {
        Self {
            x: "+x".into(),
            y: "-z".into(),
            up: "+y".into(),
            scale: 1.0,
            origin: [0.0, 0.0],
        }
    }
}

/// Where a snake's points come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// A named marker set (Motive "marker set" or asset): its markers in model order.
    MarkerSet,
    /// Rigid bodies listed head to tail (e.g. one per module).
    RigidBodies,
}

/// What a rigid body contributes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Points {
    /// Its measured markers (labeled markers of the body, NatNet 3+), in the body's marker order.
    #[default]
    Markers,
    /// Its pivot position, one point per body.
    Pivot,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SnakeConfig {
    pub id: u16,
    pub source: Source,
    /// Marker set name (`source = "marker_set"`).
    #[serde(default)]
    pub name: Option<String>,
    /// Marker names head to tail; default: the model's order.
    #[serde(default)]
    pub markers: Vec<String>,
    /// Rigid body names head to tail (`source = "rigid_bodies"`).
    #[serde(default)]
    pub bodies: Vec<String>,
    #[serde(default)]
    pub points: Points,
    /// The model lists the markers tail first.
    #[serde(default)]
    pub reverse: bool,
    /// Fewest visible points a frame may have (occluded ones are left out, order kept);
    /// default: all of them, so a frame with an occluded marker is dropped.
    #[serde(default)]
    pub min_markers: Option<usize>,
}

impl MocapConfig {
    /// Loopback to the simulator's NatNet server, one snake with the sim's marker set.
    pub fn loopback(snake: u16) -> Self {
        Self {
            server: ServerConfig {
                address: Ipv4Addr::LOCALHOST,
                command_port: default_command_port(),
                transport: Transport::Unicast,
                multicast_group: default_group(),
                data_port: default_data_port(),
                local_address: Ipv4Addr::LOCALHOST,
                local_port: 0,
                bitstream: None,
                parse: Policy::Compatible,
            },
            stream: StreamConfig::default(),
            axes: AxesConfig::default(),
            snakes: vec![SnakeConfig {
                id: snake,
                source: Source::MarkerSet,
                name: Some(format!("snake{snake}")),
                markers: Vec::new(),
                bodies: Vec::new(),
                points: Points::Markers,
                reverse: false,
                min_markers: None,
            }],
        }
    }

    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let c: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        self.stream.validate()?;
        AxisMap::new(&self.axes)?;
        if let Some(b) = &self.server.bitstream {
            crate::codec::parse_version(b)
                .map_err(|e| invalid("server.bitstream", e.to_string()))?;
        }
        let a = self.server.address;
        if a.is_unspecified() || a.is_multicast() || a.is_broadcast() {
            return Err(invalid(
                "server.address",
                format!("{a} is not a host: give the NatNet server's (Motive PC's) address"),
            ));
        }
        if self.server.command_port == 0 {
            return Err(invalid("server.command_port", "must not be 0"));
        }
        if self.server.transport == Transport::Multicast {
            if !self.server.multicast_group.is_multicast() {
                return Err(invalid(
                    "server.multicast_group",
                    format!("{} is not a multicast address", self.server.multicast_group),
                ));
            }
            if self.server.data_port == 0 {
                return Err(invalid("server.data_port", "must not be 0"));
            }
        }
        if self.snakes.is_empty() {
            return Err(invalid("snake", "at least one [[snake]] is needed"));
        }
        for (i, s) in self.snakes.iter().enumerate() {
            s.validate(i)?;
            if self.snakes[..i].iter().any(|o| o.id == s.id) {
                return Err(invalid(
                    format!("snake[{i}].id"),
                    format!("snake {} appears twice", s.id),
                ));
            }
        }
        Ok(())
    }
}

impl StreamConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        for (field, v) in [
            ("stream.keepalive_s", self.keepalive_s),
            ("stream.retry_s", self.retry_s),
            ("stream.silence_s", self.silence_s),
            ("stream.clock_window_s", self.clock_window_s),
            ("stream.clock_jump_s", self.clock_jump_s),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 3600.0) {
                return Err(invalid(
                    field,
                    format!("must be a number of seconds in (0, 3600], got {v}"),
                ));
            }
        }
        if self.clock_jump_frames == 0 {
            return Err(invalid("stream.clock_jump_frames", "must be at least 1"));
        }
        Ok(())
    }
}

impl SnakeConfig {
    fn validate(&self, i: usize) -> Result<(), ConfigError> {
        let f = |name: &str| format!("snake[{i}].{name}");
        match self.source {
            Source::MarkerSet => {
                if self.name.as_deref().is_none_or(str::is_empty) {
                    return Err(invalid(
                        f("name"),
                        "a marker_set source needs the set's name",
                    ));
                }
                if !self.bodies.is_empty() {
                    return Err(invalid(f("bodies"), "only for source = \"rigid_bodies\""));
                }
            }
            Source::RigidBodies => {
                if self.bodies.is_empty() {
                    return Err(invalid(
                        f("bodies"),
                        "a rigid_bodies source needs the body names, head to tail",
                    ));
                }
                if self.name.is_some() || !self.markers.is_empty() {
                    return Err(invalid(
                        f("name"),
                        "name and markers are for source = \"marker_set\"",
                    ));
                }
            }
        }
        if let Some(n) = self.min_markers
            && n < 2
        {
            return Err(invalid(
                f("min_markers"),
                format!("{n}: sensing needs at least 2 points for a heading"),
            ));
        }
        Ok(())
    }
}

/// One world axis as a signed mocap axis.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Axis {
    index: usize,
    sign: f64,
}

fn parse_axis(field: &str, s: &str) -> Result<Axis, ConfigError> {
    let t = s.trim().to_ascii_lowercase();
    let (sign, name) = match t.strip_prefix('-') {
        Some(r) => (-1.0, r),
        None => (1.0, t.strip_prefix('+').unwrap_or(&t)),
    };
    let index = match name {
        "x" => 0,
        "y" => 1,
        "z" => 2,
        _ => {
            return Err(invalid(
                field,
                format!("{s:?} is not an axis: expected x, y or z with an optional sign (\"-z\")"),
            ));
        }
    };
    Ok(Axis { index, sign })
}

/// The validated mapping between the mocap frame (3D) and our planar world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisMap {
    x: Axis,
    y: Axis,
    /// The mocap axis left over: height above the ground plane.
    up: Axis,
    scale: f64,
    origin: [f64; 2],
}

impl AxisMap {
    pub fn new(c: &AxesConfig) -> Result<Self, ConfigError> {
        let x = parse_axis("axes.x", &c.x)?;
        let y = parse_axis("axes.y", &c.y)?;
        if x.index == y.index {
            return Err(invalid(
                "axes.y",
                format!("{:?} is the same mocap axis as axes.x ({:?})", c.y, c.x),
            ));
        }
        if !(c.scale.is_finite() && c.scale > 0.0) {
            return Err(invalid(
                "axes.scale",
                format!(
                    "must be a positive number of metres per unit, got {}",
                    c.scale
                ),
            ));
        }
        if !c.origin.iter().all(|v| v.is_finite()) {
            return Err(invalid("axes.origin", "must be finite"));
        }
        let up = parse_axis("axes.up", &c.up)?;
        // Right-handed: up = x × y, so a mirror image cannot slip in through a sign.
        let mut e = [[0.0; 3]; 2];
        e[0][x.index] = x.sign;
        e[1][y.index] = y.sign;
        let cross = [
            e[0][1] * e[1][2] - e[0][2] * e[1][1],
            e[0][2] * e[1][0] - e[0][0] * e[1][2],
            e[0][0] * e[1][1] - e[0][1] * e[1][0],
        ];
        if cross[up.index] != up.sign {
            let name = |a: Axis| {
                format!(
                    "{}{}",
                    if a.sign < 0.0 { "-" } else { "+" },
                    ["x", "y", "z"][a.index]
                )
            };
            let i = 3 - x.index - y.index;
            let made = name(Axis {
                index: i,
                sign: cross[i],
            });
            return Err(invalid(
                "axes",
                format!(
                    "x = {:?}, y = {:?} make world +z the mocap axis {made}, not up = {:?}: \
                     the world would be mirrored or tilted; flip the sign of y",
                    c.x, c.y, c.up
                ),
            ));
        }
        Ok(Self {
            x,
            y,
            up,
            scale: c.scale,
            origin: c.origin,
        })
    }

    /// Motive's default (y up, metres, origin shared).
    pub fn motive_y_up() -> Self {
        Self::new(&AxesConfig::default()).unwrap_or_else(|_| unreachable!("the default is valid"))
    }

    /// World (x, y) of a mocap point, m.
    pub fn to_world(&self, p: [f32; 3]) -> [f64; 2] {
        let q = p.map(f64::from);
        [
            self.origin[0] + self.scale * self.x.sign * q[self.x.index],
            self.origin[1] + self.scale * self.y.sign * q[self.y.index],
        ]
    }

    /// The mocap point of a world (x, y) at `height` m above the ground plane (the inverse).
    pub fn to_mocap(&self, w: [f64; 2], height: f64) -> [f32; 3] {
        let mut q = [0.0f64; 3];
        q[self.x.index] = self.x.sign * (w[0] - self.origin[0]) / self.scale;
        q[self.y.index] = self.y.sign * (w[1] - self.origin[1]) / self.scale;
        q[self.up.index] = self.up.sign * height / self.scale;
        q.map(|v| v as f32)
    }

    /// Index and sign of the mocap axis that points up (for rotations about it).
    pub fn up_axis(&self) -> (usize, f64) {
        (self.up.index, self.up.sign)
    }
}
