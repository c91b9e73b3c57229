//! The 3-D fast discrete curvelet transform via wrapping over the whole `(t, y, x)` volume
//! (Ying, Demanet, Candès, "3D discrete curvelet transform", Proc. SPIE 5914, 2005,
//! doi:10.1117/12.616205): six pyramids of wedges per scale, `n × n` per face.

use ndarray::{ArrayView3, ArrayViewMut3};

use super::fft::Work;
use super::tiling::Tiling;
use super::wrapping::WrapPlan;
use super::{band_infos, check_layout, check_scales, copy_row_major, plan_coefficients, BandInfo, Error, Finest};
use crate::core::Complex;
use crate::decompose::cshrink::Shrink;
use crate::decompose::{Coefficients, Transform};

const NAME: &str = "curvelet3d";

/// Parameters of [`Curvelet3d`]; the defaults are CurveLab's `fdct3d`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Curvelet3dParams {
    /// `nbscales`: number of scales, the coarsest included. `None` takes CurveLab's default
    /// `⌊log2(min(T, H, W))⌋ − 2`. Valid: at least 3 with wavelets at the finest scale (2 with
    /// curvelets), and every axis at least `3·2^(nbscales−1)` samples long.
    pub nbscales: Option<usize>,
    /// `nbdstz_coarse`: directions per transverse axis on each of the six faces at the
    /// second-coarsest scale, doubling every other scale (`6·n²` wedges at a scale with `n`).
    /// Default 8 (CurveLab); valid: at least 2, and few enough that every wedge holds a
    /// frequency sample.
    pub nbdstz_coarse: usize,
    /// What the finest scale holds. Default [`Finest::Wavelets`] (CurveLab).
    pub finest: Finest,
}

impl Default for Curvelet3dParams {
    fn default() -> Self {
        Self {
            nbscales: None,
            nbdstz_coarse: 8,
            finest: Finest::Wavelets,
        }
    }
}

/// A planned 3-D curvelet transform of complex `T × H × W` volumes over `(t, y, x)`, a
/// Parseval tight frame. Bands: the coarsest first, then the wedges scale by scale, then (with
/// [`Finest::Wavelets`]) the isotropic finest band; each band is one box in `(t, y, x)` order.
#[derive(Debug)]
pub struct Curvelet3d {
    shape: (usize, usize, usize),
    params: Curvelet3dParams,
    plan: WrapPlan<3>,
}

impl Curvelet3d {
    /// Plans the transform of `(T, H, W)` volumes. Fails when the volume is too small for the
    /// scales, or the parameters are out of range.
    pub fn new(shape: (usize, usize, usize), params: &Curvelet3dParams) -> Result<Self, Error> {
        let (t, h, w) = shape;
        if t == 0 || h == 0 || w == 0 {
            return Err(Error::Empty {
                transform: NAME,
                t,
                h,
                w,
            });
        }
        if params.nbdstz_coarse < 2 {
            return Err(Error::BadDirections {
                transform: NAME,
                name: "nbdstz_coarse",
                value: params.nbdstz_coarse,
                reason: "needs at least 2 directions per face axis",
            });
        }
        let min = t.min(h).min(w);
        let (nbscales, hint) = match params.nbscales {
            Some(n) => (n, String::new()),
            None => (
                (min.ilog2() as usize).saturating_sub(2),
                format!(
                    "; that is the default for a shortest axis of {min}: it needs {} samples, or pass nbscales",
                    if params.finest == Finest::Wavelets { 32 } else { 16 }
                ),
            ),
        };
        check_scales(NAME, shape, &[t, h, w], &["t", "y", "x"], nbscales, params.finest, hint)?;
        let tiling = Tiling::new([t, h, w], nbscales, params.finest, params.nbdstz_coarse);
        let plan = WrapPlan::new(&tiling, NAME)?;
        let params = Curvelet3dParams {
            nbscales: Some(nbscales),
            ..params.clone()
        };
        Ok(Self { shape, params, plan })
    }

    /// The parameters, with `nbscales` resolved.
    pub fn params(&self) -> &Curvelet3dParams {
        &self.params
    }

    /// The bands, in the order of [`Transform::new_coefficients`].
    pub fn bands(&self) -> Vec<BandInfo> {
        band_infos(&self.plan)
    }

    /// Number of coefficients over the number of samples.
    pub fn redundancy(&self) -> f64 {
        self.plan.coefficient_len() as f64 / self.plan.len() as f64
    }
}

impl Transform for Curvelet3d {
    fn shape(&self) -> (usize, usize, usize) {
        self.shape
    }

    fn new_coefficients(&self) -> Coefficients {
        plan_coefficients(&self.plan, 1)
    }

    fn forward(&self, x: ArrayView3<'_, Complex>, out: &mut Coefficients) {
        assert_eq!(x.dim(), self.shape, "{NAME}: volume of the wrong shape");
        check_layout(&self.plan, out, 1, NAME);
        let mut outs: Vec<&mut [Complex]> = out.bands.iter_mut().map(|b| b.data.as_mut_slice()).collect();
        self.plan
            .forward_grid(|dst| copy_row_major(&x, dst), &mut outs, true, &mut Work::default());
    }

    fn inverse(&self, c: &Coefficients, mut out: ArrayViewMut3<'_, Complex>) {
        assert_eq!(out.dim(), self.shape, "{NAME}: output of the wrong shape");
        check_layout(&self.plan, c, 1, NAME);
        let ins: Vec<&[Complex]> = c.bands.iter().map(|b| b.data.as_slice()).collect();
        let mut work = Work::default();
        if let Some(dst) = out.as_slice_mut() {
            self.plan.inverse_grid(&ins, dst, true, &mut work);
            return;
        }
        let mut tmp = vec![Complex::default(); self.plan.len()];
        self.plan.inverse_grid(&ins, &mut tmp, true, &mut work);
        out.iter_mut().zip(&tmp).for_each(|(o, v)| *o = *v);
    }

    fn coefficient_len(&self) -> Option<usize> {
        Some(self.plan.coefficient_len())
    }

    /// Band by band ([`WrapPlan::shrink_project_grid`]): one more volume and a group of
    /// bands instead of the whole coefficients; `scratch` is used only for a volume that is
    /// not in standard layout.
    fn shrink_project(&self, mut x: ArrayViewMut3<'_, Complex>, shrink: Shrink, scratch: &mut Coefficients) {
        assert_eq!(x.dim(), self.shape, "{NAME}: volume of the wrong shape");
        match x.as_slice_mut() {
            Some(data) => self
                .plan
                .shrink_project_grid(data, &|band, coarsest| shrink.apply_band(band, coarsest)),
            None => crate::decompose::transform::project_by_coefficients(self, x, shrink, scratch),
        }
    }

    fn name(&self) -> String {
        format!(
            "curvelet3d, {} scales, {} directions per face axis at scale 1, {} at the finest",
            self.plan.nbscales, self.params.nbdstz_coarse, self.plan.finest
        )
    }
}
