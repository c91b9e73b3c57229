//! The wrapping construction of the fast discrete curvelet transform (Candès, Demanet,
//! Donoho, Ying 2006, sec. 3.3 "wrapping", sec. 6), for `D = 2` and `D = 3`, on the tiling of
//! `tiling.rs`.
//!
//! Every band's support is *wrapped*: frequency `k` goes to box position `k mod L` in a box
//! of `L_1 × … × L_D` samples chosen so that no two support points collide, and an inverse FFT
//! of the box gives the coefficients. Since the squared windows sum to 1 everywhere and
//! wrapping is injective on each support, the transform is a Parseval tight frame, its
//! adjoint (forward FFT of the box, unwrap, window, sum, inverse FFT) its inverse.
//!
//! Supports, wrapped positions and window values are computed once per plan and stored as
//! runs along the last (contiguous) axis, so applying the plan is gather/scatter plus FFTs.

use rayon::prelude::*;
use rustfft::FftPlanner;

use super::fft::{Direction, FftNd, Work};
use super::tiling::{Region, Tiling};
use super::window::lowpass;
use super::{BandKind, Error, Finest};
use crate::core::Complex;

/// Bands transformed together in the parallel adjoint before they are summed into the
/// spectrum (a fixed number, so that the summation order never depends on the thread count).
const GROUP: usize = 48;

/// A run of consecutive support points along the last axis: spectrum `src..src + len` goes to
/// box `dst..dst + len`, with window values `window[win..win + len]`.
#[derive(Debug, Clone, Copy)]
struct Run {
    src: u32,
    dst: u32,
    len: u32,
    win: u32,
}
/// Smallest `m ≥ n` whose prime factors are 2, 3, 5 and 7 (fast RustFFT lengths).
pub(crate) fn fft_size(n: usize) -> usize {
    let mut m = n.max(1);
    loop {
        let mut r = m;
        for p in [2, 3, 5, 7] {
            while r.is_multiple_of(p) {
                r /= p;
            }
        }
        if r == 1 {
            return m;
        }
        m += 1;
    }
}

fn strides<const D: usize>(dims: &[usize; D]) -> [usize; D] {
    let mut s = [1usize; D];
    for i in (0..D - 1).rev() {
        s[i] = s[i + 1] * dims[i + 1];
    }
    s
}

/// One band of a plan: its wrapping box, runs, windows and box FFT.
#[derive(Debug)]
pub(crate) struct BandPlan<const D: usize> {
    pub(crate) scale: usize,
    pub(crate) direction: usize,
    pub(crate) kind: BandKind,
    pub(crate) box_dims: [usize; D],
    runs: Vec<Run>,
    window: Vec<f32>,
    max_run: u32,
    fft: FftNd<D>,
}

/// A band's geometry before its FFT is planned.
struct Built<const D: usize> {
    scale: usize,
    direction: usize,
    kind: BandKind,
    box_dims: [usize; D],
    runs: Vec<Run>,
    window: Vec<f32>,
    max_run: u32,
}

impl<const D: usize> BandPlan<D> {
    /// Number of coefficients.
    pub(crate) fn len(&self) -> usize {
        self.box_dims.iter().product()
    }

    /// Number of frequency samples in the support.
    pub(crate) fn support_len(&self) -> usize {
        self.window.len()
    }

    /// Forward: window the spectrum, wrap it into `out` and inverse-FFT the box.
    fn analyze(&self, spec: &[Complex], out: &mut [Complex], work: &mut Work) {
        out.fill(Complex::default());
        for r in &self.runs {
            let n = r.len as usize;
            let s = &spec[r.src as usize..][..n];
            let w = &self.window[r.win as usize..][..n];
            let d = &mut out[r.dst as usize..][..n];
            for ((d, s), w) in d.iter_mut().zip(s).zip(w) {
                *d = s * w;
            }
        }
        self.fft.process(out, Direction::Inverse, work);
    }

