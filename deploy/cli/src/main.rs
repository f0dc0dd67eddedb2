//! `srs`: the base-station command line.

mod calibrate_cmd;
mod chaos_cmd;
mod control_cmd;
mod fig7_cmd;
mod graph_cmd;
mod live;
mod loadtest;
mod navigate_cmd;
mod outcome;
// Output files: the harness writes them too, so the module lives there.
use srs_harness::outfile;
mod pid_study_cmd;
mod plan_cmd;
mod record_cmd;
mod replay_cmd;
mod schema_cmd;
mod sim_cmd;
mod study_cmd;
mod systemd_cmd;
mod view_cmd;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use outcome::{
    CHAOS_EXIT, LOADTEST_EXIT, NAVIGATE_EXIT, OTHER_EXIT, REPLAY_EXIT, STUDY_EXIT, positive,
};
use srs_runtime::msgs::ControlOp;
use srs_runtime::{CommonArgs, init_tracing};
use srs_supervisor::{Launcher, LauncherOptions, Pipeline};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "srs",
    version,
    about = "SRS soft-snake base station",
    propagate_version = true,
    after_help = OTHER_EXIT
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a pipeline: start its roles in order, restart them when they exit, stop on Ctrl-C.
    Up {
        /// Pipeline file (default: deploy/pipelines/sim.toml of this checkout).
        pipeline: Option<PathBuf>,
        #[command(flatten)]
        common: CommonArgs,
        /// Seconds a role has to exit after SIGTERM before it is killed.
        #[arg(long, default_value_t = 3.0, value_parser = positive, allow_negative_numbers = true)]
        stop_timeout: f64,
        /// Record every topic to this MCAP file (a `recorder` role; a restart writes FILE.1.mcap).
        #[arg(long, value_name = "FILE")]
        record: Option<PathBuf>,
    },
    /// List the services of a prefix with their types, publishers and subscribers.
    Topics {
        #[command(flatten)]
        live: live::PrefixArgs,
    },
    /// Print the messages of a topic, decoded.
    Echo {
        /// `state`, `srs/0/state` or `srs/heartbeat`.
        topic: String,
        /// One JSON object per line instead of key=value text.
        #[arg(long)]
        json: bool,
        /// Stop after this many messages.
        #[arg(long, short = 'n')]
        count: Option<u64>,
        /// Give up after this many seconds (default: run until Ctrl-C).
        #[arg(long, value_parser = positive, allow_negative_numbers = true)]
        timeout: Option<f64>,
        #[command(flatten)]
        live: live::LiveArgs,
    },
    /// Measure a topic's rate, jitter and sequence gaps.
    Hz {
        topic: String,
        /// Stop after this many seconds and print a summary (default: until Ctrl-C).
        #[arg(long, value_parser = positive, allow_negative_numbers = true)]
        duration: Option<f64>,
        /// Print the summary as JSON.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        live: live::LiveArgs,
    },
    /// Record every topic of a prefix (or `--topics`) to an MCAP file until Ctrl-C.
    Record(record_cmd::RecordArgs),
    /// What an MCAP recording holds: duration, snakes, per-topic count, rate and gaps.
    Info(record_cmd::InfoArgs),
    /// Serve every topic of a prefix and its scene live to Foxglove / Lichtblick (WebSocket).
    View(view_cmd::ViewArgs),
    /// Republish a recording into a prefix; `--replace` roles run live, `--diff` compares them.
    #[command(after_help = REPLAY_EXIT)]
    Replay(replay_cmd::ReplayArgs),
    /// Run the simulator open loop and write the centroid path and bending angles (CSV, SVG).
    Sim(sim_cmd::SimArgs),
    /// Navigate a scenario in the simulator as real processes: plan, track, measure, draw.
    #[command(after_help = NAVIGATE_EXIT)]
    Navigate(navigate_cmd::NavArgs),
    /// `srs navigate` while every role is SIGKILLed in turn and one SIGSTOPped: restart times.
    #[command(after_help = CHAOS_EXIT)]
    Chaos(chaos_cmd::ChaosArgs),
    /// Load test: N snakes through the pipeline at a rate vs raw iceoryx2; latency, loss, CPU.
    #[command(after_help = LOADTEST_EXIT)]
    Loadtest(loadtest::LoadArgs),
    /// Measure the steering calibration (paper Table 3) on the simulator and write it for the planner.
    Calibrate(calibrate_cmd::CalArgs),
    /// Plan a path for a scenario and draw it (arena, obstacles, path, every bounding box).
    Plan(plan_cmd::CmdArgs),
    /// Reproduce a figure of the paper on the simulator (prints a table, writes CSV + SVG).
    #[command(subcommand, after_help = STUDY_EXIT)]
    Study(study_cmd::Study),
    /// List the iceoryx2 nodes of a prefix, alive or dead.
    Nodes {
        #[command(flatten)]
        live: live::PrefixArgs,
    },
    /// The roles of a running pipeline: implementation, pid, state, uptime, restarts, rates.
    Ps(control_cmd::PsArgs),
    /// Stop a role and start it again.
    Restart {
        role: String,
        #[command(flatten)]
        live: live::PrefixArgs,
    },
    /// Stop a role and keep it stopped (until `srs start`).
    Stop {
        role: String,
        #[command(flatten)]
        live: live::PrefixArgs,
    },
    /// Start a stopped (or given-up) role.
    Start {
        role: String,
        #[command(flatten)]
        live: live::PrefixArgs,
    },
    /// Replace a role's implementation live (e.g. `srs swap controller pid`): the new one starts,
    /// and once it is ready the old one stops.
    Swap {
        role: String,
        implementation: String,
        #[command(flatten)]
        live: live::PrefixArgs,
    },
    /// Faults on the firmware-in-the-loop robot's serial line (pipeline radio-fil.toml).
    Fil {
        #[arg(value_enum)]
        fault: live::FilFault,
        #[command(flatten)]
        live: live::LiveArgs,
    },
    /// Print the graph a pipeline declares: role → topics → roles (text), DOT or SVG.
    Graph(graph_cmd::GraphArgs),
    /// Print the message contracts: JSON (default), `--python` module or `--c` header.
    Schema(schema_cmd::SchemaArgs),
    /// Run the pipeline under systemd instead: install one unit per role under srs.target.
    #[command(subcommand)]
    Systemd(systemd_cmd::SystemdCmd),
}

