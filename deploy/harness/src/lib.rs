//! The engines behind the `srs` command line, as a library: what the CLI runs (a load test, a
//! navigation run and its score, a fault plan) lives here so it can be called and tested without
//! parsing arguments or printing. The CLI parses, calls, prints and plots.

pub mod chaos;
pub mod control;
pub mod live;
pub mod loadtest;
pub mod navigate;
pub mod outfile;
pub mod ps;
pub mod recording;
pub mod replay;
