//! HOTA, Higher Order Tracking Accuracy (Luiten, Ošep, Dendorfer, Torr, Geiger, Leal-Taixé,
//! Leibe, "HOTA: A higher order metric for evaluating multi-object tracking", IJCV 129, 2021,
//! doi:10.1007/s11263-020-01375-2), computed as the `HOTA` metric class of PyPI `trackeval`
//! 1.3.0 (`trackeval/metrics/hota.py`, `eval_sequence`) does, with its box IoU
//! (`_BaseDataset._calculate_box_ious`, `xywh`) as similarity.
//!
//! For one sequence:
//!
//! 1. **Global alignment.** In every frame, each ground-truth / predicted pair gets
//!    `S / (Σ_row S + Σ_col S − S)` (`S` the IoU matrix of the frame; 0 where that denominator is
//!    at most machine ε); summed over frames per (ground-truth id, predicted id) into `P`. With
//!    `n_g`, `n_p` the frames in which each id appears, the alignment of two ids is
//!    `A = P / (n_g + n_p − P)`.
//! 2. **Matching.** In every frame with both kinds of boxes, one optimal assignment
//!    ([`crate::track::assign`], SciPy's solver, as trackeval's `linear_sum_assignment`)
//!    maximises `Σ A · IoU` over all pairs; no pair is forbidden. For each
//!    α ∈ {0.05, 0.10, …, 0.95} (NumPy's `arange(0.05, 0.99, 0.05)`, bit for bit), an assigned
//!    pair is a true positive when `IoU ≥ α − ε` (ε = `f64::EPSILON`); other boxes are false
//!    negatives / positives. The assignment does not depend on α.
//! 3. **Scores per α**, with `m` the true positives of each id pair:
//!    `AssA = Σ m · m / max(1, n_g + n_p − m) / max(1, TP)`,
//!    `AssRe` and `AssPr` the same with `max(1, n_g)` and `max(1, n_p)`,
//!    `DetA = TP / max(1, TP + FN + FP)`, `DetRe = TP / max(1, TP + FN)`,
//!    `DetPr = TP / max(1, TP + FP)`, `HOTA = √(DetA · AssA)`,
//!    `LocA = max(1e-10, Σ IoU over TP) / max(1e-10, TP)`.
//! 4. **Summary**: each score's mean over the 19 α (what trackeval's tables report as HOTA,
//!    DetA, AssA, LocA, …), and HOTA(0), LocA(0) (the values at α = 0.05) and their product.
//!
//! trackeval's conventions are kept, not this module's usual NaN for `0/0`: a ratio with an
//! empty denominator is 0 (its `max(1, ·)`), LocA is 1 at an α without true positives, and an
//! input without any ground truth or without any prediction scores HOTA = DetA = AssA = 0,
//! LocA = 1 (its early return). An id that appears more than once in one frame counts as
//! NumPy's fancy-indexed `+=` counts it: once per frame in `n_g`, `n_p` and `m`, and with the
//! last such pair's term in `P` (trackeval's dataset loaders reject such files).
//!
//! Every row is scored as given: every ground-truth row is an object, `conf = 0` rows
//! included, and every predicted row a tracker box; no class filtering or other preprocessing
//! (trackeval's HOTA class fed directly, as [`hota_scores`] says). Frames are those that appear
//! in either input, rows of a frame in file order (which only matters for ties in the
//! assignment). Sums run in plain order, so results may differ from NumPy's (pairwise)
//! summation in the last bits.

use std::collections::{BTreeMap, HashMap};

use serde::{Deserialize, Serialize};

use super::by_frame;
use crate::core::BBox;
use crate::io::mot::MotRow;
use crate::track::assign;

/// Number of localisation thresholds α.
pub const NUM_ALPHAS: usize = 19;

/// The thresholds α as trackeval's `np.arange(0.05, 0.99, 0.05)` computes them
/// (`0.05 + i · ((0.05 + 0.05) − 0.05)`, so e.g. α₂ = 0.15000000000000002).
pub fn alphas() -> [f64; NUM_ALPHAS] {
    let (start, step) = (0.05_f64, 0.05_f64);
    let delta = (start + step) - start;
    std::array::from_fn(|i| start + i as f64 * delta)
}

