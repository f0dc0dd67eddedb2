//! The SVG figures of `srs`, drawn in memory from data and returned as text (the CLI writes the
//! files): panels of lines and points ([`panel`]), the load test's latency charts ([`latency`]),
//! the navigation picture ([`navigate`]), the studies' figures ([`studies`]) and a pipeline's
//! graph ([`graph`]).

pub mod graph;
pub mod latency;
pub mod navigate;
pub mod panel;
pub mod studies;

pub use panel::{Panel, Series, Style, angles_panel, svg, svg_grid};
