//! Long sequences: a camera that wanders about a mean view instead of running away (issue 15).
//!
//! Every camera mode integrates rates: a pan turns the view by `ω` per frame without end, a
//! hand-held camera drifts at `0.6 speed` px/frame, a walk's pose is a random walk. Past a few
//! hundred frames that takes the view to the horizon of the reference plane (with eq. 1's
//! `f = N`, a square frame sees 45° either side of its axis, so a pan of 45° puts its edge
//! there) or zooms it without bound. So the pose the camera takes is bounded here, in two steps
//! that leave the motion untouched while its pose stays within bounds:
//!
//! 1. **Fold.** Each of the six components of the planned pose `P_k = Σ_{j<k} m_j` (rad for
//!    the rotations `ω`, `T/Z` for the translations) is folded into a band by [`fold`]: the
//!    identity on `[−A, A]`, beyond it a smooth reflection, like a ball between two soft walls:
//!    the rate falls as `cos` over `2B` of planned motion (`B = A/10`), turns, and the pose
//!    goes back across the mean view at the planned rate to `−A`, where it turns again. So a
//!    pan sweeps back and forth, a drift is reflected, and jitter keeps its size except in the
//!    turns; the pose never leaves `±(A + 2B/π)`.
//! 2. **Squash.** Folding pan and tilt separately would let both reach their bound at once,
//!    which turns the frame's corner towards the horizon (its ray is 54.7° off the axis, so a
//!    diagonal rotation of 35° puts it there). So the rotation pair `(ωx, ωy)` is then scaled
//!    radially by [`Leash::squash`]: with `φ(ω)` the largest angle between a ray through a
//!    frame corner and the mean view's axis for the true rotation by the summed rates, a pose
//!    with `φ ≤ Φ_in` is kept, and beyond it the radius is compressed by
//!    `r_in + (r_out − r_in) tanh((r − r_in)/(r_out − r_in))`, so that `φ ≤ Φ_out`.
//!
//! The motion of frame `k` is then `a(P_{k+1}) − a(P_k)` with `a` the two steps: the planned
//! motion itself, bit for bit, while both poses lie where neither step acts.
//!
//! A sequence the simulator before issue 15 could make (at most [`super::LONG_SEQUENCE`]
//! frames, its background one canvas of at most 16384 px a side) is not bounded at all: the
//! renderer plans it as it was ([`super::SceneRenderer`]), so every such sequence keeps its
//! bytes. The others are bounded ([`Leash::for_sequence`]):
//! - short sequences that simulator failed on (it did so near 0.8 rad of pan, where its
//!   background grew past 16384 px): `A = 0.5`, `Φ_in = 79°`, `Φ_out = 83°`, about the
//!   largest pose the short cases of the project reach (0.49 rad in one component: a 1
//!   px/frame pan of 48 frames at 192²; `φ = 78.4°`: courtyard4 at 192², seed 3);
//! - longer sequences: `A = 0.3`, `Φ_in = 70°`, `Φ_out = 75°`: about what a hand-held clip of
//!   100 frames reaches (courtyard1 at 512²: 0.26 rad), so that a long sequence keeps the view
//!   and the memory of a short one (the plane is seen at most 3.9 times foreshortened);
//! - the walls (step 3): `S = 0.7` and no `ρ_max` in short sequences (the follow preset's view
//!   reaches ρ = 18 by its last frame, seed 1, its corner past the horizon), where the short
//!   cases reach at most `|s| = 0.48` (the zoom case; 0.46 for the follow preset, seeds 1 to
//!   4); `S = 0.5`, `ρ_max = 5.7` (80°: the padded frame's corner reaches 77° where `Φ_out`
//!   holds the frame's) in long ones.
//!
//! Both steps act on the summed rates, a proxy of the pose: composing eq. 1's small motions is
//! not composing rotations. Each frame's eq. 1 is the first-order step of a rotation, so the
//! view drifts by the second-order terms, `−½ ω² (DV) V` per frame whatever the sign of `ω`:
//! a pan swept back and forth shrinks the plane (by `e^{−0.5}` over 2000 frames of a 0.6
//! px/frame pan at 64², where `ω` = 0.019 rad/frame; by `e^{−0.03}` at 512²), a roll magnifies
//! it. So a third step, [`steady`], follows the renderer's own coordinate map (the same map,
//! carried by the same motions) and holds two *walls*: where the log scale `s` of the map at
//! the frame centre leaves `[−S, S]`, or the largest distance `ρ` (in units of `N`) from the
//! mean view's axis point of the scene points the padded frame sees exceeds `ρ_max`, it adds
//! a forward translation `T_z/Z = 0.05 · excess` (at most 0.005 per frame) that zooms back.
//! The walls are far from where the first two steps take the pose, so they only catch drift.
//! What they do not hold is the drift's anisotropy (a pan stretches the plane twice as fast
//! across as along its axis; eq. 1 has no term that undoes that at the frame centre): over
//! 2000 frames of that 64² pan the plane is stretched 1.4 : 1, which grows as `Σ ω²`.
//!
//! The follow camera's pose is bounded through its object instead ([`super::follow`]); it has
//! the walls too.

