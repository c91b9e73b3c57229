//! Long sequences: objects that leave the view and the new objects that replace them
//! (issue 15).
//!
//! In a sequence longer than [`super::LONG_SEQUENCE`] (`R`) frames the objects are planned
//! frame by frame:
//! - the scene's own objects (ids `1..=count`) start as in an `R`-frame sequence: their paths
//!   are laid out (centred, or crossing at frame `⌊(R − 1)/2⌋`) over the first `R` frames, and
//!   an approaching object reaches its growth over its first `R` frames, after which its own
//!   size stays; then they drive on with the same steps ([`super::objects`]), so they leave
//!   the view;
//! - each object goes through four phases, from `f_k`, the fraction of its sprite's coverage
//!   inside the frame (occlusion left out): *entering* until `f_k ≥ ½`, then *in view* until
//!   `f_k < ½`, then *leaving*; a leaving object is removed from the scene once it is entirely
//!   outside the region the frame's samples can reach (the frame padded by the blur's reach
//!   and ten tilt σ), or at once if it would be half in the frame again (it then vanishes at
//!   the edge, half visible, so that no object has two spells in view); an entering object
//!   that has not come into view within twice the crossing time `C = ⌈(W + H)/max(v, ½)⌉`
//!   frames is removed once it is entirely outside; and any object whose centre is more than
//!   a frame side beyond that region is removed (the camera's flow there, eq. 1 far from its
//!   frame, would carry and scale it without bound);
//! - every object that leaves the view, or is removed without ever coming into it, is
//!   replaced by a new one with the next id (ids are never reused): it starts just outside the same region, at a random point of a random edge (drawn
//!   in proportion to their lengths, away from the corners), heading into the frame
//!   (±0.5 rad), with its own look and turns (the stream of object `id − 1`, as every object),
//!   and enters at its speed. It takes the lowest label slot free of `min(2·count, 253)`
//!   (the leaving object keeps its own until it is removed); with more than 126 objects a
//!   replacement may wait for a slot.
//!
//! The truth follows: a box only while in view (then by the rule of every scene: at least
//! half the sprite visible, occlusion included), so each id's boxes lie in one spell and
//! without an occluder (the near layer or another object) they are every frame of it. The
//! labels of a replacing object are its slot's ([`super::ObjectPath::slot`]), so a frame's
//! labels map to ids through that frame's objects ([`super::SimulatedFrame::label_ids`]).

use rand::RngExt;

use super::objects::{self, Look, ObjectParams, ObjectPath, ObjectState};
use super::seeds::{self, Stream};
use super::{LABEL_OBJECT0, LONG_SEQUENCE};
use crate::motion::RigidMotion;

/// The fraction of the sprite inside the frame that counts as in view.
const HALF: f64 = 0.5;

/// Where an object is in its life (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Entering { deadline: usize },
    InView,
    Leaving,
}

/// An object in the scene while planning.
struct Live {
    /// Index into the paths.
    idx: usize,
    phase: Phase,
    look: Look,
    slot: u8,
}

/// The geometry the planner needs: the frame and the region its samples reach.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Stage {
    /// Frame rows.
    pub rows: usize,
    /// Frame columns.
    pub cols: usize,
    /// How far beyond the frame a sample can fall, px (module docs).
    pub reach_px: f64,
}

impl Stage {
    /// `C`: the crossing time of module docs, frames.
    fn crossing(&self, speed: f64) -> usize {
        ((self.rows + self.cols) as f64 / speed.max(0.5)).ceil() as usize
    }

    /// Whether no sample of the frame can see the object in state `st`, from `beyond` px
    /// farther still.
    fn outside(&self, o: &ObjectPath, st: &ObjectState, beyond: f64) -> bool {
        let r = 0.5 * o.length_px.hypot(o.width_px) * st.scale + 1.0 + self.reach_px + beyond;
        let [x, y] = st.centre;
        !(x >= -r && y >= -r && x <= self.cols as f64 - 1.0 + r && y <= self.rows as f64 - 1.0 + r)
    }

