//! The one way the e2e tests make a pipeline file: a [`PipelineBuilder`] of [`RoleBuilder`]s, each declaring
//! the topics it publishes and subscribes, written as TOML and checked by the supervisor's own
//! loader before a test starts it.
//!
//! ```no_run
//! use srs_e2e::{PipelineBuilder, echo_role, loadgen_link};
//! let dir = std::env::temp_dir().join("e2e-example");
//! let p = PipelineBuilder::new("e2e")
//!     .role(loadgen_link())
//!     .role(echo_role("controller", "srs-loadgen"))
//!     .write(&dir);
//! ```

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A string as a TOML basic string (JSON's escapes are TOML's).
fn quote(s: &str) -> String {
    serde_json::to_string(s).expect("a string serializes")
}

fn list<S: AsRef<str>>(v: &[S]) -> String {
    let items: Vec<String> = v.iter().map(|s| quote(s.as_ref())).collect();
    format!("[{}]", items.join(", "))
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| (*s).to_owned()).collect()
}

/// A file of the repository's `deploy/` directory, as an absolute path string.
pub fn deploy_file(rel: &str) -> String {
    crate::deploy_dir().join(rel).display().to_string()
}

/// One `[[role]]`.
#[derive(Debug, Clone)]
pub struct RoleBuilder {
    name: String,
    implementation: Option<String>,
    binary: String,
    args: Vec<String>,
    config: Option<String>,
    depends_on: Vec<String>,
    publishes: Vec<String>,
    subscribes: Vec<String>,
}

impl RoleBuilder {
    pub fn new(name: &str, binary: &str) -> Self {
        Self {
            name: name.to_owned(),
            implementation: None,
            binary: binary.to_owned(),
            args: Vec::new(),
            config: None,
            depends_on: Vec::new(),
            publishes: Vec::new(),
            subscribes: Vec::new(),
        }
    }

    pub fn implementation(mut self, i: &str) -> Self {
        self.implementation = Some(i.to_owned());
        self
    }

    pub fn args(mut self, a: &[&str]) -> Self {
        self.args.extend(strings(a));
        self
    }

    /// `--config`: an absolute path (see [`deploy_file`]).
    pub fn config(mut self, c: &str) -> Self {
        self.config = Some(c.to_owned());
        self
    }

    pub fn depends_on(mut self, d: &[&str]) -> Self {
        self.depends_on.extend(strings(d));
        self
    }

    pub fn publishes(mut self, t: &[&str]) -> Self {
        self.publishes.extend(strings(t));
        self
    }

    pub fn subscribes(mut self, t: &[&str]) -> Self {
        self.subscribes.extend(strings(t));
        self
    }

    fn toml(&self, out: &mut String) {
        let _ = writeln!(out, "\n[[role]]\nname = {}", quote(&self.name));
        if let Some(i) = &self.implementation {
            let _ = writeln!(out, "implementation = {}", quote(i));
        }
        let _ = writeln!(out, "binary = {}", quote(&self.binary));
        if !self.args.is_empty() {
            let _ = writeln!(out, "args = {}", list(&self.args));
        }
        if let Some(c) = &self.config {
            let _ = writeln!(out, "config = {}", quote(c));
        }
        if !self.depends_on.is_empty() {
            let _ = writeln!(out, "depends_on = {}", list(&self.depends_on));
        }
        let _ = writeln!(out, "publishes = {}", list(&self.publishes));
        let _ = writeln!(out, "subscribes = {}", list(&self.subscribes));
    }
}

/// A pipeline file.
#[derive(Debug, Clone)]
pub struct PipelineBuilder {
    name: String,
    external: Vec<String>,
    roles: Vec<RoleBuilder>,
    /// `[supervision]` keys with their TOML values.
    supervision: Vec<(String, String)>,
}

impl PipelineBuilder {
    pub fn new(name: &str) -> Self {
        Self {
            name: name.to_owned(),
            external: Vec::new(),
            roles: Vec::new(),
            supervision: Vec::new(),
        }
    }

    pub fn role(mut self, r: RoleBuilder) -> Self {
        self.roles.push(r);
        self
    }

    /// Topics the test (or a bridge) publishes, subscribed by a role.
    pub fn external(mut self, t: &[&str]) -> Self {
        self.external.extend(strings(t));
        self
    }

