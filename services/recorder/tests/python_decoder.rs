//! Interoperability against decoders this project did not write: a file with one sample of every
//! payload, each primitive element set to a distinct value, is decoded by PyPI `mcap` +
//! `mcap-ros2-support` (tests/decode.py), and every decoded field must equal the value at that
//! place in the Rust struct.
//!
//! Needs a Python with those packages: `$SRS_PYTHON`, else the test makes a virtual environment
//! under the target directory from `python3` and PyPI (pinned versions, once).

use serde_json::{Value, json};
use srs_msgs::{
    GaitCommand, Heartbeat, MocapFrame, Path, PlanRequest, SnakeState, Steering, Telemetry, Topic,
    World,
};
use srs_recorder::Recorder;
use srs_recorder::schema::{Prim, Ty, def_of};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;

/// The PyPI packages of the check, pinned so a new release cannot change what it proves.
const PACKAGES: [&str; 3] = [
    "mcap==1.6.0",
    "mcap-ros2-support==0.6.0",
    "zstandard==0.26.0",
];

/// A Python with the decoders: `$SRS_PYTHON`, else a virtual environment under the target
/// directory, made on first use from the machine's `python3` and PyPI. Failing to make one fails
/// the test, naming the step: the check is never skipped.
fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("SRS_PYTHON") {
        return p.into();
    }
    let venv = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("pyenv");
    let py = venv.join("bin/python");
    let ready = |py: &PathBuf| {
        Command::new(py)
            .args(["-c", "import mcap, mcap_ros2, zstandard"])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if ready(&py) {
        return py;
    }
    let run = |cmd: &mut Command, what: &str| {
        let out = cmd
            .output()
            .unwrap_or_else(|e| panic!("{what}: cannot run: {e}"));
        assert!(
            out.status.success(),
            "{what} failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    run(
        Command::new("python3").args(["-m", "venv"]).arg(&venv),
        "python3 -m venv (set SRS_PYTHON to a Python with mcap and mcap-ros2-support instead)",
    );
    run(
        Command::new(&py)
            .args([
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
            ])
            .args(PACKAGES),
        "pip install of the PyPI decoders",
    );
    assert!(
        ready(&py),
        "{} cannot import the decoders after installing them",
        py.display()
    );
    py
}

/// A sample of `topic` whose primitive elements hold distinct values, and those values by path.
fn sample(topic: Topic, k: &mut u64) -> (Vec<u8>, BTreeMap<String, Vec<Value>>) {
    let def = def_of(topic);
    let mut bytes = vec![0u8; def.cdr_size()];
    let mut want = BTreeMap::new();
    for (path, off, ty) in def.leaves() {
        let (prim, n) = match ty {
            Ty::Prim(p) => (p, 1),
            Ty::Array(p, n) => (p, n),
            _ => unreachable!(),
        };
        let mut values = Vec::new();
        for i in 0..n {
            *k += 1;
            let at = off + i * prim.size();
            let dst = &mut bytes[at..at + prim.size()];
            let v = match prim {
                Prim::U8 => {
                    dst.copy_from_slice(&[(*k % 251) as u8]);
                    json!(*k % 251)
                }
                Prim::U16 => {
                    dst.copy_from_slice(&(*k as u16).to_le_bytes());
                    json!(*k as u16)
                }
                Prim::U32 => {
                    dst.copy_from_slice(&(*k as u32 + 70_000).to_le_bytes());
                    json!(*k as u32 + 70_000)
                }
                Prim::U64 => {
                    dst.copy_from_slice(&(*k * 1_000_000_007).to_le_bytes());
                    json!(*k * 1_000_000_007)
                }
                // No payload has a signed integer field yet; negative values when one does.
                Prim::I8 | Prim::I16 | Prim::I32 | Prim::I64 => {
                    let v = -(*k as i64 % 100);
                    dst.copy_from_slice(&v.to_le_bytes()[..prim.size()]);
                    json!(v)
                }
                Prim::F32 => {
                    dst.copy_from_slice(&(*k as f32 + 0.5).to_le_bytes());
                    json!(*k as f64 + 0.5)
                }
                Prim::F64 => {
                    dst.copy_from_slice(&(-(*k as f64) - 0.25).to_le_bytes());
                    json!(-(*k as f64) - 0.25)
                }
            };
            values.push(v);
        }
        want.insert(path, values);
    }
    (bytes, want)
}

/// The struct a sample's bytes are.
fn cast<T: Copy>(bytes: &[u8]) -> T {
    assert_eq!(bytes.len(), size_of::<T>());
    // SAFETY: the payloads are #[repr(C)] integers, floats and arrays of them: any bits are valid.
    unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) }
}

