//! Outlier frames of the compensated flow: Algorithm 3 of Ferrante, Gilles, Parameswaran
//! (Section 3.2, "leave-one-out cross validation for outliers in optical flow"), and their
//! replacement by interpolation in time.
//!
//! With `‖F_k‖` the largest flow magnitude of frame `k` (of `N`):
//! `M_i = 1/(N − 1) Σ_{j≠i} ‖F_j‖` (leave-one-out means), `M̃` their mean, `S̃` their
//! standard deviation, and frame `i` is flagged when `|M_i − M̃| > κ S̃`, κ = 5.
//!
//! - The paper prints `S̃ = sqrt(1/(N − 1) Σ |M̃ − M_m|)`, a square root of a mean absolute
//!   deviation, which has the wrong units (the square root of a flow); this follows its text
//!   ("outside of five standard deviations") and uses the sample standard deviation
//!   `S̃ = sqrt(1/(N − 1) Σ (M_m − M̃)²)`.
//! - Since `M_i − M̃ = (m̄ − ‖F_i‖)/(N − 1)` and `S̃ = std(‖F‖)/(N − 1)`, the test is a
//!   z-score of the per-frame maxima, `|‖F_i‖ − m̄| > κ·std(‖F‖)`. One frame can be at most
//!   `(N − 1)/√N` standard deviations from the mean, so with κ = 5 nothing can be flagged in
//!   sequences of fewer than 27 frames (26/√27 ≈ 5.004).
//!
//! Flagged frames are replaced by linear interpolation in time between the nearest unflagged
//! frames before and after (a copy of the nearest one at the ends).

use ndarray::Axis;
use serde::{Deserialize, Serialize};

use super::error::{Error, Result};
use crate::core::FlowVolume;

/// Parameters of Algorithm 3.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutlierParams {
    /// `κ`, the threshold in standard deviations, `> 0`. Default 5 (the paper, Section 3.2).
    pub kappa: f64,
}

impl Default for OutlierParams {
    fn default() -> Self {
        OutlierParams { kappa: 5.0 }
    }
}

/// What Algorithm 3 found (written as `outliers.json` by the command line).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutlierReport {
    /// `κ` used.
    pub kappa: f64,
    /// `‖F_k‖`: the largest flow magnitude of each frame, px.
    pub frame_max: Vec<f64>,
    /// `M_i`: the leave-one-out means, px.
    pub leave_one_out_mean: Vec<f64>,
    /// `M̃`, px.
    pub mean: f64,
    /// `S̃`, px.
    pub std: f64,
    /// Flagged frames, 0-based, ascending.
    pub flagged: Vec<usize>,
}

/// Runs Algorithm 3 on `volume` (flagging only; see [`repair_outlier_frames`]).
///
/// # Errors
/// [`Error::BadParameter`] for κ out of range.
pub fn find_outlier_frames(volume: &FlowVolume, params: &OutlierParams) -> Result<OutlierReport> {
    if !(params.kappa.is_finite() && params.kappa > 0.0) {
        return Err(Error::BadParameter {
            name: "kappa",
            value: params.kappa.to_string(),
            reason: "must be a finite number > 0",
        });
    }
    let frame_max: Vec<f64> = volume
        .as_complex()
        .axis_iter(Axis(0))
        .map(|p| {
            p.iter()
                .map(|z| f64::from(z.norm()))
                .filter(|m| m.is_finite())
                .fold(0.0, f64::max)
        })
        .collect();
    let n = frame_max.len();
    let mut report = OutlierReport {
        kappa: params.kappa,
        frame_max,
        leave_one_out_mean: Vec::new(),
        mean: 0.0,
        std: 0.0,
        flagged: Vec::new(),
    };
    if n < 3 {
        // Leave-one-out needs two others to vary.
        return Ok(report);
    }
    let total: f64 = report.frame_max.iter().sum();
    report.leave_one_out_mean = report.frame_max.iter().map(|m| (total - m) / (n - 1) as f64).collect();
    report.mean = report.leave_one_out_mean.iter().sum::<f64>() / n as f64;
    let var = report
        .leave_one_out_mean
        .iter()
        .map(|m| (m - report.mean).powi(2))
        .sum::<f64>()
        / (n - 1) as f64;
    report.std = var.sqrt();
    report.flagged = (0..n)
        .filter(|&i| (report.leave_one_out_mean[i] - report.mean).abs() > params.kappa * report.std)
        .collect();
    Ok(report)
}

