//! `srs loadtest`, short: the real `srs` starts the raw iceoryx2 baseline and the load-test
//! pipeline (launcher, `srs-loadgen source` for two snakes, `srs-loadgen echo`) in both wait
//! modes and with two payload types. Checked: every message is accounted for per topic
//! (sent = received + lost, nothing duplicated, reordered or torn), the latencies count what was
//! received, the report and the figure are written, and no process or shared memory is left.
//! Then the same for the real controller chain (`--chain station`: sensing and the PID per
//! snake), by telemetry origin. Speed is measured and reported by the command, never asserted.

use serde_json::Value;
use srs_e2e::*;
use std::collections::BTreeSet;
use std::time::Duration;

const RATE: u64 = 200;
const SECONDS: f64 = 0.5;
const SNAKES: u64 = 2;

fn u(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a count: {v}"))
}

/// `slack`: messages a non-telemetry topic may carry beyond one per sample (a controller's ticks).
fn check_topics(topics: &Value, expected: &[String], per_stream: u64, slack: u64, what: &str) {
    let topics = topics.as_array().expect("topics");
    let names: BTreeSet<&str> = topics
        .iter()
        .map(|t| t["topic"].as_str().unwrap())
        .collect();
    let want: BTreeSet<&str> = expected.iter().map(String::as_str).collect();
    assert_eq!(names, want, "{what}: topics");
    for t in topics {
        let (sent, received, lost) = (u(&t["sent"]), u(&t["received"]), u(&t["lost"]));
        assert_eq!(sent, received + lost, "{what}: sent = received + lost: {t}");
        assert_eq!(u(&t["duplicated"]), 0, "{what}: {t}");
        assert_eq!(u(&t["out_of_order"]), 0, "{what}: {t}");
        assert_eq!(u(&t["corrupt"]), 0, "{what}: {t}");
        assert_eq!(t["unaccounted"].as_i64(), Some(0), "{what}: {t}");
        assert_eq!(
            u(&t["publishers"]),
            1,
            "{what}: one publisher per topic: {t}"
        );
        let name = t["topic"].as_str().unwrap();
        if name.ends_with("telemetry") || name.starts_with("loadgen/raw/") {
            // The open-loop schedule sends exactly rate × duration samples per stream.
            assert_eq!(sent, per_stream, "{what}: {t}");
        } else {
            assert!(sent > 0 && sent <= per_stream + slack, "{what}: {t}");
        }
    }
}

/// Runs `srs ARGS --out OUT` under `prefix` and returns its stdout, once it has run. A broken
/// budget (exit 1, a loaded machine) is a measurement, not a failure of these tests, which check
/// the accounting; anything else but 0 is.
fn loadtest(prefix: &str, out: &std::path::Path, args: &[&str], timeout: Duration) -> String {
    let mut a = args.to_vec();
    a.extend(["--out", out.to_str().unwrap()]);
    let output = run(&mut srs(prefix, &a), timeout);
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&output.stderr);
    let budget_broke = output.status.code() == Some(1) && stderr.contains("srs: the budget");
    assert!(
        output.status.success() || budget_broke,
        "srs {} failed: {}\nstdout:\n{stdout}\nstderr:\n{stderr}",
        args.join(" "),
        output.status
    );
    stdout
}

/// No process of the run outlived it and nothing of its prefix is left; removes `out`.
fn assert_cleaned_up(pids: &[u32], prefix: &str, out: &std::path::Path) {
    for &pid in pids {
        assert!(!process_exists(pid), "process {pid} outlived srs loadtest");
    }
    let left = leftover_files(prefix);
    assert!(left.is_empty(), "iceoryx2 files left behind: {left:?}");
    let _ = std::fs::remove_dir_all(out);
}

