//! Multi-object tracking of detections: a Kalman filter per track and optimal assignment of
//! detections to tracks (Ferrante, Gilles, Parameswaran, §4.2 "Object Tracking"; issue 7).
//!
//! The paper assigns centroids to tracks with the Hungarian algorithm (Munkres 1957) and
//! predicts each track with a Kalman filter (Kalman 1960), constant acceleration by default
//! because camera motion couples with the object's. Here:
//!
//! - [`Tracker`] runs frame by frame ([`Tracker::step`]); [`track_detections`] runs a whole
//!   sequence of [`crate::core::Detection`]s.
//! - Each frame, every track is predicted by its Kalman filter ([`MotionModel`]), then
//!   detections are assigned to predictions by [`assign`] on the Euclidean distance between
//!   predicted position and detection centroid, pairs farther than [`TrackerParams::gate`]
//!   being forbidden.
//! - A new track is *tentative* until it has been matched in [`TrackerParams::min_hits`]
//!   frames running; a tentative track that misses a frame is dropped. A confirmed track
//!   survives up to [`TrackerParams::max_misses`] frames running without a match and is
//!   ended at the next miss.
//! - **Motion check** (ours): a stage of its own after the tracker, [`filter`], which keeps
//!   a confirmed track only if its detections moved with their optical flow rather than with
//!   the scene.
//! - Only confirmed tracks are reported, from their first detection on (the tentative frames
//!   included), each state with the matched detection's box. Identifiers are given in the
//!   order tracks are confirmed, from 1.
//! - **Camera-aware prediction** (the paper's future work, [`TrackerParams::camera_aware`]):
//!   the camera's displacement of the track's position, from a [`CameraMotion`], is added to
//!   the Kalman prediction, so that camera motion is not mistaken for the object's own
//!   acceleration. The filter's velocity is then the object's motion relative to the scene.
//!
//! Everything is sequential and ordered (tracks by creation, detections as given): the same
//! input gives the same tracks.

mod assign;
pub mod filter;
mod kalman;
mod tracker;

use serde::{Deserialize, Serialize};

pub use assign::assign;
pub use filter::{motion_check, replay_online, FilterParams, OnlineFilter};
pub use tracker::{track_detections, Tracker};

use crate::core::{Flow, FlowVolume};

/// The Kalman filter's motion model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MotionModel {
    /// State `[x, y, vx, vy]`: straight, uniform motion.
    ConstantVelocity,
    /// State `[x, y, vx, vy, ax, ay]`: the paper's choice (§4.2), since camera motion coupled
    /// with the object's makes the image motion non-linear.
    #[default]
    ConstantAcceleration,
}

