//! The motion check (ours): a stage after the tracker that keeps a track only if its
//! detections moved with their optical flow rather than with the scene.
//!
//! The centroid of a set of pixels carried by a flow moves by the flow's mean over the set.
//! So over a track's matched states, whose [`Measurement`]s hold each detection's centroid and
//! region flow (mean optical flow `V̄`, mean camera flow `M̄`, [`crate::core::RegionFlow`]),
//! `D = Σ Δc` (centroid displacements between consecutive matches) is compared with
//! `A = Σ V̄·g` (an object, carried by the optical flow) and `B = Σ M̄·g` (a static scene
//! point: turbulence, a flow error, a shadow of the camera model), `g` the frames between two
//! matches. A track is kept when, over its whole life (decided on the finished track, so that
//! a long false track cannot pass on a lucky prefix):
//!
//! 1. the two hypotheses lie at least [`FilterParams::travel`] pixels apart, `|A − B| = |Σ V̄_c·g|`
//!    (so that the jitter of a thresholded blob cannot decide alone);
//! 2. `D − B` projects on `A − B` at least [`FilterParams::progress`] of the way (it moved
//!    the way its relative flow points; a fifth by default, because a temporally smoothed
//!    cartoon makes regions lag behind their object);
//! 3. `|A − B| ≥` [`FilterParams::straightness`] `· Σ |V̄_c|·g` (the relative motion keeps one
//!    direction).
//!
//! Real turbulence makes exactly the tracks this drops: patches whose flow points one way, or
//! flips, while they stay where they are. Identifiers of the kept tracks are renumbered from 1
//! in their order, without the gaps of the dropped ones.
//!
//! ```
//! use shimmer::core::{BBox, Measurement, RegionFlow, Track, TrackState};
//! use shimmer::track::{motion_check, FilterParams};
//!
//! // An object moving 1 px/frame to the right, as its region flow says.
//! let states = (0..10)
//!     .map(|k| {
//!         let x = 20.0 + k as f64;
//!         TrackState {
//!             frame: k,
//!             bbox: BBox::centred(x, 30.0, 6.0, 4.0),
//!             position: (x, 30.0),
//!             velocity: (1.0, 0.0),
//!             matched: true,
//!             measurement: Some(Measurement {
//!                 centroid: (x, 30.0),
//!                 flow: Some(RegionFlow { image: (1.0, 0.0), camera: (0.0, 0.0) }),
//!             }),
//!         }
//!     })
//!     .collect();
//! let kept = motion_check(vec![Track { id: 1, states }], &FilterParams::default()).unwrap();
//! assert_eq!(kept.len(), 1);
//! ```

use serde::{Deserialize, Serialize};

use super::Error;
use std::collections::HashMap;

use crate::core::{Measurement, Track, TrackState};

/// Parameters of the motion check. The defaults are ours, chosen on the tune split
/// (`eval/tune.toml`, `docs/choices.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FilterParams {
    /// Run the motion check. When false every track is kept. Default true (it removes the
    /// tracks real turbulence makes on still scenes).
    pub motion_check: bool,
    /// How far apart, in pixels, the two hypotheses must predict the track's displacement
    /// (`|Σ V̄_c·g|`) before the check decides; a track that travels less is dropped. Finite,
    /// ≥ 0. Default 6 px, chosen on the tune split with the detector's temporal integration
    /// (`detect.integrate = 15`): 4 px let 2 tracks of real turbulence through on the still
    /// airport clip, 0.41 boxes per frame (`docs/choices.md`). With `detect.integrate = 1`
    /// (the paper's per-field detector) 4 px was the choice: twice the tracker's default
    /// centroid noise, so that the jitter of a thresholded blob cannot decide alone.
    pub travel: f64,
    /// Least fraction of `|A − B|` that the displacement relative to the scene, `D − B`, must
    /// cover along `A − B`. Finite, in `[0, 1]`. Default 0.2.
    pub progress: f64,
    /// Least ratio of the net relative motion `|Σ V̄_c·g|` to its path `Σ |V̄_c|·g`. Finite,
    /// in `[0, 1]`. Default 0.75.
    pub straightness: f64,
    /// Early decision, for streams (issue 15): a track still followed is kept as soon as the
    /// evidence of its states so far passes the check with the two hypotheses at least this
    /// many pixels apart (`|Σ V̄_c·g|`); other tracks are decided when they end, on their whole
    /// life. `inf` decides every track at its end. Finite values must be ≥ `travel`. Default
    /// 12 px (chosen on the tune split, `docs/choices.md`, "Streaming", when `travel` was 4 px):
    /// an object's rows are final that many pixels of relative motion after it appears.
    pub accept_travel: f64,
}

