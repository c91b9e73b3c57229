//! Dense optical flow between consecutive frames: TV-L1, Horn–Schunck and DIS, coarse to fine.
//!
//! - [`TvL1`]: Zach, Pock, Bischof, "A duality based approach for realtime TV-L1 optical
//!   flow" (DAGM 2007), as described and implemented by Sánchez, Meinhardt-Llopis, Facciolo,
//!   "TV-L1 Optical Flow Estimation", IPOL 2013, <https://doi.org/10.5201/ipol.2013.26>.
//! - [`HornSchunck`]: Horn, Schunck (1981) with warping in a pyramid, as Meinhardt-Llopis,
//!   Sánchez, Kondermann, "Horn–Schunck Optical Flow with a Multi-Scale Strategy", IPOL 2013,
//!   <https://doi.org/10.5201/ipol.2013.20>.
//! - [`Dis`]: Kroeger, Timofte, Dai, Van Gool, "Fast Optical Flow using Dense Inverse Search"
//!   (ECCV 2016), <https://doi.org/10.1007/978-3-319-46493-0_29>, as OpenCV's
//!   `cv::DISOpticalFlow`, with its presets ([`DisPreset`]): patch matching by inverse search,
//!   densification and variational refinement on an area-reduced pyramid of its own (OpenCV's,
//!   not IPOL's), far faster than the variational solvers and less accurate.
//!
//! TV-L1 and Horn–Schunck share the coarse-to-fine driver ([`scale_count`] gives its number of levels), the
//! bicubic warping and the Gaussian pre-smoothing of the IPOL codes, work in `f32` on frames of
//! grey levels (any range: the pair is stretched to `[0, 255]` first, as IPOL does) and return
//! a [`Flow`] with `I1(x + u) ≈ I0(x)`. [`accuracy`] scores a flow against ground truth
//! (endpoint and angular error, Baker et al. 2011).
//!
//! Parallelism: one pair runs parallel across row bands ([`TvL1::compute`]); a sequence runs
//! parallel across pairs ([`sequence_flow`]). Results do not depend on the number of threads:
//! every pixel update is independent of the band split, and sums run in a fixed order.

pub mod accuracy;
mod dis;
mod gaussian;
mod gradient;
mod horn_schunck;
mod interpolate;
mod pyramid;
mod resize;
mod tvl1;
mod variational;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::core::{Flow, Image, Progress};

pub use accuracy::{flow_accuracy, FlowAccuracy};
pub use dis::{Dis, DisParams, DisPreset};
pub use horn_schunck::{HornSchunck, HornSchunckParams};
pub use pyramid::scale_count;
pub use tvl1::{TvL1, TvL1Params};

/// Defines `fn $name(args)` that runs `$imp` (which must be `#[inline(always)]`) compiled for
/// the baseline target or, where the CPU has it (detected at run time), with AVX2. Kernels
/// vectorise across independent lanes only, never across a sum, so both give bit-identical
/// results.
macro_rules! avx2_dispatch {
    ($(#[$m:meta])* fn $name:ident / $avx:ident => $imp:ident ($($arg:ident : $ty:ty),* $(,)?) $(-> $ret:ty)?) => {
        $(#[$m])*
        #[allow(clippy::too_many_arguments)]
        fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: AVX2 is available on this CPU (detected at run time).
                    return unsafe { $avx($($arg),*) };
                }
            }
            $imp($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        #[allow(clippy::too_many_arguments)]
        unsafe fn $avx($($arg: $ty),*) $(-> $ret)? {
            $imp($($arg),*)
        }
    };
}
pub(crate) use avx2_dispatch;

/// Smallest frame side the solvers accept, in pixels.
pub const MIN_SIDE: usize = 16;

/// Errors of the flow module.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter outside its valid range.
    #[error("flow parameter {name} = {value}: {reason}")]
    BadParameter {
        /// The parameter's name (as the `Params` field).
        name: &'static str,
        /// The value given.
        value: f64,
        /// What the valid range is.
        reason: &'static str,
    },
    /// Fewer than two frames.
    #[error("{found} frame(s) given; flow needs at least 2")]
    TooFewFrames {
        /// Frames given.
        found: usize,
    },
    /// A frame whose size differs from the first frame's.
    #[error("frame {frame} is {found_w}×{found_h} pixels, but frame 0 is {expected_w}×{expected_h}; flow needs frames of one size")]
    SizeMismatch {
        /// 0-based index of the first frame that differs.
        frame: usize,
        /// Width of frame 0.
        expected_w: usize,
        /// Height of frame 0.
        expected_h: usize,
        /// Width found.
        found_w: usize,
        /// Height found.
        found_h: usize,
    },
    /// Frames too small for a flow.
    #[error("frames are {w}×{h} pixels; flow needs at least {MIN_SIDE}×{MIN_SIDE}")]
    TooSmall {
        /// Width.
        w: usize,
        /// Height.
        h: usize,
    },
    /// A frame with a NaN or infinite grey level.
    #[error("frame {frame} holds a non-finite grey level at column {col}, row {row}")]
    NonFinite {
        /// 0-based frame index.
        frame: usize,
        /// Column of the first bad pixel.
        col: usize,
        /// Row of the first bad pixel.
        row: usize,
    },
    /// Two flow fields of different sizes compared.
    #[error("flow fields differ in size: ground truth is {truth_w}×{truth_h}, estimate is {est_w}×{est_h}")]
    FlowSizeMismatch {
        /// Ground-truth width.
        truth_w: usize,
        /// Ground-truth height.
        truth_h: usize,
        /// Estimate width.
        est_w: usize,
        /// Estimate height.
        est_h: usize,
    },
}

