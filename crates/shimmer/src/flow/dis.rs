//! DIS optical flow: Kroeger, Timofte, Dai, Van Gool, "Fast Optical Flow using Dense Inverse
//! Search", ECCV 2016, <https://doi.org/10.1007/978-3-319-46493-0_29>, as OpenCV implements
//! it in `cv::DISOpticalFlow` (`modules/video/src/dis_flow.cpp`, class `DISOpticalFlowImpl`;
//! its variational refinement is [`super::variational`]).
//!
//! Coarse to fine over a pyramid of factor 2 (OpenCV: `INTER_AREA` reductions, no
//! pre-smoothing), from the coarsest scale `θ_ss` down to the finest `θ_sf`, each level runs:
//! 1. inverse search (paper §2.1): patches of `θ_ps × θ_ps` pixels of `I0`, their top-left
//!    corners on a grid of stride `patch_stride` (`θ_ps·(1 − θ_ov)` in the paper), are matched
//!    in `I1` by inverse-compositional Gauss–Newton on the patch SSD, eq. (3):
//!    `Δu = H⁻¹ Σ ∇I0·(I1(x + u) − I0(x))`, `u ← u − Δu`, with `H = Σ ∇I0 ∇I0ᵀ` computed
//!    once per patch, stopping when the SSD stops decreasing. With mean normalisation (OpenCV's
//!    default) the residual is centred on the patch, so a change of brightness costs nothing:
//!    `SSD = Σ d² − (Σ d)²/n` and `Σ ∇I0·d` becomes `Σ ∇I0·d − Σ d·Σ ∇I0 / n`;
//! 2. spatial propagation (OpenCV's addition, on by default): the grid is swept forward
//!    (rows down, columns right), then backward; before its search each patch takes whichever of
//!    its own estimate and its already-swept neighbours' (left and above, or right and below)
//!    has the lowest SSD. The `θ_it` Gauss–Newton iterations are split between the two sweeps;
//! 3. densification (§2.2, eq. (4)): each pixel's flow is the mean of the flows of the patches
//!    covering it, weighted by `1 / max(1, |I1(x + u_patch) − I0(x)|)`;
//! 4. variational refinement (§2.3) of the dense flow, `variational_refinement_iterations`
//!    fixed-point iterations with weights `α` (smoothness), `δ` (brightness), `γ` (gradient);
//!
//! and the flow is resampled bilinearly onto the next level and doubled. Below `θ_sf` the
//! flow of the finest level is resampled onto the input grid and multiplied by `2^θ_sf`.
//!
//! Symbols: `sx, sy` the sparse (per patch) flow, `u, v` the dense flow, `gx, gy` the Sobel
//! gradient of `I0` (OpenCV's `spatialGradient`, unnormalised: 8 × the derivative, which makes
//! each Gauss–Newton step an eighth of the full step; kept, as it is what OpenCV's presets
//! were tuned with: a full step was measured worse, mean Middlebury EPE 0.853 → 1.039 at
//! ultrafast, 0.726 → 0.794 at fast, 0.606 → 0.644 at medium), `h11, h12, h22` the entries of
//! `H⁻¹`.
//!
//! Presets ([`DisPreset`], [`DisParams::preset`]) and defaults are OpenCV's, read from
//! `dis_flow.cpp` (`DISOpticalFlowImpl::DISOpticalFlowImpl` and `DISOpticalFlow::create`) and
//! checked against `cv2.DISOpticalFlow_create` of OpenCV 5.1.
//!
//! Conventions as the other solvers: grey frames of any range are stretched together to
//! `[0, 255]` (OpenCV takes 8-bit frames), and the result has `I1(x + u) ≈ I0(x)`. Levels stay
//! `f32` where OpenCV rounds them to 8 bits.
//!
//! Parallelism: as OpenCV, the grid of patches is cut into 8 stripes of patch rows, whatever
//! the threads; propagation stays inside a stripe, so stripes run in parallel and the result
//! does not depend on the number of threads. Densification and the refinement run parallel
//! across rows, every pixel's value independent of the split.
//!
//! Speed: the hot loops (patch sums, densification, the refinement's passes, resampling) are
//! compiled for the baseline target and, chosen at run time, with AVX2; they vectorise across
//! independent lanes only, so both give bit-identical results (tests compare them).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

mod search;

use super::resize::{area, linear};
use super::variational::Variational;
use super::{
    avx2_dispatch, check_frames, check_param, check_shapes, in_pool, Exec, FlowReport, LevelReport, Result, MIN_SIDE,
};
use crate::core::{Flow, Image};
use search::{inverse_search, Grid};

