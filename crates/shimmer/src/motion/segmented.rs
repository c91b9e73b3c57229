//! The depth-segmented camera model (issue 14; the paper's future work, Ferrante, Gilles,
//! Parameswaran, Section 5: "objects at different depths"): the flow of one field split into
//! regions of coherent camera-induced motion bounded by steps of the flow, and the Gaussian
//! low-pass of [`super::gaussian`] fitted inside each region by normalised convolution, so
//! that a near layer's parallax does not leak into the background's model or the
//! background's into the near layer's.
//!
//! With `V` the field (`u + i·v`), `g` the Gaussian of [`super::gaussian`] (σ = 1/7 of each
//! side, truncated at 2σ, borders replicated) and `*` the convolution:
//!
//! 1. `S = g_s * V`, a light pre-smoothing (σ_s = [`SegmentParams::presmooth_px`] px, direct
//!    separable sum, borders clamped) that keeps the flow's steps but not its pixel noise.
//! 2. The background model, refined [`SegmentParams::refinements`] times from `B_0 = g * V`
//!    (the Gaussian model): the candidates `C_i = {x : |S(x) − B_i(x)| > τ}` (τ =
//!    [`SegmentParams::step`] px), then the normalised convolution of the rest,
//!    `B_{i+1} = g * (w V) / g * w` with `w = 1 − 1_{C_i}`.
//! 3. The candidates of the last refinement, `C`, split into 4-connected regions in which
//!    neighbours differ by at most τ in the flow itself (`|V(x) − V(y)| ≤ τ`: the
//!    pre-smoothing would spread a step over several pixels, each below τ): a region is
//!    bounded by steps of the flow, towards the background (where the residual jumps past τ)
//!    and towards any other region.
//! 4. Regions of at least [`SegmentParams::min_area`] of the frame's pixels whose boundary is
//!    a step are segments `R_1 … R_n`: the median over the region's boundary pixels `x` of
//!    `|V(x + r·d) − V(x − r·d)|`, `d` the direction out of the region and `r = σ_s + 1` px
//!    (the pre-smoothing moves the boundary by about σ_s, the flow estimator smears a step
//!    over about one more pixel; the difference spans both), must reach τ. A smooth swell of
//!    the flow (turbulence the low-pass does not follow, a border the Gaussian misfits)
//!    exceeds τ over a wide area with no step around it and stays background. Each segment
//!    gets its own model, the normalised convolution inside it:
//!    `M(x) = Σ_y g(x − y) 1_R(y) V(y) / Σ_y g(x − y) 1_R(y)` for `x ∈ R`. The denominator is
//!    at least `g(0)` there (`x` itself is in `R`), so the quotient is always defined.
//! 5. Every other pixel takes the background's model, `M = B` (`B` from `C` as in step 2):
//!    smaller regions (object-sized) never get their own model, so a moving object is not
//!    compensated away, and since their pixels carry no weight in `B` they do not pull the
//!    background's model towards them either. Where `g * w < 10⁻³` (no background pixel within
//!    the kernel, or none at all) `B` falls back to the Gaussian model `g * V`.
//!
//! A field without steps (no candidates) gives `B = g * V` up to the division by
//! `g * 1 = 1`: the Gaussian model. The cost is `1 + 2·refinements + 2·n` low-passes of the
//! field instead of one, and the direct pre-smoothing.
//!
//! Limit: one field's flow does not tell a near layer from a moving object of the same size,
//! so an object covering more than `min_area` of the frame is modelled as a layer (absorbed);
//! the default is chosen above the objects of the tune scenes (docs/choices.md).

use serde::{Deserialize, Serialize};

use super::error::{Error, Result};
use super::gaussian::{gaussian_kernel, GaussianSmoother};
use crate::core::Complex;

/// Parameters of the depth-segmented model (`[camera.segments]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SegmentParams {
    /// τ, px: the residual from the background's model that makes a pixel a candidate for a
    /// segment, and the largest difference between neighbours inside one segment. Finite,
    /// `> 0`. Default 0.5 (a third of the poles' 1.5 px/frame parallax step; 0.3, 0.75 and 1
    /// measured worse on the tune scenes of `eval/depth.toml`, docs/choices.md).
    pub step: f64,
    /// Smallest segment, as a fraction of the frame's pixels, in `(0, 1]`; smaller regions
    /// take the background's model. Default 0.02 (737 px at 192²: above the tune scenes'
    /// objects, 20 × 12 to 24 × 15 px, below a 6-px pole over the frame height).
    pub min_area: f64,
    /// Refinements of the background model (step 2 of the module docs), in `1..=10`.
    /// Default 2 (1 and 4 measured: docs/choices.md).
    pub refinements: usize,
    /// σ_s of the pre-smoothing, px, in `0..=10` (0: none). Default 1 (0 and 2 measured:
    /// docs/choices.md).
    pub presmooth_px: usize,
}

