//! Camera motion: scripted or random rigid motions per frame, and the coordinate maps that
//! render frames consistent with them.
//!
//! The motion between frames `k` and `k + 1` is a [`RigidMotion`] (the paper's eq. 1), and the
//! simulator takes eq. 1's flow as the exact displacement of a scene point at a given depth:
//! `φ_k(x) = x + V_k(x)`. So frame `k + 1` shows at `φ_k(x)` what frame `k` shows at `x`, and the
//! camera flow written as ground truth is eq. 1 itself. A pull-back map holds, for each pixel
//! of frame `k`, the point of the scene plane it sees (in frame-0 pixel coordinates); it is
//! carried from frame to frame by `W_{k+1}(y) = W_k(φ_k^{-1}(y))`, which makes consecutive
//! frames consistent with eq. 1 by construction, up to the bilinear interpolation of a smooth
//! map on a 2-px grid (~3e-3 px for a handheld camera: a tenth of a grey level on the steepest
//! edges, below the 8-bit quantisation; a 1-px grid costs a fifth more time for a third of
//! that). Beyond its padded grid the map is continued linearly, so the scene the
//! border pixels see may drift from an exact plane by up to about a pixel over tens of frames
//! of a fast camera; that changes what the background looks like there, not the ground truth.
//!
//! Speeds are in pixels per frame at the frame's centre (`pan`, `tilt`, `truck`) or at
//! distance `N = max(H, W)/2` from it (`roll`, `zoom`), for a point on the reference plane.

use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::error::{check_range, Error};
use super::interp::bilinear_extrapolated2;
use super::seeds::{self, Stream};
use crate::motion::{normalisation_px, RigidMotion};

/// How the camera moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraMode {
    /// No motion.
    Static,
    /// Constant pan (rotation about the vertical axis, `ωy = speed/N`): the scene moves left.
    Pan,
    /// Constant tilt (`ωx = speed/N`): the scene moves down.
    Tilt,
    /// Constant roll about the optical axis (`ωz = speed/N`).
    Roll,
    /// Constant zoom-in by forward translation (`Tz/Z = speed/N`).
    Zoom,
    /// Constant sideways translation (`Tx/Z = speed/N`): nearer layers move faster (parallax).
    Truck,
    /// A hand-moved tripod head, as in the paper's courtyard clips: a slow pan of
    /// `0.6 speed` px/frame in a random direction plus smooth random pan and tilt jitter of RMS
    /// `0.5 speed` (AR(1), ρ = 0.85) and a little roll; no translation.
    Handheld,
    /// A smooth random walk of all six rates (AR(1), ρ = 0.95): rotations of RMS `0.5 speed`,
    /// sideways translations of RMS `0.5 speed`, forward translation of RMS `0.1 speed`.
    Walk,
    /// Pan and tilt that follow object 1 (an operator keeping it in the middle of the frame):
    /// it starts at the frame centre and stays near it while the background streams past at
    /// its speed. `speed` is the RMS of the operator's error, px/frame (AR(1), ρ = 0.85,
    /// corrected by a fifth per frame): 0 keeps the object exactly still in the image
    /// ([`super::follow`]). Needs at least one object.
    Follow,
}

/// Camera motion parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraParams {
    /// The motion. Default [`CameraMode::Handheld`] (the paper's hand-moved camera).
    pub mode: CameraMode,
    /// Speed scale in px/frame (module docs), in `[0, min(50, N/20)]` with
    /// `N = max(H, W)/2`. Default 1.
    pub speed_px: f64,
}

impl Default for CameraParams {
    fn default() -> Self {
        CameraParams {
            mode: CameraMode::Handheld,
            speed_px: 1.0,
        }
    }
}

impl CameraParams {
    /// Checks the speed: at most 50 px/frame and `N/20` (rotations of at most 0.05 rad, about
    /// 3°, per frame, where eq. 1's small-motion flow stays invertible).
    pub(crate) fn validate(&self, rows: usize, cols: usize) -> Result<(), Error> {
        let limit = (normalisation_px(rows, cols) / 20.0).min(50.0);
        check_range("camera.speed_px", self.speed_px, 0.0, limit)
    }
}

