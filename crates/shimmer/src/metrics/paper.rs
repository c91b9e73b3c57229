//! The paper's detection scores (§4.2, the tables under its figures 9–12; Fawcett 2006).
//!
//! In each frame, a prediction is a true positive (TP) when its box centre lies inside a
//! ground-truth box, one to one: predictions and boxes are paired by optimal assignment
//! ([`crate::track::assign`]: most pairs, then least total distance between the prediction's
//! centre and the box's centre). Unpaired predictions are false positives (FP), unpaired boxes
//! false negatives (FN). Ground-truth rows with `conf = 0` are don't-care regions: a prediction
//! centred in one is dropped, unless its centre also lies in a real box (so that a don't-care
//! region overlapping an object cannot turn a correct detection into a miss).
//!
//! `F1 = 2TP/(2TP+FP+FN)`, `PPV = TP/(TP+FP)`, `FDR = FP/(TP+FP)`, `FNR = FN/(TP+FN)`,
//! `ACC = TP/(TP+FP+FN)`, three ways:
//!
//! - **pooled** ([`PaperScores::rates`]): counts summed over the frames, then the ratios;
//! - **per-frame mean** ([`PaperScores::frame_mean`]), the paper's convention: each frame's
//!   five ratios, averaged over the scored frames. Every FNR the paper prints is k/(frames − 1)
//!   (10/112, 27/99, 8/99, 6/99), so its tables are such means over the flow fields. A ratio
//!   whose denominator is 0 in a frame enters the mean at its best value that the counts allow:
//!   a frame with no prediction has FDR 0 and PPV 1 (nothing was wrongly reported), a frame
//!   with no ground-truth object has FNR 0 (nothing was missed); F1 and ACC of such frames are
//!   0 unless both counts are 0. A frame where TP + FP + FN = 0 (only don't-care regions and
//!   predictions dropped in them) has no ratio at all and is left out of every mean. With this
//!   rule the paper's tables can be rebuilt from whole counts (the tests below rebuild six of
//!   its nine rows; `bench/paper_tables.py` searches all nine: eight are reproduced): taking
//!   0/0 as 0, or leaving such frames out, gives other PPVs;
//! - **the paper's tables** ([`PaperScores::table_mean`]): the same per-frame mean, but
//!   with the paper's count of misses, `FN = max(0, objects − predictions)`: a frame whose
//!   only prediction lies outside the object's box counts a false positive and no miss. The
//!   tables need it: with one car per frame, its FNRs (k/(frames − 1)) and PPVs can only be
//!   reproduced if such frames add to FDR but not to FNR (in Courtyard2's wavelet row, 54 of
//!   112 frames are of this kind, while its curvelet row, on the same ground truth, has 16).
//!   Use it to compare with the paper's numbers; [`PaperScores::frame_mean`] (Fawcett's counts)
//!   is the one to report.

use serde::{Deserialize, Serialize};

use super::{by_frame, ratio, FrameRows};
use crate::io::mot::MotRow;
use crate::track::assign;

/// True and false positives and negatives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Counts {
    /// TP: predictions centred in a ground-truth box, one to one.
    pub true_positives: usize,
    /// FP: other predictions (dropped ones excepted).
    pub false_positives: usize,
    /// FN: ground-truth boxes without a prediction.
    pub false_negatives: usize,
    /// Predictions dropped for lying in a don't-care region.
    pub dropped: usize,
}

/// The paper's five ratios; NaN where the denominator is 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rates {
    /// F1 = 2TP / (2TP + FP + FN) (↑).
    pub f1: f64,
    /// Positive predictive value (precision), TP / (TP + FP) (↑).
    pub ppv: f64,
    /// False discovery rate, FP / (TP + FP) (↓).
    pub fdr: f64,
    /// False negative rate (miss rate), FN / (TP + FN) (↓).
    pub fnr: f64,
    /// Accuracy as the paper uses it, TP / (TP + FP + FN) (↑).
    pub acc: f64,
}