impl Default for SegmentParams {
    fn default() -> Self {
        SegmentParams {
            step: 0.5,
            min_area: 0.02,
            refinements: 2,
            presmooth_px: 1,
        }
    }
}

impl SegmentParams {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`Error::BadParameter`] for a value out of range.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, value: String, reason| Err(Error::BadParameter { name, value, reason });
        if !(self.step.is_finite() && self.step > 0.0) {
            return bad(
                "segments.step",
                self.step.to_string(),
                "must be a finite number > 0 (px)",
            );
        }
        if !(self.min_area.is_finite() && self.min_area > 0.0 && self.min_area <= 1.0) {
            return bad("segments.min_area", self.min_area.to_string(), "must lie in (0, 1]");
        }
        if !(1..=10).contains(&self.refinements) {
            return bad(
                "segments.refinements",
                self.refinements.to_string(),
                "must lie in 1..=10",
            );
        }
        if self.presmooth_px > 10 {
            return bad(
                "segments.presmooth_px",
                self.presmooth_px.to_string(),
                "must lie in 0..=10",
            );
        }
        Ok(())
    }
}

/// Below this `g * w` the background falls back to the Gaussian model (step 5).
const MIN_WEIGHT: f32 = 1e-3;

/// The segments of one field: `labels[i]` is 0 for the background, `1..=count` for a segment.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Segmentation {
    pub(crate) labels: Vec<u32>,
    pub(crate) count: u32,
}

/// `g * (w V) / g * w` where `w` holds, `fallback` where `g * w < MIN_WEIGHT`.
fn normalised(s: &GaussianSmoother, plane: &[Complex], inside: &[bool], fallback: &[Complex]) -> Vec<Complex> {
    let mut num: Vec<Complex> = plane
        .iter()
        .zip(inside)
        .map(|(&z, &i)| if i { z } else { Complex::default() })
        .collect();
    let mut den: Vec<Complex> = inside
        .iter()
        .map(|&i| Complex::new(if i { 1.0 } else { 0.0 }, 0.0))
        .collect();
    s.smooth_plane(&mut num);
    s.smooth_plane(&mut den);
    num.iter()
        .zip(&den)
        .zip(fallback)
        .map(|((&n, d), &f)| if d.re >= MIN_WEIGHT { n / d.re } else { f })
        .collect()
}

/// `g_s * V` (step 1): a direct separable Gaussian of σ px, indices clamped at the borders.
fn presmooth(plane: &[Complex], h: usize, w: usize, sigma: usize) -> Vec<Complex> {
    if sigma == 0 {
        return plane.to_vec();
    }
    let g: Vec<f32> = gaussian_kernel(sigma, 2.0).into_iter().map(|x| x as f32).collect();
    let r = (g.len() / 2) as i64;
    let clamp = |i: i64, n: usize| i.clamp(0, n as i64 - 1) as usize;
    let mut a = vec![Complex::default(); h * w];
    for row in 0..h {
        for c in 0..w {
            a[row * w + c] = (-r..=r)
                .map(|k| plane[row * w + clamp(c as i64 + k, w)] * g[(k + r) as usize])
                .sum();
        }
    }
    let mut b = vec![Complex::default(); h * w];
    for row in 0..h {
        for c in 0..w {
            b[row * w + c] = (-r..=r)
                .map(|k| a[clamp(row as i64 + k, h) * w + c] * g[(k + r) as usize])
                .sum();
        }
    }
    b
}