/// Shorthand for results of this module.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// How the solvers spread one pair's work: across row bands on rayon's threads, or on the
/// calling thread only (used when a sequence already runs pairs in parallel, or when the pool
/// has one thread, [`in_pool`]). Both give bit-identical results.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Exec {
    /// Split rows across rayon's threads.
    Parallel,
    /// Stay on the calling thread.
    Sequential,
}

impl Exec {
    /// The fewest rows rayon may give one task (`usize::MAX`: never split).
    pub(crate) fn min_rows(self) -> usize {
        match self {
            Exec::Parallel => 4,
            Exec::Sequential => usize::MAX,
        }
    }

    /// The fewest band tasks rayon may give one thread (`usize::MAX`: never split).
    pub(crate) fn min_tasks(self) -> usize {
        match self {
            Exec::Parallel => 1,
            Exec::Sequential => usize::MAX,
        }
    }
}

/// Runs `solve` inside rayon's pool, given the execution a whole solve should use: on the
/// calling thread when the pool has one thread, else split across it. A solve is hundreds of
/// short parallel passes; started from a thread outside the pool, each would hand its work to
/// the pool and sleep until it was done (a wake-up and a context switch per pass, 35 % of
/// DIS's time at its fast preset, `bench/README.md`), where inside the pool they cost a join.
pub(crate) fn in_pool<R: Send>(solve: impl FnOnce(Exec) -> R + Send) -> R {
    if rayon::current_num_threads() > 1 {
        rayon::scope(|_| solve(Exec::Parallel))
    } else {
        solve(Exec::Sequential)
    }
}

/// What a solver did on one pyramid level.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct LevelReport {
    /// Level width in pixels.
    pub width: usize,
    /// Level height in pixels.
    pub height: usize,
    /// Iterations run after each warp (their count is the number of warps).
    pub iterations: Vec<usize>,
}

/// What a solver did on one pair, coarsest level first.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct FlowReport {
    /// One entry per pyramid level, coarsest first.
    pub levels: Vec<LevelReport>,
}

impl FlowReport {
    /// Total iterations over all levels and warps.
    pub fn total_iterations(&self) -> usize {
        self.levels.iter().flat_map(|l| &l.iterations).sum()
    }
}

/// The flow method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FlowMethod {
    /// TV-L1 ([`TvL1`]).
    #[default]
    #[serde(rename = "tvl1")]
    TvL1,
    /// Horn–Schunck ([`HornSchunck`]).
    HornSchunck,
    /// DIS, dense inverse search ([`Dis`]).
    Dis,
}

/// Parameters of the flow stage: the method and each method's parameters (only the chosen
/// method's are used).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlowParams {
    /// Which solver runs.
    pub method: FlowMethod,
    /// TV-L1 parameters.
    pub tvl1: TvL1Params,
    /// Horn–Schunck parameters.
    pub horn_schunck: HornSchunckParams,
    /// DIS parameters.
    pub dis: DisParams,
}

/// A validated solver of any method.
#[derive(Debug, Clone)]
pub enum FlowSolver {
    /// TV-L1.
    TvL1(TvL1),
    /// Horn–Schunck.
    HornSchunck(HornSchunck),
    /// DIS.
    Dis(Dis),
}

impl FlowSolver {
    /// Validates the chosen method's parameters.
    pub fn new(params: &FlowParams) -> Result<Self> {
        Ok(match params.method {
            FlowMethod::TvL1 => FlowSolver::TvL1(TvL1::new(params.tvl1.clone())?),
            FlowMethod::HornSchunck => FlowSolver::HornSchunck(HornSchunck::new(params.horn_schunck.clone())?),
            FlowMethod::Dis => FlowSolver::Dis(Dis::new(params.dis.clone())?),
        })
    }

