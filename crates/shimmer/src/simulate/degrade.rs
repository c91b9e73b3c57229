//! Degrading a sequence by turbulence: tilt, blur and sensor noise, frame after frame.
//!
//! Frame `k` is made as `noise(PSF * S_k)` with `S_k(y) = C_k(y + t_k(y))` (see
//! [`super::turbulence`]). `S_k` is sampled on the frame grid padded by the blur radius, so
//! the blur needs no border rule; where `y + t_k(y)` falls outside a given clean frame, the
//! frame is mirrored about its edges (a padded canvas, so no black borders appear). The
//! scene renderer passes its own sampler instead, which sees the whole padded scene.

use ndarray::Array2;
use rayon::prelude::*;

use super::blur;
use super::error::Error;
use super::interp::{Boundary, Plane};
use super::seeds::Stream;
use super::turbulence::{FieldSequence, FieldSpec, Turbulence, TurbulenceParams};
use crate::core::{Flow, Image, Progress};

/// Number of uniform blurs interpolated for a varying blur width.
const BLUR_LEVELS: usize = 4;

/// A degraded sequence and the tilt applied to each frame.
#[derive(Debug, Clone)]
pub struct Degraded {
    /// The degraded frames, grey levels in `[0, 255]`.
    pub frames: Vec<Image>,
    /// Tilt field `k` maps degraded frame `k` (before blur and noise) onto clean frame `k`:
    /// `S_k(y) = C_k(y + t_k(y))`.
    pub tilt: Vec<Flow>,
    /// The resolved parameters.
    pub turbulence: Turbulence,
}

/// Degrades frames one at a time, in order; each call draws the next frame's tilt, blur
/// field and noise. Made for streaming: only one frame is held.
pub struct Degrader {
    spec: Turbulence,
    rows: usize,
    cols: usize,
    frames: usize,
    seed: u64,
    margin: usize,
    tilt: FieldSequence,
    blur_field: Option<FieldSequence>,
    next: usize,
}

impl Degrader {
    /// A degrader for `frames` frames of `rows × cols` pixels.
    pub fn new(params: &TurbulenceParams, rows: usize, cols: usize, frames: usize, seed: u64) -> Result<Self, Error> {
        let spec = Turbulence::new(params)?;
        Degrader::from_spec(spec, rows, cols, frames, seed)
    }

    pub(crate) fn from_spec(
        spec: Turbulence,
        rows: usize,
        cols: usize,
        frames: usize,
        seed: u64,
    ) -> Result<Self, Error> {
        if rows < 2 || cols < 2 {
            return Err(Error::invalid(
                "size",
                format!("{cols}×{rows}"),
                "frames must be at least 2×2 px",
            ));
        }
        let margin = blur::radius(spec.max_blur_sigma_px());
        let (er, ec) = (rows + 2 * margin, cols + 2 * margin);
        let tilt_spec = FieldSpec {
            sigma: spec.tilt_sigma_px,
            ell: spec.correlation_px,
            temporal: spec.temporal,
        };
        let tilt = FieldSequence::new(er, ec, frames, tilt_spec, seed, Stream::Tilt)?;
        let blur_field = if spec.blur_variation > 0.0 {
            let blur_spec = FieldSpec {
                sigma: 1.0,
                ell: 2.0 * spec.correlation_px,
                temporal: spec.temporal,
            };
            Some(FieldSequence::new(
                rows,
                cols,
                frames,
                blur_spec,
                seed,
                Stream::BlurVariation,
            )?)
        } else {
            None
        };
        Ok(Degrader {
            spec,
            rows,
            cols,
            frames,
            seed,
            margin,
            tilt,
            blur_field,
            next: 0,
        })
    }

    /// The resolved parameters.
    pub fn turbulence(&self) -> &Turbulence {
        &self.spec
    }

    /// The padding, in pixels, of the grid the sampler is asked for (the blur radius).
    pub(crate) fn margin(&self) -> usize {
        self.margin
    }

