//! The separable 3-D orthonormal DWT over `(t, y, x)` with periodised borders (Mallat's
//! pyramid: each level splits the current approximation into 8 octants), the transform of
//! Gilles et al. 2018 (doi:10.1016/j.imavis.2018.01.004) that the paper uses for its
//! wavelet decomposition.
//!
//! Bands, in order: the coarsest approximation (`scale 0`), then for level `L, L − 1, …, 1`
//! (`scale 1, …, L`) the 7 detail octants, `direction` = bit 0 high-pass along x, bit 1
//! along y, bit 2 along t. Each band's data is its `t × h × w` block, row-major. With
//! PyWavelets' `wavedecn(x, w, mode="periodization", level=L)` the octant with direction
//! bits `(t, y, x)` is its key of letters `a`/`d` in axis order, e.g. `dad` for t- and
//! x-high-pass.
//!
//! Sizes: every axis is zero-padded at its end to a multiple of `2^L` and the inverse crops
//! the padding off. Zero padding is an isometry and its adjoint is the crop, so the plan is
//! still a Parseval frame with perfect reconstruction (`inverse ∘ forward = id`,
//! `‖forward(x)‖ = ‖x‖`), redundant by the padding (none when every axis divides by `2^L`,
//! in which case it is orthonormal).

use ndarray::{ArrayView3, ArrayViewMut3, Axis};
use rayon::prelude::*;

use super::filters::{FilterPair, Wavelet};
use super::frame::{analysis_level_split, synthesis_level_merge, FrameScratch, RowSource};
use super::kernels::{analysis_lines, synthesis_lines};
use super::slots::{along_slots, padded_len, with_contiguous, ScratchPool};
use crate::core::Complex;
use crate::decompose::error::{Error, Result};
use crate::decompose::{Band, Coefficients, Transform};

/// Parameters of [`Wavelet3d`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Wavelet3dParams {
    /// The wavelet. Default `db6`, the authors' choice (issue 5).
    pub wavelet: Wavelet,
    /// The largest number of levels `L` (≥ 1). The plan uses `min(levels, max level of the
    /// shortest axis)` (PyWavelets' `dwt_max_level`), so short volumes get fewer levels;
    /// [`Wavelet3d::levels`] says how many. Default 3 (issue 5).
    pub levels: usize,
}

impl Default for Wavelet3dParams {
    fn default() -> Self {
        Wavelet3dParams {
            wavelet: Wavelet::Db6,
            levels: 3,
        }
    }
}

/// A planned 3-D DWT for one volume shape.
#[derive(Debug, Clone)]
pub struct Wavelet3d {
    shape: (usize, usize, usize),
    padded: (usize, usize, usize),
    wavelet: Wavelet,
    levels: usize,
    fp: FilterPair,
    /// The approximations of intermediate levels, kept between calls (at most 1/7 of a
    /// volume: 1/8 + 1/64 + …).
    pool: ScratchPool,
}

impl Wavelet3d {
    /// Plans the transform of `T × H × W` volumes.
    ///
    /// # Errors
    /// [`Error::EmptyVolume`], [`Error::BadParameter`] for `levels = 0`, and
    /// [`Error::TooShort`] when the shortest axis cannot take one level.
    pub fn new(shape: (usize, usize, usize), params: &Wavelet3dParams) -> Result<Self> {
        let (t, h, w) = shape;
        if t == 0 || h == 0 || w == 0 {
            return Err(Error::EmptyVolume { t, h, w });
        }
        if params.levels == 0 {
            return Err(Error::BadParameter {
                name: "levels",
                value: "0".into(),
                reason: "needs at least 1 level",
            });
        }
        let wv = params.wavelet;
        let levels = wv.capped_levels(
            params.levels,
            &[("time", t), ("row", h), ("column", w)],
            "wavelet3d",
            "; use a shorter wavelet (--wavelet haar|db2) or wavelet2d1d, which can skip the time axis",
        )?;
        Ok(Wavelet3d {
            shape,
            padded: (padded_len(t, levels), padded_len(h, levels), padded_len(w, levels)),
            wavelet: wv,
            levels,
            fp: FilterPair::new(wv),
            pool: ScratchPool::default(),
        })
    }

    /// The number of levels in use.
    pub fn levels(&self) -> usize {
        self.levels
    }

    /// The padded shape the transform works on (each axis rounded up to a multiple of
    /// `2^levels`).
    pub fn padded_shape(&self) -> (usize, usize, usize) {
        self.padded
    }

    /// Dimensions of the bands of level `l` (1 = finest).
    fn level_dims(&self, l: usize) -> (usize, usize, usize) {
        let (t, h, w) = self.padded;
        (t >> l, h >> l, w >> l)
    }

