//! A pipeline's graph drawn in layers by start order (the layout is the supervisor's
//! `Pipeline::graph_layout`, handed over as plain data).

use anyhow::{Result, anyhow};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// A placed box: a role (or the producer outside the pipeline) in its layer and row.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Placed {
    pub name: String,
    /// The implementation, for a role.
    pub implementation: Option<String>,
    pub layer: usize,
    pub row: usize,
}

/// Boxes and edges to draw.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Layout {
    pub nodes: Vec<Placed>,
    /// `(from node, topic, to node, history)`, node indices into `nodes`.
    pub edges: Vec<(usize, String, usize, bool)>,
    pub layers: usize,
    pub rows: usize,
}

const BOX: (i32, i32) = (150, 44);
const GAP: (i32, i32) = (130, 46);
const MARGIN: i32 = 40;

fn centre(layer: usize, row: usize) -> (i32, i32) {
    (
        MARGIN + layer as i32 * (BOX.0 + GAP.0) + BOX.0 / 2,
        MARGIN + 30 + row as i32 * (BOX.1 + GAP.1) + BOX.1 / 2,
    )
}

/// The SVG of pipeline `name`'s graph: boxes in columns by layer, an arrow per edge labelled
/// with its topic (grey: history).
pub fn svg(l: &Layout, name: &str) -> Result<String> {
    let w = 2 * MARGIN + l.layers as i32 * (BOX.0 + GAP.0) - GAP.0;
    let h = 2 * MARGIN + 30 + l.rows as i32 * (BOX.1 + GAP.1) - GAP.1;
    let size = (w.max(300) as u32, h.max(160) as u32);
    crate::svg_grid(size, 1, 1, &[l], |area, l| {
        let e = |e: DrawingAreaErrorKind<_>| anyhow!("{e}");
        let font = ("sans-serif", 13).into_font();
        let small = ("sans-serif", 11).into_font();
        area.draw(&Text::new(
            format!("pipeline {name}"),
            (MARGIN, 16),
            font.clone(),
        ))
        .map_err(e)?;
        for (k, (from, topic, to, history)) in l.edges.iter().enumerate() {
            let (from, to, history) = (*from, *to, *history);
            let (a, b) = (&l.nodes[from], &l.nodes[to]);
            let (ax, ay) = centre(a.layer, a.row);
            let (bx, by) = centre(b.layer, b.row);
            let colour = if history {
                RGBColor(150, 150, 150)
            } else {
                BLACK
            };
            // Forward: right side to left side; backward or within a layer: under the boxes.
            let pts = if b.layer > a.layer {
                vec![(ax + BOX.0 / 2, ay), (bx - BOX.0 / 2, by)]
            } else {
                let drop = MARGIN / 2 + (k as i32 % 4) * 6;
                let low = ay.max(by) + BOX.1 / 2 + drop;
                vec![
                    (ax, ay + BOX.1 / 2),
                    (ax, low),
                    (bx + 8, low),
                    (bx + 8, by + BOX.1 / 2),
                ]
            };
            area.draw(&PathElement::new(pts.clone(), colour.stroke_width(1)))
                .map_err(e)?;
            let (tx, ty) = pts[pts.len() - 1];
            let head = if b.layer > a.layer {
                vec![(tx, ty), (tx - 8, ty - 4), (tx - 8, ty + 4)]
            } else {
                vec![(tx, ty), (tx - 4, ty + 8), (tx + 4, ty + 8)]
            };
            area.draw(&Polygon::new(head, colour.filled())).map_err(e)?;
            let (p, q) = (pts[pts.len() / 2 - 1], pts[pts.len() / 2]);
            let mid = ((p.0 + q.0) / 2, (p.1 + q.1) / 2 - 4 - (k as i32 % 2) * 11);
            let style = small
                .clone()
                .color(&colour)
                .pos(Pos::new(HPos::Center, VPos::Bottom));
            area.draw(&Text::new(topic.clone(), mid, style))
                .map_err(e)?;
        }
        for n in &l.nodes {
            let (x, y) = centre(n.layer, n.row);
            let corners = [
                (x - BOX.0 / 2, y - BOX.1 / 2),
                (x + BOX.0 / 2, y + BOX.1 / 2),
            ];
            area.draw(&Rectangle::new(corners, WHITE.filled()))
                .map_err(e)?;
            area.draw(&Rectangle::new(corners, BLACK.stroke_width(1)))
                .map_err(e)?;
            let mid = Pos::new(HPos::Center, VPos::Center);
            area.draw(&Text::new(
                n.name.clone(),
                (x, y - 7),
                TextStyle::from(font.clone()).pos(mid),
            ))
            .map_err(e)?;
            let below = n.implementation.as_deref().unwrap_or("tool or bridge");
            area.draw(&Text::new(
                below.to_owned(),
                (x, y + 9),
                TextStyle::from(small.clone()).pos(mid),
            ))
            .map_err(e)?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn placed(name: &str, implementation: Option<&str>, layer: usize) -> Placed {
        Placed {
            name: name.into(),
            implementation: implementation.map(Into::into),
            layer,
            row: 0,
        }
    }

    #[test]
    fn draws_boxes_and_topics_forward_and_back() {
        let l = Layout {
            nodes: vec![
                placed("link", Some("sim"), 0),
                placed("sensing", Some("sensing"), 1),
                placed("external", None, 2),
            ],
            edges: vec![
                (0, "telemetry".into(), 1, false),
                (1, "command".into(), 0, true),
                (2, "steering".into(), 1, false),
            ],
            layers: 3,
            rows: 1,
        };
        let text = svg(&l, "sim").unwrap();
        assert!(text.starts_with("<svg"));
        for label in [
            "pipeline sim",
            "\nlink\n",
            "\nsim\n",
            "\nsensing\n",
            "tool or bridge",
            "\ntelemetry\n",
            "\ncommand\n",
            "\nsteering\n",
        ] {
            assert!(text.contains(label), "{label}");
        }
    }
}
