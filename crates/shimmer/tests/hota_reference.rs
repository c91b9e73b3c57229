//! HOTA on the MOTChallenge TUD sequences against PyPI trackeval 1.3.0 (`bench/hota_compare.py`
//! compares every α; this test pins the summary). The reference values are trackeval's `HOTA`
//! class fed every row of `gt.txt` and `test.txt` (no preprocessing), box IoU as similarity,
//! means over the 19 α, rounded to 6 decimals: so |shimmer − reference| ≤ 5e-7 plus rounding
//! noise, asserted as ≤ 1e-6.

mod common;

use common::data;
use shimmer::io::mot::read_mot;
use shimmer::metrics::hota_scores;

/// |ours − reference| allowed: half a unit of the 6th decimal, with margin.
const TOL: f64 = 1e-6;

fn check(seq: &str, hota: f64, det_a: f64, ass_a: f64, loc_a: f64) {
    let Some(data) = data() else { return };
    let dir = data.join("mot_reference").join(seq);
    let truth = read_mot(&dir.join("gt.txt")).unwrap();
    let pred = read_mot(&dir.join("test.txt")).unwrap();
    let s = hota_scores(&truth.rows, &pred.rows);
    eprintln!(
        "{seq}: HOTA {:.9} DetA {:.9} AssA {:.9} LocA {:.9} HOTA(0) {:.9} LocA(0) {:.9}",
        s.hota, s.det_a, s.ass_a, s.loc_a, s.hota_0, s.loc_a_0
    );
    for (name, ours, reference) in [
        ("HOTA", s.hota, hota),
        ("DetA", s.det_a, det_a),
        ("AssA", s.ass_a, ass_a),
        ("LocA", s.loc_a, loc_a),
    ] {
        assert!(
            (ours - reference).abs() <= TOL,
            "{seq} {name}: shimmer {ours:.9}, trackeval {reference}"
        );
    }
}

#[test]
fn tud_campus() {
    check("TUD-Campus", 0.391397, 0.418047, 0.369121, 0.770052);
}

#[test]
fn tud_stadtmitte() {
    check("TUD-Stadtmitte", 0.397849, 0.392268, 0.408841, 0.737521);
}
