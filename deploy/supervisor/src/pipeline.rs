//! The pipeline file: roles → binary + args + dependencies + restart policy.
//!
//! ```toml
//! name = "sim"
//! [[role]]
//! name = "link"            # the role served (unique)
//! implementation = "sim"   # what serves it (defaults to the binary name)
//! binary = "srs-sim"       # next to `srs`, on PATH, or a path relative to this file
//! args = ["--speed", "1"]  # `{pipeline_dir}`: this file's directory; `{prefix}`: the iceoryx2 prefix
//! depends_on = []          # roles that must be ready first
//! snake = 3                # serve this snake instead of the pipeline's --snake (optional)
//! restart = "permanent"    # permanent | transient | temporary
//! optional = false         # true: the pipeline runs on without it (see `RoleSpec::optional`)
//! [role.alternatives.radio] # `srs swap link radio` runs this instead (binary, args, config)
//! binary = "srs-radio"
//!
//! [supervision]            # all optional
//! max_restarts = 5         # more restarts of one role than this …
//! within_s = 30            # … within this many seconds: the role is given up, safe state
//! heartbeat_timeout_s = 2  # a ready role silent this long (hung, SIGSTOPped) is killed
//! healthy_after_s = 1      # a role ready this long before it exits restarts at once
//! safe_stop = ["controller"] # roles stopped in the safe state: no commands, the link vents
//! create_services = true   # false: the roles create their topics' services (other payloads)
//! ```
//!
//! Each role also declares the topics it opens (`publishes`, `subscribes`; the pipeline's
//! `external` for those produced outside it): see [`crate::graph`].

use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// When a role that exited is started again (Erlang/OTP terms).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RestartPolicy {
    /// Always.
    #[default]
    Permanent,
    /// Only after a failure (non-zero exit or a signal).
    Transient,
    /// Never.
    Temporary,
}

impl RestartPolicy {
    pub fn restarts(self, success: bool) -> bool {
        match self {
            RestartPolicy::Permanent => true,
            RestartPolicy::Transient => !success,
            RestartPolicy::Temporary => false,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoleSpec {
    pub name: String,
    #[serde(default)]
    pub implementation: Option<String>,
    pub binary: String,
    #[serde(default)]
    pub args: Vec<String>,
    /// Passed to the role as `--config`, relative to the pipeline file.
    #[serde(default)]
    pub config: Option<PathBuf>,
    #[serde(default)]
    pub depends_on: Vec<String>,
    /// The snake this role serves, instead of the one the pipeline runs for (a station with
    /// several snakes runs one sensing and one controller each).
    #[serde(default)]
    pub snake: Option<u16>,
    #[serde(default)]
    pub restart: RestartPolicy,
    /// Seconds to wait for the role's first ready heartbeat.
    #[serde(default = "default_ready_timeout")]
    pub ready_timeout: f64,
    /// Other implementations of the role, by name, for `srs swap`.
    #[serde(default)]
    pub alternatives: BTreeMap<String, Alternative>,
    /// Topics the role publishes (`crate::graph`); `None`: not declared.
    #[serde(default)]
    pub publishes: Option<Vec<String>>,
    /// Topics the role subscribes; `None`: not declared.
    #[serde(default)]
    pub subscribes: Option<Vec<String>>,
    /// Topics the role only watches (a measurement tap): subscribed, but what it publishes
    /// does not depend on them, so they close no loop.
    #[serde(default)]
    pub taps: Vec<String>,
    /// A role the pipeline runs without (the recorder): given up past the restart limit, it
    /// stays down (`srs ps` says why, `srs start` tries again) and the others run on, with no
    /// safe state.
    #[serde(default)]
    pub optional: bool,
}

fn default_ready_timeout() -> f64 {
    10.0
}

/// Another binary that serves the same role (speaks the same messages).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Alternative {
    pub binary: String,
    #[serde(default)]
    pub args: Vec<String>,
    #[serde(default)]
    pub config: Option<PathBuf>,
    /// `None`: the role's (an alternative declares the same topics as the role, or none).
    #[serde(default)]
    pub publishes: Option<Vec<String>>,
    #[serde(default)]
    pub subscribes: Option<Vec<String>>,
}

/// Restart intensity, liveness and the safe state (Erlang/OTP's supervisor limits).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Supervision {
    pub max_restarts: u32,
    pub within_s: f64,
    pub heartbeat_timeout_s: f64,
    /// A role that was ready at least this long before it exited had a healthy run and is
    /// restarted at once; an exit sooner (or a start that failed) is a crash loop: backoff.
    pub healthy_after_s: f64,
    /// `None`: the `controller` role if there is one.
    pub safe_stop: Option<Vec<String>>,
    /// The supervisor creates and holds the services of the graph's topics before any role
    /// starts (docs/architecture.md#service-ownership). `false`: the heartbeat's alone, for a
    /// pipeline whose roles publish other payloads under the topics' names (`srs-loadgen
    /// --payload 4K` on `srs/<snake>/telemetry`).
    pub create_services: bool,
}

impl Default for Supervision {
    fn default() -> Self {
        Self {
            max_restarts: 5,
            within_s: 30.0,
            heartbeat_timeout_s: 2.0,
            // One second ready is far past a role's start-up (tens of ms) and short enough
            // that a role killed every few seconds (a chaos run, a flaky sensor) is never
            // held back; a binary that dies on start never gets there.
            healthy_after_s: 1.0,
            safe_stop: None,
            create_services: true,
        }
    }
}

/// The first crash-loop restart is immediate; each further one waits twice as long (from
/// this step), up to [`BACKOFF_MAX`].
pub const BACKOFF_STEP: Duration = Duration::from_millis(50);
pub const BACKOFF_MAX: Duration = Duration::from_secs(5);

/// When a role that exited (or failed to start) is started again: `(delay, next backoff)`.
///
/// `backoff` is the role's current backoff, `ready_for` how long the exited process had been
/// ready (`None`: it never was, or it could not be started). A healthy run (ready for at least
/// `healthy_after`) restarts at once and resets the backoff; anything else waits `backoff`,
/// and the backoff doubles for the next one (50 ms, 100 ms, … up to 5 s). Backoff is for crash
/// loops, not for a role that is killed now and then.
pub fn restart_delay(
    backoff: Duration,
    ready_for: Option<Duration>,
    healthy_after: Duration,
) -> (Duration, Duration) {
    if ready_for.is_some_and(|r| r >= healthy_after) {
        return (Duration::ZERO, BACKOFF_STEP);
    }
    (backoff, (backoff * 2).clamp(BACKOFF_STEP, BACKOFF_MAX))
}

/// Restart times of one role inside the intensity window.
#[derive(Debug, Clone, Default)]
pub struct Intensity {
    restarts: std::collections::VecDeque<f64>,
}

impl Intensity {
    /// Records a restart at `t` seconds; true when it makes more than `max` within `within_s`.
    pub fn exceeded(&mut self, t: f64, max: u32, within_s: f64) -> bool {
        self.restarts.push_back(t);
        while self.restarts.front().is_some_and(|&r| t - r > within_s) {
            self.restarts.pop_front();
        }
        self.restarts.len() > max as usize
    }

