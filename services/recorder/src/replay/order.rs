//! The order of a replay through live roles (`srs replay --replace`), from log times and stamps.

use super::{Sample, stamp_of};
use srs_msgs::TopicName;

/// How far from an output its input is looked for, in log time (ns).
pub const CAUSAL_WINDOW_NS: u64 = 1_000_000_000;
/// Samples logged closer together than this may have come in one pass of the recorder (it
/// polls every millisecond and reads its taps one after the other), ns.
pub const PASS_GAP_NS: u64 = 500_000;

/// The order to replay `samples` (given in log-time order) in when the samples `held(i)` are a
/// live role's outputs and `input(i)` its inputs: a permutation of the indices. Other samples
/// keep their place after the inputs logged before them.
///
/// Log time is when the recorder read a sample, and it reads its taps one after the other, so
/// across services log order is not publish order (a telemetry sample can be logged before the
/// mocap frame published just before it). On the recorded clock (`--clock source`) stamps are:
/// - the inputs are merged by header stamp, each service's own order kept (a k-way merge; a
///   service whose stamps run on another clock only moves as a block against the others);
/// - an output's stamp is the stamp of the input it was computed from, so each held output goes
///   after the last input with its stamp (within [`CAUSAL_WINDOW_NS`] of log time), and after
///   every input logged in an earlier pass of the recorder than the output (more than
///   [`PASS_GAP_NS`] before it): those were published before the output was, so the role had
///   them when it computed it (one it had not read yet would be, at worst, read late).
pub fn causal_order(
    samples: &[&Sample],
    held: &dyn Fn(usize) -> bool,
    input: &dyn Fn(usize) -> bool,
) -> Vec<usize> {
    use std::collections::{HashMap, VecDeque};
    let stamp = |i: usize| stamp_of(samples[i].name.topic, &samples[i].bytes);
    let input = |i: usize| !held(i) && input(i);
    let mut queues: Vec<(TopicName, VecDeque<usize>)> = Vec::new();
    for i in (0..samples.len()).filter(|&i| input(i)) {
        match queues.iter_mut().find(|(n, _)| *n == samples[i].name) {
            Some((_, q)) => q.push_back(i),
            None => queues.push((samples[i].name, VecDeque::from([i]))),
        }
    }
    let mut inputs: Vec<usize> = Vec::new();
    while let Some(k) = (0..queues.len())
        .filter_map(|k| queues[k].1.front().map(|&i| (stamp(i), i, k)))
        .min()
        .map(|(_, _, k)| k)
    {
        inputs.extend(queues[k].1.pop_front());
    }
    let mut pos = vec![0usize; samples.len()];
    let mut by_stamp: HashMap<u64, Vec<usize>> = HashMap::new();
    for (p, &i) in inputs.iter().enumerate() {
        pos[i] = p;
        by_stamp.entry(stamp(i)).or_default().push(i);
    }
    let mut keys: Vec<(usize, u8, usize)> = inputs.iter().map(|&i| (pos[i], 0, i)).collect();
    // The latest position among the inputs logged so far, and among those logged a pass ago.
    let mut before: Vec<(u64, usize)> = Vec::new();
    for (i, s) in samples.iter().enumerate() {
        if input(i) {
            let p = before.last().map_or(pos[i], |&(_, b)| b.max(pos[i]));
            before.push((s.log_ns, p));
            continue;
        }
        if !held(i) {
            // Not the roles' business: after the inputs logged before it.
            keys.push(before.last().map_or((0, 0, i), |&(_, p)| (p, 2, i)));
            continue;
        }
        let near = |j: &&usize| samples[**j].log_ns.abs_diff(s.log_ns) <= CAUSAL_WINDOW_NS;
        let anchor = by_stamp
            .get(&stamp(i))
            .and_then(|v| v.iter().filter(near).map(|&j| pos[j]).max());
        let cut = s.log_ns.saturating_sub(PASS_GAP_NS);
        let earlier = match before.partition_point(|&(t, _)| t < cut) {
            0 => None,
            k => Some(before[k - 1].1),
        };
        let last = before.last().map(|&(_, p)| p);
        keys.push(match (anchor, earlier) {
            (Some(a), Some(e)) => (a.max(e), 1, i),
            (Some(p), None) | (None, Some(p)) => (p, 1, i),
            (None, None) => last.map_or((0, 0, i), |p| (p, 1, i)),
        });
    }
    keys.sort();
    keys.into_iter().map(|(_, _, i)| i).collect()
}
