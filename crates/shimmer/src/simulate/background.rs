//! The background plane a scene's frames sample: a given image, one procedural canvas for the
//! whole sequence, or a procedural plane without bounds, made in tiles around the view
//! (issue 15).
//!
//! - **One canvas** ([`super::texture::procedural`]) covering the padded box of every scene
//!   point any frame sees ([`super::camera::world_extent_within`]): a sequence the simulator
//!   before issue 15 could make (at most [`super::LONG_SEQUENCE`] frames, a canvas of at most
//!   16384 px a side) is made exactly as it was.
//! - **Tiles** for every other sequence (long ones, and short ones whose camera travels
//!   farther): the plane is the procedural texture of the module [`super::texture`] without
//!   bounds: the random field is a [`TiledField`] (tiles of stride `T`, the power of two from
//!   `max(W, H)/2` up, within 32 and `largest_px` rounded up to a power of two, itself within
//!   32 … 512; each tile has the texture's spectrum on its `2T × 2T` box, so structures larger
//!   than `2T` are missing), and the shapes are drawn per `T × T` cell of the plane from the
//!   cell's own stream, as many per cell as the density gives, and painted in the order of
//!   their cells (row by row), then their draw. So the value at a plane point depends on that
//!   point only. The renderer holds a *window* of it: before each frame it makes sure the
//!   window holds every scene point the frame's padded grid sees plus 8 px, and otherwise
//!   makes a new one around them with `(W + H)/16` px to spare on each side (at least 32), so
//!   a view drifting at `v` px/frame needs a new window every `(W + H)/(16v)` frames. Memory
//!   is then that of the window, which depends on how far the view is tipped (the leash bounds
//!   it, [`super::leash`]), not on the sequence's length.

use super::camera;
use super::interp::{Boundary, Plane};
use super::random_field::TiledField;
use super::seeds::{self, Stream};
use super::texture::{Shape, TextureParams};
use crate::core::Image;

/// The largest side of the one canvas, px (as before issue 15).
const MAX_SIDE: f64 = 16384.0;

/// The canvas covering the extent `e` (module docs): `(x0, y0, width, height)`, its first
/// pixel at plane point `(x0, y0)`; beyond the padded box the canvas repeats its edge (never
/// black).
fn canvas_box(e: &[f64; 4]) -> (f64, f64, f64, f64) {
    let pad = camera::extent_pad(e);
    let (x0, y0) = ((e[0] - pad).floor(), (e[2] - pad).floor());
    let (cw, ch) = ((e[1] + pad).ceil() - x0 + 1.0, (e[3] + pad).ceil() - y0 + 1.0);
    (x0, y0, cw, ch)
}

/// The unbounded procedural plane of module docs.
struct Tiled {
    field: TiledField,
    texture: TextureParams,
    seed: u64,
    /// `(W + H)/16` (at least 32): the room a new window leaves around the view, px.
    room: i64,
}

/// The background plane of a scene (module docs).
pub(crate) struct Background {
    canvas: Image,
    /// The plane point of the canvas's pixel `(0, 0)` is `−offset`.
    offset: (f64, f64),
    boundary: Boundary,
    tiled: Option<Tiled>,
}

impl Background {
    /// A given image, mirrored beyond its edges; the centre of frame 0 sees its centre.
    pub(crate) fn image(bg: &Image, rows: usize, cols: usize) -> Self {
        Background {
            canvas: bg.as_standard_layout().into_owned(),
            offset: (
                0.5 * (bg.ncols() as f64 - cols as f64),
                0.5 * (bg.nrows() as f64 - rows as f64),
            ),
            boundary: Boundary::Reflect,
            tiled: None,
        }
    }

    /// The extent `e = (x_min, x_max, y_min, y_max)` of the scene points a sequence's padded
    /// frames see, when one canvas covering it has at most 16384 px a side (the rule of the
    /// simulator before issue 15, which failed beyond it).
    pub(crate) fn one_canvas_extent(
        motions: &[crate::motion::RigidMotion],
        rows: usize,
        cols: usize,
        margin: usize,
    ) -> Option<[f64; 4]> {
        camera::world_extent_within(motions, rows, cols, margin, |e| {
            let (_, _, cw, ch) = canvas_box(e);
            cw.max(ch) <= MAX_SIDE
        })
    }

    /// One procedural canvas covering the extent `e` ([`Background::one_canvas_extent`]),
    /// padded, its edge repeated beyond (module docs).
    pub(crate) fn canvas(texture: &TextureParams, e: &[f64; 4], seed: u64) -> Self {
        let (x0, y0, cw, ch) = canvas_box(e);
        Background {
            canvas: super::texture::procedural(ch as usize, cw as usize, texture, seed),
            offset: (-x0, -y0),
            boundary: Boundary::Clamp,
            tiled: None,
        }
    }

    /// The procedural plane without bounds of a sequence of `rows × cols` frames, made in
    /// tiles around the view (module docs); no window yet ([`Background::cover`]).
    pub(crate) fn tiles(texture: &TextureParams, rows: usize, cols: usize, seed: u64) -> Self {
        let most = (texture.largest_px.ceil() as usize).next_power_of_two().clamp(32, 512);
        let tile = (rows.max(cols) / 2).next_power_of_two().clamp(32, most);
        Background {
            canvas: Image::zeros((0, 0)),
            offset: (0.0, 0.0),
            boundary: Boundary::Clamp,
            tiled: Some(Tiled {
                field: super::texture::field_tiles(tile, texture),
                texture: *texture,
                seed,
                room: ((rows + cols) / 16).max(32) as i64,
            }),
        }
    }

