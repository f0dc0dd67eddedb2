//! `srs view`: runs the `srs-view` binary beside `srs` (the live view in Foxglove).

use anyhow::{Context, Result};
use clap::Args;
use std::os::unix::process::CommandExt;

#[derive(Debug, Args)]
pub struct ViewArgs {
    /// iceoryx2 prefix of the pipeline to view.
    #[arg(long, default_value = "srs_", env = "SRS_PREFIX", value_parser = srs_runtime::parse_prefix)]
    pub prefix: String,
    /// Address to listen on; anything but loopback shows every topic to whoever reaches the port.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Port to listen on (0: any free port, printed).
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
}

/// Replaces this process with `srs-view`, so Ctrl-C and SIGTERM reach the view itself.
pub fn view(a: &ViewArgs) -> Result<()> {
    let exe = std::env::current_exe().context("locating the srs executable")?;
    let bin = exe.with_file_name("srs-view");
    let err = std::process::Command::new(&bin)
        .args(["--prefix", &a.prefix, "--host", &a.host, "--port"])
        .arg(a.port.to_string())
        .exec();
    Err(err).with_context(|| format!("running {}", bin.display()))
}
