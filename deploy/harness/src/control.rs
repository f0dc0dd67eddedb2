//! `srs ps|restart|stop|start|swap` as calls: one request to the supervisor (or a bridge) of a
//! prefix over iceoryx2 request-response (`srs/control`), one answer back.

use crate::live::cli_node;
use anyhow::{Context, Result, anyhow, bail};
use iceoryx2::prelude::*;
use serde_json::Value;
use srs_runtime::msgs::{ControlOp, ControlRequest, ControlResponse, FixedStr};
use std::time::{Duration, Instant};

/// Sends `op` to the server `service` of the control contract in `prefix` (the supervisor's
/// [`srs_runtime::msgs::CONTROL_SERVICE`], a bridge's `srs/bridge/<station>`) and waits for the answer's text (a
/// swap answers once the new implementation is ready); a refusal is an error with its text.
pub fn call(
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
pub fn bridges(prefix: &str) -> Vec<Value> {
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
        .filter_map(|n| call(prefix, n, ControlOp::Ps, "", "").ok())
        .filter_map(|t| serde_json::from_str(&t).ok())
        .collect()
}
