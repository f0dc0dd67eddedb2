//! `srs replay` on a recording of the sim pipeline on the recorded clock (`--clock source`):
//! into a fresh prefix, where `srs echo` shows the recorded samples; through a live sensing
//! (`--replace sensing --speed 0 --diff`), which diffs to zero, and to non-zero with another
//! sensing config; refused in a prefix where a live producer of a recorded topic runs; and a cut
//! file and a file with one channel of an unknown layout version, named and replayed as far as
//! they go.
//!
//! The recording holds every input the recorded sensing saw: sensing and the recorder start
//! first, the sim (at 0.1 × real time, so neither the debug-built recorder nor sensing falls
//! behind) once the recorder taps telemetry and mocap.

use iceoryx2::prelude::*;
use srs_e2e::*;
use srs_msgs::{Message, MocapFrame, SnakeState, Telemetry};
use srs_recorder::replay::{Recording, open};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

/// Subscribers of a service of the prefix now.
fn subscribers<M: Message>(prefix: &str) -> usize {
    let node = srs_runtime::open_node(prefix, "e2e-probe").unwrap();
    srs_runtime::open_pubsub::<M>(&node, 0)
        .unwrap()
        .dynamic_config()
        .number_of_subscribers()
}

fn quiet(cmd: &mut Command) -> &mut Command {
    cmd.stdout(Stdio::null()).stderr(Stdio::null())
}

fn text(o: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Records sensing, the sim and the ILC on the recorded clock into `out`.
fn record(dir: &Path, prefix: &str, out: &Path) {
    let common = ["--prefix", prefix, "--clock", "source"];
    let mut sensing = Proc::spawn(
        "srs-sensing",
        quiet(
            Command::new(bin("srs-sensing"))
                .args(common)
                .arg("--config")
                .arg(deploy_file("config/sensing.toml")),
        ),
    );
    let mut recorder = Proc::spawn(
        "srs-recorder",
        quiet(
            Command::new(bin("srs-recorder"))
                .args(["--prefix", prefix, "--out"])
                .arg(out),
        ),
    );
    // sensing's and the recorder's taps on telemetry and mocap, and the recorder's on state
    let tapped = || {
        (subscribers::<Telemetry>(prefix) >= 2
            && subscribers::<MocapFrame>(prefix) >= 2
            && subscribers::<SnakeState>(prefix) >= 1)
            .then_some(())
    };
    assert!(
        wait_for(Duration::from_secs(20), tapped).is_some(),
        "the recorder never tapped telemetry, mocap and state"
    );
    let pipeline = PipelineBuilder::new("replay-rec")
        .external(&["steering", "state"])
        .role(sim_link("ilc-straight.toml").args(&["--speed", "0.1"]))
        .role(
            RoleBuilder::new("controller", "srs-ilc")
                .implementation("ilc")
                .config(&deploy_file("config/ilc-straight.toml"))
                .depends_on(&["link"])
                .publishes(&["command"])
                .subscribes(&["state", "steering", "command"]),
        )
        .write(dir);
    let mut up = launch(&pipeline, prefix, &["--clock", "source"]);
    std::thread::sleep(Duration::from_secs(5));
    up.interrupt_and_wait(Duration::from_secs(20));
    sensing.interrupt_and_wait(Duration::from_secs(10));
    let status = recorder.interrupt_and_wait(Duration::from_secs(10));
    assert!(status.is_some_and(|s| s.success()), "recorder: {status:?}");
    // no supervisor ran sensing and the recorder: the last one out leaves the management segment
    srs_runtime::cleanup_prefix(prefix);
}

/// Equal JSON, numbers to the last digit `srs echo`'s text keeps (serde_json reads floats back
/// within an ulp or so).
fn close(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    use serde_json::Value as V;
    match (a, b) {
        (V::Number(x), V::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            (x - y).abs() <= 1e-12 * x.abs().max(y.abs())
        }
        (V::Array(x), V::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(x, y)| close(x, y))
        }
        (V::Object(x), V::Object(y)) => {
            x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| close(v, w)))
        }
        _ => a == b,
    }
}

fn replay(args: &[&str]) -> Output {
    run(
        Command::new(bin("srs")).arg("replay").args(args),
        Duration::from_secs(120),
    )
}

/// `srs replay FILE --prefix P --replace sensing --pipeline PIPELINE --speed 0 --diff EXTRA…`.
fn through_sensing(file: &str, prefix: &str, pipeline: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        file,
        "--prefix",
        prefix,
        "--replace",
        "sensing",
        "--pipeline",
    ];
    args.push(pipeline.to_str().unwrap());
    args.extend(["--speed", "0", "--diff"]);
    args.extend(extra);
    replay(&args)
}

