//! Paper Table 3 beside the simulator's calibration, as the table `srs calibrate` prints: a
//! pure function of the measured rows.

use crate::calibration::{PAPER_TABLE3, Row};
use std::fmt::Write as _;

fn within(ours: f64, paper: f64, tol: f64) -> bool {
    ours.is_finite() && paper.is_finite() && ((ours - paper) / paper).abs() <= tol
}

/// The measured rows beside the paper's, with which are within ±30 %.
pub fn table(rows: &[Row], seed: u64, measure: f64) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Steering calibration on the simulator (ILC at 1.5 Hz, 0.7 rad; seed {}, {} s per offset) beside paper Table 3",
        seed, measure
    );
    let _ = writeln!(
        out,
        "{:>6} | {:>8} {:>8} {:>4} | {:>7} {:>7} | {:>7} {:>7} | {:>8} {:>8} {:>4}",
        "phi",
        "v sim",
        "v paper",
        "±30",
        "L sim",
        "L paper",
        "R sim",
        "R paper",
        "rad sim",
        "rad pap",
        "±30"
    );
    let (mut v_ok, mut r_ok, mut r_n) = (0, 0, 0);
    for (r, p) in rows.iter().zip(PAPER_TABLE3.iter()) {
        let v_in = within(r.speed, p.1, 0.3);
        let curved = r.offset != 0.0;
        let r_in = curved && within(r.radius, p.4, 0.3);
        v_ok += usize::from(v_in);
        if curved {
            r_n += 1;
            r_ok += usize::from(r_in);
        }
        let rad = if r.radius.is_finite() {
            format!("{:+.3}", r.radius)
        } else {
            "straight".into()
        };
        let _ = writeln!(
            out,
            "{:>+6.1} | {:>8.4} {:>8.4} {:>4} | {:>7.3} {:>7.3} | {:>7.3} {:>7.3} | {:>8} {:>+8.3} {:>4}",
            r.offset,
            r.speed,
            p.1,
            if v_in { "yes" } else { "NO" },
            r.left,
            -p.2,
            r.right,
            p.3,
            rad,
            p.4,
            if !curved {
                "-"
            } else if r_in {
                "yes"
            } else {
                "NO"
            }
        );
    }
    let _ = writeln!(
        out,
        "speeds within ±30 % of the paper: {v_ok}/{}; radii within ±30 %: {r_ok}/{r_n} (the paper's 0-offset radius, 4.47 m, is its rig's bias)",
        rows.len()
    );
    let _ = writeln!(
        out,
        "L, R: bounding-box distances left and right of the centroid path (paper prints left as negative)."
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_against_itself_is_within_everywhere_but_the_straight_radius() {
        let rows: Vec<Row> = PAPER_TABLE3
            .iter()
            .map(|p| Row {
                offset: p.0,
                speed: p.1,
                left: -p.2,
                right: p.3,
                radius: if p.0 == 0.0 { f64::INFINITY } else { p.4 },
            })
            .collect();
        let t = table(&rows, 1, 20.0);
        assert!(
            t.starts_with("Steering calibration on the simulator"),
            "{t}"
        );
        assert!(
            t.contains("speeds within ±30 % of the paper: 7/7; radii within ±30 %: 6/6"),
            "{t}"
        );
        assert!(t.contains("straight"), "{t}");
        assert!(!within(f64::NAN, 1.0, 0.3) && within(1.2, 1.0, 0.3));
    }
}
