//! `srs ps|restart|stop|start|swap`: one request to the supervisor of a prefix over iceoryx2
//! request-response (`srs/control`), one answer back.

use crate::live::{LiveArgs, cli_node};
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
    pub live: LiveArgs,
}

/// Sends `op` and waits for the answer (a swap answers once the new implementation is ready).
pub fn call(live: &LiveArgs, op: ControlOp, role: &str, implementation: &str) -> Result<String> {
    let (_cfg, node) = cli_node(live)?;
    let name = ServiceName::new(CONTROL_SERVICE).map_err(|e| anyhow!("{e:?}"))?;
    let service = node
        .service_builder(&name)
        .request_response::<ControlRequest, ControlResponse>()
        .open()
        .map_err(|e| anyhow!("{e:?}"))
        .with_context(|| {
            format!(
                "no supervisor in prefix {:?} (start the pipeline with `srs up`, or pass the --prefix it runs under)",
                live.prefix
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

pub fn ps(a: &PsArgs) -> Result<()> {
    let text = call(&a.live, ControlOp::Ps, "", "")?;
    if a.json {
        println!("{text}");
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
    Ok(())
}

/// `srs restart|stop|start ROLE` and `srs swap ROLE IMPL`: prints the supervisor's answer.
pub fn act(live: &LiveArgs, op: ControlOp, role: &str, implementation: &str) -> Result<()> {
    println!("{}", call(live, op, role, implementation)?);
    Ok(())
}
