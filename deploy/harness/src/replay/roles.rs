//! The roles `srs replay --replace` runs live: which recorded topics they produce (from the
//! pipeline's graph), and the launcher that runs them in the replay's prefix on the recorded
//! clock (`--clock source`).

use anyhow::{Context, Result, anyhow, bail};
use srs_runtime::msgs::TopicName;
use srs_runtime::{ClockMode, CommonArgs, WaitMode};
use srs_supervisor::{Launcher, LauncherOptions, Pipeline, RoleSpec, Snake, StopHandle, TopicRef};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::Duration;

/// The replaced roles of a pipeline and the topics they publish.
#[derive(Debug, Clone)]
pub struct Replaced {
    pub pipeline: Pipeline,
    pub roles: Vec<RoleSpec>,
    /// The snake bare topic names mean (`srs up --snake`).
    pub snake: u16,
}

fn resolve(r: &TopicRef, snake: u16) -> TopicRef {
    match r.snake {
        Snake::Pipeline => TopicRef {
            topic: r.topic,
            snake: Snake::Id(snake),
        },
        _ => *r,
    }
}

impl Replaced {
    /// The roles `names` of the pipeline file `path`; an error names a role that is not there
    /// or that declares no `publishes`.
    pub fn load(path: &Path, names: &[String], snake: u16) -> Result<Self> {
        let pipeline = Pipeline::load(path)?;
        let mut roles = Vec::new();
        for n in names {
            let r = pipeline.role(n).ok_or_else(|| {
                let all: Vec<&str> = pipeline.roles.iter().map(|r| r.name.as_str()).collect();
                anyhow!(
                    "--replace {n}: no role {n:?} in pipeline {} (it has {})",
                    path.display(),
                    all.join(", ")
                )
            })?;
            if r.publishes().is_empty() {
                bail!(
                    "--replace {n}: role {n:?} of {} declares no `publishes`, so replay cannot \
                     tell which recorded topics to hold back",
                    path.display()
                );
            }
            roles.push(r.clone());
        }
        Ok(Self {
            pipeline,
            roles,
            snake,
        })
    }

    /// Whether a replaced role publishes the service `name`: its recorded samples are held back.
    pub fn produces(&self, name: &TopicName) -> bool {
        self.declared(name, RoleSpec::publishes)
    }

    /// Whether a replaced role subscribes the service `name` (one of its inputs).
    pub fn consumes(&self, name: &TopicName) -> bool {
        self.declared(name, RoleSpec::subscribes)
    }

    fn declared(&self, name: &TopicName, refs: fn(&RoleSpec) -> Vec<TopicRef>) -> bool {
        let me = TopicRef {
            topic: name.topic,
            snake: Snake::Id(name.snake),
        };
        self.roles
            .iter()
            .any(|r| refs(r).iter().any(|p| resolve(p, self.snake).overlaps(&me)))
    }

    /// The pipeline of the replaced roles alone: their dependencies on each other kept, every
    /// topic they subscribe and do not publish themselves external (replay brings it).
    fn sub_pipeline(&self) -> Pipeline {
        let names: Vec<&str> = self.roles.iter().map(|r| r.name.as_str()).collect();
        let mut roles = self.roles.clone();
        for r in &mut roles {
            r.depends_on.retain(|d| names.contains(&d.as_str()));
        }
        let mut external: Vec<String> = roles
            .iter()
            .flat_map(|r| r.subscribes())
            .filter(|t| {
                !roles
                    .iter()
                    .any(|r| r.publishes().iter().any(|p| p.overlaps(t)))
            })
            .map(|t| t.to_string())
            .collect();
        external.sort();
        external.dedup();
        Pipeline {
            name: format!("replay-{}", self.pipeline.name),
            roles,
            supervision: self.pipeline.supervision.clone(),
            external,
            base_dir: self.pipeline.base_dir.clone(),
        }
    }
}

/// The launcher of the replaced roles, running on its own thread.
pub struct Live {
    stop: StopHandle,
    thread: Option<JoinHandle<Result<()>>>,
}

