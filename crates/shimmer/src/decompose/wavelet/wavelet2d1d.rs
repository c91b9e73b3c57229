//! The tensor product of a 2-D DWT in space and a 1-D DWT in time, each with its own number
//! of levels: the layout that the paper proposes as future work (Ferrante, Gilles,
//! Parameswaran, Conclusion: "a two-dimensional wavelet transform over the spatial
//! information and a one-dimensional transformation over the temporal information"), so
//! that a short sequence keeps its spatial scales.
//!
//! Every frame gets a full 2-D Mallat pyramid of `Ls` levels; then every spatial
//! coefficient's time series gets a full 1-D pyramid of `Lt` levels (`Lt = 0` leaves time
//! alone). Both are orthonormal and periodised, so their tensor product is too.
//!
//! Bands: every pair (temporal band, spatial band). Temporal bands in order: approximation,
//! details of level `Lt, …, 1`; spatial bands: approximation, then for level `Ls, …, 1` the
//! x-, y- and diagonal details. The band list runs over temporal bands, then spatial bands
//! within each; the coarsest band is (temporal approximation, spatial approximation).
//! `scale` is the spatial scale (0 for the spatial approximation, `Ls − l + 1` for level
//! `l`), `direction` is `4 × temporal band index + spatial orientation` (0 approximation,
//! 1 x, 2 y, 3 diagonal). Each band's data is its `t × h × w` block, row-major.
//!
//! Sizes: the frame axes are zero-padded to multiples of `2^Ls` and time to a multiple of
//! `2^Lt`, and the inverse crops the padding off, which keeps a Parseval frame with perfect
//! reconstruction (see [`super::wavelet3d`]).

use ndarray::{ArrayView3, ArrayViewMut3};
use rayon::prelude::*;

use super::filters::{FilterPair, Wavelet};
use super::frame::{analysis_multilevel, copy_block_in, copy_block_out, synthesis_multilevel, FrameScratch};
use super::kernels::{analysis_lines_multilevel, synthesis_lines_multilevel};
use super::slots::{along_slots, load_frame, padded_len, with_contiguous};
use crate::core::Complex;
use crate::decompose::error::{Error, Result};
use crate::decompose::{Band, Coefficients, Transform};

/// Parameters of [`Wavelet2d1d`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Wavelet2d1dParams {
    /// The wavelet, for both space and time. Default `db6` (the authors' choice).
    pub wavelet: Wavelet,
    /// The largest number of spatial levels `Ls` (≥ 1); the plan uses
    /// `min(Ls, max level of min(H, W))`. Default 3, as for wavelet3d.
    pub spatial_levels: usize,
    /// The largest number of temporal levels `Lt` (≥ 0); the plan uses
    /// `min(Lt, max level of T)`, which is 0 (time untouched) for sequences shorter than
    /// `2(L − 1)` frames. Default 3.
    pub temporal_levels: usize,
}

impl Default for Wavelet2d1dParams {
    fn default() -> Self {
        Wavelet2d1dParams {
            wavelet: Wavelet::Db6,
            spatial_levels: 3,
            temporal_levels: 3,
        }
    }
}

/// One temporal band: first slot, number of slots.
#[derive(Debug, Clone, Copy)]
struct TBand {
    offset: usize,
    len: usize,
}

/// One spatial band: its block in the frame's Mallat layout, scale and orientation.
#[derive(Debug, Clone, Copy)]
struct SBand {
    r0: usize,
    c0: usize,
    h: usize,
    w: usize,
    scale: usize,
    orientation: usize,
}

/// A planned 2-D (space) ⊗ 1-D (time) DWT for one volume shape.
#[derive(Debug, Clone)]
pub struct Wavelet2d1d {
    shape: (usize, usize, usize),
    padded: (usize, usize, usize),
    wavelet: Wavelet,
    spatial_levels: usize,
    temporal_levels: usize,
    fp: FilterPair,
    tbands: Vec<TBand>,
    sbands: Vec<SBand>,
}

