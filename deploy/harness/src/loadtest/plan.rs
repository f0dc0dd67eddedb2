//! A request checked: its numbers, its pipelines, its configurations ([`combinations`]).

use super::Request;
use super::provenance::provenance;
use super::report::{Chain, Provenance, bytes};
use super::station::{check_station_template, station_max_snakes};
use anyhow::{Context, Result, bail};
use srs_loadgen::payload::{CLASSES, TELEMETRY_BYTES};
use srs_runtime::{WaitMode, iox_config};
use srs_supervisor::Pipeline;
use std::path::{Path, PathBuf};

/// A checked request: the configurations to run and everything the steps need.
#[derive(Debug)]
pub struct Plan {
    /// (chain, wait, rate, payload) of every configuration, in order.
    pub combos: Vec<(Chain, WaitMode, f64, usize)>,
    pub chains: Vec<Chain>,
    /// Most snakes the station chain can run (when it runs).
    pub station_max: Option<u16>,
    pub sweep: bool,
    pub snakes: u16,
    pub max_snakes: u16,
    pub refine: u32,
    pub retries: u32,
    pub duration_s: f64,
    pub poll_interval_us: u64,
    pub aligned: bool,
    pub raw_baseline: bool,
    pub budget_p99_ms: f64,
    pub(super) limit_us: f64,
    pub out: PathBuf,
    pub prefix: String,
    pub(super) loadgen: PathBuf,
    pub(super) bin_dir: PathBuf,
    pub(super) pipeline: PathBuf,
    pub(super) station_path: Option<PathBuf>,
    /// The station chain's template, when that chain runs.
    pub(super) station: Option<Pipeline>,
    pub(super) provenance: Provenance,
}

pub(super) fn check_numbers(r: &Request) -> Result<Vec<f64>> {
    if !(r.duration_s.is_finite() && r.duration_s >= 0.2 && r.duration_s <= 3600.0) {
        bail!("--duration {}: must be in [0.2, 3600] s", r.duration_s);
    }
    if r.snakes == 0 {
        bail!("--snakes must be at least 1");
    }
    if !(r.budget_p99_ms.is_finite() && r.budget_p99_ms > 0.0) {
        bail!("--budget-p99-ms {}: must be positive", r.budget_p99_ms);
    }
    let rates: Vec<f64> = match (&r.rates[..], r.sweep) {
        ([], true) => vec![60.0, 1000.0],
        ([], false) => vec![60.0],
        (v, _) => v.to_vec(),
    };
    if let Some(v) = rates
        .iter()
        .find(|v| !(v.is_finite() && **v > 0.0 && **v <= 100_000.0))
    {
        bail!("--rate {v}: must be in (0, 100000] Hz");
    }
    Ok(rates)
}

/// The station chain's template, checked against the payloads and the first count.
fn load_station(path: &Path, payloads: &[usize], snakes: u16) -> Result<Pipeline> {
    if let Some(&other) = payloads.iter().find(|&&b| b != TELEMETRY_BYTES) {
        bail!(
            "--chain station runs the real sensing, which reads only the real Telemetry \
             message: --payload {} is for the echo chain (use --payload telemetry)",
            bytes(other)
        );
    }
    let t = Pipeline::load(path).with_context(|| format!("pipeline {}", path.display()))?;
    check_station_template(&t)?;
    let max = station_max_snakes(&t);
    if snakes > max {
        bail!(
            "--chain station runs at most {max} snakes: every process publishes a heartbeat, and \
             the heartbeat service admits {} publishers",
            srs_msgs::Topic::Heartbeat.qos().max_publishers
        );
    }
    Ok(t)
}

/// Every (chain, wait, rate, payload), in that order of loops.
pub fn combinations(
    chains: &[Chain],
    waits: &[WaitMode],
    rates: &[f64],
    payloads: &[usize],
) -> Vec<(Chain, WaitMode, f64, usize)> {
    let mut combos = Vec::new();
    for &c in chains {
        for &w in waits {
            for &r in rates {
                combos.extend(payloads.iter().map(|&p| (c, w, r, p)));
            }
        }
    }
    combos
}

