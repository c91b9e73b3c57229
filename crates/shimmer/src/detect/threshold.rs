//! The pooled threshold `T_i = 𝔐_i + k·σ_i` of the paper's §4.1 (see [`crate::detect`]).
//!
//! Each field's magnitudes are summarised once as `(n, mean, M2)` (count, mean, sum of squared
//! deviations, computed in `f64` in two passes); the window's summaries are merged with Chan,
//! Golub and LeVeque's pairwise formula ("Algorithms for computing the sample variance",
//! The American Statistician 37(3), 1983), which equals the two-pass statistics of the pooled
//! pixels without their cancellation.

use ndarray::ArrayView2;
use serde::{Deserialize, Serialize};

use super::Error;

/// Summary of one field's magnitudes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FieldStats {
    /// Number of pixels.
    pub n: u64,
    /// Mean magnitude.
    pub mean: f64,
    /// Sum of squared deviations from the mean.
    pub m2: f64,
}

impl FieldStats {
    /// The summary of one field's magnitudes (`frame` is used in errors only).
    pub fn of(frame: usize, mag: ArrayView2<'_, f32>) -> Result<Self, Error> {
        let mut sum = 0.0f64;
        for ((row, col), &m) in mag.indexed_iter() {
            if !m.is_finite() {
                return Err(Error::NonFinite { frame, row, col });
            }
            if m < 0.0 {
                return Err(Error::Negative { frame, row, col });
            }
            sum += f64::from(m);
        }
        let n = mag.len() as u64;
        if n == 0 {
            return Ok(FieldStats::default());
        }
        let mean = sum / n as f64;
        let m2 = mag.iter().map(|&m| (f64::from(m) - mean).powi(2)).sum();
        Ok(FieldStats { n, mean, m2 })
    }

    /// The summary of the union of two sets of pixels (Chan et al. 1983):
    /// `δ = mean_b − mean_a`, `mean = mean_a + δ·n_b/n`, `M2 = M2_a + M2_b + δ²·n_a·n_b/n`.
    pub fn merge(self, other: FieldStats) -> FieldStats {
        if self.n == 0 {
            return other;
        }
        if other.n == 0 {
            return self;
        }
        let n = self.n + other.n;
        let (na, nb, nf) = (self.n as f64, other.n as f64, n as f64);
        let delta = other.mean - self.mean;
        FieldStats {
            n,
            mean: self.mean + delta * nb / nf,
            m2: self.m2 + other.m2 + delta * delta * na * nb / nf,
        }
    }

    /// The sample standard deviation `sqrt(M2 / (n − 1))` (0 for fewer than 2 pixels).
    pub fn std(&self) -> f64 {
        if self.n < 2 {
            0.0
        } else {
            (self.m2 / (self.n - 1) as f64).sqrt()
        }
    }
}

/// The threshold of one field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Threshold {
    /// `𝔐_i`: mean magnitude over the pooled fields, pixels per frame.
    pub mean: f64,
    /// `σ_i`: standard deviation of the magnitude over the pooled fields.
    pub std: f64,
    /// `T_i = 𝔐_i + k·σ_i`.
    pub value: f64,
}

/// The thresholds of every field from the fields' summaries: field `i` pools fields
/// `max(0, i + 1 − window) ..= i`. `window ≥ 1` and `k ≥ 0` (validated by the caller).
pub fn thresholds(stats: &[FieldStats], window: usize, k: f64) -> Vec<Threshold> {
    (0..stats.len())
        .map(|i| pooled_threshold(&stats[(i + 1).saturating_sub(window)..=i], k))
        .collect()
}

