//! Recording a run: the `recorder` role added to a pipeline (`srs up --record FILE`; `srs
//! navigate` and `srs chaos` by default, to `out/<run>/run.mcap`), the provenance it writes,
//! and what the recording held afterwards.
//!
//! The role is `srs-recorder --out FILE --if-exists next`, restarted after a failure
//! (`transient`) and `optional`: a recorder that fails (a full disk) or crashes too often is
//! given up and the pipeline runs on. A restarted recorder never truncates what the one before
//! it wrote: it records into `<stem>.1.mcap` (`.2`, … the first name free) beside it, whose
//! provenance names the file it `continues`.

use anyhow::{Context, Result, bail};
use srs_recorder::provenance::clean_value;
use srs_recorder::read::{FileInfo, inspect};
use srs_runtime::msgs::files::{FileId, read_input};
use srs_supervisor::{Pipeline, RestartPolicy, RoleSpec};
use std::path::{Path, PathBuf};

/// The name of the recorder role.
pub const ROLE: &str = "recorder";
/// The recording of a navigation or chaos run, in its output directory.
pub const RUN_FILE: &str = "run.mcap";

/// `key`, `key_hash` of a file (its name as given, the FNV-1a of its content), when readable.
fn file_pairs(key: &str, path: &Path) -> Vec<(String, String)> {
    let name = clean_value(&path.display().to_string());
    let mut v = vec![(key.to_owned(), name.clone())];
    if let Ok(text) = read_input(path, "provenance") {
        v.push((
            format!("{key}_hash"),
            FileId::of_file(&name, text.as_bytes()).hash,
        ));
    }
    v
}

/// The scenario a pipeline's roles are started with (`--scenario FILE` in a role's args), if any.
fn scenario_of(p: &Pipeline) -> Option<PathBuf> {
    let base = p.base_dir.display().to_string();
    p.roles.iter().find_map(|r| {
        let at = r.args.iter().position(|a| a == "--scenario")?;
        let arg = r.args.get(at + 1)?;
        (!arg.contains('{') || arg.contains("{pipeline_dir}"))
            .then(|| PathBuf::from(arg.replace("{pipeline_dir}", &base)))
    })
}

/// The provenance of a run of `pipeline` (loaded from `file`): the pipeline and the scenario
/// (`scenario`, else the one its roles name), each with the hash of its content, and `run`.
pub fn provenance(
    pipeline: &Pipeline,
    file: &Path,
    scenario: Option<&Path>,
    run: &str,
) -> Vec<(String, String)> {
    let mut v = vec![("run".to_owned(), clean_value(run))];
    v.push(("pipeline_name".into(), clean_value(&pipeline.name)));
    v.extend(file_pairs("pipeline", file));
    let found = scenario
        .map(Path::to_owned)
        .or_else(|| scenario_of(pipeline));
    if let Some(s) = found {
        v.extend(file_pairs("scenario", &s));
    }
    v
}

/// Adds the recorder role to `pipeline`, first (it starts before the others; nothing depends
/// on it, it depends on nothing), writing `out` with the provenance `meta`. In a pipeline that
/// declares its graph, it taps every topic a role produces.
pub fn add_recorder(pipeline: &mut Pipeline, out: &Path, meta: &[(String, String)]) -> Result<()> {
    if pipeline.role(ROLE).is_some() {
        bail!(
            "pipeline {:?} already has a role named {ROLE:?}",
            pipeline.name
        );
    }
    let out = std::path::absolute(out).with_context(|| format!("resolving {}", out.display()))?;
    let mut args = vec!["--out".to_owned(), out.display().to_string()];
    args.extend(["--if-exists".into(), "next".into()]);
    for (k, v) in meta {
        args.extend(["--meta".to_owned(), format!("{k}={v}")]);
    }
    let declared = pipeline.declares_graph();
    let taps = if declared {
        let mut t: Vec<String> = pipeline
            .topics()
            .into_iter()
            .filter(|t| pipeline.producer_of(*t).is_some())
            .map(|t| t.to_string())
            .collect();
        t.dedup();
        t
    } else {
        Vec::new()
    };
    let role = RoleSpec {
        name: ROLE.into(),
        implementation: Some("mcap".into()),
        binary: "srs-recorder".into(),
        args,
        config: None,
        depends_on: Vec::new(),
        snake: None,
        restart: RestartPolicy::Transient,
        ready_timeout: 10.0,
        alternatives: Default::default(),
        publishes: declared.then(Vec::new),
        subscribes: declared.then(Vec::new),
        taps,
        optional: true,
    };
    pipeline.roles.insert(0, role);
    pipeline.start_order()?;
    pipeline.check_graph()?;
    Ok(())
}

/// `run.mcap` and the `run.<n>.mcap` of its restarts, in order, those that exist.
pub fn run_files(first: &Path) -> Vec<PathBuf> {
    let mut v = Vec::new();
    for n in 0.. {
        let p = if n == 0 {
            first.to_owned()
        } else {
            let stem = first.file_stem().unwrap_or_default().to_string_lossy();
            let ext = first.extension().unwrap_or_default().to_string_lossy();
            first.with_file_name(format!("{stem}.{n}.{ext}"))
        };
        if std::fs::symlink_metadata(&p).is_err() {
            break;
        }
        v.push(p);
    }
    v
}

