//! `srs graph PIPELINE`: the topics a pipeline declares, who produces and who subscribes them
//! (text, Graphviz DOT, or an SVG drawn in layers by start order).

use anyhow::{Context, Result, anyhow};
use srs_supervisor::{Pipeline, PipelineError};
use std::path::PathBuf;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Role → topics → roles.
    Text,
    /// Graphviz DOT (`| dot -Tsvg`).
    Dot,
    /// An SVG drawn here (layers by start order); needs --out.
    Svg,
}

#[derive(clap::Args)]
pub struct GraphArgs {
    /// The pipeline file.
    pub pipeline: PathBuf,
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
    /// Write to this file instead of stdout (an `.svg` name draws the SVG).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(a: &GraphArgs) -> Result<()> {
    let p = Pipeline::load(&a.pipeline).map_err(|e| match e {
        // The other errors name the file already.
        PipelineError::Invalid { .. } => anyhow!("pipeline file {}: {e}", a.pipeline.display()),
        other => other.into(),
    })?;
    let svg = a.format == Format::Svg
        || a.out
            .as_ref()
            .is_some_and(|o| o.extension().is_some_and(|e| e == "svg"));
    let label = |e: PipelineError| anyhow!("pipeline file {}: {e}", a.pipeline.display());
    if svg {
        let Some(out) = &a.out else {
            return Err(crate::outcome::Outcome::usage("--format svg needs --out FILE.svg").into());
        };
        let layout = p.graph_layout().map_err(label)?;
        let layout = srs_plots::graph::Layout {
            nodes: (layout.nodes.into_iter())
                .map(|n| srs_plots::graph::Placed {
                    name: n.name,
                    implementation: n.implementation,
                    layer: n.layer,
                    row: n.row,
                })
                .collect(),
            edges: (layout.edges.into_iter())
                .map(|(a, topic, b, history)| (a, topic.to_string(), b, history))
                .collect(),
            layers: layout.layers,
            rows: layout.rows,
        };
        crate::outfile::write_svg(out, srs_plots::graph::svg(&layout, &p.name))
            .with_context(|| format!("drawing the graph of pipeline {:?}", p.name))?;
        println!(
            "srs graph: drew {} ({} roles)",
            out.display(),
            p.roles.len()
        );
        return Ok(());
    }
    let text = match a.format {
        Format::Dot => p.graph_dot(),
        _ => p.graph_text(),
    }
    .map_err(label)?;
    match &a.out {
        Some(out) => {
            crate::outfile::write(out, &text)?;
            println!("srs graph: wrote {}", out.display());
        }
        None => print!("{text}"),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_every_shipped_pipeline() {
        let dir = std::env::temp_dir().join(format!("srs-graph-cmd-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let pipelines = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../pipelines");
        for name in [
            "navigate.toml",
            "loadtest-station.toml",
            "fleet-monitor.toml",
        ] {
            let out = dir.join(name.replace(".toml", ".svg"));
            let a = GraphArgs {
                pipeline: pipelines.join(name),
                format: Format::Text,
                out: Some(out.clone()),
            };
            run(&a).unwrap();
            let svg = std::fs::read_to_string(&out).unwrap();
            assert!(
                svg.starts_with("<svg")
                    && svg.contains("controller") == (name != "fleet-monitor.toml"),
                "{name}"
            );
        }
        let a = GraphArgs {
            pipeline: pipelines.join("sim.toml"),
            format: Format::Svg,
            out: None,
        };
        let e = run(&a).unwrap_err();
        assert_eq!(
            e.downcast_ref::<crate::outcome::Outcome>().map(|o| o.code),
            Some(crate::outcome::Code::Usage)
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