    /// Index in `Coefficients::bands` of the detail band of level `l`, direction `d` (1..8).
    fn band_index(&self, l: usize, d: usize) -> usize {
        1 + (self.levels - l) * 7 + (d - 1)
    }
}

impl Transform for Wavelet3d {
    fn shape(&self) -> (usize, usize, usize) {
        self.shape
    }

    fn new_coefficients(&self) -> Coefficients {
        let (t, h, w) = self.level_dims(self.levels);
        let mut bands = vec![Band {
            coarsest: true,
            scale: 0,
            direction: 0,
            data: vec![Complex::default(); t * h * w],
        }];
        for l in (1..=self.levels).rev() {
            let (t, h, w) = self.level_dims(l);
            for d in 1..8 {
                bands.push(Band {
                    coarsest: false,
                    scale: self.levels - l + 1,
                    direction: d,
                    data: vec![Complex::default(); t * h * w],
                });
            }
        }
        Coefficients { bands }
    }

    fn forward(&self, x: ArrayView3<'_, Complex>, out: &mut Coefficients) {
        assert_eq!(x.dim(), self.shape, "wavelet3d: volume shape differs from the plan");
        assert_eq!(out.bands.len(), 1 + 7 * self.levels, "wavelet3d: foreign coefficients");
        let fp = &self.fp;
        // The approximation of the previous level (level 0 is `x` itself).
        let mut prev: Vec<Complex> = Vec::new();
        for l in 1..=self.levels {
            let (ti, hi, wi) = self.level_dims(l - 1);
            let (to, ho, wo) = (ti / 2, hi / 2, wi / 2);
            let plane = ho * wo;
            let (bands_head, rest) = out.bands.split_at_mut(1);
            let mut next = if l == self.levels {
                Vec::new()
            } else {
                self.pool.take(to * plane)
            };
            let approx: &mut [Complex] = if l == self.levels {
                &mut bands_head[0].data
            } else {
                &mut next
            };
            // `rest` holds the detail bands; shift indices by one.
            let mut shifted = DetailsView { bands: rest };
            let dests = shifted.dests(self, l, approx);
            assert!(
                dests.iter().all(|d| d.len() == to * plane),
                "wavelet3d: foreign coefficients"
            );
            let [d0, d1, d2, d3, d4, d5, d6, d7] = dests;
            let pairs = [(d0, d4), (d1, d5), (d2, d6), (d3, d7)];

            // Pass 1: the 2-D level of every frame (slot), its quadrants into the slot planes.
            let mut slot_planes: Vec<Vec<&mut [Complex]>> = (0..ti).map(|_| Vec::with_capacity(4)).collect();
            let mut groups: Vec<Vec<&mut [Complex]>> = Vec::with_capacity(4);
            for (lo, hi) in pairs {
                for (t, p) in lo.chunks_mut(plane).chain(hi.chunks_mut(plane)).enumerate() {
                    slot_planes[t].push(p);
                }
            }
            let input_t = if l == 1 { self.shape.0 } else { ti };
            let (h_in, w_in) = (self.shape.1, self.shape.2);
            let prev_ref = &prev;
            let x_ref = &x;
            slot_planes
                .par_iter_mut()
                .enumerate()
                .for_each_init(FrameScratch::default, |s, (t, quads)| {
                    let [q0, q1, q2, q3] = &mut quads[..] else {
                        unreachable!("four quadrants per slot")
                    };
                    let quads = [&mut **q0, &mut **q1, &mut **q2, &mut **q3];
                    if t >= input_t {
                        quads.into_iter().for_each(|q| q.fill(Complex::default()));
                    } else if l == 1 {
                        // The caller's frame, read in place or zero-padded to hi × wi.
                        let plane = x_ref.index_axis(Axis(0), t);
                        match plane.to_slice().filter(|_| (h_in, w_in) == (hi, wi)) {
                            Some(f) => analysis_level_split(fp, hi, wi, RowSource::Frame(f), s, quads),
                            None => {
                                let load = |r: usize, row: &mut [Complex]| {
                                    if r < h_in {
                                        let src = plane.row(r);
                                        match src.as_slice() {
                                            Some(v) => row[..w_in].copy_from_slice(v),
                                            None => row.iter_mut().zip(src.iter()).for_each(|(d, &v)| *d = v),
                                        }
                                        row[w_in..].fill(Complex::default());
                                    } else {
                                        row.fill(Complex::default());
                                    }
                                };
                                analysis_level_split(fp, hi, wi, RowSource::Load(&load), s, quads);
                            }
                        }
                    } else {
                        let frame = &prev_ref[t * hi * wi..(t + 1) * hi * wi];
                        analysis_level_split(fp, hi, wi, RowSource::Frame(frame), s, quads);
                    }
                });
            // Pass 2: along t, in place over each quadrant's slots.
            for _ in 0..4 {
                groups.push(Vec::with_capacity(ti));
            }
            for planes in slot_planes {
                for (q, p) in planes.into_iter().enumerate() {
                    groups[q].push(p);
                }
            }
            along_slots(
                groups.into_iter().map(|g| (g, wo, ti)).collect(),
                |buf, out, n, lanes, _| {
                    let (lo, hi) = out.split_at_mut(n / 2 * lanes);
                    analysis_lines(fp, buf, lanes, n, lanes, lo, hi, lanes);
                    true
                },
            );
            self.pool.give(std::mem::replace(&mut prev, next));
        }
    }

