//! The camera-motion models behind one enum, [`CameraModel`], and the functions that apply
//! one to a flow volume or a list of flow fields: the camera flow `M` of each field and the
//! compensated flow `V_c = V − M` (Ferrante, Gilles, Parameswaran, Section 2).

use ndarray::Axis;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::analytic::{self, interior_minimum, region_bounds, AveragingRegion};
use super::error::{Error, Result};
use super::gaussian::{from_plane, to_plane, GaussianParams, GaussianSmoother};
use super::polynomial;
use super::rigid::RigidMotion;
use super::segmented::{self, SegmentParams};
use crate::core::{is_known_flow, Complex, Flow, FlowVolume};

/// Which camera-motion model to subtract.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CameraModel {
    /// No camera motion: `M = 0`, `V_c = V`.
    None,
    /// The paper's empirical model (its default): the Gaussian low-pass of each component
    /// ([`super::gaussian`]).
    #[default]
    Gaussian,
    /// Algorithm 1: eq. 1 fitted in closed form under a constant depth
    /// ([`super::analytic`]).
    Analytic,
    /// A least-squares quadratic of the low-passed flow on inlier pixels
    /// ([`super::polynomial`]).
    Polynomial,
    /// The Gaussian low-pass fitted by normalised convolution inside each region of coherent
    /// motion bounded by steps of the flow (near layers), the background's elsewhere:
    /// `M(x) = Σ_y g(x − y) 1_R(y) V(y) / Σ_y g(x − y) 1_R(y)` for `x` in region `R`
    /// ([`super::segmented`]).
    Segmented,
}

impl CameraModel {
    /// The name the command line uses.
    pub fn name(self) -> &'static str {
        match self {
            CameraModel::None => "none",
            CameraModel::Gaussian => "gaussian",
            CameraModel::Analytic => "analytic",
            CameraModel::Polynomial => "polynomial",
            CameraModel::Segmented => "segmented",
        }
    }
}

/// Parameters of the camera-motion stage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraParams {
    /// The model. Default [`CameraModel::Gaussian`] (the paper's choice, Section 2.3).
    pub model: CameraModel,
    /// The Gaussian low-pass (every model but `None` uses it). Default σ = 1/7 of each side,
    /// truncated at 2σ.
    pub smoothing: GaussianParams,
    /// Where the analytic and polynomial models take their averages and fit. Default
    /// [`AveragingRegion::Interior`] (see [`super::analytic`]).
    pub region: AveragingRegion,
    /// The polynomial model's inlier fence: pixels with `|f| ≤ median + fence · IQR` are
    /// fitted. `> 0` (infinite keeps every pixel). Default 1.5 (Tukey's fence).
    pub fence: f64,
    /// The segmented model's segmentation (see [`SegmentParams`]; `[camera.segments]`).
    pub segments: SegmentParams,
}

impl Default for CameraParams {
    fn default() -> Self {
        CameraParams {
            model: CameraModel::Gaussian,
            smoothing: GaussianParams::default(),
            region: AveragingRegion::Interior,
            fence: 1.5,
            segments: SegmentParams::default(),
        }
    }
}

/// The camera flow of one field.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraEstimate {
    /// `M`, in pixels.
    pub flow: Flow,
    /// The rigid motion fitted by the analytic model (`None` for the others).
    pub motion: Option<RigidMotion>,
    /// Pixels the polynomial model fitted (`None` for the others).
    pub inliers: Option<usize>,
}

/// A camera model planned for one frame size.
#[derive(Debug)]
pub struct Camera {
    params: CameraParams,
    h: usize,
    w: usize,
    smoother: Option<GaussianSmoother>,
}

