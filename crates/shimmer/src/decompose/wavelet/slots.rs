//! Helpers shared by the volume transforms: passes along time over "slots" (one plane per
//! time sample, possibly spread over several bands), loading frames with zero padding, and
//! writing a cropped result into the caller's volume.

use std::sync::Mutex;

use ndarray::{ArrayView3, ArrayViewMut3, Axis};
use rayon::prelude::*;

use super::kernels::{as_f32, as_f32_mut};
use crate::core::Complex;

/// Columns per task of a pass along time: 128 complex samples are 1 KiB per line, so the
/// gathered block of a 128-frame volume is 128 KiB and stays in L2.
const BLOCK: usize = 128;

/// Runs `op` along the slot axis of every group of planes.
///
/// Each group is a list of `n` planes of `width`-sample rows (all planes of a group have the
/// same size), in slot order. For every row and block of columns, the `n` segments are
/// gathered into a line-major buffer of `n` lines of `lanes = 2 · block` floats; `op(buf,
/// out, n, lanes, scratch)` transforms it, leaving the result in `out` (returning `true`) or
/// in `buf` (returning `false`), and the first `keep` lines of the result are written back.
/// Tasks run in parallel; each writes only its own segments, so the result does not depend
/// on the number of threads.
pub(crate) fn along_slots<F>(groups: Vec<(Vec<&mut [Complex]>, usize, usize)>, op: F)
where
    F: Fn(&mut [f32], &mut [f32], usize, usize, &mut Vec<f32>) -> bool + Sync,
{
    // (segments in slot order, lines to write back)
    let mut tasks: Vec<(Vec<&mut [Complex]>, usize)> = Vec::new();
    for (planes, width, keep) in groups {
        let n = planes.len();
        if n == 0 || width == 0 {
            continue;
        }
        let per_plane = planes[0].len() / width * width.div_ceil(BLOCK);
        let first = tasks.len();
        tasks.extend((0..per_plane).map(|_| (Vec::with_capacity(n), keep)));
        for plane in planes {
            for (i, seg) in plane
                .chunks_mut(width)
                .flat_map(|row| row.chunks_mut(BLOCK))
                .enumerate()
            {
                tasks[first + i].0.push(seg);
            }
        }
    }
    tasks.into_par_iter().for_each_init(
        || (Vec::new(), Vec::new(), Vec::new()),
        |(buf, out, scratch): &mut (Vec<f32>, Vec<f32>, Vec<f32>), (mut segs, keep)| {
            let n = segs.len();
            let lanes = 2 * segs[0].len();
            buf.resize(n * lanes, 0.0);
            out.resize(n * lanes, 0.0);
            for (i, seg) in segs.iter().enumerate() {
                buf[i * lanes..(i + 1) * lanes].copy_from_slice(as_f32(seg));
            }
            let result = if op(buf, out, n, lanes, scratch) { &*out } else { &*buf };
            for (i, seg) in segs.iter_mut().enumerate().take(keep) {
                as_f32_mut(seg).copy_from_slice(&result[i * lanes..(i + 1) * lanes]);
            }
        },
    );
}

/// Loads frame `t` of `x` into the top-left corner of `frame` (row stride `stride`, already
/// zeroed): the zero padding of the transforms.
pub(crate) fn load_frame(x: &ArrayView3<'_, Complex>, t: usize, frame: &mut [Complex], stride: usize) {
    let plane = x.index_axis(Axis(0), t);
    for (r, row) in plane.rows().into_iter().enumerate() {
        let dst = &mut frame[r * stride..r * stride + row.len()];
        match row.as_slice() {
            Some(s) => dst.copy_from_slice(s),
            None => dst.iter_mut().zip(row.iter()).for_each(|(d, &v)| *d = v),
        }
    }
}

/// Runs `f` on a contiguous `T × H × W` buffer that ends up in `out`: `out`'s own memory
/// when it is in standard layout, a temporary copied into it otherwise.
pub(crate) fn with_contiguous(mut out: ArrayViewMut3<'_, Complex>, f: impl FnOnce(&mut [Complex])) {
    if let Some(s) = out.as_slice_mut() {
        f(s);
        return;
    }
    let mut tmp = ndarray::Array3::<Complex>::zeros(out.dim());
    f(tmp.as_slice_mut().expect("a new array is contiguous"));
    out.assign(&tmp);
}

/// `n` rounded up to a multiple of `2^levels`.
pub(crate) fn padded_len(n: usize, levels: usize) -> usize {
    n.div_ceil(1 << levels) << levels
}

/// Work buffers kept by a plan between calls (the approximations of intermediate levels):
/// reusing them saves the kernel zeroing fresh pages on every transform. A call takes what
/// it needs and gives it back; concurrent calls on one plan just allocate more.
#[derive(Debug, Default)]
pub(crate) struct ScratchPool(Mutex<Vec<Vec<Complex>>>);

impl Clone for ScratchPool {
    fn clone(&self) -> Self {
        ScratchPool::default()
    }
}

impl ScratchPool {
    /// A buffer of `len` samples (contents unspecified: the caller overwrites all of it).
    pub fn take(&self, len: usize) -> Vec<Complex> {
        let mut pool = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let mut v = match pool.iter().position(|b| b.capacity() >= len) {
            Some(i) => pool.swap_remove(i),
            None => Vec::with_capacity(len),
        };
        drop(pool);
        v.resize(len, Complex::default());
        v
    }

    /// Returns a buffer for later calls.
    pub fn give(&self, v: Vec<Complex>) {
        if v.capacity() > 0 {
            self.0.lock().unwrap_or_else(|e| e.into_inner()).push(v);
        }
    }
}