#[test]
fn loadtest_accounts_for_every_message_and_cleans_up() {
    let prefix = unique_prefix("loadtest");
    let out = std::env::temp_dir().join(&prefix);
    let stdout = loadtest(
        &prefix,
        &out,
        &[
            "loadtest",
            "--snakes",
            &SNAKES.to_string(),
            "--rate",
            &RATE.to_string(),
            "--duration",
            &SECONDS.to_string(),
            "--wait",
            "poll,event",
            "--payload",
            "telemetry,4K",
        ],
        Duration::from_secs(240),
    );
    for row in ["end to end (intended → command)", "raw iceoryx2", "goals"] {
        assert!(stdout.contains(row), "no {row:?} in the table:\n{stdout}");
    }

    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let prov = &report["provenance"];
    assert!(
        ["debug", "release"].contains(&prov["build_profile"].as_str().unwrap()),
        "{prov}"
    );
    assert!(
        prov["kernel"].as_str().is_some_and(|k| k.contains("Linux")),
        "{prov}"
    );
    assert!(prov["cpus"].as_u64().unwrap() >= 1);
    let steps = report["steps"].as_array().expect("steps");
    assert_eq!(steps.len(), 4, "2 wait modes × 2 payloads");
    let per_stream = (RATE as f64 * SECONDS).round() as u64;
    let telemetry: Vec<String> = (0..SNAKES).map(|s| format!("srs/{s}/telemetry")).collect();
    let mut pipeline_topics = telemetry.clone();
    pipeline_topics.extend((0..SNAKES).map(|s| format!("srs/{s}/command")));
    let raw_topics: Vec<String> = (0..SNAKES).map(|s| format!("loadgen/raw/{s}")).collect();
    let mut seen = BTreeSet::new();
    let mut pids = Vec::new();
    for step in steps {
        let what = format!(
            "{} {} B",
            step["wait"].as_str().unwrap(),
            step["payload_bytes"]
        );
        seen.insert((
            step["wait"].as_str().unwrap().to_owned(),
            u(&step["payload_bytes"]),
        ));
        assert!(
            step["pipeline_error"].is_null(),
            "{what}: {}",
            step["pipeline_error"]
        );
        assert!(step["raw_error"].is_null(), "{what}: {}", step["raw_error"]);
        let p = &step["pipeline"];
        let raw = &step["raw"];
        check_topics(&p["topics"], &pipeline_topics, per_stream, 0, &what);
        check_topics(
            &raw["topics"],
            &raw_topics,
            per_stream,
            0,
            &format!("raw {what}"),
        );

        // Every latency counts exactly the messages received where it is measured.
        let received = |prefix: &str| -> u64 {
            p["topics"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|t| t["topic"].as_str().unwrap().ends_with(prefix))
                .map(|t| u(&t["received"]))
                .sum()
        };
        assert_eq!(
            u(&p["source_to_relay"]["count"]),
            received("telemetry"),
            "{what}"
        );
        assert_eq!(u(&p["end_to_end"]["count"]), received("command"), "{what}");
        assert_eq!(
            u(&p["end_to_end_published"]["count"]),
            received("command"),
            "{what}: every answer matched with its telemetry's publish time"
        );
        assert_eq!(
            u(&p["relay_to_sink"]["count"]),
            received("command"),
            "{what}"
        );
        assert_eq!(u(&p["send_lag"]["count"]), SNAKES * per_stream, "{what}");
        assert_eq!(u(&raw["hop"]["count"]), SNAKES * per_stream, "raw {what}");
        let e2e = &p["end_to_end"];
        assert!(
            e2e["p50_us"].as_f64().unwrap() <= e2e["p99_us"].as_f64().unwrap()
                && e2e["p99_us"].as_f64().unwrap() <= e2e["max_us"].as_f64().unwrap(),
            "{what}: percentiles out of order: {e2e}"
        );
        assert!(
            step["ratio_to_raw"]["source_to_relay_p50"]
                .as_f64()
                .is_some(),
            "{what}"
        );
        assert!(step["budget"]["held"].is_boolean());

        // CPU and memory of every process, from /proc.
        let names: BTreeSet<&str> = p["processes"]
            .as_array()
            .unwrap()
            .iter()
            .chain(raw["processes"].as_array().unwrap())
            .map(|x| {
                assert!(u(&x["peak_rss_kib"]) > 0, "{what}: {x}");
                assert!(u(&x["samples"]) > 0, "{what}: {x}");
                if x["name"] != "supervisor (thread of srs)" {
                    pids.push(u(&x["pid"]) as u32);
                }
                x["name"].as_str().unwrap()
            })
            .collect();
        for n in ["link (source)", "controller (echo)", "raw-pub", "raw-sub"] {
            assert!(names.contains(n), "{what}: no {n} in {names:?}");
        }
        assert_eq!(p["leftovers"], serde_json::json!([]), "{what}");
    }
    let want: BTreeSet<(String, u64)> = ["poll", "event"]
        .iter()
        .flat_map(|w| [(w.to_string(), 224), (w.to_string(), 4096)])
        .collect();
    assert_eq!(seen, want);

    let svg = std::fs::read_to_string(out.join("latency.svg")).unwrap();
    assert!(
        svg.contains("<svg") && svg.contains("end to end"),
        "latency.svg"
    );
    assert_cleaned_up(&pids, &prefix, &out);
}

