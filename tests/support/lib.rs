//! Helpers for end-to-end tests: find the workspace binaries, give each test its own iceoryx2
//! prefix, and make sure every process and shared-memory file of a test is gone afterwards.

pub mod pipeline;
pub use pipeline::{
    PipelineBuilder, RoleBuilder, deploy_file, echo_role, ilc_role, loadgen_link, loadgen_pipeline,
    planner_role, sensing_role, sim_link, tracker_role,
};

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// `target/<profile>/` of this build: the test binary lives in its `deps/`.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    exe.parent()
        .and_then(Path::parent)
        .expect("target/<profile>/deps")
        .to_owned()
}

/// Path of a workspace binary. The workspace's binaries are built once per test process, always:
/// `cargo test` builds only the test targets, so a binary left by an earlier build would
/// otherwise be tested in place of the code under test (a no-op build when they are fresh).
pub fn bin(name: &str) -> PathBuf {
    static BUILT: std::sync::Once = std::sync::Once::new();
    BUILT.call_once(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        // The profile of this test build (target/debug is the dev profile's directory).
        let profile = match bin_dir().file_name().and_then(|n| n.to_str()) {
            Some("debug") | None => "dev".to_owned(),
            Some(p) => p.to_owned(),
        };
        let status = Command::new(cargo)
            .args(["build", "--workspace", "--bins", "--profile", &profile])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .status()
            .expect("running cargo build");
        assert!(status.success(), "cargo build --workspace --bins failed");
    });
    let p = bin_dir().join(name);
    assert!(
        p.is_file(),
        "binary {} not found after building",
        p.display()
    );
    p
}

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A prefix no other test or run uses.
pub fn unique_prefix(tag: &str) -> String {
    format!(
        "e2e_{tag}_{}_{}_",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    )
}

/// A child process that is stopped (SIGINT, then SIGKILL) and reaped when dropped.
pub struct Proc {
    pub child: Child,
    pub name: String,
}