impl Live {
    /// Starts the replaced roles in `prefix` with `--clock source`, binaries looked for in
    /// `bin_dirs` first.
    pub fn start(r: &Replaced, prefix: &str, bin_dirs: Vec<PathBuf>) -> Result<Self> {
        let pipeline = r.sub_pipeline();
        let options = LauncherOptions {
            common: CommonArgs {
                prefix: prefix.to_owned(),
                snake: r.snake,
                clock: ClockMode::Source,
                wait: WaitMode::Event,
                ..CommonArgs::default()
            },
            bin_dirs,
            stop_timeout: Duration::from_secs(5),
            vars: Vec::new(),
            env: Vec::new(),
        };
        let launcher = Launcher::new(pipeline, options).context("starting the replaced roles")?;
        let stop = StopHandle::default();
        let s = stop.clone();
        let thread = std::thread::Builder::new()
            .name("replay-launcher".into())
            .spawn(move || launcher.run_until(&s).map(|_| ()))
            .context("starting the launcher thread")?;
        Ok(Self {
            stop,
            thread: Some(thread),
        })
    }

    /// Whether the launcher stopped on its own (an error: the prefix held by a supervisor, a
    /// binary missing).
    pub fn finished(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }

    /// Stops the roles (in order, as `srs up` does) and waits for the launcher; its error if it
    /// failed.
    pub fn stop(mut self) -> Result<()> {
        self.stop.stop();
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r.context("the launcher of the replaced roles"),
            Some(Err(_)) => bail!("the launcher of the replaced roles panicked"),
            None => Ok(()),
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        self.stop.stop();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn replaced(toml: &str, names: &[&str], snake: u16) -> Replaced {
        let dir = std::env::temp_dir().join(format!(
            "srs-replay-roles-{}-{}",
            std::process::id(),
            names.join("-")
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("{}.toml", names.join("-")));
        std::fs::write(&path, toml).unwrap();
        let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
        let r = Replaced::load(&path, &names, snake);
        std::fs::remove_dir_all(&dir).ok();
        r.unwrap()
    }

    const SIM: &str = r#"
name = "sim"
external = ["steering"]
[[role]]
name = "link"
binary = "srs-sim"
publishes = ["telemetry", "mocap"]
subscribes = ["command"]
[[role]]
name = "sensing"
binary = "srs-sensing"
publishes = ["state"]
subscribes = ["telemetry", "mocap"]
depends_on = ["link"]
[[role]]
name = "controller"
binary = "srs-ilc"
publishes = ["command"]
subscribes = ["state", "steering", "command"]
depends_on = ["sensing"]
"#;

    #[test]
    fn a_replaced_role_holds_back_what_it_publishes_for_its_snake() {
        let r = replaced(SIM, &["sensing"], 2);
        let n = |s: &str| TopicName::parse(s, 0).unwrap();
        assert!(r.produces(&n("srs/2/state")));
        assert!(!r.produces(&n("srs/0/state")));
        assert!(!r.produces(&n("srs/2/telemetry")));
        assert!(r.consumes(&n("srs/2/mocap")));
        let p = r.sub_pipeline();
        assert_eq!(p.roles.len(), 1);
        assert!(
            p.roles[0].depends_on.is_empty(),
            "link is not replayed live"
        );
        assert_eq!(p.external, ["mocap", "telemetry"]);
    }

    #[test]
    fn two_replaced_roles_keep_their_order_and_feed_each_other() {
        let r = replaced(SIM, &["sensing", "controller"], 0);
        let p = r.sub_pipeline();
        assert_eq!(p.roles[1].depends_on, ["sensing"]);
        assert_eq!(p.external, ["mocap", "steering", "telemetry"]);
    }

    #[test]
    fn an_unknown_role_is_named() {
        let dir = std::env::temp_dir().join(format!("srs-replay-unknown-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.toml");
        std::fs::write(&path, SIM).unwrap();
        let e = Replaced::load(&path, &["tracker".into()], 0).unwrap_err();
        std::fs::remove_dir_all(&dir).ok();
        let e = e.to_string();
        assert!(
            e.contains("no role \"tracker\"") && e.contains("link, sensing, controller"),
            "{e}"
        );
    }
}
