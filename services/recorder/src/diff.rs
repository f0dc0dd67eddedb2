//! The field-level diff of `srs replay --diff`: a replaced role's live outputs against the
//! recorded ones, one topic at a time, read field by field out of the raw bytes with the
//! schema's leaves (offsets and types).
//!
//! Samples are paired in order (the i-th live with the i-th recorded). Every field is compared
//! but those named in `ignore`; by default ([`DEFAULT_IGNORE`]) only `header.seq`: the live
//! role is a new publisher whose seq starts at 1, while the recorded one had been numbering
//! since its start. The stamps (`header.stamp_ns`, `header.origin_ns`) are compared: with
//! `--clock source` they are derived from the inputs' stamps, which replay sends as recorded,
//! so a pure role reproduces them; a recording made on the monotonic clock differs there (and
//! only there, for a pure role), which `--diff-ignore header.stamp_ns,header.origin_ns` states.

use crate::schema::{Prim, Ty, def_of};
use serde::Serialize;
use srs_msgs::Topic;
use std::collections::BTreeMap;

/// Fields not compared unless asked for.
pub const DEFAULT_IGNORE: &[&str] = &["header.seq"];

/// Where the live outputs first differ from the recorded ones.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Divergence {
    /// Index of the pair (0-based).
    pub index: usize,
    /// Log time of the recorded sample, s from the file's first log time (of the last one when
    /// the live role published more).
    pub time_s: f64,
    /// The field (`pose.x`, `angle[3]`), or `(count)` when one side ran out.
    pub field: String,
}

/// The diff of one topic.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TopicDiff {
    pub service: String,
    pub recorded: usize,
    pub live: usize,
    pub first: Option<Divergence>,
    /// The largest absolute difference per field (leaf path; array elements taken together)
    /// over the pairs, for the fields that differ somewhere; NaN against a number is infinite.
    pub max_abs: BTreeMap<String, f64>,
}

impl TopicDiff {
    /// Same count and every compared field equal.
    pub fn is_zero(&self) -> bool {
        self.recorded == self.live && self.first.is_none()
    }
}

fn read(p: Prim, b: &[u8]) -> Option<f64> {
    Some(match p {
        Prim::U8 => f64::from(*b.first()?),
        Prim::U16 => f64::from(u16::from_le_bytes(b.get(..2)?.try_into().ok()?)),
        Prim::U32 => f64::from(u32::from_le_bytes(b.get(..4)?.try_into().ok()?)),
        Prim::U64 => u64::from_le_bytes(b.get(..8)?.try_into().ok()?) as f64,
        Prim::I8 => f64::from(i8::from_le_bytes(b.get(..1)?.try_into().ok()?)),
        Prim::I16 => f64::from(i16::from_le_bytes(b.get(..2)?.try_into().ok()?)),
        Prim::I32 => f64::from(i32::from_le_bytes(b.get(..4)?.try_into().ok()?)),
        Prim::I64 => i64::from_le_bytes(b.get(..8)?.try_into().ok()?) as f64,
        Prim::F32 => f64::from(f32::from_le_bytes(b.get(..4)?.try_into().ok()?)),
        Prim::F64 => f64::from_le_bytes(b.get(..8)?.try_into().ok()?),
    })
}

fn abs_diff(p: Prim, a: &[u8], b: &[u8]) -> f64 {
    match (p, read(p, a), read(p, b)) {
        // integers: exact, also past 2^53
        (Prim::U64, _, _) => {
            let x = |s: &[u8]| u64::from_le_bytes(s[..8].try_into().unwrap_or_default());
            if a.len() >= 8 && b.len() >= 8 {
                x(a).abs_diff(x(b)) as f64
            } else {
                f64::INFINITY
            }
        }
        (Prim::I64, _, _) => {
            let x = |s: &[u8]| i64::from_le_bytes(s[..8].try_into().unwrap_or_default());
            if a.len() >= 8 && b.len() >= 8 {
                x(a).abs_diff(x(b)) as f64
            } else {
                f64::INFINITY
            }
        }
        (_, Some(x), Some(y)) if x.is_nan() && y.is_nan() => 0.0,
        (_, Some(x), Some(y)) if x.is_nan() || y.is_nan() => f64::INFINITY,
        (_, Some(x), Some(y)) => (x - y).abs(),
        _ => f64::INFINITY,
    }
}

/// Compares the live samples of `topic` with the recorded ones (`(log time s, bytes)`), every
/// field but those in `ignore` (leaf paths, e.g. `header.seq`).
pub fn diff(
    topic: Topic,
    service: &str,
    recorded: &[(f64, &[u8])],
    live: &[&[u8]],
    ignore: &[&str],
) -> TopicDiff {
    let leaves: Vec<(String, usize, Prim, usize)> = def_of(topic)
        .leaves()
        .into_iter()
        .filter(|(p, _, _)| !ignore.contains(&p.as_str()))
        .filter_map(|(p, o, t)| match t {
            Ty::Prim(x) => Some((p, o, x, 1)),
            Ty::Array(x, n) => Some((p, o, x, n)),
            _ => None,
        })
        .collect();
    let mut out = TopicDiff {
        service: service.to_owned(),
        recorded: recorded.len(),
        live: live.len(),
        first: None,
        max_abs: BTreeMap::new(),
    };
    for (i, ((t, r), l)) in recorded.iter().zip(live).enumerate() {
        if r == l {
            continue;
        }
        for (path, off, p, n) in &leaves {
            let w = p.size();
            for k in 0..*n {
                let at = off + k * w;
                let (a, b) = (r.get(at..at + w), l.get(at..at + w));
                if a == b {
                    continue;
                }
                let d = abs_diff(*p, a.unwrap_or_default(), b.unwrap_or_default());
                // bytes differ, values equal: +0/-0 or two NaNs of other payloads
                if d == 0.0 {
                    continue;
                }
                if out.first.is_none() {
                    let field = if *n > 1 {
                        format!("{path}[{k}]")
                    } else {
                        path.clone()
                    };
                    out.first = Some(Divergence {
                        index: i,
                        time_s: *t,
                        field,
                    });
                }
                let m = out.max_abs.entry(path.clone()).or_insert(0.0);
                if d > *m {
                    *m = d;
                }
            }
        }
    }
    if out.first.is_none() && recorded.len() != live.len() {
        let index = recorded.len().min(live.len());
        out.first = Some(Divergence {
            index,
            time_s: recorded
                .get(index)
                .or(recorded.last())
                .map_or(0.0, |(t, _)| *t),
            field: "(count)".into(),
        });
    }
    out
}

/// The diff table `srs replay --diff` prints: per topic the counts and the first divergence,
/// then one line per field that differs with its largest absolute difference.
pub fn table(diffs: &[TopicDiff]) -> String {
    let mut s = format!(
        "{:<22} {:>9} {:>9}  {}\n",
        "TOPIC", "RECORDED", "LIVE", "FIRST DIVERGENCE"
    );
    for d in diffs {
        let first = d.first.as_ref().map_or("none (identical)".to_owned(), |f| {
            format!("#{} at {:.3} s: {}", f.index, f.time_s, f.field)
        });
        s.push_str(&format!(
            "{:<22} {:>9} {:>9}  {first}\n",
            d.service, d.recorded, d.live
        ));
        for (field, m) in &d.max_abs {
            s.push_str(&format!("    {field:<36} max |Δ| {m:.6e}\n"));
        }
    }
    s
}

#[cfg(test)]
mod tests;