/// OpenCV's `border_size`: `I1` is padded by this many replicated pixels each side, so a
/// patch may leave the frame by up to `θ_ps − 1` pixels.
pub(crate) const BORDER: usize = 16;
/// OpenCV's `EPS`: the smallest `|det H|`, and the margin that keeps densification's
/// bilinear samples inside the level.
pub(crate) const EPS: f32 = 0.001;
/// Levels with fewer pixels than this run on one thread.
const PARALLEL_MIN_PIXELS: usize = 8_192;
/// The largest patch side: every frame the flow module accepts (≥ [`MIN_SIDE`]) holds a patch.
pub(crate) const MAX_PATCH: usize = MIN_SIDE;

/// OpenCV's presets (`DISOpticalFlow::create`, `dis_flow.cpp`): speed against accuracy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DisPreset {
    /// `PRESET_ULTRAFAST`: patch 8, stride 4, 12 Gauss–Newton iterations, no variational
    /// refinement, finest scale 2.
    #[serde(rename = "ultrafast")]
    UltraFast,
    /// `PRESET_FAST` (also OpenCV's constructor defaults): patch 8, stride 4, 16 iterations,
    /// 5 refinement iterations, finest scale 2.
    #[serde(rename = "fast")]
    Fast,
    /// `PRESET_MEDIUM`: patch 8, stride 3, 25 iterations, 5 refinement iterations, finest
    /// scale 1.
    #[serde(rename = "medium")]
    Medium,
}

/// Parameters of [`Dis`]. Defaults are OpenCV's (`DISOpticalFlowImpl` constructor, the same as
/// [`DisPreset::Fast`]), for grey levels in `[0, 255]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DisParams {
    /// θ_sf, the finest pyramid level searched (0 is the input's grid, each level halves it);
    /// capped by the frame size so the level holds a patch. Default 2.
    pub finest_scale: usize,
    /// θ_ps, patch side in pixels, `[2, 16]`. Default 8.
    pub patch_size: usize,
    /// Distance between the corners of neighbouring patches, pixels, `[1, patch_size]`
    /// (`θ_ps·(1 − θ_ov)`). Default 4.
    pub patch_stride: usize,
    /// θ_it, Gauss–Newton iterations per patch (split between the two sweeps with spatial
    /// propagation), `≥ 1`. Default 16.
    pub grad_descent_iterations: usize,
    /// Fixed-point iterations of the variational refinement per level (θ_vo; 0 turns it off).
    /// Default 5.
    pub variational_refinement_iterations: usize,
    /// α, weight of the refinement's smoothness term, `≥ 0`. Default 20.
    pub alpha: f32,
    /// δ, weight of the refinement's brightness-constancy term, `≥ 0`. Default 5.
    pub delta: f32,
    /// γ, weight of the refinement's gradient-constancy term, `≥ 0`. Default 10.
    pub gamma: f32,
    /// Compare patches after removing their means (robust to brightness changes). Default true.
    pub use_mean_normalization: bool,
    /// Start each patch from its neighbours' estimates when they match better (two sweeps).
    /// Default true.
    pub use_spatial_propagation: bool,
}

impl Default for DisParams {
    fn default() -> Self {
        DisParams::preset(DisPreset::Fast)
    }
}

impl DisParams {
    /// The parameters of an OpenCV preset (`DISOpticalFlow::create(preset)`): `patch_size` 8
    /// and the refinement weights α 20, δ 5, γ 10 in all three.
    pub fn preset(p: DisPreset) -> Self {
        let (finest_scale, patch_stride, grad_descent_iterations, variational_refinement_iterations) = match p {
            DisPreset::UltraFast => (2, 4, 12, 0),
            DisPreset::Fast => (2, 4, 16, 5),
            DisPreset::Medium => (1, 3, 25, 5),
        };
        DisParams {
            finest_scale,
            patch_size: 8,
            patch_stride,
            grad_descent_iterations,
            variational_refinement_iterations,
            alpha: 20.0,
            delta: 5.0,
            gamma: 10.0,
            use_mean_normalization: true,
            use_spatial_propagation: true,
        }
    }

    fn validate(&self) -> Result<()> {
        let p = self;
        check_param(
            "patch_size",
            p.patch_size as f64,
            (2..=MAX_PATCH).contains(&p.patch_size),
            "must lie in [2, 16]",
        )?;
        check_param(
            "patch_stride",
            p.patch_stride as f64,
            p.patch_stride >= 1 && p.patch_stride <= p.patch_size,
            "must lie in [1, patch_size]",
        )?;
        check_param(
            "grad_descent_iterations",
            p.grad_descent_iterations as f64,
            p.grad_descent_iterations >= 1,
            "must be at least 1",
        )?;
        for (name, x) in [("alpha", p.alpha), ("delta", p.delta), ("gamma", p.gamma)] {
            check_param(name, x.into(), x >= 0.0, "must be finite and non-negative")?;
        }
        Ok(())
    }
}

/// The DIS solver with validated parameters.
#[derive(Debug, Clone)]
pub struct Dis {
    params: DisParams,
}

impl Dis {
    /// Validates `params`.
    pub fn new(params: DisParams) -> Result<Self> {
        params.validate()?;
        Ok(Dis { params })
    }

