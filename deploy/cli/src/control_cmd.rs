//! `srs ps|restart|stop|start|swap`: one request to the supervisor of a prefix over iceoryx2
//! request-response (`srs/control`), one answer back.

use crate::live::{LiveArgs, PrefixArgs};
use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use iceoryx2::prelude::*;
use serde_json::Value;
use srs_harness::live::cli_node;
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
    print!("{}", srs_harness::ps::ps_table(&v, &bridges));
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
