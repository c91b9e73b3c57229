//! Moving objects: small textured vehicle-like sprites on smooth paths.
//!
//! An object is a rigid sprite (a rounded body with windows, roof and wheels) lying on the
//! reference plane. In frame `k` it has a centre `c_k`, a heading `θ_k` (its direction of
//! travel, radians, `x` right and `y` down) and a scale `s_k`. From frame to frame it is carried
//! by the camera (the translation, rotation and scale of eq. 1's flow around its centre, from
//! the flow's Jacobian there) and drives `speed_px · s_k` along its heading, which turns
//! smoothly (two slow sinusoids of at most `turn_rad` per frame); an approaching object also
//! grows by the factor `g = growth^(1/(2(T−1)))` per frame, so that its area is `growth` times
//! larger at the last of `T` frames than at the first (apart from the camera's own zoom). So
//! the map from frame `k` to `k + 1` on the object is the similarity
//! `y ↦ c_{k+1} + (s_{k+1}/s_k) R(θ_{k+1} − θ_k) (y − c_k)`, which is its true flow: the
//! expansion included.
//!
//! Paths are placed so that their extent is centred in the frame (an object crossing the
//! whole frame starts and ends near the edges), except on [`ObjectPaths::Crossing`] (objects
//! 1 and 2 meet at the frame centre at the middle frame) and for the object a
//! [`super::CameraMode::Follow`] camera follows (it starts at the frame centre).

use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::error::{check_range, Error};
use super::seeds::{self, Stream};
use crate::motion::RigidMotion;

/// How the objects' paths are laid out.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ObjectPaths {
    /// Every object starts with a random heading and turns smoothly; its path's extent is
    /// centred in the frame, then moved by a random part of the room left. Default.
    #[default]
    Random,
    /// Two objects cross (the tracker's identity test): object 1 drives right and object 2
    /// left on straight lines (no turning), `offset_widths` sprite widths apart across their
    /// headings, meeting at the frame centre at the middle frame `(T − 1)/2` (rounded down).
    /// Object 2 is drawn over object 1 throughout (the occlusion order is the id order).
    /// Needs at least 2 objects; objects 3 and on take random paths.
    Crossing {
        /// Distance between the two lines, in sprite widths, in `[0, 10]`: 0 puts them on one
        /// line (object 2 hides object 1 at the crossing, and object 1 loses its box there);
        /// below 1 their sprites overlap as they pass. Default 0.6 (object 1 stays more than
        /// half visible, so both are boxed, with boxes that overlap).
        offset_widths: f64,
    },
}

impl ObjectPaths {
    /// [`ObjectPaths::Crossing`] with its default offset.
    pub const CROSSING: ObjectPaths = ObjectPaths::Crossing { offset_widths: 0.6 };

    fn is_random(&self) -> bool {
        *self == ObjectPaths::Random
    }
}

fn one() -> f64 {
    1.0
}

fn is_one(x: &f64) -> bool {
    *x == 1.0
}

/// Object parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectParams {
    /// Number of objects, 0 to 250. Default 1 (the paper's remote-control car).
    pub count: usize,
    /// Sprite `[length, width]` in pixels (length along the heading), each > 0; its
    /// diagonal must fit in the frame. Default `[20, 12]` (about the paper's car at 512²).
    pub size_px: [f64; 2],
    /// Speed over the ground in px/frame, in `[0, 50]`. Default 1. Slow objects (0.3) are the
    /// hard case.
    pub speed_px: f64,
    /// Largest turn rate, rad/frame, in `[0, 0.5]`. Default 0.02.
    pub turn_rad: f64,
    /// Area at the last frame over the area at the first, from the object's own approach
    /// (> 1) or retreat (< 1) (module docs; a zooming camera scales it further), in
    /// `[0.01, 100]`; the grown sprite's diagonal must fit in the frame. Default 1 (a
    /// constant size); 10 takes an object from 1 % to 10 % of the frame. Not written to
    /// `scene.json` when 1.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub growth: f64,
    /// The layout of the paths. Default [`ObjectPaths::Random`] (not written to `scene.json`).
    #[serde(default, skip_serializing_if = "ObjectPaths::is_random")]
    pub paths: ObjectPaths,
}