impl Wavelet2d1d {
    /// Plans the transform of `T × H × W` volumes.
    ///
    /// # Errors
    /// [`Error::EmptyVolume`], [`Error::BadParameter`] for `spatial_levels = 0`, and
    /// [`Error::TooShort`] when a frame axis cannot take one spatial level.
    pub fn new(shape: (usize, usize, usize), params: &Wavelet2d1dParams) -> Result<Self> {
        let (t, h, w) = shape;
        if t == 0 || h == 0 || w == 0 {
            return Err(Error::EmptyVolume { t, h, w });
        }
        if params.spatial_levels == 0 {
            return Err(Error::BadParameter {
                name: "levels",
                value: "0".into(),
                reason: "wavelet2d1d needs at least 1 spatial level",
            });
        }
        let wv = params.wavelet;
        let ls = wv.capped_levels(
            params.spatial_levels,
            &[("row", h), ("column", w)],
            "wavelet2d1d",
            "; use a shorter wavelet (--wavelet haar|db2)",
        )?;
        let lt = params.temporal_levels.min(wv.max_level(t));
        let padded = (padded_len(t, lt), padded_len(h, ls), padded_len(w, ls));
        let (tp, hp, wp) = padded;
        let mut tbands = vec![TBand {
            offset: 0,
            len: tp >> lt,
        }];
        for l in (1..=lt).rev() {
            tbands.push(TBand {
                offset: tp >> l,
                len: tp >> l,
            });
        }
        let mut sbands = vec![SBand {
            r0: 0,
            c0: 0,
            h: hp >> ls,
            w: wp >> ls,
            scale: 0,
            orientation: 0,
        }];
        for l in (1..=ls).rev() {
            let (bh, bw) = (hp >> l, wp >> l);
            for q in 1..4 {
                sbands.push(SBand {
                    r0: (q >> 1) * bh,
                    c0: (q & 1) * bw,
                    h: bh,
                    w: bw,
                    scale: ls - l + 1,
                    orientation: q,
                });
            }
        }
        Ok(Wavelet2d1d {
            shape,
            padded,
            wavelet: wv,
            spatial_levels: ls,
            temporal_levels: lt,
            fp: FilterPair::new(wv),
            tbands,
            sbands,
        })
    }

    /// The numbers of spatial and temporal levels in use.
    pub fn levels(&self) -> (usize, usize) {
        (self.spatial_levels, self.temporal_levels)
    }

    /// The padded shape the transform works on.
    pub fn padded_shape(&self) -> (usize, usize, usize) {
        self.padded
    }

    /// For each slot (padded time index), its temporal band and the plane within it.
    fn slot_map(&self) -> Vec<(usize, usize)> {
        let mut map = vec![(0, 0); self.padded.0];
        for (ti, tb) in self.tbands.iter().enumerate() {
            for k in 0..tb.len {
                map[tb.offset + k] = (ti, k);
            }
        }
        map
    }
}

impl Transform for Wavelet2d1d {
    fn shape(&self) -> (usize, usize, usize) {
        self.shape
    }

    fn new_coefficients(&self) -> Coefficients {
        let mut bands = Vec::with_capacity(self.tbands.len() * self.sbands.len());
        for (ti, tb) in self.tbands.iter().enumerate() {
            for sb in &self.sbands {
                bands.push(Band {
                    coarsest: ti == 0 && sb.scale == 0,
                    scale: sb.scale,
                    direction: 4 * ti + sb.orientation,
                    data: vec![Complex::default(); tb.len * sb.h * sb.w],
                });
            }
        }
        Coefficients { bands }
    }