    /// Degrades the next clean frame.
    pub fn next_frame(&mut self, clean: &Image) -> Result<(Image, Flow), Error> {
        let (h, w) = clean.dim();
        if (h, w) != (self.rows, self.cols) {
            return Err(Error::SizeMismatch {
                frame: self.next,
                expected_w: self.cols,
                expected_h: self.rows,
                found_w: w,
                found_h: h,
            });
        }
        let std = clean.as_standard_layout();
        let plane = Plane::new(std.as_slice().expect("standard layout"), h, w);
        self.next_with(|x, y| plane.bicubic(x, y, Boundary::Reflect))
    }

    /// The number of the next frame, moved on by one, or the error past the planned frames.
    fn take_frame(&mut self) -> Result<usize, Error> {
        let k = self.next;
        if k >= self.frames {
            return Err(Error::TooManyFrames {
                planned: self.frames,
                frame: k,
            });
        }
        self.next += 1;
        Ok(k)
    }

    /// Draws the next frame's random fields (tilt, blur variation) and drops them: the state
    /// after it is the state after degrading that frame (the noise has no state).
    pub(crate) fn skip_frame(&mut self) -> Result<(), Error> {
        self.take_frame()?;
        self.tilt.next_field();
        if let Some(field) = &mut self.blur_field {
            field.next_field();
        }
        Ok(())
    }

    /// Degrades the next frame of a scene given by its continuous sampler `sample(x, y)`
    /// (frame coordinates, defined beyond the frame).
    pub(crate) fn next_with(&mut self, sample: impl Fn(f64, f64) -> f32 + Sync) -> Result<(Image, Flow), Error> {
        let k = self.take_frame()?;
        let (rows, cols, m) = (self.rows, self.cols, self.margin);
        let (er, ec) = (rows + 2 * m, cols + 2 * m);
        let (tu, tv) = self.tilt.next_field();
        // S_k(y) = C_k(y + t_k(y)) on the padded grid.
        let mut warped = vec![0.0f32; er * ec];
        warped.par_chunks_mut(ec).enumerate().for_each(|(r, line)| {
            let y = r as f64 - m as f64;
            for (c, s) in line.iter_mut().enumerate() {
                let i = r * ec + c;
                let x = c as f64 - m as f64;
                *s = sample(x + f64::from(tu[i]), y + f64::from(tv[i]));
            }
        });
        let blurred = match &mut self.blur_field {
            Some(field) => {
                let (g, _) = field.next_field();
                let (s0, v) = (self.spec.blur_sigma_px as f32, self.spec.blur_variation as f32);
                let sigma: Vec<f32> = g
                    .iter()
                    .map(|&g| s0 * (1.0 + v * g.clamp(-4.0, 4.0)).max(0.0))
                    .collect();
                blur::blur_varying(&warped, rows, cols, m, &sigma, BLUR_LEVELS)
            }
            None => blur::blur_valid(&warped, rows, cols, m, self.spec.blur_sigma_px),
        };
        let mut frame = Array2::from_shape_vec((rows, cols), blurred).expect("rows × cols");
        self.spec.noise.apply(&mut frame, self.seed, k);
        let crop = |t: &[f32]| {
            let mut out = Vec::with_capacity(rows * cols);
            for r in 0..rows {
                out.extend_from_slice(&t[(r + m) * ec + m..(r + m) * ec + m + cols]);
            }
            Array2::from_shape_vec((rows, cols), out).expect("rows × cols")
        };
        Ok((frame, Flow::new(crop(&tu), crop(&tv))))
    }
}

/// Degrades a whole sequence in memory with the stream `seed`.
pub fn degrade(
    frames: &[Image],
    params: &TurbulenceParams,
    seed: u64,
    progress: &dyn Progress,
) -> Result<Degraded, Error> {
    let first = frames
        .first()
        .ok_or_else(|| Error::invalid("frames", 0, "there is no frame to degrade"))?;
    let (rows, cols) = first.dim();
    let mut d = Degrader::new(params, rows, cols, frames.len(), seed)?;
    progress.start(frames.len() as u64, "turbulence");
    let mut out = Vec::with_capacity(frames.len());
    let mut tilt = Vec::with_capacity(frames.len());
    for f in frames {
        let (img, t) = d.next_frame(f)?;
        out.push(img);
        tilt.push(t);
        progress.advance(1);
    }
    progress.finish();
    Ok(Degraded {
        frames: out,
        tilt,
        turbulence: d.spec,
    })
}