impl Default for FilterParams {
    fn default() -> Self {
        FilterParams {
            motion_check: true,
            travel: 6.0,
            progress: 0.2,
            straightness: 0.75,
            accept_travel: 12.0,
        }
    }
}

impl FilterParams {
    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |name: &'static str, value: f64, reason: &'static str| {
            Err(Error::InvalidParam {
                name,
                value: value.to_string(),
                reason,
            })
        };
        if !(self.travel.is_finite() && self.travel >= 0.0) {
            return bad("travel", self.travel, "must be a finite number ≥ 0");
        }
        if self.accept_travel.is_nan() || self.accept_travel < self.travel {
            return bad(
                "accept_travel",
                self.accept_travel,
                "must be a number ≥ travel (inf: decide at the end)",
            );
        }
        for (name, v) in [("progress", self.progress), ("straightness", self.straightness)] {
            if !(0.0..=1.0).contains(&v) {
                return bad(name, v, "must be a number in [0, 1]");
            }
        }
        Ok(())
    }
}

/// The sums of the check over one track (module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MotionEvidence {
    /// `D = Σ Δc`.
    pub moved: (f64, f64),
    /// `A = Σ V̄·g`.
    pub carried: (f64, f64),
    /// `B = Σ M̄·g`.
    pub scene: (f64, f64),
    /// `Σ |V̄ − M̄|·g`, the path length of the relative motion.
    pub path: f64,
}

impl MotionEvidence {
    /// The evidence of `track`'s matched states.
    ///
    /// # Errors
    /// [`Error::NoRegionFlow`] for a matched state without a measured region flow.
    pub fn of(track: &Track) -> Result<Self, Error> {
        let mut e = MotionEvidence::default();
        let mut last: Option<(usize, Measurement)> = None;
        for s in &track.states {
            e.add(track.id, s, &mut last)?;
        }
        Ok(e)
    }

    /// Adds state `s` of track `id` to the sums; `last` is the previous matched state's frame
    /// and measurement, updated. Coasting states add nothing.
    fn add(&mut self, id: u64, s: &TrackState, last: &mut Option<(usize, Measurement)>) -> Result<(), Error> {
        if !s.matched {
            return Ok(());
        }
        let m = s
            .measurement
            .filter(|m| m.flow.is_some())
            .ok_or(Error::NoRegionFlow { id, frame: s.frame })?;
        if let Some((frame, prev)) = *last {
            let f = prev.flow.expect("checked when it was read");
            let g = (s.frame - frame) as f64;
            self.moved.0 += m.centroid.0 - prev.centroid.0;
            self.moved.1 += m.centroid.1 - prev.centroid.1;
            self.carried.0 += f.image.0 * g;
            self.carried.1 += f.image.1 * g;
            self.scene.0 += f.camera.0 * g;
            self.scene.1 += f.camera.1 * g;
            self.path += (f.image.0 - f.camera.0).hypot(f.image.1 - f.camera.1) * g;
        }
        *last = Some((s.frame, m));
        Ok(())
    }

    /// `|A − B|`: how far apart the two hypotheses put the track (px).
    pub fn apart(&self) -> f64 {
        (self.carried.0 - self.scene.0).hypot(self.carried.1 - self.scene.1)
    }

    /// Whether the evidence decides for an object (module docs).
    pub fn passes(&self, p: &FilterParams) -> bool {
        // The separating axis A − B (the summed compensated flow) and the displacement
        // relative to the scene hypothesis, D − B.
        let ab = (self.carried.0 - self.scene.0, self.carried.1 - self.scene.1);
        let db = (self.moved.0 - self.scene.0, self.moved.1 - self.scene.1);
        let apart2 = ab.0 * ab.0 + ab.1 * ab.1;
        let apart = apart2.sqrt();
        apart >= p.travel && db.0 * ab.0 + db.1 * ab.1 >= p.progress * apart2 && apart >= p.straightness * self.path
    }
}