fn num(v: &Value) -> f64 {
    v.as_f64().expect("a number")
}

#[test]
fn pypi_mcap_ros2_decodes_every_field_as_the_rust_struct_holds_it() {
    let python = python();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let file = dir.join(format!("decode-{}.mcap", std::process::id()));
    let mut rec = Recorder::new(std::fs::File::create(&file).unwrap()).unwrap();
    let mut k = 0;
    let mut samples = BTreeMap::new();
    for topic in Topic::ALL {
        let (bytes, want) = sample(topic, &mut k);
        let service = topic.service_name(3);
        rec.record(&service, &bytes, 1, 1, 1).unwrap();
        samples.insert(service, (topic, bytes, want));
    }
    rec.finish().unwrap();

    let out = Command::new(&python)
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/decode.py"))
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got: BTreeMap<String, BTreeMap<String, Vec<Value>>> =
        serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(got.len(), Topic::ALL.len());
    for (service, (topic, bytes, want)) in &samples {
        let got = &got[service];
        assert_eq!(got, want, "{service}: decoded fields differ");
        // and a hand check of named fields against the Rust structs
        let g = |path: &str| got[path].iter().map(num).collect::<Vec<f64>>();
        match topic {
            Topic::Telemetry => {
                let t: Telemetry = cast(bytes);
                assert_eq!(g("header.seq"), [t.header.seq as f64]);
                assert_eq!(g("header.snake"), [t.header.snake as f64]);
                assert_eq!(g("angle"), t.angle);
                assert_eq!(g("raw"), t.raw.map(f64::from));
                assert_eq!(g("duty_b"), t.duty_b.map(f64::from));
                assert_eq!(g("loss"), [t.loss as f64]);
                assert_eq!(got["rtt_ns"], [json!(t.rtt_ns)]);
            }
            Topic::Mocap => {
                let m: MocapFrame = cast(bytes);
                assert_eq!(g("markers"), m.markers.as_flattened());
                assert_eq!(g("n_markers"), [m.n_markers as f64]);
            }
            Topic::State => {
                let s: SnakeState = cast(bytes);
                assert_eq!(g("pose.theta"), [s.pose.theta]);
                assert_eq!(g("period"), [s.period as f64]);
                assert_eq!(g("amp_neg"), s.amp_neg);
            }
            Topic::World => {
                let w: World = cast(bytes);
                assert_eq!(g("world.obstacles[63].r"), [w.world.obstacles[63].r]);
                assert_eq!(g("world.n_obstacles"), [w.world.n_obstacles as f64]);
            }
            Topic::PlanRequest => {
                let p: PlanRequest = cast(bytes);
                assert_eq!(g("goal.y"), [p.goal.y]);
                assert_eq!(g("planner"), [p.planner as f64]);
                assert_eq!(
                    g("robot.calibration[15].radius"),
                    [p.robot.calibration[15].radius]
                );
                assert_eq!(g("world.arena_max"), p.world.arena_max);
            }
            Topic::Path => {
                let p: Path = cast(bytes);
                assert_eq!(g("n_nodes"), [p.n_nodes as f64]);
                assert_eq!(g("nodes[255].w_right"), [p.nodes[255].w_right]);
                assert_eq!(g("nodes[0].pose.x"), [p.nodes[0].pose.x]);
            }
            Topic::Steering => {
                let s: Steering = cast(bytes);
                assert_eq!(got["request_id"], [json!(s.request_id)]);
                assert_eq!(g("status"), [s.status as f64]);
            }
            Topic::Command => {
                let c: GaitCommand = cast(bytes);
                assert_eq!(g("controller"), [c.controller as f64]);
                assert_eq!(g("desired_neg"), c.desired_neg);
                assert_eq!(g("iteration"), [c.iteration as f64]);
            }
            Topic::Heartbeat => {
                let h: Heartbeat = cast(bytes);
                assert_eq!(g("pid"), [h.pid as f64]);
                assert_eq!(got["uptime_ns"], [json!(h.uptime_ns)]);
                assert_eq!(got["errors"], [json!(h.errors)]);
            }
        }
    }
    std::fs::remove_file(&file).ok();
}