impl Default for ObjectParams {
    fn default() -> Self {
        ObjectParams {
            count: 1,
            size_px: [20.0, 12.0],
            speed_px: 1.0,
            turn_rad: 0.02,
            growth: 1.0,
            paths: ObjectPaths::Random,
        }
    }
}

impl ObjectParams {
    pub(crate) fn validate(&self, rows: usize, cols: usize) -> Result<(), Error> {
        if self.count > 250 {
            return Err(Error::invalid("objects", self.count, "at most 250 objects"));
        }
        for s in self.size_px {
            if !(s.is_finite() && s > 0.0) {
                return Err(Error::invalid(
                    "object_size",
                    format!("{}×{}", self.size_px[0], self.size_px[1]),
                    "both sides must be > 0",
                ));
            }
        }
        if self.size_px[0].hypot(self.size_px[1]) > rows.min(cols) as f64 {
            return Err(Error::ObjectTooLarge {
                object_w: self.size_px[0],
                object_h: self.size_px[1],
                frame_w: cols,
                frame_h: rows,
            });
        }
        check_range("object_speed", self.speed_px, 0.0, 50.0)?;
        check_range("object_turn", self.turn_rad, 0.0, 0.5)?;
        check_range("object_growth", self.growth, 0.01, 100.0)?;
        let lin = self.linear_growth();
        if self.size_px[0].hypot(self.size_px[1]) * lin > rows.min(cols) as f64 {
            return Err(Error::invalid(
                "object_growth",
                self.growth,
                format!(
                    "the {}×{} px object would grow to {:.0}×{:.0} px, whose diagonal does not fit in the {cols}×{rows} frame",
                    self.size_px[0],
                    self.size_px[1],
                    self.size_px[0] * lin,
                    self.size_px[1] * lin
                ),
            ));
        }
        if let ObjectPaths::Crossing { offset_widths } = self.paths {
            if self.count < 2 {
                return Err(Error::invalid(
                    "paths",
                    "crossing",
                    format!("needs at least 2 objects, not {}", self.count),
                ));
            }
            check_range("crossing_offset", offset_widths, 0.0, 10.0)?;
        }
        Ok(())
    }

    /// The largest linear scale the object's own growth reaches: `sqrt(growth)`, at least 1
    /// (exactly 1.0 without growth).
    pub(crate) fn linear_growth(&self) -> f64 {
        if self.growth > 1.0 {
            self.growth.sqrt()
        } else {
            1.0
        }
    }

    /// The scale factor per frame `g = growth^(1/(2(frames − 1)))` (module docs); exactly 1.0
    /// without growth, so that the paths are those of a scene without the option, bit for bit.
    pub(crate) fn growth_per_frame(&self, frames: usize) -> f64 {
        if self.growth == 1.0 || frames < 2 {
            1.0
        } else {
            self.growth.powf(0.5 / (frames - 1) as f64)
        }
    }
}

/// Where an object is in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObjectState {
    /// Centre `(x, y)`, frame pixels.
    pub centre: [f64; 2],
    /// Heading, radians (0: moving right, π/2: moving down).
    pub heading: f64,
    /// Scale of the sprite (1 at frame 0; changes with zoom).
    pub scale: f64,
}

