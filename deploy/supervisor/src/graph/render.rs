//! The declared graph as text, as Graphviz DOT, and laid out in layers for a drawing
//! (`srs graph`).

use super::{Edge, TopicRef};
use crate::pipeline::{Pipeline, PipelineError};
use std::collections::BTreeMap;
use std::fmt::Write;

/// Where a drawing puts one node: layer (column, 0 = the external sources) and row in it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Placed {
    /// A role's name, or `external`.
    pub name: String,
    /// The implementation, for a role.
    pub implementation: Option<String>,
    pub layer: usize,
    pub row: usize,
}

/// A layered layout: nodes by start order (a role one layer right of the deepest role it
/// depends on), the external sources in a layer of their own on the left.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    pub nodes: Vec<Placed>,
    /// `(from node, topic, to node, history)`, node indices into `nodes`.
    pub edges: Vec<(usize, TopicRef, usize, bool)>,
    pub layers: usize,
    pub rows: usize,
}

/// The name the drawings give the producer outside the pipeline.
pub const EXTERNAL: &str = "external";

fn names(p: &Pipeline, idx: &[usize]) -> String {
    let v: Vec<&str> = idx.iter().map(|&i| p.roles[i].name.as_str()).collect();
    v.join(", ")
}

impl Pipeline {
    fn checked_graph(&self) -> Result<Vec<usize>, PipelineError> {
        if !self.declares_graph() {
            return Err(PipelineError::Graph {
                path: None,
                pipeline: self.name.clone(),
                role: String::new(),
                topic: String::new(),
                message: "declares no graph: no role lists publishes/subscribes".into(),
            });
        }
        self.start_order()
    }

    /// Role → topics → roles, in start order: what each role publishes and who subscribes,
    /// what it subscribes and who produces it.
    pub fn graph_text(&self) -> Result<String, PipelineError> {
        let order = self.checked_graph()?;
        let edges = self.edges();
        let mut s = String::new();
        let _ = writeln!(
            s,
            "pipeline {:?}: {} role{}, {} topic{} (start order)",
            self.name,
            self.roles.len(),
            plural(self.roles.len()),
            self.topics().len(),
            plural(self.topics().len())
        );
        let externals = self.externals();
        if !externals.is_empty() {
            let _ = writeln!(s, "{EXTERNAL}");
            for t in &externals {
                let subs: Vec<usize> = edges
                    .iter()
                    .filter(|e| e.from.is_none() && e.topic.overlaps(t))
                    .map(|e| e.to)
                    .collect();
                let _ = writeln!(s, "  → {t} → {}", or_none(names(self, &dedup(subs))));
            }
        }
        for i in order {
            let r = &self.roles[i];
            let _ = writeln!(s, "{} [{}]", r.name, r.implementation());
            for t in r.publishes() {
                let subs: Vec<usize> = edges
                    .iter()
                    .filter(|e| e.from == Some(i) && e.topic.overlaps(&t))
                    .map(|e| e.to)
                    .collect();
                let _ = writeln!(s, "  → {t} → {}", or_none(names(self, &dedup(subs))));
            }
            for t in r.subscribes() {
                let from: Vec<String> = edges
                    .iter()
                    .filter(|e| e.to == i && e.topic == t)
                    .map(|e| match e.from {
                        Some(f) => self.roles[f].name.clone(),
                        None => EXTERNAL.into(),
                    })
                    .collect();
                let mut notes = Vec::new();
                if t.is_history() {
                    notes.push("history");
                }
                if r.taps().contains(&t) {
                    notes.push("tap");
                }
                let notes = if notes.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", notes.join(", "))
                };
                let _ = writeln!(s, "  ← {t} ← {}{notes}", from.join(", "));
            }
        }
        Ok(s)
    }

    /// The graph in Graphviz DOT: roles as boxes, one edge per producer → subscriber labelled
    /// with the topic (dashed: a history topic, dotted: a tap), a topic nobody subscribes as a
    /// plain label.
    pub fn graph_dot(&self) -> Result<String, PipelineError> {
        let order = self.checked_graph()?;
        let edges = self.edges();
        let esc = |s: &str| s.replace('\\', "\\\\").replace('"', "\\\"");
        let q = |s: &str| format!("\"{}\"", esc(s));
        let mut s = String::new();
        let _ = writeln!(s, "digraph {} {{", q(&self.name));
        let _ = writeln!(s, "  rankdir=LR;");
        let _ = writeln!(s, "  node [shape=box, fontname=\"sans-serif\"];");
        let _ = writeln!(s, "  edge [fontname=\"sans-serif\", fontsize=10];");
        if edges.iter().any(|e| e.from.is_none()) {
            let _ = writeln!(s, "  {} [shape=ellipse, style=dashed];", q(EXTERNAL));
        }
        for &i in &order {
            let r = &self.roles[i];
            let _ = writeln!(
                s,
                "  {} [label=\"{}\\n{}\"];",
                q(&r.name),
                esc(&r.name),
                esc(r.implementation())
            );
        }
        for e in &edges {
            let from = e.from.map_or(EXTERNAL, |f| self.roles[f].name.as_str());
            let style = if self.roles[e.to].taps().contains(&e.topic) {
                ", style=dotted"
            } else if e.topic.is_history() {
                ", style=dashed"
            } else {
                ""
            };
            let _ = writeln!(
                s,
                "  {} -> {} [label={}{style}];",
                q(from),
                q(&self.roles[e.to].name),
                q(&e.topic.to_string())
            );
        }
        for &i in &order {
            let r = &self.roles[i];
            for t in r.publishes() {
                if !edges
                    .iter()
                    .any(|e| e.from == Some(i) && e.topic.overlaps(&t))
                {
                    let id = format!("{}/{t}", r.name);
                    let _ = writeln!(s, "  {} [shape=plaintext, label={}];", q(&id), q(""));
                    let _ = writeln!(
                        s,
                        "  {} -> {} [label={}, style=dashed];",
                        q(&r.name),
                        q(&id),
                        q(&format!("{t} (no subscriber)"))
                    );
                }
            }
        }
        s.push_str("}\n");
        Ok(s)
    }

    /// A layered layout of the graph for a drawing (see [`Layout`]).
    pub fn graph_layout(&self) -> Result<Layout, PipelineError> {
        let order = self.checked_graph()?;
        let edges: Vec<Edge> = self.edges();
        let has_external = edges.iter().any(|e| e.from.is_none());
        let shift = usize::from(has_external);
        let mut layer = vec![0usize; self.roles.len()];
        for &i in &order {
            layer[i] = self.roles[i]
                .depends_on
                .iter()
                .filter_map(|d| self.roles.iter().position(|r| &r.name == d))
                .map(|d| layer[d] + 1)
                .max()
                .unwrap_or(0);
        }
        let mut nodes = Vec::new();
        let mut rows: BTreeMap<usize, usize> = BTreeMap::new();
        let mut node_of = vec![0usize; self.roles.len()];
        if has_external {
            nodes.push(Placed {
                name: EXTERNAL.into(),
                implementation: None,
                layer: 0,
                row: 0,
            });
            rows.insert(0, 1);
        }
        for &i in &order {
            let l = layer[i] + shift;
            let row = rows.entry(l).or_insert(0);
            node_of[i] = nodes.len();
            nodes.push(Placed {
                name: self.roles[i].name.clone(),
                implementation: Some(self.roles[i].implementation().to_owned()),
                layer: l,
                row: *row,
            });
            *row += 1;
        }
        let edges = edges
            .iter()
            .map(|e| {
                let from = e.from.map_or(0, |f| node_of[f]);
                (from, e.topic, node_of[e.to], e.topic.is_history())
            })
            .collect();
        Ok(Layout {
            layers: rows.keys().max().map_or(1, |l| l + 1),
            rows: rows.values().copied().max().unwrap_or(1),
            nodes,
            edges,
        })
    }
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}