impl Counts {
    /// The five ratios of these counts.
    pub fn rates(&self) -> Rates {
        let (tp, fp, fn_) = (
            self.true_positives as f64,
            self.false_positives as f64,
            self.false_negatives as f64,
        );
        Rates {
            f1: ratio(2.0 * tp, 2.0 * tp + fp + fn_),
            ppv: ratio(tp, tp + fp),
            fdr: ratio(fp, tp + fp),
            fnr: ratio(fn_, tp + fn_),
            acc: ratio(tp, tp + fp + fn_),
        }
    }

    fn add(&mut self, o: &Counts) {
        self.true_positives += o.true_positives;
        self.false_positives += o.false_positives;
        self.false_negatives += o.false_negatives;
        self.dropped += o.dropped;
    }
}

/// The scores of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameScores {
    /// The 0-based frame.
    pub frame: usize,
    /// Its counts.
    pub counts: Counts,
    /// Its ratios.
    pub rates: Rates,
}

/// Ratios averaged over frames (see the module docs for frames with a zero denominator).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameMean {
    /// The five ratios, each the mean of the frames' ratios.
    pub rates: Rates,
    /// The number of frames averaged (those with TP + FP + FN > 0).
    pub frames: usize,
}

impl FrameMean {
    /// The mean of the frames' ratios, by the paper's rule for zero denominators.
    pub fn of(counts: impl IntoIterator<Item = Counts>) -> FrameMean {
        let (mut sum, mut n) = ([0.0f64; 5], 0usize);
        for c in counts {
            let (tp, fp, fn_) = (
                c.true_positives as f64,
                c.false_positives as f64,
                c.false_negatives as f64,
            );
            if tp + fp + fn_ == 0.0 {
                continue;
            }
            // The best value the counts allow where a denominator is 0: nothing reported
            // means nothing wrongly reported (FDR 0, PPV 1); nothing to find means nothing
            // missed (FNR 0).
            let fdr = if tp + fp > 0.0 { fp / (tp + fp) } else { 0.0 };
            let fnr = if tp + fn_ > 0.0 { fn_ / (tp + fn_) } else { 0.0 };
            let frame = [
                2.0 * tp / (2.0 * tp + fp + fn_),
                fdr,
                1.0 - fdr,
                fnr,
                tp / (tp + fp + fn_),
            ];
            for (s, v) in sum.iter_mut().zip(frame) {
                *s += v;
            }
            n += 1;
        }
        let m = |i: usize| ratio(sum[i], n as f64);
        FrameMean {
            rates: Rates {
                f1: m(0),
                fdr: m(1),
                ppv: m(2),
                fnr: m(3),
                acc: m(4),
            },
            frames: n,
        }
    }
}

/// The paper's scores of a sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperScores {
    /// Per frame, for every frame of either input, in order.
    pub frames: Vec<FrameScores>,
    /// Counts summed over the frames.
    pub pooled: Counts,
    /// The ratios of the pooled counts.
    pub rates: Rates,
    /// The paper's convention: each frame's ratios averaged over the frames.
    pub frame_mean: FrameMean,
    /// As the paper's tables count: per-frame means with `FN = max(0, objects − predictions)`
    /// in each frame (see the module docs).
    pub table_mean: FrameMean,
}

/// The paper's scores of `pred` against `truth` (see the module docs).
pub fn paper_scores(truth: &[MotRow], pred: &[MotRow]) -> PaperScores {
    let mut pooled = Counts::default();
    let frames: Vec<FrameScores> = by_frame(truth, pred)
        .into_iter()
        .map(|(frame, rows)| {
            let counts = frame_counts(&rows);
            pooled.add(&counts);
            FrameScores {
                frame,
                counts,
                rates: counts.rates(),
            }
        })
        .collect();
    let frame_mean = FrameMean::of(frames.iter().map(|f| f.counts));
    let table_mean = FrameMean::of(frames.iter().map(|f| table_counts(&f.counts)));
    PaperScores {
        frames,
        pooled,
        rates: pooled.rates(),
        frame_mean,
        table_mean,
    }
}

