//! Running a plan: every configuration in turn, a plain step or a sweep over snakes with its
//! retries, and the report with its goals.

use super::Host;
use super::goals;
use super::plan::Plan;
use super::provenance::loadavg;
use super::report::{Chain, Report, Settings, Spec, StepResult, SweepResult};
use super::search::Search;
use super::step::{Env, run_step};
use std::sync::atomic::{AtomicBool, Ordering};

impl Plan {
    /// Runs every configuration (swept over snakes if asked) until done or `interrupted`, and
    /// returns the report with the goals evaluated.
    pub fn run(self, host: &dyn Host, interrupted: &AtomicBool) -> Report {
        let env = Env {
            plan: &self,
            host,
            interrupted,
        };
        let mut steps = Vec::new();
        let mut sweeps = Vec::new();
        for &(chain, wait, rate_hz, payload_bytes) in &self.combos {
            let spec = |snakes| Spec {
                snakes,
                rate_hz,
                payload_bytes,
                wait,
                chain,
            };
            if self.sweep {
                let max = match (chain, self.station_max) {
                    (Chain::Station, Some(m)) => self.max_snakes.min(m),
                    _ => self.max_snakes,
                };
                let Some((search, why)) = self.sweep_one(&env, &spec, max, &mut steps) else {
                    break;
                };
                sweeps.push(SweepResult {
                    chain,
                    max_snakes: max,
                    rate_hz,
                    payload_bytes,
                    wait,
                    largest_held: search.held,
                    first_broken: search.broken,
                    broken_reason: why,
                });
            } else {
                let r = run_step(&env, spec(self.snakes), steps.len());
                host.step_done(&r);
                steps.push(r);
                if interrupted.load(Ordering::Relaxed) {
                    break;
                }
            }
        }
        self.report(steps, sweeps, interrupted.load(Ordering::Relaxed))
    }

    /// One configuration's sweep over snakes: the search and why its first broken count broke;
    /// `None` when interrupted (at once).
    fn sweep_one(
        &self,
        env: &Env,
        spec: &dyn Fn(u16) -> Spec,
        max: u16,
        steps: &mut Vec<StepResult>,
    ) -> Option<(Search, Option<String>)> {
        let mut search = Search::new(self.snakes, max, self.refine);
        // Why each count that broke did.
        let mut reasons: Vec<(u16, Option<String>)> = Vec::new();
        while let Some(n) = search.next() {
            let mut attempt = 0;
            let held = loop {
                let mut r = run_step(env, spec(n), steps.len());
                r.attempt = attempt;
                env.host.step_done(&r);
                let held = r.budget.held;
                let why = r.budget.reason.clone();
                steps.push(r);
                if env.interrupted.load(Ordering::Relaxed) {
                    return None;
                }
                if held || attempt >= self.retries {
                    if !held {
                        reasons.push((n, why));
                    }
                    break held;
                }
                attempt += 1;
                env.host.more_phases(self.phases_per_step());
                env.host.retrying(attempt + 1, self.retries + 1);
            };
            search.record(n, held);
            if search.next().is_some() {
                env.host.more_phases(self.phases_per_step());
            }
        }
        let why = reasons
            .into_iter()
            .find(|(n, _)| Some(*n) == search.broken)
            .and_then(|(_, r)| r);
        Some((search, why))
    }

    fn report(self, steps: Vec<StepResult>, sweeps: Vec<SweepResult>, interrupted: bool) -> Report {
        let mut provenance = self.provenance;
        provenance.loadavg_end = loadavg();
        Report {
            provenance,
            settings: Settings {
                duration_s: self.duration_s,
                poll_interval_us: self.poll_interval_us,
                spread: !self.aligned,
                sweep: self.sweep,
                max_snakes: self.max_snakes,
                budget_p99_ms: self.budget_p99_ms,
                refine: self.refine,
                retries: self.retries,
                raw_baseline: self.raw_baseline,
                chains: self.chains,
                pipeline_file: self.pipeline.display().to_string(),
                station_pipeline_file: self.station_path.map(|p| p.display().to_string()),
                prefix: self.prefix,
            },
            goals: goals::evaluate(&goals::ISSUE_9, &steps, &sweeps),
            steps,
            sweeps,
            interrupted,
        }
    }
}