/// The paper's threshold of the last field of `stats` from the summaries of the fields it
/// pools (all of `stats`, oldest first), as [`thresholds`] computes each one: the fields of a
/// stream ([`crate::detect::OnlineDetector`]) get the same value as those of a whole volume.
pub fn pooled_threshold(stats: &[FieldStats], k: f64) -> Threshold {
    // Merged oldest first, a fixed order: the result does not depend on threads.
    let pooled = stats.iter().fold(FieldStats::default(), |a, &b| a.merge(b));
    let (mean, std) = (pooled.mean, pooled.std());
    // T_i = 𝔐_i + k·σ_i (paper §4.1)
    Threshold {
        mean,
        std,
        value: mean + k * std,
    }
}

/// How `𝔐_i` and `σ_i` are estimated from the pooled magnitudes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Statistics {
    /// The mean and the sample standard deviation (the paper's §4.1).
    Paper,
    /// The median and `1.4826 · MAD` (the median absolute deviation from the median, scaled
    /// to equal σ for Gaussian data): statistics that a moving object cannot inflate unless it
    /// covers half the pooled pixels, where the mean and σ grow with every pixel it covers.
    /// The default (chosen on the tune split; `docs/choices.md`).
    #[default]
    Robust,
}

/// The scale that makes the median absolute deviation of Gaussian data equal its σ
/// (`1 / Φ⁻¹(3/4)`).
pub const MAD_TO_SIGMA: f64 = 1.482_602_218_505_602;

/// Buckets of the selections: the top 16 bits of an `f32` (sign, exponent and the first 7
/// bits of the mantissa).
const BUCKETS: usize = 1 << 16;

/// The bucket of a non-negative finite `f32` (`−0.0` with `+0.0`): the bits of such values
/// order as the numbers do.
fn bucket_of(x: f32) -> usize {
    debug_assert!(x >= 0.0 && x.is_finite());
    ((x.to_bits() & 0x7FFF_FFFF) >> 16) as usize
}

/// The smallest and the largest `f32` of bucket `b`.
fn bucket_range(b: usize) -> (f32, f32) {
    let lo = (b as u32) << 16;
    (f32::from_bits(lo), f32::from_bits(lo | 0xFFFF))
}

/// Counts of a field's magnitudes per bucket of their top 16 bits: what the robust
/// statistics' selections start from, made once per field and summed over the fields a
/// threshold pools (a stream keeps them with the past magnitudes).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Buckets(Vec<u32>);

impl Buckets {
    /// The counts of `magnitudes` (non-negative and finite).
    pub(crate) fn of(magnitudes: ndarray::ArrayView2<'_, f32>) -> Self {
        let mut counts = vec![0u32; BUCKETS];
        for_each(&[magnitudes], |x| counts[bucket_of(x)] += 1);
        Buckets(counts)
    }

    /// The counts of several fields together.
    fn sum<'a>(all: impl IntoIterator<Item = &'a Buckets>) -> Vec<usize> {
        let mut counts = vec![0usize; BUCKETS];
        for b in all {
            for (c, &x) in counts.iter_mut().zip(&b.0) {
                *c += x as usize;
            }
        }
        counts
    }
}