    /// The parameters.
    pub fn params(&self) -> &DisParams {
        &self.params
    }

    /// The flow `i0 → i1` (frames of one size, at least 16 × 16, finite), parallel across
    /// stripes and rows.
    pub fn compute(&self, i0: &Image, i1: &Image) -> Result<Flow> {
        Ok(self.compute_with_report(i0, i1)?.0)
    }

    /// The flow and, per level, the Gauss–Newton iterations run in each sweep (summed over the
    /// level's patches).
    pub fn compute_with_report(&self, i0: &Image, i1: &Image) -> Result<(Flow, FlowReport)> {
        check_shapes(&[i0, i1])?;
        in_pool(|exec| {
            let (a, b) = (contiguous(i0), contiguous(i1));
            // One pass finds the grey range and whether every level is finite; only a frame that
            // is not goes through the scan that names the first bad pixel.
            let (map, finite) = stretch(&a, &b, exec);
            if !finite {
                check_frames(&[i0, i1])?;
            }
            Ok(self.solve(&a, &b, i0.dim(), map, exec))
        })
    }

    /// The solve of frames already checked.
    pub(crate) fn run(&self, i0: &Image, i1: &Image, exec: Exec) -> (Flow, FlowReport) {
        let (a, b) = (contiguous(i0), contiguous(i1));
        let (map, _) = stretch(&a, &b, exec);
        self.solve(&a, &b, i0.dim(), map, exec)
    }

    /// The flow of the row-major frames `a → b` of `(h, w)` pixels, their grey levels to be
    /// mapped by `map` ([`stretch`]).
    fn solve(&self, a: &[f32], b: &[f32], (h, w): (usize, usize), map: (f32, f32), exec: Exec) -> (Flow, FlowReport) {
        let p = &self.params;
        let (fine, coarse) = scales(w, h, p.patch_size, p.finest_scale);
        let levels = pyramid(a, b, w, h, fine, coarse, map, exec);
        let refine = Variational {
            alpha: p.alpha,
            delta: p.delta,
            gamma: p.gamma,
            fixed_point_iterations: p.variational_refinement_iterations,
        };
        let top = levels.last().expect("at least one level");
        let (mut u, mut v) = (vec![0.0f32; top.w * top.h], vec![0.0f32; top.w * top.h]);
        let mut report = FlowReport {
            levels: Vec::with_capacity(levels.len()),
        };
        for s in (0..levels.len()).rev() {
            let l = &levels[s];
            let ex = if l.w * l.h < PARALLEL_MIN_PIXELS {
                Exec::Sequential
            } else {
                exec
            };
            let grid = Grid::new(l.w, l.h, p.patch_size, p.patch_stride);
            let (sx, sy, iterations) = inverse_search(p, l, &grid, &u, &v, ex);
            densify(l, &grid, &sx, &sy, &mut u, &mut v, ex);
            if p.variational_refinement_iterations > 0 {
                refine.refine(&l.i0, &l.i1, l.w, &mut u, &mut v, ex);
            }
            report.levels.push(LevelReport {
                width: l.w,
                height: l.h,
                iterations,
            });
            if s > 0 {
                let n = &levels[s - 1];
                [u, v] = linear([&u, &v], l.w, l.h, n.w, n.h, 2.0, ex);
            }
        }
        let f = &levels[0];
        if fine > 0 {
            let gain = (1u32 << fine) as f32;
            [u, v] = linear([&u, &v], f.w, f.h, w, h, gain, exec);
        }
        let u = ndarray::Array2::from_shape_vec((h, w), u).expect("h × w flow");
        let v = ndarray::Array2::from_shape_vec((h, w), v).expect("h × w flow");
        (Flow::new(u, v), report)
    }
}

/// The finest and coarsest scales for a `w × h` frame: OpenCV's coarsest scale
/// `min(⌊log₂(max(w, h) / 4θ_ps) + ½⌋, ⌊log₂ ⌊min(w, h) / θ_ps⌋⌋)` (a search range of about a
/// quarter of the frame, levels no smaller than a patch), the finest `finest` capped so the
/// level holds a patch, and the coarsest at least the finest (OpenCV leaves the flow
/// undefined there).
pub(crate) fn scales(w: usize, h: usize, patch: usize, finest: usize) -> (usize, usize) {
    let (lo, hi) = (w.min(h), w.max(h));
    // The coarsest level whose short side still holds a patch: side >> s ≥ patch.
    let s_max = (0..usize::BITS as usize)
        .take_while(|&s| (lo >> s) >= patch)
        .last()
        .unwrap_or(0);
    let by_range = ((hi as f64 / (4.0 * patch as f64)).log2() + 0.5) as i64; // truncation, as C's (int)
    let by_size = ((lo / patch) as f64).log2() as i64;
    let fine = finest.min(s_max);
    let coarse = (by_range.min(by_size).max(0) as usize).clamp(fine, s_max);
    (fine, coarse)
}

