//! `srs ps|restart|stop|start|swap`: one request to the supervisor of a prefix over iceoryx2
//! request-response (`srs/control`), one answer back.

use crate::live::{LiveArgs, PrefixArgs, cli_node};
use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use iceoryx2::prelude::*;
use serde_json::Value;
use srs_runtime::msgs::{CONTROL_SERVICE, ControlOp, ControlRequest, ControlResponse, FixedStr};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Args)]
pub struct PsArgs {
    /// The supervisor's JSON as it is.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub live: PrefixArgs,
}

/// Sends `op` and waits for the answer (a swap answers once the new implementation is ready).
pub fn call(live: &LiveArgs, op: ControlOp, role: &str, implementation: &str) -> Result<String> {
    call_service(&live.prefix, CONTROL_SERVICE, op, role, implementation)
}

/// [`call`] to another server of the control contract (a bridge's `srs/bridge/<station>`).
fn call_service(
    prefix: &str,
    service: &str,
    op: ControlOp,
    role: &str,
    implementation: &str,
) -> Result<String> {
    let (_cfg, node) = cli_node(prefix)?;
    let name = ServiceName::new(service).map_err(|e| anyhow!("{e:?}"))?;
    let service = node
        .service_builder(&name)
        .request_response::<ControlRequest, ControlResponse>()
        .open()
        .map_err(|e| anyhow!("{e:?}"))
        .with_context(|| {
            format!(
                "no supervisor in prefix {:?} (start the pipeline with `srs up`, or pass the --prefix it runs under)",
                prefix
            )
        })?;
    let client = service
        .client_builder()
        .create()
        .map_err(|e| anyhow!("creating the control client: {e:?}"))?;
    let field = |what: &str, s: &str| FixedStr::new(s).map_err(|e| anyhow!("{what} {s:?}: {e}"));
    let req = ControlRequest::new(
        op,
        field("role", role)?,
        field("implementation", implementation)?,
    );
    let pending = client
        .send_copy(req)
        .map_err(|e| anyhow!("sending the request: {e:?}"))?;
    // A swap waits for the new implementation's ready heartbeat (its ready timeout is 10 s).
    let timeout = if op == ControlOp::Swap { 20.0 } else { 5.0 };
    let end = Instant::now() + Duration::from_secs_f64(timeout);
    loop {
        if let Some(r) = pending
            .receive()
            .map_err(|e| anyhow!("receiving the answer: {e:?}"))?
        {
            let r = *r.payload();
            let text = r.text.as_str().to_owned();
            if r.ok == 0 {
                bail!("{text}");
            }
            return Ok(text);
        }
        if Instant::now() > end {
            bail!("the supervisor did not answer within {timeout} s");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// What every srs-bridge of the prefix answers to `ps` (its routes and remote stations).
fn bridges(prefix: &str) -> Vec<Value> {
    let Ok(cfg) = srs_runtime::iox_config(prefix) else {
        return Vec::new();
    };
    let mut names = Vec::new();
    let _ = ipc::Service::list(&cfg, |d| {
        let n = d.static_details.name().as_str();
        if n.starts_with("srs/bridge/") {
            names.push(n.to_owned());
        }
        CallbackProgression::Continue
    });
    names.sort();
    names
        .iter()
        .filter_map(|n| call_service(prefix, n, ControlOp::Ps, "", "").ok())
        .filter_map(|t| serde_json::from_str(&t).ok())
        .collect()
}

fn print_bridge(b: &Value) {
    let s = &b["session"];
    println!(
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
    println!(
        "  {:<16} {:<6} {:>10} {:>10} {:>10}",
        "REMOTE STATION", "STATE", "FOR", "RECEIVED", "LAST RX"
    );
    let secs = |x: &Value| x.as_f64().map_or("-".into(), |f| format!("{f:.1}s"));
    for st in b["stations"].as_array().into_iter().flatten() {
        println!(
            "  {:<16} {:<6} {:>10} {:>10} {:>10}",
            st["station"].as_str().unwrap_or("?"),
            if st["alive"] == true { "alive" } else { "lost" },
            secs(&st["changed_s_ago"]),
            st["received"].to_string(),
            secs(&st["last_rx_s_ago"]),
        );
    }
    println!(
        "  {:<4} {:<13} {:<8} {:<28} {:>9} {:>5} {:>5} {:>8}",
        "DIR", "TOPIC", "SNAKES", "ZENOH KEY", "SAMPLES", "DUP", "LOST", "REFUSED"
    );
    let n = |x: &Value| x.as_u64().map_or("-".into(), |v| v.to_string());
    for r in b["routes"].as_array().into_iter().flatten() {
        println!(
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
}

pub fn ps(a: &PsArgs) -> Result<()> {
    let text = call_service(&a.live.prefix, CONTROL_SERVICE, ControlOp::Ps, "", "")?;
    let bridges = bridges(&a.live.prefix);
    if a.json {
        if bridges.is_empty() {
            println!("{text}");
        } else {
            let mut v: Value =
                serde_json::from_str(&text).context("the supervisor's answer is not JSON")?;
            v["bridges"] = Value::Array(bridges);
            println!("{v}");
        }
        return Ok(());
    }
    let v: Value = serde_json::from_str(&text).context("the supervisor's answer is not JSON")?;
    println!(
        "pipeline {}{}",
        v["pipeline"].as_str().unwrap_or("?"),
        v["safe_state"]
            .as_str()
            .map(|r| format!("  SAFE STATE: {r}"))
            .unwrap_or_default()
    );
    println!(
        "{:<11} {:<14} {:>8} {:<18} {:>9} {:>8} {:>11} {:>8} {:>8}  LAST ERROR",
        "ROLE", "IMPL", "PID", "STATE", "UPTIME", "RESTARTS", "RESTART MS", "IN/S", "OUT/S"
    );
    let num = |x: &Value, prec: usize| {
        x.as_f64()
            .map(|f| format!("{f:.prec$}"))
            .unwrap_or_else(|| "-".into())
    };
    for r in v["roles"].as_array().into_iter().flatten() {
        println!(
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
    for b in &bridges {
        print_bridge(b);
    }
    Ok(())
}

/// `srs restart|stop|start ROLE` and `srs swap ROLE IMPL`: prints the supervisor's answer.
pub fn act(live: &PrefixArgs, op: ControlOp, role: &str, implementation: &str) -> Result<()> {
    println!(
        "{}",
        call_service(&live.prefix, CONTROL_SERVICE, op, role, implementation)?
    );
    Ok(())
}
