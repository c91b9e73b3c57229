//! Scores of predicted boxes against ground truth (issue 7), two families:
//!
//! - [`paper`]: the paper's detection scores (Ferrante, Gilles, Parameswaran, §4.2, after
//!   Fawcett, "An introduction to ROC analysis", Pattern Recognition Letters 27(8), 2006,
//!   doi:10.1016/j.patrec.2005.10.010): a prediction is a true positive when its centre lies
//!   inside a ground-truth box, one to one; F1, PPV, FDR, FNR and ACC per frame and pooled.
//! - [`clear_mot`] and [`identity`]: CLEAR-MOT (Bernardin and Stiefelhagen, EURASIP JIVP 2008,
//!   doi:10.1155/2008/246309) and identity scores (Ristani et al., ECCV workshops 2016,
//!   doi:10.1007/978-3-319-48881-3_2) at IoU ≥ 0.5, computed as py-motmetrics 1.4 does
//!   (its `MOTAccumulator`, `compare_to_groundtruth` and metric definitions), so that the
//!   numbers can be compared with published ones.
//! - [`hota`]: HOTA, DetA, AssA, LocA (Luiten et al., IJCV 2021, doi:10.1007/s11263-020-01375-2)
//!   as trackeval 1.3.0 computes them, on every row as given (its `0/0` conventions, not NaN).
//! - [`masks`]: mean IoU and Dice of label images (segmentation scores).
//!
//! Inputs are MOTChallenge rows ([`MotRow`]): frames, ids and boxes; ground-truth rows with
//! `conf = 0` are don't-care regions. Frames scored are those that appear in either input.
//! Ratios that are `0/0` are NaN (written as `null` in JSON).

pub mod clear_mot;
pub mod hota;
pub mod identity;
pub mod masks;
pub mod paper;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

pub use clear_mot::{mot_scores, MotAccumulator, MotScores};
pub use hota::{hota_scores, HotaScores};
pub use masks::{mask_scores, MaskScores};
pub use paper::{paper_scores, Counts, FrameMean, FrameScores, PaperScores, Rates};

use crate::io::mot::MotRow;

/// What the CLEAR-MOT and identity scores do with ground-truth rows of `conf = 0`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DontCare {
    /// Don't-care regions, as the paper's scores treat them: the rows are not objects, and a
    /// prediction centred in one is dropped unless it overlaps a real object enough to match
    /// it (IoU ≥ the threshold).
    #[default]
    Ignore,
    /// The rows are removed and predictions on them count as false positives
    /// (py-motmetrics' `eval_motchallenge` app, which loads ground truth with
    /// `min_confidence = 1`).
    Drop,
    /// The rows are objects like any other (py-motmetrics' `io.loadtxt` default).
    Keep,
}

/// Parameters of the CLEAR-MOT and identity scores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotParams {
    /// Smallest intersection over union for a prediction to match an object, in (0, 1].
    /// Default 0.5 (the MOTChallenge protocol; py-motmetrics' `distth = 0.5`).
    pub min_iou: f64,
    /// Ground-truth rows with `conf = 0`. Default [`DontCare::Ignore`].
    pub dont_care: DontCare,
}

impl Default for MotParams {
    fn default() -> Self {
        MotParams {
            min_iou: 0.5,
            dont_care: DontCare::Ignore,
        }
    }
}

impl MotParams {
    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), Error> {
        if !(self.min_iou > 0.0 && self.min_iou <= 1.0) {
            return Err(Error::InvalidParam {
                name: "min_iou",
                value: self.min_iou.to_string(),
                reason: "must lie in (0, 1]",
            });
        }
        Ok(())
    }
}

/// Both families of scores for one pair of files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// The paper's detection scores.
    pub paper: PaperScores,
    /// CLEAR-MOT and identity scores.
    pub mot: MotScores,
    /// HOTA scores (every row as given; see [`hota_scores`]).
    pub hota: HotaScores,
}

/// The paper's scores, the CLEAR-MOT / identity scores and the HOTA scores of `pred` against
/// `truth`.
pub fn evaluate(truth: &[MotRow], pred: &[MotRow], params: &MotParams) -> Result<Evaluation, Error> {
    Ok(Evaluation {
        paper: paper_scores(truth, pred),
        mot: mot_scores(truth, pred, params)?,
        hota: hota_scores(truth, pred),
    })
}

/// Errors of the `metrics` module; each `Display` text is one line.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter outside its documented range.
    #[error("scoring parameter {name} = {value}: {reason}")]
    InvalidParam {
        /// Field name in [`MotParams`].
        name: &'static str,
        /// The value given.
        value: String,
        /// The valid range.
        reason: &'static str,
    },
}

/// The rows of one frame: ground-truth objects, don't-care regions and predictions, each in
/// file order.
#[derive(Debug, Default)]
pub(crate) struct FrameRows<'a> {
    /// Every ground-truth row, don't-care ones included.
    pub truth: Vec<&'a MotRow>,
    /// Ground-truth rows with `conf ≠ 0`.
    pub objects: Vec<&'a MotRow>,
    /// Ground-truth rows with `conf = 0`.
    pub dont_care: Vec<&'a MotRow>,
    pub predictions: Vec<&'a MotRow>,
}

/// Rows grouped by frame, frames in increasing order (every frame of either input).
pub(crate) fn by_frame<'a>(truth: &'a [MotRow], pred: &'a [MotRow]) -> BTreeMap<usize, FrameRows<'a>> {
    let mut frames: BTreeMap<usize, FrameRows<'a>> = BTreeMap::new();
    for r in truth {
        let f = frames.entry(r.frame).or_default();
        f.truth.push(r);
        if r.is_dont_care() {
            f.dont_care.push(r);
        } else {
            f.objects.push(r);
        }
    }
    for r in pred {
        frames.entry(r.frame).or_default().predictions.push(r);
    }
    frames
}

/// `a / b` as py-motmetrics' `quiet_divide` (IEEE division: `0/0` is NaN).
pub(crate) fn ratio(a: f64, b: f64) -> f64 {
    a / b
}
