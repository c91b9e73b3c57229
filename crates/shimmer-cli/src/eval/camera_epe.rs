//! The camera model's end-point error against the simulator's truth (issue 14): how far the
//! configured model's camera flow `M` lies from the camera-induced flow the simulator rendered,
//! inside the near layer (poles, billboards, fence) and outside it.
//!
//! - Truth: the layered camera flow (`simulate::layered_camera_flow`, what `simulate scene`
//!   writes to `truth/camera_layered/`): eq. 1 at the near layer's depth where the near layer
//!   dominates a pixel, on the background's plane elsewhere (the camera flow itself in scenes
//!   without a near layer). The fence's scenes get it too, although `simulate scene` does not
//!   write it for them.
//! - Pixels: the simulator's labels of frame `k` (field `k` maps frame `k` to `k + 1` on frame
//!   `k`'s grid): "near" where the near layer dominates (`LABEL_NEAR`), "far" where the
//!   background does (`LABEL_FAR`); the moving objects' and dust's pixels are left out (their
//!   flow is not the camera's).
//! - The figure: the mean EPE `|M − M_true|` (px) over a field's pixels of the class, averaged
//!   over the fields that have such pixels; NaN (written `null`, shown `–`) where none has.
//! - `M` is the model on the raw flow, as the pipeline's camera stage computes it (before the
//!   outlier frames are repaired).

use ndarray::Array2;
use shimmer::core::FlowVolume;
use shimmer::motion::{Camera, CameraParams, RigidMotion};
use shimmer::simulate::{layered_camera_flow, LABEL_FAR, LABEL_NEAR};

/// What a simulated case knows of its camera.
pub(crate) struct CameraTruth {
    /// The camera motion of each frame pair.
    pub motions: Vec<RigidMotion>,
    /// The simulator's labels of each frame.
    pub labels: Vec<Array2<u8>>,
    /// The near layer's `Z / Z_near` (1 without a near layer).
    pub near_depth: f64,
}

/// `(near, far)`: the mean EPE of the camera model `params` on `flow` (module docs), px.
///
/// # Errors
/// As [`Camera::new`] and [`Camera::estimate`] (which the pipeline's camera stage also meets).
pub(crate) fn camera_epe(flow: &FlowVolume, truth: &CameraTruth, params: &CameraParams) -> anyhow::Result<(f64, f64)> {
    let (t, h, w) = flow.dim();
    let fields = t.min(truth.motions.len()).min(truth.labels.len());
    if fields == 0 || truth.labels[0].dim() != (h, w) {
        return Ok((f64::NAN, f64::NAN));
    }
    let camera = Camera::new(h, w, params)?;
    let (mut near, mut far) = (Vec::new(), Vec::new());
    for k in 0..fields {
        let m = camera.estimate(&flow.field(k))?.flow;
        let want = layered_camera_flow(&truth.motions[k], &truth.labels[k], truth.near_depth);
        let (mut sn, mut nn, mut sf, mut nf) = (0.0, 0usize, 0.0, 0usize);
        for ((r, c), &l) in truth.labels[k].indexed_iter() {
            let du = f64::from(m.u()[[r, c]] - want.u()[[r, c]]);
            let dv = f64::from(m.v()[[r, c]] - want.v()[[r, c]]);
            match l {
                LABEL_NEAR => (sn, nn) = (sn + du.hypot(dv), nn + 1),
                LABEL_FAR => (sf, nf) = (sf + du.hypot(dv), nf + 1),
                _ => {}
            }
        }
        if nn > 0 {
            near.push(sn / nn as f64);
        }
        if nf > 0 {
            far.push(sf / nf as f64);
        }
    }
    let mean = |v: &[f64]| {
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    Ok((mean(&near), mean(&far)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use shimmer::motion::CameraModel;
    use shimmer::simulate::LABEL_OBJECT0;

    /// With no camera model (`M = 0`) the EPE is the mean magnitude of the truth over each
    /// class's pixels, computed here directly; an object's pixels, whatever their flow, count
    /// in neither class. f64 sums of f32 values of ~1 px: 1e-6.
    #[test]
    fn epe_of_no_model_is_the_truths_magnitude_per_class() {
        let (h, w) = (24, 32);
        let m = RigidMotion {
            omega: [0.0, 0.0, 0.0],
            t_over_z: [0.01, -0.005, 0.0],
        };
        let mut labels = Array2::from_elem((h, w), LABEL_FAR);
        labels.slice_mut(ndarray::s![.., 10..14]).fill(LABEL_NEAR);
        labels.slice_mut(ndarray::s![2..6, 20..26]).fill(LABEL_OBJECT0);
        let truth = layered_camera_flow(&m, &labels, 2.5);
        let mut flow = FlowVolume::from_fields(&[truth.clone(), truth.clone()]);
        // The object's own (large) motion must not count.
        for r in 2..6 {
            for c in 20..26 {
                flow.as_complex_mut()[[0, r, c]] = shimmer::core::Complex::new(50.0, -50.0);
            }
        }
        let ct = CameraTruth {
            motions: vec![m, m],
            labels: vec![labels.clone(), labels.clone()],
            near_depth: 2.5,
        };
        let none = CameraParams {
            model: CameraModel::None,
            ..Default::default()
        };
        let (near, far) = camera_epe(&flow, &ct, &none).unwrap();
        let mean = |want: u8| {
            let v: Vec<f64> = labels
                .indexed_iter()
                .filter(|(_, &l)| l == want)
                .map(|((r, c), _)| f64::from(truth.u()[[r, c]]).hypot(f64::from(truth.v()[[r, c]])))
                .collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        assert!((near - mean(LABEL_NEAR)).abs() < 1e-6, "{near}");
        assert!((far - mean(LABEL_FAR)).abs() < 1e-6, "{far}");
        assert!(near > 2.0 * far, "the near layer moves 2.5 times as fast: {near} {far}");
        // Without near-layer pixels the near figure is undefined (NaN), not 0.
        let flat = CameraTruth {
            labels: vec![Array2::from_elem((h, w), LABEL_FAR); 2],
            ..ct
        };
        let (near, far) = camera_epe(&flow, &flat, &none).unwrap();
        assert!(near.is_nan() && far > 0.0);
    }
}