/// A file of this checkout: relative to the working directory, else to `target/<profile>/srs`
/// (two levels up from the executable's directory is the repository).
pub(crate) fn repo_file(rel: &str) -> PathBuf {
    let p = PathBuf::from(rel);
    if p.is_file() {
        return p;
    }
    std::env::current_exe()
        .ok()
        .and_then(|e| e.parent()?.parent()?.parent().map(|r| r.join(rel)))
        .filter(|p| p.is_file())
        .unwrap_or(p)
}

fn main() -> std::process::ExitCode {
    // clap exits by itself with 2 on a usage error (and 0 for --help).
    outcome::exit(run(Cli::parse()))
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Up {
            pipeline,
            common,
            stop_timeout,
            record,
        } => {
            // Flattened with the roles' common flags, but a pipeline gives each role its own.
            if let Some(c) = &common.config {
                return Err(outcome::Outcome::usage(format!(
                    "srs up: --config {} is a role's flag, not the pipeline's: each role's \
                     config is set in the pipeline file",
                    c.display()
                ))
                .into());
            }
            init_tracing(common.log_format);
            let path = pipeline.unwrap_or_else(|| repo_file("deploy/pipelines/sim.toml"));
            let mut pipeline = Pipeline::load(&path)?;
            if let Some(file) = &record {
                record_cmd::add_to(&mut pipeline, &path, file)?;
            }
            let exe_dir = std::env::current_exe()
                .context("locating the srs executable")?
                .parent()
                .map(PathBuf::from)
                .unwrap_or_default();
            let launcher = Launcher::new(
                pipeline,
                LauncherOptions {
                    common,
                    bin_dirs: vec![exe_dir],
                    stop_timeout: Duration::from_secs_f64(stop_timeout.max(0.0)),
                    vars: Vec::new(),
                    env: Vec::new(),
                },
            )?;
            let outcome = launcher.run()?;
            tracing::info!(restarts = outcome.restarts, safe_state = ?outcome.safe_state.as_ref().map(|s| &s.message), "pipeline stopped");
            Ok(())
        }
        Cmd::Topics { live } => live::topics(&live),
        Cmd::Echo {
            topic,
            json,
            count,
            timeout,
            live,
        } => live::echo(&live, &topic, json, count, timeout),
        Cmd::Hz {
            topic,
            duration,
            json,
            live,
        } => live::hz(&live, &topic, duration, json),
        Cmd::Nodes { live } => live::nodes(&live),
        Cmd::Fil { fault, live } => live::fil(&live, fault),
        Cmd::Ps(a) => control_cmd::ps(&a),
        Cmd::Restart { role, live } => control_cmd::act(&live, ControlOp::Restart, &role, ""),
        Cmd::Stop { role, live } => control_cmd::act(&live, ControlOp::Stop, &role, ""),
        Cmd::Start { role, live } => control_cmd::act(&live, ControlOp::Start, &role, ""),
        Cmd::Swap {
            role,
            implementation,
            live,
        } => control_cmd::act(&live, ControlOp::Swap, &role, &implementation),
        Cmd::Record(a) => record_cmd::record(&a),
        Cmd::Info(a) => record_cmd::info(&a),
        Cmd::View(a) => view_cmd::view(&a),
        Cmd::Replay(a) => replay_cmd::run(&a),
        Cmd::Sim(a) => sim_cmd::run(&a),
        Cmd::Study(s) => study_cmd::run(&s),
        Cmd::Plan(a) => plan_cmd::run(&a),
        Cmd::Navigate(a) => navigate_cmd::run(&a),
        Cmd::Chaos(a) => chaos_cmd::run(&a),
        Cmd::Loadtest(a) => loadtest::run(&a),
        Cmd::Calibrate(a) => calibrate_cmd::run(&a),
        Cmd::Systemd(c) => systemd_cmd::run(&c),
        Cmd::Graph(a) => graph_cmd::run(&a),
        Cmd::Schema(a) => schema_cmd::run(&a),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every duration, timeout and rate flag refuses a negative, zero or non-finite value, in
    /// both spellings, naming the flag and the value; clap exits 2 for it.
    #[test]
    fn durations_and_rates_must_be_positive_and_finite() {
        let scenario = "deploy/scenarios/fig10a.toml";
        let cases: &[(&[&str], &str)] = &[
            (&["hz", "state"], "--duration"),
            (&["echo", "state"], "--timeout"),
            (&["up"], "--stop-timeout"),
            (&["navigate", scenario], "--timeout"),
            (&["navigate", scenario], "--speed"),
            (&["navigate", scenario], "--phi-rate-limit"),
            (&["loadtest"], "--duration"),
            (&["loadtest"], "--rate"),
            (&["loadtest"], "--budget-p99-ms"),
            (&["sim"], "--duration"),
            (&["sim"], "--frequency"),
            (&["calibrate"], "--measure"),
            (&["study", "ilc-straight"], "--duration"),
        ];
        for (cmd, flag) in cases {
            for bad in ["-3", "0", "nan", "inf"] {
                for spelled in [
                    vec![flag.to_string(), bad.into()],
                    vec![format!("{flag}={bad}")],
                ] {
                    let argv = std::iter::once("srs")
                        .chain(cmd.iter().copied())
                        .chain(spelled.iter().map(String::as_str));
                    let e = match Cli::try_parse_from(argv) {
                        Ok(_) => panic!("{cmd:?} {spelled:?} accepted"),
                        Err(e) => e,
                    };
                    assert_eq!(e.kind(), clap::error::ErrorKind::ValueValidation, "{e}");
                    assert_eq!(e.exit_code(), 2);
                    let text = e.to_string();
                    assert!(
                        text.contains(&format!("invalid value '{bad}' for '{flag} "))
                            && text.contains("must be a positive, finite number"),
                        "{text}"
                    );
                }
            }
        }
        // A list refuses any bad element.
        assert!(Cli::try_parse_from(["srs", "loadtest", "--rate", "60,-1"]).is_err());
        assert!(Cli::try_parse_from(["srs", "hz", "state", "--duration", "0.5"]).is_ok());
    }

    /// Flags that no command read are refused: `--snake` where nothing is per snake, and
    /// `srs up --config` (the roles' configs come from the pipeline).
    #[test]
    fn flags_that_nothing_reads_are_refused() {
        for cmd in [
            &["topics"][..],
            &["nodes"],
            &["ps"],
            &["restart", "planner"],
            &["stop", "planner"],
            &["start", "planner"],
            &["swap", "controller", "pid"],
        ] {
            let argv = std::iter::once("srs")
                .chain(cmd.iter().copied())
                .chain(["--snake", "1"]);
            let e = Cli::try_parse_from(argv).err().expect("--snake refused");
            assert_eq!(e.kind(), clap::error::ErrorKind::UnknownArgument, "{cmd:?}");
        }
        for cmd in [&["echo", "state"][..], &["hz", "state"], &["fil", "cut"]] {
            let argv = std::iter::once("srs")
                .chain(cmd.iter().copied())
                .chain(["--snake", "1"]);
            assert!(Cli::try_parse_from(argv).is_ok(), "{cmd:?}");
        }
        let cli = Cli::try_parse_from(["srs", "up", "--config", "x.toml"]).unwrap();
        let e = run(cli).unwrap_err();
        let o = e
            .downcast_ref::<outcome::Outcome>()
            .expect("a usage outcome");
        assert_eq!(o.code, outcome::Code::Usage);
        assert!(o.reason.contains("--config x.toml is a role's flag"), "{o}");
    }

    #[test]
    fn the_judging_commands_list_their_exit_codes_in_help() {
        use clap::CommandFactory;
        let mut cli = Cli::command();
        for path in [
            &["navigate"][..],
            &["loadtest"],
            &["study", "ilc-straight"],
            &["study", "fig7"],
        ] {
            let mut c = &mut cli;
            for p in path {
                c = c.find_subcommand_mut(p).expect("subcommand");
            }
            let help = c.render_long_help().to_string();
            assert!(
                help.contains("Exit codes (docs/exit-codes.md):") && help.contains("  3    "),
                "{path:?}: {help}"
            );
        }
    }
}