/// AR(1) sequence of `n` values with stationary RMS `sd` and lag-1 correlation `rho`.
pub(crate) fn ar1(rng: &mut impl rand::Rng, n: usize, sd: f64, rho: f64) -> Vec<f64> {
    let first: f64 = StandardNormal.sample(rng);
    let mut x = sd * first;
    let c = (1.0 - rho * rho).sqrt();
    (0..n)
        .map(|_| {
            let out = x;
            let e: f64 = StandardNormal.sample(rng);
            x = rho * x + c * sd * e;
            out
        })
        .collect()
}

/// The `frames − 1` motions between consecutive frames of an `rows × cols` sequence.
///
/// [`CameraMode::Follow`] depends on the object it follows, which this function does not
/// know: it is an error here ([`super::SceneRenderer`] plans it with the objects).
pub fn trajectory(
    p: &CameraParams,
    rows: usize,
    cols: usize,
    frames: usize,
    seed: u64,
) -> Result<Vec<RigidMotion>, Error> {
    let n = frames.saturating_sub(1);
    let s = p.speed_px / normalisation_px(rows, cols);
    let constant = |omega: [f64; 3], t: [f64; 3]| vec![RigidMotion { omega, t_over_z: t }; n];
    let mut rng = seeds::rng(seed, Stream::Camera, 0, 0);
    Ok(match p.mode {
        CameraMode::Static => constant([0.0; 3], [0.0; 3]),
        CameraMode::Pan => constant([0.0, s, 0.0], [0.0; 3]),
        CameraMode::Tilt => constant([s, 0.0, 0.0], [0.0; 3]),
        CameraMode::Roll => constant([0.0, 0.0, s], [0.0; 3]),
        CameraMode::Zoom => constant([0.0; 3], [0.0, 0.0, s]),
        CameraMode::Truck => constant([0.0; 3], [s, 0.0, 0.0]),
        CameraMode::Handheld => {
            let angle = rng.random_range(0.0..std::f64::consts::TAU);
            let (dx, dy) = (0.6 * s * angle.cos(), 0.6 * s * angle.sin());
            let jx = ar1(&mut rng, n, 0.5 * s, 0.85);
            let jy = ar1(&mut rng, n, 0.5 * s, 0.85);
            let jz = ar1(&mut rng, n, 0.05 * s, 0.85);
            (0..n)
                .map(|k| RigidMotion {
                    omega: [dy + jx[k], dx + jy[k], jz[k]],
                    t_over_z: [0.0; 3],
                })
                .collect()
        }
        CameraMode::Walk => {
            let w: Vec<Vec<f64>> = (0..3).map(|_| ar1(&mut rng, n, 0.5 * s, 0.95)).collect();
            let t: Vec<Vec<f64>> = [0.5, 0.5, 0.1].iter().map(|&f| ar1(&mut rng, n, f * s, 0.95)).collect();
            (0..n)
                .map(|k| RigidMotion {
                    omega: [w[0][k], w[1][k], 0.1 * w[2][k]],
                    t_over_z: [t[0][k], t[1][k], t[2][k]],
                })
                .collect()
        }
        CameraMode::Follow => {
            return Err(Error::invalid(
                "camera",
                "follow",
                "the follow camera is planned with the object it follows (SceneRenderer), not alone",
            ))
        }
    })
}

/// Eq. 1's displacement in pixels at one depth, with its constants folded (the same
/// arithmetic as [`RigidMotion::flow_at`], for the inner loops).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Eq1 {
    n: f64,
    inv_n: f64,
    cx: f64,
    cy: f64,
    omega: [f64; 3],
    t: [f64; 3],
}

impl Eq1 {
    pub fn new(m: &RigidMotion, rows: usize, cols: usize, depth_ratio: f64) -> Self {
        Eq1 {
            n: normalisation_px(rows, cols),
            inv_n: 1.0 / normalisation_px(rows, cols),
            cx: (cols as f64 - 1.0) / 2.0,
            cy: (rows as f64 - 1.0) / 2.0,
            omega: m.omega,
            t: m.t_over_z.map(|t| t * depth_ratio),
        }
    }

    /// The displacement `(u, v)` in pixels at pixel `(x, y)`.
    #[inline]
    pub fn at(&self, px: f64, py: f64) -> (f64, f64) {
        let x = (px - self.cx) * self.inv_n;
        let y = (py - self.cy) * self.inv_n;
        let [wx, wy, wz] = self.omega;
        let [tx, ty, tz] = self.t;
        // eq. (1), with f = 1
        let vx = (tz * x - tx) + wx * x * y - wy * (1.0 + x * x) + wz * y;
        let vy = (tz * y - ty) + wx * (1.0 + y * y) - wy * x * y - wz * x;
        (self.n * vx, self.n * vy)
    }

