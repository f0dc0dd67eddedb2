//! One step of a load test: its directory, the baseline and the pipeline, and the verdicts.

use super::pipeline::run_pipeline;
use super::provenance::loadavg;
use super::raw::run_raw;
use super::report::{Spec, StepResult};
use super::verdict::{baseline_broke, budget, ratios};
use super::{Host, Plan};
use anyhow::{Context, Result, bail};
use srs_runtime::{CommonArgs, LogFormat, WaitMode};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// What the runs of a step share: the plan, the caller, the interrupt flag.
pub(super) struct Env<'a> {
    pub plan: &'a Plan,
    pub host: &'a dyn Host,
    /// Ctrl-C or SIGTERM: stop the phase, keep what was measured, write the report.
    pub interrupted: &'a AtomicBool,
}

impl Env<'_> {
    pub fn common(&self, prefix: &str, wait: WaitMode) -> CommonArgs {
        CommonArgs {
            prefix: prefix.to_owned(),
            wait,
            poll_interval_us: self.plan.poll_interval_us,
            log_format: LogFormat::Text,
            ..CommonArgs::default()
        }
    }

    pub fn check_interrupt(&self) -> Result<()> {
        if self.interrupted.load(Ordering::Relaxed) {
            bail!("interrupted");
        }
        Ok(())
    }

    pub fn set_phase(&self, spec: &Spec, phase: &str, since: Instant) {
        self.host.progress(&format!(
            "{} — {phase} {:.1} s",
            spec.label(),
            since.elapsed().as_secs_f64()
        ));
    }
}

pub(super) fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// Files of `prefix` left in /dev/shm or under /tmp/iceoryx2.
pub(super) fn leftovers(prefix: &str) -> Vec<String> {
    fn walk(dir: &Path, prefix: &str, found: &mut Vec<String>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if e.file_name().to_string_lossy().starts_with(prefix) {
                found.push(p.display().to_string());
            } else if p.is_dir() {
                walk(&p, prefix, found);
            }
        }
    }
    let mut found = Vec::new();
    walk(Path::new("/dev/shm"), prefix, &mut found);
    walk(Path::new("/tmp/iceoryx2"), prefix, &mut found);
    found
}

/// One memcpy of `n` bytes here, µs (median of a few rounds).
fn memcpy_us(n: usize) -> f64 {
    let src = vec![0x5au8; n];
    let mut dst = vec![0u8; n];
    let reps = ((64usize << 20) / n.max(1)).clamp(1, 10_000);
    let mut rounds: Vec<f64> = (0..9)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..reps {
                dst.copy_from_slice(std::hint::black_box(&src));
                std::hint::black_box(&mut dst);
            }
            t.elapsed().as_secs_f64() * 1e6 / reps as f64
        })
        .collect();
    rounds.sort_by(f64::total_cmp);
    rounds[rounds.len() / 2]
}

/// One step: the baseline (unless left out), then the pipeline, each in its own prefix; what
/// failed is in the result, with the verdicts.
pub(super) fn run_step(env: &Env, spec: Spec, k: usize) -> StepResult {
    let (out, limit_us) = (&env.plan.out, env.plan.limit_us);
    let dir = out.join("runs").join(spec.dir_name(k));
    let loadavg_before = loadavg();
    let mut result = StepResult {
        spec,
        duration_s: env.plan.duration_s,
        poll_interval_us: env.plan.poll_interval_us,
        spread: !env.plan.aligned,
        loadavg_before,
        raw: None,
        raw_error: None,
        pipeline: None,
        pipeline_error: None,
        ratio_to_raw: None,
        budget: budget(None, None, limit_us),
        memcpy_us: memcpy_us(spec.payload_bytes),
        dir: dir.display().to_string(),
        attempt: 0,
    };
    if let Err(e) = std::fs::create_dir_all(&dir) {
        result.pipeline_error = Some(format!("creating {}: {e}", dir.display()));
        result.budget = budget(None, result.pipeline_error.as_deref(), limit_us);
        return result;
    }
    if env.plan.raw_baseline {
        match run_raw(env, &spec, &dir, &format!("{}{k}r_", env.plan.prefix)) {
            Ok(r) => result.raw = Some(r),
            Err(e) => result.raw_error = Some(format!("{e:#}")),
        }
        env.host.phase_done();
    }
    let pipeline = match env.check_interrupt() {
        Ok(()) => run_pipeline(env, &spec, &dir, &format!("{}{k}p_", env.plan.prefix)),
        Err(e) => Err(e),
    };
    match pipeline {
        Ok(p) => result.pipeline = Some(p),
        Err(e) => result.pipeline_error = Some(format!("{e:#}")),
    }
    env.host.phase_done();
    if let (Some(p), Some(r)) = (&result.pipeline, &result.raw) {
        result.ratio_to_raw = ratios(p, r);
    }
    result.budget = budget(
        result.pipeline.as_ref(),
        result.pipeline_error.as_deref(),
        limit_us,
    );
    result.budget.baseline_broke = baseline_broke(result.raw.as_ref(), limit_us);
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memcpy_costs_grow_with_size() {
        let small = memcpy_us(64);
        let big = memcpy_us(1 << 20);
        assert!(small > 0.0 && big > small, "{small} µs vs {big} µs");
    }
}