/// The HOTA scores at one threshold α.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HotaAtAlpha {
    /// The localisation threshold: a match needs `IoU ≥ α − ε`.
    pub alpha: f64,
    /// HOTA_TP: matched pairs.
    pub tp: usize,
    /// HOTA_FN: ground-truth boxes not matched.
    #[serde(rename = "fn")]
    pub fn_: usize,
    /// HOTA_FP: predicted boxes not matched.
    pub fp: usize,
    /// HOTA = √(DetA · AssA).
    pub hota: f64,
    /// DetA = TP / (TP + FN + FP).
    pub det_a: f64,
    /// AssA: mean over true positives of their id pair's association IoU.
    pub ass_a: f64,
    /// DetRe = TP / (TP + FN).
    pub det_re: f64,
    /// DetPr = TP / (TP + FP).
    pub det_pr: f64,
    /// AssRe: mean over true positives of `m / n_g` of their id pair.
    pub ass_re: f64,
    /// AssPr: mean over true positives of `m / n_p` of their id pair.
    pub ass_pr: f64,
    /// LocA: mean IoU of the true positives (1 when there are none).
    pub loc_a: f64,
}

/// HOTA and its sub-scores for one sequence: means over α, the values at the first α, and
/// every α's scores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HotaScores {
    /// HOTA, mean over α (↑).
    pub hota: f64,
    /// DetA, mean over α.
    pub det_a: f64,
    /// AssA, mean over α.
    pub ass_a: f64,
    /// DetRe, mean over α.
    pub det_re: f64,
    /// DetPr, mean over α.
    pub det_pr: f64,
    /// AssRe, mean over α.
    pub ass_re: f64,
    /// AssPr, mean over α.
    pub ass_pr: f64,
    /// LocA, mean over α.
    pub loc_a: f64,
    /// HOTA(0): HOTA at α = 0.05.
    pub hota_0: f64,
    /// LocA(0): LocA at α = 0.05.
    pub loc_a_0: f64,
    /// HOTALocA(0) = HOTA(0) · LocA(0).
    pub hota_loc_a_0: f64,
    /// The scores at each α, in increasing α.
    pub per_alpha: Vec<HotaAtAlpha>,
}

/// Box IoU as trackeval's `_calculate_box_ious(…, box_format = 'xywh')` computes it, operation
/// for operation: corners `(x, y, x + w, y + h)`, areas from the corners, and 0 when either
/// area or the union is at most machine ε.
pub fn trackeval_iou(a: &BBox, b: &BBox) -> f64 {
    let (ax0, ay0, ax1, ay1) = (a.left, a.top, a.left + a.width, a.top + a.height);
    let (bx0, by0, bx1, by1) = (b.left, b.top, b.left + b.width, b.top + b.height);
    let inter = (ax1.min(bx1) - ax0.max(bx0)).max(0.0) * (ay1.min(by1) - ay0.max(by0)).max(0.0);
    let area_a = (ax1 - ax0) * (ay1 - ay0);
    let area_b = (bx1 - bx0) * (by1 - by0);
    let union = area_a + area_b - inter;
    let eps = f64::EPSILON;
    if area_a <= eps || area_b <= eps || union <= eps {
        0.0
    } else {
        inter / union
    }
}

/// One frame: ground-truth and predicted id indices (file order) and the row-major IoUs.
struct Frame {
    gt: Vec<usize>,
    pr: Vec<usize>,
    iou: Vec<f64>,
}

/// The indices `0..n` of the distinct ids, in increasing id order (trackeval's relabelling).
fn index_ids<'a>(ids: impl Iterator<Item = &'a i64>) -> BTreeMap<i64, usize> {
    let mut map: BTreeMap<i64, usize> = ids.map(|&i| (i, 0)).collect();
    for (k, v) in map.values_mut().enumerate() {
        *v = k;
    }
    map
}

/// The distinct values of `ids`, in first-seen order.
fn distinct(ids: &[usize]) -> Vec<usize> {
    let mut out: Vec<usize> = Vec::with_capacity(ids.len());
    for &i in ids {
        if !out.contains(&i) {
            out.push(i);
        }
    }
    out
}