    /// The flow `i0 → i1`, parallel across rows.
    pub fn compute(&self, i0: &Image, i1: &Image) -> Result<Flow> {
        Ok(self.compute_with_report(i0, i1)?.0)
    }

    /// The flow `i0 → i1` and what the solver did.
    pub fn compute_with_report(&self, i0: &Image, i1: &Image) -> Result<(Flow, FlowReport)> {
        if let FlowSolver::Dis(s) = self {
            // DIS checks the grey levels in the pass that finds their range.
            return s.compute_with_report(i0, i1);
        }
        check_frames(&[i0, i1])?;
        Ok(in_pool(|exec| self.run(i0, i1, exec)))
    }

    fn run(&self, i0: &Image, i1: &Image, exec: Exec) -> (Flow, FlowReport) {
        match self {
            FlowSolver::TvL1(s) => s.run(i0, i1, exec),
            FlowSolver::HornSchunck(s) => s.run(i0, i1, exec),
            FlowSolver::Dis(s) => s.run(i0, i1, exec),
        }
    }
}

/// The flows between consecutive frames: field `k` maps frame `k` to frame `k + 1`.
///
/// Pairs run in parallel (each pair on one thread) when there are at least as many pairs as
/// threads, otherwise one after another with each pair parallel across rows. `progress` hears
/// of each finished pair.
pub fn sequence_flow(frames: &[Image], params: &FlowParams, progress: &dyn Progress) -> Result<Vec<Flow>> {
    let solver = FlowSolver::new(params)?;
    let refs: Vec<&Image> = frames.iter().collect();
    check_frames(&refs)?;
    let pairs = frames.len() - 1;
    progress.start(pairs as u64, "flow");
    let one = |k: usize, exec: Exec| {
        let (f, _) = solver.run(&frames[k], &frames[k + 1], exec);
        progress.advance(1);
        f
    };
    let flows = if pairs >= rayon::current_num_threads() {
        (0..pairs)
            .into_par_iter()
            .with_max_len(1)
            .map(|k| one(k, Exec::Sequential))
            .collect()
    } else {
        in_pool(|exec| (0..pairs).map(|k| one(k, exec)).collect())
    };
    progress.finish();
    Ok(flows)
}

/// Fails with [`Error::TooSmall`] unless frames of `w × h` pixels are large enough for the
/// solvers (`MIN_SIDE` on each side); lets a caller refuse a sequence before reading it.
pub fn check_frame_size(w: usize, h: usize) -> Result<()> {
    if w < MIN_SIDE || h < MIN_SIDE {
        return Err(Error::TooSmall { w, h });
    }
    Ok(())
}

/// Checks that there are at least two frames, of one size, at least `MIN_SIDE` on each side,
/// with finite grey levels.
fn check_frames(frames: &[&Image]) -> Result<()> {
    check_shapes(frames)?;
    let w = frames[0].dim().1;
    for (k, f) in frames.iter().enumerate() {
        // A branch-free scan first (it vectorises); the position only when something is wrong.
        let finite = match f.as_slice() {
            Some(s) => s.chunks(256).all(|c| c.iter().fold(true, |ok, x| ok & x.is_finite())),
            None => f.iter().all(|x| x.is_finite()),
        };
        if finite {
            continue;
        }
        if let Some(i) = f.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite {
                frame: k,
                col: i % w,
                row: i / w,
            });
        }
    }
    Ok(())
}

/// [`check_frames`] but the grey levels: at least two frames, of one size, large enough.
pub(crate) fn check_shapes(frames: &[&Image]) -> Result<()> {
    if frames.len() < 2 {
        return Err(Error::TooFewFrames { found: frames.len() });
    }
    let (h, w) = frames[0].dim();
    for (k, f) in frames.iter().enumerate() {
        let (fh, fw) = f.dim();
        if (fh, fw) != (h, w) {
            return Err(Error::SizeMismatch {
                frame: k,
                expected_w: w,
                expected_h: h,
                found_w: fw,
                found_h: fh,
            });
        }
    }
    check_frame_size(w, h)
}

/// Checks that `value` is finite and inside the range `ok` accepts.
pub(crate) fn check_param(name: &'static str, value: f64, ok: bool, reason: &'static str) -> Result<()> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(Error::BadParameter { name, value, reason })
    }
}

/// The sum of `x`, in a fixed order that the compiler can vectorise: 16 interleaved `f32`
/// partial sums, then those and the remainder added in `f64`.
#[inline]
pub(crate) fn lane_sum(x: &[f32]) -> f64 {
    const L: usize = 16;
    let mut acc = [0f32; L];
    let chunks = x.chunks_exact(L);
    let rem = chunks.remainder();
    for c in chunks {
        for k in 0..L {
            acc[k] += c[k];
        }
    }
    acc.iter().chain(rem).map(|&a| f64::from(a)).sum()
}