/// One object: its look and its state in every frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectPath {
    /// Identifier, ≥ 1 (as in `gt.txt`).
    pub id: u64,
    /// Sprite length, px at scale 1.
    pub length_px: f64,
    /// Sprite width, px at scale 1.
    pub width_px: f64,
    /// Body grey level.
    pub body: f32,
    /// Grey level offset of the windows (opposite sign to the body's contrast).
    pub detail: f32,
    /// State per frame, from [`ObjectPath::first_frame`] on: through the last frame for an
    /// object that stays in the scene, through the frame after the last it is drawn in for one
    /// that leaves it (its motion to that frame is its true flow).
    pub states: Vec<ObjectState>,
    /// The first frame the object is in: 0, except for the objects that replace those that
    /// left the view in a long sequence ([`super::lifecycle`]). Not written to `scene.json`
    /// when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub first_frame: usize,
    /// The first frame it is no longer drawn in, when it leaves the scene before the end (long
    /// sequences only). Not written to `scene.json` when it stays.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub left_at: Option<usize>,
    /// `[start, end)`: the frames where it counts as in view, the only ones where it can have a
    /// box (long sequences: from the first frame at least half its sprite lies in the frame to
    /// the first one after that where less than half does). `None`: every frame it is drawn in
    /// (short sequences, where it gets a box wherever it is at least half visible). Not written
    /// to `scene.json` when `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub in_view: Option<[usize; 2]>,
    /// Which label its pixels get: [`super::LABEL_OBJECT0`] + the slot. `None`: `id − 1` (every
    /// object of a short sequence, and the first objects of a long one). Not written to
    /// `scene.json` when `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slot: Option<u8>,
}

fn is_zero(x: &usize) -> bool {
    *x == 0
}

/// Coverage of `[lo, hi]` at `x` (sprite units) with smooth edges: a logistic profile close
/// to a step blurred by a Gaussian of `DETAIL_SIGMA` units (as the background's shapes), so
/// the details are band-limited and resample well.
#[inline]
fn band(x: f64, lo: f64, hi: f64) -> f64 {
    1.0 / (1.0 + (-1.702 * (x - lo).min(hi - x) / DETAIL_SIGMA).exp())
}

/// Width of the antialiased silhouette (a linear ramp), sprite units: 1 px at scale 1.
/// Edges are defined in sprite units, not pixels, so the sprite maps onto itself exactly
/// under its similarity.
const EDGE: f64 = 1.0;
/// Blur of the details' edges (windows, roof, wheels), sprite units.
const DETAIL_SIGMA: f64 = 0.8;

impl ObjectPath {
    /// Its state in frame `k`, if it has one ([`ObjectPath::states`]).
    pub fn state(&self, k: usize) -> Option<&ObjectState> {
        k.checked_sub(self.first_frame).and_then(|i| self.states.get(i))
    }

    /// Whether it is drawn in frame `k`.
    pub fn drawn(&self, k: usize) -> bool {
        k >= self.first_frame && k < self.left_at.unwrap_or(self.first_frame + self.states.len())
    }

    /// Whether it can have a box in frame `k` ([`ObjectPath::in_view`]).
    pub fn can_box(&self, k: usize) -> bool {
        self.drawn(k) && self.in_view.is_none_or(|[a, b]| a <= k && k < b)
    }

    /// The label offset of its pixels ([`ObjectPath::slot`]).
    pub fn label_slot(&self) -> u8 {
        self.slot.unwrap_or_else(|| (self.id - 1) as u8)
    }

    /// Half the diagonal of the sprite in frame `k`, plus a pixel: every covered pixel lies
    /// within this distance of the centre.
    ///
    /// # Panics
    /// If the object has no state in frame `k`.
    pub fn reach(&self, k: usize) -> f64 {
        self.reach_at(&self.states[k - self.first_frame])
    }

    /// `[c0, c1, r0, r1]`: the whole-pixel columns `c0..=c1` and rows `r0..=r1` within
    /// [`ObjectPath::reach`] of its centre in frame `k`, which hold every pixel it covers.
    ///
    /// # Panics
    /// If the object has no state in frame `k`.
    pub fn pixel_span(&self, k: usize) -> [i64; 4] {
        let st = &self.states[k - self.first_frame];
        let reach = self.reach_at(st);
        [
            (st.centre[0] - reach).floor() as i64,
            (st.centre[0] + reach).ceil() as i64,
            (st.centre[1] - reach).floor() as i64,
            (st.centre[1] + reach).ceil() as i64,
        ]
    }