/// Calls `f` on every value of `magnitudes`, in order (contiguous planes as slices).
fn for_each(magnitudes: &[ndarray::ArrayView2<'_, f32>], mut f: impl FnMut(f32)) {
    for m in magnitudes {
        match m.as_slice() {
            Some(s) => s.iter().for_each(|&x| f(x)),
            None => m.iter().for_each(|&x| f(x)),
        }
    }
}

/// The `k`-th smallest (0-based) of the pooled `magnitudes` (non-negative and finite), whose
/// bucket counts are `counts`, exactly what `select_nth_unstable_by(k, f32::total_cmp)` finds
/// on them: the counts give the bucket that holds it, and one pass keeps that bucket's values
/// (about 1/128 of an octave of magnitudes), where a selection finishes.
fn kth_smallest(magnitudes: &[ndarray::ArrayView2<'_, f32>], counts: &[usize], k: usize) -> f32 {
    let mut below = 0usize;
    let mut bucket = 0;
    for (b, &c) in counts.iter().enumerate() {
        if below + c > k {
            bucket = b;
            break;
        }
        below += c;
    }
    let mut inside = Vec::new();
    for_each(magnitudes, |x| {
        if bucket_of(x) == bucket {
            inside.push(x);
        }
    });
    *inside.select_nth_unstable_by(k - below, f32::total_cmp).1
}

/// The `k`-th smallest (0-based) of the distances `|x − m|` (computed in `f32`) of the pooled
/// `magnitudes` to any `m ≥ 0`, whose bucket counts are `counts`: exactly what
/// `select_nth_unstable_by(k, f32::total_cmp)` finds on the distances, in one pass.
///
/// For a fixed `m`, `x ↦ |x − m|` rounded is non-decreasing above `m` and non-increasing
/// below it, so a bucket's distances lie between those of its two ends (from 0 for the
/// bucket holding `m`). Taking the buckets in the order of their smallest distance, the
/// first at which the count reaches `k + 1` gives a bound `a` that the `k`-th distance
/// cannot lie below; in the order of their largest distance, a bound `b` it cannot lie
/// above. One pass counts the distances below `a` and keeps those in `[a, b]` (those of the
/// values in about one bucket on each side, near `m ± ` the rank's distance), where a
/// selection finishes.
fn kth_distance(magnitudes: &[ndarray::ArrayView2<'_, f32>], counts: &[usize], m: f32, k: usize) -> f32 {
    let (Some(first), Some(last)) = (counts.iter().position(|&c| c > 0), counts.iter().rposition(|&c| c > 0)) else {
        unreachable!("called on at least k + 1 values");
    };
    let home = bucket_of(m);
    // Each non-empty bucket's range of distances, and its count.
    let spans: Vec<(f32, f32, usize)> = (first..=last)
        .filter(|&b| counts[b] > 0)
        .map(|b| {
            let (lo, hi) = bucket_range(b);
            let (near, far) = match b.cmp(&home) {
                std::cmp::Ordering::Greater => ((lo - m).abs(), (hi - m).abs()),
                std::cmp::Ordering::Less => ((hi - m).abs(), (lo - m).abs()),
                std::cmp::Ordering::Equal => (0.0, (hi - m).abs().max((lo - m).abs())),
            };
            (near, far, counts[b])
        })
        .collect();
    // The smallest bound (the near ends, or the far ones) at which the buckets whose bound is
    // at most it hold k + 1 values.
    let first_reaching = |end: fn(&(f32, f32, usize)) -> f32| -> f32 {
        let mut order: Vec<(f32, usize)> = spans.iter().map(|s| (end(s), s.2)).collect();
        order.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
        let mut total = 0usize;
        for (d, c) in order {
            total += c;
            if total > k {
                return d;
            }
        }
        unreachable!("the counts hold at least k + 1 values");
    };
    let a = first_reaching(|s| s.0);
    let b = first_reaching(|s| s.1);
    let mut under = 0usize;
    let mut inside = Vec::new();
    for_each(magnitudes, |x| {
        let d = (x - m).abs();
        if d < a {
            under += 1;
        } else if d <= b {
            inside.push(d);
        }
    });
    *inside.select_nth_unstable_by(k - under, f32::total_cmp).1
}

/// Robust thresholds ([`Statistics::Robust`]): field `i` pools the magnitudes of fields
/// `max(0, i + 1 − window) ..= i`; `𝔐_i` is their median and `σ_i = 1.4826 · MAD`. Where the
/// MAD is 0 (more than half the pooled pixels share one magnitude, e.g. an exactly still
/// scene), `σ_i` falls back to the pooled standard deviation of `stats`, so that a threshold
/// never collapses onto the median.
pub fn robust_thresholds(
    magnitudes: &[ndarray::ArrayView2<'_, f32>],
    stats: &[FieldStats],
    window: usize,
    k: f64,
) -> Vec<Threshold> {
    use rayon::prelude::*;
    (0..magnitudes.len())
        .into_par_iter()
        .map(|i| {
            let first = (i + 1).saturating_sub(window);
            robust_pooled_threshold(&magnitudes[first..=i], &stats[first..=i], k)
        })
        .collect()
}

/// The robust threshold of the last of `magnitudes` from the fields it pools (all of them,
/// oldest first, with their summaries `stats`), as [`robust_thresholds`] computes each one.
/// Magnitudes are finite and non-negative, as [`FieldStats::of`] checks.
pub fn robust_pooled_threshold(magnitudes: &[ndarray::ArrayView2<'_, f32>], stats: &[FieldStats], k: f64) -> Threshold {
    let buckets: Vec<Buckets> = magnitudes.iter().map(|m| Buckets::of(m.view())).collect();
    robust_pooled_threshold_with(magnitudes, &buckets.iter().collect::<Vec<_>>(), stats, k)
}

/// [`robust_pooled_threshold`] with each field's [`Buckets`] made already.
pub(crate) fn robust_pooled_threshold_with(
    magnitudes: &[ndarray::ArrayView2<'_, f32>],
    buckets: &[&Buckets],
    stats: &[FieldStats],
    k: f64,
) -> Threshold {
    debug_assert_eq!(magnitudes.len(), buckets.len());
    let n: usize = magnitudes.iter().map(|m| m.len()).sum();
    if n == 0 {
        return Threshold {
            mean: 0.0,
            std: 0.0,
            value: 0.0,
        };
    }
    // The median and the MAD are the ⌊n/2⌋-th smallest (the upper median for even n) of the
    // magnitudes and of their distances to the median.
    let counts = Buckets::sum(buckets.iter().copied());
    let med = kth_smallest(magnitudes, &counts, n / 2);
    let mad = f64::from(kth_distance(magnitudes, &counts, med, n / 2));
    let std = if mad > 0.0 {
        MAD_TO_SIGMA * mad
    } else {
        stats.iter().fold(FieldStats::default(), |a, &b| a.merge(b)).std()
    };
    let mean = f64::from(med);
    Threshold {
        mean,
        std,
        value: mean + k * std,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::{Array2, Array3, Axis};
    use proptest::prelude::*;

    /// Naive reference: the two-pass mean and sample standard deviation over every pixel of the
    /// pooled fields at once.
    fn naive(vol: &Array3<f32>, first: usize, last: usize) -> (f64, f64) {
        let xs: Vec<f64> = (first..=last)
            .flat_map(|i| {
                vol.index_axis(Axis(0), i)
                    .iter()
                    .map(|&m| f64::from(m))
                    .collect::<Vec<_>>()
            })
            .collect();
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (mean, var.sqrt())
    }

    proptest! {
        #[test]
        fn pooled_stats_equal_the_naive_ones(
            t in 1usize..9, h in 1usize..6, w in 2usize..6, window in 1usize..7,
            offset in 0.0f32..1000.0,
            values in proptest::collection::vec(0.0f32..10.0, 9 * 6 * 6),
        ) {
            // A large offset stresses cancellation; the merge must not lose the variance.
            let vol = Array3::from_shape_fn((t, h, w), |(i, r, c)| offset + values[(i * 6 + r) * 6 + c]);
            let stats: Vec<FieldStats> = vol
                .axis_iter(Axis(0))
                .enumerate()
                .map(|(i, p)| FieldStats::of(i, p).unwrap())
                .collect();
            let th = thresholds(&stats, window, 5.0);
            for (i, th) in th.iter().enumerate() {
                let (mean, std) = naive(&vol, (i + 1).saturating_sub(window), i);
                // f64 sums of ≤ 324 values below 1010: both ways agree to ~1e-12 relative;
                // 1e-9 absolute leaves room for the different summation orders.
                prop_assert!((th.mean - mean).abs() < 1e-9, "mean {} vs {}", th.mean, mean);
                prop_assert!((th.std - std).abs() < 1e-9, "std {} vs {}", th.std, std);
                prop_assert!((th.value - (th.mean + 5.0 * th.std)).abs() < 1e-12);
            }
        }
    }

    proptest! {
        #[test]
        fn robust_thresholds_equal_a_full_selection(
            planes in 1usize..4, h in 1usize..9, w in 1usize..9, spread in 0i32..30,
            values in proptest::collection::vec((0.0f32..1.0, 0i32..30), 3 * 8 * 8),
        ) {
            // Values over up to 30 octaves (many buckets) or one (few, with ties); the last
            // plane is a transposed, non-contiguous view. The median and the MAD must be the
            // very values a full selection finds.
            let vals: Vec<f32> = values.iter().map(|&(x, e)| x * 2f32.powi(e % (spread + 1) - 10)).collect();
            let owned: Vec<Array2<f32>> = (0..planes)
                .map(|p| Array2::from_shape_fn((h, w), |(r, c)| vals[(p * 8 + r) * 8 + c]))
                .collect();
            let mut views: Vec<ndarray::ArrayView2<'_, f32>> = owned.iter().map(|a| a.view()).collect();
            let last = views.len() - 1;
            views[last] = owned[last].t();
            let stats: Vec<FieldStats> = views.iter().map(|v| FieldStats::of(0, v.view()).unwrap()).collect();
            let got = robust_pooled_threshold(&views, &stats, 5.0);
            let mut all: Vec<f32> = views.iter().flat_map(|v| v.iter().copied()).collect();
            let n = all.len();
            let med = *all.select_nth_unstable_by(n / 2, f32::total_cmp).1;
            let mut dev: Vec<f32> = all.iter().map(|x| (x - med).abs()).collect();
            let mad = *dev.select_nth_unstable_by(n / 2, f32::total_cmp).1;
            prop_assert_eq!(got.mean, f64::from(med));
            if mad > 0.0 {
                prop_assert_eq!(got.std, MAD_TO_SIGMA * f64::from(mad));
            }
        }
    }

    #[test]
    fn the_bucketed_selection_finds_what_a_full_selection_finds() {
        // Exact equality: both return one of the values. Values with many ties, values
        // spread over many octaves, values in one bucket, zeros, values on both sides of a
        // bucket's edge; a few ranks of the large sets, every rank of the small ones.
        let sets: Vec<Vec<f32>> = vec![
            (0..1001).map(|i| ((i * 7919) % 1013) as f32 * 0.01).collect(),
            (0..4096)
                .map(|i| 2f32.powi((i % 40) - 20) * (1.0 + (i % 7) as f32 / 8.0))
                .collect(),
            (0..777).map(|i| 1.0 + (i % 13) as f32 * 1e-6).collect(),
            vec![0.0; 10],
            vec![3.0, 0.0, 1.5, 1.5, 0.25, 7.0],
            // 1.0 starts a bucket; the largest f32 below it ends the one before.
            (0..9)
                .map(|i| {
                    if i % 3 == 0 {
                        f32::from_bits(0x3F7F_FFFF)
                    } else {
                        1.0 + i as f32 * 1e-7
                    }
                })
                .collect(),
        ];
        for v in sets {
            let ranks: Vec<usize> = if v.len() <= 16 {
                (0..v.len()).collect()
            } else {
                vec![0, v.len() / 3, v.len() / 2, v.len() - 1]
            };
            for k in ranks {
                let mut sorted = v.clone();
                let want = *sorted.select_nth_unstable_by(k, f32::total_cmp).1;
                let plane = ndarray::ArrayView2::from_shape((1, v.len()), &v).unwrap();
                let counts = Buckets::sum([&Buckets::of(plane)]);
                assert_eq!(kth_smallest(&[plane], &counts, k), want, "k = {k} of {}", v.len());
                // The k-th distance to each of a few centres: values of the set (as the median
                // always is) and one that need not be.
                let top = *v.iter().max_by(|a, b| a.total_cmp(b)).unwrap();
                for m in [v[0], v[v.len() / 2], want, top, want * 1.37 + 1e-3] {
                    let mut d: Vec<f32> = v.iter().map(|x| (x - m).abs()).collect();
                    let want = *d.select_nth_unstable_by(k, f32::total_cmp).1;
                    assert_eq!(
                        kth_distance(&[plane], &counts, m, k),
                        want,
                        "k = {k} of {}, m = {m}",
                        v.len()
                    );
                }
            }
        }
    }

    #[test]
    fn the_window_starts_short_and_then_slides() {
        // Fields of constant magnitude 0, 1, 2, 3 (4 pixels each), window 2.
        let stats: Vec<FieldStats> = (0..4)
            .map(|i| FieldStats::of(i, Array2::from_elem((2, 2), i as f32).view()).unwrap())
            .collect();
        let th = thresholds(&stats, 2, 1.0);
        // Field 0 pools itself only: mean 0, std 0.
        assert_eq!((th[0].mean, th[0].std), (0.0, 0.0));
        // Field 3 pools fields 2 and 3: 4 × 2 and 4 × 3, mean 2.5, variance 8·0.25/7.
        assert_eq!(th[3].mean, 2.5);
        assert!((th[3].std - (2.0f64 / 7.0).sqrt()).abs() < 1e-15);
        let e = FieldStats::of(7, Array2::from_shape_vec((1, 2), vec![0.0, f32::NAN]).unwrap().view()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "detection: flow field 7 has a non-finite magnitude at row 0, column 1"
        );
        let e = FieldStats::of(2, Array2::from_shape_vec((2, 1), vec![0.5, -1.0]).unwrap().view()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "detection: flow field 2 has a negative magnitude at row 1, column 0"
        );
        // −0.0 is a magnitude of 0, not the largest (its sign bit set).
        let signed = Array2::from_shape_vec((1, 3), vec![-0.0f32, 1.0, 2.0]).unwrap();
        let s = [FieldStats::of(0, signed.view()).unwrap()];
        assert_eq!(robust_pooled_threshold(&[signed.view()], &s, 5.0).mean, 1.0);
    }
    #[test]
    fn robust_statistics_ignore_an_object_that_inflates_the_papers() {
        // 1000 background pixels at magnitudes 0.0, 0.001, … 0.999 (median 0.5, MAD 0.25) and an
        // object of 200 pixels at 10 px/frame: the mean and σ grow with the object (σ ≈ 3.55, so
        // 𝔐 + 5σ ≈ 20 lies above the object itself), while the median moves to the (n/2)-th of
        // 1200 values and the MAD stays near 0.3, so the object clears the robust threshold.
        let mut v: Vec<f32> = (0..1000).map(|i| i as f32 / 1000.0).collect();
        v.extend(std::iter::repeat_n(10.0f32, 200));
        let field = Array2::from_shape_vec((30, 40), v).unwrap();
        let stats = [FieldStats::of(0, field.view()).unwrap()];
        let paper = thresholds(&stats, 1, 5.0)[0];
        let robust = robust_thresholds(&[field.view()], &stats, 1, 5.0)[0];
        assert!(paper.value > 10.0, "the paper's threshold misses the object: {paper:?}");
        // Median: the 600th smallest (0-based) of 1200 values, i.e. background value 0.600.
        assert_eq!(robust.mean, f64::from(0.6f32));
        assert!(robust.value < 10.0 && robust.value > 1.0, "{robust:?}");
        // A field where more than half the pixels are 0: the MAD is 0 and σ falls back to the
        // standard deviation.
        let mut z = Array2::<f32>::zeros((10, 10));
        z[[0, 0]] = 1.0;
        let zs = [FieldStats::of(0, z.view()).unwrap()];
        let r = robust_thresholds(&[z.view()], &zs, 1, 5.0)[0];
        assert_eq!(r.mean, 0.0);
        assert_eq!(r.std, zs[0].std());
    }
}