#[cfg(test)]
mod tests {
    use super::testutil::translated;
    use super::*;
    use crate::core::NoProgress;
    use std::sync::atomic::{AtomicU64, Ordering};

    /// Counts progress reports.
    #[derive(Default)]
    struct Count(AtomicU64, AtomicU64);

    impl Progress for Count {
        fn start(&self, total: u64, _: &str) {
            self.0.store(total, Ordering::SeqCst);
        }
        fn advance(&self, n: u64) {
            self.1.fetch_add(n, Ordering::SeqCst);
        }
    }

    #[test]
    fn sequence_flow_equals_pairwise_flow_in_order() {
        // Frame k is the texture moved by k · (0.7, −0.3): every field is that step.
        let frames: Vec<Image> = (0..4)
            .map(|k| translated(40, 32, (0.7 * k as f32, -0.3 * k as f32)).1)
            .collect();
        for method in [FlowMethod::TvL1, FlowMethod::HornSchunck, FlowMethod::Dis] {
            let params = FlowParams {
                method,
                ..FlowParams::default()
            };
            let count = Count::default();
            let flows = sequence_flow(&frames, &params, &count).unwrap();
            assert_eq!(flows.len(), 3);
            assert_eq!((count.0.load(Ordering::SeqCst), count.1.load(Ordering::SeqCst)), (3, 3));
            let solver = FlowSolver::new(&params).unwrap();
            for (k, f) in flows.iter().enumerate() {
                // Pairs in parallel (one thread each) or rows in parallel: bit-identical.
                assert_eq!(
                    f,
                    &solver.compute(&frames[k], &frames[k + 1]).unwrap(),
                    "{method:?} pair {k}"
                );
            }
        }
    }

    #[test]
    fn sequence_errors_name_the_frame() {
        let p = FlowParams::default();
        let a = Image::zeros((20, 20));
        let e = sequence_flow(std::slice::from_ref(&a), &p, &NoProgress).unwrap_err();
        assert!(matches!(e, Error::TooFewFrames { found: 1 }), "{e}");
        let frames = vec![a.clone(), a.clone(), Image::zeros((20, 19))];
        let e = sequence_flow(&frames, &p, &NoProgress).unwrap_err().to_string();
        assert!(e.contains("frame 2 is 19×20"), "{e}");
        let bad = FlowParams {
            method: FlowMethod::HornSchunck,
            horn_schunck: HornSchunckParams {
                alpha: f32::NAN,
                ..Default::default()
            },
            ..FlowParams::default()
        };
        let e = sequence_flow(&[a.clone(), a], &bad, &NoProgress)
            .unwrap_err()
            .to_string();
        assert!(e.contains("alpha = NaN"), "{e}");
    }

    #[test]
    fn lane_sum_is_the_sum() {
        let x: Vec<f32> = (0..37).map(|i| i as f32 * 0.5).collect();
        // Exact: halves of small integers.
        assert_eq!(lane_sum(&x), 333.0);
        assert_eq!(lane_sum(&[]), 0.0);
    }
}

#[cfg(test)]
pub(crate) mod testutil {
    //! Synthetic frames with known flow for the solvers' tests.
    use crate::core::{Flow, Image};

    /// A smooth texture with gradients in every direction almost everywhere, grey levels
    /// within `[18, 238]`.
    pub(crate) fn texture(x: f32, y: f32) -> f32 {
        128.0
            + 50.0 * (0.35 * x + 0.2 * y).sin()
            + 40.0 * (0.15 * x - 0.3 * y).cos()
            + 20.0 * (0.5 * x).sin() * (0.45 * y).cos()
    }

    /// Frames `I0(x) = f(x)`, `I1(x) = f(x − d)` of size `w × h`, so the flow is `d`
    /// everywhere: `I1(x + d) = I0(x)`.
    pub(crate) fn translated(w: usize, h: usize, d: (f32, f32)) -> (Image, Image) {
        let i0 = Image::from_shape_fn((h, w), |(r, c)| texture(c as f32, r as f32));
        let i1 = Image::from_shape_fn((h, w), |(r, c)| texture(c as f32 - d.0, r as f32 - d.1));
        (i0, i1)
    }

    /// Mean endpoint error against the constant flow `d`, over pixels at least `margin` from
    /// the border.
    pub(crate) fn interior_epe(f: &Flow, d: (f32, f32), margin: usize) -> f64 {
        let (h, w) = f.dim();
        let (mut s, mut n) = (0.0f64, 0usize);
        for r in margin..h - margin {
            for c in margin..w - margin {
                let du = f64::from(f.u()[[r, c]] - d.0);
                let dv = f64::from(f.v()[[r, c]] - d.1);
                s += du.hypot(dv);
                n += 1;
            }
        }
        s / n as f64
    }
}