/// Removes the recordings an earlier run left at `first` (and its `.N`), as the run's other
/// files are replaced: a new run starts at `first`.
pub fn clear_run_files(first: &Path) -> Result<()> {
    for p in run_files(first) {
        std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
    }
    Ok(())
}

/// What one recording of a run holds.
#[derive(Debug, Clone)]
pub struct Recorded {
    pub file: PathBuf,
    pub info: Result<FileInfo, String>,
}

impl Recorded {
    /// Every message, seq gaps and lost messages over the channels.
    pub fn counts(&self) -> Option<(u64, u64, u64)> {
        let i = self.info.as_ref().ok()?;
        let sum = |f: fn(&srs_recorder::ChannelStats) -> u64| {
            i.channels.values().map(|c| f(&c.stats)).sum::<u64>()
        };
        Some((sum(|s| s.messages), sum(|s| s.gaps), sum(|s| s.lost)))
    }
}

/// Reads the recordings of a run (`first` and its `.N`), as far as each goes.
pub fn recorded(first: &Path) -> Vec<Recorded> {
    run_files(first)
        .into_iter()
        .map(|file| {
            let info = std::fs::read(&file)
                .map_err(|e| e.to_string())
                .and_then(|b| inspect(&b).map_err(|e| e.to_string()));
            Recorded { file, info }
        })
        .collect()
}

/// One line per recording: the file, its messages, channels, gaps and losses, whether it was
/// finished (`srs info FILE` says more).
pub fn report(first: &Path) -> String {
    let files = recorded(first);
    if files.is_empty() {
        return format!("recording: none ({} was not written)\n", first.display());
    }
    let mut s = String::new();
    for r in &files {
        let line = match &r.info {
            Err(e) => format!("unreadable: {e}"),
            Ok(i) => {
                let (n, gaps, lost) = r.counts().unwrap_or_default();
                let end = match &i.stopped {
                    None if i.complete => "complete".to_owned(),
                    stopped => format!(
                        "cut short: {}",
                        stopped
                            .as_ref()
                            .map_or("no summary", |(_, why)| why.as_str())
                    ),
                };
                format!(
                    "{n} messages on {} channels over {:.1} s, {gaps} seq gaps ({lost} lost), {end}",
                    i.channels.len(),
                    i.duration_s()
                )
            }
        };
        s.push_str(&format!("recording: {}: {line}\n", r.file.display()));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sim() -> (Pipeline, PathBuf) {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../pipelines/sim.toml");
        (Pipeline::load(&file).unwrap(), file)
    }

    #[test]
    fn the_recorder_role_taps_every_produced_topic_and_starts_first() {
        let (mut p, file) = sim();
        let meta = provenance(&p, &file, None, "test");
        let get = |k: &str| {
            meta.iter()
                .find(|(key, _)| key == k)
                .map(|(_, v)| v.clone())
        };
        assert_eq!(get("pipeline_name").as_deref(), Some("sim"));
        assert!(get("pipeline_hash").unwrap().starts_with("fnv1a64:"));
        assert!(get("scenario").unwrap().ends_with("ilc-straight.toml"));
        assert!(get("scenario_hash").unwrap().starts_with("fnv1a64:"));
        add_recorder(&mut p, Path::new("x/run.mcap"), &meta).unwrap();
        let r = &p.roles[0];
        assert_eq!((r.name.as_str(), r.optional), (ROLE, true));
        assert_eq!(r.restart, RestartPolicy::Transient);
        let mut taps = r.taps.clone();
        taps.sort();
        assert_eq!(taps, ["command", "mocap", "state", "telemetry"]);
        assert_eq!(p.start_order().unwrap()[0], 0);
        assert!(r.args.windows(2).any(|w| w == ["--if-exists", "next"]));
        assert!(
            r.args
                .iter()
                .any(|a| a.starts_with("pipeline_hash=fnv1a64:"))
        );
        assert!(add_recorder(&mut p, Path::new("y.mcap"), &[]).is_err());
    }

    #[test]
    fn run_files_and_their_restarts() {
        let d = std::env::temp_dir().join(format!("srs-runfiles-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let first = d.join(RUN_FILE);
        assert!(run_files(&first).is_empty());
        assert!(report(&first).contains("none"));
        std::fs::write(&first, b"not mcap").unwrap();
        std::fs::write(d.join("run.1.mcap"), b"").unwrap();
        std::fs::write(d.join("run.3.mcap"), b"").unwrap();
        assert_eq!(run_files(&first), [first.clone(), d.join("run.1.mcap")]);
        assert!(report(&first).contains("unreadable"), "{}", report(&first));
        clear_run_files(&first).unwrap();
        assert!(run_files(&first).is_empty());
        assert!(d.join("run.3.mcap").exists());
        std::fs::remove_dir_all(&d).ok();
    }
}