/// Keeps the tracks whose motion the check explains as an object's (module docs), renumbered
/// from 1 in the order given; with `motion_check` off, returns `tracks` as they are.
///
/// # Errors
/// [`Error::InvalidParam`] for parameters out of range; [`Error::NoRegionFlow`] when a
/// track's matched state has no region flow (tracks must come from the [`super::Tracker`] fed
/// with detections whose flows were measured).
pub fn motion_check(tracks: Vec<Track>, params: &FilterParams) -> Result<Vec<Track>, Error> {
    params.validate()?;
    if !params.motion_check {
        return Ok(tracks);
    }
    let mut kept = Vec::with_capacity(tracks.len());
    for t in tracks {
        if MotionEvidence::of(&t)?.passes(params) {
            kept.push(t);
        }
    }
    for (t, id) in kept.iter_mut().zip(1..) {
        t.id = id;
    }
    Ok(kept)
}

/// The decisions of an [`OnlineFilter`] replayed over a tracker's finished tracks, for a run
/// that tracked without the check and decides afterwards (the shards of one video, joined:
/// [`crate::pipeline::merge_shards`]). `tracks` are every confirmed track of a [`super::Tracker`]
/// with `tracker`'s parameters, as it ends them (in any order), over frames up to
/// `last_frame`, the frame of the tracker's last step. Returns the tracks the online filter
/// keeps, numbered from 1 in the order it keeps them, which gives the identifiers of a stream
/// run over the same frames.
///
/// The order is rebuilt from the tracker's rules: a track is confirmed at its
/// `min_hits`-th match and followed until `max_misses + reid_frames` frames after its last
/// match (or the last step); while followed it is checked after every step on its matches so far, and kept
/// at the first that passes with [`FilterParams::accept_travel`]; otherwise it is decided on
/// its whole life when it ends. Within one step, followed tracks are kept before ended ones and
/// in the order they were born (ties: the order given); tracks still followed at the last step
/// end together, in the order of confirmation.
///
/// # Errors
/// As [`motion_check`].
pub fn replay_online(
    tracks: Vec<Track>,
    params: &FilterParams,
    tracker: &super::TrackerParams,
    last_frame: usize,
) -> Result<Vec<Track>, Error> {
    params.validate()?;
    /// When the online filter keeps a track: (step, ended, confirmation when ended together,
    /// birth, order given).
    type KeptAt = (usize, bool, usize, usize, usize);
    let mut kept: Vec<(KeptAt, Track)> = Vec::new();
    for (n, t) in tracks.into_iter().enumerate() {
        let matched: Vec<&TrackState> = t.states.iter().filter(|s| s.matched).collect();
        let (Some(first), Some(last)) = (t.states.first(), matched.last()) else {
            continue;
        };
        let confirm_at = tracker.min_hits.max(1).min(matched.len()) - 1;
        let confirmed = matched[confirm_at].frame;
        let end = last.frame + tracker.max_misses + tracker.reid_frames + 1;
        let (end_step, together) = if end > last_frame {
            (usize::MAX, confirmed)
        } else {
            (end, 0)
        };
        let mut decided = None;
        if !params.motion_check {
            decided = Some((confirmed, false, 0));
        } else if params.accept_travel.is_finite() {
            let mut e = MotionEvidence::default();
            let mut prev = None;
            for (k, st) in matched.iter().enumerate() {
                e.add(t.id, st, &mut prev)?;
                if k >= confirm_at && e.apart() >= params.accept_travel && e.passes(params) {
                    decided = Some((st.frame, false, 0));
                    break;
                }
            }
        }
        if decided.is_none() && MotionEvidence::of(&t)?.passes(params) {
            decided = Some((end_step, true, together));
        }
        if let Some((step, ended, together)) = decided {
            kept.push(((step, ended, together, first.frame, n), t));
        }
    }
    kept.sort_by_key(|(k, _)| *k);
    Ok(kept
        .into_iter()
        .zip(1..)
        .map(|((_, t), id)| Track { id, ..t })
        .collect())
}