    pub fn clear(&mut self) {
        self.restarts.clear();
    }

    /// The restarts in the current window and the time from the first to the last of them, s.
    pub fn window(&self) -> (u32, f64) {
        let n = self.restarts.len() as u32;
        let span = match (self.restarts.front(), self.restarts.back()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        };
        (n, span)
    }
}

impl RoleSpec {
    /// This role served by implementation `name`: the running one, or an alternative with its
    /// binary, args and config (name, dependencies and policies stay).
    pub fn with_implementation(&self, name: &str) -> Option<RoleSpec> {
        if name == self.implementation() {
            return Some(self.clone());
        }
        let alt = self.alternatives.get(name)?;
        let mut alternatives = self.alternatives.clone();
        alternatives.remove(name);
        // The one swapped out stays available to swap back to.
        alternatives.insert(
            self.implementation().to_owned(),
            Alternative {
                binary: self.binary.clone(),
                args: self.args.clone(),
                config: self.config.clone(),
                publishes: None,
                subscribes: None,
            },
        );
        Some(RoleSpec {
            implementation: Some(name.to_owned()),
            binary: alt.binary.clone(),
            args: alt.args.clone(),
            config: alt.config.clone(),
            alternatives,
            ..self.clone()
        })
    }

    /// Every implementation this role can run, the current one first.
    pub fn implementations(&self) -> Vec<&str> {
        std::iter::once(self.implementation())
            .chain(self.alternatives.keys().map(String::as_str))
            .collect()
    }