    fn reach_at(&self, st: &ObjectState) -> f64 {
        0.5 * (self.length_px * self.length_px + self.width_px * self.width_px).sqrt() * st.scale + 1.0
    }

    /// `(alpha, grey)` of the sprite at frame point `(x, y)` in frame `k`; alpha is 0 outside.
    ///
    /// # Panics
    /// If the object has no state in frame `k`.
    #[inline]
    pub fn sample(&self, k: usize, x: f64, y: f64) -> (f32, f32) {
        let st = &self.states[k - self.first_frame];
        let (dx, dy) = (x - st.centre[0], y - st.centre[1]);
        let reach = self.reach_at(st);
        if dx.abs() > reach || dy.abs() > reach {
            return (0.0, 0.0);
        }
        let (c, s) = (st.heading.cos(), st.heading.sin());
        let px = st.scale; // px per sprite unit
        let a = (dx * c + dy * s) / px;
        let b = (-dx * s + dy * c) / px;
        let (l, w) = (self.length_px, self.width_px);
        // Rounded-rectangle body: signed distance, in sprite units, then antialiasing.
        let r = 0.25 * w;
        let (qx, qy) = (a.abs() - (0.5 * l - r), b.abs() - (0.5 * w - r));
        let d = qx.max(0.0).hypot(qy.max(0.0)) + qx.max(qy).min(0.0) - r;
        let alpha = (0.5 - d / EDGE).clamp(0.0, 1.0);
        if alpha <= 0.0 {
            return (0.0, 0.0);
        }
        let windshield = band(a, 0.12 * l, 0.28 * l) * band(b, -0.38 * w, 0.38 * w);
        let rear = band(a, -0.40 * l, -0.30 * l) * band(b, -0.34 * w, 0.34 * w);
        let roof = band(a, -0.26 * l, 0.08 * l) * band(b, -0.30 * w, 0.30 * w);
        let wheels = band(a.abs(), 0.22 * l, 0.38 * l) * band(b.abs(), 0.40 * w, 0.60 * w);
        let detail = f64::from(self.detail);
        let mut g = f64::from(self.body) + detail * (windshield + 0.7 * rear) + 0.3 * detail * roof;
        g += wheels * (20.0 - g);
        (alpha as f32, g as f32)
    }

    /// The true displacement from frame `k` to `k + 1` of the sprite point at `(x, y)`.
    ///
    /// # Panics
    /// If the object has no state in frame `k` or `k + 1`.
    pub fn flow_at(&self, k: usize, x: f64, y: f64) -> (f64, f64) {
        let i = k - self.first_frame;
        similarity_flow(&self.states[i], &self.states[i + 1], x, y)
    }
}

/// The displacement of the point at `(x, y)` under the similarity that takes state `a` to
/// state `b` (module docs).
pub(crate) fn similarity_flow(a: &ObjectState, b: &ObjectState, x: f64, y: f64) -> (f64, f64) {
    let f = b.scale / a.scale;
    let t = b.heading - a.heading;
    let (c, s) = (t.cos(), t.sin());
    let (dx, dy) = (x - a.centre[0], y - a.centre[1]);
    let nx = b.centre[0] + f * (c * dx - s * dy);
    let ny = b.centre[1] + f * (s * dx + c * dy);
    (nx - x, ny - y)
}