use crate::motion::RigidMotion;

/// The bounds of a sequence's camera (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Bounds {
    /// `A`: the half-width, per pose component, of the band where the fold is the identity.
    pub band: f64,
    /// `Φ_in`: the largest corner-ray angle kept as planned, radians.
    pub phi_in: f64,
    /// `Φ_out`: the corner-ray angle the squashed rotation stays below, radians.
    pub phi_out: f64,
}

impl Bounds {
    /// Bounded sequences of at most [`super::LONG_SEQUENCE`] frames (module docs).
    pub const SHORT: Bounds = Bounds {
        band: 0.5,
        phi_in: 79.0 * std::f64::consts::PI / 180.0,
        phi_out: 83.0 * std::f64::consts::PI / 180.0,
    };
    /// Longer sequences (module docs).
    pub const LONG: Bounds = Bounds {
        band: 0.3,
        phi_in: 70.0 * std::f64::consts::PI / 180.0,
        phi_out: 75.0 * std::f64::consts::PI / 180.0,
    };

    /// `B`: half the planned motion over which the fold turns.
    pub fn turn(&self) -> f64 {
        0.1 * self.band
    }

    /// The bounds of a bounded sequence of `frames` frames.
    pub fn of(frames: usize) -> Bounds {
        if frames <= super::LONG_SEQUENCE {
            Bounds::SHORT
        } else {
            Bounds::LONG
        }
    }
}

/// The walls of module docs step 3.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Walls {
    /// `S`: the largest log scale of the view at the frame centre, either way.
    pub scale: f64,
    /// `ρ_max`: the largest distance from the mean view's axis point of a scene point the
    /// padded frame sees, in units of `N`.
    pub radius: f64,
}

impl Walls {
    /// The walls of a bounded sequence of `frames` frames (module docs).
    pub fn of(frames: usize) -> Walls {
        if frames <= super::LONG_SEQUENCE {
            Walls {
                scale: 0.7,
                radius: f64::INFINITY,
            }
        } else {
            Walls {
                scale: 0.5,
                radius: 5.7,
            }
        }
    }
}

/// The walls' gain: the forward translation per frame per unit of excess.
const WALL_GAIN: f64 = 0.05;
/// The largest forward translation a wall adds per frame.
const WALL_CAP: f64 = 0.005;

/// Step 3 of the module docs, frame by frame: the renderer's coordinate map carried through
/// the motions, and the walls' zoom added to them.
pub(crate) struct Steady {
    walls: Walls,
    n: f64,
    c0: [f64; 2],
    map: super::camera::PullbackMap,
}