    /// `φ^{-1}(x, y)` for `φ(p) = p + V(p)`, by the fixed-point iteration `p ← q − V(p)`,
    /// which contracts by the flow's largest derivative (≲ 0.01 for a camera moving a few
    /// pixels per frame): iterated until a step moves less than 1e-8 px (at most 50 steps).
    #[inline]
    pub fn invert(&self, x: f64, y: f64) -> (f64, f64) {
        self.invert_from(x, y, (x, y))
    }

    /// [`Eq1::invert`] started from a guess (a neighbour's solution, shifted).
    #[inline]
    pub fn invert_from(&self, x: f64, y: f64, guess: (f64, f64)) -> (f64, f64) {
        let (mut px, mut py) = guess;
        for _ in 0..50 {
            let (u, v) = self.at(px, py);
            let (nx, ny) = (x - u, y - v);
            let step = (nx - px).abs().max((ny - py).abs());
            (px, py) = (nx, ny);
            if step < 1e-8 {
                break;
            }
        }
        (px, py)
    }
}

/// `φ^{-1}(x, y)` for the motion `m` at `depth_ratio` ([`Eq1::invert`]).
#[cfg(test)]
fn invert(m: &RigidMotion, x: f64, y: f64, rows: usize, cols: usize, depth_ratio: f64) -> (f64, f64) {
    Eq1::new(m, rows, cols, depth_ratio).invert(x, y)
}

/// The scene-plane point seen by each point of a grid over the current frame padded by
/// `margin` pixels (module docs): every pixel for rendering, or a coarse grid for planning.
#[derive(Debug, Clone)]
pub(crate) struct PullbackMap {
    rows: usize,
    cols: usize,
    margin: f64,
    /// Grid spacing in pixels along x and y (1 for the renderer's maps).
    step: [f64; 2],
    inv_step: [f64; 2],
    frame_rows: usize,
    frame_cols: usize,
    depth_ratio: f64,
    x: Vec<f64>,
    y: Vec<f64>,
}

impl PullbackMap {
    /// The identity map of frame 0 for a plane at `depth_ratio`, on a grid of about 2 px
    /// spacing (module docs).
    pub fn identity(frame_rows: usize, frame_cols: usize, margin: usize, depth_ratio: f64) -> Self {
        let nodes = |n: usize| (n + 2 * margin).div_ceil(2).max(2);
        PullbackMap::grid(
            frame_rows,
            frame_cols,
            margin as f64,
            depth_ratio,
            nodes(frame_rows),
            nodes(frame_cols),
        )
    }

    /// The identity map on a `rows × cols` grid spanning the padded frame, corners included.
    fn grid(frame_rows: usize, frame_cols: usize, margin: f64, depth_ratio: f64, rows: usize, cols: usize) -> Self {
        let step = [
            (frame_cols as f64 - 1.0 + 2.0 * margin) / (cols - 1) as f64,
            (frame_rows as f64 - 1.0 + 2.0 * margin) / (rows - 1) as f64,
        ];
        let mut x = Vec::with_capacity(rows * cols);
        let mut y = Vec::with_capacity(rows * cols);
        for r in 0..rows {
            for c in 0..cols {
                x.push(c as f64 * step[0] - margin);
                y.push(r as f64 * step[1] - margin);
            }
        }
        PullbackMap {
            rows,
            cols,
            margin,
            step,
            inv_step: [1.0 / step[0], 1.0 / step[1]],
            frame_rows,
            frame_cols,
            depth_ratio,
            x,
            y,
        }
    }

    /// The scene point seen at frame point `(x, y)`.
    #[inline]
    pub fn at(&self, x: f64, y: f64) -> (f64, f64) {
        let gx = (x + self.margin) * self.inv_step[0];
        let gy = (y + self.margin) * self.inv_step[1];
        bilinear_extrapolated2(&self.x, &self.y, self.rows, self.cols, gx, gy)
    }

