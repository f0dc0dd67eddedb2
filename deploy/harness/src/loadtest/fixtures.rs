//! Results to test with, for the tests of the engine and of what prints and plots its report
//! (feature `fixtures`).

use super::account::totals;
use super::provenance::provenance;
use super::report::{
    Chain, Origins, PipelineResult, RawResult, Report, Settings, Spec, StepResult, TopicAccount,
    Totals,
};
use super::verdict::budget;
use srs_loadgen::Percentiles;
use srs_runtime::WaitMode;
use std::path::Path;

pub fn pct(p50: f64, p99: f64) -> Percentiles {
    Percentiles {
        count: 100,
        mean_us: p50,
        p50_us: p50,
        p90_us: p99,
        p99_us: p99,
        p999_us: p99,
        max_us: p99,
        spectrum: vec![[0.5, p50], [0.99, p99]],
    }
}

pub fn pipeline(e2e_p99: f64, lost: u64) -> PipelineResult {
    let topics = vec![TopicAccount {
        topic: "srs/0/telemetry".into(),
        sent: 100,
        received: 100 - lost,
        lost,
        duplicated: 0,
        out_of_order: 0,
        publishers: 1,
        corrupt: 0,
        unaccounted: 0,
    }];
    PipelineResult {
        chain: Chain::Echo,
        source_to_relay: Some(pct(20.0, 60.0)),
        source_to_relay_transport: Some(pct(10.0, 30.0)),
        intended_to_state: None,
        link_to_sensing: None,
        sensing_to_controller: None,
        relay_to_sink: pct(12.0, 40.0),
        end_to_end: pct(40.0, e2e_p99),
        end_to_end_published: pct(30.0, e2e_p99),
        origins: Origins {
            sent: 100,
            answered: 100,
            ..Origins::default()
        },
        send_lag: pct(5.0, 10.0),
        payload_type: "t".into(),
        totals: totals(&topics),
        topics,
        processes: Vec::new(),
        startup_s: 0.0,
        restarts: 0,
        leftovers: Vec::new(),
    }
}

pub fn raw_result() -> RawResult {
    RawResult {
        hop: pct(10.0, 30.0),
        hop_transport: pct(5.0, 20.0),
        send_lag: pct(1.0, 2.0),
        payload_type: "r".into(),
        topics: Vec::new(),
        totals: Totals::default(),
        processes: Vec::new(),
        leftovers: Vec::new(),
    }
}

pub fn report(specs: &[(u16, usize)], sweep: bool) -> Report {
    let steps = specs
        .iter()
        .enumerate()
        .map(|(k, &(snakes, payload_bytes))| StepResult {
            spec: Spec {
                snakes,
                rate_hz: 60.0,
                payload_bytes,
                wait: WaitMode::Event,
                chain: Chain::Echo,
            },
            duration_s: 1.0,
            poll_interval_us: 200,
            spread: true,
            loadavg_before: None,
            raw: Some(raw_result()),
            raw_error: None,
            pipeline: Some(pipeline(100.0 * (k + 1) as f64, 0)),
            pipeline_error: None,
            ratio_to_raw: None,
            budget: budget(None, None, 5_000.0),
            memcpy_us: payload_bytes as f64 / 20_000.0,
            dir: String::new(),
            attempt: 0,
        })
        .collect();
    Report {
        provenance: provenance(Path::new(".")),
        settings: Settings {
            duration_s: 1.0,
            poll_interval_us: 200,
            spread: true,
            sweep,
            max_snakes: 1024,
            budget_p99_ms: 5.0,
            refine: 0,
            retries: 0,
            raw_baseline: true,
            chains: vec![Chain::Echo],
            pipeline_file: String::new(),
            station_pipeline_file: None,
            prefix: String::new(),
        },
        steps,
        sweeps: Vec::new(),
        goals: Vec::new(),
        interrupted: false,
    }
}
