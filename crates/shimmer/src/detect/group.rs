//! How the refinement ([`super::DetectParams::refine`]) turns a field's own regions into
//! detections by their flow (issue 14): an own region whose flow points two ways is split in
//! two ([`split_incoherent`]), and the own regions that touch one integrated region become
//! one detection only where they move alike ([`group_by_flow`]).
//!
//! A region's flow is the field's own complex values `z` (the cartoon `Ṽ_i`) over its pixels.
//! Its *coherence* is `|Σ z| / Σ |z|`: 1 when every pixel moves the same way (a rigid object
//! on the compensated flow), near 0 when its pixels move in opposite directions (two objects
//! that overlap while they cross) or every way (a divergent dust plume).

use ndarray::ArrayView2;

use crate::core::Complex;

/// The running sums of one region's (or group's) flow.
#[derive(Debug, Clone, Copy, Default)]
struct FlowSum {
    re: f64,
    im: f64,
    norm: f64,
    area: usize,
}

impl FlowSum {
    fn add(&mut self, z: Complex) {
        self.re += f64::from(z.re);
        self.im += f64::from(z.im);
        self.norm += f64::from(z.norm());
        self.area += 1;
    }

    fn merge(&mut self, o: &FlowSum) {
        self.re += o.re;
        self.im += o.im;
        self.norm += o.norm;
        self.area += o.area;
    }

    /// `|Σ z| / Σ |z|` (1 for a region without flow, which cannot point two ways).
    fn coherence(&self) -> f64 {
        if self.norm > 0.0 {
            self.re.hypot(self.im) / self.norm
        } else {
            1.0
        }
    }

    /// The mean flow `Σ z / area`.
    fn mean(&self) -> (f64, f64) {
        let n = self.area.max(1) as f64;
        (self.re / n, self.im / n)
    }
}

/// The flow sums of every label of `labels` (index = label; 0 is the background).
fn sums(labels: &[u32], field: ArrayView2<'_, Complex>) -> Vec<FlowSum> {
    let mut out = vec![FlowSum::default(); labels.iter().copied().max().unwrap_or(0) as usize + 1];
    for (&l, &z) in labels.iter().zip(field.iter()) {
        if l != 0 {
            out[l as usize].add(z);
        }
    }
    out
}

/// Splits each region of `labels` (a raster-order label image, gaps allowed) whose coherence
/// is below `min_coherence` in two, by 2-means on its pixels' flow values (started from the
/// mean ± one standard deviation along the values' principal axis, at most 16 rounds).
/// Each half at least `min_area` pixels large and at least `min_coherence` coherent becomes
/// a region of its own (the half that holds the region's first pixel keeps the label, the
/// other takes a new one); a half that is
/// not is dropped (its pixels set to 0: flow that points every way, such as dust thrown up
/// beside an object), unless neither half is, when the region stays whole. Regions smaller
/// than `2 · min_area` are not split. `min_coherence = 0` splits nothing.
pub(super) fn split_incoherent(
    labels: &mut [u32],
    field: ArrayView2<'_, Complex>,
    min_area: usize,
    min_coherence: f64,
) {
    if min_coherence <= 0.0 {
        return;
    }
    let all = sums(labels, field);
    let split: Vec<u32> = (1..all.len())
        .filter(|&l| all[l].area >= 2 * min_area.max(1) && all[l].coherence() < min_coherence)
        .map(|l| l as u32)
        .collect();
    if split.is_empty() {
        return;
    }
    let mut next = all.len() as u32;
    let values: Vec<Complex> = field.iter().copied().collect();
    for label in split {
        let pixels: Vec<usize> = (0..labels.len()).filter(|&p| labels[p] == label).collect();
        let mut halves = two_means(&pixels, &values);
        if halves[0] == 1 {
            // The half that holds the region's first pixel keeps its label.
            halves.iter_mut().for_each(|h| *h = 1 - *h);
        }
        let mut half_sums = [FlowSum::default(); 2];
        for (&p, &h) in pixels.iter().zip(&halves) {
            half_sums[h].add(values[p]);
        }
        let keep = half_sums.map(|h| h.area >= min_area && h.coherence() >= min_coherence);
        if !keep.iter().any(|&k| k) {
            continue;
        }
        let new = [label, next];
        if keep[1] {
            next += 1;
        }
        for (&p, &h) in pixels.iter().zip(&halves) {
            labels[p] = if keep[h] { new[h] } else { 0 };
        }
    }
}