/// The real chain: `srs-sensing` and `srs-pid` per snake, generated from
/// deploy/pipelines/loadtest-station.toml. Checked: accounting (every telemetry origin reached a
/// state and was answered, or is counted as not; every command that came back is either a first
/// answer, timed end to end, or a tick), the hops of the chain, and that the report and the table
/// name the chain. Never speed.
#[test]
fn station_chain_accounts_for_every_origin() {
    const RATE: u64 = 200;
    const SECONDS: f64 = 1.5;
    const SNAKES: u64 = 2;
    let prefix = unique_prefix("loadtest_station");
    let out = std::env::temp_dir().join(&prefix);
    let stdout = loadtest(
        &prefix,
        &out,
        &[
            "loadtest",
            "--chain",
            "station",
            "--snakes",
            &SNAKES.to_string(),
            "--rate",
            &RATE.to_string(),
            "--duration",
            &SECONDS.to_string(),
            "--no-raw",
        ],
        Duration::from_secs(180),
    );
    for row in [
        "station chain",
        "link → sensing (state published)",
        "sensing → controller (command published)",
        "controller → link",
        "end to end (intended → command)",
        "tick commands",
    ] {
        assert!(stdout.contains(row), "no {row:?} in the table:\n{stdout}");
    }
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["settings"]["chains"], serde_json::json!(["station"]));
    let steps = report["steps"].as_array().expect("steps");
    assert_eq!(steps.len(), 1);
    let step = &steps[0];
    assert_eq!(step["chain"], "station", "{step}");
    assert!(
        step["pipeline_error"].is_null(),
        "{}",
        step["pipeline_error"]
    );
    let p = &step["pipeline"];
    assert_eq!(p["chain"], "station");
    let per_stream = (RATE as f64 * SECONDS).round() as u64;
    let mut topics: Vec<String> = Vec::new();
    for k in 0..SNAKES {
        for t in ["telemetry", "state", "command"] {
            topics.push(format!("srs/{k}/{t}"));
        }
    }
    let sum = |kind: &str, field: &str| -> u64 {
        p["topics"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|t| t["topic"].as_str().unwrap().ends_with(kind))
            .map(|t| u(&t[field]))
            .sum()
    };
    let o = &p["origins"];
    // sent = received + lost on every topic; exactly rate × duration telemetry per snake, and
    // no more commands than samples but for the controller's ticks.
    check_topics(
        &p["topics"],
        &topics,
        per_stream,
        u(&o["tick_commands"]),
        "station",
    );
    let (sent, answered, unanswered) = (u(&o["sent"]), u(&o["answered"]), u(&o["unanswered"]));
    assert_eq!(sent, SNAKES * per_stream, "{o}");
    assert_eq!(sent, sum("telemetry", "sent"), "{o}");
    assert_eq!(answered + unanswered, sent, "{o}");
    assert_eq!(u(&o["in_states"]), sum("telemetry", "received"), "{o}");
    assert!(
        answered <= u(&o["in_states"]),
        "an answer needs a state: {o}"
    );
    // Never answered: lost before a state (counted on the telemetry rows), or passed over by the
    // PID for a newer state.
    assert_eq!(
        unanswered,
        sum("telemetry", "lost") + u(&o["passed_over"]),
        "{o}"
    );
    // End to end and the last hop count the first command of each origin, nothing else: every
    // command that came back is a first answer or a tick.
    assert_eq!(u(&p["end_to_end"]["count"]), answered, "{o}");
    assert_eq!(u(&p["relay_to_sink"]["count"]), answered, "{o}");
    assert_eq!(
        sum("command", "received"),
        answered + u(&o["tick_commands"]),
        "{o}"
    );
    assert_eq!(
        u(&o["tick_commands"]),
        u(&o["repeated"]) + u(&o["foreign"]),
        "{o}"
    );
    assert_eq!(u(&p["intended_to_state"]["count"]), u(&o["in_states"]));
    assert!(u(&p["link_to_sensing"]["count"]) <= u(&o["in_states"]));
    assert!(u(&p["sensing_to_controller"]["count"]) <= answered);
    assert!(
        p["source_to_relay"].is_null(),
        "no relay in the station chain"
    );
    assert!(answered > 0, "{o}");
    let names: BTreeSet<String> = p["processes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["name"].as_str().unwrap().to_owned())
        .collect();
    for k in 0..SNAKES {
        for n in [format!("sensing {k}"), format!("controller (pid) {k}")] {
            assert!(names.contains(&n), "no {n} in {names:?}");
        }
    }
    assert!(names.contains("link (source)"), "{names:?}");
    let pids: Vec<u32> = p["processes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|x| x["name"] != "supervisor (thread of srs)")
        .map(|x| u(&x["pid"]) as u32)
        .collect();
    let generated = std::path::Path::new(step["dir"].as_str().unwrap()).join("pipeline.toml");
    let text = std::fs::read_to_string(&generated).expect("the generated pipeline");
    assert!(
        text.contains("\"sensing-1\"") && text.contains("\"controller-1\""),
        "{text}"
    );
    assert_eq!(p["leftovers"], serde_json::json!([]));
    assert_cleaned_up(&pids, &prefix, &out);
}

#[test]
fn bad_settings_are_refused_with_a_reason() {
    let prefix = unique_prefix("loadtest_bad");
    for (args, expect) in [
        (&["--payload", "100"][..], "100 bytes"),
        (&["--snakes", "0"][..], "at least 1"),
        (&["--duration", "0"][..], "--duration"),
        (&["--rate=-5"][..], "--rate"),
        (&["--chain", "station", "--payload", "4K"][..], "Telemetry"),
        (&["--chain", "station", "--snakes", "1000"][..], "at most"),
    ] {
        let mut a = vec!["loadtest"];
        a.extend_from_slice(args);
        let out = run(&mut srs(&prefix, &a), Duration::from_secs(30));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} was accepted");
        assert!(stderr.contains(expect), "{args:?}: {stderr}");
    }
    assert!(leftover_files(&prefix).is_empty());
}