/// The median over the boundary pixels `x` of region `id` (those with a 4-neighbour `x + d`
/// outside it, inside the frame) of the largest `|V(x + reach·d) − V(x − reach·d)|` over those
/// directions `d` (indices clamped to the frame): the height of the step the region's boundary
/// is, measured across it. 0 for a region without such pixels (one that fills the frame).
fn median_boundary_step(plane: &[Complex], region: &[u32], id: u32, h: usize, w: usize, reach: usize) -> f32 {
    let mut steps = Vec::new();
    for (i, _) in region.iter().enumerate().filter(|(_, &r)| r == id) {
        let (r, c) = (i / w, i % w);
        let (up, down) = (r.saturating_sub(reach) * w + c, (r + reach).min(h - 1) * w + c);
        let (left, right) = (r * w + c.saturating_sub(reach), r * w + (c + reach).min(w - 1));
        // (the neighbour across the boundary, the pixel `reach` outside, the pixel `reach` inside)
        let across = [
            (r > 0).then(|| (i - w, up, down)),
            (r + 1 < h).then(|| (i + w, down, up)),
            (c > 0).then(|| (i - 1, left, right)),
            (c + 1 < w).then(|| (i + 1, right, left)),
        ];
        let step = across
            .into_iter()
            .flatten()
            .filter(|&(next, _, _)| region[next] != id)
            .map(|(_, outside, inside)| (plane[outside] - plane[inside]).norm())
            .reduce(f32::max);
        steps.extend(step);
    }
    if steps.is_empty() {
        return 0.0;
    }
    let mid = steps.len() / 2;
    *steps.select_nth_unstable_by(mid, f32::total_cmp).1
}

/// Steps 1–4: the segments of one field and the background model `B` (step 5).
pub(crate) fn segment(
    s: &GaussianSmoother,
    params: &SegmentParams,
    plane: &[Complex],
    h: usize,
    w: usize,
) -> (Segmentation, Vec<Complex>) {
    let n = h * w;
    let tau = params.step as f32;
    let smooth = presmooth(plane, h, w, params.presmooth_px);
    // B_0 = g * V: the Gaussian model, also the fallback of every normalised convolution.
    let mut gauss = plane.to_vec();
    s.smooth_plane(&mut gauss);
    let mut background = gauss.clone();
    let mut candidate = vec![false; n];
    for _ in 0..params.refinements {
        // C_i = {|S − B_i| > τ}; B_{i+1} = g * ((1 − 1_C) V) / g * (1 − 1_C).
        for ((c, z), b) in candidate.iter_mut().zip(&smooth).zip(&background) {
            *c = (z - b).norm() > tau;
        }
        let rest: Vec<bool> = candidate.iter().map(|&c| !c).collect();
        background = normalised(s, plane, &rest, &gauss);
    }
    // Step 3: 4-connected regions of candidates whose neighbours differ by at most τ in V.
    let mut region = vec![u32::MAX; n];
    let mut sizes: Vec<usize> = Vec::new();
    let mut stack = Vec::new();
    for start in 0..n {
        if !candidate[start] || region[start] != u32::MAX {
            continue;
        }
        let id = sizes.len() as u32;
        let mut size = 0;
        region[start] = id;
        stack.push(start);
        while let Some(i) = stack.pop() {
            size += 1;
            let (r, c) = (i / w, i % w);
            let neighbours = [
                (r > 0).then(|| i - w),
                (r + 1 < h).then(|| i + w),
                (c > 0).then(|| i - 1),
                (c + 1 < w).then(|| i + 1),
            ];
            for j in neighbours.into_iter().flatten() {
                if candidate[j] && region[j] == u32::MAX && (plane[i] - plane[j]).norm() <= tau {
                    region[j] = id;
                    stack.push(j);
                }
            }
        }
        sizes.push(size);
    }
    // Step 4: regions of at least min_area · h · w pixels whose boundary is a step are
    // segments, numbered from 1.
    let min_pixels = (params.min_area * n as f64).ceil() as usize;
    let reach = params.presmooth_px + 1;
    let mut number = vec![0u32; sizes.len()];
    let mut count = 0;
    for (k, &size) in sizes.iter().enumerate() {
        if size >= min_pixels && median_boundary_step(plane, &region, k as u32, h, w, reach) >= tau {
            count += 1;
            number[k] = count;
        }
    }
    let labels = region
        .iter()
        .map(|&k| if k == u32::MAX { 0 } else { number[k as usize] })
        .collect();
    (Segmentation { labels, count }, background)
}