/// The grey levels of `img` in row-major order, borrowed when they already are.
fn contiguous(img: &Image) -> std::borrow::Cow<'_, [f32]> {
    match img.as_slice() {
        Some(s) => std::borrow::Cow::Borrowed(s),
        None => std::borrow::Cow::Owned(img.iter().copied().collect()),
    }
}

/// `(lo, k)` of the map `x ↦ (x − lo)·k` that stretches both frames together to `[0, 255]`,
/// as IPOL's `image_normalization` (see [`super::pyramid`]); the identity for a constant pair.
/// Applied after the first reduction, which commutes with it (weights summing to 1). Also
/// whether every grey level is finite.
fn stretch(a: &[f32], b: &[f32], exec: Exec) -> ((f32, f32), bool) {
    // Blocks in parallel, each with running extremes in eight lanes (vectorised); min and max
    // are exact, so the order they are combined in does not matter.
    let n = match exec {
        Exec::Parallel => 1 << 16,
        Exec::Sequential => usize::MAX,
    };
    let (lo, hi, bad) = a
        .par_chunks(n.min(a.len().max(1)))
        .chain(b.par_chunks(n.min(b.len().max(1))))
        .map(range_block)
        .reduce(
            || (f32::INFINITY, f32::NEG_INFINITY, false),
            |x, y| (x.0.min(y.0), x.1.max(y.1), x.2 | y.2),
        );
    let finite = !bad;
    let den = f64::from(hi) - f64::from(lo);
    if finite && den > 0.0 {
        ((lo, (255.0 / den) as f32), finite)
    } else {
        ((0.0, 1.0), finite)
    }
}

avx2_dispatch! {
    /// The least and the greatest grey level of `img`, and whether one is not finite.
    fn range_block / range_block_avx2 => range_block_impl(img: &[f32]) -> (f32, f32, bool)
}

#[inline(always)]
fn range_block_impl(img: &[f32]) -> (f32, f32, bool) {
    // Eight lanes of running extremes; `x·0` is 0 for every finite `x` and NaN otherwise, so a
    // lane's sum stays 0 exactly while its values are finite (a multiply and an add, no branch).
    let (mut lo, mut hi, mut bad) = ([f32::INFINITY; 8], [f32::NEG_INFINITY; 8], [0.0f32; 8]);
    let chunks = img.chunks_exact(8);
    let rem = chunks.remainder();
    for c in chunks {
        for k in 0..8 {
            lo[k] = if c[k] < lo[k] { c[k] } else { lo[k] };
            hi[k] = if c[k] > hi[k] { c[k] } else { hi[k] };
            bad[k] += c[k] * 0.0;
        }
    }
    for (k, &x) in rem.iter().enumerate() {
        lo[k] = if x < lo[k] { x } else { lo[k] };
        hi[k] = if x > hi[k] { x } else { hi[k] };
        bad[k] += x * 0.0;
    }
    (
        lo.iter().copied().fold(f32::INFINITY, f32::min),
        hi.iter().copied().fold(f32::NEG_INFINITY, f32::max),
        bad.iter().any(|&x| x != 0.0),
    )
}

/// One pyramid level: both frames, `I1` padded by [`BORDER`] replicated pixels, and the Sobel
/// gradient of `I0`.
pub(crate) struct Level {
    pub(crate) w: usize,
    pub(crate) h: usize,
    pub(crate) i0: Vec<f32>,
    pub(crate) i1: Vec<f32>,
    /// `I1` padded: `(w + 2·BORDER) × (h + 2·BORDER)`.
    i1e: Vec<f32>,
    pub(crate) gx: Vec<f32>,
    pub(crate) gy: Vec<f32>,
}

impl Level {
    fn new(i0: Vec<f32>, i1: Vec<f32>, w: usize, h: usize, exec: Exec) -> Self {
        let (gx, gy) = sobel(&i0, w, h, exec);
        let i1e = pad(&i1, w, h);
        Level {
            w,
            h,
            i0,
            i1,
            i1e,
            gx,
            gy,
        }
    }
}

/// Levels `fine ..= coarse` (index 0 is `fine`) of the frames stretched by `(lo, k)`
/// ([`stretch`]): the finest reduced from the input by `2^fine` in one area reduction, each
/// coarser one by 2 from the one below, sizes rounded down (OpenCV's `prepareBuffers`).
#[allow(clippy::too_many_arguments)] // two frames, their size, the scales, the stretch
fn pyramid(
    a: &[f32],
    b: &[f32],
    w: usize,
    h: usize,
    fine: usize,
    coarse: usize,
    (lo, k): (f32, f32),
    exec: Exec,
) -> Vec<Level> {
    let reduce = |img: &[f32]| -> Vec<f32> {
        let mut out = if fine == 0 {
            img.to_vec()
        } else {
            area(img, w, h, w >> fine, h >> fine, exec)
        };
        for x in &mut out {
            *x = (*x - lo) * k;
        }
        out
    };
    let mut levels = vec![Level::new(reduce(a), reduce(b), w >> fine, h >> fine, exec)];
    for _ in fine..coarse {
        let l = levels.last().expect("finest level");
        let (nw, nh) = (l.w / 2, l.h / 2);
        let next = Level::new(
            area(&l.i0, l.w, l.h, nw, nh, exec),
            area(&l.i1, l.w, l.h, nw, nh, exec),
            nw,
            nh,
            exec,
        );
        levels.push(next);
    }
    levels
}

