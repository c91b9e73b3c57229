//! The frame-by-frame tracker: predict, assign, update, confirm, end (module docs of
//! [`crate::track`]; paper §4.2).

use super::kalman::{Kalman, Noise};
use super::{assign, CameraMotion, Error, TrackerParams};
use crate::core::{BBox, Detection, Measurement, Track, TrackState};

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

        // Assignment on centroid distance, gated.
        let (nt, nd) = (self.live.len(), detections.len());
        let mut cost = vec![f64::NAN; nt * nd];
        for (i, t) in self.live.iter().enumerate() {
            let (px, py) = t.filter.position();
            for (j, d) in detections.iter().enumerate() {
                let dist = (d.centroid.0 - px).hypot(d.centroid.1 - py);
                if dist <= self.params.gate {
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

        let mut kept = Vec::with_capacity(nt + nd);
        for (t, m) in std::mem::take(&mut self.live).into_iter().zip(track_match) {
            match m {
                Some(j) => kept.push(self.matched(t, frame, &detections[j])),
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
            if self.params.min_hits <= 1 {
                t.id = Some(self.take_id());
            }
            self.live.push(t);
        }
        Ok(())
    }

    fn take_id(&mut self) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        id
    }

    fn matched(&mut self, mut t: Live, frame: usize, d: &Detection) -> Live {
        t.filter.update(d.centroid);
        t.hits += 1;
        t.misses = 0;
        t.last_box = d.bbox;
        t.states.push(state(frame, d.bbox, &t.filter, Some(d)));
        if t.id.is_none() && t.hits >= self.params.min_hits {
            t.id = Some(self.take_id());
        }
        t
    }

    /// A track without a match this frame: kept (coasting) or ended.
    fn missed(&mut self, mut t: Live, frame: usize) -> Option<Live> {
        t.misses += 1;
        let id = t.id?; // a tentative track is dropped at its first miss
        if t.misses > self.params.max_misses {
            self.end(id, t.states);
            return None;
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
