//! The recorder on the sim pipeline (`srs up --record`, the recorder role): 5 s of every topic
//! into MCAP, read back with the mcap crate (telemetry, state and command present, no seq gap,
//! per topic as many messages as the publisher sent while the recorder was subscribed, the
//! srs.recorder metadata written at the stop, the srs.provenance record at the start), and a
//! second recorder (`srs-recorder` alone) SIGKILLed mid-run whose file still opens with the
//! messages of its closed chunks and its provenance. A full disk stops only the recorder.

use srs_e2e::*;
use srs_recorder::read::{FileInfo, inspect};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

fn recorder(prefix: &str, out: &Path) -> Proc {
    Proc::spawn(
        "srs-recorder",
        Command::new(bin("srs-recorder"))
            .args(["--prefix", prefix, "--out"])
            .arg(out)
            .args([
                "--meta",
                "pipeline=deploy/pipelines/sim.toml",
                "--meta",
                "note=e2e",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    )
}

fn read(path: &Path) -> (Vec<u8>, FileInfo) {
    let bytes = std::fs::read(path).unwrap();
    let info = inspect(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    (bytes, info)
}

#[test]
fn record_the_sim_pipeline_and_survive_a_kill() {
    let guard = PrefixGuard::new("record");
    let prefix = guard.prefix.as_str();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let pipeline = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/pipelines/sim.toml");
    let clean = dir.join("clean.mcap");
    let killed = dir.join("killed.mcap");
    let clean_arg = clean.display().to_string();
    let mut up = launch(&pipeline, prefix, &["--record", &clean_arg]);
    assert!(
        wait_for(Duration::from_secs(30), || ready_pids(prefix)
            .filter(|p| p.len() == 4))
        .is_some(),
        "the sim pipeline and its recorder never became ready"
    );
    // A recording is never replaced.
    let again = run(
        Command::new(bin("srs")).arg("up").arg(&pipeline).args([
            "--prefix",
            "e2e_unused_",
            "--record",
            &clean_arg,
        ]),
        Duration::from_secs(30),
    );
    assert_eq!(again.status.code(), Some(2), "{again:?}");
    let mut victim = recorder(prefix, &killed);
    std::thread::sleep(Duration::from_secs(5));
    signal(victim.pid(), libc::SIGKILL);
    let _ = victim.child.wait();
    // The recorder role started first and stops last: each role's last heartbeat (state
    // stopping) says how many messages it sent in all, and the recorder is still there.
    let status = up.interrupt_and_wait(Duration::from_secs(20));
    assert!(status.is_some_and(|s| s.success()), "srs up: {status:?}");
    srs_runtime::cleanup_dead_nodes(prefix);

    let mode = std::fs::metadata(&clean).unwrap().permissions().mode();
    assert_eq!(mode & 0o777, 0o600, "{mode:o}");
    let (bytes, info) = read(&clean);
    assert!(
        info.complete && info.stopped.is_none(),
        "{:?}",
        info.stopped
    );
    let meta = info.recorder().expect("the srs.recorder metadata record");
    for topic in ["telemetry", "state", "command"] {
        let service = format!("srs/0/{topic}");
        let ch = &info.channels[&service];
        assert!(ch.stats.messages > 0, "{service}: no message");
        assert_eq!(
            (ch.stats.gaps, ch.stats.lost),
            (0, 0),
            "{service}: {:?}",
            ch.stats
        );
        assert_eq!(meta[&format!("{service}.gaps")], "0");
        assert_eq!(
            meta[&format!("{service}.messages")],
            ch.stats.messages.to_string()
        );
        assert_eq!(
            ch.type_name,
            srs_recorder::type_name(topic.parse().unwrap())
        );
    }
    // telemetry at its rate over about five seconds
    let tel = info.channels["srs/0/telemetry"].stats.messages;
    assert!(info.duration_s() > 4.0, "{}", info.duration_s());
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let total: u64 = info.channels.values().map(|c| c.stats.messages).sum();
    assert_eq!(summary.stats.unwrap().message_count, total);

    publishers_counts_match(&bytes, &info);
    let prov = &info.metadata[srs_recorder::provenance::PROVENANCE_METADATA];
    assert_eq!(prov["pipeline_name"], "sim");
    assert_eq!(prov["run"], "srs up");
    assert!(prov["scenario"].ends_with("ilc-straight.toml"), "{prov:?}");
    for k in [
        "pipeline",
        "pipeline_hash",
        "scenario_hash",
        "git_revision",
        "srs_version",
        "host",
        "start_time",
        "file",
    ] {
        assert!(!prov[k].is_empty(), "{k}: {prov:?}");
    }

    let (_, cut) = read(&killed);
    assert_eq!(
        cut.metadata[srs_recorder::provenance::PROVENANCE_METADATA]["note"],
        "e2e",
        "the cut file keeps its provenance"
    );
    assert!(!cut.complete, "a killed recorder wrote no footer");
    let (at, why) = cut.stopped.clone().expect("the file stops short");
    let kept = cut
        .channels
        .get("srs/0/telemetry")
        .map_or(0, |c| c.stats.messages);
    assert!(
        kept > tel / 4,
        "the killed file keeps {kept} of about {tel} telemetry samples (stopped at {at}: {why})"
    );

    // `srs info` on both: counts, rates and gaps, and where the cut file stops
    let info_of = |f: &Path| {
        let out = run(
            Command::new(bin("srs")).arg("info").arg(f),
            Duration::from_secs(30),
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let text = info_of(&clean);
    assert!(
        text.contains("complete") && text.contains("(gaps from the recorder)"),
        "{text}"
    );
    assert!(text.contains("provenance pipeline_name  sim"), "{text}");
    let line = text
        .lines()
        .find(|l| l.starts_with("srs/0/telemetry "))
        .expect(&text);
    assert!(line.contains(&format!(" {tel} ")), "{line}");
    let text = info_of(&killed);
    assert!(text.contains("provenance note           e2e"), "{text}");
    assert!(
        text.contains("NOT finished") && text.contains(&format!("stopped   at byte {at} ")),
        "{text}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Per topic, the recorder has every message its publisher sent from the recorder's first one
/// on: no seq gap, and (the recorder subscribes once it discovers a service, so it starts a
/// little after the publisher) count = last seq - first seq + 1. That the last seq is the
/// publisher's last message comes from the role's final heartbeat (state stopping): its
/// `msgs_out` counts every message the process sent before it, heartbeats included, so the
/// role's topics' last seqs sum to `msgs_out` minus its earlier heartbeats.
fn publishers_counts_match(bytes: &[u8], info: &FileInfo) {
    use srs_msgs::{Heartbeat, Message, RoleState};
    let mut last_hb: std::collections::BTreeMap<String, Heartbeat> = Default::default();
    let mut seqs: std::collections::BTreeMap<String, (u64, u64)> = Default::default();
    for m in mcap::MessageStream::new(bytes).unwrap() {
        let m = m.unwrap();
        let seq = u64::from(m.sequence);
        let body = &m.data[4..];
        if m.channel.topic == "srs/heartbeat" {
            assert_eq!(body.len(), size_of::<Heartbeat>());
            let mut hb = Heartbeat::zeroed();
            // SAFETY: a Heartbeat is plain integers and byte arrays (every bit pattern is one),
            // and `body` holds exactly its size.
            unsafe {
                std::ptr::copy_nonoverlapping(
                    body.as_ptr(),
                    (&mut hb as *mut Heartbeat).cast::<u8>(),
                    body.len(),
                )
            };
            last_hb.insert(hb.role.as_str().to_owned(), hb);
        } else {
            let e = seqs.entry(m.channel.topic.clone()).or_insert((seq, seq));
            e.1 = seq;
        }
    }
    for (role, topics) in [
        ("link", &["telemetry", "mocap"][..]),
        ("sensing", &["state"]),
        ("controller", &["command"]),
    ] {
        let hb = &last_hb[role];
        assert_eq!(hb.state(), Some(RoleState::Stopping), "{role}: {hb:?}");
        let sent = hb.msgs_out - (hb.header.seq - 1);
        let mut last_sum = 0;
        for t in topics {
            let service = format!("srs/0/{t}");
            let (first, last) = seqs[&service];
            let ch = &info.channels[&service];
            assert_eq!(ch.stats.gaps, 0, "{service}");
            assert_eq!(
                ch.stats.messages,
                last - first + 1,
                "{service}: from seq {first} to {last}"
            );
            last_sum += last;
        }
        assert_eq!(
            last_sum, sent,
            "{role}: the last seqs of {topics:?} against the {sent} messages its final \
             heartbeat counts"
        );
    }
}

/// A pipeline that includes the recorder role itself, on a disk that fills: once the recorder
/// runs, the test lowers its file size limit (prlimit(2) on its pid: RLIMIT_FSIZE at a few KiB
/// past what it wrote; the recorder ignores SIGXFSZ, so the write that crosses the limit fails
/// with EFBIG, as on a full disk). No root or mount is needed, which CI may lack, and the limit
/// is the recorder's alone (under it from the start, iceoryx2 could not size its shared memory).
/// The recorder exits with an error naming the file; the file opens with its closed chunks and
/// its provenance; the restarted recorder writes `run.1.mcap` beside it without touching it;
/// the pipeline runs on.
#[test]
fn a_full_disk_stops_only_the_recorder() {
    let guard = PrefixGuard::new("recfull");
    let prefix = guard.prefix.as_str();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("run.mcap");
    let log = dir.join("up.log");
    let deploy = deploy_dir();
    let sim = std::fs::read_to_string(deploy.join("pipelines/sim.toml"))
        .unwrap()
        .replace("{pipeline_dir}/..", &deploy.display().to_string())
        .replace("\"../config/", &format!("\"{}/config/", deploy.display()));
    let recorder_role = format!(
        r#"
[[role]]
name = "recorder"
implementation = "mcap"
binary = "srs-recorder"
args = ["--out", "{}", "--if-exists", "next", "--meta", "note=full disk"]
restart = "transient"
optional = true
publishes = []
subscribes = []
taps = ["telemetry", "mocap", "state", "command"]
"#,
        file.display()
    );
    let pipeline = dir.join("sim-recorded.toml");
    std::fs::write(&pipeline, format!("{sim}{recorder_role}")).unwrap();
    let mut up = launch_logged(&pipeline, prefix, &[], &log);
    let pid = wait_for(Duration::from_secs(30), || {
        let ps = try_ps(prefix)?;
        let roles = ps["roles"].as_array()?;
        let all_ready = roles.len() == 4 && roles.iter().all(|r| r["state"] == "ready");
        let rec = roles.iter().find(|r| r["role"] == "recorder")?;
        all_ready.then(|| rec["pid"].as_u64()).flatten()
    })
    .expect("the pipeline and its recorder never became ready");
    // Something written (the provenance, a chunk), then a limit a little past it.
    std::thread::sleep(Duration::from_millis(1500));
    let limit = std::fs::metadata(&file).unwrap().len() + 8 * 1024;
    let lim = libc::rlimit {
        rlim_cur: limit,
        rlim_max: limit,
    };
    // SAFETY: prlimit(2) on a process this test started, with a limit we own.
    let rc = unsafe {
        libc::prlimit(
            pid as libc::pid_t,
            libc::RLIMIT_FSIZE,
            &lim,
            std::ptr::null_mut(),
        )
    };
    assert_eq!(rc, 0, "prlimit: {}", std::io::Error::last_os_error());
    let named = format!("recording to {}", file.display());
    let text = wait_for(Duration::from_secs(60), || {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        (text.contains(&named) && text.contains("File too large (os error 27)")).then_some(text)
    })
    .unwrap_or_else(|| {
        panic!(
            "no error naming {} in the log:\n{}",
            file.display(),
            std::fs::read_to_string(&log).unwrap_or_default()
        )
    });
    assert!(
        text.contains("the recording stopped after its last good chunk"),
        "{text}"
    );
    let size = std::fs::metadata(&file).unwrap().len();
    assert!(size <= limit, "{size} > {limit}");

    // The pipeline runs on: the sim still publishes, and `srs up` still runs.
    let seq = |v: serde_json::Value| v["header"]["seq"].as_u64().unwrap();
    let before = seq(last(prefix, "telemetry"));
    std::thread::sleep(Duration::from_secs(1));
    assert!(seq(last(prefix, "state")) > 0);
    assert!(seq(last(prefix, "telemetry")) > before);
    assert!(up.child.try_wait().unwrap().is_none(), "srs up stopped");
    // The restarted recorder writes beside the full file, never over it.
    let next = dir.join("run.1.mcap");
    assert!(
        wait_for(Duration::from_secs(30), || next.exists().then_some(())).is_some(),
        "no run.1.mcap"
    );
    up.interrupt_and_wait(Duration::from_secs(20));
    srs_runtime::cleanup_dead_nodes(prefix);

    let (bytes, info) = read(&file);
    assert_eq!(
        bytes.len() as u64,
        size,
        "run.mcap changed after the failure"
    );
    assert!(!info.complete);
    let tel = info.channels["srs/0/telemetry"].stats.messages;
    assert!(tel > 10, "{tel} telemetry samples kept");
    let prov = &info.metadata[srs_recorder::provenance::PROVENANCE_METADATA];
    assert_eq!(prov["note"], "full disk", "{prov:?}");
    let (_, again) = read(&next);
    assert_eq!(
        again.metadata[srs_recorder::provenance::PROVENANCE_METADATA]["continues"],
        file.display().to_string()
    );
    let shown = run(
        Command::new(bin("srs")).arg("info").arg(&file),
        Duration::from_secs(30),
    );
    assert!(shown.status.success());
    let shown = String::from_utf8(shown.stdout).unwrap();
    assert!(
        shown.contains("NOT finished") && shown.contains("stopped   at byte"),
        "{shown}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A real full disk: `srs up --record` into a 128 KiB tmpfs (a private mount namespace, as
/// tests/navigate.rs's full-disk run: root and mount are needed, and the test fails without
/// them rather than pass). The recorder fails with ENOSPC naming the file, its restarts find no
/// room for a header (and leave no file), it is given up as an optional role, and the pipeline
/// runs on without a safe state; the file keeps its closed chunks.
#[test]
fn a_full_tmpfs_gives_the_recorder_up_and_the_pipeline_runs_on() {
    for tool in ["unshare", "mount", "cp"] {
        assert!(
            ["/usr/bin", "/bin", "/usr/sbin", "/sbin"]
                .iter()
                .any(|d| Path::new(d).join(tool).exists()),
            "{tool} is needed for the full-disk test"
        );
    }
    let guard = PrefixGuard::new("rectmpfs");
    let prefix = guard.prefix.as_str();
    let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(prefix);
    let (out, copy) = (base.join("out"), base.join("copy"));
    std::fs::create_dir_all(&out).unwrap();
    std::fs::create_dir_all(&copy).unwrap();
    let log = base.join("up.log");
    let script = r#"
        set -u
        mount -t tmpfs -o size=128k tmpfs "$OUT" || exit 90
        "$@" &
        pid=$!
        sleep 12
        kill -INT $pid
        wait $pid
        rc=$?
        cp -a "$OUT/." "$COPY/"
        exit $rc
    "#;
    let file = out.join("run.mcap");
    let pipeline = deploy_dir().join("pipelines/sim.toml");
    let log_out = std::fs::File::create(&log).unwrap();
    let log_err = log_out.try_clone().unwrap();
    let mut sh = Proc::spawn(
        "sh (srs up --record on a tmpfs)",
        Command::new("unshare")
            .env("OUT", &out)
            .env("COPY", &copy)
            .env("RUST_LOG", "info")
            .args(["-m", "--propagation", "private", "sh", "-c", script, "sh"])
            .arg(bin("srs"))
            .arg("up")
            .arg(&pipeline)
            .args(["--prefix", prefix, "--record"])
            .arg(&file)
            .stdout(log_out)
            .stderr(log_err),
    );
    // While the disk is full and the recorder given up, the sim still publishes.
    let text = wait_for(Duration::from_secs(60), || {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        text.contains("optional: the pipeline runs on")
            .then_some(text)
    })
    .unwrap_or_else(|| panic!("{}", std::fs::read_to_string(&log).unwrap_or_default()));
    assert!(
        text.contains(&format!("recording to {}", file.display()))
            && text.contains("No space left on device"),
        "{text}"
    );
    let seq = |v: serde_json::Value| v["header"]["seq"].as_u64().unwrap();
    let before = seq(last(prefix, "telemetry"));
    std::thread::sleep(Duration::from_millis(500));
    assert!(seq(last(prefix, "telemetry")) > before);
    let status = sh.child.wait().unwrap();
    assert!(status.success(), "srs up: {status:?}");
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(!text.contains("safe state"), "{text}");
    let (_, info) = read(&copy.join("run.mcap"));
    assert!(!info.complete);
    assert!(info.channels["srs/0/telemetry"].stats.messages > 10);
    assert!(
        info.metadata
            .contains_key(srs_recorder::provenance::PROVENANCE_METADATA)
    );
    assert!(
        !copy.join("run.1.mcap").exists(),
        "an empty restart file was left"
    );
    std::fs::remove_dir_all(&base).ok();
}