fn dedup(mut v: Vec<usize>) -> Vec<usize> {
    v.sort_unstable();
    v.dedup();
    v
}

fn or_none(s: String) -> String {
    if s.is_empty() {
        "(no subscriber)".into()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use crate::Pipeline;

    const NAV: &str = r#"
name = "n"
external = ["plan_request"]
[[role]]
name = "link"
binary = "srs-sim"
publishes = ["telemetry", "world"]
subscribes = ["command"]
[[role]]
name = "planner"
binary = "srs-planner"
publishes = ["path"]
subscribes = ["plan_request"]
[[role]]
name = "controller"
implementation = "ilc"
binary = "srs-ilc"
publishes = ["command"]
subscribes = ["telemetry", "path", "command"]
depends_on = ["link"]
"#;

    #[test]
    fn text_lists_role_topics_roles() {
        let p = Pipeline::parse(NAV).unwrap();
        let t = p.graph_text().unwrap();
        let want = "\
pipeline \"n\": 3 roles, 5 topics (start order)
external
  → plan_request → planner
link [srs-sim]
  → telemetry → controller
  → world → (no subscriber)
  ← command ← controller (history)
planner [srs-planner]
  → path → controller
  ← plan_request ← external (history)
controller [ilc]
  → command → link, controller
  ← telemetry ← link
  ← path ← planner (history)
  ← command ← controller (history)
";
        assert_eq!(t, want);
    }

    #[test]
    fn dot_and_layout() {
        let p = Pipeline::parse(NAV).unwrap();
        let d = p.graph_dot().unwrap();
        assert!(d.starts_with("digraph \"n\" {"), "{d}");
        assert!(d.contains("\"external\" -> \"planner\" [label=\"plan_request\", style=dashed];"));
        assert!(
            d.contains("\"link\" -> \"controller\" [label=\"telemetry\"];"),
            "{d}"
        );
        assert!(d.contains("world (no subscriber)"), "{d}");
        assert!(d.trim_end().ends_with('}'));
        let l = p.graph_layout().unwrap();
        let at = |n: &str| {
            let x = l.nodes.iter().find(|x| x.name == n).unwrap();
            (x.layer, x.row)
        };
        assert_eq!(at("external"), (0, 0));
        assert_eq!(at("link"), (1, 0));
        assert_eq!(at("planner"), (1, 1));
        assert_eq!(at("controller"), (2, 0));
        assert_eq!((l.layers, l.rows), (3, 2));
        assert_eq!(l.edges.len(), 5);
        let bare = Pipeline::parse("name = \"b\"\n[[role]]\nname = \"a\"\nbinary = \"x\"").unwrap();
        assert!(
            bare.graph_text()
                .unwrap_err()
                .to_string()
                .contains("declares no graph")
        );
    }
}
