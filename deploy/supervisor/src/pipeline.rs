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
//! restart = "permanent"    # permanent | transient | temporary
//! ```

use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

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
    #[serde(default)]
    pub restart: RestartPolicy,
    /// Seconds to wait for the role's first ready heartbeat.
    #[serde(default = "default_ready_timeout")]
    pub ready_timeout: f64,
}

fn default_ready_timeout() -> f64 {
    10.0
}

impl RoleSpec {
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
    /// Directory of the file, for relative paths.
    #[serde(skip)]
    pub base_dir: PathBuf,
}

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("reading pipeline file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("pipeline file {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("pipeline {pipeline:?}: {field}: {message}")]
    Invalid {
        pipeline: String,
        field: String,
        message: String,
    },
}

impl Pipeline {
    pub fn load(path: &Path) -> Result<Self, PipelineError> {
        let text = std::fs::read_to_string(path).map_err(|source| PipelineError::Read {
            path: path.to_owned(),
            source,
        })?;
        let mut p = Self::parse(&text).map_err(|e| match e {
            PipelineError::Parse { message, .. } => PipelineError::Parse {
                path: path.to_owned(),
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
        for (i, r) in self.roles.iter().enumerate() {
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
    fn restart_policies() {
        assert!(RestartPolicy::Permanent.restarts(true));
        assert!(!RestartPolicy::Transient.restarts(true));
        assert!(RestartPolicy::Transient.restarts(false));
        assert!(!RestartPolicy::Temporary.restarts(false));
    }
}