/// A frame's counts as the paper's tables count misses: `FN = max(0, objects − predictions)`.
fn table_counts(c: &Counts) -> Counts {
    let objects = c.true_positives + c.false_negatives;
    let predictions = c.true_positives + c.false_positives;
    Counts {
        false_negatives: objects.saturating_sub(predictions),
        ..*c
    }
}

fn frame_counts(rows: &FrameRows<'_>) -> Counts {
    let inside_object = |(x, y): (f64, f64)| rows.objects.iter().any(|g| g.bbox.contains(x, y));
    let mut dropped = 0;
    let preds: Vec<(f64, f64)> = rows
        .predictions
        .iter()
        .map(|p| p.bbox.centre())
        .filter(|&c| {
            let drop = rows.dont_care.iter().any(|d| d.bbox.contains(c.0, c.1)) && !inside_object(c);
            dropped += usize::from(drop);
            !drop
        })
        .collect();
    let (no, np) = (rows.objects.len(), preds.len());
    let mut cost = vec![f64::NAN; no * np];
    for (i, g) in rows.objects.iter().enumerate() {
        let (gx, gy) = g.bbox.centre();
        for (j, &(px, py)) in preds.iter().enumerate() {
            if g.bbox.contains(px, py) {
                cost[i * np + j] = (px - gx).hypot(py - gy);
            }
        }
    }
    let tp = assign(no, np, &cost).len();
    Counts {
        true_positives: tp,
        false_positives: np - tp,
        false_negatives: no - tp,
        dropped,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::BBox;

    fn row(frame: usize, id: i64, l: f64, t: f64, w: f64, h: f64, conf: f64) -> MotRow {
        MotRow {
            frame,
            id,
            bbox: BBox::new(l, t, w, h),
            conf,
            world: [-1.0; 3],
        }
    }

    #[test]
    fn counts_centre_in_box_one_to_one() {
        let truth = vec![
            row(0, 1, 0.0, 0.0, 10.0, 10.0, 1.0),
            row(0, 2, 20.0, 0.0, 10.0, 10.0, 1.0),
            row(1, 1, 0.0, 0.0, 10.0, 10.0, 1.0),
        ];
        let pred = vec![
            // Frame 0: two predictions centred in box 1 (one TP, one FP), none in box 2 (FN);
            // a large box whose centre (25, 5) lies in box 2 although it overlaps box 1 too.
            row(0, 7, 2.0, 2.0, 4.0, 4.0, 1.0),
            row(0, 8, 4.0, 4.0, 4.0, 4.0, 1.0),
            row(0, 9, 15.0, -5.0, 20.0, 20.0, 1.0),
            // Frame 2: a prediction where there is no ground truth (FP).
            row(2, 7, 50.0, 50.0, 4.0, 4.0, 1.0),
        ];
        let s = paper_scores(&truth, &pred);
        let per: Vec<(usize, usize, usize, usize)> = s
            .frames
            .iter()
            .map(|f| {
                (
                    f.frame,
                    f.counts.true_positives,
                    f.counts.false_positives,
                    f.counts.false_negatives,
                )
            })
            .collect();
        assert_eq!(per, vec![(0, 2, 1, 0), (1, 0, 0, 1), (2, 0, 1, 0)]);
        assert_eq!(
            (
                s.pooled.true_positives,
                s.pooled.false_positives,
                s.pooled.false_negatives
            ),
            (2, 2, 1)
        );
        // F1 = 4/7, PPV = 1/2, FDR = 1/2, FNR = 1/3, ACC = 2/5: one division each, exact to
        // the last bit of the correctly rounded quotient.
        let r = s.rates;
        assert_eq!(
            (r.f1, r.ppv, r.fdr, r.fnr, r.acc),
            (4.0 / 7.0, 0.5, 0.5, 1.0 / 3.0, 0.4)
        );
        // Frame 1 has no prediction: PPV and FDR are 0/0.
        assert!(s.frames[1].rates.ppv.is_nan() && s.frames[1].rates.fdr.is_nan());
        assert_eq!(s.frames[1].rates.f1, 0.0);
    }

    #[test]
    fn one_to_one_prefers_the_assignment_with_most_pairs() {
        // Two overlapping boxes; prediction A's centre lies in both, B's only in box 1. Greedy
        // nearest-centre matching would give A to box 1 and leave B unmatched; the optimal
        // assignment pairs A with box 2 and B with box 1.
        let truth = vec![
            row(0, 1, 0.0, 0.0, 10.0, 10.0, 1.0),
            row(0, 2, 6.0, 0.0, 10.0, 10.0, 1.0),
        ];
        let pred = vec![row(0, 1, 6.0, 3.0, 2.0, 4.0, 1.0), row(0, 2, 1.0, 3.0, 2.0, 4.0, 1.0)];
        let s = paper_scores(&truth, &pred);
        assert_eq!(s.pooled.true_positives, 2);
    }

    #[test]
    fn dont_care_regions_drop_predictions() {
        let truth = vec![
            row(0, 1, 0.0, 0.0, 10.0, 10.0, 1.0),
            row(0, -1, 5.0, 0.0, 40.0, 40.0, 0.0), // don't care, overlapping box 1
        ];
        let pred = vec![
            row(0, 1, 1.0, 1.0, 6.0, 6.0, 1.0),   // centre (4, 4): in box 1 and the region: TP
            row(0, 2, 20.0, 20.0, 4.0, 4.0, 1.0), // centre (22, 22): in the region only: dropped
            row(0, 3, 60.0, 60.0, 4.0, 4.0, 1.0), // elsewhere: FP
        ];
        let s = paper_scores(&truth, &pred);
        assert_eq!(
            s.pooled,
            Counts {
                true_positives: 1,
                false_positives: 1,
                false_negatives: 0,
                dropped: 1
            }
        );
        assert!(paper_scores(&[], &[]).rates.f1.is_nan());
    }
    #[test]
    fn frame_means_follow_the_papers_rule_for_empty_frames() {
        // Frame 0: TP 1, FP 1 (F1 2/3, FDR 1/2, PPV 1/2, FNR 0, ACC 1/2).
        // Frame 1: a miss and no prediction (F1 0, FDR 0/0 → 0, PPV → 1, FNR 1, ACC 0).
        // Frame 2: a prediction and no object (F1 0, FDR 1, PPV 0, FNR 0/0 → 0, ACC 0).
        // Frame 3: only a don't-care region and a prediction dropped in it: left out.
        let truth = vec![
            row(0, 1, 0.0, 0.0, 10.0, 10.0, 1.0),
            row(1, 1, 0.0, 0.0, 10.0, 10.0, 1.0),
            row(3, -1, 0.0, 0.0, 10.0, 10.0, 0.0),
        ];
        let pred = vec![
            row(0, 1, 2.0, 2.0, 4.0, 4.0, 1.0),
            row(0, 2, 50.0, 50.0, 4.0, 4.0, 1.0),
            row(2, 1, 50.0, 50.0, 4.0, 4.0, 1.0),
            row(3, 1, 2.0, 2.0, 4.0, 4.0, 1.0),
        ];
        let m = paper_scores(&truth, &pred).frame_mean;
        assert_eq!(m.frames, 3);
        // Sums of at most three exact small fractions over 3: within 2 ulp of the quotient.
        let close = |a: f64, b: f64| (a - b).abs() <= 4.0 * f64::EPSILON;
        let r = m.rates;
        assert!(close(r.f1, (2.0 / 3.0) / 3.0), "F1 {}", r.f1);
        assert!(close(r.fdr, 1.5 / 3.0), "FDR {}", r.fdr);
        assert!(close(r.ppv, 1.5 / 3.0), "PPV {}", r.ppv);
        assert!(close(r.fnr, 1.0 / 3.0), "FNR {}", r.fnr);
        assert!(close(r.acc, 0.5 / 3.0), "ACC {}", r.acc);
        // The pooled rates of the same counts (TP 1, FP 2, FN 1) differ: F1 2/5.
        assert_eq!(paper_scores(&truth, &pred).rates.f1, 0.4);
        // Nothing at all: no frame, every mean 0/0.
        assert!(FrameMean::of([]).rates.f1.is_nan());
    }

    #[test]
    fn table_counts_miss_only_frames_without_predictions() {
        // One object; the only prediction lies outside its box: Fawcett's counts give TP 0,
        // FP 1, FN 1; the paper's tables count FP 1 and no miss.
        let truth = vec![row(0, 1, 0.0, 0.0, 10.0, 10.0, 1.0)];
        let pred = vec![row(0, 1, 50.0, 50.0, 4.0, 4.0, 1.0)];
        let s = paper_scores(&truth, &pred);
        assert_eq!(s.frame_mean.rates.fnr, 1.0);
        assert_eq!(s.table_mean.rates.fnr, 0.0);
        assert_eq!(s.table_mean.rates.fdr, 1.0);
    }

    /// Frames of one car (one ground-truth box each): `perfect` frames with the car found and
    /// nothing else, `one_fp` frames with the car found and one false positive, `missed` frames
    /// with no prediction, `wrong` frames whose one prediction lies outside the car's box.
    fn composed(perfect: usize, one_fp: usize, missed: usize, wrong: usize) -> (Vec<MotRow>, Vec<MotRow>) {
        let (mut truth, mut pred) = (Vec::new(), Vec::new());
        let kinds = [(perfect, 0), (one_fp, 1), (missed, 2), (wrong, 3)];
        let mut frame = 0;
        for (n, kind) in kinds {
            for _ in 0..n {
                truth.push(row(frame, 1, 0.0, 0.0, 10.0, 10.0, 1.0));
                match kind {
                    0 => pred.push(row(frame, 1, 2.0, 2.0, 4.0, 4.0, 1.0)),
                    1 => {
                        pred.push(row(frame, 1, 2.0, 2.0, 4.0, 4.0, 1.0));
                        pred.push(row(frame, 2, 50.0, 50.0, 4.0, 4.0, 1.0));
                    }
                    2 => {}
                    _ => pred.push(row(frame, 2, 50.0, 50.0, 4.0, 4.0, 1.0)),
                }
                frame += 1;
            }
        }
        (truth, pred)
    }

    #[test]
    fn table_means_reproduce_the_papers_tables() {
        // Rows of the paper's tables (F1, FDR, PPV, ACC, FNR) and the frame counts that give
        // them, found by an exhaustive search over compositions of one-car frames (each row
        // below is the search's only composition, except Courtyard2 u_C, which has three
        // close ones). The paper prints 4 decimals, so each mean must round to its figure:
        // |ours − printed| ≤ 5e-5.
        let rows = [
            (
                "Courtyard2 u_C",
                (75, 11, 10, 16),
                [0.7351, 0.1920, 0.8080, 0.7188, 0.0893],
            ),
            (
                "Courtyard2 u_W",
                (39, 2, 17, 54),
                [0.3601, 0.4911, 0.5089, 0.3571, 0.1518],
            ),
            (
                "Courtyard4 u_C",
                (56, 4, 27, 12),
                [0.5926, 0.1414, 0.8586, 0.5859, 0.2727],
            ),
            (
                "Courtyard4 u_W",
                (36, 5, 36, 22),
                [0.3973, 0.2475, 0.7525, 0.3889, 0.3636],
            ),
            ("Field1 u_C", (73, 0, 8, 18), [0.7374, 0.1818, 0.8182, 0.7374, 0.0808]),
            ("Field1 u_W", (25, 5, 22, 47), [0.2862, 0.5000, 0.5000, 0.2778, 0.2222]),
        ];
        for (name, (p, f, m, w), printed) in rows {
            let (truth, pred) = composed(p, f, m, w);
            let s = paper_scores(&truth, &pred);
            let r = s.table_mean.rates;
            let ours = [r.f1, r.fdr, r.ppv, r.acc, r.fnr];
            for (o, t) in ours.iter().zip(printed) {
                assert!((o - t).abs() <= 5e-5 + 1e-12, "{name}: {ours:?} against {printed:?}");
            }
            // Fawcett's counts add the `wrong` frames to the misses: FNR (m + w)/frames.
            let n = (p + f + m + w) as f64;
            assert!((s.frame_mean.rates.fnr - (m + w) as f64 / n).abs() < 1e-12, "{name}");
        }
    }
}