/// Parameters of the tracker. `Default` gives the paper's choices where it states them
/// (motion model) and the (`min_hits`, `max_misses`); the noise levels and the gate are
/// not given in the paper and are ours, set for objects moving a few pixels per frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerParams {
    /// Motion model of the Kalman filter. Default constant acceleration (paper §4.2).
    pub model: MotionModel,
    /// Gate: largest distance, in pixels, between a track's predicted position and a
    /// detection's centroid for the two to be paired. Finite, > 0. Default 25 px (ours: a few
    /// object sizes in the 128–512 px frames of the paper's sequences).
    pub gate: f64,
    /// `min_hits`: frames running with a match before a track is confirmed and reported.
    /// ≥ 1. Default 3 (issue 7).
    pub min_hits: usize,
    /// `max_misses`: frames running without a match that a confirmed track survives (it
    /// coasts on its prediction); the next miss ends it. ≥ 0. Default 5 (issue 7).
    pub max_misses: usize,
    /// σ_m: standard deviation of a detection's centroid, in pixels (the measurement noise
    /// `R = σ_m² I`, and the initial position uncertainty). Finite, > 0. Default 2 px (ours:
    /// thresholded blobs change shape by a pixel or two from frame to frame).
    pub measurement_noise: f64,
    /// σ_p: per-frame process noise on position, pixels (diagonal `Q`, as MATLAB's
    /// `configureKalmanFilter`). Finite, ≥ 0. Default 1 px.
    pub position_noise: f64,
    /// σ_v: per-frame process noise on velocity, pixels per frame. Finite, ≥ 0. Default 0.5.
    pub velocity_noise: f64,
    /// σ_a: per-frame process noise on acceleration, pixels per frame² (constant
    /// acceleration only). Finite, ≥ 0. Default 0.1.
    pub acceleration_noise: f64,
    /// Initial velocity uncertainty (standard deviation) of a new track, pixels per frame
    /// (new tracks start at rest). Finite, > 0. Default 5.
    pub initial_velocity_std: f64,
    /// Initial acceleration uncertainty of a new track, pixels per frame². Finite, > 0.
    /// Default 1.
    pub initial_acceleration_std: f64,
    /// Camera-aware prediction: add the camera's displacement (the [`CameraMotion`] given to
    /// [`Tracker::step`]) to each prediction. When true, a step without camera motion is an
    /// error; when false, camera motion given to a step is ignored. Default false (issue 7:
    /// the default changes only once it is shown to help on handheld sequences).
    pub camera_aware: bool,
    /// Also report the frames a confirmed track coasted through between two matches
    /// (states with `matched = false`, the last box moved to the predicted position).
    /// Default false: only matched frames are reported.
    pub report_coasting: bool,
    /// Size-scaled gate (issue 14 item 6): a track's gate is the larger of
    /// [`TrackerParams::gate`] and this multiple of the larger side of its last matched box, so
    /// that a large object, whose centroid jumps by a fraction of its size as its region
    /// changes shape, stays paired. Finite, ≥ 0; 0 turns it off. Default 0.5, chosen on the
    /// tune split (see `docs/choices.md`, "Identity").
    pub size_gate: f64,
    /// Size-scaled measurement noise (issue 14 item 6): a detection's centroid is measured
    /// with σ_m the larger of [`TrackerParams::measurement_noise`] and this multiple of the
    /// larger side of its box, so that the filter trusts the centroid of a large region, which
    /// moves as the region changes shape, less than a small one's. Finite, ≥ 0; 0 turns it
    /// off. Default 0 (see `docs/choices.md`, "Identity").
    pub size_noise: f64,
    /// Overlap-aware association (issue 14 item 6): before the assignment, the detections
    /// that lie at least this fraction of their box's area inside one confirmed track's
    /// predicted box (its last box moved to the prediction), and inside no other's, are joined
    /// into one detection when there are several of them (the union box; the area-weighted
    /// centroid and region flow; the largest score). A large object that the detector splits
    /// into parts then stays one track. In `[0, 1]`; 0 turns it off. Default 0.
    pub merge_overlap: f64,
    /// Re-identification (issue 14 item 6): a confirmed track that has missed more than
    /// [`TrackerParams::max_misses`] frames is kept, lost (out of the first assignment, no
    /// coasting states), for up to this many more frames. After the first assignment, the
    /// detections left over are assigned to the confirmed tracks left over that have missed a
    /// frame or more (coasting or lost), on the distance from a track's last matched position
    /// carried by its velocity then to this frame, within the track's gate: an object lost
    /// for a few frames, or whose Kalman prediction ran off, keeps its identifier. Default 0
    /// (off). A track then ends, and is handed out, up to this many frames later.
    pub reid_frames: usize,
}

impl Default for TrackerParams {
    fn default() -> Self {
        TrackerParams {
            model: MotionModel::ConstantAcceleration,
            gate: 25.0,
            min_hits: 3,
            max_misses: 5,
            measurement_noise: 2.0,
            position_noise: 1.0,
            velocity_noise: 0.5,
            acceleration_noise: 0.1,
            initial_velocity_std: 5.0,
            initial_acceleration_std: 1.0,
            camera_aware: false,
            report_coasting: false,
            size_gate: 0.5,
            size_noise: 0.0,
            merge_overlap: 0.0,
            reid_frames: 0,
        }
    }
}