    /// Whether the object is so far from the frame that it is removed (module docs).
    fn far(&self, o: &ObjectPath, st: &ObjectState) -> bool {
        self.outside(o, st, self.rows.max(self.cols) as f64)
    }

    /// `f_k`: the fraction of the object's coverage in frame `k` (alpha summed over the
    /// pixels its sprite touches) that falls inside the frame.
    pub(crate) fn in_frame(&self, o: &ObjectPath, k: usize) -> f64 {
        let [c0, c1, r0, r1] = o.pixel_span(k);
        let (w, h) = (self.cols as i64, self.rows as i64);
        if c0 >= 0 && r0 >= 0 && c1 < w && r1 < h {
            return 1.0;
        }
        if c1 < 0 || r1 < 0 || c0 >= w || r0 >= h {
            return 0.0;
        }
        let (mut total, mut inside) = (0.0f64, 0.0f64);
        for r in r0..=r1 {
            for c in c0..=c1 {
                let a = f64::from(o.sample(k, c as f64, r as f64).0);
                total += a;
                if c >= 0 && r >= 0 && c < w && r < h {
                    inside += a;
                }
            }
        }
        if total > 0.0 {
            inside / total
        } else {
            0.0
        }
    }

    /// A new object's first state: just outside the sampled region on an edge, heading in.
    fn entry(&self, p: &ObjectParams, id: u64, seed: u64) -> ObjectState {
        let mut rng = seeds::rng(seed, Stream::Spawn, id, 0);
        let (w, h) = (self.cols as f64 - 1.0, self.rows as f64 - 1.0);
        let along = rng.random_range(0.15..0.85);
        let turn = rng.random_range(-0.5..0.5);
        let side = rng.random_range(0.0..2.0 * (w + h));
        let out = 0.5 * p.size_px[0].hypot(p.size_px[1]) + 2.0 + self.reach_px;
        let half_pi = std::f64::consts::FRAC_PI_2;
        let (centre, heading) = if side < h {
            ([-out, along * h], 0.0)
        } else if side < 2.0 * h {
            ([w + out, along * h], std::f64::consts::PI)
        } else if side < 2.0 * h + w {
            ([along * w, -out], half_pi)
        } else {
            ([along * w, h + out], -half_pi)
        };
        ObjectState {
            centre,
            heading: heading + turn,
            scale: 1.0,
        }
    }
}