/// The camera-induced change of a small object at `(x, y)`: displacement, rotation (half the
/// curl of the flow) and relative scale change (half the divergence), by central differences.
pub(crate) fn camera_similarity(m: &RigidMotion, x: f64, y: f64, rows: usize, cols: usize) -> ((f64, f64), f64, f64) {
    let h = 0.5;
    let (u, v) = m.flow_at(x, y, rows, cols, 1.0);
    let (uxp, vxp) = m.flow_at(x + h, y, rows, cols, 1.0);
    let (uxm, vxm) = m.flow_at(x - h, y, rows, cols, 1.0);
    let (uyp, vyp) = m.flow_at(x, y + h, rows, cols, 1.0);
    let (uym, vym) = m.flow_at(x, y - h, rows, cols, 1.0);
    let (ux, vx) = ((uxp - uxm) / (2.0 * h), (vxp - vxm) / (2.0 * h));
    let (uy, vy) = ((uyp - uym) / (2.0 * h), (vyp - vym) / (2.0 * h));
    ((u, v), 0.5 * (vx - uy), 0.5 * (ux + vy))
}

/// One frame of an object's path: carried by the camera motion `m`, driving `speed` (times
/// its scale) along its heading, turning by `turn` and growing by `grow` (module docs).
pub(crate) fn step(
    st: &ObjectState,
    m: &RigidMotion,
    speed: f64,
    turn: f64,
    grow: f64,
    rows: usize,
    cols: usize,
) -> ObjectState {
    let ((u, v), rot, div) = camera_similarity(m, st.centre[0], st.centre[1], rows, cols);
    let (c, s) = (st.heading.cos(), st.heading.sin());
    ObjectState {
        centre: [
            st.centre[0] + u + speed * st.scale * c,
            st.centre[1] + v + speed * st.scale * s,
        ],
        heading: st.heading + rot + turn,
        // `grow` is exactly 1.0 without growth: the product is then bit-identical.
        scale: st.scale * (1.0 + div) * grow,
    }
}

/// Steps an object's state through the motions from a start state.
fn walk(
    start: ObjectState,
    motions: &[RigidMotion],
    speed: f64,
    turn: &dyn Fn(usize) -> f64,
    grow: f64,
    rows: usize,
    cols: usize,
) -> Vec<ObjectState> {
    let mut states = vec![start];
    for (k, m) in motions.iter().enumerate() {
        let next = step(&states[k], m, speed, turn(k), grow, rows, cols);
        states.push(next);
    }
    states
}

/// The random choices of one object (stream [`Stream::Objects`], item `i`): its initial
/// heading, its turning, its look and where its path lies in the room left.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Look {
    /// Initial heading, radians.
    pub heading: f64,
    periods: [f64; 2],
    phases: [f64; 2],
    body: f64,
    detail: f32,
    jitter: [f64; 2],
}

impl Look {
    /// Draws object `i`'s choices (in the order the simulator has always drawn them, so that
    /// every scene keeps its objects).
    pub(crate) fn draw(i: usize, seed: u64) -> Self {
        let mut rng = seeds::rng(seed, Stream::Objects, i as u64, 0);
        let heading = rng.random_range(0.0..std::f64::consts::TAU);
        let periods = [rng.random_range(40.0..120.0), rng.random_range(15.0..40.0)];
        let phases = [
            rng.random_range(0.0..std::f64::consts::TAU),
            rng.random_range(0.0..std::f64::consts::TAU),
        ];
        let dark = rng.random_bool(0.5);
        let body = if dark {
            rng.random_range(35.0..55.0)
        } else {
            rng.random_range(200.0..220.0)
        };
        let detail = if dark { 90.0 } else { -80.0 };
        let jitter = [rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5)];
        Look {
            heading,
            periods,
            phases,
            body,
            detail,
            jitter,
        }
    }

    /// The turn from frame `k` to `k + 1`, at most `turn_rad`.
    pub(crate) fn turn(&self, turn_rad: f64) -> impl Fn(usize) -> f64 {
        let ([p1, p2], [f1, f2]) = (self.periods, self.phases);
        move |k: usize| {
            let t = k as f64;
            turn_rad
                * (0.6 * (std::f64::consts::TAU * t / p1 + f1).sin()
                    + 0.4 * (std::f64::consts::TAU * t / p2 + f2).sin())
        }
    }
}