impl Camera {
    /// Plans `params.model` for `h × w` fields.
    ///
    /// # Errors
    /// [`Error::BadParameter`], [`Error::EmptyFrame`], and [`Error::FrameTooSmall`] when the
    /// analytic or polynomial model's interior region is empty.
    pub fn new(h: usize, w: usize, params: &CameraParams) -> Result<Self> {
        if h == 0 || w == 0 {
            return Err(Error::EmptyFrame { h, w });
        }
        if params.model == CameraModel::Polynomial && (params.fence.is_nan() || params.fence <= 0.0) {
            return Err(Error::BadParameter {
                name: "fence",
                value: params.fence.to_string(),
                reason: "must be > 0",
            });
        }
        if params.model == CameraModel::Segmented {
            params.segments.validate()?;
        }
        let smoother = match params.model {
            CameraModel::None => None,
            _ => Some(GaussianSmoother::new(h, w, &params.smoothing)?),
        };
        if let (Some(s), CameraModel::Analytic | CameraModel::Polynomial) = (&smoother, params.model) {
            if region_bounds(h, w, s.radii(), params.region).is_none() {
                let (min_h, min_w) = interior_minimum(s.radii());
                return Err(Error::FrameTooSmall {
                    model: params.model.name(),
                    h,
                    w,
                    min_h,
                    min_w,
                });
            }
        }
        Ok(Camera {
            params: *params,
            h,
            w,
            smoother,
        })
    }

    /// The camera flow of one `u + i·v` plane (row-major `h × w`); `frame` names it in errors.
    fn estimate_plane(
        &self,
        plane: &[Complex],
        frame: usize,
    ) -> Result<(Vec<Complex>, Option<RigidMotion>, Option<usize>)> {
        let (h, w) = (self.h, self.w);
        let region = self.params.region;
        Ok(match (self.params.model, &self.smoother) {
            (CameraModel::None, _) | (_, None) => (vec![Complex::default(); h * w], None, None),
            (CameraModel::Gaussian, Some(s)) => {
                let mut m = plane.to_vec();
                s.smooth_plane(&mut m);
                (m, None, None)
            }
            (CameraModel::Analytic, Some(s)) => {
                let motion = analytic::fit_plane(s, plane, h, w, region).expect("region checked by Camera::new");
                (to_plane(&motion.flow(h, w)), Some(motion), None)
            }
            (CameraModel::Polynomial, Some(s)) => {
                let q = polynomial::fit_plane(s, plane, h, w, region, self.params.fence)
                    .ok_or(Error::DegenerateFit { frame })?;
                (q.plane(h, w), None, Some(q.inliers))
            }
            (CameraModel::Segmented, Some(s)) => (
                segmented::estimate_plane(s, &self.params.segments, plane, h, w),
                None,
                None,
            ),
        })
    }

    /// The camera flow of one field.
    ///
    /// # Errors
    /// [`Error::SizeMismatch`] for a field of another size, [`Error::NonFinite`] for unknown
    /// or non-finite values, [`Error::DegenerateFit`] when the polynomial's inliers do not
    /// determine it.
    pub fn estimate(&self, field: &Flow) -> Result<CameraEstimate> {
        self.check(field, 0)?;
        let (m, motion, inliers) = self.estimate_plane(&to_plane(field), 0)?;
        Ok(CameraEstimate {
            flow: from_plane(&m, self.h, self.w),
            motion,
            inliers,
        })
    }

    fn check(&self, field: &Flow, frame: usize) -> Result<()> {
        let (h, w) = field.dim();
        if (h, w) != (self.h, self.w) {
            return Err(Error::SizeMismatch {
                frame,
                expected_w: self.w,
                expected_h: self.h,
                found_w: w,
                found_h: h,
            });
        }
        check_known(field.u().iter().zip(field.v().iter()).map(|(&u, &v)| (u, v)), w, frame)
    }
}

fn check_known(values: impl Iterator<Item = (f32, f32)>, w: usize, frame: usize) -> Result<()> {
    for (i, (u, v)) in values.enumerate() {
        if !is_known_flow(u, v) {
            return Err(Error::NonFinite {
                frame,
                row: i / w,
                col: i % w,
            });
        }
    }
    Ok(())
}

