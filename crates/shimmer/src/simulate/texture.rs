//! The procedural background: structure at every scale, like a natural scene seen through a
//! camera.
//!
//! Two parts, summed into one canvas:
//! - a Gaussian random field with the power spectrum `(|f|² + f0²)^(-β/2)` (β = 2 is the
//!   average spectrum of natural images: D. J. Field, "Relations between the statistics of
//!   natural images and the response properties of cortical cells", JOSA A 4(12), 1987,
//!   doi:10.1364/JOSAA.4.002379), so every octave of scale carries about the same contrast,
//!   with `f0 = 1/largest_px`;
//! - opaque and translucent rectangles and ellipses (paving stones, windows, bushes) of sizes
//!   drawn log-uniformly, which give sharp edges and corners for the flow solvers to lock on.
//!
//! Both are band-limited by a Gaussian optical transfer function of width `smoothing_px`
//! (shapes through soft edges with the same profile), so the canvas is smooth at the pixel
//! scale, as a camera's image is, and interpolating it is accurate.

use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::error::{check_positive, check_range, Error};
use super::random_field::{FieldGenerator, TiledField};
use super::seeds::{self, Stream};
use crate::core::Image;
use crate::motion::fast_len;

/// Parameters of the procedural background.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TextureParams {
    /// Mean grey level, in `[20, 235]`. Default 120.
    pub mean: f64,
    /// RMS contrast of the random-field part, grey levels, in `[0, 80]`. Default 28.
    pub contrast: f64,
    /// `β`, exponent of the power spectrum, in `[0, 4]`. Default 2 (natural images).
    pub beta: f64,
    /// `1/f0`, the size of the largest structures, pixels, in `(0, 4096]`. Default 128.
    pub largest_px: f64,
    /// Shapes per megapixel, in `[0, 10⁵]`. Default 1500.
    pub shapes_per_megapixel: f64,
    /// Smallest and largest shape size (the longer side), pixels. Default `[3, 40]`.
    pub shape_px: [f64; 2],
    /// Standard deviation of the optical blur that band-limits the canvas, pixels, in
    /// `[0.3, 5]`. Default 1 (a sharp lens and sensor: 29 % contrast left at 4 px periods).
    pub smoothing_px: f64,
}

impl Default for TextureParams {
    fn default() -> Self {
        TextureParams {
            mean: 120.0,
            contrast: 28.0,
            beta: 2.0,
            largest_px: 128.0,
            shapes_per_megapixel: 1500.0,
            shape_px: [3.0, 40.0],
            smoothing_px: 1.0,
        }
    }
}

impl TextureParams {
    pub(crate) fn validate(&self) -> Result<(), Error> {
        check_range("texture.mean", self.mean, 20.0, 235.0)?;
        check_range("texture.contrast", self.contrast, 0.0, 80.0)?;
        check_range("texture.beta", self.beta, 0.0, 4.0)?;
        check_positive("texture.largest_px", self.largest_px, 4096.0)?;
        check_range("texture.shapes_per_megapixel", self.shapes_per_megapixel, 0.0, 1e5)?;
        check_positive("texture.shape_px", self.shape_px[0], 1000.0)?;
        check_range("texture.shape_px", self.shape_px[1], self.shape_px[0], 1000.0)?;
        check_range("texture.smoothing_px", self.smoothing_px, 0.3, 5.0)?;
        Ok(())
    }
}

/// `Φ(-d/σ)` approximated by a logistic curve (max error 0.01): the coverage of a pixel at
/// signed distance `d` from an edge blurred by a Gaussian of width `σ`.
#[inline]
fn soft_edge(d: f64, sigma: f64) -> f64 {
    1.0 / (1.0 + (1.702 * d / sigma).exp())
}

/// The random field's power spectrum `(|f|² + f0²)^(-β/2)` times the optics' |OTF|²
/// `exp(-(2πσ|f|)²)`, as a function of `(fy, fx)` in cycles per pixel.
fn spectrum(p: &TextureParams) -> impl Fn(f64, f64) -> f64 {
    let f0 = 1.0 / p.largest_px;
    let two_pi_s = 2.0 * std::f64::consts::PI * p.smoothing_px;
    let beta = p.beta;
    move |fy, fx| {
        let f2 = fx * fx + fy * fy;
        (f2 + f0 * f0).powf(-beta / 2.0) * (-(two_pi_s * two_pi_s) * f2).exp()
    }
}

/// The texture's random field without bounds, in tiles of stride `tile` ([`TiledField`];
/// the long sequences' background, [`super::background`]).
pub(crate) fn field_tiles(tile: usize, p: &TextureParams) -> TiledField {
    TiledField::new(tile, spectrum(p))
}

/// A `rows × cols` procedural canvas from the stream `seed`.
pub(crate) fn procedural(rows: usize, cols: usize, p: &TextureParams, seed: u64) -> Image {
    let (br, bc) = (fast_len(rows), fast_len(cols));
    let gen = FieldGenerator::new(br, bc, spectrum(p));
    let field = gen.sample(seed, Stream::Texture, 0, &mut Vec::new());
    let mut canvas = Image::zeros((rows, cols));
    for ((r, c), g) in canvas.indexed_iter_mut() {
        *g = (p.mean + p.contrast * f64::from(field[r * bc + c].re)) as f32;
    }

    let mut rng = seeds::rng(seed, Stream::Texture, 1, 0);
    let n = (p.shapes_per_megapixel * (rows * cols) as f64 / 1e6).round() as usize;
    for _ in 0..n {
        Shape::draw(&mut rng, cols as f64, rows as f64, p).paint(&mut canvas, [0, 0], p);
    }
    canvas.mapv_inplace(|g| g.clamp(5.0, 250.0));
    canvas
}