/// The frame centre `((W − 1)/2, (H − 1)/2)`.
pub(crate) fn frame_centre(rows: usize, cols: usize) -> [f64; 2] {
    [0.5 * (cols as f64 - 1.0), 0.5 * (rows as f64 - 1.0)]
}

/// The states of object `i` (its look `look`, its turns `turn`) in frames `0..=motions.len()`,
/// laid out over those frames: centred in the frame, or crossing for objects 1 and 2 of
/// [`ObjectPaths::Crossing`].
#[allow(clippy::too_many_arguments)]
pub(crate) fn laid_out(
    p: &ObjectParams,
    i: usize,
    look: &Look,
    turn: &dyn Fn(usize) -> f64,
    rows: usize,
    cols: usize,
    motions: &[RigidMotion],
    grow: f64,
) -> Vec<ObjectState> {
    match p.paths {
        ObjectPaths::Crossing { offset_widths } if i < 2 => {
            crossing_path(p, i, offset_widths, rows, cols, motions, grow)
        }
        _ => centred_path(p, look, turn, rows, cols, motions, grow),
    }
}

impl ObjectPath {
    /// Object `i` of `p` with its look and states from frame `first_frame` on.
    pub(crate) fn new(p: &ObjectParams, id: u64, look: &Look, states: Vec<ObjectState>, first_frame: usize) -> Self {
        ObjectPath {
            id,
            length_px: p.size_px[0],
            width_px: p.size_px[1],
            body: look.body as f32,
            detail: look.detail,
            states,
            first_frame,
            left_at: None,
            in_view: None,
            slot: None,
        }
    }
}

/// Plans every object's path through a sequence with the given camera motions (a short one:
/// [`super::lifecycle`] plans long ones); `followed`: object 1's states, which the follow
/// camera was planned with ([`super::follow`]).
pub(crate) fn plan(
    p: &ObjectParams,
    rows: usize,
    cols: usize,
    motions: &[RigidMotion],
    seed: u64,
    followed: Option<&[ObjectState]>,
) -> Vec<ObjectPath> {
    let grow = p.growth_per_frame(motions.len() + 1);
    (0..p.count)
        .map(|i| {
            let look = Look::draw(i, seed);
            let turn = look.turn(p.turn_rad);
            let states = match followed {
                Some(f) if i == 0 => f.to_vec(),
                _ => laid_out(p, i, &look, &turn, rows, cols, motions, grow),
            };
            ObjectPath::new(p, i as u64 + 1, &look, states, 0)
        })
        .collect()
}

/// A random path whose extent is centred in the frame, then moved by a random part of the
/// room left over (two passes: the camera's flow depends a little on position).
fn centred_path(
    p: &ObjectParams,
    look: &Look,
    turn: &dyn Fn(usize) -> f64,
    rows: usize,
    cols: usize,
    motions: &[RigidMotion],
    grow: f64,
) -> Vec<ObjectState> {
    let mut start = frame_centre(rows, cols);
    let mut states = Vec::new();
    for pass in 0..3 {
        states = walk(
            ObjectState {
                centre: start,
                heading: look.heading,
                scale: 1.0,
            },
            motions,
            p.speed_px,
            turn,
            grow,
            rows,
            cols,
        );
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for s in &states {
            for a in 0..2 {
                lo[a] = lo[a].min(s.centre[a]);
                hi[a] = hi[a].max(s.centre[a]);
            }
        }
        if pass == 2 {
            break;
        }
        let dims = [cols as f64 - 1.0, rows as f64 - 1.0];
        // The room a grown object needs (the factor is exactly 1.0 without growth).
        let margin = 0.5 * p.size_px[0].hypot(p.size_px[1]) * p.linear_growth();
        for a in 0..2 {
            let room = (dims[a] - 2.0 * margin - (hi[a] - lo[a])).max(0.0);
            let shift = if pass == 1 { look.jitter[a] * room } else { 0.0 };
            start[a] += 0.5 * dims[a] - 0.5 * (lo[a] + hi[a]) + shift;
        }
    }
    states
}

