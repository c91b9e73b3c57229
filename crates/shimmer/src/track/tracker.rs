//! The frame-by-frame tracker: predict, assign, update, confirm, end (module docs of
//! [`crate::track`]; paper §4.2).

use super::kalman::{Kalman, Noise};
use super::{assign, CameraMotion, Error, TrackerParams};
use crate::core::{BBox, Detection, Measurement, RegionFlow, Track, TrackState};

/// A track being followed.
#[derive(Debug, Clone)]
struct Live {
    filter: Kalman,
    /// Identifier once confirmed.
    id: Option<u64>,
    /// Frames running with a match (while tentative) or total matches.
    hits: usize,
    /// Frames running without a match.
    misses: usize,
    /// States so far, matched or coasting.
    states: Vec<TrackState>,
    /// The last matched box.
    last_box: BBox,
}

crate::core::bin::bin_struct!(Live {
    filter,
    id,
    hits,
    misses,
    states,
    last_box
});

/// A multi-object tracker, fed one frame of detections at a time.
///
/// ```
/// use shimmer::core::{BBox, Detection};
/// use shimmer::track::{Tracker, TrackerParams};
///
/// let mut tracker = Tracker::new(TrackerParams::default()).unwrap();
/// for frame in 0..10 {
///     let x = 20.0 + 2.0 * frame as f64;
///     let det = Detection {
///         frame,
///         centroid: (x, 30.0),
///         bbox: BBox::centred(x, 30.0, 6.0, 4.0),
///         area: 24,
///         score: 2.0,
///         flow: None,
///     };
///     tracker.step(frame, &[det], None).unwrap();
/// }
/// let tracks = tracker.finish();
/// assert_eq!(tracks.len(), 1);
/// assert_eq!(tracks[0].states.len(), 10);
/// ```
#[derive(Debug, Clone)]
pub struct Tracker {
    params: TrackerParams,
    noise: Noise,
    live: Vec<Live>,
    done: Vec<Track>,
    next_id: u64,
    last_frame: Option<usize>,
}