    /// Whether the plane is made in tiles around the view (module docs).
    pub(crate) fn is_tiled(&self) -> bool {
        self.tiled.is_some()
    }

    /// `(width, height)` of the canvas or of the current window.
    pub(crate) fn size(&self) -> (usize, usize) {
        (self.canvas.ncols(), self.canvas.nrows())
    }

    /// Makes sure the plane's box `e = (x_min, x_max, y_min, y_max)` lies in the window, 8 px
    /// in (module docs); nothing to do for one canvas.
    pub(crate) fn cover(&mut self, e: [f64; 4]) {
        let Some(t) = &self.tiled else { return };
        let need = [
            (e[0] - 8.0).floor() as i64,
            (e[1] + 8.0).ceil() as i64,
            (e[2] - 8.0).floor() as i64,
            (e[3] + 8.0).ceil() as i64,
        ];
        let (x0, y0) = (-self.offset.0 as i64, -self.offset.1 as i64);
        let (w, h) = (self.canvas.ncols() as i64, self.canvas.nrows() as i64);
        if need[0] >= x0 && need[2] >= y0 && need[1] < x0 + w && need[3] < y0 + h {
            return;
        }
        let origin = [need[0] - t.room, need[2] - t.room];
        let size = (
            (need[1] - need[0] + 1 + 2 * t.room) as usize,
            (need[3] - need[2] + 1 + 2 * t.room) as usize,
        );
        // The old window goes first: the two are never held at once.
        self.canvas = Image::zeros((0, 0));
        self.canvas = t.window(origin, size.0, size.1);
        self.offset = (-(origin[0] as f64), -(origin[1] as f64));
    }

    /// The grey level at plane point `(x, y)` (bicubic).
    #[inline]
    pub(crate) fn sample(&self, x: f64, y: f64) -> f32 {
        let plane = Plane::new(
            self.canvas.as_slice().expect("standard layout"),
            self.canvas.nrows(),
            self.canvas.ncols(),
        );
        plane.bicubic(x + self.offset.0, y + self.offset.1, self.boundary)
    }
}

impl Tiled {
    /// The texture over the integer points `[x0, x0 + w) × [y0, y0 + h)` (module docs).
    fn window(&self, origin: [i64; 2], w: usize, h: usize) -> Image {
        let p = &self.texture;
        let mut field = self.field.window_re(self.seed, Stream::TextureTiles, origin, w, h);
        for g in &mut field {
            *g = (p.mean + p.contrast * f64::from(*g)) as f32;
        }
        let mut canvas = Image::from_shape_vec((h, w), field).expect("h × w");
        let cell = self.field.tile() as i64;
        let reach = Shape::max_reach(p).ceil() as i64;
        let per_cell = (p.shapes_per_megapixel * (cell * cell) as f64 / 1e6).round() as usize;
        let (cx0, cx1) = (
            (origin[0] - reach).div_euclid(cell),
            (origin[0] + w as i64 + reach).div_euclid(cell),
        );
        let (cy0, cy1) = (
            (origin[1] - reach).div_euclid(cell),
            (origin[1] + h as i64 + reach).div_euclid(cell),
        );
        for j in cy0..=cy1 {
            for i in cx0..=cx1 {
                let item = ((i as u64) << 32) ^ (j as u64 & 0xFFFF_FFFF);
                let mut rng = seeds::rng(self.seed, Stream::TextureShapes, item, 0);
                for _ in 0..per_cell {
                    Shape::draw(&mut rng, cell as f64, cell as f64, p)
                        .shifted((i * cell) as f64, (j * cell) as f64)
                        .paint(&mut canvas, origin, p);
                }
            }
        }
        canvas.mapv_inplace(|g| g.clamp(5.0, 250.0));
        canvas
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiled_windows_agree_where_they_overlap_and_look_like_the_canvas() {
        let p = TextureParams::default();
        let t = Tiled {
            field: super::super::texture::field_tiles(128, &p),
            texture: p,
            seed: 9,
            room: 32,
        };
        let a = t.window([-300, 40], 260, 200);
        let b = t.window([-150, 100], 300, 120);
        // Overlap: plane x in [-150, -40), y in [100, 220): the same field tiles (summed in the
        // same order) and the same shapes painted in the same order: equal to f32 rounding.
        let mut worst = 0.0f32;
        for y in 100..220 {
            for x in -150..-40 {
                let p = a[[(y - 40) as usize, (x + 300) as usize]];
                let q = b[[(y - 100) as usize, (x + 150) as usize]];
                worst = worst.max((p - q).abs());
            }
        }
        assert!(worst < 1e-3, "{worst}");
        // Statistics like the one canvas's (texture.rs's test: mean within 30 of the
        // parameter, RMS contrast in (15, 70)).
        let n = a.len() as f64;
        let mean = a.iter().map(|&g| f64::from(g)).sum::<f64>() / n;
        let sd = (a.iter().map(|&g| (f64::from(g) - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!((mean - p.mean).abs() < 30.0 && sd > 15.0 && sd < 70.0, "{mean} {sd}");
    }
}