impl Steady {
    /// For a sequence of `frames` frames of `rows × cols` pixels whose renderer carries a map
    /// padded by `margin`.
    pub(crate) fn new(rows: usize, cols: usize, margin: usize, frames: usize) -> Self {
        Steady {
            walls: Walls::of(frames),
            n: crate::motion::normalisation_px(rows, cols),
            c0: [0.5 * (cols as f64 - 1.0), 0.5 * (rows as f64 - 1.0)],
            map: super::camera::PullbackMap::identity(rows, cols, margin, 1.0),
        }
    }

    /// The forward translation the walls add to the next motion (0 where none acts).
    pub(crate) fn zoom(&self) -> f64 {
        let (s, r) = self.map.view_size(self.c0, self.n);
        let mut excess = (s - self.walls.scale).max(0.0) - (-self.walls.scale - s).max(0.0);
        if r > self.walls.radius {
            excess += (r / self.walls.radius).ln();
        }
        (WALL_GAIN * excess).clamp(-WALL_CAP, WALL_CAP)
    }

    /// Carries the map through the motion `m` (with the walls' zoom already in it).
    pub(crate) fn advance(&mut self, m: &RigidMotion) {
        self.map.advance(m);
    }
}

/// Step 3 of the module docs on a whole sequence of `frames` frames of `rows × cols` pixels
/// whose renderer carries a map padded by `margin`: a motion is left as it is where no wall
/// acts.
pub(crate) fn steady(motions: &mut [RigidMotion], rows: usize, cols: usize, margin: usize, frames: usize) {
    let mut s = Steady::new(rows, cols, margin, frames);
    for m in motions.iter_mut() {
        let tz = s.zoom();
        if tz != 0.0 {
            m.t_over_z[2] += tz;
        }
        s.advance(m);
    }
}

/// The fold `g` of module docs step 1 with band `a` and turn `b`: the identity on `[−a, a]`,
/// periodic with period `4(a + b)`, slope ±1 between the turns, `C¹`.
pub(crate) fn fold(x: f64, a: f64, b: f64) -> f64 {
    if (-a..=a).contains(&x) {
        return x;
    }
    let period = 4.0 * (a + b);
    let y = (x + a).rem_euclid(period);
    let turn = |u: f64| (2.0 * b / std::f64::consts::PI) * (std::f64::consts::PI * u / (2.0 * b)).sin();
    if y <= 2.0 * a {
        y - a
    } else if y <= 2.0 * a + 2.0 * b {
        a + turn(y - 2.0 * a)
    } else if y <= 4.0 * a + 2.0 * b {
        a - (y - 2.0 * a - 2.0 * b)
    } else {
        -a - turn(y - 4.0 * a - 2.0 * b)
    }
}

/// Bounds the pose of an `rows × cols` camera (module docs).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Leash {
    /// The frame's corner ray `(x, y)` in units of `N` (eq. 1's normalised coordinates).
    corner: [f64; 2],
    bounds: Bounds,
}

impl Leash {
    /// The leash of an `rows × cols` camera with the given bounds.
    pub(crate) fn new(rows: usize, cols: usize, bounds: Bounds) -> Self {
        let n = crate::motion::normalisation_px(rows, cols);
        Leash {
            corner: [0.5 * cols as f64 / n, 0.5 * rows as f64 / n],
            bounds,
        }
    }

    /// The leash of a sequence of `frames` frames of `rows × cols` pixels (module docs).
    pub(crate) fn for_sequence(rows: usize, cols: usize, frames: usize) -> Self {
        Leash::new(rows, cols, Bounds::of(frames))
    }