/// The result of [`compensate_volume`].
#[derive(Debug, Clone, PartialEq)]
pub struct Compensation {
    /// `M` of every field.
    pub camera: FlowVolume,
    /// The analytic model's rigid motion of every field (empty for the other models).
    pub motions: Vec<RigidMotion>,
    /// The polynomial model's inlier count of every field (empty for the other models).
    pub inliers: Vec<usize>,
}

/// Replaces every field `V` of `volume` by `V_c = V − M` and returns the camera flows `M`.
/// Fields are processed in parallel; the result does not depend on the thread count.
///
/// # Errors
/// As [`Camera::new`] and [`Camera::estimate`].
pub fn compensate_volume(volume: &mut FlowVolume, params: &CameraParams) -> Result<Compensation> {
    let (t, h, w) = volume.dim();
    if t == 0 {
        return Err(Error::NoFields);
    }
    let camera = Camera::new(h, w, params)?;
    for (k, p) in volume.as_complex().axis_iter(Axis(0)).enumerate() {
        check_known(p.iter().map(|z| (z.re, z.im)), w, k)?;
    }
    let results: Vec<Result<_>> = volume
        .as_complex()
        .axis_iter(Axis(0))
        .into_par_iter()
        .enumerate()
        .map(|(k, p)| match p.as_slice() {
            Some(plane) => camera.estimate_plane(plane, k),
            None => camera.estimate_plane(&p.iter().copied().collect::<Vec<Complex>>(), k),
        })
        .collect();
    let mut m = FlowVolume::zeros(t, h, w);
    let (mut motions, mut inliers) = (Vec::new(), Vec::new());
    for (k, r) in results.into_iter().enumerate() {
        let (plane, motion, count) = r?;
        motions.extend(motion);
        inliers.extend(count);
        let mut dst = m.as_complex_mut().index_axis_mut(Axis(0), k);
        let mut v = volume.as_complex_mut().index_axis_mut(Axis(0), k);
        for ((d, vv), &mm) in dst.iter_mut().zip(v.iter_mut()).zip(&plane) {
            *d = mm;
            *vv -= mm;
        }
    }
    Ok(Compensation {
        camera: m,
        motions,
        inliers,
    })
}

/// The camera flow of every field of `fields` (all of one size), in parallel.
///
/// # Errors
/// [`Error::NoFields`], [`Error::SizeMismatch`], and as [`Camera::estimate`].
pub fn estimate_camera(fields: &[Flow], params: &CameraParams) -> Result<Vec<CameraEstimate>> {
    let first = fields.first().ok_or(Error::NoFields)?;
    let (h, w) = first.dim();
    let camera = Camera::new(h, w, params)?;
    for (k, f) in fields.iter().enumerate() {
        camera.check(f, k)?;
    }
    fields
        .par_iter()
        .enumerate()
        .map(|(k, f)| {
            let (m, motion, inliers) = camera.estimate_plane(&to_plane(f), k)?;
            Ok(CameraEstimate {
                flow: from_plane(&m, h, w),
                motion,
                inliers,
            })
        })
        .collect()
}