/// The motion check decided online, for a stream (issue 15): fed the tracker's tracks after
/// every step, it keeps a track as soon as its evidence so far passes with
/// [`FilterParams::accept_travel`], and decides the others when they end, on their whole life
/// (as [`motion_check`]). Kept tracks are numbered from 1 in the order they are kept, and
/// their states are handed out once final: a followed track's states up to its last match,
/// an ended track's remaining states.
#[derive(Debug, Clone)]
pub struct OnlineFilter {
    params: FilterParams,
    /// Whether the tracker reports coasting states between matches.
    coasting: bool,
    /// Tracks followed and not yet decided: their evidence so far.
    pending: HashMap<u64, Pending>,
    /// Tracks kept: tracker identifier → (our identifier, frames handed out up to).
    kept: HashMap<u64, (u64, Option<usize>)>,
    next_id: u64,
}

#[derive(Debug, Clone, Default)]
struct Pending {
    evidence: MotionEvidence,
    last: Option<(usize, Measurement)>,
    /// States of the track added to `evidence`.
    seen: usize,
}

crate::core::bin::bin_struct!(MotionEvidence {
    moved,
    carried,
    scene,
    path
});
crate::core::bin::bin_struct!(Pending { evidence, last, seen });

impl OnlineFilter {
    /// Encodes the state (not the parameters) for a checkpoint; maps in key order, so that
    /// one state always encodes to the same bytes.
    pub(crate) fn save(&self, out: &mut Vec<u8>) {
        use crate::core::bin::Bin;
        let mut pending: Vec<(u64, Pending)> = self.pending.iter().map(|(k, v)| (*k, v.clone())).collect();
        pending.sort_by_key(|p| p.0);
        let mut kept: Vec<(u64, (u64, Option<usize>))> = self.kept.iter().map(|(k, v)| (*k, *v)).collect();
        kept.sort_by_key(|p| p.0);
        pending.put(out);
        kept.put(out);
        self.next_id.put(out);
    }

    /// A filter made as [`OnlineFilter::new`] in the state [`OnlineFilter::save`] encoded.
    pub(crate) fn restore(
        params: FilterParams,
        coasting: bool,
        d: &mut crate::core::bin::Dec<'_>,
    ) -> Result<Self, String> {
        use crate::core::bin::Bin;
        let mut f = OnlineFilter::new(params, coasting).map_err(|e| e.to_string())?;
        f.pending = Vec::<(u64, Pending)>::get(d)?.into_iter().collect();
        f.kept = Vec::<(u64, (u64, Option<usize>))>::get(d)?.into_iter().collect();
        f.next_id = Bin::get(d)?;
        Ok(f)
    }

    /// A filter with validated parameters, for a tracker that reports coasting states
    /// between matches when `coasting` ([`super::TrackerParams::report_coasting`]).
    ///
    /// # Errors
    /// [`Error::InvalidParam`] for parameters out of range.
    pub fn new(params: FilterParams, coasting: bool) -> Result<Self, Error> {
        params.validate()?;
        Ok(OnlineFilter {
            params,
            coasting,
            pending: HashMap::new(),
            kept: HashMap::new(),
            next_id: 1,
        })
    }

    /// Decides what it can after a tracker step: `followed` are the tracker's confirmed tracks
    /// still followed ([`super::Tracker::confirmed`]), `ended` those that ended
    /// ([`super::Tracker::take_ended`]). Returns the states that became final, as
    /// `(identifier, state)` in the order of the tracks' decisions, each track's in frame
    /// order.
    ///
    /// # Errors
    /// [`Error::NoRegionFlow`] as [`motion_check`].
    pub fn update<'a>(
        &mut self,
        followed: impl Iterator<Item = (u64, &'a [TrackState])>,
        ended: Vec<Track>,
    ) -> Result<Vec<(u64, TrackState)>, Error> {
        let mut out = Vec::new();
        for (id, states) in followed {
            if !self.kept.contains_key(&id) && self.early(id, states)? {
                self.keep(id);
            }
            if let Some(&mut (ours, ref mut upto)) = self.kept.get_mut(&id) {
                // Final: the states up to the last match (coasting ones between matches only
                // where the tracker reports them).
                let Some(last_match) = states.iter().rposition(|s| s.matched) else {
                    continue;
                };
                for s in &states[..=last_match] {
                    if upto.is_none_or(|u| s.frame > u) && (s.matched || self.coasting) {
                        out.push((ours, s.clone()));
                        *upto = Some(s.frame);
                    }
                }
            }
        }
        for t in ended {
            self.pending.remove(&t.id);
            if !self.kept.contains_key(&t.id) {
                let pass = !self.params.motion_check || MotionEvidence::of(&t)?.passes(&self.params);
                if !pass {
                    continue;
                }
                self.keep(t.id);
            }
            let (ours, upto) = self.kept.remove(&t.id).expect("kept above");
            out.extend(
                t.states
                    .into_iter()
                    .filter(|s| upto.is_none_or(|u| s.frame > u))
                    .map(|s| (ours, s)),
            );
        }
        Ok(out)
    }