    /// `φ`: the largest angle between the mean view's axis and a ray through one of the frame's
    /// corners, for the camera turned by the rotation vector `w` (Rodrigues' formula). π/2 or
    /// more: a corner sees the horizon or beyond.
    pub(crate) fn corner_angle(&self, w: [f64; 3]) -> f64 {
        let theta = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
        // The z-row of the rotation matrix: R_z · r is the ray's component along the axis.
        let row = if theta < 1e-12 {
            [0.0, 0.0, 1.0]
        } else {
            let k = [w[0] / theta, w[1] / theta, w[2] / theta];
            let (s, c) = theta.sin_cos();
            [
                k[2] * k[0] * (1.0 - c) - k[1] * s,
                k[2] * k[1] * (1.0 - c) + k[0] * s,
                c + k[2] * k[2] * (1.0 - c),
            ]
        };
        let [cx, cy] = self.corner;
        let norm = (cx * cx + cy * cy + 1.0).sqrt();
        let mut worst = 0.0f64;
        for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
            let z = (row[0] * sx * cx + row[1] * sy * cy + row[2]) / norm;
            worst = worst.max(z.clamp(-1.0, 1.0).acos());
        }
        worst
    }

    /// The radius along the direction `(dx, dy)` (unit) at roll `roll` where the corner
    /// angle reaches `phi` (bisection to 1e-12 rad; the angle grows along the ray up to π/2).
    fn radius(&self, dx: f64, dy: f64, roll: f64, phi: f64) -> f64 {
        let (mut lo, mut hi) = (0.0, std::f64::consts::FRAC_PI_2);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.corner_angle([mid * dx, mid * dy, roll]) <= phi {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// Step 2 of the module docs on the rotation pair `(wx, wy)` at roll `roll`: the pair
    /// itself where its corner angle is at most `Φ_in`, else scaled radially below `Φ_out`.
    pub(crate) fn squash(&self, wx: f64, wy: f64, roll: f64) -> (f64, f64) {
        let Bounds { phi_in, phi_out, .. } = self.bounds;
        if self.corner_angle([wx, wy, roll]) <= phi_in {
            return (wx, wy);
        }
        let r = wx.hypot(wy);
        let (dx, dy) = (wx / r, wy / r);
        let r_in = self.radius(dx, dy, roll, phi_in);
        let r_out = self.radius(dx, dy, roll, phi_out);
        let span = (r_out - r_in).max(1e-12);
        let s = r_in + span * ((r - r_in) / span).tanh();
        (s * dx, s * dy)
    }

    /// The pose the camera takes for the planned pose `p` (`ω` then `T/Z`), and whether it is
    /// `p` itself.
    fn bound(&self, p: &[f64; 6]) -> ([f64; 6], bool) {
        let (a, b) = (self.bounds.band, self.bounds.turn());
        let mut q = p.map(|x| fold(x, a, b));
        let folded = p.iter().any(|x| x.abs() > a);
        let (wx, wy) = self.squash(q[0], q[1], q[2]);
        let squashed = (wx, wy) != (q[0], q[1]);
        (q[0], q[1]) = (wx, wy);
        (q, !(folded || squashed))
    }

    /// Bounds a planned sequence of motions in place (module docs): a motion whose poses
    /// before and after are both kept as planned is left as it is.
    pub(crate) fn apply(&self, motions: &mut [RigidMotion]) {
        let mut planned = [0.0f64; 6];
        let (mut actual, mut kept) = self.bound(&planned);
        for m in motions.iter_mut() {
            for (p, r) in planned.iter_mut().zip(m.omega.iter().chain(&m.t_over_z)) {
                *p += r;
            }
            let (next, next_kept) = self.bound(&planned);
            if !(kept && next_kept) {
                let d: Vec<f64> = next.iter().zip(&actual).map(|(a, b)| a - b).collect();
                *m = RigidMotion {
                    omega: [d[0], d[1], d[2]],
                    t_over_z: [d[3], d[4], d[5]],
                };
            }
            (actual, kept) = (next, next_kept);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fold_is_the_identity_in_its_band_and_bounded_and_continuous_outside() {
        let (a, b) = (Bounds::SHORT.band, Bounds::SHORT.turn());
        for x in [-0.5, -0.2, 0.0, 0.31, 0.5] {
            assert_eq!(fold(x, a, b), x);
        }
        let top = a + 2.0 * b / std::f64::consts::PI;
        let mut prev = fold(-10.0, a, b);
        let h = 1e-4;
        for i in 1..200_000 {
            let x = -10.0 + i as f64 * h;
            let y = fold(x, a, b);
            // Bounded by the turn's apex; slope at most 1 (to rounding, 1e-6 of a step):
            // continuous.
            assert!(y.abs() <= top + 1e-12, "{x}: {y}");
            assert!((y - prev).abs() <= h * (1.0 + 1e-6), "{x}: {prev} → {y}");
            prev = y;
        }
        // Periodic, and the sweep back crosses the mean view (at slope −1) half a period on.
        let p = 4.0 * (a + b);
        assert!((fold(0.3 + p, a, b) - 0.3).abs() < 1e-12);
        assert!((fold(a + 2.0 * b, a, b) - a).abs() < 1e-12);
        assert!(fold(2.0 * a + 2.0 * b, a, b).abs() < 1e-12);
    }

    #[test]
    fn corner_angle_is_the_geometry_of_the_frame() {
        let l = Leash::new(100, 100, Bounds::SHORT);
        // Square frame: the corner ray is atan(√2) = 54.7° off the axis.
        let c = (2.0f64).sqrt().atan();
        assert!((l.corner_angle([0.0; 3]) - c).abs() < 1e-12);
        // A pan by θ tips the far corners' rays (1, ±1, 1)/√3 to a z-component of
        // √2·cos(45° + θ)/√3.
        let t = 0.3;
        let far = ((std::f64::consts::FRAC_PI_4 + t).cos() * (2.0f64 / 3.0).sqrt()).acos();
        assert!(
            (l.corner_angle([0.0, t, 0.0]) - far).abs() < 1e-9,
            "{}",
            l.corner_angle([0.0, t, 0.0])
        );
        // Squash: untouched inside, below Φ_out however far outside.
        assert_eq!(l.squash(0.1, -0.2, 0.0), (0.1, -0.2));
        for r in [0.5, 0.8, 2.0, 30.0] {
            let (x, y) = l.squash(r * 0.6, r * 0.8, 0.1);
            // The bisection finds the radius to 1e-12 rad, from below.
            assert!(l.corner_angle([x, y, 0.1]) <= Bounds::SHORT.phi_out + 1e-9, "{r}");
        }
    }

    #[test]
    fn a_long_pan_sweeps_back_and_forth_and_short_ones_are_untouched() {
        let m = RigidMotion {
            omega: [0.0, 0.02, 0.0],
            t_over_z: [0.0; 3],
        };
        // 24 frames: 0.46 rad, inside the short band.
        let mut short = vec![m; 23];
        Leash::for_sequence(96, 96, 24).apply(&mut short);
        assert!(short.iter().all(|x| *x == m));
        for (frames, bounds) in [(100, Bounds::SHORT), (2000, Bounds::LONG)] {
            let mut long = vec![m; frames - 1];
            Leash::for_sequence(96, 96, frames).apply(&mut long);
            let mut pose = 0.0f64;
            let (mut lo, mut hi) = (0.0f64, 0.0f64);
            for x in &long {
                pose += x.omega[1];
                (lo, hi) = (lo.min(pose), hi.max(pose));
                // Never faster than planned (to rounding).
                assert!(x.omega[1].abs() <= 0.02 + 1e-12);
            }
            let top = bounds.band + 2.0 * bounds.turn() / std::f64::consts::PI;
            // Summed in f64 over at most 2000 frames: rounding far below 1e-9. The pan reaches
            // the band and sweeps back past the mean view.
            assert!(hi <= top + 1e-9 && hi > bounds.band && lo < 0.0, "{frames}: {lo} {hi}");
            if frames == 2000 {
                assert!(lo < -bounds.band, "{lo}");
            }
        }
    }
}