    /// Adjoint, second half: add the windowed, unwrapped box `boxed` (already forward-FFT'd)
    /// into the part `chunk` of the spectrum that starts at linear index `offset`.
    fn accumulate(&self, boxed: &[Complex], chunk: &mut [Complex], offset: usize) {
        let end = offset + chunk.len();
        let start = self
            .runs
            .partition_point(|r| r.src as usize + self.max_run as usize <= offset);
        for r in &self.runs[start..] {
            let s0 = r.src as usize;
            if s0 >= end {
                break;
            }
            let lo = s0.max(offset);
            let hi = (s0 + r.len as usize).min(end);
            if lo >= hi {
                continue;
            }
            let skip = lo - s0;
            let n = hi - lo;
            let b = &boxed[r.dst as usize + skip..][..n];
            let w = &self.window[r.win as usize + skip..][..n];
            let d = &mut chunk[lo - offset..][..n];
            for ((d, b), w) in d.iter_mut().zip(b).zip(w) {
                *d += b * w;
            }
        }
    }
}

/// A planned wrapping transform of one grid shape: every band but the wavelet one (which
/// the drivers handle with [`WrapPlan::apply_hipass`]).
#[derive(Debug)]
pub(crate) struct WrapPlan<const D: usize> {
    pub(crate) dims: [usize; D],
    pub(crate) finest: Finest,
    pub(crate) nbscales: usize,
    pub(crate) bands: Vec<BandPlan<D>>,
    /// `φ(k_i / M_{L−2,i})` per axis in natural FFT order, for the wavelet band.
    hipass: Option<[Vec<f64>; D]>,
    /// Order in which the adjoint sums bands into the spectrum, cut in groups of [`GROUP`].
    order: Vec<usize>,
    fft: FftNd<D>,
}

impl<const D: usize> WrapPlan<D> {
    /// Plans the tiling. Fails with [`Error::EmptyWedge`] when a wedge holds no frequency
    /// sample (too many directions for the grid) and [`Error::TooLarge`] beyond 2³² samples.
    pub(crate) fn new(tiling: &Tiling<D>, transform: &'static str) -> Result<Self, Error> {
        let dims = tiling.dims;
        let total: usize = dims.iter().product();
        if total > u32::MAX as usize {
            return Err(Error::TooLarge { transform, len: total });
        }
        let regions = tiling.regions();
        let built: Vec<Result<Built<D>, Error>> = regions
            .par_iter()
            .map(|&(s, direction, region)| build_band(tiling, s, direction, region, total, transform))
            .collect();
        let mut planner = FftPlanner::new();
        let mut bands = Vec::with_capacity(built.len());
        for b in built {
            let b = b?;
            bands.push(BandPlan {
                fft: FftNd::new(b.box_dims, &mut planner),
                scale: b.scale,
                direction: b.direction,
                kind: b.kind,
                box_dims: b.box_dims,
                runs: b.runs,
                window: b.window,
                max_run: b.max_run,
            });
        }
        let hipass = (tiling.finest == Finest::Wavelets).then(|| {
            let m = tiling.m[tiling.nbscales - 2];
            std::array::from_fn(|i| {
                let n = dims[i];
                (0..n).map(|j| lowpass(j.min(n - j) as f64 / m[i])).collect()
            })
        });
        // Adjoint order: the coarsest band, then per scale the same direction tuple across
        // all faces before the next, so that each group spreads over the whole spectrum.
        let mut order = vec![0];
        let mut base = 1;
        for s in 1..tiling.nbscales {
            let n = tiling.dirs[s];
            if n == 0 {
                continue;
            }
            let per_face = n.pow(D as u32 - 1);
            for c in 0..per_face {
                for face in 0..2 * D {
                    order.push(base + face * per_face + c);
                }
            }
            base += 2 * D * per_face;
        }
        debug_assert_eq!(order.len(), bands.len());
        Ok(Self {
            dims,
            finest: tiling.finest,
            nbscales: tiling.nbscales,
            bands,
            hipass,
            order,
            fft: FftNd::new(dims, &mut planner),
        })
    }

    /// Number of grid samples.
    pub(crate) fn len(&self) -> usize {
        self.dims.iter().product()
    }

    /// Unnormalised FFT of a grid-sized buffer.
    pub(crate) fn fft(&self, data: &mut [Complex], dir: Direction, parallel: bool, work: &mut Work) {
        if parallel {
            self.fft.process_par(data, dir);
        } else {
            self.fft.process(data, dir, work);
        }
    }