    fn keep(&mut self, id: u64) {
        self.pending.remove(&id);
        self.kept.insert(id, (self.next_id, None));
        self.next_id += 1;
    }

    /// Whether a followed track is kept now: the check off, or its evidence so far passes with
    /// the hypotheses `accept_travel` apart.
    fn early(&mut self, id: u64, states: &[TrackState]) -> Result<bool, Error> {
        if !self.params.motion_check {
            return Ok(true);
        }
        if !self.params.accept_travel.is_finite() {
            return Ok(false);
        }
        let p = self.pending.entry(id).or_default();
        for s in &states[p.seen..] {
            p.evidence.add(id, s, &mut p.last)?;
        }
        p.seen = states.len();
        Ok(p.evidence.apart() >= self.params.accept_travel && p.evidence.passes(&self.params))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{BBox, Detection, RegionFlow};
    use crate::track::{track_detections, TrackerParams};

    /// A detection at `(x, y)` whose region's mean optical flow is `image` and camera flow
    /// `camera`.
    fn det(frame: usize, x: f64, y: f64, image: (f64, f64), camera: (f64, f64)) -> Detection {
        Detection {
            frame,
            centroid: (x, y),
            bbox: BBox::centred(x, y, 8.0, 6.0),
            area: 48,
            score: 2.0,
            flow: Some(RegionFlow { image, camera }),
        }
    }

    /// A small deterministic generator (64-bit LCG, Knuth's constants) in [-1, 1).
    struct Lcg(u64);

    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
    }

    fn tracked(dets: &[Detection], frames: usize) -> Vec<Track> {
        track_detections(dets, frames, &TrackerParams::default(), None).unwrap()
    }

    #[test]
    fn keeps_objects_and_drops_static_patches() {
        let mut rng = Lcg(7);
        // A panning camera (scene moves by (2, 0) px/frame) and, over 20 frames:
        // - an object moving (1, 1) px/frame through the scene, so (3, 1) in the image, whose
        //   region flow says so (V̄ = (3, 1), M̄ = (2, 0)), centroid jitter ±1 px;
        // - a static patch that turbulence makes look like it moves (−1.5, 0) relative to the
        //   scene (V̄ = (0.5, 0), M̄ = (2, 0)) while it stays with the scene;
        // - a static patch whose apparent motion flips direction every frame (real
        //   turbulence), staying with the scene, with the region flow ±(2, 1.5).
        let mut dets = Vec::new();
        for k in 0..20 {
            let f = k as f64;
            let mut j = || rng.next();
            dets.push(det(k, 10.0 + 3.0 * f + j(), 20.0 + f + j(), (3.0, 1.0), (2.0, 0.0)));
            dets.push(det(k, 10.0 + 2.0 * f + j(), 80.0 + j(), (0.5, 0.0), (2.0, 0.0)));
            let s = if k % 2 == 0 { 1.0 } else { -1.0 };
            dets.push(det(
                k,
                10.0 + 2.0 * f + j(),
                140.0 + j(),
                (2.0 + 2.0 * s, 1.5 * s),
                (2.0, 0.0),
            ));
        }
        let tracks = tracked(&dets, 20);
        assert_eq!(tracks.len(), 3, "the tracker alone keeps all three");
        let kept = motion_check(tracks.clone(), &FilterParams::default()).unwrap();
        // Only the object is kept, renumbered as track 1, with all 20 frames.
        assert_eq!(kept.len(), 1, "{kept:#?}");
        assert_eq!(kept[0].id, 1);
        assert_eq!(kept[0].states.len(), 20);
        assert!(kept[0]
            .states
            .iter()
            .all(|s| (s.position.1 - 20.0 - s.frame as f64).abs() < 3.0));
        // Off, every track is kept as it is.
        let off = FilterParams {
            motion_check: false,
            ..FilterParams::default()
        };
        assert_eq!(motion_check(tracks, &off).unwrap().len(), 3);
    }