    pub fn implementation(&self) -> &str {
        self.implementation.as_deref().unwrap_or_else(|| {
            Path::new(&self.binary)
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or(&self.binary)
        })
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pipeline {
    pub name: String,
    #[serde(rename = "role", default)]
    pub roles: Vec<RoleSpec>,
    #[serde(default)]
    pub supervision: Supervision,
    /// Topics subscribed in the pipeline and produced outside it (`crate::graph`).
    #[serde(default)]
    pub external: Vec<String>,
    /// Directory of the file, for relative paths.
    #[serde(skip)]
    pub base_dir: PathBuf,
}

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// Unreadable, or over the size limit (refused before parsing).
    #[error(transparent)]
    Read(#[from] srs_runtime::msgs::files::ReadError),
    #[error("pipeline file {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("pipeline {pipeline:?}: {field}: {message}")]
    Invalid {
        pipeline: String,
        field: String,
        message: String,
    },
    /// The declared graph (`crate::graph`) is wrong about `topic` of `role`.
    #[error("{}", graph_message(path.as_deref(), pipeline, role, topic, message))]
    Graph {
        /// The file, once known (`Pipeline::load`).
        path: Option<PathBuf>,
        pipeline: String,
        /// Empty for the pipeline's own `external` list.
        role: String,
        topic: String,
        message: String,
    },
}

fn graph_message(
    path: Option<&Path>,
    pipeline: &str,
    role: &str,
    topic: &str,
    message: &str,
) -> String {
    let mut s = match path {
        Some(p) => format!("pipeline file {}: ", p.display()),
        None => format!("pipeline {pipeline:?}: "),
    };
    if !role.is_empty() {
        s.push_str(&format!("role {role:?}: "));
    }
    if !topic.is_empty() {
        s.push_str(&format!("topic {topic}: "));
    }
    s.push_str(message);
    s
}

impl Pipeline {
    pub fn load(path: &Path) -> Result<Self, PipelineError> {
        let text = srs_runtime::msgs::files::read_input(path, "pipeline")?;
        let mut p = Self::parse(&text).map_err(|e| match e {
            PipelineError::Parse { message, .. } => PipelineError::Parse {
                path: path.to_owned(),
                message,
            },
            PipelineError::Graph {
                pipeline,
                role,
                topic,
                message,
                ..
            } => PipelineError::Graph {
                path: Some(path.to_owned()),
                pipeline,
                role,
                topic,
                message,
            },
            other => other,
        })?;
        p.base_dir = path
            .parent()
            .map(Path::to_owned)
            .unwrap_or_else(|| PathBuf::from("."));
        Ok(p)
    }

    pub fn parse(text: &str) -> Result<Self, PipelineError> {
        let p: Pipeline = toml::from_str(text).map_err(|e| PipelineError::Parse {
            path: PathBuf::from("<text>"),
            message: e.to_string(),
        })?;
        p.start_order()?;
        p.check_graph()?;
        Ok(p)
    }

    fn invalid(&self, field: String, message: impl Into<String>) -> PipelineError {
        PipelineError::Invalid {
            pipeline: self.name.clone(),
            field,
            message: message.into(),
        }
    }

    pub fn role(&self, name: &str) -> Option<&RoleSpec> {
        self.roles.iter().find(|r| r.name == name)
    }

    /// The roles stopped in the safe state.
    pub fn safe_stop(&self) -> Vec<String> {
        match &self.supervision.safe_stop {
            Some(v) => v.clone(),
            None => self
                .role("controller")
                .map(|r| vec![r.name.clone()])
                .unwrap_or_default(),
        }
    }

    /// Role indices in an order where every role comes after what it depends on; also checks
    /// names, binaries, timeouts and dependencies.
    pub fn start_order(&self) -> Result<Vec<usize>, PipelineError> {
        if self.roles.is_empty() {
            return Err(self.invalid("role".into(), "a pipeline needs at least one [[role]]"));
        }
        let mut index = BTreeMap::new();
        for (i, r) in self.roles.iter().enumerate() {
            let field = |f: &str| format!("role[{i}].{f}");
            if r.name.is_empty()
                || !r
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return Err(self.invalid(
                    field("name"),
                    format!(
                        "{:?} must be non-empty ASCII letters, digits, - or _",
                        r.name
                    ),
                ));
            }
            if index.insert(r.name.as_str(), i).is_some() {
                return Err(self.invalid(field("name"), format!("role {:?} appears twice", r.name)));
            }
            if r.binary.trim().is_empty() {
                return Err(self.invalid(field("binary"), "must name an executable"));
            }
            if !(r.ready_timeout.is_finite() && r.ready_timeout > 0.0) {
                return Err(self.invalid(
                    field("ready_timeout"),
                    format!(
                        "must be a positive number of seconds, got {}",
                        r.ready_timeout
                    ),
                ));
            }
        }
        let sup = &self.supervision;
        for (field, v) in [
            ("supervision.within_s", sup.within_s),
            ("supervision.heartbeat_timeout_s", sup.heartbeat_timeout_s),
            ("supervision.healthy_after_s", sup.healthy_after_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(self.invalid(
                    field.into(),
                    format!("must be a positive number of seconds, got {v}"),
                ));
            }
        }
        for r in sup.safe_stop.iter().flatten() {
            if !index.contains_key(r.as_str()) {
                return Err(self.invalid(
                    "supervision.safe_stop".into(),
                    format!("unknown role {r:?}"),
                ));
            }
        }
        for (i, r) in self.roles.iter().enumerate() {
            for (name, alt) in &r.alternatives {
                if alt.binary.trim().is_empty() || name == r.implementation() {
                    return Err(self.invalid(
                        format!("role[{i}].alternatives.{name}"),
                        "needs a binary and a name other than the role's implementation",
                    ));
                }
            }
            for d in &r.depends_on {
                if !index.contains_key(d.as_str()) {
                    return Err(self.invalid(
                        format!("role[{i}].depends_on"),
                        format!("{:?} depends on unknown role {d:?}", r.name),
                    ));
                }
            }
        }
        // Kahn's algorithm, taking roles in file order among the ready ones (stable starts).
        let mut done = BTreeSet::new();
        let mut order = Vec::with_capacity(self.roles.len());
        while order.len() < self.roles.len() {
            let next = self.roles.iter().enumerate().find(|(i, r)| {
                !done.contains(i)
                    && r.depends_on
                        .iter()
                        .all(|d| done.contains(&index[d.as_str()]))
            });
            match next {
                Some((i, _)) => {
                    done.insert(i);
                    order.push(i);
                }
                None => {
                    let stuck: Vec<&str> = self
                        .roles
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| !done.contains(i))
                        .map(|(_, r)| r.name.as_str())
                        .collect();
                    return Err(self.invalid(
                        "depends_on".into(),
                        format!("dependency cycle among roles {stuck:?}"),
                    ));
                }
            }
        }
        Ok(order)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = r#"
name = "t"
[[role]]
name = "controller"
binary = "srs-loadgen"
args = ["echo"]
depends_on = ["link"]
[[role]]
name = "link"
binary = "srs-loadgen"
args = ["source"]
restart = "transient"
"#;

    #[test]
    fn a_pipeline_over_1_mib_is_refused_before_parsing() {
        let dir = std::env::temp_dir().join(format!("srs-pipeline-big-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("big.toml");
        // Valid TOML (comments after a valid pipeline): only the size can refuse it.
        let mut text = String::from(OK);
        text.push_str(&"# padding\n".repeat((3 << 20) / 10));
        std::fs::write(&p, &text).unwrap();
        let e = Pipeline::load(&p).unwrap_err();
        assert!(matches!(e, PipelineError::Read(_)), "{e}");
        assert_eq!(
            e.to_string(),
            format!(
                "{} is 3.0 MiB; pipeline files are limited to 1 MiB",
                p.display()
            )
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn orders_by_dependency() {
        let p = Pipeline::parse(OK).unwrap();
        let order: Vec<&str> = p
            .start_order()
            .unwrap()
            .into_iter()
            .map(|i| p.roles[i].name.as_str())
            .collect();
        assert_eq!(order, ["link", "controller"]);
        assert_eq!(p.roles[1].restart, RestartPolicy::Transient);
        assert_eq!(p.roles[0].implementation(), "srs-loadgen");
    }

    #[test]
    fn bad_files_name_the_field() {
        let cycle = OK.replace(
            "args = [\"source\"]",
            "args = [\"source\"]\ndepends_on = [\"controller\"]",
        );
        let e = Pipeline::parse(&cycle).unwrap_err().to_string();
        assert!(e.contains("dependency cycle"), "{e}");
        let unknown = OK.replace("depends_on = [\"link\"]", "depends_on = [\"lnk\"]");
        let e = Pipeline::parse(&unknown).unwrap_err().to_string();
        assert!(
            e.contains("role[0].depends_on") && e.contains("\"lnk\""),
            "{e}"
        );
        let dup = OK.replace("name = \"link\"", "name = \"controller\"");
        assert!(
            Pipeline::parse(&dup)
                .unwrap_err()
                .to_string()
                .contains("appears twice")
        );
        let typo = OK.replace("restart = \"transient\"", "restart = \"sometimes\"");
        assert!(
            Pipeline::parse(&typo)
                .unwrap_err()
                .to_string()
                .contains("sometimes")
        );
        let field = OK.replace(
            "binary = \"srs-loadgen\"\nargs = [\"echo\"]",
            "binar = \"x\"",
        );
        assert!(Pipeline::parse(&field).is_err());
        assert!(
            Pipeline::parse("name = \"empty\"")
                .unwrap_err()
                .to_string()
                .contains("at least one")
        );
    }

    #[test]
    fn a_role_may_serve_its_own_snake() {
        let text = OK.replace(
            "depends_on = [\"link\"]",
            "depends_on = [\"link\"]\nsnake = 3\n[role.alternatives.pid]\nbinary = \"srs-pid\"",
        );
        let p = Pipeline::parse(&text).unwrap();
        let c = &p.roles[0];
        assert_eq!(c.snake, Some(3));
        assert_eq!(
            c.with_implementation("pid").unwrap().snake,
            Some(3),
            "kept by a swap"
        );
        assert_eq!(p.roles[1].snake, None, "the pipeline's snake");
        let bad = OK.replace(
            "depends_on = [\"link\"]",
            "depends_on = [\"link\"]\nsnake = -1",
        );
        assert!(
            Pipeline::parse(&bad)
                .unwrap_err()
                .to_string()
                .contains("snake")
        );
    }

    #[test]
    fn alternatives_swap_both_ways() {
        let text = OK.replace(
            "depends_on = [\"link\"]",
            "depends_on = [\"link\"]\nimplementation = \"echo\"\n[role.alternatives.pid]\nbinary = \"srs-pid\"\nconfig = \"pid.toml\"",
        );
        let p = Pipeline::parse(&text).unwrap();
        let c = &p.roles[0];
        assert_eq!(c.implementations(), ["echo", "pid"]);
        let pid = c.with_implementation("pid").unwrap();
        assert_eq!(
            (pid.binary.as_str(), pid.implementation()),
            ("srs-pid", "pid")
        );
        assert_eq!(pid.depends_on, ["link"]);
        let back = pid.with_implementation("echo").unwrap();
        assert_eq!(
            (back.binary.as_str(), back.args.as_slice()),
            ("srs-loadgen", &["echo".to_owned()][..])
        );
        assert!(c.with_implementation("nope").is_none());
        assert_eq!(p.safe_stop(), ["controller"]);
        let bad = format!("{OK}\n[supervision]\nsafe_stop = [\"ctrl\"]\n");
        assert!(
            Pipeline::parse(&bad)
                .unwrap_err()
                .to_string()
                .contains("\"ctrl\"")
        );
    }

    #[test]
    fn intensity_counts_restarts_in_the_window() {
        let mut i = Intensity::default();
        // 3 allowed within 10 s: the 4th inside the window exceeds, spaced-out ones never do.
        assert!(!i.exceeded(0.0, 3, 10.0));
        assert!(!i.exceeded(1.0, 3, 10.0));
        assert!(!i.exceeded(2.0, 3, 10.0));
        assert!(i.exceeded(3.0, 3, 10.0));
        let mut j = Intensity::default();
        assert!((0..20).all(|k| !j.exceeded(f64::from(k) * 4.0, 3, 10.0)));
    }

    #[test]
    fn backoff_is_for_crash_loops() {
        let healthy = Duration::from_secs(1);
        let ms = Duration::from_millis;
        // A role killed after a healthy run comes back at once, however often that happens.
        let mut backoff = Duration::ZERO;
        for _ in 0..10 {
            let (delay, next) = restart_delay(backoff, Some(ms(2500)), healthy);
            assert_eq!(delay, Duration::ZERO);
            backoff = next;
        }
        // A crash loop (never ready, or dead soon after) backs off: 0, 50, 100, 200 ms …
        let mut delays = Vec::new();
        for ready_for in [None, Some(ms(10)), None, Some(ms(999)), None] {
            let (delay, next) = restart_delay(backoff, ready_for, healthy);
            delays.push(delay);
            backoff = next;
        }
        assert_eq!(delays, [ms(50), ms(100), ms(200), ms(400), ms(800)]);
        // … up to the cap, …
        for _ in 0..20 {
            backoff = restart_delay(backoff, None, healthy).1;
        }
        assert_eq!(backoff, BACKOFF_MAX);
        // … and one healthy run ends it.
        let (delay, next) = restart_delay(backoff, Some(healthy), healthy);
        assert_eq!((delay, next), (Duration::ZERO, BACKOFF_STEP));
        // A fresh role's first crash restarts at once.
        assert_eq!(
            restart_delay(Duration::ZERO, None, healthy).0,
            Duration::ZERO
        );
    }

    #[test]
    fn restart_policies() {
        assert!(RestartPolicy::Permanent.restarts(true));
        assert!(!RestartPolicy::Transient.restarts(true));
        assert!(RestartPolicy::Transient.restarts(false));
        assert!(!RestartPolicy::Temporary.restarts(false));
    }
}
