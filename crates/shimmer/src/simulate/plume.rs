//! Dust plumes: textured, semi-transparent, expanding blobs thrown up behind every moving
//! object and fading over `life_frames` (the spray or dust that issue 14 saw tracked as extra
//! objects beside a vehicle).
//!
//! Each frame `e`, each object emits `⌊(e + 1)·rate⌋ − ⌊e·rate⌋` blobs at its rear (spread across
//! its width), each on its own random stream (`Stream::Plume`, item = object, sub-item = `e`).
//! A blob is a Gaussian puff of radius `r` (its σ, starting at `radius · width · s_e` px): its
//! alpha is `opacity · (1 − a/life) · exp(−ρ²/2) · (0.6 + 0.4 τ)` at age `a`, where `ρ` is the
//! distance to its centre in radii and `τ ∈ [0, 1]` a texture fixed in the blob's own
//! coordinates (a product of two sinusoids of random phases), cut at `ρ = 3`; its grey level is
//! `grey ± 15` (per blob) `+ 25 (τ − ½)`. It moves like a small scene object (`objects::step`'s
//! camera part: carried by the camera's flow at its centre, turned and scaled by it), drifts
//! with its own velocity, which starts at `0.3 ×` the object's (dust kicked up is carried a
//! little) plus `U(0.3, 1) · spread_px` in a random direction within 70° of straight back, and
//! decays by 15 % per frame (air drag), and grows by `1 + growth` per frame. So from frame `k`
//! to `k + 1` a blob's points move by the similarity of its two states (divergent: the radius
//! grows), as an object's do.
//!
//! The plume is drawn over the background and under the objects (dust rises behind the
//! vehicle, which is never hidden by its own plume), oldest blob first. Ground truth:
//! - it is not an object: the boxes hold the objects only, and are the same with and without
//!   the plume;
//! - a pixel where a blob dominates (its alpha exceeds the weight left to what is under it:
//!   alpha ≥ ½ over the bare background) is labelled [`super::LABEL_PLUME`], and its true flow
//!   is that blob's similarity; elsewhere the plume only veils the surface below, whose label
//!   and flow the pixel keeps;
//! - every pixel the plume covers by more than 1 % is in the occlusion mask (no surface is
//!   99 % of it), so flow scores that leave out occlusions leave out the dust, whose look also
//!   changes from frame to frame (it fades and grows) and so does not keep its brightness.

use std::collections::VecDeque;

use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::error::{check_range, Error};
use super::objects::{self, camera_similarity, ObjectPath, ObjectState};
use super::seeds::{self, Stream};
use crate::motion::RigidMotion;

/// Fraction of the object's velocity a blob keeps at emission (module docs).
const CARRY: f64 = 0.3;
/// Factor of a blob's own velocity kept from one frame to the next (air drag).
const DECAY: f64 = 0.85;
/// Half-angle of the cone of spread directions around straight back, radians (70°).
const CONE: f64 = 1.22;
/// A blob is cut at this many radii (alpha `exp(−9/2) ≈ 1 %` of its peak there).
const CUT: f64 = 3.0;

/// Dust-plume parameters ([`super::SceneParams::plume`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlumeParams {
    /// Blobs emitted per frame by each object, in `(0, 20]`. Default 2.
    pub rate: f64,
    /// Frames a blob lives, fading linearly to nothing, in `[2, 200]`. Default 15.
    pub life_frames: usize,
    /// A blob's peak opacity at emission, in `(0, 1]`. Default 0.8.
    pub opacity: f64,
    /// Mean grey level of the dust, in `[0, 255]`. Default 190 (light dust on the background's
    /// mean of 120).
    pub grey: f64,
    /// A blob's radius (Gaussian σ) at emission, in object widths, in `(0, 5]`. Default 0.4.
    pub radius: f64,
    /// Relative growth of a blob's radius per frame, in `[0, 1]`. Default 0.08 (×3.2 over
    /// 15 frames).
    pub growth: f64,
    /// Speed of the blobs' own spread at emission, px/frame, in `[0, 10]`. Default 0.6.
    pub spread_px: f64,
}

impl Default for PlumeParams {
    fn default() -> Self {
        PlumeParams {
            rate: 2.0,
            life_frames: 15,
            opacity: 0.8,
            grey: 190.0,
            radius: 0.4,
            growth: 0.08,
            spread_px: 0.6,
        }
    }
}

