//! `srs systemd install`: the units of a pipeline (one per role under `srs.target`, rendered by
//! `srs_supervisor::systemd`) with real paths, written where systemd reads units.

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use srs_supervisor::systemd::{self, Installed, TARGET};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Subcommand)]
pub enum SystemdCmd {
    /// Write srs.target and one unit per role of the pipeline with this install's paths.
    Install(InstallArgs),
}

#[derive(Debug, Clone, Args)]
pub struct InstallArgs {
    /// Where the units go (default: ~/.config/systemd/user with --user, else /etc/systemd/system).
    #[arg(long)]
    pub dest: Option<PathBuf>,
    /// Directory of the role binaries (default: the directory of this `srs`).
    #[arg(long)]
    pub bin: Option<PathBuf>,
    /// Directory with scenarios/ and config/ (default: the repository's deploy directory).
    #[arg(long)]
    pub share: Option<PathBuf>,
    /// The pipeline whose roles become units (default: pipelines/systemd.toml in --share).
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
    /// iceoryx2 prefix of the pipeline; the tools need the same `--prefix`.
    #[arg(long, default_value = "srs_")]
    pub prefix: String,
    /// Units for the user's service manager (`systemctl --user`) instead of the system's.
    #[arg(long)]
    pub user: bool,
}

pub fn run(cmd: &SystemdCmd) -> Result<()> {
    match cmd {
        SystemdCmd::Install(a) => {
            let done = systemd::install(&options(a)?)?;
            print_next_steps(a, &done);
            Ok(())
        }
    }
}

/// The flags with their defaults filled in.
fn options(a: &InstallArgs) -> Result<systemd::InstallOptions> {
    let bin = match &a.bin {
        Some(b) => b.clone(),
        None => std::env::current_exe()
            .context("locating the srs executable")?
            .parent()
            .map(Path::to_owned)
            .unwrap_or_default(),
    };
    let share = match &a.share {
        Some(s) => s.clone(),
        None => {
            let marker = crate::repo_file("deploy/systemd/srs.target");
            let Some(deploy) = marker
                .is_file()
                .then(|| marker.parent()?.parent())
                .flatten()
            else {
                bail!(
                    "cannot find the repository's deploy directory (no deploy/systemd/srs.target \
                     in the working directory or beside the srs executable); pass --share DIR"
                );
            };
            deploy.to_owned()
        }
    };
    let dest = match &a.dest {
        Some(d) => d.clone(),
        None => systemd::default_dest(a.user)?,
    };
    Ok(systemd::InstallOptions {
        dest,
        bin,
        share,
        pipeline: a.pipeline.clone(),
        prefix: a.prefix.clone(),
        user: a.user,
    })
}

fn print_next_steps(a: &InstallArgs, done: &Installed) {
    let (ctl, journal) = if a.user {
        ("systemctl --user", "journalctl --user")
    } else {
        ("systemctl", "journalctl")
    };
    println!(
        "srs systemd install: wrote {} units to {}",
        done.units.len(),
        done.dest.display()
    );
    for u in &done.units {
        println!("  {}", u.file_name().unwrap_or_default().to_string_lossy());
    }
    println!(
        "binaries from {}, scenarios and config from {}, prefix {}",
        done.bin.display(),
        done.share.display(),
        a.prefix
    );
    if let Ok(std_dest) = systemd::default_dest(a.user)
        && std::fs::canonicalize(&std_dest).ok().as_ref() != Some(&done.dest)
    {
        println!(
            "note: systemd reads {} units from {}; copy the files (and {TARGET}.wants/) there",
            if a.user { "user" } else { "system" },
            std_dest.display()
        );
    }
    println!("next:");
    println!("  {ctl} daemon-reload && {ctl} start {TARGET}");
    println!("  {ctl} status {TARGET} 'srs-*'");
    println!("  {journal} -u 'srs-*' -f");
    println!(
        "  srs nodes --prefix {}   # the roles, as with `srs up`",
        a.prefix
    );
    if a.user {
        println!(
            "  loginctl enable-linger   # keep the pipeline (and its shared memory) after logout"
        );
    }
}
