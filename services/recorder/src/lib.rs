//! The recorder role's library: ros2msg schemas of the payloads, the MCAP writer (raw fixed-layout
//! bytes as little-endian CDR, one channel per service, per-topic seq gaps, chunks closed by size
//! and at least once a second) and the reader `srs info` uses, which also reads a file cut short.
//! No IPC: the `srs-recorder` binary is in shell/.

pub mod schema;