impl PlumeParams {
    pub(crate) fn validate(&self) -> Result<(), Error> {
        if !(self.rate.is_finite() && self.rate > 0.0 && self.rate <= 20.0) {
            return Err(Error::invalid(
                "dust.rate",
                self.rate,
                "must lie in (0, 20] blobs per frame",
            ));
        }
        if !(2..=200).contains(&self.life_frames) {
            return Err(Error::invalid(
                "dust.life_frames",
                self.life_frames,
                "must lie in [2, 200] frames",
            ));
        }
        if !(self.opacity.is_finite() && self.opacity > 0.0 && self.opacity <= 1.0) {
            return Err(Error::invalid("dust.opacity", self.opacity, "must lie in (0, 1]"));
        }
        check_range("dust.grey", self.grey, 0.0, 255.0)?;
        if !(self.radius.is_finite() && self.radius > 0.0 && self.radius <= 5.0) {
            return Err(Error::invalid(
                "dust.radius",
                self.radius,
                "must lie in (0, 5] object widths",
            ));
        }
        check_range("dust.growth", self.growth, 0.0, 1.0)?;
        check_range("dust.spread_px", self.spread_px, 0.0, 10.0)?;
        Ok(())
    }
}

/// One blob: when it was emitted and its state at each age (its `scale` is its radius in px,
/// its `heading` the angle of its texture).
#[derive(Debug, Clone)]
struct Blob {
    first: usize,
    states: Vec<ObjectState>,
    grey: f64,
    phase: [f64; 2],
    opacity: f64,
    life: usize,
}

impl Blob {
    /// `(alpha, grey)` at frame point `(x, y)` at age `a`.
    #[inline]
    fn sample(&self, a: usize, x: f64, y: f64) -> (f32, f32) {
        let st = &self.states[a];
        let r = st.scale;
        let (dx, dy) = (x - st.centre[0], y - st.centre[1]);
        let reach = CUT * r;
        if dx.abs() > reach || dy.abs() > reach {
            return (0.0, 0.0);
        }
        let (c, s) = (st.heading.cos(), st.heading.sin());
        let (p, q) = ((dx * c + dy * s) / r, (-dx * s + dy * c) / r);
        let rho2 = p * p + q * q;
        if rho2 > CUT * CUT {
            return (0.0, 0.0);
        }
        let tau = 0.5 + 0.5 * (2.1 * p + self.phase[0]).sin() * (1.7 * q + self.phase[1]).sin();
        let fade = 1.0 - a as f64 / self.life as f64;
        let alpha = self.opacity * fade * (-0.5 * rho2).exp() * (0.6 + 0.4 * tau);
        (alpha as f32, (self.grey + 25.0 * (tau - 0.5)).clamp(0.0, 255.0) as f32)
    }
}

/// A scene's dust: the blobs alive in the frames being rendered, emitted as the frames come
/// (a blob is planned whole when it is emitted: it only depends on its object's state then and
/// on the camera motions to its end), so memory holds a few lifetimes' blobs, whatever the
/// sequence's length.
#[derive(Debug, Clone)]
pub(crate) struct Plume {
    params: PlumeParams,
    rows: usize,
    cols: usize,
    frames: usize,
    seed: u64,
    /// The blobs emitted in frames before `emitted` that may still be alive, in drawing
    /// (emission) order.
    blobs: VecDeque<Blob>,
    emitted: usize,
}

impl Blob {
    /// Its age in frame `k` if it is drawn then (alive: emitted, younger than its life).
    #[inline]
    fn age(&self, k: usize) -> Option<usize> {
        let a = k.checked_sub(self.first)?;
        (a < self.states.len().min(self.life)).then_some(a)
    }
}

impl Plume {
    /// The plume of a scene of `frames` frames (module docs); no blob yet.
    pub(crate) fn new(p: &PlumeParams, rows: usize, cols: usize, frames: usize, seed: u64) -> Self {
        Plume {
            params: *p,
            rows,
            cols,
            frames,
            seed,
            blobs: VecDeque::new(),
            emitted: 0,
        }
    }

    /// Brings the plume to frame `k`: emits the blobs of every frame up to `k` by the objects
    /// drawn then, and forgets those faded before frame `k − 1`.
    pub(crate) fn advance_to(&mut self, k: usize, objects: &[ObjectPath], motions: &[RigidMotion]) {
        while self.emitted <= k && self.emitted < self.frames {
            self.emit(self.emitted, objects, motions);
            self.emitted += 1;
        }
        let keep_from = k.saturating_sub(1);
        while self
            .blobs
            .front()
            .is_some_and(|b| b.first + b.states.len().min(b.life) <= keep_from)
        {
            self.blobs.pop_front();
        }
    }