    /// Carries the map to the next frame: `W_{k+1}(y) = W_k(φ_k^{-1}(y))`.
    pub fn advance(&mut self, m: &RigidMotion) {
        let (rows, cols, margin, step) = (self.rows, self.cols, self.margin, self.step);
        let eq1 = Eq1::new(m, self.frame_rows, self.frame_cols, self.depth_ratio);
        let mut nx = vec![0.0; rows * cols];
        let mut ny = vec![0.0; rows * cols];
        let this = &*self;
        nx.par_chunks_mut(cols)
            .zip(ny.par_chunks_mut(cols))
            .enumerate()
            .for_each(|(r, (lx, ly))| {
                let y = r as f64 * step[1] - margin;
                let mut guess = eq1.invert(-margin, y);
                guess.0 -= step[0];
                for c in 0..cols {
                    let x = c as f64 * step[0] - margin;
                    // φ^{-1} moves little between neighbours: start from the left one's.
                    let (px, py) = eq1.invert_from(x, y, (guess.0 + step[0], guess.1));
                    guess = (px, py);
                    let (wx, wy) = this.at(px, py);
                    lx[c] = wx;
                    ly[c] = wy;
                }
            });
        self.x = nx;
        self.y = ny;
    }

    /// The view's size for the leash's walls ([`super::leash`]): half the log-determinant of the
    /// map's Jacobian at the frame centre (its log scale: above 0 where a frame pixel sees more
    /// than a pixel of the plane), and the largest distance from `c0`, in units of `n`, of the
    /// scene points the grid sees.
    pub(crate) fn view_size(&self, c0: [f64; 2], n: f64) -> (f64, f64) {
        let (cx, cy) = (
            0.5 * (self.frame_cols as f64 - 1.0),
            0.5 * (self.frame_rows as f64 - 1.0),
        );
        let (ax, ay) = self.at(cx + 1.0, cy);
        let (bx, by) = self.at(cx - 1.0, cy);
        let (dx, dy) = self.at(cx, cy + 1.0);
        let (ex, ey) = self.at(cx, cy - 1.0);
        let det = 0.25 * ((ax - bx) * (dy - ey) - (dx - ex) * (ay - by));
        let r2 = self
            .x
            .iter()
            .zip(&self.y)
            .fold(0.0f64, |m, (&x, &y)| m.max((x - c0[0]).powi(2) + (y - c0[1]).powi(2)));
        (0.5 * det.abs().max(1e-300).ln(), r2.sqrt() / n)
    }

    /// `(x_min, x_max, y_min, y_max)` of the scene points the grid sees.
    pub(crate) fn extent(&self) -> [f64; 4] {
        let (lo_x, hi_x) = self
            .x
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        let (lo_y, hi_y) = self
            .y
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        [lo_x, hi_x, lo_y, hi_y]
    }
}

/// Padding of [`world_extent`]'s box: `6 px + 1 %` of its larger side.
pub(crate) fn extent_pad(e: &[f64; 4]) -> f64 {
    6.0 + 0.01 * (e[1] - e[0]).max(e[3] - e[2])
}

/// The bounding box `(x_min, x_max, y_min, y_max)` of the scene-plane points seen by the frame
/// grid padded by `margin`, over all frames of the motion sequence `motions`. It carries a
/// pull-back map on a grid of about 4 px spacing through the sequence (O(frames)), the
/// renderer's scheme at a coarser step. The two differ by the bilinear interpolation error of
/// the map over 4 px: under 0.1 px for the handheld presets, a few pixels for a camera that
/// wanders far (courtyard3's walk, whose view spans 840 px of the plane); callers pad the box
/// ([`extent_pad`]).
#[cfg(test)]
pub(crate) fn world_extent(motions: &[RigidMotion], rows: usize, cols: usize, margin: usize) -> [f64; 4] {
    world_extent_within(motions, rows, cols, margin, |_| true).expect("no limit")
}