/// `V_c = V − M` of every field, with the camera estimates.
///
/// # Errors
/// As [`estimate_camera`].
pub fn compensate_fields(fields: &[Flow], params: &CameraParams) -> Result<(Vec<Flow>, Vec<CameraEstimate>)> {
    let estimates = estimate_camera(fields, params)?;
    let compensated = fields
        .iter()
        .zip(&estimates)
        .map(|(f, e)| Flow::new(f.u() - e.flow.u(), f.v() - e.flow.v()))
        .collect();
    Ok((compensated, estimates))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rigid_fields(t: usize, h: usize, w: usize) -> Vec<Flow> {
        (0..t)
            .map(|k| {
                RigidMotion {
                    omega: [0.001 * k as f64, -0.002, 0.003],
                    t_over_z: [0.004, 0.0, 0.002 * k as f64],
                }
                .flow(h, w)
            })
            .collect()
    }

    /// Every model removes a rigid camera motion well away from the borders (the Gaussian
    /// model is exact for linear parts there only up to its added constant, hence the looser
    /// bound), and volume and field functions agree exactly.
    #[test]
    fn models_remove_rigid_camera_motion() {
        let (t, h, w) = (3, 60, 80);
        let fields = rigid_fields(t, h, w);
        for (model, tol) in [
            (CameraModel::Analytic, 1e-3),
            (CameraModel::Polynomial, 1e-3),
            (CameraModel::Gaussian, 0.05),
            // No steps in a rigid motion's flow: the Gaussian model (segmented::tests).
            (CameraModel::Segmented, 0.05),
        ] {
            let params = CameraParams {
                model,
                ..Default::default()
            };
            let mut vol = FlowVolume::from_fields(&fields);
            let comp = compensate_volume(&mut vol, &params).unwrap();
            let (vc, est) = compensate_fields(&fields, &params).unwrap();
            for k in 0..t {
                assert_eq!(vol.field(k), vc[k], "{model:?}: volume and fields differ");
                assert_eq!(comp.camera.field(k), est[k].flow);
                let max_v = fields[k].max_magnitude();
                // Compare in the central third, where every model should be near exact.
                let (u, v) = (vc[k].u(), vc[k].v());
                let mut worst = 0f32;
                for r in h / 3..2 * h / 3 {
                    for c in w / 3..2 * w / 3 {
                        worst = worst.max(u[[r, c]].hypot(v[[r, c]]));
                    }
                }
                assert!(worst <= tol * max_v, "{model:?} frame {k}: residual {worst} of {max_v}");
            }
            assert_eq!(comp.motions.len(), if model == CameraModel::Analytic { t } else { 0 });
            assert_eq!(comp.inliers.len(), if model == CameraModel::Polynomial { t } else { 0 });
        }
        // None leaves the flow as it is.
        let mut vol = FlowVolume::from_fields(&fields);
        let params = CameraParams {
            model: CameraModel::None,
            ..Default::default()
        };
        let comp = compensate_volume(&mut vol, &params).unwrap();
        assert_eq!(vol, FlowVolume::from_fields(&fields));
        assert!(comp.camera.as_complex().iter().all(|z| *z == Complex::default()));
    }

    #[test]
    fn bad_fields_are_named_errors() {
        let mut fields = rigid_fields(2, 30, 40);
        let e = estimate_camera(&[], &CameraParams::default()).unwrap_err();
        assert_eq!(e, Error::NoFields);
        fields.push(Flow::zeros(30, 41));
        let e = estimate_camera(&fields, &CameraParams::default()).unwrap_err();
        assert!(
            matches!(
                e,
                Error::SizeMismatch {
                    frame: 2,
                    found_w: 41,
                    ..
                }
            ),
            "{e}"
        );
        let mut vol = FlowVolume::from_fields(&fields[..2]);
        vol.as_complex_mut()[[1, 2, 3]] = Complex::new(1e10, 0.0);
        let e = compensate_volume(&mut vol, &CameraParams::default()).unwrap_err();
        assert_eq!(
            e,
            Error::NonFinite {
                frame: 1,
                row: 2,
                col: 3
            }
        );
        let tiny = [Flow::zeros(8, 8)];
        let e = estimate_camera(
            &tiny,
            &CameraParams {
                model: CameraModel::Analytic,
                ..Default::default()
            },
        )
        .unwrap_err();
        assert!(matches!(e, Error::FrameTooSmall { .. }), "{e}");
        assert!(e.to_string().contains("analytic"), "{e}");
        // The segmented model's parameters are checked when it is planned.
        let params = CameraParams {
            model: CameraModel::Segmented,
            segments: SegmentParams {
                min_area: 0.0,
                ..Default::default()
            },
            ..Default::default()
        };
        let e = Camera::new(30, 40, &params).unwrap_err();
        assert!(
            matches!(
                e,
                Error::BadParameter {
                    name: "segments.min_area",
                    ..
                }
            ),
            "{e}"
        );
    }
}