    /// Forward transform of the bands from the unnormalised spectrum `spec`: `outs[b]` gets
    /// band `b`'s coefficients.
    pub(crate) fn analyze(&self, spec: &[Complex], outs: &mut [&mut [Complex]], parallel: bool, work: &mut Work) {
        assert_eq!(outs.len(), self.bands.len());
        if parallel {
            outs.par_iter_mut()
                .zip(self.bands.par_iter())
                .for_each_init(Work::default, |work, (out, band)| band.analyze(spec, out, work));
        } else {
            for (out, band) in outs.iter_mut().zip(&self.bands) {
                band.analyze(spec, out, work);
            }
        }
    }

    /// Adjoint of [`WrapPlan::analyze`], added into the unnormalised spectrum `spec`. The sum
    /// at each frequency runs over the bands in one fixed order, parallel or not.
    pub(crate) fn synthesize_add(&self, ins: &[&[Complex]], spec: &mut [Complex], parallel: bool, work: &mut Work) {
        assert_eq!(ins.len(), self.bands.len());
        if !parallel {
            let mut boxed = Vec::new();
            for &b in &self.order {
                boxed.clear();
                boxed.extend_from_slice(ins[b]);
                self.bands[b].fft.process(&mut boxed, Direction::Forward, work);
                self.bands[b].accumulate(&boxed, spec, 0);
            }
            return;
        }
        let mut bufs: Vec<Vec<Complex>> = (0..GROUP).map(|_| Vec::new()).collect();
        let chunk = spec.len().div_ceil(8 * rayon::current_num_threads()).max(4096);
        for members in self.order.chunks(GROUP) {
            members
                .par_iter()
                .zip(bufs.par_iter_mut())
                .for_each_init(Work::default, |work, (&b, buf)| {
                    buf.clear();
                    buf.extend_from_slice(ins[b]);
                    self.bands[b].fft.process(buf, Direction::Forward, work);
                });
            spec.par_chunks_mut(chunk).enumerate().for_each(|(ci, part)| {
                for (j, &b) in members.iter().enumerate() {
                    self.bands[b].accumulate(&bufs[j], part, ci * chunk);
                }
            });
        }
    }

    /// Multiplies an unnormalised spectrum by the wavelet band's window `√(1 − Φ_{L−2}²)`
    /// and by `1/N` (both normalisations of the band's round trip). Used by the forward and
    /// the adjoint alike.
    ///
    /// # Panics
    /// If the plan has no wavelet band.
    pub(crate) fn apply_hipass(&self, spec: &mut [Complex], parallel: bool) {
        let p = self.hipass.as_ref().expect("plan without a wavelet band");
        let dims = self.dims;
        let scale = 1.0 / self.len() as f64;
        let row = |(r, row): (usize, &mut [Complex])| {
            let mut q = 1.0;
            let mut rem = r;
            for i in (0..D - 1).rev() {
                q *= p[i][rem % dims[i]];
                rem /= dims[i];
            }
            if q == 0.0 {
                let f = scale as f32;
                row.iter_mut().for_each(|z| *z *= f);
            } else {
                for (z, &px) in row.iter_mut().zip(&p[D - 1]) {
                    let l = q * px;
                    *z *= ((1.0 - l * l).max(0.0).sqrt() * scale) as f32;
                }
            }
        };
        let n = dims[D - 1];
        if parallel {
            spec.par_chunks_mut(n).enumerate().for_each(row);
        } else {
            spec.chunks_mut(n).enumerate().for_each(row);
        }
    }

    /// Forward transform of one grid: `fill` writes the grid into the buffer it is given;
    /// `outs` are the band buffers in output order, the wavelet band last where there is one
    /// (its buffer doubles as the spectrum, so no grid-sized scratch is needed then).
    pub(crate) fn forward_grid(
        &self,
        fill: impl FnOnce(&mut [Complex]),
        outs: &mut [&mut [Complex]],
        parallel: bool,
        work: &mut Work,
    ) {
        let n = self.bands.len();
        let (curv, rest) = outs.split_at_mut(n);
        match rest.first_mut() {
            Some(wav) => {
                let spec: &mut [Complex] = wav;
                fill(spec);
                self.fft(spec, Direction::Forward, parallel, work);
                self.analyze(spec, curv, parallel, work);
                self.apply_hipass(spec, parallel);
                self.fft(spec, Direction::Inverse, parallel, work);
            }
            None => {
                let mut spec = vec![Complex::default(); self.len()];
                fill(&mut spec);
                self.fft(&mut spec, Direction::Forward, parallel, work);
                self.analyze(&spec, curv, parallel, work);
            }
        }
    }