    /// A `[supervision]` setting: `key = value`, the value as TOML (`"2"`, `"60"`).
    pub fn supervision(mut self, key: &str, value: &str) -> Self {
        self.supervision.push((key.to_owned(), value.to_owned()));
        self
    }

    pub fn toml(&self) -> String {
        let mut s = format!("name = {}\n", quote(&self.name));
        if !self.external.is_empty() {
            let _ = writeln!(s, "external = {}", list(&self.external));
        }
        for r in &self.roles {
            r.toml(&mut s);
        }
        if !self.supervision.is_empty() {
            s.push_str("\n[supervision]\n");
            for (k, v) in &self.supervision {
                let _ = writeln!(s, "{k} = {v}");
            }
        }
        s
    }

    /// Writes `dir/<name>.toml` (checked by the supervisor's loader: a test never starts a
    /// pipeline that `srs up` would refuse) and returns its path.
    pub fn write(&self, dir: &Path) -> PathBuf {
        let path = dir.join(format!("{}.toml", self.name));
        std::fs::write(&path, self.toml()).expect("writing the pipeline");
        if let Err(e) = srs_supervisor::Pipeline::load(&path) {
            panic!("the test's pipeline {} does not load: {e}", path.display());
        }
        path
    }
}

/// A pipeline `name` whose link is an srs-loadgen source at 60 Hz ([`loadgen_link`]).
pub fn loadgen_pipeline(name: &str) -> PipelineBuilder {
    PipelineBuilder::new(name).role(loadgen_link())
}

/// The link as an srs-loadgen source at 60 Hz.
pub fn loadgen_link() -> RoleBuilder {
    RoleBuilder::new("link", "srs-loadgen")
        .implementation("loadgen")
        .args(&["source", "--rate", "60"])
        .publishes(&["telemetry"])
        .subscribes(&["command"])
}

/// A role `name` that answers every telemetry sample (srs-loadgen echo, or the binary given),
/// started after the link.
pub fn echo_role(name: &str, binary: &str) -> RoleBuilder {
    RoleBuilder::new(name, binary)
        .implementation("echo")
        .args(&["echo"])
        .depends_on(&["link"])
        .publishes(&["command"])
        .subscribes(&["telemetry"])
}

/// The simulated snake on `scenario` (a file of deploy/scenarios); a scenario with an arena
/// also publishes the world.
pub fn sim_link(scenario: &str) -> RoleBuilder {
    let world = crate::deploy_dir()
        .join("scenarios")
        .join(scenario)
        .to_str()
        .and_then(|p| std::fs::read_to_string(p).ok())
        .is_some_and(|t| t.contains("[arena]"));
    let publishes: &[&str] = if world {
        &["telemetry", "mocap", "world"]
    } else {
        &["telemetry", "mocap"]
    };
    RoleBuilder::new("link", "srs-sim")
        .implementation("sim")
        .args(&["--scenario", &deploy_file(&format!("scenarios/{scenario}"))])
        .publishes(publishes)
        .subscribes(&["command"])
}

/// Sensing after the link, with deploy/config/sensing.toml.
pub fn sensing_role() -> RoleBuilder {
    RoleBuilder::new("sensing", "srs-sensing")
        .config(&deploy_file("config/sensing.toml"))
        .depends_on(&["link"])
        .publishes(&["state"])
        .subscribes(&["telemetry", "mocap"])
}

/// The A* planner (plan request → path).
pub fn planner_role() -> RoleBuilder {
    RoleBuilder::new("planner", "srs-planner")
        .implementation("astar")
        .publishes(&["path"])
        .subscribes(&["plan_request"])
}

/// The waypoint tracker after sensing (path + state → steering).
pub fn tracker_role() -> RoleBuilder {
    RoleBuilder::new("tracker", "srs-tracker")
        .implementation("waypoint")
        .depends_on(&["sensing"])
        .publishes(&["steering"])
        .subscribes(&["path", "state"])
}

/// The ILC after sensing with `config` (a file of deploy/config); it reads its own commands
/// back on a warm restart.
pub fn ilc_role(config: &str) -> RoleBuilder {
    RoleBuilder::new("controller", "srs-ilc")
        .implementation("ilc")
        .config(&deploy_file(&format!("config/{config}")))
        .depends_on(&["sensing"])
        .publishes(&["command"])
        .subscribes(&["state", "steering", "command"])
}