/// The camera flow `M` of one field (module docs).
pub(crate) fn estimate_plane(
    s: &GaussianSmoother,
    params: &SegmentParams,
    plane: &[Complex],
    h: usize,
    w: usize,
) -> Vec<Complex> {
    let (seg, mut m) = segment(s, params, plane, h, w);
    for id in 1..=seg.count {
        let inside: Vec<bool> = seg.labels.iter().map(|&l| l == id).collect();
        // The denominator is ≥ g(0) on the segment, so the fallback (B) is never taken there.
        let model = normalised(s, plane, &inside, &m);
        for ((mm, &i), z) in m.iter_mut().zip(&inside).zip(model) {
            if i {
                *mm = z;
            }
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::GaussianParams;

    const H: usize = 96;
    const W: usize = 128;
    /// The near band: columns 56..68 over the whole height (a pole 12 px wide).
    const BAND: std::ops::Range<usize> = 56..68;
    /// The object: rows 20..28, columns 96..104 (64 px, 0.5 % of the frame).
    const OBJ_R: std::ops::Range<usize> = 20..28;
    const OBJ_C: std::ops::Range<usize> = 96..104;

    /// The far layer's flow: smooth, a pan with a slight zoom.
    fn far(r: usize, c: usize) -> Complex {
        Complex::new(
            1.0 + 0.004 * (c as f32 - W as f32 / 2.0),
            0.3 + 0.004 * (r as f32 - H as f32 / 2.0),
        )
    }

    /// The near band's flow: ~2.2 times the far layer's translation, varying along the band
    /// (a step of ~1.25 px from the far layer at the band).
    fn near(r: usize, _c: usize) -> Complex {
        Complex::new(2.2 + 0.005 * (r as f32 - H as f32 / 2.0), 0.6)
    }

    /// The object's own motion relative to the far layer.
    const OBJECT: Complex = Complex::new(-2.0, 1.5);

    /// (flow, camera truth, which pixels are the object).
    fn two_layers() -> (Vec<Complex>, Vec<Complex>, Vec<bool>) {
        let mut v = Vec::with_capacity(H * W);
        let mut truth = Vec::with_capacity(H * W);
        let mut object = Vec::with_capacity(H * W);
        for r in 0..H {
            for c in 0..W {
                let cam = if BAND.contains(&c) { near(r, c) } else { far(r, c) };
                let is_obj = OBJ_R.contains(&r) && OBJ_C.contains(&c);
                truth.push(cam);
                v.push(if is_obj { cam + OBJECT } else { cam });
                object.push(is_obj);
            }
        }
        (v, truth, object)
    }

    fn mean_epe(m: &[Complex], truth: &[Complex], pick: impl Fn(usize, usize) -> bool) -> f32 {
        let (mut sum, mut n) = (0.0, 0);
        for r in 0..H {
            for c in 0..W {
                if pick(r, c) {
                    sum += (m[r * W + c] - truth[r * W + c]).norm();
                    n += 1;
                }
            }
        }
        sum / n as f32
    }

    fn smoother() -> GaussianSmoother {
        GaussianSmoother::new(H, W, &GaussianParams::default()).unwrap()
    }

    /// On a far layer with a near band and a small object: the segmented model's error inside
    /// the band is far below the Gaussian's, it does not leak across the step, and the object
    /// is left in the compensated flow.
    #[test]
    fn segments_a_near_band_and_keeps_the_object() {
        let s = smoother();
        let p = SegmentParams::default();
        let (v, truth, object) = two_layers();
        let (seg, _) = segment(&s, &p, &v, H, W);
        // The band is one segment (its 12 × 96 px = 9.4 % ≥ min_area 2 %, its neighbours differ
        // by 0.005 px ≤ τ), the object none (0.5 % < 2 %).
        assert_eq!(seg.count, 1, "segments");
        for r in 0..H {
            for c in 0..W {
                let l = seg.labels[r * W + c];
                assert_eq!(l == 1, BAND.contains(&c), "label {l} at {r}, {c}");
            }
        }
        let m = estimate_plane(&s, &p, &v, H, W);
        let mut g = v.clone();
        s.smooth_plane(&mut g);
        let not_obj = |r: usize, c: usize| !object[r * W + c];
        let band = |r: usize, c: usize| BAND.contains(&c) && not_obj(r, c);
        let (seg_band, gauss_band) = (mean_epe(&m, &truth, band), mean_epe(&g, &truth, band));
        // Inside the band the normalised convolution sees only the band's flow, linear in y:
        // exact but for the replicated borders along y (slope 0.005 px/px times a fraction of
        // σ_rows = 14 px: < 0.05 px). The Gaussian gives the 12-px band only
        // erf(6 / (18·√2)) ≈ 26 % of its weight at the band's centre (σ_cols = 18 px), so it
        // misses the ~1.25 px step by ~74 % of it there (0.92 px measured over the band): more
        // than 0.7 px, 14 times the segmented bound.
        assert!(seg_band < 0.05, "segmented EPE in the band {seg_band}");
        assert!(gauss_band > 0.7, "Gaussian EPE in the band {gauss_band}");
        // No leak: the far pixels within 8 px of the band. The background's model there is the
        // normalised convolution of the far layer alone, linear in x and y: the band's 12-px
        // hole in the weights shifts their mean by ~1 px at most (12 px of a 2·37-px kernel, on
        // one side), times the 0.004 px/px slope: ~0.004 px (0.012 px measured, with the
        // borders' replication). The bound, 0.05 px, is a sixth of the Gaussian's error: the
        // band keeps ~20 % of the Gaussian's weight within 8 px of it, 20 % of the 1.25-px step
        // is ≥ 0.2 px (0.29 px measured).
        let beside =
            |r: usize, c: usize| !BAND.contains(&c) && c + 8 >= BAND.start && c < BAND.end + 8 && not_obj(r, c);
        let (seg_beside, gauss_beside) = (mean_epe(&m, &truth, beside), mean_epe(&g, &truth, beside));
        assert!(seg_beside < 0.05, "segmented EPE beside the band {seg_beside}");
        assert!(gauss_beside > 0.2, "Gaussian EPE beside the band {gauss_beside}");
        // The object is left: its compensated flow V − M is its own motion (2.5 px) to within
        // the background model's error there. Its pixels carry no weight in that model, so
        // the error is the far layer's hole effect as beside the band, with a margin for the
        // object's 8-px hole and the ring of candidates the pre-smoothing adds around it:
        // 0.15 px, 6 % of the object's motion.
        for r in OBJ_R {
            for c in OBJ_C {
                let left = v[r * W + c] - m[r * W + c];
                assert!((left - OBJECT).norm() < 0.15, "object at {r}, {c}: {left}");
            }
        }
    }

    /// A field without steps gives the Gaussian model (no candidates: division by g * 1 = 1,
    /// f32 rounding of ~3 px values: 1e-4).
    #[test]
    fn smooth_flow_gives_the_gaussian_model() {
        let s = smoother();
        let v: Vec<Complex> = (0..H * W).map(|i| far(i / W, i % W)).collect();
        let m = estimate_plane(&s, &SegmentParams::default(), &v, H, W);
        let mut g = v.clone();
        s.smooth_plane(&mut g);
        let worst = m.iter().zip(&g).map(|(a, b)| (a - b).norm()).fold(0.0, f32::max);
        assert!(worst < 1e-4, "{worst}");
    }

    /// A smooth swell of the flow above τ but without a step around it is not a segment: a
    /// Gaussian bump of 1.5 px and σ 10 px exceeds τ = 0.5 over ~700 px (above min_area's 246
    /// px), but its slope at that radius is < 0.08 px/px, so its boundary step across 4 px
    /// (±2 px) is < 0.35 px < τ.
    #[test]
    fn a_swell_without_a_step_is_background() {
        let s = smoother();
        let (mut v, _, _) = two_layers();
        for r in 0..H {
            for c in 0..32 {
                let d2 = ((r as f32 - 60.0).powi(2) + (c as f32 - 16.0).powi(2)) / (2.0 * 100.0);
                v[r * W + c] += Complex::new(1.5 * (-d2).exp(), 0.0);
            }
        }
        let (seg, _) = segment(&s, &SegmentParams::default(), &v, H, W);
        assert_eq!(seg.count, 1, "only the band");
        assert!((0..H * W).all(|i| (seg.labels[i] == 1) == BAND.contains(&(i % W))));
    }

    /// An object above min_area is a segment (and so absorbed): the documented limit.
    #[test]
    fn min_area_separates_objects_from_layers() {
        let s = smoother();
        let (v, _, _) = two_layers();
        let p = SegmentParams {
            min_area: 0.004,
            ..Default::default()
        };
        assert_eq!(segment(&s, &p, &v, H, W).0.count, 2);
        let p = SegmentParams {
            min_area: 0.1,
            ..Default::default()
        };
        assert_eq!(segment(&s, &p, &v, H, W).0.count, 0);
    }

    #[test]
    fn bad_parameters_are_named_errors() {
        let d = SegmentParams::default();
        assert_eq!(d.validate(), Ok(()));
        for (p, name) in [
            (SegmentParams { step: 0.0, ..d }, "segments.step"),
            (SegmentParams { step: f64::NAN, ..d }, "segments.step"),
            (SegmentParams { min_area: 0.0, ..d }, "segments.min_area"),
            (SegmentParams { min_area: 1.5, ..d }, "segments.min_area"),
            (SegmentParams { refinements: 0, ..d }, "segments.refinements"),
            (SegmentParams { presmooth_px: 11, ..d }, "segments.presmooth_px"),
        ] {
            match p.validate() {
                Err(Error::BadParameter { name: n, .. }) => assert_eq!(n, name),
                other => panic!("{p:?}: {other:?}"),
            }
        }
    }
}