    /// The blobs emitted in frame `e` (module docs).
    fn emit(&mut self, e: usize, objects: &[ObjectPath], motions: &[RigidMotion]) {
        let (p, frames, rows, cols) = (&self.params, self.frames, self.rows, self.cols);
        let n = ((e + 1) as f64 * p.rate).floor() - (e as f64 * p.rate).floor();
        for o in objects.iter().filter(|o| o.drawn(e)) {
            let mut rng = seeds::rng(self.seed, Stream::Plume, o.id - 1, e as u64);
            let st = o.state(e).expect("drawn");
            let (c, s) = (st.heading.cos(), st.heading.sin());
            let (half_l, w) = (0.5 * o.length_px * st.scale, o.width_px * st.scale);
            let speed = match o.state(e + 1) {
                Some(q) if e + 1 < frames => {
                    // The object's own displacement: its step minus the camera's flow there.
                    let (u, v) = motions[e].flow_at(st.centre[0], st.centre[1], rows, cols, 1.0);
                    [q.centre[0] - st.centre[0] - u, q.centre[1] - st.centre[1] - v]
                }
                _ => [0.0, 0.0],
            };
            for _ in 0..n as usize {
                let across = rng.random_range(-0.4..0.4) * w;
                let r0 = p.radius * o.width_px * st.scale;
                let back = half_l + r0;
                let centre = [
                    st.centre[0] - back * c - across * s,
                    st.centre[1] - back * s + across * c,
                ];
                let phi = st.heading + std::f64::consts::PI + rng.random_range(-CONE..CONE);
                let push = p.spread_px * rng.random_range(0.3..1.0);
                let mut vel = [CARRY * speed[0] + push * phi.cos(), CARRY * speed[1] + push * phi.sin()];
                let grey = p.grey + rng.random_range(-15.0..15.0);
                let phase = [
                    rng.random_range(0.0..std::f64::consts::TAU),
                    rng.random_range(0.0..std::f64::consts::TAU),
                ];
                let angle = rng.random_range(0.0..std::f64::consts::TAU);
                let last = (e + p.life_frames).min(frames - 1);
                let mut states = vec![ObjectState {
                    centre,
                    heading: angle,
                    scale: r0,
                }];
                for m in &motions[e..last] {
                    let b = *states.last().expect("one state");
                    let ((u, v), rot, div) = camera_similarity(m, b.centre[0], b.centre[1], rows, cols);
                    states.push(ObjectState {
                        centre: [b.centre[0] + u + vel[0], b.centre[1] + v + vel[1]],
                        heading: b.heading + rot,
                        scale: b.scale * (1.0 + div) * (1.0 + p.growth),
                    });
                    vel = [DECAY * vel[0], DECAY * vel[1]];
                }
                self.blobs.push_back(Blob {
                    first: e,
                    states,
                    grey,
                    phase,
                    opacity: p.opacity,
                    life: p.life_frames,
                });
            }
        }
    }

    /// Composites the plume of frame `k` at `(x, y)` over grey level `g` whose dominant layer
    /// has weight `weight` (the rule of the scene's composite); the blob that dominates
    /// afterwards, if one does.
    #[inline]
    pub(crate) fn composite(&self, k: usize, x: f64, y: f64, g: &mut f32, weight: &mut f32) -> Option<usize> {
        let mut top = None;
        for (j, b) in self.blobs.iter().enumerate() {
            let Some(a) = b.age(k) else { continue };
            let (alpha, v) = b.sample(a, x, y);
            if alpha > 0.0 {
                *g += alpha * (v - *g);
                *weight *= 1.0 - alpha;
                if alpha >= *weight {
                    *weight = alpha;
                    top = Some(j);
                }
            }
        }
        top
    }

    /// The true displacement from frame `k` to `k + 1` of the dust at `(x, y)`, where it
    /// dominates (over the bare background, as it is drawn); `None` where no blob does.
    pub(crate) fn flow_at(&self, k: usize, x: f64, y: f64) -> Option<(f64, f64)> {
        let (mut g, mut w) = (0.0f32, 1.0f32);
        let j = self.composite(k, x, y, &mut g, &mut w)?;
        let b = &self.blobs[j];
        let a = k - b.first;
        Some(objects::similarity_flow(&b.states[a], &b.states[a + 1], x, y))
    }
}