    #[test]
    fn replayed_decisions_are_the_online_filters() {
        use crate::track::Tracker;
        // Objects that appear and vanish at various frames (some while others are followed,
        // some at the end), static patches with turbulent flow, and clutter, over 60 frames:
        // the online filter fed step by step and the replay over the finished tracks must keep
        // the same tracks with the same identifiers and states, exactly (same arithmetic).
        let mut reidentified = 0;
        for seed in 1..6u64 {
            let mut rng = Lcg(seed);
            let mut dets: Vec<Vec<Detection>> = vec![Vec::new(); 60];
            for o in 0..8 {
                let start = (rng.next().abs() * 50.0) as usize;
                let len = 4 + (rng.next().abs() * 40.0) as usize;
                let (vx, vy) = (2.0 * rng.next(), 2.0 * rng.next());
                let moving = o % 3 != 2;
                let (x0, y0) = (40.0 + 60.0 * o as f64, 100.0 + 50.0 * rng.next());
                for (k, at) in dets.iter_mut().enumerate().take(start + len).skip(start) {
                    if rng.next() > 0.85 {
                        continue; // missed now and then: coasting, and tracks that end
                    }
                    let g = (k - start) as f64;
                    let (x, y) = if moving { (x0 + vx * g, y0 + vy * g) } else { (x0, y0) };
                    let flow = if moving {
                        (vx + 0.3 * rng.next(), vy)
                    } else {
                        (1.5 * rng.next(), 0.0)
                    };
                    at.push(det(k, x + 0.5 * rng.next(), y + 0.5 * rng.next(), flow, (0.0, 0.0)));
                }
            }
            // The identity options too (issue 14 item 6): with one coasting frame, a track is
            // lost at every gap of two frames or more and re-identified, ending up to 6 frames
            // after its last match.
            let identity = TrackerParams {
                max_misses: 1,
                reid_frames: 6,
                size_gate: 0.5,
                size_noise: 0.1,
                merge_overlap: 0.5,
                ..TrackerParams::default()
            };
            for (coasting, base) in [
                (false, TrackerParams::default()),
                (true, TrackerParams::default()),
                (false, identity.clone()),
                (true, identity),
            ] {
                let tp = TrackerParams {
                    report_coasting: coasting,
                    ..base
                };
                let params = FilterParams::default();
                let (mut online, mut plain) = (Tracker::new(tp.clone()).unwrap(), Tracker::new(tp.clone()).unwrap());
                let mut filter = OnlineFilter::new(params.clone(), coasting).unwrap();
                let mut got: std::collections::BTreeMap<u64, Vec<TrackState>> = Default::default();
                let mut all = Vec::new();
                for (k, d) in dets.iter().enumerate() {
                    online.step(k, d, None).unwrap();
                    let ended = online.take_ended();
                    for (id, st) in filter.update(online.confirmed(), ended).unwrap() {
                        got.entry(id).or_default().push(st);
                    }
                    plain.step(k, d, None).unwrap();
                    all.extend(plain.take_ended());
                }
                for (id, st) in filter.update(std::iter::empty(), online.finish()).unwrap() {
                    got.entry(id).or_default().push(st);
                }
                all.extend(plain.finish());
                all.reverse(); // the order given must not matter
                let replayed = replay_online(all, &params, &tp, 59).unwrap();
                let ids: Vec<u64> = replayed.iter().map(|t| t.id).collect();
                assert_eq!(ids, got.keys().copied().collect::<Vec<_>>(), "seed {seed}");
                assert!(!got.is_empty(), "seed {seed}: something is kept");
                if tp.reid_frames > 0 && !coasting {
                    // Re-identifications: matched states more than max_misses + 1 frames
                    // apart in one kept track.
                    let gap = tp.max_misses + 1;
                    reidentified += got
                        .values()
                        .flat_map(|st| st.windows(2))
                        .filter(|w| w[1].frame - w[0].frame > gap)
                        .count();
                }
                for t in &replayed {
                    assert_eq!(t.states, got[&t.id], "seed {seed}, coasting {coasting}, track {}", t.id);
                }
            }
        }
        assert!(
            reidentified > 0,
            "the identity options were exercised: no track re-identified"
        );
    }

