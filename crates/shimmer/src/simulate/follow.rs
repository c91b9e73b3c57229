//! A camera that pans and tilts to follow object 1 ([`super::CameraMode::Follow`]).
//!
//! The followed object starts at the frame centre `c*`. Frame by frame, with the object at
//! `c_k` driving its own displacement `d_k = speed · s_k · (cos θ_k, sin θ_k)` over the ground
//! (the same step as every object, `objects::step`), the operator aims it at
//! `p_{k+1} = c_k + γ (c* − c_k) + e_k`: a correction of the fraction `γ = 1/5` of the error
//! per frame (a 5-frame time constant, 0.2 s at 25 frames/s, the lag of a person following a
//! car through a long lens) plus a smooth error `e_k` (AR(1) of RMS `speed_px`, ρ = 0.85, the
//! hand-held jitter's correlation). The camera motion is the pure rotation `(ωx, ωy)` whose
//! eq.-1 flow at `c_k` is `p_{k+1} − c_k − d_k`: with `T = 0`, `ωz = 0` and normalised
//! coordinates `(x, y) = (c_k − centre)/N`, eq. 1 reads
//! `V/N = [[x y, −(1 + x²)], [1 + y², −x y]] · (ωx, ωy)`, a 2 × 2 system of determinant
//! `1 + x² + y² > 0`, solved exactly. So the object's image position is `p_{k+1}` to rounding,
//! its motion relative to the scene is still its own `d_k`, and the background streams past
//! at about its speed; the camera flow written as truth is this motion's eq. 1, as for every
//! mode. With `speed_px = 0` the object stays at `c*`.
//!
//! A followed object drives on, so the camera would turn without end; long before a full
//! turn its view reaches the reference plane's horizon, and the simulator before issue 15
//! failed (its background canvas grew past 16384 px). A sequence that simulator could make is
//! planned as it was (`bounded = false`: an object too fast for the operator, whose camera
//! would turn more than [`MAX_ROTATION`] in a frame, is an error). Any other (long sequences,
//! and short ones it failed on) is *bounded*: once the camera's summed pan and tilt
//! `(Σωx, Σωy)` (its pose, as in [`super::leash`]) has a norm above `R`, the object steers
//! back: its turn gains up to [`STEER`] rad/frame towards the heading `atan2(Σωx, −Σωy)`,
//! along which the camera following it turns back (at the frame centre, eq. 1 gives
//! `ωy = d_x/N`, `ωx = −d_y/N` for an object displacement `d`); the operator turns at most
//! [`MAX_ROTATION`] per frame and catches up on the next frames; and the leash's walls hold
//! the view's scale ([`super::leash::Steady`]). `R` is 0.8 rad in sequences of at most
//! [`super::LONG_SEQUENCE`] frames (the simulator before failed near 1.1 rad) and in longer
//! ones `max(0.1, 0.3 − 2v/(STEER·N))` rad: the turn back, a half circle of diameter
//! `2v/STEER` px, carries the camera on by at most that over `N`, so the pose peaks near
//! 0.3 rad (the view a hand-held clip of 100 frames has) and the object drives back and
//! forth about the mean view.

use super::camera::{ar1, CameraParams};
use super::error::Error;
use super::leash::Steady;
use super::objects::{self, Look, ObjectParams, ObjectState};
use super::seeds::{self, Stream};
use crate::motion::{normalisation_px, RigidMotion};

/// `γ`: the fraction of the aiming error corrected per frame (module docs).
const GAIN: f64 = 0.2;
/// Lag-1 correlation of the operator's error (as the hand-held camera's jitter).
const RHO: f64 = 0.85;
/// The largest rotation per frame, rad: where eq. 1's small-motion flow stays invertible (as
/// [`CameraParams`]' speed limit, `N/20` px/frame).
const MAX_ROTATION: f64 = 0.05;
/// The largest extra turn of a followed object steering back, rad/frame (module docs): a
/// U-turn in 16 frames.
const STEER: f64 = 0.2;

/// `R` of the module docs for a bounded sequence of `frames` frames and an object at `speed`
/// px/frame in a frame of half-size `n`.
fn return_norm(frames: usize, speed: f64, n: f64) -> f64 {
    if frames <= super::LONG_SEQUENCE {
        0.8
    } else {
        // Turning back takes a half circle of diameter 2v/STEER px, over which the camera
        // turns on by that over N: start so that the pose peaks near 0.3.
        (0.3 - 2.0 * speed / STEER / n).max(0.1)
    }
}