impl TrackerParams {
    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), Error> {
        let bad =
            |name: &'static str, value: String, reason: &'static str| Err(Error::InvalidParam { name, value, reason });
        let positive = [
            ("gate", self.gate),
            ("measurement_noise", self.measurement_noise),
            ("initial_velocity_std", self.initial_velocity_std),
            ("initial_acceleration_std", self.initial_acceleration_std),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, v.to_string(), "must be a finite number > 0");
            }
        }
        let non_negative = [
            ("position_noise", self.position_noise),
            ("velocity_noise", self.velocity_noise),
            ("acceleration_noise", self.acceleration_noise),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, v.to_string(), "must be a finite number ≥ 0");
            }
        }
        if self.min_hits == 0 {
            return bad("min_hits", "0".into(), "must be at least 1");
        }
        if !(self.size_gate.is_finite() && self.size_gate >= 0.0) {
            return bad("size_gate", self.size_gate.to_string(), "must be a finite number ≥ 0");
        }
        if !(self.size_noise.is_finite() && self.size_noise >= 0.0) {
            return bad("size_noise", self.size_noise.to_string(), "must be a finite number ≥ 0");
        }
        if !(0.0..=1.0).contains(&self.merge_overlap) {
            return bad(
                "merge_overlap",
                self.merge_overlap.to_string(),
                "must be a number in [0, 1]",
            );
        }
        Ok(())
    }
}

/// The camera's image motion between consecutive frames, for camera-aware prediction.
pub trait CameraMotion {
    /// The displacement `(dx, dy)`, in pixels, that the camera gives the scene point at pixel
    /// position `(x, y)` of frame `frame` on its way to frame `frame + 1` (flow field `frame`),
    /// or `None` when it is not known for that frame.
    fn displacement(&self, frame: usize, x: f64, y: f64) -> Option<(f64, f64)>;
}

/// Camera flow fields, field `k` mapping frame `k` to frame `k + 1` (e.g. the fitted camera
/// model's flow), sampled bilinearly at the position: pixel `(c, r)` has its centre at
/// `(c + 0.5, r + 0.5)`, positions outside the grid take the nearest edge value.
#[derive(Debug, Clone, Copy)]
pub struct CameraFlows<'a>(pub &'a [Flow]);

impl CameraMotion for CameraFlows<'_> {
    fn displacement(&self, frame: usize, x: f64, y: f64) -> Option<(f64, f64)> {
        let flow = self.0.get(frame)?;
        sample_bilinear(flow.dim(), x, y, |r, c| (flow.u()[[r, c]], flow.v()[[r, c]]))
    }
}

/// A camera flow volume (`Vx + i·Vy`, field `k` mapping frame `k` to `k + 1`), sampled as
/// [`CameraFlows`] does.
impl CameraMotion for FlowVolume {
    fn displacement(&self, frame: usize, x: f64, y: f64) -> Option<(f64, f64)> {
        if frame >= self.len() {
            return None;
        }
        let plane = self.plane(frame);
        sample_bilinear(plane.dim(), x, y, |r, c| (plane[[r, c]].re, plane[[r, c]].im))
    }
}

/// Bilinear interpolation of a vector field given by `at(row, col)` on an `h × w` grid at
/// pixel position `(x, y)` (centres at half-integers, clamped to the grid).
fn sample_bilinear(
    (h, w): (usize, usize),
    x: f64,
    y: f64,
    at: impl Fn(usize, usize) -> (f32, f32),
) -> Option<(f64, f64)> {
    if h == 0 || w == 0 || !x.is_finite() || !y.is_finite() {
        return None;
    }
    let fx = (x - 0.5).clamp(0.0, (w - 1) as f64);
    let fy = (y - 0.5).clamp(0.0, (h - 1) as f64);
    let (c0, r0) = (fx.floor() as usize, fy.floor() as usize);
    let (c1, r1) = ((c0 + 1).min(w - 1), (r0 + 1).min(h - 1));
    let (tx, ty) = (fx - c0 as f64, fy - r0 as f64);
    let lerp = |a: (f32, f32), b: (f32, f32), t: f64| {
        (
            f64::from(a.0) * (1.0 - t) + f64::from(b.0) * t,
            f64::from(a.1) * (1.0 - t) + f64::from(b.1) * t,
        )
    };
    let top = lerp(at(r0, c0), at(r0, c1), tx);
    let bottom = lerp(at(r1, c0), at(r1, c1), tx);
    Some((top.0 * (1.0 - ty) + bottom.0 * ty, top.1 * (1.0 - ty) + bottom.1 * ty))
}

/// Camera motion from a function `(frame, x, y) → (dx, dy)`, e.g. a fitted
/// [`crate::motion::RigidMotion`] per frame.
pub struct CameraFn<F>(pub F);

impl<F: Fn(usize, f64, f64) -> (f64, f64)> CameraMotion for CameraFn<F> {
    fn displacement(&self, frame: usize, x: f64, y: f64) -> Option<(f64, f64)> {
        Some((self.0)(frame, x, y))
    }
}