/// OpenCV's `spatialGradient`: the 3 × 3 Sobel derivatives (`[−1 0 1] ⊗ [1 2 1]`, not
/// normalised), edges replicated.
pub(crate) fn sobel(f: &[f32], w: usize, h: usize, exec: Exec) -> (Vec<f32>, Vec<f32>) {
    let (mut gx, mut gy) = (vec![0.0f32; w * h], vec![0.0f32; w * h]);
    gx.par_chunks_mut(w)
        .zip(gy.par_chunks_mut(w))
        .with_min_len(exec.min_rows())
        .enumerate()
        .for_each(|(r, (ox, oy))| {
            let up = &f[r.saturating_sub(1) * w..][..w];
            let mid = &f[r * w..][..w];
            let down = &f[(r + 1).min(h - 1) * w..][..w];
            for c in 0..w {
                let (l, rt) = (c.saturating_sub(1), (c + 1).min(w - 1));
                ox[c] = (up[rt] - up[l]) + 2.0 * (mid[rt] - mid[l]) + (down[rt] - down[l]);
                oy[c] = (down[l] - up[l]) + 2.0 * (down[c] - up[c]) + (down[rt] - up[rt]);
            }
        });
    (gx, gy)
}

/// `img` padded by [`BORDER`] replicated pixels on every side.
fn pad(img: &[f32], w: usize, h: usize) -> Vec<f32> {
    let we = w + 2 * BORDER;
    let mut out = vec![0.0f32; we * (h + 2 * BORDER)];
    for (r, row) in out.chunks_mut(we).enumerate() {
        let src = &img[(r.saturating_sub(BORDER)).min(h - 1) * w..][..w];
        row[..BORDER].fill(src[0]);
        row[BORDER..BORDER + w].copy_from_slice(src);
        row[BORDER + w..].fill(src[w - 1]);
    }
    out
}

/// Densification, eq. (4): each pixel's flow the mean of the covering patches' flows weighted
/// by `1 / max(1, |I1(x + u_patch) − I0(x)|)` (bilinear `I1`, positions clamped inside the
/// level as OpenCV's `Densification_ParBody`).
///
/// Pixels past the last patch of a row or column take the last patch only (OpenCV's rule,
/// [`Grid::cover`]), so patch `js` serves the columns [`segment`] gives. Each pixel row adds up
/// its covering patches in OpenCV's order (patch rows, then patches along the row); one patch's
/// samples share one sub-pixel offset, so its segment of the row is a vectorisable loop,
/// except where a sample would leave the level and is clamped pixel by pixel.
fn densify(l: &Level, g: &Grid, sx: &[f32], sy: &[f32], u: &mut [f32], v: &mut [f32], exec: Exec) {
    let w = l.w;
    u.par_chunks_mut(w)
        .zip(v.par_chunks_mut(w))
        .with_min_len(exec.min_rows())
        .enumerate()
        .for_each_init(
            || vec![0.0f32; 3 * w],
            |acc, (i, (ur, vr))| densify_row(l, g, [sx, sy], i, acc, ur, vr),
        );
}

avx2_dispatch! {
    /// Densification of row `i` into `ur, vr`, `acc` a scratch of `3w`.
    fn densify_row / densify_row_avx2 => densify_row_impl(l: &Level, g: &Grid, s: [&[f32]; 2], i: usize, acc: &mut [f32], ur: &mut [f32], vr: &mut [f32])
}