/// Plans the objects of a long sequence (module docs) through the camera motions; `followed`:
/// object 1's states, which the follow camera was planned with (it never leaves).
pub(crate) fn plan(
    p: &ObjectParams,
    stage: Stage,
    motions: &[RigidMotion],
    seed: u64,
    followed: Option<&[ObjectState]>,
) -> Vec<ObjectPath> {
    let (rows, cols) = (stage.rows, stage.cols);
    let frames = motions.len() + 1;
    let r = LONG_SEQUENCE.min(frames);
    let grow = p.growth_per_frame(r);
    let crossing = stage.crossing(p.speed_px);
    let mut paths: Vec<ObjectPath> = Vec::new();
    let mut live: Vec<Live> = Vec::new();
    for i in 0..p.count {
        let look = Look::draw(i, seed);
        let start = match followed {
            Some(f) if i == 0 => f[0],
            _ => objects::laid_out(p, i, &look, &look.turn(p.turn_rad), rows, cols, &motions[..r - 1], grow)[0],
        };
        let mut o = ObjectPath::new(p, i as u64 + 1, &look, vec![start], 0);
        // Not in view yet: set when it comes into view, emptied at the end if it never does.
        o.in_view = Some([frames, frames]);
        paths.push(o);
        live.push(Live {
            idx: i,
            phase: Phase::Entering { deadline: 2 * crossing },
            look,
            slot: i as u8,
        });
    }
    let mut next_id = p.count as u64 + 1;
    let slots = (2 * p.count).min(usize::from(u8::MAX - LABEL_OBJECT0)).max(p.count);
    let mut free: std::collections::BTreeSet<u8> = (p.count..slots).map(|s| s as u8).collect();
    let mut owed = 0usize;
    for k in 0..frames {
        live.retain_mut(|l| {
            let o = &mut paths[l.idx];
            if followed.is_some() && o.id == 1 {
                // The followed object stays in view: the camera keeps it at the frame centre.
                if l.phase != Phase::InView {
                    l.phase = Phase::InView;
                    o.in_view = Some([k, frames]);
                }
                return true;
            }
            let f = stage.in_frame(o, k);
            let st = *o.state(k).expect("a state in frame k");
            let mut remove = stage.far(o, &st);
            match l.phase {
                Phase::Entering { deadline } => {
                    if f >= HALF && !remove {
                        l.phase = Phase::InView;
                        o.in_view = Some([k, frames]);
                    } else if remove || (k >= deadline && stage.outside(o, &st, 0.0)) {
                        remove = true;
                        owed += 1;
                    }
                }
                Phase::InView => {
                    if f < HALF {
                        l.phase = Phase::Leaving;
                        o.in_view.as_mut().expect("in view")[1] = k;
                        owed += 1;
                        remove |= stage.outside(o, &st, 0.0);
                    }
                }
                Phase::Leaving => remove |= f >= HALF || stage.outside(o, &st, 0.0),
            }
            if remove {
                o.left_at = Some(k);
                free.insert(l.slot);
            }
            !remove
        });
        while owed > 0 {
            let Some(slot) = free.pop_first() else { break };
            owed -= 1;
            let look = Look::draw((next_id - 1) as usize, seed);
            let mut o = ObjectPath::new(p, next_id, &look, vec![stage.entry(p, next_id, seed)], k);
            o.slot = Some(slot);
            o.in_view = Some([frames, frames]);
            live.push(Live {
                idx: paths.len(),
                phase: Phase::Entering {
                    deadline: k + 2 * crossing,
                },
                look,
                slot,
            });
            paths.push(o);
            next_id += 1;
        }
        if k + 1 < frames {
            for l in &live {
                let o = &mut paths[l.idx];
                let age = k - o.first_frame;
                let next = match followed {
                    Some(f) if o.id == 1 => f[k + 1],
                    _ => {
                        let g = if age + 1 < r { grow } else { 1.0 };
                        let st = o.states.last().expect("a state");
                        objects::step(st, &motions[k], p.speed_px, l.look.turn(p.turn_rad)(age), g, rows, cols)
                    }
                };
                o.states.push(next);
            }
        }
        // New objects were pushed with the next ids: the live objects stay in id order.
        debug_assert!(live.windows(2).all(|w| paths[w[0].idx].id < paths[w[1].idx].id));
    }
    // An object never in view has an empty spell where it left (or at the end).
    for o in &mut paths {
        if let Some([a, b]) = &mut o.in_view {
            if *a >= frames {
                let end = o.left_at.unwrap_or(frames);
                (*a, *b) = (end, end);
            }
        }
    }
    paths
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_are_outside_the_sampled_region_and_head_in() {
        let stage = Stage {
            rows: 90,
            cols: 120,
            reach_px: 7.0,
        };
        let p = ObjectParams::default();
        let o = ObjectPath::new(&p, 1, &Look::draw(0, 1), vec![], 0);
        for id in 1..200 {
            let st = stage.entry(&p, id, 5);
            assert!(stage.outside(&o, &st, 0.0), "{id}: {st:?}");
            // Heading into the frame: the edge's normal ± 0.5 rad, which is within 0.5 rad
            // plus the angle under which the middle 70 % of the edge is seen from outside it
            // (≤ 0.8 rad for this frame) of the direction to the centre.
            let to_centre = (44.5 - st.centre[1]).atan2(59.5 - st.centre[0]);
            let d = (st.heading - to_centre + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            assert!(d.abs() < 0.5 + 1.3, "{id}: heading {} vs {to_centre}", st.heading);
        }
    }
}
