//! The 2-D periodised DWT of one frame, in place, in Mallat's layout.
//!
//! One level on the `h × w` block at the top-left of a buffer with row stride `stride`
//! leaves the approximation (low-pass along x and y) in the top-left quarter, the x-detail
//! (high-pass along x) top-right, the y-detail bottom-left and the diagonal detail
//! bottom-right. Quadrant numbers: bit 0 = high-pass along x, bit 1 = high-pass along y.

use super::filters::FilterPair;
use super::kernels::{analysis_lines, analysis_row, as_f32, as_f32_mut, synthesis_lines, synthesis_row, RowScratch};
use crate::core::Complex;

/// Per-thread work buffers of the frame transforms.
#[derive(Debug, Default)]
pub(crate) struct FrameScratch {
    /// The frame being transformed (callers load it and read it back).
    pub frame: Vec<Complex>,
    tmp: Vec<Complex>,
    row: RowScratch,
}

impl FrameScratch {
    /// Makes `frame` hold `len` zeros.
    pub fn zeroed_frame(&mut self, len: usize) -> &mut [Complex] {
        self.frame.clear();
        self.frame.resize(len, Complex::default());
        &mut self.frame
    }
}

/// One analysis level on the `h × w` block (both even) of `s.frame` (row stride `stride`).
pub(crate) fn analysis_level(fp: &FilterPair, s: &mut FrameScratch, h: usize, w: usize, stride: usize) {
    let FrameScratch { frame, tmp, row } = s;
    tmp.resize(h * w, Complex::default());
    // Along x, row by row: [lo | hi] into tmp (contiguous h × w).
    for r in 0..h {
        let src = &frame[r * stride..r * stride + w];
        let (lo, hi) = tmp[r * w..(r + 1) * w].split_at_mut(w / 2);
        analysis_row(fp, src, lo, hi, row);
    }
    // Along y: the rows of tmp are the lines, every float of a row is a lane.
    let (top, bottom) = frame.split_at_mut(h / 2 * stride);
    analysis_lines(
        fp,
        as_f32(&tmp[..h * w]),
        2 * w,
        h,
        2 * w,
        as_f32_mut(top),
        as_f32_mut(bottom),
        2 * stride,
    );
}

/// One synthesis level, the inverse of [`analysis_level`].
pub(crate) fn synthesis_level(fp: &FilterPair, s: &mut FrameScratch, h: usize, w: usize, stride: usize) {
    let FrameScratch { frame, tmp, row } = s;
    tmp.resize(h * w, Complex::default());
    {
        let (top, bottom) = frame.split_at(h / 2 * stride);
        synthesis_lines(
            fp,
            as_f32(top),
            as_f32(bottom),
            2 * stride,
            h,
            2 * w,
            as_f32_mut(&mut tmp[..h * w]),
            2 * w,
        );
    }
    for r in 0..h {
        let (lo, hi) = tmp[r * w..(r + 1) * w].split_at(w / 2);
        synthesis_row(fp, lo, hi, &mut frame[r * stride..r * stride + w], row);
    }
}

/// `levels` analysis levels on the whole `h × w` frame (dimensions divisible by
/// `2^levels`).
pub(crate) fn analysis_multilevel(fp: &FilterPair, s: &mut FrameScratch, h: usize, w: usize, levels: usize) {
    for l in 0..levels {
        analysis_level(fp, s, h >> l, w >> l, w);
    }
}

/// The inverse of [`analysis_multilevel`].
pub(crate) fn synthesis_multilevel(fp: &FilterPair, s: &mut FrameScratch, h: usize, w: usize, levels: usize) {
    for l in (0..levels).rev() {
        synthesis_level(fp, s, h >> l, w >> l, w);
    }
}

/// Copies the `bh × bw` block at `(r0, c0)` of a frame with row stride `stride` into `dst`
/// (contiguous).
pub(crate) fn copy_block_out(
    src: &[Complex],
    stride: usize,
    r0: usize,
    c0: usize,
    bh: usize,
    bw: usize,
    dst: &mut [Complex],
) {
    for r in 0..bh {
        let s = (r0 + r) * stride + c0;
        dst[r * bw..(r + 1) * bw].copy_from_slice(&src[s..s + bw]);
    }
}

