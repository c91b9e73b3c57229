//! Fast discrete curvelet transforms via wrapping, in 2-D (per frame) and 3-D (over the
//! whole `(t, y, x)` volume), as Parseval tight frames of complex volumes.
//!
//! - E. Candès, L. Demanet, D. Donoho, L. Ying, "Fast discrete curvelet transforms",
//!   Multiscale Model. Simul. 5(3), 861–899, 2006, doi:10.1137/05064182X (the 2-D FDCT via
//!   wrapping, sec. 3 and 6).
//! - L. Ying, L. Demanet, E. Candès, "3D discrete curvelet transform", Proc. SPIE 5914,
//!   Wavelets XI, 591413, 2005, doi:10.1117/12.616205 (the 3-D tiling by six pyramids).
//!
//! The defaults are CurveLab's (`fdct_wrapping`, `fdct3d`): `nbscales = ⌈log2(min(H, W)) − 3⌉`
//! in 2-D and `⌊log2(min(T, H, W))⌋ − 2` in 3-D, 16 angles at the second-coarsest scale in
//! 2-D (4 per face) and 8 directions per transverse axis on each of the 6 faces in 3-D,
//! doubling every other scale, wavelets at the finest scale.
//!
//! | paper / CurveLab | here |
//! | --- | --- |
//! | `nbscales` (`J`), scale `j` (coarsest `1`) | [`Curvelet2dParams::nbscales`], [`Band::scale`] (coarsest `0`) |
//! | `nbangles_coarse` (2-D) / `nbdstz_coarse` (3-D) | [`Curvelet2dParams::nbangles_coarse`] / [`Curvelet3dParams::nbdstz_coarse`] |
//! | `finest` / `allcurvelets` | [`Finest`] |
//! | `W_j`, `V_{j,l}`, `Ũ_{j,l}` (eqs. 3.1–3.4) | `window.rs`; the tiling in `tiling.rs` |
//! | wrapping (sec. 3.3), `L_{1,j} × L_{2,j}` rectangles | the bands' boxes, [`BandInfo::shape`] |
//!
//! Conventions: the unitary DFT is used throughout, so `‖C x‖₂ = ‖x‖₂` and the inverse is the
//! adjoint. Coefficient `n` of a band with box shape `L` sits at grid position
//! `n_i · N_i / L_i` (the band-passed volume sampled on a coarser grid, scaled by
//! `√(N / L)`). Wedges are numbered face by face (axis 0 = `t` in 3-D, `y` in 2-D, positive
//! side, then negative, then the next axis), and inside a face by the direction along each
//! transverse axis, slopes increasing, first transverse axis slowest. A wedge's direction is
//! that of the frequencies it holds, i.e. the normal of the ridges of its curvelets
//! ([`BandKind::Wedge::center`]).
//!
//! [`Band::scale`]: super::Band::scale

mod fdct2d;
mod fdct3d;
mod fft;
mod tiling;
mod window;
mod wrapping;

pub use fdct2d::{Curvelet2d, Curvelet2dParams};
pub use fdct3d::{Curvelet3d, Curvelet3dParams};

use std::fmt;

use ndarray::{ArrayView, Dimension};

use crate::core::Complex;
use crate::decompose::{Band, Coefficients};

/// What the finest scale holds (CurveLab's `finest` / `allcurvelets` option).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Finest {
    /// One isotropic band, the complement of the second-finest low-pass on the whole grid
    /// (CurveLab's default: lower redundancy).
    #[default]
    Wavelets,
    /// Curvelet wedges, on the periodised extension of the grid.
    Curvelets,
}

impl fmt::Display for Finest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Finest::Wavelets => "wavelets",
            Finest::Curvelets => "curvelets",
        })
    }
}