    fn inverse(&self, c: &Coefficients, out: ArrayViewMut3<'_, Complex>) {
        assert_eq!(out.dim(), self.shape, "wavelet3d: output shape differs from the plan");
        assert_eq!(c.bands.len(), 1 + 7 * self.levels, "wavelet3d: foreign coefficients");
        let fp = &self.fp;
        let (t_out, h_out, w_out) = self.shape;
        with_contiguous(out, |out| {
            // The approximation of the current level, starting with the coarsest band.
            let mut approx: Vec<Complex> = Vec::new();
            for l in (1..=self.levels).rev() {
                let (to, ho, wo) = self.level_dims(l);
                let (ti, hi, wi) = self.level_dims(l - 1);
                let plane = ho * wo;
                let coarse: &[Complex] = if l == self.levels { &c.bands[0].data } else { &approx };
                let mut srcs: [&[Complex]; 8] = [coarse; 8];
                for (d, s) in srcs.iter_mut().enumerate().skip(1) {
                    *s = &c.bands[self.band_index(l, d)].data;
                }
                assert!(
                    srcs.iter().all(|s| s.len() == to * plane),
                    "wavelet3d: foreign coefficients"
                );
                // Output slots: the next approximation, or the caller's frames (cropped) and
                // a few padding frames.
                let (fh, fw) = if l == 1 { (h_out, w_out) } else { (hi, wi) };
                let mut next = if l == 1 {
                    Vec::new()
                } else {
                    self.pool.take(ti * hi * wi)
                };
                let extra_frames = if l == 1 { ti - t_out } else { 0 };
                let mut extra = vec![Complex::default(); extra_frames * fh * fw];
                let keep = if l == 1 { t_out } else { ti };
                {
                    let target: &mut [Complex] = if l == 1 { &mut *out } else { &mut next };
                    let mut slots: Vec<&mut [Complex]> = target.chunks_mut(fh * fw).collect();
                    slots.extend(extra.chunks_mut(fh * fw));
                    // Pass A: the 2-D synthesis of every slot from its four quadrants.
                    slots
                        .par_iter_mut()
                        .enumerate()
                        .for_each_init(FrameScratch::default, |s, (slot, dst)| {
                            let (tb, k) = (slot / to, slot % to);
                            let quads: [&[Complex]; 4] =
                                std::array::from_fn(|q| &srcs[q + 4 * tb][k * plane..(k + 1) * plane]);
                            synthesis_level_merge(fp, hi, wi, quads, s, dst, (fh, fw));
                        });
                    // Pass B: along t, in place; the padding frames are dropped.
                    along_slots(vec![(slots, fw, keep)], |buf, out, n, lanes, _| {
                        let (lo, hi) = buf.split_at(n / 2 * lanes);
                        synthesis_lines(fp, lo, hi, lanes, n, lanes, out, lanes);
                        true
                    });
                }
                self.pool.give(std::mem::replace(&mut approx, next));
            }
        });
    }

    fn name(&self) -> String {
        let (t, h, w) = self.padded;
        let pad = if self.padded == self.shape {
            String::new()
        } else {
            format!(", zero-padded to {t}×{h}×{w}")
        };
        format!(
            "wavelet3d {}, {} level{}{pad}",
            self.wavelet,
            self.levels,
            if self.levels == 1 { "" } else { "s" }
        )
    }
}

/// The detail bands (every band but the coarsest), indexed like `Coefficients::bands`.
struct DetailsView<'a> {
    bands: &'a mut [Band],
}

impl<'a> DetailsView<'a> {
    fn dests<'b>(&'b mut self, plan: &Wavelet3d, l: usize, approx: &'b mut [Complex]) -> [&'b mut [Complex]; 8] {
        let mut idx = [0usize; 7];
        for (d, slot) in idx.iter_mut().enumerate() {
            *slot = plan.band_index(l, d + 1) - 1;
        }
        let details = self.bands.get_disjoint_mut(idx).expect("distinct band indices");
        let [d1, d2, d3, d4, d5, d6, d7] = details.map(|b| b.data.as_mut_slice());
        [approx, d1, d2, d3, d4, d5, d6, d7]
    }
}