/// The scores of a sequence without ground truth or without predictions (trackeval's early
/// return: only the counts and LocA = 1 are set).
fn degenerate(num_gt: usize, num_pred: usize) -> HotaScores {
    let per_alpha: Vec<HotaAtAlpha> = alphas()
        .iter()
        .map(|&alpha| HotaAtAlpha {
            alpha,
            tp: 0,
            fn_: if num_pred == 0 { num_gt } else { 0 },
            fp: if num_pred == 0 { 0 } else { num_pred },
            hota: 0.0,
            det_a: 0.0,
            ass_a: 0.0,
            det_re: 0.0,
            det_pr: 0.0,
            ass_re: 0.0,
            ass_pr: 0.0,
            loc_a: 1.0,
        })
        .collect();
    HotaScores {
        hota: 0.0,
        det_a: 0.0,
        ass_a: 0.0,
        det_re: 0.0,
        det_pr: 0.0,
        ass_re: 0.0,
        ass_pr: 0.0,
        loc_a: 1.0,
        hota_0: 0.0,
        loc_a_0: 1.0,
        hota_loc_a_0: 0.0,
        per_alpha,
    }
}

/// HOTA scores of `pred` against `truth`, as trackeval 1.3.0's `HOTA.eval_sequence` computes
/// them with box IoU as similarity (see the [module docs](self)).
///
/// Every row is taken as given: every row of `truth` is a ground-truth object (rows with
/// `conf = 0` too: there are no don't-care regions here) and every row of `pred` a predicted
/// box, whatever its id or confidence; nothing is filtered.
pub fn hota_scores(truth: &[MotRow], pred: &[MotRow]) -> HotaScores {
    if pred.is_empty() || truth.is_empty() {
        return degenerate(truth.len(), pred.len());
    }
    let gt_index = index_ids(truth.iter().map(|r| &r.id));
    let pr_index = index_ids(pred.iter().map(|r| &r.id));
    let (ng, np) = (gt_index.len(), pr_index.len());

    let frames: Vec<Frame> = by_frame(truth, pred)
        .into_values()
        .map(|f| {
            let iou = f
                .truth
                .iter()
                .flat_map(|g| f.predictions.iter().map(|p| trackeval_iou(&g.bbox, &p.bbox)))
                .collect();
            Frame {
                gt: f.truth.iter().map(|r| gt_index[&r.id]).collect(),
                pr: f.predictions.iter().map(|r| pr_index[&r.id]).collect(),
                iou,
            }
        })
        .collect();

    // 1. Global alignment between ids.
    let mut potential = vec![0.0; ng * np];
    let mut gt_count = vec![0.0_f64; ng];
    let mut pr_count = vec![0.0_f64; np];
    for f in &frames {
        let (rows, cols) = (f.gt.len(), f.pr.len());
        let row_sum: Vec<f64> = (0..rows)
            .map(|i| f.iou[i * cols..(i + 1) * cols].iter().sum())
            .collect();
        let col_sum: Vec<f64> = (0..cols)
            .map(|j| (0..rows).map(|i| f.iou[i * cols + j]).sum())
            .collect();
        // Per id pair, the last term written (NumPy's fancy-indexed `+=` on repeated indices).
        let mut terms: HashMap<(usize, usize), f64> = HashMap::with_capacity(rows * cols);
        for ((&g, &rs), iou_row) in f.gt.iter().zip(&row_sum).zip(f.iou.chunks_exact(cols.max(1))) {
            for ((&p, &cs), &s) in f.pr.iter().zip(&col_sum).zip(iou_row) {
                let denom = cs + rs - s;
                let term = if denom > f64::EPSILON { s / denom } else { 0.0 };
                terms.insert((g, p), term);
            }
        }
        for ((g, p), term) in terms {
            potential[g * np + p] += term;
        }
        for g in distinct(&f.gt) {
            gt_count[g] += 1.0;
        }
        for p in distinct(&f.pr) {
            pr_count[p] += 1.0;
        }
    }
    let alignment: Vec<f64> = (0..ng * np)
        .map(|k| {
            let (g, p) = (k / np, k % np);
            potential[k] / (gt_count[g] + pr_count[p] - potential[k])
        })
        .collect();

    // 2. Per-frame matching, then the counts at each α.
    let alpha = alphas();
    let mut tp = [0usize; NUM_ALPHAS];
    let mut fn_ = [0usize; NUM_ALPHAS];
    let mut fp = [0usize; NUM_ALPHAS];
    let mut loc_sum = [0.0_f64; NUM_ALPHAS];
    let mut matches = vec![vec![0.0_f64; ng * np]; NUM_ALPHAS];
    for f in &frames {
        let (rows, cols) = (f.gt.len(), f.pr.len());
        if rows == 0 || cols == 0 {
            for a in 0..NUM_ALPHAS {
                fn_[a] += rows;
                fp[a] += cols;
            }
            continue;
        }
        let cost: Vec<f64> = (0..rows * cols)
            .map(|k| -(alignment[f.gt[k / cols] * np + f.pr[k % cols]] * f.iou[k]))
            .collect();
        let pairs = assign(rows, cols, &cost);
        for (a, &al) in alpha.iter().enumerate() {
            let kept: Vec<(usize, usize)> = pairs
                .iter()
                .copied()
                .filter(|&(i, j)| f.iou[i * cols + j] >= al - f64::EPSILON)
                .collect();
            let n = kept.len();
            tp[a] += n;
            fn_[a] += rows - n;
            fp[a] += cols - n;
            if n > 0 {
                loc_sum[a] += kept.iter().map(|&(i, j)| f.iou[i * cols + j]).sum::<f64>();
                let mut seen: Vec<(usize, usize)> = Vec::with_capacity(n);
                for &(i, j) in &kept {
                    let key = (f.gt[i], f.pr[j]);
                    if !seen.contains(&key) {
                        seen.push(key);
                        matches[a][key.0 * np + key.1] += 1.0;
                    }
                }
            }
        }
    }

    // 3. Scores per α.
    let per_alpha: Vec<HotaAtAlpha> = (0..NUM_ALPHAS)
        .map(|a| {
            let m = &matches[a];
            let (mut ass_a, mut ass_re, mut ass_pr) = (0.0, 0.0, 0.0);
            for (k, &mk) in m.iter().enumerate() {
                let (g, p) = (gt_count[k / np], pr_count[k % np]);
                ass_a += mk * (mk / (g + p - mk).max(1.0));
                ass_re += mk * (mk / g.max(1.0));
                ass_pr += mk * (mk / p.max(1.0));
            }
            let t = tp[a] as f64;
            let (ass_a, ass_re, ass_pr) = (ass_a / t.max(1.0), ass_re / t.max(1.0), ass_pr / t.max(1.0));
            let (f_n, f_p) = (fn_[a] as f64, fp[a] as f64);
            let det_a = t / (t + f_n + f_p).max(1.0);
            HotaAtAlpha {
                alpha: alpha[a],
                tp: tp[a],
                fn_: fn_[a],
                fp: fp[a],
                hota: (det_a * ass_a).sqrt(),
                det_a,
                ass_a,
                det_re: t / (t + f_n).max(1.0),
                det_pr: t / (t + f_p).max(1.0),
                ass_re,
                ass_pr,
                loc_a: loc_sum[a].max(1e-10) / t.max(1e-10),
            }
        })
        .collect();

    // 4. Means over α.
    let mean = |get: fn(&HotaAtAlpha) -> f64| per_alpha.iter().map(get).sum::<f64>() / NUM_ALPHAS as f64;
    let first = &per_alpha[0];
    HotaScores {
        hota: mean(|s| s.hota),
        det_a: mean(|s| s.det_a),
        ass_a: mean(|s| s.ass_a),
        det_re: mean(|s| s.det_re),
        det_pr: mean(|s| s.det_pr),
        ass_re: mean(|s| s.ass_re),
        ass_pr: mean(|s| s.ass_pr),
        loc_a: mean(|s| s.loc_a),
        hota_0: first.hota,
        loc_a_0: first.loc_a,
        hota_loc_a_0: first.hota * first.loc_a,
        per_alpha,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(frame: usize, id: i64, left: f64, top: f64, width: f64, height: f64) -> MotRow {
        MotRow {
            frame,
            id,
            bbox: BBox::new(left, top, width, height),
            conf: 1.0,
            world: [-1.0; 3],
        }
    }

    /// Integer boxes: every IoU below is a ratio of small integers computed exactly or to
    /// one rounding, so the expected values hold to 1e-15 (stated per test where not exact).
    const TOL: f64 = 1e-15;

    #[test]
    fn alphas_are_numpys_arange() {
        // Printed by `np.arange(0.05, 0.99, 0.05)` in NumPy 2.4: repr of a few entries.
        let a = alphas();
        assert_eq!(a[0], 0.05);
        assert_eq!(a[2], 0.15000000000000002);
        assert_eq!(a[9], 0.5);
        assert_eq!(a[11], 0.6000000000000001);
        assert_eq!(a[18], 0.9500000000000001);
    }

    #[test]
    fn perfect_track_scores_one() {
        // One object over 3 frames predicted exactly (under another id): IoU = 1 exactly
        // (inter = union = 200), every α matches all 3 boxes, the id pair has m = n_g = n_p = 3,
        // so DetA = AssA = HOTA = LocA = 1 exactly.
        let truth: Vec<MotRow> = (0..3).map(|f| row(f, 1, 10.0 + f as f64, 5.0, 10.0, 20.0)).collect();
        let pred: Vec<MotRow> = truth.iter().map(|r| MotRow { id: 7, ..r.clone() }).collect();
        let s = hota_scores(&truth, &pred);
        for x in [
            s.hota, s.det_a, s.ass_a, s.loc_a, s.det_re, s.det_pr, s.ass_re, s.ass_pr, s.hota_0, s.loc_a_0,
        ] {
            assert_eq!(x, 1.0);
        }
        assert!(s.per_alpha.iter().all(|a| a.tp == 3 && a.fn_ == 0 && a.fp == 0));
    }

    #[test]
    fn identity_switch_halfway() {
        // One object over 4 frames, boxes exact; predicted as id 10 in frames 0–1, id 20 in
        // frames 2–3. Every α: TP = 4, so DetA = 1. Pairs (1,10) and (1,20) each have m = 2,
        // n_g = 4, n_p = 2: association IoU 2 / (4 + 2 − 2) = 1/2, so
        // AssA = (2·½ + 2·½) / 4 = ½, AssRe = (2·2/4 + 2·2/4) / 4 = ½, AssPr = (2·1 + 2·1) / 4 = 1,
        // HOTA = √½ (to one rounding of the square root, within 1e-15).
        let truth: Vec<MotRow> = (0..4).map(|f| row(f, 1, 0.0, 0.0, 4.0, 8.0)).collect();
        let pred: Vec<MotRow> = (0..4)
            .map(|f| MotRow {
                id: if f < 2 { 10 } else { 20 },
                ..truth[f].clone()
            })
            .collect();
        let s = hota_scores(&truth, &pred);
        assert_eq!(s.det_a, 1.0);
        assert_eq!(s.ass_a, 0.5);
        assert_eq!(s.ass_re, 0.5);
        assert_eq!(s.ass_pr, 1.0);
        assert!((s.hota - 0.5_f64.sqrt()).abs() < TOL, "{}", s.hota);
        assert_eq!(s.loc_a, 1.0);
    }

    #[test]
    fn empty_prediction_or_truth() {
        // trackeval's early return: no prediction → every gt box a false negative, HOTA = DetA
        // = AssA = 0, LocA = 1 by convention (exact).
        let truth = vec![
            row(0, 1, 0.0, 0.0, 5.0, 5.0),
            row(1, 1, 0.0, 0.0, 5.0, 5.0),
            row(1, 2, 9.0, 9.0, 5.0, 5.0),
        ];
        let s = hota_scores(&truth, &[]);
        assert_eq!(
            (s.hota, s.det_a, s.ass_a, s.loc_a, s.hota_0, s.loc_a_0),
            (0.0, 0.0, 0.0, 1.0, 0.0, 1.0)
        );
        assert!(s.per_alpha.iter().all(|a| a.tp == 0 && a.fn_ == 3 && a.fp == 0));
        // And the mirror case: no ground truth → every prediction a false positive.
        let s = hota_scores(&[], &truth);
        assert_eq!((s.hota, s.det_a, s.loc_a), (0.0, 0.0, 1.0));
        assert!(s.per_alpha.iter().all(|a| a.tp == 0 && a.fn_ == 0 && a.fp == 3));
    }

    #[test]
    fn iou_at_an_alpha_boundary() {
        // gt 20×1, prediction its first 3×1: IoU = 3/20, which rounds to 0.1499999999999999944,
        // one ulp below α₂ = 0.15000000000000002; trackeval's `≥ α − ε` still matches it. So the
        // pair matches at α = 0.05, 0.10, 0.15 and at no higher α.
        let truth = vec![row(0, 1, 0.0, 0.0, 20.0, 1.0)];
        let pred = vec![row(0, 5, 0.0, 0.0, 3.0, 1.0)];
        let iou = trackeval_iou(&truth[0].bbox, &pred[0].bbox);
        assert_eq!(iou, 3.0 / 20.0);
        assert!(iou < alphas()[2]);
        let s = hota_scores(&truth, &pred);
        let tp: Vec<usize> = s.per_alpha.iter().map(|a| a.tp).collect();
        assert_eq!(&tp[..3], &[1, 1, 1]);
        assert!(tp[3..].iter().all(|&t| t == 0));
        // Matched α: DetA = AssA = HOTA = 1, LocA = 0.15; unmatched α: DetA = AssA = HOTA = 0
        // (FN = FP = 1), LocA = 1e-10 / 1e-10 = 1. Means: HOTA = 3/19 and
        // LocA = (3·0.15 + 16)/19, to a few roundings of the 19-term sums (1e-15).
        assert!((s.hota - 3.0 / 19.0).abs() < TOL);
        assert!((s.det_a - 3.0 / 19.0).abs() < TOL);
        assert!((s.loc_a - (3.0 * 0.15 + 16.0) / 19.0).abs() < TOL);
        assert_eq!(s.per_alpha[3].fn_, 1);
        assert_eq!(s.per_alpha[3].fp, 1);
        assert_eq!(s.per_alpha[3].loc_a, 1.0);
    }

    #[test]
    fn alignment_beats_frame_iou() {
        // Two objects side by side for 6 frames, tracked perfectly as A (id 100) and B (id 200)
        // in frames 0–4; in frame 5 only A is there, at (4,0,10,10): IoU 6/14 ≈ 0.43 with
        // object 1 (0,0,10,10) and 9/11 ≈ 0.82 with object 2 (5,0,10,10). By IoU alone A would
        // go to object 2; the global alignment (A has covered object 1 before) gives it to
        // object 1, for every α alike. So at α = 0.05: TP = 11, FN = 1 and
        // LocA = (10 + 6/14) / 11; at α = 0.45 > 6/14 the pair is dropped (TP = 10, FN = 2), not
        // re-matched to object 2. Sums of a few terms: 1e-15.
        let mut truth = Vec::new();
        let mut pred = Vec::new();
        for f in 0..6 {
            truth.push(row(f, 1, 0.0, 0.0, 10.0, 10.0));
            truth.push(row(f, 2, 5.0, 0.0, 10.0, 10.0));
            if f < 5 {
                pred.push(row(f, 100, 0.0, 0.0, 10.0, 10.0));
                pred.push(row(f, 200, 5.0, 0.0, 10.0, 10.0));
            } else {
                pred.push(row(f, 100, 4.0, 0.0, 10.0, 10.0));
            }
        }
        let s = hota_scores(&truth, &pred);
        let (a0, a8) = (&s.per_alpha[0], &s.per_alpha[8]);
        assert_eq!((a0.tp, a0.fn_, a0.fp), (11, 1, 0));
        assert!((a0.loc_a - (10.0 + 6.0 / 14.0) / 11.0).abs() < TOL, "{}", a0.loc_a);
        assert_eq!((a8.tp, a8.fn_, a8.fp), (10, 2, 1));
    }
}