impl Plan {
    /// Checks `r`, loads its pipelines, creates the output directory and takes the provenance.
    pub fn new(r: &Request) -> Result<Self> {
        let rates = check_numbers(r)?;
        let payloads: Vec<usize> = if r.payload_series {
            CLASSES.to_vec()
        } else if r.payloads.is_empty() {
            vec![TELEMETRY_BYTES]
        } else {
            r.payloads.clone()
        };
        let mut waits = r.waits.clone();
        waits.dedup();
        let mut chains = r.chains.clone();
        chains.dedup();
        let station_path = chains
            .contains(&Chain::Station)
            .then(|| r.station_pipeline.clone());
        let station = match &station_path {
            Some(p) => Some(load_station(p, &payloads, r.snakes)?),
            None => None,
        };
        let loadgen = r.bin_dir.join("srs-loadgen");
        if !loadgen.is_file() {
            bail!(
                "{} not found: build it with `cargo build --workspace` (same profile as srs)",
                loadgen.display()
            );
        }
        Pipeline::load(&r.pipeline)
            .with_context(|| format!("pipeline {}", r.pipeline.display()))?;
        std::fs::create_dir_all(&r.out).with_context(|| format!("creating {}", r.out.display()))?;
        iox_config(&r.prefix)?;
        let repo = r
            .pipeline
            .canonicalize()
            .ok()
            .and_then(|p| Some(p.parent()?.parent()?.parent()?.to_owned()))
            .unwrap_or_else(|| PathBuf::from("."));
        Ok(Self {
            combos: combinations(&chains, &waits, &rates, &payloads),
            chains,
            station_max: station.as_ref().map(station_max_snakes),
            sweep: r.sweep,
            snakes: r.snakes,
            max_snakes: r.max_snakes,
            refine: r.refine,
            retries: r.retries,
            duration_s: r.duration_s,
            poll_interval_us: r.poll_interval_us,
            aligned: r.aligned,
            raw_baseline: r.raw_baseline,
            budget_p99_ms: r.budget_p99_ms,
            limit_us: r.budget_p99_ms * 1000.0,
            out: r.out.clone(),
            prefix: r.prefix.clone(),
            loadgen,
            bin_dir: r.bin_dir.clone(),
            pipeline: r.pipeline.clone(),
            station_path,
            station,
            provenance: provenance(&repo),
        })
    }

    /// Phases of one step: the baseline (unless left out) and the pipeline.
    pub fn phases_per_step(&self) -> u64 {
        if self.raw_baseline { 2 } else { 1 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn combinations_loop_chains_then_waits_rates_payloads() {
        let c = combinations(
            &[Chain::Echo, Chain::Station],
            &[WaitMode::Poll, WaitMode::Event],
            &[60.0],
            &[64, 224],
        );
        assert_eq!(c.len(), 8);
        assert_eq!(c[0], (Chain::Echo, WaitMode::Poll, 60.0, 64));
        assert_eq!(c[1], (Chain::Echo, WaitMode::Poll, 60.0, 224));
        assert_eq!(c[2], (Chain::Echo, WaitMode::Event, 60.0, 64));
        assert_eq!(c[7], (Chain::Station, WaitMode::Event, 60.0, 224));
        assert!(combinations(&[Chain::Echo], &[], &[60.0], &[64]).is_empty());
    }

    #[test]
    fn a_request_is_checked_before_anything_runs() {
        let r = Request {
            snakes: 1,
            rates: Vec::new(),
            duration_s: 1.0,
            payloads: Vec::new(),
            payload_series: false,
            waits: vec![WaitMode::Event],
            poll_interval_us: 200,
            sweep: false,
            max_snakes: 1024,
            budget_p99_ms: 5.0,
            refine: 2,
            retries: 2,
            raw_baseline: true,
            aligned: false,
            chains: vec![Chain::Echo],
            pipeline: PathBuf::from("/nowhere/loadtest.toml"),
            station_pipeline: PathBuf::from("/nowhere/loadtest-station.toml"),
            out: PathBuf::from("/nowhere/out"),
            prefix: "lt_test_".into(),
            bin_dir: PathBuf::from("/nowhere"),
        };
        let err = |r: &Request| format!("{:#}", Plan::new(r).unwrap_err());
        assert_eq!(check_numbers(&r).unwrap(), [60.0]);
        assert_eq!(
            check_numbers(&Request {
                sweep: true,
                ..r.clone()
            })
            .unwrap(),
            [60.0, 1000.0]
        );
        let e = err(&Request {
            duration_s: 0.1,
            ..r.clone()
        });
        assert!(e.contains("--duration 0.1"), "{e}");
        assert!(
            err(&Request {
                snakes: 0,
                ..r.clone()
            })
            .contains("--snakes")
        );
        assert!(
            err(&Request {
                budget_p99_ms: -1.0,
                ..r.clone()
            })
            .contains("--budget-p99-ms")
        );
        let e = err(&Request {
            rates: vec![60.0, 2e5],
            ..r.clone()
        });
        assert!(e.contains("--rate 200000"), "{e}");
        let e = err(&Request {
            chains: vec![Chain::Station],
            payloads: vec![64],
            ..r.clone()
        });
        assert!(e.contains("--payload 64 B is for the echo chain"), "{e}");
        assert!(err(&r).contains("/nowhere/srs-loadgen not found"));
    }
}