    /// Inverse (adjoint) transform of one grid into `out` from the band buffers `ins`
    /// (output order, wavelet band last where there is one).
    pub(crate) fn inverse_grid(&self, ins: &[&[Complex]], out: &mut [Complex], parallel: bool, work: &mut Work) {
        let n = self.bands.len();
        match ins.get(n) {
            Some(wav) => {
                out.copy_from_slice(wav);
                self.fft(out, Direction::Forward, parallel, work);
                self.apply_hipass(out, parallel);
            }
            None => out.fill(Complex::default()),
        }
        self.synthesize_add(&ins[..n], out, parallel, work);
        self.fft(out, Direction::Inverse, parallel, work);
    }

    /// [`WrapPlan::forward_grid`], `shrink(band, coarsest)` on every band's coefficients,
    /// then [`WrapPlan::inverse_grid`], in place on `data`, with the same operations in the
    /// same order (so the same result, bit for bit), but band by band: each group of
    /// [`GROUP`] bands of the adjoint's order is analysed from the spectrum, shrunk and added
    /// back before the next, so the coefficients (about 4 grids for 3-D curvelets) are never
    /// all held; one more grid (the output spectrum, which first holds the wavelet band) and
    /// one group of band boxes are.
    pub(crate) fn shrink_project_grid(&self, data: &mut [Complex], shrink: &(dyn Fn(&mut [Complex], bool) + Sync)) {
        let mut work = Work::default();
        // The spectrum of the grid, as the forward transform takes it.
        self.fft(data, Direction::Forward, true, &mut work);
        let spec: &[Complex] = data;
        let mut out = vec![Complex::default(); self.len()];
        if self.finest == Finest::Wavelets {
            // The wavelet band: its coefficients (forward), shrunk, back into the spectrum
            // (the adjoint's first step).
            out.copy_from_slice(spec);
            self.apply_hipass(&mut out, true);
            self.fft(&mut out, Direction::Inverse, true, &mut work);
            shrink(&mut out, false);
            self.fft(&mut out, Direction::Forward, true, &mut work);
            self.apply_hipass(&mut out, true);
        }
        let mut bufs: Vec<Vec<Complex>> = (0..GROUP).map(|_| Vec::new()).collect();
        let chunk = out.len().div_ceil(8 * rayon::current_num_threads()).max(4096);
        for members in self.order.chunks(GROUP) {
            members
                .par_iter()
                .zip(bufs.par_iter_mut())
                .for_each_init(Work::default, |work, (&b, buf)| {
                    let band = &self.bands[b];
                    buf.clear();
                    buf.resize(band.len(), Complex::default());
                    band.analyze(spec, buf, work);
                    shrink(buf, band.kind == BandKind::Coarsest);
                    band.fft.process(buf, Direction::Forward, work);
                });
            out.par_chunks_mut(chunk).enumerate().for_each(|(ci, part)| {
                for (j, &b) in members.iter().enumerate() {
                    self.bands[b].accumulate(&bufs[j], part, ci * chunk);
                }
            });
        }
        drop(bufs);
        self.fft(&mut out, Direction::Inverse, true, &mut work);
        data.copy_from_slice(&out);
    }

    /// Total number of coefficients per grid, wavelet band included.
    pub(crate) fn coefficient_len(&self) -> usize {
        self.bands.iter().map(BandPlan::len).sum::<usize>()
            + if self.finest == Finest::Wavelets { self.len() } else { 0 }
    }
}