/// The `frames − 1` motions of a camera following object 1 of `objects` (module docs), and
/// object 1's state in each of the `frames` frames; `margin`: the padding of the renderer's
/// map, which the leash's walls follow ([`super::leash::Steady`]); `bounded`: whether the
/// pose is bounded (module docs; without, the plan of the simulator before issue 15).
#[allow(clippy::too_many_arguments)]
pub(crate) fn trajectory(
    camera: &CameraParams,
    objects: &ObjectParams,
    rows: usize,
    cols: usize,
    frames: usize,
    seed: u64,
    margin: usize,
    bounded: bool,
) -> Result<(Vec<RigidMotion>, Vec<ObjectState>), Error> {
    if objects.count == 0 {
        return Err(Error::invalid(
            "camera",
            "follow",
            "the follow camera needs an object to follow (objects ≥ 1)",
        ));
    }
    let n = frames.saturating_sub(1);
    let norm = normalisation_px(rows, cols);
    let look = Look::draw(0, seed);
    let turn = look.turn(objects.turn_rad);
    let grow = objects.growth_per_frame(frames);
    let mut rng = seeds::rng(seed, Stream::Follow, 0, 0);
    let ex = ar1(&mut rng, n, camera.speed_px, RHO);
    let ey = ar1(&mut rng, n, camera.speed_px, RHO);
    let target = objects::frame_centre(rows, cols);
    let (cx, cy) = ((cols as f64 - 1.0) / 2.0, (rows as f64 - 1.0) / 2.0);
    let mut st = ObjectState {
        centre: target,
        heading: look.heading,
        scale: 1.0,
    };
    let mut motions = Vec::with_capacity(n);
    let mut states = Vec::with_capacity(frames);
    states.push(st);
    let limit = if bounded {
        return_norm(frames, objects.speed_px * objects.linear_growth(), norm)
    } else {
        f64::INFINITY
    };
    let mut walls = bounded.then(|| Steady::new(rows, cols, margin, frames));
    let mut pose = [0.0f64; 2];
    for k in 0..n {
        let (c, s) = (st.heading.cos(), st.heading.sin());
        let d = [objects.speed_px * st.scale * c, objects.speed_px * st.scale * s];
        let aim = [
            st.centre[0] + GAIN * (target[0] - st.centre[0]) + ex[k],
            st.centre[1] + GAIN * (target[1] - st.centre[1]) + ey[k],
        ];
        let want = [
            (aim[0] - st.centre[0] - d[0]) / norm,
            (aim[1] - st.centre[1] - d[1]) / norm,
        ];
        // eq. (1) with T = 0, ωz = 0: want = A (ωx, ωy), A = [[xy, −(1+x²)], [1+y², −xy]].
        let (x, y) = ((st.centre[0] - cx) / norm, (st.centre[1] - cy) / norm);
        let (a, b, c2, d2) = (x * y, -(1.0 + x * x), 1.0 + y * y, -x * y);
        let det = a * d2 - b * c2;
        let wx = (d2 * want[0] - b * want[1]) / det;
        let wy = (-c2 * want[0] + a * want[1]) / det;
        let rotation = wx.hypot(wy);
        if rotation.is_nan() || (rotation > MAX_ROTATION && !bounded) {
            return Err(Error::invalid(
                "object_speed",
                objects.speed_px,
                format!(
                    "the follow camera would turn {:.3} rad in frame {k} (at most {MAX_ROTATION}): the followed object is too fast for it (keep its speed, times its growth, and 4 × the camera speed under N/20 = {:.1} px/frame)",
                    rotation,
                    norm / 20.0
                ),
            ));
        }
        // Bounded: where the operator cannot keep up (an object steering back, or grown by the
        // camera's zoom) the camera turns as fast as it can (`MAX_ROTATION`) and the correction
        // catches up on the next frames.
        let (wx, wy) = if rotation > MAX_ROTATION {
            (wx * MAX_ROTATION / rotation, wy * MAX_ROTATION / rotation)
        } else {
            (wx, wy)
        };
        let mut m = RigidMotion {
            omega: [wx, wy, 0.0],
            t_over_z: [0.0; 3],
        };
        // The walls' zoom (bounded only): at the frame centre, where the object is, it moves
        // nothing; the correction of the next frames absorbs the rest.
        let tz = walls.as_ref().map_or(0.0, Steady::zoom);
        if tz != 0.0 {
            m.t_over_z[2] = tz;
        }
        if let Some(w) = &mut walls {
            w.advance(&m);
        }
        let mut turn_k = turn(k);
        if pose[0].hypot(pose[1]) > limit {
            let back = pose[0].atan2(-pose[1]);
            let d = (back - st.heading + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            turn_k += d.clamp(-STEER, STEER);
        }
        st = objects::step(&st, &m, objects.speed_px, turn_k, grow, rows, cols);
        if tz != 0.0 {
            // The walls' zoom does not grow the followed object (it lives as long as the
            // sequence, and the zoom only undoes the view's drift): it recedes as much.
            st.scale /= 1.0 + tz;
        }
        states.push(st);
        motions.push(m);
        pose = [pose[0] + wx, pose[1] + wy];
    }
    Ok((motions, states))
}