#[inline(always)]
fn densify_row_impl(
    l: &Level,
    g: &Grid,
    [sx, sy]: [&[f32]; 2],
    i: usize,
    acc: &mut [f32],
    ur: &mut [f32],
    vr: &mut [f32],
) {
    let (w, h) = (l.w, l.h);
    let (xmax, ymax) = (w as f32 - 1.0 - EPS, h as f32 - 1.0 - EPS);
    acc.fill(0.0);
    let (su, rest) = acc.split_at_mut(w);
    let (sv, sw) = rest.split_at_mut(w);
    let i0 = &l.i0[i * w..(i + 1) * w];
    let (is_lo, is_hi) = g.cover(i, g.hs);
    for is in is_lo..=is_hi {
        for js in 0..g.ws {
            let k = is * g.ws + js;
            let (fx, fy) = (sx[k], sy[k]);
            let (c0, c1) = segment(g, js, w);
            let ym = (i as f32 + fy).max(0.0).min(ymax);
            let yl = ym as usize;
            let ty = ym - yl as f32;
            let (ra, rb) = (&l.i1[yl * w..(yl + 1) * w], &l.i1[(yl + 1) * w..(yl + 2) * w]);
            // ⌊fx⌋ without libm's floorf (baseline x86-64 has no instruction for it); the
            // saturating cast only matters far outside, where the clamped path runs.
            let t = fx as i32 as f32;
            let base = if t > fx { t - 1.0 } else { t };
            let tx = fx - base;
            // Every sample of the segment inside [0, w − 1 − EPS] without clamping.
            let inside = c0 as f32 + base >= 0.0 && (c1 - 1) as f32 + base + 1.0 <= xmax;
            let (su, sv, sw, i0) = (&mut su[c0..c1], &mut sv[c0..c1], &mut sw[c0..c1], &i0[c0..c1]);
            if inside {
                let o = (c0 as f32 + base) as usize;
                let n = c1 - c0;
                densify_lanes([tx, ty, fx, fy], &ra[o..o + n + 1], &rb[o..o + n + 1], i0, su, sv, sw);
            } else {
                for (c, &i0c) in i0.iter().enumerate() {
                    let xm = ((c0 + c) as f32 + fx).max(0.0).min(xmax);
                    let xl = xm as usize;
                    let t = xm - xl as f32;
                    let (top, bottom) = (ra[xl] + t * (ra[xl + 1] - ra[xl]), rb[xl] + t * (rb[xl + 1] - rb[xl]));
                    let diff = top + ty * (bottom - top) - i0c;
                    let coef = 1.0 / diff.abs().max(1.0);
                    su[c] += coef * fx;
                    sv[c] += coef * fy;
                    sw[c] += coef;
                }
            }
        }
    }
    for j in 0..w {
        ur[j] = su[j] / sw[j];
        vr[j] = sv[j] / sw[j];
    }
}

/// One patch's contribution to a segment of a row: its samples `I1(x + u)` interpolated at one
/// sub-pixel offset `(tx, ty)` from rows `ra`, `rb` (one sample longer than the segment),
/// weights `1 / max(1, |I1(x + u) − I0(x)|)` added to `sw` and times the patch flow
/// `(fx, fy)` to `su`, `sv`.
#[inline(always)]
fn densify_lanes(
    [tx, ty, fx, fy]: [f32; 4],
    ra: &[f32],
    rb: &[f32],
    i0: &[f32],
    su: &mut [f32],
    sv: &mut [f32],
    sw: &mut [f32],
) {
    let n = su.len();
    let (sv, sw, i0) = (&mut sv[..n], &mut sw[..n], &i0[..n]);
    let (a0, a1, b0, b1) = (&ra[..n], &ra[1..n + 1], &rb[..n], &rb[1..n + 1]);
    for c in 0..n {
        let top = a0[c] + tx * (a1[c] - a0[c]);
        let bottom = b0[c] + tx * (b1[c] - b0[c]);
        let diff = top + ty * (bottom - top) - i0[c];
        let coef = 1.0 / diff.abs().max(1.0);
        su[c] += coef * fx;
        sv[c] += coef * fy;
        sw[c] += coef;
    }
}