    fn forward(&self, x: ArrayView3<'_, Complex>, out: &mut Coefficients) {
        assert_eq!(x.dim(), self.shape, "wavelet2d1d: volume shape differs from the plan");
        let ns = self.sbands.len();
        assert_eq!(
            out.bands.len(),
            self.tbands.len() * ns,
            "wavelet2d1d: foreign coefficients"
        );
        let (tp, hp, wp) = self.padded;
        let fp = &self.fp;
        // The planes of every slot, one per spatial band.
        let mut slot_planes: Vec<Vec<Option<&mut [Complex]>>> =
            (0..tp).map(|_| (0..ns).map(|_| None).collect()).collect();
        for (b, band) in out.bands.iter_mut().enumerate() {
            let (ti, si) = (b / ns, b % ns);
            let (tb, sb) = (self.tbands[ti], self.sbands[si]);
            assert_eq!(
                band.data.len(),
                tb.len * sb.h * sb.w,
                "wavelet2d1d: foreign coefficients"
            );
            for (k, plane) in band.data.chunks_mut(sb.h * sb.w).enumerate() {
                slot_planes[tb.offset + k][si] = Some(plane);
            }
        }
        let mut slot_planes: Vec<Vec<&mut [Complex]>> = slot_planes
            .into_iter()
            .map(|v| v.into_iter().map(|p| p.expect("every slot is covered")).collect())
            .collect();
        let t_in = self.shape.0;
        let x_ref = &x;
        let sbands = &self.sbands;
        let ls = self.spatial_levels;
        // Pass 1: the 2-D pyramid of every frame, its bands into the slot's planes.
        slot_planes
            .par_iter_mut()
            .enumerate()
            .for_each_init(FrameScratch::default, |s, (t, planes)| {
                if t >= t_in {
                    planes.iter_mut().for_each(|p| p.fill(Complex::default()));
                    return;
                }
                let frame = s.zeroed_frame(hp * wp);
                load_frame(x_ref, t, frame, wp);
                analysis_multilevel(fp, s, hp, wp, ls);
                for (sb, dst) in sbands.iter().zip(planes.iter_mut()) {
                    copy_block_out(&s.frame, wp, sb.r0, sb.c0, sb.h, sb.w, dst);
                }
            });
        // Pass 2: the 1-D pyramid along time of every spatial coefficient.
        let lt = self.temporal_levels;
        if lt > 0 {
            let mut groups: Vec<Vec<&mut [Complex]>> = (0..ns).map(|_| Vec::with_capacity(tp)).collect();
            for planes in slot_planes {
                for (si, p) in planes.into_iter().enumerate() {
                    groups[si].push(p);
                }
            }
            let groups = groups.into_iter().zip(sbands).map(|(g, sb)| (g, sb.w, tp)).collect();
            along_slots(groups, |buf, _, n, lanes, scratch| {
                analysis_lines_multilevel(fp, buf, n, lanes, lt, scratch);
                false
            });
        }
    }

    fn inverse(&self, c: &Coefficients, out: ArrayViewMut3<'_, Complex>) {
        assert_eq!(out.dim(), self.shape, "wavelet2d1d: output shape differs from the plan");
        let ns = self.sbands.len();
        assert_eq!(
            c.bands.len(),
            self.tbands.len() * ns,
            "wavelet2d1d: foreign coefficients"
        );
        let (tp, hp, wp) = self.padded;
        let (t_out, h_out, w_out) = self.shape;
        let fp = &self.fp;
        let map = self.slot_map();
        let sbands = &self.sbands;
        let ls = self.spatial_levels;
        let lt = self.temporal_levels;
        for (b, band) in c.bands.iter().enumerate() {
            let (tb, sb) = (self.tbands[b / ns], self.sbands[b % ns]);
            assert_eq!(
                band.data.len(),
                tb.len * sb.h * sb.w,
                "wavelet2d1d: foreign coefficients"
            );
        }
        with_contiguous(out, |out| {
            let mut extra = vec![Complex::default(); (tp - t_out) * h_out * w_out];
            let mut slots: Vec<&mut [Complex]> = out.chunks_mut(h_out * w_out).collect();
            slots.extend(extra.chunks_mut(h_out * w_out));
            // Pass A: the 2-D synthesis of every slot from its spatial bands.
            slots
                .par_iter_mut()
                .enumerate()
                .for_each_init(FrameScratch::default, |s, (slot, dst)| {
                    let (ti, k) = map[slot];
                    let frame = s.zeroed_frame(hp * wp);
                    for (si, sb) in sbands.iter().enumerate() {
                        let data = &c.bands[ti * ns + si].data;
                        let n = sb.h * sb.w;
                        copy_block_in(&data[k * n..(k + 1) * n], frame, wp, sb.r0, sb.c0, sb.h, sb.w);
                    }
                    synthesis_multilevel(fp, s, hp, wp, ls);
                    copy_block_out(&s.frame, wp, 0, 0, h_out, w_out, dst);
                });
            // Pass B: the 1-D synthesis along time; padding frames are dropped.
            if lt > 0 {
                along_slots(vec![(slots, w_out, t_out)], |buf, _, n, lanes, scratch| {
                    synthesis_lines_multilevel(fp, buf, n, lanes, lt, scratch);
                    false
                });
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
            "wavelet2d1d {}, {} spatial and {} temporal level(s){pad}",
            self.wavelet, self.spatial_levels, self.temporal_levels
        )
    }
}
