//! The recorder on the sim pipeline: 5 s of every topic into MCAP, read back with the mcap crate
//! (telemetry, state and command present, no seq gap, the srs.recorder metadata written on
//! SIGINT), and a second recorder SIGKILLed mid-run whose file still opens with the messages of
//! its closed chunks.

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
    let mut up = launch(&pipeline, prefix, &[]);
    assert!(
        wait_for(Duration::from_secs(30), || ready_pids(prefix)
            .filter(|p| p.len() == 3))
        .is_some(),
        "the sim pipeline never became ready"
    );

    let clean = dir.join("clean.mcap");
    let killed = dir.join("killed.mcap");
    let mut rec = recorder(prefix, &clean);
    let mut victim = recorder(prefix, &killed);
    std::thread::sleep(Duration::from_secs(5));
    signal(victim.pid(), libc::SIGKILL);
    let _ = victim.child.wait();
    let status = rec.interrupt_and_wait(Duration::from_secs(10));
    assert!(status.is_some_and(|s| s.success()), "recorder: {status:?}");
    up.interrupt_and_wait(Duration::from_secs(20));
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

    let (_, cut) = read(&killed);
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
    let line = text
        .lines()
        .find(|l| l.starts_with("srs/0/telemetry "))
        .expect(&text);
    assert!(line.contains(&format!(" {tel} ")), "{line}");
    let text = info_of(&killed);
    assert!(
        text.contains("NOT finished") && text.contains(&format!("stopped   at byte {at} ")),
        "{text}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
