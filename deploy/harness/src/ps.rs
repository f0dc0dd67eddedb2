//! `srs ps` as text: the supervisor's roles and each bridge's routes, rendered from their JSON
//! answers (a pure function, so the table is tested without a pipeline).

use serde_json::Value;
use std::fmt::Write as _;

/// The roles table of the supervisor's `ps` answer `v`, then every bridge's.
pub fn ps_table(v: &Value, bridges: &[Value]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "pipeline {}{}",
        v["pipeline"].as_str().unwrap_or("?"),
        v["safe_state"]
            .as_str()
            .map(|r| format!("  SAFE STATE: {r}"))
            .unwrap_or_default()
    );
    let _ = writeln!(
        out,
        "{:<11} {:<14} {:>8} {:<18} {:>9} {:>8} {:>11} {:>8} {:>8}  LAST ERROR",
        "ROLE", "IMPL", "PID", "STATE", "UPTIME", "RESTARTS", "RESTART MS", "IN/S", "OUT/S"
    );
    let num = |x: &Value, prec: usize| {
        x.as_f64()
            .map(|f| format!("{f:.prec$}"))
            .unwrap_or_else(|| "-".into())
    };
    for r in v["roles"].as_array().into_iter().flatten() {
        let _ = writeln!(
            out,
            "{:<11} {:<14} {:>8} {:<18} {:>9} {:>8} {:>11} {:>8} {:>8}  {}",
            r["role"].as_str().unwrap_or("?"),
            r["implementation"].as_str().unwrap_or("?"),
            r["pid"].as_u64().map_or("-".into(), |p| p.to_string()),
            r["state"].as_str().unwrap_or("?"),
            r["uptime_s"]
                .as_f64()
                .map_or("-".into(), |s| format!("{s:.1}s")),
            r["restarts"],
            num(&r["last_restart_ms"], 0),
            num(&r["msgs_in_hz"], 1),
            num(&r["msgs_out_hz"], 1),
            r["last_error"].as_str().unwrap_or(""),
        );
    }
    for b in bridges {
        out.push_str(&bridge_table(b));
    }
    out
}

/// One bridge's part of `srs ps`: its session, remote stations and routes.
pub fn bridge_table(b: &Value) -> String {
    let mut out = String::new();
    let s = &b["session"];
    let _ = writeln!(
        out,
        "\nbridge {} ({}, Zenoh session {}, {} peer(s), {} router(s)){}",
        b["station"].as_str().unwrap_or("?"),
        b["mode"].as_str().unwrap_or("?"),
        if s["open"] == true {
            "open"
        } else {
            "not open"
        },
        s["peers"],
        s["routers"],
        s["error"]
            .as_str()
            .map(|e| format!(": {e}"))
            .unwrap_or_default()
    );
    let _ = writeln!(
        out,
        "  {:<16} {:<6} {:>10} {:>10} {:>10}",
        "REMOTE STATION", "STATE", "FOR", "RECEIVED", "LAST RX"
    );
    let secs = |x: &Value| x.as_f64().map_or("-".into(), |f| format!("{f:.1}s"));
    for st in b["stations"].as_array().into_iter().flatten() {
        let _ = writeln!(
            out,
            "  {:<16} {:<6} {:>10} {:>10} {:>10}",
            st["station"].as_str().unwrap_or("?"),
            if st["alive"] == true { "alive" } else { "lost" },
            secs(&st["changed_s_ago"]),
            st["received"].to_string(),
            secs(&st["last_rx_s_ago"]),
        );
    }
    let _ = writeln!(
        out,
        "  {:<4} {:<13} {:<8} {:<28} {:>9} {:>5} {:>5} {:>8}",
        "DIR", "TOPIC", "SNAKES", "ZENOH KEY", "SAMPLES", "DUP", "LOST", "REFUSED"
    );
    let n = |x: &Value| x.as_u64().map_or("-".into(), |v| v.to_string());
    for r in b["routes"].as_array().into_iter().flatten() {
        let _ = writeln!(
            out,
            "  {:<4} {:<13} {:<8} {:<28} {:>9} {:>5} {:>5} {:>8}",
            r["dir"].as_str().unwrap_or("?"),
            r["topic"].as_str().unwrap_or("?"),
            r["snakes"].as_str().unwrap_or("?"),
            r["key"].as_str().unwrap_or("?"),
            n(&r["samples"]),
            n(&r["duplicates"]),
            n(&r["lost"]),
            n(&r["refused"]),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_and_routes_are_tabulated_with_dashes_for_what_is_missing() {
        let v = serde_json::json!({
            "pipeline": "sim", "safe_state": "role planner given up",
            "roles": [{"role": "planner", "implementation": "astar", "pid": 42, "state": "ready",
                       "uptime_s": 3.25, "restarts": 1, "last_restart_ms": 120.4,
                       "msgs_in_hz": 2.0, "msgs_out_hz": null, "last_error": "killed"}],
        });
        let b = serde_json::json!({
            "station": "a", "mode": "peer", "session": {"open": true, "peers": 1, "routers": 0},
            "stations": [{"station": "b", "alive": false, "changed_s_ago": 1.5, "received": 7}],
            "routes": [{"dir": "out", "topic": "state", "snakes": "0", "key": "srs/0/state",
                        "samples": 9}],
        });
        let t = ps_table(&v, &[b]);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines[0], "pipeline sim  SAFE STATE: role planner given up");
        assert!(lines[2].starts_with("planner     astar"), "{t}");
        assert!(
            lines[2].contains("3.2s") && lines[2].ends_with("  killed"),
            "{t}"
        );
        assert!(lines[2].contains("     120      2.0        -"), "{t}");
        assert_eq!(
            lines[4],
            "bridge a (peer, Zenoh session open, 1 peer(s), 0 router(s))"
        );
        assert!(lines[6].starts_with("  b                lost"), "{t}");
        assert!(lines[8].ends_with("        9     -     -        -"), "{t}");
    }
}