/// One opaque or translucent rectangle or ellipse of the background (module docs).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Shape {
    cx: f64,
    cy: f64,
    half_a: f64,
    half_b: f64,
    cos: f64,
    sin: f64,
    ellipse: bool,
    grey: f32,
    opacity: f64,
}

impl Shape {
    /// Draws a shape centred in `[0, w) × [0, h)` (in the order the simulator has always drawn
    /// them, so that every background keeps its shapes).
    pub(crate) fn draw(rng: &mut impl rand::Rng, w: f64, h: f64, p: &TextureParams) -> Self {
        let (lo, hi) = (p.shape_px[0].ln(), p.shape_px[1].ln());
        let cx = rng.random_range(0.0..w);
        let cy = rng.random_range(0.0..h);
        let size = if hi > lo {
            rng.random_range(lo..hi).exp()
        } else {
            p.shape_px[0]
        };
        let half_a = 0.5 * size;
        let half_b = half_a * rng.random_range(0.3..1.0);
        let angle = rng.random_range(0.0..std::f64::consts::PI);
        let ellipse = rng.random_bool(0.5);
        let grey = (p.mean + p.contrast * rng.random_range(-2.5..2.5)).clamp(15.0, 240.0) as f32;
        let opacity = rng.random_range(0.6..1.0);
        Shape {
            cx,
            cy,
            half_a,
            half_b,
            cos: angle.cos(),
            sin: angle.sin(),
            ellipse,
            grey,
            opacity,
        }
    }

    /// The shape moved by `(dx, dy)`.
    pub(crate) fn shifted(mut self, dx: f64, dy: f64) -> Self {
        self.cx += dx;
        self.cy += dy;
        self
    }

    /// How far from its centre the shape reaches (its soft edge included), pixels, at most.
    pub(crate) fn max_reach(p: &TextureParams) -> f64 {
        0.5 * p.shape_px[1] + 3.0 * p.smoothing_px + 1.0
    }

    /// Paints the shape over `canvas`, whose pixel `(0, 0)` is the plane's integer point
    /// `origin = (x, y)`.
    pub(crate) fn paint(&self, canvas: &mut Image, origin: [i64; 2], p: &TextureParams) {
        let (rows, cols) = canvas.dim();
        let Shape {
            cx,
            cy,
            half_a,
            half_b,
            cos: ca,
            sin: sa,
            ellipse,
            grey,
            opacity,
        } = *self;
        let reach = half_a + 3.0 * p.smoothing_px + 1.0;
        let r0 = ((cy - reach).floor() as i64 - origin[1]).max(0);
        let r1 = ((cy + reach).ceil() as i64 - origin[1]).min(rows as i64 - 1);
        let c0 = ((cx - reach).floor() as i64 - origin[0]).max(0);
        let c1 = ((cx + reach).ceil() as i64 - origin[0]).min(cols as i64 - 1);
        for r in r0..=r1 {
            for c in c0..=c1 {
                let (dx, dy) = ((c + origin[0]) as f64 - cx, (r + origin[1]) as f64 - cy);
                let (u, v) = (dx * ca + dy * sa, -dx * sa + dy * ca);
                // Signed distance (approximate for the ellipse: exact on its axes).
                let d = if ellipse {
                    let q = ((u / half_a).powi(2) + (v / half_b).powi(2)).sqrt();
                    (q - 1.0) * half_b.min(half_a)
                } else {
                    let (qx, qy) = (u.abs() - half_a, v.abs() - half_b);
                    qx.max(0.0).hypot(qy.max(0.0)) + qx.max(qy).min(0.0)
                };
                let a = (opacity * soft_edge(d, p.smoothing_px)) as f32;
                if a > 1e-4 {
                    let g = &mut canvas[[r as usize, c as usize]];
                    *g += a * (grey - *g);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn canvas_is_textured_at_several_scales() {
        let p = TextureParams::default();
        let img = procedural(128, 160, &p, 3);
        let n = img.len() as f64;
        let mean = img.iter().map(|&g| f64::from(g)).sum::<f64>() / n;
        let sd = (img.iter().map(|&g| (f64::from(g) - mean).powi(2)).sum::<f64>() / n).sqrt();
        // Mean and contrast near the parameters (random field plus shapes): loose bounds,
        // the point is a usable texture, neither flat nor saturated.
        assert!((mean - p.mean).abs() < 30.0 && sd > 15.0 && sd < 70.0, "{mean} {sd}");
        // Fine-scale texture: the mean absolute difference between neighbours is well above
        // noise level but far below the contrast (band-limited).
        let mut d = 0.0;
        for r in 0..128 {
            for c in 0..159 {
                d += f64::from((img[[r, c + 1]] - img[[r, c]]).abs());
            }
        }
        let d = d / (128.0 * 159.0);
        assert!(d > 1.0 && d < 0.5 * sd, "{d}");
        assert_eq!(img, procedural(128, 160, &p, 3));
    }
}