impl Tracker {
    /// A tracker with validated parameters.
    pub fn new(params: TrackerParams) -> Result<Self, Error> {
        params.validate()?;
        let noise = Noise {
            process: [params.position_noise, params.velocity_noise, params.acceleration_noise],
            measurement: params.measurement_noise,
            initial: [params.initial_velocity_std, params.initial_acceleration_std],
        };
        Ok(Tracker {
            params,
            noise,
            live: Vec::new(),
            done: Vec::new(),
            next_id: 1,
            last_frame: None,
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> &TrackerParams {
        &self.params
    }

    /// Encodes the state (not the parameters) for a checkpoint.
    pub(crate) fn save(&self, out: &mut Vec<u8>) {
        use crate::core::bin::Bin;
        self.live.put(out);
        self.done.put(out);
        self.next_id.put(out);
        self.last_frame.put(out);
    }

    /// A tracker with `params` in the state [`Tracker::save`] encoded.
    pub(crate) fn restore(params: TrackerParams, d: &mut crate::core::bin::Dec<'_>) -> Result<Self, String> {
        use crate::core::bin::Bin;
        let mut t = Tracker::new(params).map_err(|e| e.to_string())?;
        t.live = Bin::get(d)?;
        t.done = Bin::get(d)?;
        t.next_id = Bin::get(d)?;
        t.last_frame = Bin::get(d)?;
        Ok(t)
    }

    /// Processes the detections of `frame`, which must follow the previous step's frame.
    ///
    /// `camera` is the camera's motion; with camera-aware prediction on, the step into frame
    /// `t` uses its displacement for flow field `t − 1` (frame `t − 1` to `t`) at each track's
    /// last position. It is not consulted on the first step.
    pub fn step(
        &mut self,
        frame: usize,
        detections: &[Detection],
        camera: Option<&dyn CameraMotion>,
    ) -> Result<(), Error> {
        if let Some(previous) = self.last_frame {
            if frame != previous + 1 {
                return Err(Error::FrameOrder { previous, frame });
            }
        }
        for d in detections {
            if d.frame != frame {
                return Err(Error::DetectionFrame { frame, found: d.frame });
            }
            if !(d.centroid.0.is_finite() && d.centroid.1.is_finite()) {
                return Err(Error::NonFinite { frame });
            }
        }
        // Predict every track into this frame (camera-aware: plus the camera's displacement
        // of its last position).
        // Shifts are gathered first so that an error leaves the tracker as it was.
        if self.last_frame.is_some() {
            let shifts = self
                .live
                .iter()
                .map(|t| {
                    if !self.params.camera_aware {
                        return Ok((0.0, 0.0));
                    }
                    let (x, y) = t.filter.position();
                    camera
                        .and_then(|c| c.displacement(frame - 1, x, y))
                        .ok_or(Error::MissingCamera { frame: frame - 1 })
                })
                .collect::<Result<Vec<_>, Error>>()?;
            for (t, shift) in self.live.iter_mut().zip(shifts) {
                t.filter.predict(shift);
            }
        }
        self.last_frame = Some(frame);

        // Large objects split by the detector are joined under their track's box.
        let joined;
        let detections = if self.params.merge_overlap > 0.0 {
            joined = self.join_parts(frame, detections);
            joined.as_slice()
        } else {
            detections
        };

        // Assignment on centroid distance, gated; lost tracks take no part.
        let (nt, nd) = (self.live.len(), detections.len());
        let mut cost = vec![f64::NAN; nt * nd];
        for (i, t) in self.live.iter().enumerate() {
            if self.lost(t) {
                continue;
            }
            let at = t.filter.position();
            for (j, d) in detections.iter().enumerate() {
                if let Some(dist) = self.admits(t, at, d) {
                    cost[i * nd + j] = dist;
                }
            }
        }
        let pairs = assign(nt, nd, &cost);
        let mut track_match = vec![None; nt];
        let mut det_used = vec![false; nd];
        for (i, j) in pairs {
            track_match[i] = Some(j);
            det_used[j] = true;
        }
        if self.params.reid_frames > 0 {
            for (i, j) in self.reidentify(frame, detections, &track_match, &det_used) {
                track_match[i] = Some(j);
                det_used[j] = true;
            }
        }

        let mut kept = Vec::with_capacity(nt + nd);
        for (t, m) in std::mem::take(&mut self.live).into_iter().zip(track_match) {
            match m {
                Some(j) => kept.push(matched(t, frame, &detections[j], self.sigma(&detections[j]))),
                None => {
                    if let Some(t) = self.missed(t, frame) {
                        kept.push(t);
                    }
                }
            }
        }
        self.live = kept;
        for (d, _) in detections.iter().zip(&det_used).filter(|(_, &used)| !used) {
            let mut t = Live {
                filter: Kalman::new(self.params.model, &self.noise, d.centroid),
                id: None,
                hits: 1,
                misses: 0,
                states: Vec::new(),
                last_box: d.bbox,
            };
            t.states.push(state(frame, d.bbox, &t.filter, Some(d)));
            self.live.push(t);
        }
        // Tracks confirmed in this frame get their identifiers, in the order of the tracks.
        for i in 0..self.live.len() {
            if self.live[i].id.is_none() && self.live[i].hits >= self.params.min_hits {
                self.live[i].id = Some(self.take_id());
            }
        }
        Ok(())
    }

    /// The measurement noise of detection `d` with the size-scaled noise on
    /// ([`TrackerParams::size_noise`]): the larger of the fixed σ_m and the scaled one.
    fn sigma(&self, d: &Detection) -> Option<f64> {
        (self.params.size_noise > 0.0).then(|| {
            let size = d.bbox.width.max(d.bbox.height);
            self.params.measurement_noise.max(self.params.size_noise * size)
        })
    }

    /// The distance from `at`, where track `t` is expected, to detection `d` when `d` lies
    /// within the track's gate: the fixed gate, or the size-scaled one
    /// ([`TrackerParams::size_gate`]) when larger.
    fn admits(&self, t: &Live, at: (f64, f64), d: &Detection) -> Option<f64> {
        let dist = (d.centroid.0 - at.0).hypot(d.centroid.1 - at.1);
        let size = t.last_box.width.max(t.last_box.height);
        (dist <= self.params.gate.max(self.params.size_gate * size)).then_some(dist)
    }

    /// Whether a confirmed track is lost: past its coasting frames, kept only for
    /// re-identification.
    fn lost(&self, t: &Live) -> bool {
        t.misses > self.params.max_misses
    }

    /// Re-identification, a second assignment after the first
    /// ([`TrackerParams::reid_frames`]): the detections left over against the confirmed
    /// tracks left over that have missed a frame or more, on the distance from a track's last
    /// matched position carried by its velocity then to this frame, within the track's gate.
    /// `track_match` and `det_used` are the first assignment's. Returns the pairs
    /// `(track, detection)`.
    fn reidentify(
        &self,
        frame: usize,
        detections: &[Detection],
        track_match: &[Option<usize>],
        det_used: &[bool],
    ) -> Vec<(usize, usize)> {
        let tracks: Vec<usize> = (0..self.live.len())
            .filter(|&i| track_match[i].is_none() && self.live[i].id.is_some())
            .collect();
        let dets: Vec<usize> = (0..detections.len()).filter(|&j| !det_used[j]).collect();
        if tracks.is_empty() || dets.is_empty() {
            return Vec::new();
        }
        let mut cost = vec![f64::NAN; tracks.len() * dets.len()];
        for (a, &i) in tracks.iter().enumerate() {
            let t = &self.live[i];
            let Some(last) = t.states.iter().rev().find(|s| s.matched) else {
                continue;
            };
            let gap = (frame - last.frame) as f64;
            let (lx, ly) = last.measurement.map_or(last.position, |m| m.centroid);
            let at = (lx + last.velocity.0 * gap, ly + last.velocity.1 * gap);
            for (b, &j) in dets.iter().enumerate() {
                if let Some(dist) = self.admits(t, at, &detections[j]) {
                    cost[a * dets.len() + b] = dist;
                }
            }
        }
        assign(tracks.len(), dets.len(), &cost)
            .into_iter()
            .map(|(a, b)| (tracks[a], dets[b]))
            .collect()
    }

    /// The detections with those that lie inside one confirmed track's predicted box (and no
    /// other's) joined into one per track ([`TrackerParams::merge_overlap`]); the others as
    /// given, in their order, the joined ones where their first part was.
    fn join_parts(&self, frame: usize, detections: &[Detection]) -> Vec<Detection> {
        let boxes: Vec<BBox> = self
            .live
            .iter()
            .filter(|t| t.id.is_some() && !self.lost(t))
            .map(|t| {
                let (x, y) = t.filter.position();
                BBox::centred(x, y, t.last_box.width, t.last_box.height)
            })
            .collect();
        // The one track box each detection lies inside, if exactly one.
        let owner: Vec<Option<usize>> = detections
            .iter()
            .map(|d| {
                let area = d.bbox.area();
                let mut inside = boxes
                    .iter()
                    .enumerate()
                    .filter(|(_, b)| area > 0.0 && b.intersection(&d.bbox) >= self.params.merge_overlap * area);
                match (inside.next(), inside.next()) {
                    (Some((k, _)), None) => Some(k),
                    _ => None,
                }
            })
            .collect();
        let mut out: Vec<Detection> = Vec::with_capacity(detections.len());
        let mut slot: Vec<Option<usize>> = vec![None; boxes.len()];
        for (d, o) in detections.iter().zip(&owner) {
            match o.and_then(|k| slot[k]) {
                Some(s) => out[s] = joined(&out[s], d, frame),
                None => {
                    if let Some(k) = *o {
                        slot[k] = Some(out.len());
                    }
                    out.push(d.clone());
                }
            }
        }
        out
    }

    fn take_id(&mut self) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        id
    }

    /// A track without a match this frame: kept (coasting or lost) or ended.
    fn missed(&mut self, mut t: Live, frame: usize) -> Option<Live> {
        t.misses += 1;
        let id = t.id?; // a tentative track is dropped at its first miss
        if t.misses > self.params.max_misses + self.params.reid_frames {
            self.end(id, t.states);
            return None;
        }
        if self.lost(&t) {
            return Some(t);
        }
        let (x, y) = t.filter.position();
        let b = BBox::centred(x, y, t.last_box.width, t.last_box.height);
        t.states.push(state(frame, b, &t.filter, None));
        Some(t)
    }

    fn end(&mut self, id: u64, mut states: Vec<TrackState>) {
        // Coasting states after the last match are never reported; between matches only on
        // request.
        while states.last().is_some_and(|s| !s.matched) {
            states.pop();
        }
        if !self.params.report_coasting {
            states.retain(|s| s.matched);
        }
        self.done.push(Track { id, states });
    }

    /// The confirmed tracks still followed: identifier and states so far (matched or
    /// coasting, the last ones possibly coasting), in the order they were created.
    pub fn confirmed(&self) -> impl Iterator<Item = (u64, &[TrackState])> {
        self.live.iter().filter_map(|t| Some((t.id?, t.states.as_slice())))
    }

    /// The confirmed tracks that ended since the last call (as [`Tracker::finish`] reports
    /// them), in the order they ended; a streaming caller takes them as they end so that the
    /// tracker's memory does not grow with the stream.
    pub fn take_ended(&mut self) -> Vec<Track> {
        std::mem::take(&mut self.done)
    }

    /// Ends every track and returns the confirmed ones, by identifier.
    pub fn finish(mut self) -> Vec<Track> {
        for t in std::mem::take(&mut self.live) {
            if let Some(id) = t.id {
                self.end(id, t.states);
            }
        }
        // Identifiers in the order of confirmation, from 1.
        self.done.sort_by_key(|t| t.id);
        self.done
    }
}

/// Track `t` matched to detection `d` in `frame`.
fn matched(mut t: Live, frame: usize, d: &Detection, sigma: Option<f64>) -> Live {
    t.filter.update(d.centroid, sigma);
    t.hits += 1;
    t.misses = 0;
    t.last_box = d.bbox;
    t.states.push(state(frame, d.bbox, &t.filter, Some(d)));
    t
}

/// Detections `a` and `b` of `frame` joined as one: the union box, the area-weighted centroid
/// and region flow (a flow only where both have one), the larger score.
fn joined(a: &Detection, b: &Detection, frame: usize) -> Detection {
    let (wa, wb) = (a.area as f64, b.area as f64);
    let total = (wa + wb).max(f64::MIN_POSITIVE);
    let mix = |p: (f64, f64), q: (f64, f64)| ((p.0 * wa + q.0 * wb) / total, (p.1 * wa + q.1 * wb) / total);
    let left = a.bbox.left.min(b.bbox.left);
    let top = a.bbox.top.min(b.bbox.top);
    let right = a.bbox.right().max(b.bbox.right());
    let bottom = a.bbox.bottom().max(b.bbox.bottom());
    Detection {
        frame,
        centroid: mix(a.centroid, b.centroid),
        bbox: BBox::new(left, top, right - left, bottom - top),
        area: a.area + b.area,
        score: a.score.max(b.score),
        flow: match (a.flow, b.flow) {
            (Some(f), Some(g)) => Some(RegionFlow {
                image: mix(f.image, g.image),
                camera: mix(f.camera, g.camera),
            }),
            _ => None,
        },
    }
}

/// The state in `frame`: matched to `detection`, or coasting.
fn state(frame: usize, bbox: BBox, filter: &Kalman, detection: Option<&Detection>) -> TrackState {
    TrackState {
        frame,
        bbox,
        position: filter.position(),
        velocity: filter.velocity(),
        matched: detection.is_some(),
        measurement: detection.map(|d| Measurement {
            centroid: d.centroid,
            flow: d.flow,
        }),
    }
}

/// Tracks a whole sequence of `frames` frames: `detections` (in any frame order; within a
/// frame, in the order given) are fed to a [`Tracker`] frame by frame, frames without
/// detections included. `camera`, when given, is the camera motion for camera-aware prediction.
pub fn track_detections(
    detections: &[Detection],
    frames: usize,
    params: &TrackerParams,
    camera: Option<&dyn CameraMotion>,
) -> Result<Vec<Track>, Error> {
    let mut tracker = Tracker::new(params.clone())?;
    let mut by_frame: Vec<Vec<Detection>> = vec![Vec::new(); frames];
    for d in detections {
        by_frame
            .get_mut(d.frame)
            .ok_or(Error::OutOfRange { found: d.frame, frames })?
            .push(d.clone());
    }
    for (frame, dets) in by_frame.iter().enumerate() {
        tracker.step(frame, dets, camera)?;
    }
    Ok(tracker.finish())
}

#[cfg(test)]
#[path = "tracker_tests.rs"]
mod tests;