/// Computes the support, box and runs of one band.
fn build_band<const D: usize>(
    tiling: &Tiling<D>,
    scale: usize,
    direction: usize,
    region: Region<D>,
    total: usize,
    transform: &'static str,
) -> Result<Built<D>, Error> {
    let points = tiling.points(scale, &region);
    if points.is_empty() {
        return Err(Error::EmptyWedge {
            transform,
            scale,
            directions: tiling.dirs[scale],
        });
    }
    // Box: along the wedge's axis the whole extent; across it, the widest cross-section at
    // one k_a (the support at fixed k_a lies in a product of intervals, so this makes the
    // wrapping injective). The coarsest band is a centred box.
    let mut box_dims = [0usize; D];
    match region {
        Region::Coarsest => {
            for (i, d) in box_dims.iter_mut().enumerate() {
                let lo = points.iter().map(|p| p.0[i]).min().unwrap_or(0);
                let hi = points.iter().map(|p| p.0[i]).max().unwrap_or(0);
                *d = (hi - lo + 1) as usize;
            }
        }
        Region::Wedge { axis, .. } => {
            let lo_a = points.iter().map(|p| p.0[axis]).min().unwrap_or(0);
            let hi_a = points.iter().map(|p| p.0[axis]).max().unwrap_or(0);
            box_dims[axis] = (hi_a - lo_a + 1) as usize;
            let rows = box_dims[axis];
            for (b, d) in box_dims.iter_mut().enumerate().filter(|&(b, _)| b != axis) {
                let mut ext = vec![(i64::MAX, i64::MIN); rows];
                for (k, _) in &points {
                    let e = &mut ext[(k[axis] - lo_a) as usize];
                    e.0 = e.0.min(k[b]);
                    e.1 = e.1.max(k[b]);
                }
                *d = ext
                    .iter()
                    .filter(|e| e.0 <= e.1)
                    .map(|e| (e.1 - e.0 + 1) as usize)
                    .max()
                    .unwrap_or(1);
            }
        }
    }
    let box_dims = box_dims.map(fft_size);
    let box_len: usize = box_dims.iter().product();
    if box_len > u32::MAX as usize {
        return Err(Error::TooLarge {
            transform,
            len: box_len,
        });
    }
    // Linear grid and box offsets of every k_i the tiling reaches, per axis.
    let offsets = |dims: &[usize; D]| -> [Vec<usize>; D] {
        let st = strides(dims);
        std::array::from_fn(|i| {
            let r = tiling.reach[i];
            (-r..=r)
                .map(|k| k.rem_euclid(dims[i] as i64) as usize * st[i])
                .collect()
        })
    };
    let (go, bo) = (offsets(&tiling.dims), offsets(&box_dims));
    let at =
        |o: &[Vec<usize>; D], k: &[i64; D]| -> usize { (0..D).map(|i| o[i][(k[i] + tiling.reach[i]) as usize]).sum() };
    let scale_w = 1.0 / ((total as f64) * (box_len as f64)).sqrt();
    let mut runs: Vec<Run> = Vec::new();
    let mut window = Vec::with_capacity(points.len());
    let mut prev: Option<([i64; D], usize, usize)> = None;
    for (k, w) in &points {
        let (src, dst) = (at(&go, k), at(&bo, k));
        let extends = prev.is_some_and(|(pk, ps, pd)| {
            (0..D - 1).all(|i| pk[i] == k[i]) && pk[D - 1] + 1 == k[D - 1] && ps + 1 == src && pd + 1 == dst
        });
        if extends {
            runs.last_mut().expect("a run is open").len += 1;
        } else {
            runs.push(Run {
                src: src as u32,
                dst: dst as u32,
                len: 1,
                win: window.len() as u32,
            });
        }
        window.push((w * scale_w) as f32);
        prev = Some((*k, src, dst));
    }
    // Sort runs by spectrum position (the adjoint finds its runs by binary search) and lay
    // the windows out in that order.
    runs.sort_by_key(|r| (r.src, r.dst));
    let mut sorted = Vec::with_capacity(window.len());
    for r in &mut runs {
        let start = sorted.len() as u32;
        sorted.extend_from_slice(&window[r.win as usize..][..r.len as usize]);
        r.win = start;
    }
    let max_run = runs.iter().map(|r| r.len).max().unwrap_or(0);
    let kind = match region {
        Region::Coarsest => BandKind::Coarsest,
        Region::Wedge { axis, negative, dirs } => BandKind::Wedge {
            face_axis: axis,
            face_negative: negative,
            center: tiling.center(scale, axis, negative, &dirs),
        },
    };
    Ok(Built {
        scale,
        direction,
        kind,
        box_dims,
        runs,
        window: sorted,
        max_run,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fft_sizes_are_seven_smooth() {
        assert_eq!(fft_size(1), 1);
        assert_eq!(fft_size(11), 12);
        assert_eq!(fft_size(131), 135);
        assert_eq!(fft_size(49), 49);
    }
}