/// What a band of a curvelet plan covers.
#[derive(Debug, Clone, PartialEq)]
pub enum BandKind {
    /// The coarsest, low-pass band (the one the complex shrinkage leaves alone).
    Coarsest,
    /// The isotropic finest band of [`Finest::Wavelets`].
    Wavelet,
    /// A curvelet wedge.
    Wedge {
        /// Axis of the face (the dominant frequency axis), in the grid's axis order.
        face_axis: usize,
        /// Whether the face is the negative side of that axis.
        face_negative: bool,
        /// Unit vector of the wedge's central frequency direction, in the grid's axis
        /// order and in frequency-index units (`k_i`).
        center: Vec<f64>,
    },
}

/// Description of one band of a plan, in the order of the coefficient bands.
#[derive(Debug, Clone, PartialEq)]
pub struct BandInfo {
    /// Scale, 0 for the coarsest.
    pub scale: usize,
    /// Direction index within the scale.
    pub direction: usize,
    /// What the band covers.
    pub kind: BandKind,
    /// Shape of the band's box: `[L_y, L_x]` per frame in 2-D, `[L_t, L_y, L_x]` in 3-D.
    pub shape: Vec<usize>,
    /// Number of frequency samples of the grid (per frame in 2-D) the band's window covers
    /// (periodic copies counted apart).
    pub support: usize,
}

/// Errors of the curvelet plans: every one is a problem with the volume shape or the
/// parameters, named in a one-line message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A volume with a zero-length axis.
    #[error("{transform}: empty volume {t}×{h}×{w}")]
    Empty {
        /// `"curvelet2d"` or `"curvelet3d"`.
        transform: &'static str,
        /// Frames.
        t: usize,
        /// Rows.
        h: usize,
        /// Columns.
        w: usize,
    },
    /// Too few scales to hold one curvelet scale.
    #[error("{transform}: nbscales = {nbscales} leaves no curvelet scale (needs at least {min} with {finest} at the finest scale{hint})")]
    TooFewScales {
        /// `"curvelet2d"` or `"curvelet3d"`.
        transform: &'static str,
        /// The number of scales asked for (or the default for the shape).
        nbscales: usize,
        /// The least number that works.
        min: usize,
        /// The finest-scale option.
        finest: Finest,
        /// Extra advice (empty, or why the default is so small).
        hint: String,
    },
    /// An axis too short for the number of scales.
    #[error("{transform}: volume {t}×{h}×{w} too small for {nbscales} scales: axis {axis} has {len} samples, needs at least {need} (3·2^(nbscales−1))")]
    TooSmall {
        /// `"curvelet2d"` or `"curvelet3d"`.
        transform: &'static str,
        /// Frames.
        t: usize,
        /// Rows.
        h: usize,
        /// Columns.
        w: usize,
        /// The number of scales.
        nbscales: usize,
        /// The short axis (`t`, `y` or `x`).
        axis: &'static str,
        /// Its length.
        len: usize,
        /// The least length that works.
        need: usize,
    },
    /// A bad number of directions.
    #[error("{transform}: {name} = {value}: {reason}")]
    BadDirections {
        /// `"curvelet2d"` or `"curvelet3d"`.
        transform: &'static str,
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: usize,
        /// What it must be.
        reason: &'static str,
    },
    /// A wedge without any frequency sample.
    #[error("{transform}: a wedge of scale {scale} holds no frequency sample: {directions} directions per face axis are too many for this volume (use fewer directions or scales)")]
    EmptyWedge {
        /// `"curvelet2d"` or `"curvelet3d"`.
        transform: &'static str,
        /// The scale.
        scale: usize,
        /// Its directions per transverse axis.
        directions: usize,
    },
    /// A grid too large for the plan's 32-bit indices.
    #[error("{transform}: {len} samples exceed the 2^32 a plan can index")]
    TooLarge {
        /// `"curvelet2d"` or `"curvelet3d"`.
        transform: &'static str,
        /// The number of samples.
        len: usize,
    },
}

