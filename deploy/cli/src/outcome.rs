//! What `srs` exits with (the table is docs/exit-codes.md, and each judging command's `--help`),
//! and the flag values every command shares the checks of.
//!
//! A run that worked but did not do what was asked (goal missed, budget broken, a reproduction
//! check failed) is not an error in the program: the command returns an [`Outcome`] as its error,
//! after printing its summary, and `main` exits with the outcome's code and reason.

use std::process::ExitCode;

/// The exit codes of `srs`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Code {
    /// The run did what was asked.
    Done = 0,
    /// The run finished but missed what was asked (goal, budget, a check).
    Missed = 1,
    /// Usage: clap refused a flag, or the flags together ask for what cannot be done (a chaos
    /// fault plan that does not fit the run).
    Usage = 2,
    /// A deadline passed before the run finished.
    TimedOut = 3,
    /// Bad input, a file that could not be read or written, IPC or a process failed.
    Error = 4,
    /// Stopped by Ctrl-C (SIGINT) before it finished.
    Interrupted = 130,
}

/// The exit-code table for a command's `--help`; `what` says what 0 and 1 mean for it.
macro_rules! exit_help {
    ($done:literal, $missed:literal, $timeout:literal) => {
        concat!(
            "Exit codes (docs/exit-codes.md):\n",
            "  0    ",
            $done,
            "\n  1    ",
            $missed,
            "\n  2    usage: a flag or argument clap refused (e.g. a negative duration)\n",
            "  3    ",
            $timeout,
            "\n  4    error: bad input, a file that could not be read or written (named), IPC\n",
            "  130  interrupted (Ctrl-C)"
        )
    };
}

pub const NAVIGATE_EXIT: &str = exit_help!(
    "the goal was reached within the scenario's tolerances with 0 collision samples",
    "the run ended but missed: goal missed by d m (or heading), a collision, the tracker \
     failed, the planner found no path, or the safe state was reached (the reason is printed and \
     in summary.json as \"failure\")",
    "timed out: --timeout sim seconds passed after the plan before the tracker finished, or the \
     roles were not ready within 60 s"
);

pub const CHAOS_EXIT: &str = exit_help!(
    "the goal was reached with 0 collisions, every planned fault was sent and healed, and every \
     sequence gap is explained by a restart",
    "a check failed: the safe state, the goal missed or a collision, a fault not sent or healed, \
     an unexplained gap (each printed as `chaos: FAILED`); 2 also: a fault plan that cannot fit \
     the run, refused up front (docs/supervision.md)",
    "the navigation timed out"
);

pub const LOADTEST_EXIT: &str = exit_help!(
    "every step held the budget (p99 end to end ≤ --budget-p99-ms, nothing lost); with --sweep: \
     the sweep ran and at least the first snake count held. The goals printed under \"goals\" \
     are measured, not asserted: they do not change the exit code",
    "a step broke the budget (plain run), or no count held (--sweep)",
    "not used (a step past its deadline is a failed step: 4)"
);

pub const STUDY_EXIT: &str = exit_help!(
    "the study ran and wrote its outputs, and, for ilc-straight, its reproduction checks passed \
     (8 amplitudes within ±5 % by the 5th learning period, drift reduction ≥ 80 %); ilc-vs-pid \
     and fig7 measure without a pass/fail target",
    "ilc-straight: a reproduction check failed (the table says which)",
    "not used"
);

pub const REPLAY_EXIT: &str = exit_help!(
    "replayed; with --diff: every replaced topic's live outputs equal the recorded ones (count and \
     every compared field). 4 also: refused, a live producer of a topic replay would publish \
     already runs in the prefix (named)",
    "--diff: a replaced topic differs (the table says where first and by how much)",
    "not used"
);

/// Every other command: 0 done, 2 usage, 4 error.
pub const OTHER_EXIT: &str = "Exit codes (docs/exit-codes.md): 0 done, 2 usage, 4 error \
     (bad input, a file that could not be read or written, IPC), 130 interrupted";

/// A run that ended without doing what was asked, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outcome {
    pub code: Code,
    pub reason: String,
}

impl Outcome {
    pub fn missed(reason: impl Into<String>) -> Self {
        Self {
            code: Code::Missed,
            reason: reason.into(),
        }
    }
    pub fn usage(reason: impl Into<String>) -> Self {
        Self {
            code: Code::Usage,
            reason: reason.into(),
        }
    }
    pub fn timed_out(reason: impl Into<String>) -> Self {
        Self {
            code: Code::TimedOut,
            reason: reason.into(),
        }
    }
    pub fn interrupted(reason: impl Into<String>) -> Self {
        Self {
            code: Code::Interrupted,
            reason: reason.into(),
        }
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.reason)
    }
}

impl std::error::Error for Outcome {}

/// The exit code of a command's result; an error is reported on stderr first.
pub fn exit(result: anyhow::Result<()>) -> ExitCode {
    let e = match result {
        Ok(()) => return ExitCode::SUCCESS,
        Err(e) => e,
    };
    let code = match e.downcast_ref::<Outcome>() {
        Some(o) => {
            eprintln!("srs: {}", o.reason);
            o.code
        }
        None => {
            eprintln!("Error: {e:?}");
            Code::Error
        }
    };
    ExitCode::from(code as u8)
}

/// The value parser of every duration, timeout and rate flag: a positive, finite number.
/// clap names the flag and the value: `invalid value '-3' for '--duration <DURATION>': …`.
pub fn positive(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        Ok(_) => Err("must be a positive, finite number".into()),
        Err(e) => Err(format!("not a number ({e})")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positive_refuses_negative_zero_and_non_finite() {
        assert_eq!(positive("2.5"), Ok(2.5));
        assert_eq!(positive("1e-3"), Ok(1e-3));
        for bad in ["-3", "0", "-0", "nan", "NaN", "inf", "-inf", "1e999"] {
            assert_eq!(
                positive(bad),
                Err("must be a positive, finite number".into()),
                "{bad}"
            );
        }
        assert!(positive("three").unwrap_err().starts_with("not a number"));
    }

    #[test]
    fn an_outcome_exits_with_its_code_and_any_other_error_with_4() {
        let code = |r: anyhow::Result<()>| format!("{:?}", exit(r));
        assert_eq!(code(Ok(())), format!("{:?}", ExitCode::from(0)));
        assert_eq!(
            code(Err(Outcome::missed("goal missed by 0.4 m").into())),
            format!("{:?}", ExitCode::from(1))
        );
        assert_eq!(
            code(Err(Outcome::timed_out("timed out").into())),
            format!("{:?}", ExitCode::from(3))
        );
        let wrapped = anyhow::Error::from(Outcome::missed("x")).context("in navigate");
        assert_eq!(code(Err(wrapped)), format!("{:?}", ExitCode::from(1)));
        assert_eq!(
            code(Err(anyhow::anyhow!("writing out/x.csv: disk full"))),
            format!("{:?}", ExitCode::from(4))
        );
    }
}