    #[test]
    fn waits_for_enough_travel() {
        // An object moving 0.1 px/frame relative to the scene (static camera), exactly as its
        // flow says: after 20 frames the two hypotheses lie 1.9 px apart, under the default
        // 4 px, so the track is dropped; with 1 px it is kept.
        let dets: Vec<Detection> = (0..20)
            .map(|k| det(k, 30.0 + 0.1 * k as f64, 30.0, (0.1, 0.0), (0.0, 0.0)))
            .collect();
        let tracks = tracked(&dets, 20);
        assert!(motion_check(tracks.clone(), &FilterParams::default())
            .unwrap()
            .is_empty());
        let short = FilterParams {
            travel: 1.0,
            ..FilterParams::default()
        };
        assert_eq!(motion_check(tracks, &short).unwrap().len(), 1);
    }

    #[test]
    fn every_constant_is_a_parameter() {
        // An object that moves only 10 % of the way its relative flow points (a region that
        // lags far behind): 20 frames of V̄_c = (1, 0), centroid moving 0.1 px/frame. Dropped at
        // the default progress 0.2, kept at 0.05 (the projection is 0.1 of the way, exactly).
        let dets: Vec<Detection> = (0..20)
            .map(|k| det(k, 30.0 + 0.1 * k as f64, 30.0, (1.0, 0.0), (0.0, 0.0)))
            .collect();
        let tracks = tracked(&dets, 20);
        assert!(motion_check(tracks.clone(), &FilterParams::default())
            .unwrap()
            .is_empty());
        let lenient = FilterParams {
            progress: 0.05,
            ..FilterParams::default()
        };
        assert_eq!(motion_check(tracks, &lenient).unwrap().len(), 1);
        // A relative flow that turns by 90° half way: net |(10, 10)| = 14.1 px over a path of
        // 20 px, a straightness of 0.707: dropped at 0.75, kept at 0.7.
        let dets: Vec<Detection> = (0..21)
            .map(|k| {
                let (x, y, v) = if k < 10 {
                    (30.0 + k as f64, 30.0, (1.0, 0.0))
                } else {
                    (40.0, 30.0 + (k - 10) as f64, (0.0, 1.0))
                };
                det(k, x, y, v, (0.0, 0.0))
            })
            .collect();
        let tracks = tracked(&dets, 21);
        assert_eq!(tracks.len(), 1);
        assert!(motion_check(tracks.clone(), &FilterParams::default())
            .unwrap()
            .is_empty());
        let curved = FilterParams {
            straightness: 0.7,
            ..FilterParams::default()
        };
        assert_eq!(motion_check(tracks, &curved).unwrap().len(), 1);
    }

    #[test]
    fn a_track_without_region_flows_is_an_error_and_bad_params_are_refused() {
        let dets: Vec<Detection> = (0..10)
            .map(|k| Detection {
                flow: None,
                ..det(k, 30.0 + k as f64, 30.0, (1.0, 0.0), (0.0, 0.0))
            })
            .collect();
        let tracks = tracked(&dets, 10);
        let e = motion_check(tracks.clone(), &FilterParams::default()).unwrap_err();
        assert!(matches!(e, Error::NoRegionFlow { id: 1, frame: 0 }), "{e}");
        assert!(e.to_string().contains("filter.motion_check = false"), "{e}");
        // Off, the check needs no flows.
        let off = FilterParams {
            motion_check: false,
            ..FilterParams::default()
        };
        assert_eq!(motion_check(tracks, &off).unwrap().len(), 1);
        for bad in [
            FilterParams {
                travel: f64::NAN,
                ..FilterParams::default()
            },
            FilterParams {
                progress: 1.5,
                ..FilterParams::default()
            },
            FilterParams {
                straightness: -0.1,
                ..FilterParams::default()
            },
        ] {
            assert!(matches!(bad.validate(), Err(Error::InvalidParam { .. })), "{bad:?}");
        }
    }
}
