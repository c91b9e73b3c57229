//! Segmentation scores of label images (issue 13): per-frame intersection over union and Dice
//! coefficient of the foreground (every non-zero label, whatever its id), averaged over the
//! frames — the mIoU and mDice of the recent turbulence moving-object segmentation
//! challenges, so that shimmer's masks can be compared with segmentation methods.
//!
//! A frame where both the truth and the prediction are empty scores 1 for both (nothing to
//! find, nothing found: DAVIS's convention for its region similarity J); a frame where only
//! one of them is empty scores 0.

use ndarray::Array2;
use serde::{Deserialize, Serialize};

/// Mean IoU and Dice over frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaskScores {
    /// Mean over the frames of `|T ∩ P| / |T ∪ P|`.
    pub miou: f64,
    /// Mean over the frames of `2|T ∩ P| / (|T| + |P|)`.
    pub mdice: f64,
    /// The number of frames averaged.
    pub frames: usize,
}

/// IoU and Dice of one frame's foregrounds (non-zero pixels).
///
/// # Panics
/// If the two images differ in shape (a programmer error: callers check sizes first).
pub fn frame_iou_dice(truth: &Array2<u32>, pred: &Array2<u32>) -> (f64, f64) {
    assert_eq!(truth.dim(), pred.dim(), "label images differ in shape");
    let (mut inter, mut t, mut p) = (0u64, 0u64, 0u64);
    for (&a, &b) in truth.iter().zip(pred.iter()) {
        let (a, b) = (a != 0, b != 0);
        inter += u64::from(a && b);
        t += u64::from(a);
        p += u64::from(b);
    }
    if t + p == 0 {
        return (1.0, 1.0);
    }
    let union = t + p - inter;
    (inter as f64 / union as f64, 2.0 * inter as f64 / (t + p) as f64)
}

/// The mean IoU and Dice over pairs of frames (`truth[k]` against `pred[k]`, as many frames as
/// the shorter list has); NaN means for no frame.
pub fn mask_scores(truth: &[Array2<u32>], pred: &[Array2<u32>]) -> MaskScores {
    let n = truth.len().min(pred.len());
    let (mut iou, mut dice) = (0.0, 0.0);
    for (t, p) in truth.iter().zip(pred) {
        let (i, d) = frame_iou_dice(t, p);
        iou += i;
        dice += d;
    }
    MaskScores {
        miou: iou / n as f64,
        mdice: dice / n as f64,
        frames: n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::array;

    #[test]
    fn iou_and_dice_by_hand() {
        // Truth 3 pixels, prediction 2 (labels differ: only the foreground counts), 1 shared:
        // IoU 1/4, Dice 2/5.
        let t = array![[1u32, 1, 0], [1, 0, 0]];
        let p = array![[0u32, 7, 7], [0, 0, 0]];
        assert_eq!(frame_iou_dice(&t, &p), (0.25, 0.4));
        let empty = Array2::<u32>::zeros((2, 3));
        assert_eq!(frame_iou_dice(&empty, &empty), (1.0, 1.0));
        assert_eq!(frame_iou_dice(&t, &empty), (0.0, 0.0));
        // Means over the three frames: (1/4 + 1 + 0)/3 and (2/5 + 1 + 0)/3, each one rounding
        // of a sum of exact binary fractions and one division: within 1 ulp.
        let s = mask_scores(&[t.clone(), empty.clone(), t], &[p, empty.clone(), empty]);
        assert_eq!(s.frames, 3);
        assert!((s.miou - 1.25 / 3.0).abs() <= f64::EPSILON);
        assert!((s.mdice - 1.4 / 3.0).abs() <= f64::EPSILON);
        assert!(mask_scores(&[], &[]).miou.is_nan());
    }
}