impl Proc {
    pub fn spawn(name: &str, cmd: &mut Command) -> Proc {
        let child = cmd
            .stdin(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name}: {e}"));
        Proc {
            child,
            name: name.into(),
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// SIGINT, then wait up to `timeout` for the exit; SIGKILL after that.
    pub fn interrupt_and_wait(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        signal(self.pid(), libc::SIGINT);
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        None
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.interrupt_and_wait(Duration::from_secs(5));
        }
    }
}

pub fn signal(pid: u32, sig: i32) {
    // SAFETY: sending a signal to a pid this test started.
    unsafe { libc::kill(pid as i32, sig) };
}

/// Whether a process with this pid exists (zombies included).
pub fn process_exists(pid: u32) -> bool {
    // SAFETY: signal 0 only checks for existence.
    unsafe { libc::kill(pid as i32, 0) == 0 }
}

/// Runs a command to completion with a time limit, returning its output.
pub fn run(cmd: &mut Command, timeout: Duration) -> Output {
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawning command");
    let end = Instant::now() + timeout;
    loop {
        if let Ok(Some(_)) = child.try_wait() {
            return child.wait_with_output().expect("collecting output");
        }
        if Instant::now() > end {
            let _ = child.kill();
            let out = child.wait_with_output().expect("collecting output");
            panic!(
                "command {cmd:?} timed out after {timeout:?}; stderr: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// `srs ARGS --prefix PREFIX`: a CLI call against one test's pipeline.
pub fn srs(prefix: &str, args: &[&str]) -> Command {
    let mut c = Command::new(bin("srs"));
    c.args(args).args(["--prefix", prefix]);
    c
}

/// `srs up PIPELINE --prefix PREFIX EXTRA…` with its output discarded, stopped and reaped on drop.
pub fn launch(pipeline: &Path, prefix: &str, extra: &[&str]) -> Proc {
    launch_with(pipeline, prefix, extra, Stdio::null(), Stdio::null())
}

/// [`launch`] with the pipeline's output (the launcher's and every role's log) in `log`.
pub fn launch_logged(pipeline: &Path, prefix: &str, extra: &[&str], log: &Path) -> Proc {
    let out = std::fs::File::create(log).expect("creating the pipeline log");
    let err = out.try_clone().expect("duplicating the log handle");
    launch_with(pipeline, prefix, extra, out.into(), err.into())
}

fn launch_with(pipeline: &Path, prefix: &str, extra: &[&str], out: Stdio, err: Stdio) -> Proc {
    Proc::spawn(
        "srs up",
        Command::new(bin("srs"))
            .arg("up")
            .arg(pipeline)
            .args(["--prefix", prefix])
            .args(extra)
            .env("RUST_LOG", "info")
            .stdout(out)
            .stderr(err),
    )
}

/// The repository's `deploy/` directory.
pub fn deploy_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy")
        .canonicalize()
        .expect("deploy/ of the repository")
}

/// Writes `dir/<name>.toml`: the ILC straight-gait pipeline (sim at 4× real time, sensing,
/// ILC) that several tests start, and returns its path.
pub fn write_ilc_pipeline(dir: &Path, name: &str) -> PathBuf {
    PipelineBuilder::new(name)
        // Nothing steers the straight gait.
        .external(&["steering"])
        .role(sim_link("ilc-straight.toml").args(&["--speed", "4"]))
        .role(sensing_role())
        .role(ilc_role("ilc-straight.toml"))
        .write(dir)
}

/// The next message of a topic of a running pipeline, as JSON (`None` after 10 s without one).
pub fn try_last(prefix: &str, topic: &str) -> Option<serde_json::Value> {
    let out = run(
        &mut srs(
            prefix,
            &["echo", topic, "--json", "-n", "1", "--timeout", "10"],
        ),
        Duration::from_secs(30),
    );
    json_lines(&out).pop()
}

/// [`try_last`] that must succeed.
pub fn last(prefix: &str, topic: &str) -> serde_json::Value {
    try_last(prefix, topic).unwrap_or_else(|| panic!("no {topic} message"))
}

/// The value of `key=` on a log line, as a number.
pub fn field(line: &str, key: &str) -> Option<f64> {
    let at = line.find(&format!(" {key}="))? + key.len() + 2;
    let v: String = line[at..]
        .chars()
        .take_while(|c| c.is_ascii_digit() || *c == '.' || *c == '-')
        .collect();
    v.parse().ok()
}

/// The lines of a pipeline log (see [`launch_logged`]) from `role` that contain `message`.
pub fn log_lines(log: &Path, role: &str, message: &str) -> Vec<String> {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .filter(|l| l.trim_start().starts_with(&format!("{role} |")) && l.contains(message))
        .map(str::to_owned)
        .collect()
}

/// Lines of stdout parsed as JSON (non-JSON lines are skipped).
pub fn json_lines(out: &Output) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// What a prefix left: every file of it in /dev/shm and under /tmp/iceoryx2, and its run
/// directory if that still exists (every test's leftover check covers both).
pub fn leftover_files(prefix: &str) -> Vec<PathBuf> {
    let mut left = srs_runtime::prefix_files(prefix);
    let dir = run_dir(prefix);
    if std::fs::symlink_metadata(&dir).is_ok() {
        left.push(dir);
    }
    left
}

/// The run directory of a prefix (checkpoints, the supervisor's lock) under this test's
/// environment, as the runtime computes it.
pub fn run_dir(prefix: &str) -> PathBuf {
    srs_runtime::run_dir_path(prefix).expect("a valid test prefix")
}

/// A test's own prefix that must leave nothing: when the guard drops (declare it before the
/// test's [`Proc`]s, so it drops after them) no iceoryx2 file of the prefix and no run directory
/// may remain. After a panic it only removes what is left, so the next run starts clean.
pub struct PrefixGuard {
    pub prefix: String,
}

impl PrefixGuard {
    pub fn new(tag: &str) -> Self {
        Self {
            prefix: unique_prefix(tag),
        }
    }
}

impl Drop for PrefixGuard {
    fn drop(&mut self) {
        let left = leftover_files(&self.prefix);
        srs_runtime::cleanup_prefix(&self.prefix);
        if let Ok(Some(dir)) = srs_runtime::RunDir::open(&self.prefix) {
            dir.remove_files();
            let _ = dir.remove(srs_runtime::LOCK_FILE);
            let _ = dir.remove_if_empty();
        }
        if !std::thread::panicking() {
            assert!(left.is_empty(), "prefix {} left {left:?}", self.prefix);
        }
    }
}

/// `srs ps --json`; `None` while the supervisor is not up (yet).
pub fn try_ps(prefix: &str) -> Option<serde_json::Value> {
    let out = run(&mut srs(prefix, &["ps", "--json"]), Duration::from_secs(30));
    out.status
        .success()
        .then(|| serde_json::from_slice(&out.stdout).expect("ps --json is JSON"))
}

/// The pids of a pipeline's roles once every role is ready (`None` until then).
pub fn ready_pids(prefix: &str) -> Option<Vec<u32>> {
    let ps = try_ps(prefix)?;
    ps["roles"]
        .as_array()?
        .iter()
        .map(|r| {
            (r["state"] == "ready")
                .then(|| r["pid"].as_u64().map(|p| p as u32))
                .flatten()
        })
        .collect()
}

/// Polls `f` every 100 ms until it returns `Some` or the timeout passes.
pub fn wait_for<T>(timeout: Duration, f: impl FnMut() -> Option<T>) -> Option<T> {
    wait_every(Duration::from_millis(100), timeout, f)
}

/// Polls `f` every `period` until it returns `Some` or the timeout passes.
pub fn wait_every<T>(
    period: Duration,
    timeout: Duration,
    mut f: impl FnMut() -> Option<T>,
) -> Option<T> {
    let end = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        if Instant::now() > end {
            return None;
        }
        std::thread::sleep(period);
    }
}

/// The Python of the station's venv (`clients/python/venv.sh`: iceoryx2 and natnetsdk from PyPI,
/// the `srs_station` package from the checkout), created on first use. Test binaries run in
/// parallel, so the creation holds an flock on `target/venv.lock`.
pub fn venv_python() -> PathBuf {
    static PY: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    PY.get_or_init(|| {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .expect("workspace root")
            .to_owned();
        let script = repo.join("clients/python/venv.sh");
        let lock = repo.join("target/venv.lock");
        std::fs::create_dir_all(repo.join("target")).expect("creating target/");
        let out = Command::new("flock")
            .arg(&lock)
            .arg(&script)
            .output()
            .expect("running flock clients/python/venv.sh");
        assert!(
            out.status.success(),
            "{} failed: {}",
            script.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        let stdout = String::from_utf8_lossy(&out.stdout);
        let py = PathBuf::from(stdout.lines().last().unwrap_or("").trim());
        assert!(py.is_file(), "venv.sh printed no python: {stdout}");
        py
    })
    .clone()
}

/// The iceoryx2 prefix a `srs navigate` run printed in its banner (`… prefix nav_<pid>_, …`).
pub fn banner_prefix(text: &str) -> &str {
    text.split("prefix ")
        .nth(1)
        .and_then(|r| r.split([',', ' ']).next())
        .expect("prefix in the banner")
}

/// A new, owner-only directory `name` in the temp dir, created here: never one found there (a
/// planted symlink at the guessable name would have the test write where it points).
pub fn fresh_dir(name: &str) -> PathBuf {
    use std::os::unix::fs::DirBuilderExt;
    let dir = std::env::temp_dir().join(name);
    std::fs::DirBuilder::new()
        .mode(0o700)
        .create(&dir)
        .unwrap_or_else(|e| panic!("creating {}: {e}", dir.display()));
    dir
}