fn sensing_pipeline(dir: &Path, name: &str, config: &str) -> PathBuf {
    PipelineBuilder::new(name)
        .external(&["telemetry", "mocap"])
        .role(
            RoleBuilder::new("sensing", "srs-sensing")
                .config(config)
                .publishes(&["state"])
                .subscribes(&["telemetry", "mocap"]),
        )
        .write(dir)
}

/// The file with its state channel declared as layout version 9 (a newer station's).
fn with_unknown_version(rec: &Recording, out: &Path) {
    let mut w = mcap::WriteOptions::new()
        .create(std::io::BufWriter::new(std::fs::File::create(out).unwrap()))
        .unwrap();
    let schema = w.add_schema("srs_msgs/msg/X", "ros2msg", b"").unwrap();
    let mut ids = std::collections::BTreeMap::new();
    for t in rec.tracks.values() {
        let service = t.name.service_name();
        let ty = srs_recorder::type_name(t.name.topic);
        let (ty, v) = if t.name.topic == srs_msgs::Topic::State {
            ("srs::SnakeState/v9".to_owned(), "9".to_owned())
        } else {
            (ty.to_owned(), srs_recorder::layout_version(ty))
        };
        let meta = [("type_name", ty), ("layout_version", v)]
            .into_iter()
            .map(|(k, v)| (k.to_owned(), v))
            .collect();
        ids.insert(
            service.clone(),
            w.add_channel(schema, &service, "cdr", &meta).unwrap(),
        );
    }
    for s in &rec.samples {
        let mut data = vec![0, 1, 0, 0];
        data.extend(&s.bytes);
        let h = mcap::records::MessageHeader {
            channel_id: ids[&s.name.service_name()],
            sequence: 0,
            log_time: s.log_ns,
            publish_time: s.publish_ns,
        };
        w.write_to_known_channel(&h, &data).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn replay_echo_replace_diff_refuse_and_bad_files() {
    let rec_guard = PrefixGuard::new("replay_rec");
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(&rec_guard.prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("run.mcap");
    record(&dir, &rec_guard.prefix, &file);
    let bytes = std::fs::read(&file).unwrap();
    let rec = open(&bytes).unwrap();
    assert!(rec.problems.is_empty() && rec.stopped.is_none(), "{rec:?}");
    let info = srs_recorder::read::inspect(&bytes).unwrap();
    for t in ["telemetry", "mocap", "state"] {
        let c = &info.channels[&format!("srs/0/{t}")];
        assert!(c.stats.messages >= 10, "{t}: {:?}", c.stats);
        assert_eq!((c.stats.gaps, c.stats.lost), (0, 0), "{t}: {:?}", c.stats);
    }
    // ... from the first sample of each (a missed first one is no gap)
    for t in [
        srs_msgs::Topic::Telemetry,
        srs_msgs::Topic::Mocap,
        srs_msgs::Topic::State,
    ] {
        let first = rec.samples.iter().find(|s| s.name.topic == t).unwrap();
        assert_eq!(srs_recorder::replay::seq_of(t, &first.bytes), 1, "{t}");
    }
    let f = file.to_str().unwrap();

    // (a) into a fresh prefix: `srs echo` shows a recorded telemetry sample, header and all
    {
        let guard = PrefixGuard::new("replay_a");
        let p = guard.prefix.as_str();
        let mut r = Proc::spawn(
            "srs replay",
            quiet(Command::new(bin("srs")).args(["replay", f, "--prefix", p, "--loop"])),
        );
        let echoed = wait_for(Duration::from_secs(30), || {
            let o = run(
                &mut srs(p, &["echo", "telemetry", "--json", "--count", "1"]),
                Duration::from_secs(30),
            );
            o.status.success().then(|| json_lines(&o))
        })
        .expect("srs echo on the replayed prefix");
        let got = &echoed[0];
        let recorded: Vec<serde_json::Value> = rec
            .samples
            .iter()
            .filter(|s| s.name.topic == srs_msgs::Topic::Telemetry)
            .map(|s| {
                let mut t = Telemetry::zeroed();
                // SAFETY: the recorded bytes are exactly a Telemetry (checked by `open`).
                unsafe {
                    std::ptr::copy_nonoverlapping(
                        s.bytes.as_ptr(),
                        (&mut t as *mut Telemetry).cast::<u8>(),
                        size_of::<Telemetry>(),
                    )
                };
                t.to_json()
            })
            .collect();
        // the first pass numbers as recorded, later ones on upward: compare all but seq
        let mut strip = |mut v: serde_json::Value| {
            v["header"]["seq"] = serde_json::Value::Null;
            v
        };
        let got = strip(got.clone());
        let same_stamp: Vec<serde_json::Value> = recorded
            .into_iter()
            .map(&mut strip)
            .filter(|v| v["header"]["stamp_ns"] == got["header"]["stamp_ns"])
            .collect();
        assert!(
            same_stamp.len() == 1 && close(&same_stamp[0], &got),
            "the echoed sample {got} is not the recorded one: {same_stamp:?}"
        );

        // (c) refused while a live producer (this replay) publishes the same topics
        let o = replay(&[f, "--prefix", p, "--speed", "0"]);
        assert_eq!(o.status.code(), Some(4), "{}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("refused: srs/0/") && err.contains(&format!("prefix {p:?}")),
            "{err}"
        );
        let status = r.interrupt_and_wait(Duration::from_secs(10));
        assert_eq!(status.and_then(|s| s.code()), Some(130), "replay --loop");
    }

    // (b) through a live sensing in lockstep: zero diff; another config: a diff, exit 1
    {
        let guard = PrefixGuard::new("replay_b");
        let p = guard.prefix.as_str();
        let same = sensing_pipeline(&dir, "sensing-same", &deploy_file("config/sensing.toml"));
        let out = dir.join("diff");
        let o = through_sensing(f, p, &same, &["--out", out.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
        let table = String::from_utf8_lossy(&o.stdout);
        assert!(table.contains("none (identical)"), "{table}");
        let json = out.join("replay-diff.json");
        let mode = std::fs::metadata(&json).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600, "{mode:o}");
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        let state = &v["topics"][0];
        assert_eq!(state["service"], "srs/0/state");
        assert!(state["first"].is_null(), "{v}");
        assert_eq!(state["live"], state["recorded"]);

        // a sensing already running there (on the recorded clock) is the replaced role itself
        let mut running = Proc::spawn(
            "srs-sensing",
            quiet(
                Command::new(bin("srs-sensing"))
                    .args(["--prefix", p, "--clock", "source", "--config"])
                    .arg(deploy_file("config/sensing.toml")),
            ),
        );
        let up = || {
            let node = srs_runtime::open_node(p, "e2e-probe").unwrap();
            let s = srs_runtime::open_pubsub::<SnakeState>(&node, 0).unwrap();
            (s.dynamic_config().number_of_publishers() > 0).then_some(())
        };
        assert!(
            wait_for(Duration::from_secs(20), up).is_some(),
            "sensing never came up"
        );
        let o = through_sensing(f, p, &same, &[]);
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("already ran in the prefix"), "{err}");
        running.interrupt_and_wait(Duration::from_secs(10));

        let cfg = dir.join("other-window.toml");
        std::fs::write(&cfg, "default_window = 0.3\n").unwrap();
        let other = sensing_pipeline(&dir, "sensing-other", cfg.to_str().unwrap());
        let o = through_sensing(f, p, &other, &[]);
        assert_eq!(o.status.code(), Some(1), "{}", text(&o));
        let table = String::from_utf8_lossy(&o.stdout);
        assert!(
            table.contains("max |Δ|") && !table.contains("none (identical)"),
            "{table}"
        );
    }

    // (d) a cut file replays up to its last complete record; an unknown layout version on one
    // channel is named with its offset, and the other channels replay
    {
        let guard = PrefixGuard::new("replay_d");
        let p = guard.prefix.as_str();
        let cut = dir.join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() * 3 / 5]).unwrap();
        let o = replay(&[cut.to_str().unwrap(), "--prefix", p, "--speed", "0"]);
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("readable up to byte "), "{err}");
        let sent = |err: &str| -> u64 {
            let at = err.find(" samples sent").expect(err);
            err[..at].rsplit(' ').next().unwrap().parse().unwrap()
        };
        let all = open(&bytes).unwrap();
        let n = sent(&err);
        assert!(n > 0 && (n as usize) < all.samples.len(), "{n}: {err}");

        let newer = dir.join("newer.mcap");
        with_unknown_version(&rec, &newer);
        let o = replay(&[newer.to_str().unwrap(), "--prefix", p, "--speed", "0"]);
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        let line = err
            .lines()
            .find(|l| l.contains("skipped: channel") && l.contains("(srs/0/state)"))
            .unwrap_or_else(|| panic!("{err}"));
        assert!(
            line.contains("at byte ") && line.contains("layout version 9"),
            "{line}"
        );
        let states = rec
            .samples
            .iter()
            .filter(|s| s.name.topic == srs_msgs::Topic::State)
            .count();
        let others = rec
            .samples
            .iter()
            .filter(|s| {
                !matches!(
                    s.name.topic,
                    srs_msgs::Topic::State | srs_msgs::Topic::Heartbeat
                )
            })
            .count();
        assert!(states > 0);
        assert_eq!(sent(&err) as usize, others, "{err}");
    }
    drop(rec_guard);
    std::fs::remove_dir_all(&dir).ok();
}
