//! Camera-motion flow models and outlier frames (issue 5): the paper's Section 2 and the
//! outlier step of its Section 3.2 (Ferrante, Gilles, Parameswaran).
//!
//! - [`RigidMotion`]: the pinhole rigid-motion flow (eq. 1, Appendix A), shared by the
//!   simulator (which renders camera motion with it) and the analytic model (which fits it).
//! - [`CameraModel`]: which model gives the camera flow `M` — the Gaussian low-pass
//!   ([`GaussianSmoother`], the paper's default), the analytic fit of eq. 1 (Algorithm 1),
//!   a polynomial fit, the Gaussian fitted per depth segment ([`SegmentParams`]), or none —
//!   and [`compensate_volume`] / [`compensate_fields`], which give `V_c = V − M`.
//! - [`find_outlier_frames`] / [`repair_outlier_frames`]: Algorithm 3 and the replacement of
//!   flagged frames by interpolation in time.

mod analytic;
mod camera;
mod error;
mod gaussian;
mod outliers;
mod polynomial;
mod rigid;
mod segmented;

pub use analytic::AveragingRegion;
pub use camera::{
    compensate_fields, compensate_volume, estimate_camera, Camera, CameraEstimate, CameraModel, CameraParams,
    Compensation,
};
pub use error::{Error, Result};
pub(crate) use gaussian::fast_len;
pub use gaussian::{gaussian_kernel, GaussianParams, GaussianSmoother};
pub use outliers::{find_outlier_frames, repair_outlier_frames, replace_frames, OutlierParams, OutlierReport};
pub use rigid::{normalisation_px, RigidMotion};
pub use segmented::SegmentParams;