/// Errors of the `track` module; each `Display` text is one line.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter outside its documented range.
    #[error("tracker parameter {name} = {value}: {reason}")]
    InvalidParam {
        /// Field name in [`TrackerParams`].
        name: &'static str,
        /// The value given.
        value: String,
        /// The valid range.
        reason: &'static str,
    },
    /// A track that [`filter::motion_check`] cannot decide on: a matched state without its
    /// detection's region flow (the detector was not given the flows to measure it).
    #[error("motion check: track {id} has no region flow in frame {frame}; the detector must measure region flows (or set filter.motion_check = false)")]
    NoRegionFlow {
        /// The track.
        id: u64,
        /// The 0-based frame of the state.
        frame: usize,
    },
    /// Frames given to [`Tracker::step`] out of order.
    #[error("tracker: frame {frame} follows frame {previous}; frames must be consecutive")]
    FrameOrder {
        /// The previous frame.
        previous: usize,
        /// The frame given.
        frame: usize,
    },
    /// A detection given to [`Tracker::step`] for another frame than its own.
    #[error("tracker: a detection of frame {found} was given for frame {frame}")]
    DetectionFrame {
        /// The frame being tracked.
        frame: usize,
        /// The detection's frame.
        found: usize,
    },
    /// A detection past the end of the sequence given to [`track_detections`].
    #[error("tracker: a detection of frame {found} lies past the sequence's {frames} frames")]
    OutOfRange {
        /// The detection's frame.
        found: usize,
        /// Number of frames in the sequence.
        frames: usize,
    },
    /// A detection with a non-finite centroid.
    #[error("tracker: a detection in frame {frame} has a non-finite centroid")]
    NonFinite {
        /// The frame.
        frame: usize,
    },
    /// Camera-aware prediction without the camera's motion for a frame.
    #[error("tracker: camera-aware prediction needs the camera motion from frame {frame} to frame {}, which was not given", frame + 1)]
    MissingCamera {
        /// The flow field (frame it starts from) that is missing.
        frame: usize,
    },
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    #[test]
    fn flow_camera_samples_bilinearly_at_pixel_centres() {
        // u = column index, v = 2 · row index: bilinear sampling reproduces a linear field
        // exactly (up to f64 rounding of small integers: exact).
        let u = Array2::from_shape_fn((4, 5), |(_, c)| c as f32);
        let v = Array2::from_shape_fn((4, 5), |(r, _)| 2.0 * r as f32);
        let flows = vec![Flow::new(u, v)];
        let cam = CameraFlows(&flows);
        assert_eq!(cam.displacement(0, 0.5, 0.5), Some((0.0, 0.0)));
        assert_eq!(cam.displacement(0, 2.75, 1.25), Some((2.25, 1.5)));
        // Outside the grid: nearest edge.
        assert_eq!(cam.displacement(0, 100.0, -3.0), Some((4.0, 0.0)));
        assert_eq!(cam.displacement(1, 1.0, 1.0), None);
        // The same field as a volume samples the same.
        let vol = FlowVolume::from_fields(&flows);
        assert_eq!(vol.displacement(0, 2.75, 1.25), Some((2.25, 1.5)));
        assert_eq!(vol.displacement(1, 2.75, 1.25), None);
    }

    #[test]
    fn params_are_validated() {
        assert!(TrackerParams::default().validate().is_ok());
        let p = TrackerParams {
            gate: 0.0,
            ..TrackerParams::default()
        };
        assert_eq!(
            p.validate().unwrap_err().to_string(),
            "tracker parameter gate = 0: must be a finite number > 0"
        );
        let p = TrackerParams {
            min_hits: 0,
            ..TrackerParams::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("min_hits"));
        let p = TrackerParams {
            velocity_noise: f64::NAN,
            ..TrackerParams::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("velocity_noise = NaN"));
        let p = TrackerParams {
            size_gate: -1.0,
            ..TrackerParams::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("size_gate = -1"));
        let p = TrackerParams {
            merge_overlap: 1.5,
            ..TrackerParams::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("merge_overlap = 1.5"));
        let p = TrackerParams {
            size_noise: f64::INFINITY,
            ..TrackerParams::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("size_noise = inf"));
    }
}