/// 2-means of the values at `pixels` (each pixel's half, 0 or 1).
fn two_means(pixels: &[usize], values: &[Complex]) -> Vec<usize> {
    let n = pixels.len() as f64;
    let (mut mx, mut my) = (0.0f64, 0.0f64);
    for &p in pixels {
        mx += f64::from(values[p].re);
        my += f64::from(values[p].im);
    }
    (mx, my) = (mx / n, my / n);
    let (mut sxx, mut sxy, mut syy) = (0.0f64, 0.0f64, 0.0f64);
    for &p in pixels {
        let (dx, dy) = (f64::from(values[p].re) - mx, f64::from(values[p].im) - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    // The principal axis of the 2 × 2 covariance, and its standard deviation.
    let (a, b, c) = (sxx / n, sxy / n, syy / n);
    let l = 0.5 * (a + c) + (0.25 * (a - c).powi(2) + b * b).sqrt();
    let (ex, ey) = if b.abs() > 1e-12 {
        (l - c, b)
    } else if a >= c {
        (1.0, 0.0)
    } else {
        (0.0, 1.0)
    };
    let (norm, sd) = (ex.hypot(ey), l.max(0.0).sqrt());
    let (ex, ey) = (ex / norm * sd, ey / norm * sd);
    let mut centres = [(mx - ex, my - ey), (mx + ex, my + ey)];
    let mut half = vec![0usize; pixels.len()];
    for _ in 0..16 {
        let mut changed = false;
        let mut acc = [(0.0f64, 0.0f64, 0usize); 2];
        for (h, &p) in half.iter_mut().zip(pixels) {
            let (x, y) = (f64::from(values[p].re), f64::from(values[p].im));
            let d = |c: (f64, f64)| (x - c.0).powi(2) + (y - c.1).powi(2);
            let nearest = usize::from(d(centres[1]) < d(centres[0]));
            changed |= nearest != *h;
            *h = nearest;
            acc[nearest].0 += x;
            acc[nearest].1 += y;
            acc[nearest].2 += 1;
        }
        for (c, a) in centres.iter_mut().zip(acc) {
            if a.2 > 0 {
                *c = (a.0 / a.2 as f64, a.1 / a.2 as f64);
            }
        }
        if !changed {
            break;
        }
    }
    half
}

/// The group of each own region (index = own label; 0 for none): the own regions that touch
/// the same integrated region (`key[label]`, 0 for none) are taken in label order, and each
/// joins the first group of its integrated region whose mean flow `ḡ` it moves alike with,
/// `|z̄ − ḡ| ≤ max_difference · max(|z̄|, |ḡ|)`, or starts a new one. `max_difference ≥ 2`
/// groups every own region of an integrated region together (two means never differ by more
/// than twice the larger). Groups are numbered `1 …` in the order they start.
pub(super) fn group_by_flow(
    own: &[u32],
    key: &[u32],
    field: Option<ArrayView2<'_, Complex>>,
    max_difference: f64,
) -> Vec<u32> {
    let regions = field.map(|f| sums(own, f));
    let mut groups: Vec<(u32, FlowSum, u32)> = Vec::new(); // (integrated region, sums, id)
    let mut of = vec![0u32; key.len()];
    for (label, &k) in key.iter().enumerate().skip(1) {
        if k == 0 {
            continue;
        }
        let s = regions.as_ref().map_or_else(FlowSum::default, |r| r[label]);
        // Two means never differ by more than twice the larger: `max_difference ≥ 2` is
        // every region alike, decided without the floating-point test.
        let by_flow = regions.is_some() && max_difference < 2.0;
        let joins = groups
            .iter_mut()
            .find(|(gk, g, _)| *gk == k && (!by_flow || alike(s.mean(), g.mean(), max_difference)));
        of[label] = match joins {
            Some((_, g, id)) => {
                g.merge(&s);
                *id
            }
            None => {
                let id = groups.len() as u32 + 1;
                groups.push((k, s, id));
                id
            }
        };
    }
    of
}

/// Keeps of each region of `labels` (raster order, gaps allowed) its pixels whose magnitude
/// is at least `fraction` of the region's level, the `level` quantile of its magnitudes (1:
/// its peak): its core (a low-passed region is wider than its object, and dust or spray
/// beside an object moves more slowly than the object); the others are set to 0. A region
/// whose core has fewer than `min_area` pixels stays whole (the detector keeps regions of at
/// least `min_area` pixels, and a core does not decide whether there is an object).
/// `fraction = 0` keeps every pixel.
pub(super) fn cored(labels: &mut [u32], magnitude: ArrayView2<'_, f32>, fraction: f64, level: f64, min_area: usize) {
    if fraction <= 0.0 {
        return;
    }
    let n = labels.iter().copied().max().unwrap_or(0) as usize + 1;
    let mut values: Vec<Vec<f32>> = vec![Vec::new(); n];
    for (&l, &m) in labels.iter().zip(magnitude.iter()) {
        if l != 0 {
            values[l as usize].push(m);
        }
    }
    let reference: Vec<f64> = values
        .iter_mut()
        .map(|v| {
            if v.is_empty() {
                return 0.0;
            }
            // The nearest rank at or below the quantile: `level = 1` is the peak.
            let i = ((v.len() - 1) as f64 * level).floor() as usize;
            let (_, q, _) = v.select_nth_unstable_by(i, f32::total_cmp);
            f64::from(*q)
        })
        .collect();
    let inside = |l: u32, m: f32| f64::from(m) >= fraction * reference[l as usize];
    let mut core = vec![0usize; n];
    for (&l, &m) in labels.iter().zip(magnitude.iter()) {
        core[l as usize] += usize::from(l != 0 && inside(l, m));
    }
    for (l, &m) in labels.iter_mut().zip(magnitude.iter()) {
        if *l != 0 && core[*l as usize] >= min_area && !inside(*l, m) {
            *l = 0;
        }
    }
}

/// `|a − b| ≤ d · max(|a|, |b|)`.
fn alike(a: (f64, f64), b: (f64, f64), d: f64) -> bool {
    (a.0 - b.0).hypot(a.1 - b.1) <= d * a.0.hypot(a.1).max(b.0.hypot(b.1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    fn field(h: usize, w: usize, f: impl Fn(usize, usize) -> Complex) -> Array2<Complex> {
        Array2::from_shape_fn((h, w), |(y, x)| f(y, x))
    }

    #[test]
    fn a_region_moving_two_ways_is_split_into_its_two_objects() {
        // Two 6 × 6 objects side by side in one region, moving ±1 px: coherence 0, each half
        // coherence 1, so the split must give exactly the two objects.
        let (h, w) = (8, 16);
        let f = field(h, w, |_, x| Complex::new(if x < 8 { 1.0 } else { -1.0 }, 0.0));
        let mut labels: Vec<u32> = (0..h * w)
            .map(|p| {
                let (y, x) = (p / w, p % w);
                u32::from((1..7).contains(&y) && (2..14).contains(&x))
            })
            .collect();
        split_incoherent(&mut labels, f.view(), 10, 0.6);
        for (p, &l) in labels.iter().enumerate() {
            let (y, x) = (p / w, p % w);
            let expected = match ((1..7).contains(&y), x) {
                (true, 2..=7) => 1,
                (true, 8..=13) => 2,
                _ => 0,
            };
            assert_eq!(l, expected, "pixel ({y}, {x})");
        }
    }

    #[test]
    fn a_coherent_region_is_never_split_and_an_incoherent_part_is_dropped() {
        let (h, w) = (10, 20);
        // One object moving (1, 0.2) px with a ±30 % speed ramp: coherence ≈ 1, kept whole.
        let ramp = field(h, w, |_, x| Complex::new(0.7 + 0.03 * x as f32, 0.2));
        let mut labels = vec![1u32; h * w];
        split_incoherent(&mut labels, ramp.view(), 10, 0.6);
        assert!(labels.iter().all(|&l| l == 1));
        // Left half an object moving (1.5, 0) px; right half a plume whose pixels point three
        // ways, none the object's (a checkerboard of (−0.6, 0), (0, ±0.6): coherence 0.5).
        // The region's coherence is 120 / 210 = 0.57 < 0.6, so it is split; the plume's half
        // is below 0.6 and dropped, the object's kept under its label.
        let dirs = [(-0.6f32, 0.0f32), (0.0, 0.6), (0.0, -0.6), (-0.6, 0.0)];
        let mixed = field(h, w, |y, x| {
            if x < 10 {
                Complex::new(1.5, 0.0)
            } else {
                // (y mod 2, x mod 2) picks the direction.
                let d = dirs[(y % 2) * 2 + x % 2];
                Complex::new(d.0, d.1)
            }
        });
        let mut labels = vec![1u32; h * w];
        split_incoherent(&mut labels, mixed.view(), 10, 0.6);
        for (p, &l) in labels.iter().enumerate() {
            assert_eq!(l, u32::from(p % w < 10), "pixel {p}");
        }
    }

    #[test]
    fn a_core_keeps_the_pixels_near_its_regions_peak() {
        // Region 1 peaks at 2.0 and region 2 at 0.4: with fraction 0.5 each keeps its pixels
        // of at least 1.0 and 0.2, whatever the other's peak; fraction 0 keeps all.
        let mag = Array2::from_shape_vec((1, 6), vec![2.0f32, 0.9, 1.0, 0.4, 0.19, 0.2]).unwrap();
        let mut labels = vec![1u32, 1, 1, 2, 2, 2];
        cored(&mut labels, mag.view(), 0.0, 1.0, 1);
        assert_eq!(labels, [1, 1, 1, 2, 2, 2]);
        cored(&mut labels, mag.view(), 0.5, 1.0, 2);
        assert_eq!(labels, [1, 0, 1, 2, 0, 2]);
        // A core of 2 pixels, under a minimum area of 3: the region stays whole.
        let mut labels = vec![1u32, 1, 1, 2, 2, 2];
        cored(&mut labels, mag.view(), 0.5, 1.0, 3);
        assert_eq!(labels, [1, 1, 1, 2, 2, 2]);
    }

    #[test]
    fn a_core_level_below_the_peak_keeps_a_body_that_a_fast_part_outruns() {
        // One region: a skirt (0.2), a body (1.0, seven pixels) and one fast part (4.0), as a
        // non-rigid object's legs. Half the peak (2.0) keeps the fast part alone (with a
        // minimum area of 1); half the 0.75 quantile (the body, 1.0) keeps body and fast part
        // and drops the skirt. The values are exact in f32, so the comparisons are exact.
        let values = [0.2f32, 0.2, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 4.0];
        let mag = Array2::from_shape_vec((1, values.len()), values.to_vec()).unwrap();
        let mut peak = vec![1u32; values.len()];
        cored(&mut peak, mag.view(), 0.5, 1.0, 1);
        assert_eq!(peak, [0, 0, 0, 0, 0, 0, 0, 0, 0, 1]);
        let mut quantile = vec![1u32; values.len()];
        cored(&mut quantile, mag.view(), 0.5, 0.75, 1);
        assert_eq!(quantile, [0, 0, 1, 1, 1, 1, 1, 1, 1, 1]);
        // A rigid object's region (a plateau at its peak) gets the same core either way.
        let rigid = [0.2f32, 0.2, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0];
        let mag = Array2::from_shape_vec((1, rigid.len()), rigid.to_vec()).unwrap();
        let (mut a, mut b) = (vec![1u32; rigid.len()], vec![1u32; rigid.len()]);
        cored(&mut a, mag.view(), 0.5, 1.0, 1);
        cored(&mut b, mag.view(), 0.5, 0.75, 1);
        assert_eq!(a, b);
        assert_eq!(a, [0, 0, 1, 1, 1, 1, 1, 1, 1, 1]);
    }

    #[test]
    fn own_regions_group_by_integrated_region_and_by_flow() {
        // Own labels 1, 2, 3 touch integrated region 1; 4 touches none. 1 and 3 move alike
        // (difference 0.2 against the largest mean 1.0: 0.2 ≤ 0.5), 2 the other way.
        let own = [1u32, 2, 3, 4];
        let key = [0u32, 1, 1, 1, 0];
        let values = [
            Complex::new(1.0, 0.0),
            Complex::new(-1.0, 0.0),
            Complex::new(0.8, 0.0),
            Complex::new(1.0, 0.0),
        ];
        let f = Array2::from_shape_vec((1, 4), values.to_vec()).unwrap();
        assert_eq!(group_by_flow(&own, &key, Some(f.view()), 0.5), vec![0, 1, 2, 1, 0]);
        // A difference bound of 2 groups all of an integrated region's own regions, as does
        // grouping without flows.
        assert_eq!(group_by_flow(&own, &key, Some(f.view()), 2.0), vec![0, 1, 1, 1, 0]);
        assert_eq!(group_by_flow(&own, &key, None, 0.5), vec![0, 1, 1, 1, 0]);
    }
}