/// The columns `[c0, c1)` that patch `js` serves in densification: its own, and for the last
/// patch of a row every column to the right edge.
fn segment(g: &Grid, js: usize, w: usize) -> (usize, usize) {
    let c0 = js * g.stride;
    (c0, if js + 1 == g.ws { w } else { c0 + g.ps })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flow::testutil::{interior_epe, translated};
    use crate::flow::Error;

    const PRESETS: [DisPreset; 3] = [DisPreset::UltraFast, DisPreset::Fast, DisPreset::Medium];
    /// Interior EPE measured on `dis_recovers_a_subpixel_translation`'s pair, per preset
    /// (OpenCV 5.1 on the same pair rounded to 8 bits: 0.102, 0.101, 0.016).
    const TRANSLATION_EPE: [f64; 3] = [0.098, 0.098, 0.0118];

    #[test]
    fn presets_are_opencvs() {
        // dis_flow.cpp, DISOpticalFlow::create: (finest scale, stride, iterations, refinement).
        let got: Vec<_> = PRESETS
            .iter()
            .map(|&p| {
                let d = DisParams::preset(p);
                assert_eq!((d.patch_size, d.alpha, d.delta, d.gamma), (8, 20.0, 5.0, 10.0));
                assert!(d.use_mean_normalization && d.use_spatial_propagation);
                (
                    d.finest_scale,
                    d.patch_stride,
                    d.grad_descent_iterations,
                    d.variational_refinement_iterations,
                )
            })
            .collect();
        assert_eq!(got, vec![(2, 4, 12, 0), (2, 4, 16, 5), (1, 3, 25, 5)]);
        assert_eq!(DisParams::default(), DisParams::preset(DisPreset::Fast));
    }

    #[test]
    fn dis_scales_follow_opencv_and_fit_the_frame() {
        // Middlebury 640 × 480 and 584 × 388, patch 8: min(⌊log₂ 20 + ½⌋, ⌊log₂ 60⌋) = 4 and
        // min(⌊log₂ 18.25 + ½⌋, ⌊log₂ 48⌋) = 4.
        assert_eq!(scales(640, 480, 8, 2), (2, 4));
        assert_eq!(scales(584, 388, 8, 1), (1, 4));
        // Venus 420 × 380: ⌊log₂ 13.1 + ½⌋ = 4, ⌊log₂ 47⌋ = 5.
        assert_eq!(scales(420, 380, 8, 2), (2, 4));
        // 16 × 16: level 1 (8 × 8) is the last to hold a patch, so finest 2 becomes 1, and
        // OpenCV's coarsest (0) is raised to it.
        assert_eq!(scales(16, 16, 8, 2), (1, 1));
        assert_eq!(scales(16, 40, 16, 3), (0, 0));
        assert_eq!(scales(128, 96, 8, 0), (0, 2));
    }

    #[test]
    fn sobel_is_opencvs_unnormalised_kernel() {
        let (w, h) = (5, 4);
        let f: Vec<f32> = (0..w * h)
            .map(|i| 3.0 * (i % w) as f32 - 2.0 * (i / w) as f32)
            .collect();
        let (gx, gy) = sobel(&f, w, h, Exec::Parallel);
        // Inside, 8 × the slope; on the replicated edges, half of it (small integers: exact).
        for r in 0..h {
            for c in 0..w {
                let ex = if c == 0 || c == w - 1 { 12.0 } else { 24.0 };
                let ey = if r == 0 || r == h - 1 { -8.0 } else { -16.0 };
                assert_eq!((gx[r * w + c], gy[r * w + c]), (ex, ey), "({c}, {r})");
            }
        }
    }

    #[test]
    fn segments_are_the_columns_each_patch_covers() {
        for (w, ps, stride) in [(40, 8, 4), (41, 8, 3), (23, 8, 8), (17, 12, 5)] {
            let g = Grid::new(w, w, ps, stride);
            for js in 0..g.ws {
                let (c0, c1) = segment(&g, js, w);
                for j in 0..w {
                    let (lo, hi) = g.cover(j, g.ws);
                    assert_eq!(
                        (c0..c1).contains(&j),
                        (lo..=hi).contains(&js),
                        "w {w} patch {js} column {j}"
                    );
                }
            }
        }
    }

    #[test]
    fn dis_identical_frames_give_exactly_zero_flow() {
        // Zero residuals everywhere: every Gauss–Newton step, densified value and refinement
        // increment is exactly 0.
        let (i0, _) = translated(96, 80, (0.0, 0.0));
        for p in PRESETS {
            let f = Dis::new(DisParams::preset(p)).unwrap().compute(&i0, &i0).unwrap();
            assert!(f.u().iter().chain(f.v().iter()).all(|&x| x == 0.0), "{p:?}");
        }
    }

    #[test]
    fn dis_recovers_a_subpixel_translation() {
        let d = (2.5, -1.25);
        let (i0, i1) = translated(160, 128, d);
        let epe: Vec<f64> = PRESETS
            .iter()
            .map(|&p| {
                interior_epe(
                    &Dis::new(DisParams::preset(p)).unwrap().compute(&i0, &i1).unwrap(),
                    d,
                    16,
                )
            })
            .collect();
        eprintln!("dis translation EPE (ultrafast, fast, medium): {epe:?}");
        // Bounds: 1.5 × the measured EPE (TRANSLATION_EPE, as OpenCV's own). Ultrafast and fast
        // stop at a quarter of the frame's resolution (medium at a half) and upsample the flow
        // bilinearly from there, and their Gauss–Newton steps are an eighth of a full step (as
        // OpenCV's), so about 0.1 px remains there, 0.012 px with medium.
        for ((p, e), bound) in PRESETS.iter().zip(&epe).zip(TRANSLATION_EPE.map(|m| 1.5 * m)) {
            assert!(*e < bound, "{p:?}: EPE {e} over {bound}");
        }
    }

    #[test]
    fn dis_result_does_not_depend_on_the_thread_count() {
        // 320 × 240 with medium: level 1 (160 × 120) is above PARALLEL_MIN_PIXELS, so its
        // stripes, densification and refinement rows are split across threads.
        let (i0, i1) = translated(320, 240, (1.7, -0.6));
        for p in [DisPreset::Medium, DisPreset::UltraFast] {
            let s = Dis::new(DisParams::preset(p)).unwrap();
            let run = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                pool.install(|| s.compute(&i0, &i1).unwrap())
            };
            let one = run(1);
            assert_eq!(one, run(2), "{p:?}");
            assert_eq!(one, run(3), "{p:?}");
            assert_eq!(one, s.run(&i0, &i1, Exec::Sequential).0, "{p:?}");
            // `compute` on a one-thread pool runs sequentially (`flow::in_pool`): the split
            // execution on one thread, run explicitly.
            let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
            assert_eq!(one, pool.install(|| s.run(&i0, &i1, Exec::Parallel).0), "{p:?}");
        }
    }

    #[test]
    fn dis_other_patch_sizes_and_switches_work() {
        let d = (1.5, 0.75);
        let (i0, i1) = translated(128, 112, d);
        for (ps, stride, mean, spatial) in [(5, 2, true, true), (12, 4, false, true), (8, 8, true, false)] {
            let p = DisParams {
                patch_size: ps,
                patch_stride: stride,
                use_mean_normalization: mean,
                use_spatial_propagation: spatial,
                finest_scale: 1,
                ..DisParams::default()
            };
            let f = Dis::new(p).unwrap().compute(&i0, &i1).unwrap();
            let epe = interior_epe(&f, d, 16);
            // A smooth translation is easy for any setting: within 0.15 px (measured below 0.05).
            assert!(epe < 0.15, "patch {ps} stride {stride}: EPE {epe}");
        }
    }

    #[test]
    fn dis_small_frames_run_on_a_level_that_holds_a_patch() {
        let (i0, i1) = translated(16, 16, (0.5, 0.5));
        for p in PRESETS {
            let f = Dis::new(DisParams::preset(p)).unwrap().compute(&i0, &i1).unwrap();
            assert_eq!(f.dim(), (16, 16));
            assert!(f.u().iter().chain(f.v().iter()).all(|x| x.is_finite()), "{p:?}");
        }
    }

    #[test]
    fn dis_bad_parameters_are_named() {
        let base = DisParams::default;
        let cases = [
            (
                DisParams {
                    patch_size: 1,
                    ..base()
                },
                "patch_size",
            ),
            (
                DisParams {
                    patch_size: 17,
                    ..base()
                },
                "patch_size",
            ),
            (
                DisParams {
                    patch_stride: 0,
                    ..base()
                },
                "patch_stride",
            ),
            (
                DisParams {
                    patch_stride: 9,
                    ..base()
                },
                "patch_stride",
            ),
            (
                DisParams {
                    grad_descent_iterations: 0,
                    ..base()
                },
                "grad_descent_iterations",
            ),
            (
                DisParams {
                    alpha: f32::NAN,
                    ..base()
                },
                "alpha",
            ),
            (DisParams { delta: -1.0, ..base() }, "delta"),
            (
                DisParams {
                    gamma: f32::INFINITY,
                    ..base()
                },
                "gamma",
            ),
        ];
        for (p, name) in cases {
            match Dis::new(p) {
                Err(e @ Error::BadParameter { .. }) => assert!(e.to_string().contains(name), "{e}"),
                other => panic!("{name}: {other:?}"),
            }
        }
    }

    #[test]
    fn the_range_pass_finds_the_extremes_and_every_bad_value() {
        // 19 values: two full lanes of 8 and a remainder of 3, so a bad value is tried in
        // every lane of the vector loop and of the tail.
        let base: Vec<f32> = (0..19).map(|k| ((k * 7) % 19) as f32 - 4.5).collect();
        type Range = fn(&[f32]) -> (f32, f32, bool);
        let kernels: [Range; 2] = [range_block, range_block_impl];
        for f in kernels {
            assert_eq!(f(&base), (-4.5, 13.5, false));
            for k in 0..base.len() {
                // Each extreme found in whichever lane, or the tail, holds it.
                let mut x = base.clone();
                x[k] = -100.0;
                assert_eq!(f(&x).0, -100.0, "least at {k}");
                x[k] = 100.0;
                assert_eq!(f(&x).1, 100.0, "greatest at {k}");
                for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
                    let mut x = base.clone();
                    x[k] = bad;
                    assert!(f(&x).2, "{bad} at {k} not flagged");
                }
            }
        }
        // The stretch of a pair: both frames' range mapped to [0, 255].
        let ((lo, k), finite) = stretch(&base, &[20.0; 5], Exec::Sequential);
        assert!(finite && lo == -4.5 && k == (255.0f64 / 24.5) as f32, "{lo} {k}");
    }

    #[test]
    fn dis_bad_frames_are_clear_errors() {
        let s = Dis::new(DisParams::default()).unwrap();
        let a = Image::zeros((20, 20));
        let e = s.compute(&a, &Image::zeros((20, 21))).unwrap_err();
        assert!(matches!(e, Error::SizeMismatch { frame: 1, .. }), "{e}");
        let e = s.compute(&Image::zeros((15, 40)), &Image::zeros((15, 40))).unwrap_err();
        assert!(matches!(e, Error::TooSmall { w: 40, h: 15 }), "{e}");
        let mut b = a.clone();
        b[[3, 7]] = f32::INFINITY;
        let e = s.compute(&a, &b).unwrap_err();
        assert!(
            matches!(
                e,
                Error::NonFinite {
                    frame: 1,
                    col: 7,
                    row: 3
                }
            ),
            "{e}"
        );
    }
}
