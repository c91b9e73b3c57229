//! Choosing a frame by name: [`TransformKind`], the planner [`plan`], and
//! [`decompose_volume`], which runs Algorithm 2 with the frame a kind names.

use ndarray::s;
use serde::{Deserialize, Serialize};

use super::besov::{decompose, decompose_with_scale, normalisation_scale, DecomposeParams, Decomposition};
use super::curvelet::{Curvelet2d, Curvelet2dParams, Curvelet3d, Curvelet3dParams};
use super::error::Result;
use super::wavelet::{Wavelet2d1d, Wavelet2d1dParams, Wavelet3d, Wavelet3dParams};
use super::Transform;
use crate::core::{FlowVolume, Progress};

/// Which frame the decomposition uses, with its parameters. It has no `Default`: the one
/// default frame is the pipeline's ([`crate::pipeline::DecomposeConfig`], 3-D curvelets with as
/// many scales as the clip's shape allows, [`crate::pipeline::DecomposeConfig::kind_for`]),
/// which `shimmer detect` and `shimmer decompose` both take.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum TransformKind {
    /// The 3-D DWT over `(t, y, x)` (the paper's wavelet decomposition).
    Wavelet3d(Wavelet3dParams),
    /// A 2-D DWT per frame ⊗ a 1-D DWT along time (the paper's future work).
    Wavelet2d1d(Wavelet2d1dParams),
    /// The 2-D curvelet transform (FDCT via wrapping) of each frame.
    Curvelet2d(Curvelet2dParams),
    /// The 3-D curvelet transform (FDCT via wrapping) over `(t, y, x)`: the paper's method.
    Curvelet3d(Curvelet3dParams),
}

/// Plans the transform `kind` for `(T, H, W)` volumes, once; the plan is then run on as many
/// volumes of that shape as wanted.
///
/// # Errors
/// What the transform's constructor reports: an empty shape, a parameter out of range, an
/// axis too short for one level.
pub fn plan(kind: &TransformKind, shape: (usize, usize, usize)) -> Result<Box<dyn Transform>> {
    Ok(match kind {
        TransformKind::Wavelet3d(p) => Box::new(Wavelet3d::new(shape, p)?),
        TransformKind::Wavelet2d1d(p) => Box::new(Wavelet2d1d::new(shape, p)?),
        TransformKind::Curvelet2d(p) => Box::new(Curvelet2d::new(shape, p)?),
        TransformKind::Curvelet3d(p) => Box::new(Curvelet3d::new(shape, p)?),
    })
}

/// An orthonormal plan for a padded shape, with that shape.
type PaddedPlan = (Box<dyn Transform>, (usize, usize, usize));

/// Runs Algorithm 2 on `f` with the frame `kind` names, planned for `f`'s shape.
///
/// Wavelets on a volume whose axes `2^levels` does not divide: `f` is zero-padded at the end
/// of each axis to the plan's padded shape, decomposed there with the orthonormal plan of
/// that shape (the fast coefficient loop, at most 4 volumes resident), and `u`, `v` are
/// cropped back; the normalisation keeps `f`'s own range. (Giving [`decompose`] the padded
/// plan itself instead, a redundant Parseval frame, runs the signal-domain loop, which keeps
/// the padding at zero at every step; the two differ only near the padded borders.) Every
/// other case is [`decompose`] with [`plan`]`(kind, shape)`.
///
/// # Errors
/// As [`plan`] and [`decompose`].
pub fn decompose_volume(
    f: FlowVolume,
    kind: &TransformKind,
    params: &DecomposeParams,
    progress: &dyn Progress,
) -> Result<Decomposition> {
    let shape = f.dim();
    let padded_plan: Option<PaddedPlan> = match kind {
        TransformKind::Wavelet3d(p) => {
            let w = Wavelet3d::new(shape, p)?;
            let padded = w.padded_shape();
            let exact = Wavelet3dParams {
                levels: w.levels(),
                ..*p
            };
            (padded != shape)
                .then(|| Wavelet3d::new(padded, &exact).map(|t| (Box::new(t) as Box<dyn Transform>, padded)))
                .transpose()?
        }
        TransformKind::Wavelet2d1d(p) => {
            let w = Wavelet2d1d::new(shape, p)?;
            let padded = w.padded_shape();
            let (ls, lt) = w.levels();
            let exact = Wavelet2d1dParams {
                spatial_levels: ls,
                temporal_levels: lt,
                ..*p
            };
            (padded != shape)
                .then(|| Wavelet2d1d::new(padded, &exact).map(|t| (Box::new(t) as Box<dyn Transform>, padded)))
                .transpose()?
        }
        _ => None,
    };
    let Some((transform, padded)) = padded_plan else {
        let transform = plan(kind, shape)?;
        return decompose(f, transform.as_ref(), params, progress);
    };
    params.validate()?;
    let scale = normalisation_scale(&f)?;
    let (t, h, w) = shape;
    let mut big = FlowVolume::zeros(padded.0, padded.1, padded.2);
    big.as_complex_mut().slice_mut(s![..t, ..h, ..w]).assign(f.as_complex());
    drop(f);
    let d = decompose_with_scale(big, transform.as_ref(), params, progress, scale)?;
    let crop = |v: FlowVolume| FlowVolume::from_complex(v.as_complex().slice(s![..t, ..h, ..w]).to_owned());
    Ok(Decomposition {
        cartoon: crop(d.cartoon),
        texture: crop(d.texture),
        ..d
    })
}