/// [`world_extent`], or `None` as soon as the box so far fails `fits` (it only grows: a long
/// sequence's is not carried to its end once it is too large).
pub(crate) fn world_extent_within(
    motions: &[RigidMotion],
    rows: usize,
    cols: usize,
    margin: usize,
    fits: impl Fn(&[f64; 4]) -> bool,
) -> Option<[f64; 4]> {
    let m = margin as f64;
    let nodes = |n: usize| ((n as f64 - 1.0 + 2.0 * m) / 4.0).ceil().max(1.0) as usize + 1;
    let mut map = PullbackMap::grid(rows, cols, m, 1.0, nodes(rows), nodes(cols));
    let mut e = map.extent();
    for mo in motions {
        if !fits(&e) {
            return None;
        }
        map.advance(mo);
        let f = map.extent();
        e = [e[0].min(f[0]), e[1].max(f[1]), e[2].min(f[2]), e[3].max(f[3])];
    }
    fits(&e).then_some(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pullback_is_consistent_with_eq1_and_inverts() {
        let (rows, cols) = (40, 50);
        let m = RigidMotion {
            omega: [0.004, -0.006, 0.01],
            t_over_z: [0.01, -0.005, 0.02],
        };
        let (x, y) = (7.3, 31.9);
        let (u, v) = m.flow_at(x, y, rows, cols, 1.0);
        let (px, py) = invert(&m, x + u, y + v, rows, cols, 1.0);
        // Iterated to steps below 1e-8 px with a contraction factor of ~0.03.
        assert!((px - x).abs() < 1e-8 && (py - y).abs() < 1e-8);
        // The folded eq. 1 is RigidMotion's, to rounding.
        let (a, b) = Eq1::new(&m, rows, cols, 2.0).at(x, y);
        let (c, d) = m.flow_at(x, y, rows, cols, 2.0);
        assert!((a - c).abs() < 1e-12 && (b - d).abs() < 1e-12);
        // After one step, frame 1 at φ(x) sees what frame 0 saw at x (= x itself); at grid
        // points the map is exact up to the inversion, elsewhere the bilinear interpolation
        // over 2-px cells of a map curved by ~2ω/N = 8e-4 /px errs by up to h²/8 · 8e-4 = 4e-4.
        let mut map = PullbackMap::identity(rows, cols, 4, 1.0);
        map.advance(&m);
        for &(x, y) in &[(3.0, 4.0), (7.3, 31.9), (49.0, 0.0)] {
            let (u, v) = m.flow_at(x, y, rows, cols, 1.0);
            let (wx, wy) = map.at(x + u, y + v);
            assert!((wx - x).abs() < 5e-4 && (wy - y).abs() < 5e-4, "{x} {y}: {wx} {wy}");
        }
    }

    #[test]
    fn scripted_modes_are_constant_and_random_ones_deterministic() {
        let p = CameraParams {
            mode: CameraMode::Pan,
            speed_px: 2.0,
        };
        let t = trajectory(&p, 100, 200, 5, 1).unwrap();
        assert_eq!(t.len(), 4);
        // ωy = speed / N with N = 100: exact in f64 up to one rounding.
        assert!(t
            .iter()
            .all(|m| (m.omega[1] - 0.02).abs() < 1e-15 && m.t_over_z == [0.0; 3]));
        let h = CameraParams {
            mode: CameraMode::Handheld,
            speed_px: 1.0,
        };
        assert_eq!(
            trajectory(&h, 64, 64, 10, 9).unwrap(),
            trajectory(&h, 64, 64, 10, 9).unwrap()
        );
        assert_ne!(
            trajectory(&h, 64, 64, 10, 9).unwrap(),
            trajectory(&h, 64, 64, 10, 10).unwrap()
        );
        // A pan moves the scene left: frame k sees points further right of frame 0.
        let e = world_extent(&t, 100, 200, 0);
        assert!(e[1] > 199.0 + 4.0 * 1.9 && e[0] > -1.0, "{e:?}");
        // The padded coarse extent holds every point the renderer's full-resolution map sees,
        // for the presets that move the camera most (a slow debug run: frames cut to 60).
        for name in ["tiny", "courtyard3", "field3"] {
            let p = crate::simulate::preset(name).unwrap();
            let frames = p.frames.min(60);
            let motions = trajectory(&p.camera, p.height, p.width, frames, p.seed).unwrap();
            let e = world_extent(&motions, p.height, p.width, 10);
            let pad = extent_pad(&e);
            let mut fine = PullbackMap::identity(p.height, p.width, 10, 1.0);
            let mut f = fine.extent();
            for m in &motions {
                fine.advance(m);
                let g = fine.extent();
                f = [f[0].min(g[0]), f[1].max(g[1]), f[2].min(g[2]), f[3].max(g[3])];
            }
            assert!(
                f[0] >= e[0] - pad && f[1] <= e[1] + pad && f[2] >= e[2] - pad && f[3] <= e[3] + pad,
                "{name}: {f:?} outside {e:?} ± {pad}"
            );
        }
    }
}
