//! `srs schema`: the message contracts for other languages (docs/schema.md).

use anyhow::{Context, Result};
use std::io::Write;

#[derive(clap::Args, Debug)]
#[group(multiple = false)]
pub struct SchemaArgs {
    /// Every topic's service, event, QoS, type name and field layout as JSON (the default).
    #[arg(long)]
    json: bool,
    /// A Python module of ctypes mirrors (clients/python/srs_station/msgs.py).
    #[arg(long)]
    python: bool,
    /// A C11 header with static assertions of every offset (clients/c/srs_msgs.h).
    #[arg(long)]
    c: bool,
}

pub fn run(a: &SchemaArgs) -> Result<()> {
    let text = if a.python {
        srs_schema::python_module()
    } else if a.c {
        srs_schema::c_header()
    } else {
        let _ = a.json;
        srs_schema::json_text()
    };
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        // `srs schema | head` closes the pipe early: not a failure of ours.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.context("writing the schema to stdout"),
    }
}