/// Copies contiguous `src` (`bh × bw`) into the block at `(r0, c0)` of a frame with row
/// stride `stride`.
pub(crate) fn copy_block_in(
    src: &[Complex],
    dst: &mut [Complex],
    stride: usize,
    r0: usize,
    c0: usize,
    bh: usize,
    bw: usize,
) {
    for r in 0..bh {
        let d = (r0 + r) * stride + c0;
        dst[d..d + bw].copy_from_slice(&src[r * bw..(r + 1) * bw]);
    }
}

/// Where [`analysis_level_split`] reads its rows.
pub(crate) enum RowSource<'a> {
    /// A contiguous `h × w` frame, read in place.
    Frame(&'a [Complex]),
    /// A function writing row `r` into the buffer it is given (zero padding, strided input).
    Load(&'a (dyn Fn(usize, &mut [Complex]) + Sync)),
}

/// One analysis level of an `h × w` frame read from `rows`, written straight into the four
/// quadrant planes (`h/2 × w/2` each, contiguous; numbering as above): no frame-sized copy
/// on either side.
pub(crate) fn analysis_level_split(
    fp: &FilterPair,
    h: usize,
    w: usize,
    rows: RowSource<'_>,
    s: &mut FrameScratch,
    quads: [&mut [Complex]; 4],
) {
    let FrameScratch { frame, tmp, row } = s;
    tmp.resize(h * w, Complex::default());
    frame.resize(w, Complex::default());
    for r in 0..h {
        let src: &[Complex] = match rows {
            RowSource::Frame(f) => &f[r * w..(r + 1) * w],
            RowSource::Load(load) => {
                load(r, &mut frame[..w]);
                &frame[..w]
            }
        };
        let (lo, hi) = tmp[r * w..(r + 1) * w].split_at_mut(w / 2);
        analysis_row(fp, src, lo, hi, row);
    }
    let t = as_f32(&tmp[..h * w]);
    let [q0, q1, q2, q3] = quads;
    // Left half of every row (x low-pass) gives quadrants 0 and 2, the right half 1 and 3.
    analysis_lines(fp, t, 2 * w, h, w, as_f32_mut(q0), as_f32_mut(q2), w);
    analysis_lines(fp, &t[w..], 2 * w, h, w, as_f32_mut(q1), as_f32_mut(q3), w);
}

/// One synthesis level from four quadrant planes, the inverse of [`analysis_level_split`],
/// into the contiguous `fh × fw` frame `dst` (the top-left corner of the result: `fh < h`
/// or `fw < w` crops).
pub(crate) fn synthesis_level_merge(
    fp: &FilterPair,
    h: usize,
    w: usize,
    quads: [&[Complex]; 4],
    s: &mut FrameScratch,
    dst: &mut [Complex],
    (fh, fw): (usize, usize),
) {
    let FrameScratch { frame, tmp, row } = s;
    tmp.resize(h * w, Complex::default());
    frame.resize(w, Complex::default());
    let [q0, q1, q2, q3] = quads;
    {
        let t = as_f32_mut(&mut tmp[..h * w]);
        synthesis_lines(fp, as_f32(q0), as_f32(q2), w, h, w, t, 2 * w);
        synthesis_lines(fp, as_f32(q1), as_f32(q3), w, h, w, &mut t[w..], 2 * w);
    }
    for r in 0..fh {
        let (lo, hi) = tmp[r * w..(r + 1) * w].split_at(w / 2);
        let out = &mut dst[r * fw..(r + 1) * fw];
        if fw == w {
            synthesis_row(fp, lo, hi, out, row);
        } else {
            synthesis_row(fp, lo, hi, &mut frame[..w], row);
            out.copy_from_slice(&frame[..fw]);
        }
    }
}
