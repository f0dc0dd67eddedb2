//! Live inspection of a running prefix (`srs topics`, `echo`, `hz`, `nodes`, `fil`): the
//! arguments, and the tables and lines printed from [`srs_harness::live`].

use anyhow::Result;
use clap::Args;
use srs_harness::live::{self, Seen};

#[derive(Debug, Clone, Args)]
pub struct LiveArgs {
    /// iceoryx2 prefix of the pipeline to inspect.
    #[arg(long, default_value = "srs_", env = "SRS_PREFIX", value_parser = srs_runtime::parse_prefix)]
    pub prefix: String,
    /// Snake for topic names given without one.
    #[arg(long, default_value_t = 0, env = "SRS_SNAKE")]
    pub snake: u16,
}

/// The prefix of a running pipeline, for the commands that look at or act on all of it (no
/// snake: they are not per snake).
#[derive(Debug, Clone, Args)]
pub struct PrefixArgs {
    /// iceoryx2 prefix of the pipeline.
    #[arg(long, default_value = "srs_", env = "SRS_PREFIX", value_parser = srs_runtime::parse_prefix)]
    pub prefix: String,
}

pub fn topics(live: &PrefixArgs) -> Result<()> {
    let rows = live::topics(&live.prefix)?;
    println!(
        "{:<28} {:<17} {:<22} {:>6} {:>5} {:>5} {:>5}  {:<24} BRIDGED",
        "SERVICE", "PATTERN", "TYPE", "BYTES", "PUBS", "SUBS", "NODES", "OWNER"
    );
    for r in rows {
        let (pubs, subs, bridged) = r
            .ports
            .map_or(("-".into(), "-".into(), String::new()), |p| {
                (
                    p.publishers.to_string(),
                    p.subscribers.to_string(),
                    p.bridged,
                )
            });
        let (name, pattern, ty, size, nodes, owner) =
            (r.name, r.pattern, r.ty, r.size, r.nodes, r.owner);
        println!(
            "{name:<28} {pattern:<17} {ty:<22} {size:>6} {pubs:>5} {subs:>5} {nodes:>5}  {owner:<24} {bridged}"
        );
    }
    Ok(())
}

pub fn echo(
    live: &LiveArgs,
    topic: &str,
    json: bool,
    count: Option<u64>,
    timeout: Option<f64>,
) -> Result<()> {
    live::echo(
        &live.prefix,
        topic,
        live.snake,
        count,
        timeout,
        &mut |seen| match seen {
            Seen::Message(v) if json => println!("{v}"),
            Seen::Message(v) => println!("{}", live::to_text(v)),
            Seen::Quiet(service) => eprintln!(
                "no messages on {service} yet; waiting (is anything publishing it? see `srs topics`)"
            ),
        },
    )
}

pub fn hz(live: &LiveArgs, topic: &str, duration: Option<f64>, json: bool) -> Result<()> {
    let f = |s: &serde_json::Value, k: &str| s[k].as_f64().unwrap_or(0.0);
    let mut each_second = |s: &serde_json::Value| {
        println!(
            "{}: {:.2} Hz  jitter {:.3} ms  interval min {:.3} / max {:.3} ms  lost {} (total)",
            s["topic"].as_str().unwrap_or(""),
            f(s, "rate_hz"),
            f(s, "jitter_ms"),
            f(s, "min_interval_ms"),
            f(s, "max_interval_ms"),
            s["lost"]
        );
    };
    let every = (!json).then_some(&mut each_second as &mut dyn FnMut(&serde_json::Value));
    let s = live::hz(&live.prefix, topic, live.snake, duration, every)?;
    if json {
        println!("{s}");
    } else {
        println!(
            "summary {}: {} messages, {:.2} Hz, jitter {:.3} ms, lost {}, duplicated {}, out of order {}",
            s["topic"].as_str().unwrap_or(""),
            s["messages"],
            f(&s, "rate_hz"),
            f(&s, "jitter_ms"),
            s["lost"],
            s["duplicated"],
            s["out_of_order"]
        );
    }
    Ok(())
}

pub fn nodes(live: &PrefixArgs) -> Result<()> {
    let rows = live::nodes(&live.prefix)?;
    println!("{:<28} {:>8} {:<8} EXECUTABLE", "NODE", "PID", "STATE");
    for r in rows {
        let (name, pid, state, exe) = (r.name, r.pid, r.state, r.exe);
        println!("{name:<28} {pid:>8} {state:<8} {exe}");
    }
    Ok(())
}

/// A fault for the firmware-in-the-loop robot (`srs-sim --fil-link`).
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum FilFault {
    /// Pull the robot's serial cable out, or plug it back in if it is out.
    Cut,
    /// A burst of line noise both ways (its size is the robot's --fil-noise-bytes).
    Noise,
}

/// Sends the fault's signal to the robot of `live.snake`.
pub fn fil(live: &LiveArgs, fault: FilFault) -> Result<()> {
    let signal = match fault {
        FilFault::Cut => libc::SIGUSR1,
        FilFault::Noise => libc::SIGUSR2,
    };
    let pid = live::signal_fil_robot(&live.prefix, live.snake, signal)?;
    println!("{fault:?} sent to the robot, pid {pid}; its log tells what it did");
    Ok(())
}