/// Object `i` (0 or 1) of [`ObjectPaths::Crossing`]: a straight path, rightwards for object 1
/// and leftwards for object 2, through the frame centre offset by half the lines' distance
/// across the heading (object 1 above, object 2 below) at the middle frame. The start is
/// found by shooting: the camera's flow depends on position, so three corrections bring the
/// middle frame's centre to its target (each leaves the error times the flow's largest
/// derivative, ≲ 0.01 for the cameras simulated).
fn crossing_path(
    p: &ObjectParams,
    i: usize,
    offset_widths: f64,
    rows: usize,
    cols: usize,
    motions: &[RigidMotion],
    grow: f64,
) -> Vec<ObjectState> {
    let mid = motions.len() / 2;
    let centre = frame_centre(rows, cols);
    let side = if i == 0 { -0.5 } else { 0.5 };
    let target = [centre[0], centre[1] + side * offset_widths * p.size_px[1]];
    let heading = if i == 0 { 0.0 } else { std::f64::consts::PI };
    let straight = |_: usize| 0.0;
    let mut start = target;
    let path = |start: [f64; 2]| {
        walk(
            ObjectState {
                centre: start,
                heading,
                scale: 1.0,
            },
            motions,
            p.speed_px,
            &straight,
            grow,
            rows,
            cols,
        )
    };
    let mut states = path(start);
    for _ in 0..3 {
        for a in 0..2 {
            start[a] += target[a] - states[mid].centre[a];
        }
        states = path(start);
    }
    states
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sprite_flow_is_the_state_similarity_and_paths_are_centred() {
        let motions = vec![
            RigidMotion {
                omega: [0.0, 0.004, 0.002],
                t_over_z: [0.0, 0.0, 0.003],
            };
            20
        ];
        let p = ObjectParams::default();
        let paths = plan(&p, 128, 160, &motions, 4, None);
        assert_eq!(paths.len(), 1);
        let o = &paths[0];
        assert_eq!(o.states.len(), 21);
        // The sprite point at the centre moves to the next centre, exactly.
        let c = o.states[3].centre;
        let (u, v) = o.flow_at(3, c[0], c[1]);
        let n = o.states[4].centre;
        assert!((c[0] + u - n[0]).abs() < 1e-12 && (c[1] + v - n[1]).abs() < 1e-12);
        // The sprite at k+1 at the displaced point looks as it did at k (rigid similarity,
        // edges included): equal up to f64 rounding of the coordinates, then f32 grey levels.
        for &(dx, dy) in &[(3.0, 1.0), (-6.0, 2.5), (0.3, -4.0), (9.6, 5.4)] {
            let (x, y) = (c[0] + dx, c[1] + dy);
            let (u, v) = o.flow_at(3, x, y);
            let (a0, g0) = o.sample(3, x, y);
            let (a1, g1) = o.sample(4, x + u, y + v);
            assert!((a0 - a1).abs() < 1e-5 && (g0 - g1).abs() < 1e-3, "{a0} {a1} {g0} {g1}");
        }
        // Zoom-in grows the sprite (the divergence of Tz/Z·N·(x, y) is 2·Tz/Z per frame).
        assert!(o.states[20].scale > 1.0 + 20.0 * 0.003 * 0.9);
        // The path's extent is centred in the frame, within the jitter's room.
        let (xs, ys): (Vec<f64>, Vec<f64>) = o.states.iter().map(|s| (s.centre[0], s.centre[1])).unzip();
        let mid = |v: &[f64]| {
            0.5 * (v.iter().copied().fold(f64::INFINITY, f64::min)
                + v.iter().copied().fold(f64::NEG_INFINITY, f64::max))
        };
        assert!((mid(&xs) - 79.5).abs() < 80.0 && (mid(&ys) - 63.5).abs() < 64.0);
        assert!(o.sample(3, c[0], c[1]).0 == 1.0);
    }
}
