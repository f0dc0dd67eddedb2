//! `srs ps|restart|stop|start|swap`: one request to the supervisor of a prefix
//! ([`srs_harness::control`]), its answer printed.

use crate::live::PrefixArgs;
use anyhow::{Context, Result};
use clap::Args;
use serde_json::Value;
use srs_harness::control::{bridges, call};
use srs_runtime::msgs::{CONTROL_SERVICE, ControlOp};

#[derive(Debug, Clone, Args)]
pub struct PsArgs {
    /// The supervisor's JSON as it is.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub live: PrefixArgs,
}

pub fn ps(a: &PsArgs) -> Result<()> {
    let text = call(&a.live.prefix, CONTROL_SERVICE, ControlOp::Ps, "", "")?;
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
        call(&live.prefix, CONTROL_SERVICE, op, role, implementation)?
    );
    Ok(())
}
