use std::time::Instant;

use super::{PipelineConfig, PipelineOutput, StageVolumes};
use crate::core::{FlowVolume, Image, Progress};
use crate::{decompose, detect, flow, motion, track};

/// Errors of the pipeline: the stage that failed and its error.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Fewer frames than the pipeline needs.
    #[error("{found} frame(s) given, but the pipeline needs at least {needed}")]
    TooFewFrames {
        /// Frames given.
        found: usize,
        /// Frames needed.
        needed: usize,
    },
    /// The flow stage failed.
    #[error("flow: {0}")]
    Flow(#[from] flow::Error),
    /// The camera-model or outlier stage failed.
    #[error("camera model: {0}")]
    Motion(#[from] motion::Error),
    /// The decomposition failed.
    #[error("decomposition: {0}")]
    Decompose(#[from] decompose::Error),
    /// Detection failed.
    #[error("detection: {0}")]
    Detect(#[from] detect::Error),
    /// Tracking failed.
    #[error("tracking: {0}")]
    Track(#[from] track::Error),
}

/// The least number of frames the pipeline runs on: two flow fields are needed for the
/// outlier test and the temporal decomposition to mean anything.
pub const MIN_FRAMES: usize = 3;

/// A pipeline with validated parameters, ready to run on sequences.
#[derive(Debug, Clone)]
pub struct Pipeline {
    config: PipelineConfig,
}

impl Pipeline {
    /// Validates every stage's parameters once.
    ///
    /// # Errors
    /// The first stage whose parameters are out of range.
    pub fn new(config: PipelineConfig) -> Result<Self, Error> {
        flow::FlowSolver::new(&config.flow)?;
        config.camera.smoothing.validate()?;
        if config.outliers.kappa.is_nan() || config.outliers.kappa <= 0.0 {
            return Err(Error::Motion(motion::Error::BadParameter {
                name: "kappa",
                value: config.outliers.kappa.to_string(),
                reason: "must be a number > 0",
            }));
        }
        config.decompose.params.validate()?;
        config.detect.validate()?;
        config.track.validate()?;
        config.filter.validate()?;
        Ok(Pipeline { config })
    }

    /// The parameters in force.
    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }

    /// Checks that every stage can run on a clip of `frames` frames of `h × w` pixels, before
    /// any work: enough frames, frames large enough for the flow, the camera model planned
    /// for the size, and the decomposition's transform planned for the `(frames − 1, h, w)`
    /// flow volume (so that, say, too many wavelet levels or curvelet scales for a short clip
    /// are refused at once rather than after the flow). [`Pipeline::run`] and
    /// [`Pipeline::run_on_flow`] call it first; a caller that knows the shape before reading
    /// the frames should call it then.
    ///
    /// # Errors
    /// The first stage that cannot run on that shape.
    pub fn check(&self, frames: usize, (h, w): (usize, usize)) -> Result<(), Error> {
        if frames < MIN_FRAMES {
            return Err(Error::TooFewFrames {
                found: frames,
                needed: MIN_FRAMES,
            });
        }
        flow::check_frame_size(w, h)?;
        self.check_fields((frames - 1, h, w))
    }

    /// [`Pipeline::check`] for a flow volume of `(T, H, W)`: stages 2 to 6.
    fn check_fields(&self, shape: (usize, usize, usize)) -> Result<(), Error> {
        let (t, h, w) = shape;
        if t + 1 < MIN_FRAMES {
            return Err(Error::TooFewFrames {
                found: t + 1,
                needed: MIN_FRAMES,
            });
        }
        motion::Camera::new(h, w, &self.config.camera)?;
        if let Some(kind) = self.config.decompose.kind_for(shape) {
            decompose::plan(&kind, shape)?;
        }
        Ok(())
    }

    /// Runs every stage on `frames` (at least [`MIN_FRAMES`], all of one size).
    pub fn run(&self, frames: &[Image], progress: &dyn Progress) -> Result<PipelineOutput, Error> {
        let dim = frames.first().map_or((0, 0), Image::dim);
        self.check(frames.len(), dim)?;
        let flows = self.flow(frames, progress)?;
        // Checked above for this shape: the transform is not planned a second time.
        self.run_checked(flows.0, flows.1, progress)
    }

    /// Stage 1 only: the flow fields between consecutive frames, and its wall time.
    pub fn flow(&self, frames: &[Image], progress: &dyn Progress) -> Result<(FlowVolume, f64), Error> {
        if frames.len() < MIN_FRAMES {
            return Err(Error::TooFewFrames {
                found: frames.len(),
                needed: MIN_FRAMES,
            });
        }
        let t = Instant::now();
        let fields = flow::sequence_flow(frames, &self.config.flow, progress)?;
        progress.finish();
        Ok((FlowVolume::from_fields(&fields), t.elapsed().as_secs_f64()))
    }

    /// Stages 2 to 6 on an already computed flow volume (`flow_seconds` is recorded as the
    /// flow stage's time), so several configurations can share one flow computation.
    pub fn run_on_flow(
        &self,
        flow: FlowVolume,
        flow_seconds: f64,
        progress: &dyn Progress,
    ) -> Result<PipelineOutput, Error> {
        self.check_fields(flow.dim())?;
        self.run_checked(flow, flow_seconds, progress)
    }

    /// [`Pipeline::run_on_flow`] on a volume whose shape [`Pipeline::check_fields`] accepted.
    fn run_checked(
        &self,
        flow: FlowVolume,
        flow_seconds: f64,
        progress: &dyn Progress,
    ) -> Result<PipelineOutput, Error> {
        let cfg = &self.config;
        let mut timings = vec![("flow".to_string(), flow_seconds)];
        let mut timed = |name: &str, t: Instant| timings.push((name.to_string(), t.elapsed().as_secs_f64()));

        let t = Instant::now();
        let mut compensated = flow.clone();
        let camera = motion::compensate_volume(&mut compensated, &cfg.camera)?.camera;
        timed("camera", t);

        let t = Instant::now();
        let outliers = motion::repair_outlier_frames(&mut compensated, &cfg.outliers)?.flagged;
        timed("outliers", t);

        let t = Instant::now();
        let (cartoon, texture) = match cfg.decompose.kind_for(compensated.dim()) {
            None => (None, None),
            Some(kind) => {
                // The same loop and borders as `shimmer decompose` (`decompose_volume`).
                let d = decompose::decompose_volume(compensated.clone(), &kind, &cfg.decompose.params, progress)?;
                progress.finish();
                (Some(d.cartoon), Some(d.texture))
            }
        };
        timed("decompose", t);

        let t = Instant::now();
        let on = cartoon.as_ref().unwrap_or(&compensated);
        let motion = detect::MotionVolumes {
            image: &flow,
            camera: &camera,
        };
        let found = detect::detect_volume_with(on, motion, &cfg.detect)?;
        let peaks: Vec<f32> = (0..on.len())
            .map(|k| on.plane(k).iter().map(|z| z.norm()).fold(0.0, f32::max))
            .collect();
        timed("detect", t);

        let t = Instant::now();
        let camera_motion: Option<&dyn track::CameraMotion> = cfg.track.camera_aware.then_some(&camera as _);
        let tracks = track::track_detections(&found.detections, on.len(), &cfg.track, camera_motion)?;
        timed("track", t);

        let t = Instant::now();
        let tracks = track::motion_check(tracks, &cfg.filter)?;
        timed("filter", t);

        Ok(PipelineOutput {
            volumes: StageVolumes {
                flow,
                camera,
                compensated,
                cartoon,
                texture,
            },
            outliers,
            thresholds: found.thresholds.iter().map(|t| t.value).collect(),
            threshold_stats: found.thresholds,
            peaks,
            detections: found.detections,
            tracks,
            timings,
        })
    }
}