/// Shared validation: the number of scales (given or default) against the grid `dims`
/// (named `axes`) of a `t × h × w` volume. `hint` is appended to a too-few-scales message.
fn check_scales(
    transform: &'static str,
    (t, h, w): (usize, usize, usize),
    dims: &[usize],
    axes: &[&'static str],
    nbscales: usize,
    finest: Finest,
    hint: String,
) -> Result<(), Error> {
    let min = match finest {
        Finest::Wavelets => 3,
        Finest::Curvelets => 2,
    };
    if nbscales < min {
        return Err(Error::TooFewScales {
            transform,
            nbscales,
            min,
            finest,
            hint,
        });
    }
    let need = if nbscales > 60 {
        usize::MAX
    } else {
        3usize << (nbscales - 1)
    };
    for (&len, &axis) in dims.iter().zip(axes) {
        if len < need {
            return Err(Error::TooSmall {
                transform,
                t,
                h,
                w,
                nbscales,
                axis,
                len,
                need,
            });
        }
    }
    Ok(())
}

/// `BandInfo` of the bands of a plan (wavelet band last where there is one).
fn band_infos<const D: usize>(plan: &wrapping::WrapPlan<D>) -> Vec<BandInfo> {
    let mut out: Vec<BandInfo> = plan
        .bands
        .iter()
        .map(|b| BandInfo {
            scale: b.scale,
            direction: b.direction,
            kind: b.kind.clone(),
            shape: b.box_dims.to_vec(),
            support: b.support_len(),
        })
        .collect();
    if plan.finest == Finest::Wavelets {
        out.push(BandInfo {
            scale: plan.nbscales - 1,
            direction: 0,
            kind: BandKind::Wavelet,
            shape: plan.dims.to_vec(),
            support: plan.len(),
        });
    }
    out
}

/// Length of each band of one application of `plan` (wavelet band last where there is one).
fn band_lens<const D: usize>(plan: &wrapping::WrapPlan<D>) -> Vec<usize> {
    let mut lens: Vec<usize> = plan.bands.iter().map(|b| b.len()).collect();
    if plan.finest == Finest::Wavelets {
        lens.push(plan.len());
    }
    lens
}

/// Zeroed coefficients of `copies` applications of `plan` (one per frame in 2-D): band `b`
/// holds `copies` boxes of band `b`, one after the other.
fn plan_coefficients<const D: usize>(plan: &wrapping::WrapPlan<D>, copies: usize) -> Coefficients {
    let mut bands: Vec<Band> = plan
        .bands
        .iter()
        .map(|b| Band {
            coarsest: b.kind == BandKind::Coarsest,
            scale: b.scale,
            direction: b.direction,
            data: vec![Complex::default(); b.len() * copies],
        })
        .collect();
    if plan.finest == Finest::Wavelets {
        bands.push(Band {
            coarsest: false,
            scale: plan.nbscales - 1,
            direction: 0,
            data: vec![Complex::default(); plan.len() * copies],
        });
    }
    Coefficients { bands }
}

/// Panics unless `c` has the layout of [`plan_coefficients`]`(plan, copies)`.
fn check_layout<const D: usize>(plan: &wrapping::WrapPlan<D>, c: &Coefficients, copies: usize, name: &str) {
    let lens = band_lens(plan);
    assert_eq!(c.bands.len(), lens.len(), "{name}: coefficients of another plan");
    for (b, len) in c.bands.iter().zip(lens) {
        assert_eq!(b.data.len(), len * copies, "{name}: coefficients of another plan");
    }
}

/// Copies `x` into `dst` in row-major order.
fn copy_row_major<D: Dimension>(x: &ArrayView<'_, Complex, D>, dst: &mut [Complex]) {
    match x.as_slice() {
        Some(s) => dst.copy_from_slice(s),
        None => dst.iter_mut().zip(x.iter()).for_each(|(d, s)| *d = *s),
    }
}

#[cfg(test)]
mod tests;