/// Replaces the frames `flagged` (0-based) by linear interpolation in time between the
/// nearest frames not flagged (copies at the ends). Nothing changes when every frame is
/// flagged.
///
/// # Panics
/// If an index is out of range.
pub fn replace_frames(volume: &mut FlowVolume, flagged: &[usize]) {
    let n = volume.len();
    let mut bad = vec![false; n];
    for &i in flagged {
        bad[i] = true;
    }
    let good: Vec<usize> = (0..n).filter(|&i| !bad[i]).collect();
    if good.is_empty() {
        return;
    }
    let data = volume.as_complex_mut();
    for i in (0..n).filter(|&i| bad[i]) {
        let before = good.iter().rev().find(|&&g| g < i).copied();
        let after = good.iter().find(|&&g| g > i).copied();
        let (a, b, t) = match (before, after) {
            (Some(a), Some(b)) => (a, b, (i - a) as f32 / (b - a) as f32),
            (Some(a), None) => (a, a, 0.0),
            (None, Some(b)) => (b, b, 0.0),
            (None, None) => unreachable!("some frame is good"),
        };
        let (pa, pb) = (
            data.index_axis(Axis(0), a).to_owned(),
            data.index_axis(Axis(0), b).to_owned(),
        );
        let mut target = data.index_axis_mut(Axis(0), i);
        ndarray::Zip::from(&mut target)
            .and(&pa)
            .and(&pb)
            .for_each(|o, &x, &y| *o = x * (1.0 - t) + y * t);
    }
}

/// [`find_outlier_frames`], then [`replace_frames`] for the flagged ones.
///
/// # Errors
/// As [`find_outlier_frames`].
pub fn repair_outlier_frames(volume: &mut FlowVolume, params: &OutlierParams) -> Result<OutlierReport> {
    let report = find_outlier_frames(volume, params)?;
    replace_frames(volume, &report.flagged);
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::Complex;

    /// A clean volume: small smooth flow with a little frame-to-frame variation.
    fn clean(t: usize) -> FlowVolume {
        let mut v = FlowVolume::zeros(t, 12, 16);
        for ((k, r, c), z) in v.as_complex_mut().indexed_iter_mut() {
            let a = 0.3 * ((k as f32 * 0.7).sin() + 1.5);
            *z = Complex::new(a * (r as f32 * 0.3).cos(), a * (c as f32 * 0.2).sin());
        }
        v
    }

    #[test]
    fn a_spike_frame_is_found_and_replaced() {
        let t = 40;
        let mut v = clean(t);
        let original = v.clone();
        v.as_complex_mut()[[17, 5, 7]] = Complex::new(60.0, -40.0);
        let report = repair_outlier_frames(&mut v, &OutlierParams::default()).unwrap();
        assert_eq!(report.flagged, vec![17]);
        // Frame 17 is now the average of 16 and 18 (exact in f32 up to one rounding).
        for r in 0..12 {
            for c in 0..16 {
                let want = (original.as_complex()[[16, r, c]] + original.as_complex()[[18, r, c]]) * 0.5;
                assert!((v.as_complex()[[17, r, c]] - want).norm() < 1e-6);
            }
        }
        // Other frames untouched.
        assert_eq!(v.plane(3), original.plane(3));
    }

    #[test]
    fn a_clean_volume_flags_nothing() {
        for t in [3, 27, 40, 120] {
            let report = find_outlier_frames(&clean(t), &OutlierParams::default()).unwrap();
            assert!(report.flagged.is_empty(), "{t} frames: {:?}", report.flagged);
        }
    }

    /// The equivalence stated in the docs: with fewer than 27 frames a single spike, however
    /// large, stays within 5 standard deviations; at 27 it can just leave them.
    #[test]
    fn short_sequences_cannot_flag_with_kappa_5() {
        let mut v = clean(26);
        v.as_complex_mut()[[10, 0, 0]] = Complex::new(1e6, 0.0);
        assert!(find_outlier_frames(&v, &OutlierParams::default())
            .unwrap()
            .flagged
            .is_empty());
        let mut v = clean(27);
        v.as_complex_mut()[[10, 0, 0]] = Complex::new(1e6, 0.0);
        assert_eq!(
            find_outlier_frames(&v, &OutlierParams::default()).unwrap().flagged,
            vec![10]
        );
    }

    #[test]
    fn ends_are_copied_and_bad_kappa_is_refused() {
        let mut v = clean(10);
        let original = v.clone();
        replace_frames(&mut v, &[0, 9, 8]);
        assert_eq!(v.plane(0), original.plane(1));
        assert_eq!(v.plane(9), original.plane(7));
        assert_eq!(v.plane(8), original.plane(7));
        let e = find_outlier_frames(&v, &OutlierParams { kappa: 0.0 }).unwrap_err();
        assert!(matches!(e, Error::BadParameter { name: "kappa", .. }));
    }
}
