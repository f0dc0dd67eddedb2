//! Studies that reproduce the paper's figures on the simulator, each a pure function from a
//! scenario to a result (tables, series for plots). They run the same role libraries the
//! pipeline runs ([`harness`]: sim + sensing + controller in one process, on the sim clock), so
//! a study is deterministic for its seed and as fast as the CPU allows.

pub mod calibration;
pub mod fig7_report;
pub mod fig_a1;
pub mod harness;
pub mod ilc_report;
pub mod ilc_study;
pub mod open_loop;
pub mod plan_report;
pub mod sweep;
pub mod table3;
