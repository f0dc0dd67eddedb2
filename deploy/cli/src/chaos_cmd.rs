//! `srs chaos SCENARIO`: the navigation run of `srs navigate` while roles are killed in turn
//! (SIGKILL, every role at least once, the link included) and one is frozen (SIGSTOP, found by
//! the supervisor from its silent heartbeat). The run must still reach the goal without a
//! collision; the table gives, per fault, the time from the signal to the role's first message
//! again, and the longest gap between gait commands.
//!
//! A plan that cannot fit the run is refused before anything starts (exit 2); the supervision
//! limits are raised for the run when the plan needs it (and said so); the run exits with
//! `srs`'s codes (docs/exit-codes.md), printing every check that failed (docs/supervision.md).
//! The fault injector, its plan and its checks are `srs_harness::chaos`.

use crate::navigate_cmd::{self, NavArgs};
use crate::outcome::{Code, Outcome};
use anyhow::Result;
use clap::Args;
use srs_harness::chaos::{self, ChaosConfig, MIN_INTERVAL_S, Monkey};

#[derive(Debug, Clone, Args)]
pub struct ChaosArgs {
    #[command(flatten)]
    pub nav: NavArgs,
    /// Wall seconds between faults, once the tracker follows the path (at least 0.5).
    #[arg(long, default_value_t = 3.0, value_parser = crate::outcome::positive, allow_negative_numbers = true)]
    pub interval: f64,
    /// Rounds over the roles (each round kills every role once).
    #[arg(long, default_value_t = 1)]
    pub rounds: u32,
    /// The role frozen with SIGSTOP once, after the first round of kills.
    #[arg(long, default_value = "planner")]
    pub stop_role: String,
}

pub fn run(a: &ChaosArgs) -> Result<()> {
    // The supervisor's errors (a role given up, a start that failed, a silent role killed) say
    // why a run went wrong; its per-restart notes are left to RUST_LOG. Roles inherit this.
    if std::env::var_os("RUST_LOG").is_none() {
        // SAFETY: no other thread exists yet (the pipeline starts below).
        unsafe { std::env::set_var("RUST_LOG", "warn,srs_supervisor=error") };
    }
    srs_runtime::init_tracing(srs_runtime::LogFormat::Text);
    if !(a.interval.is_finite() && a.interval >= MIN_INTERVAL_S) {
        return Err(Outcome::usage(format!(
            "--interval {}: must be at least {MIN_INTERVAL_S} s",
            a.interval
        ))
        .into());
    }
    if !(a.nav.speed.is_finite() && a.nav.speed > 0.0 && a.nav.speed <= 50.0) {
        return Err(Outcome::usage(format!("--speed {}: must be in (0, 50]", a.nav.speed)).into());
    }
    let (pipeline, producers) = navigate_cmd::pipeline(&a.nav)?;
    let cfg = ChaosConfig::new(a.interval, a.rounds, &a.stop_role, &producers);
    let mut monkey = Monkey::new(&cfg, producers.clone());
    let planned = chaos::planned_time_s(&navigate_cmd::scenario(&a.nav)?)?;
    let base = &pipeline.supervision;
    if let Err(why) = chaos::check_fits(&cfg, a.nav.speed, planned, base) {
        return Err(Outcome::usage(format!("chaos: {why}")).into());
    }
    let (supervision, note) = chaos::supervision_for(&monkey.plan, base);
    println!("{note}");
    let nav = NavArgs {
        supervision: Some(supervision.clone()),
        ..a.nav.clone()
    };
    let result = navigate_cmd::run_with(&nav, &mut monkey);
    print!("{}", chaos::report::faults_table(&monkey));
    let summary = result?;
    let out = navigate_cmd::out_dir(&a.nav)?;
    println!();
    let topics = chaos::account(&summary, &producers, &monkey);
    print!("{}", chaos::report::accounts_table(&topics));
    let accounted = topics.iter().all(|t| t.explained);
    let failed = chaos::verdict(&summary, &monkey, accounted);
    let outcome = chaos_outcome(summary.outcome, &failed);
    let code = outcome.as_ref().map_or(Code::Done, |o| o.code) as u8;
    println!();
    if failed.is_empty() {
        println!(
            "chaos: passed: goal reached, 0 collisions, every fault healed, every gap explained"
        );
    }
    for why in &failed {
        println!("chaos: FAILED (exit {code}): {why}");
    }
    let json = chaos::report::json(&summary, &monkey, &supervision, accounted, &failed, code);
    let file = out.join("chaos.json");
    crate::outfile::write(&file, serde_json::to_string_pretty(&json)?)?;
    println!("chaos report: {}", file.display());
    match outcome {
        Some(o) => Err(o.into()),
        None => Ok(()),
    }
}

/// The run's outcome when a check failed: timed out or interrupted as the navigation was
/// (`navigation`: its summary's `outcome`),
/// otherwise missed (exit 1); every failed check is in the reason.
fn chaos_outcome(navigation: &str, failed: &[String]) -> Option<Outcome> {
    if failed.is_empty() {
        return None;
    }
    let reason = format!("chaos: {}", failed.join("; "));
    Some(match navigation {
        "timed_out" => Outcome::timed_out(reason),
        "interrupted" => Outcome::interrupted(reason),
        _ => Outcome::missed(reason),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_failed_checks_pick_the_exit_code() {
        assert!(chaos_outcome("reached", &[]).is_none());
        let v = vec!["a topic had more or fewer publishers than its producer had restarts".into()];
        assert_eq!(
            chaos_outcome("reached", &v).map(|o| o.code),
            Some(Code::Missed)
        );
        let v = vec!["safe state: role planner given up (at 31.0 s)".to_string()];
        let o = chaos_outcome("timed_out", &v).unwrap();
        assert_eq!(o.code, Code::TimedOut);
        assert!(
            o.reason.starts_with("chaos: safe state: role planner"),
            "{o}"
        );
        assert_eq!(
            chaos_outcome("interrupted", &v).map(|o| o.code),
            Some(Code::Interrupted)
        );
    }
}
