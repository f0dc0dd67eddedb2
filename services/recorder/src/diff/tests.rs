use super::*;
use crate::read::tests::bytes_of;
use srs_msgs::SnakeState;

fn state(seq: u64, x: f64) -> Vec<u8> {
    let mut s = SnakeState::new(0, 4).unwrap();
    s.header.seq = seq;
    s.header.stamp_ns = 1000;
    s.pose.x = x;
    bytes_of(&s)
}

fn run(rec: &[Vec<u8>], live: &[Vec<u8>]) -> TopicDiff {
    let r: Vec<(f64, &[u8])> = rec
        .iter()
        .enumerate()
        .map(|(i, b)| (i as f64 * 0.1, b.as_slice()))
        .collect();
    let l: Vec<&[u8]> = live.iter().map(Vec::as_slice).collect();
    diff(Topic::State, "srs/0/state", &r, &l, DEFAULT_IGNORE)
}

#[test]
fn identical_outputs_diff_to_zero_whatever_the_seq() {
    let rec: Vec<_> = (1..=10).map(|i| state(100 + i, i as f64)).collect();
    let live: Vec<_> = (1..=10).map(|i| state(i, i as f64)).collect();
    let d = run(&rec, &live);
    assert!(d.is_zero(), "{d:?}");
    assert!(d.max_abs.is_empty());
}

#[test]
fn the_first_divergence_and_the_largest_difference_per_field() {
    let rec: Vec<_> = (1..=10).map(|i| state(i, i as f64)).collect();
    let mut live = rec.clone();
    live[4] = state(5, 5.25);
    live[7] = state(8, 9.0);
    let d = run(&rec, &live);
    assert!(!d.is_zero());
    let f = d.first.clone().unwrap();
    assert_eq!((f.index, f.field.as_str()), (4, "pose.x"));
    assert!((f.time_s - 0.4).abs() < 1e-9);
    assert_eq!(d.max_abs.len(), 1, "{:?}", d.max_abs);
    assert_eq!(d.max_abs["pose.x"], 1.0);
    let t = table(&[d]);
    assert!(t.contains("#4 at 0.400 s: pose.x"), "{t}");
}

#[test]
fn a_missing_output_is_a_count_divergence() {
    let rec: Vec<_> = (1..=5).map(|i| state(i, 0.0)).collect();
    let d = run(&rec, &rec[..3]);
    assert_eq!((d.recorded, d.live), (5, 3));
    assert_eq!(d.first.unwrap().field, "(count)");
    let d = run(&rec[..2], &rec);
    assert_eq!(d.first.unwrap().index, 2);
}

#[test]
fn stamps_are_compared_unless_ignored() {
    let rec = vec![state(1, 0.0)];
    let mut s = SnakeState::new(0, 4).unwrap();
    s.header.seq = 1;
    s.header.stamp_ns = 999_999;
    let live = vec![bytes_of(&s)];
    let d = run(&rec, &live);
    assert_eq!(d.first.unwrap().field, "header.stamp_ns");
    let r: Vec<(f64, &[u8])> = vec![(0.0, &rec[0])];
    let d = diff(
        Topic::State,
        "srs/0/state",
        &r,
        &[&live[0]],
        &["header.seq", "header.stamp_ns"],
    );
    assert!(d.is_zero());
}

#[test]
fn nan_against_nan_is_equal_and_against_a_number_infinite() {
    let rec = vec![state(1, f64::NAN), state(2, 1.0)];
    let live = vec![state(1, f64::NAN), state(2, f64::NAN)];
    let d = run(&rec, &live);
    assert_eq!(d.first.unwrap().index, 1);
    assert_eq!(d.max_abs["pose.x"], f64::INFINITY);
}

#[test]
fn short_or_garbage_bytes_never_panic() {
    let rec = vec![vec![1u8; 3], state(1, 1.0)];
    let live = vec![vec![], vec![0xff; 5000]];
    let d = run(&rec, &live);
    assert!(!d.is_zero());
}
