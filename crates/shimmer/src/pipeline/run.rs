use std::time::Instant;

use ndarray::{Array2, Axis};

use super::stream::{Collect, FieldResult, FieldStages, StreamUpdate};
use super::{PipelineConfig, PipelineOutput, StageVolumes};
use crate::core::{Complex, FlowVolume, Image, Progress, Track, TrackState};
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
    /// A stream's checkpoint cannot be resumed (torn, of another version or configuration).
    #[error("checkpoint: {0}")]
    BadCheckpoint(String),
    /// The stream's window or overlap is out of range.
    #[error("stream: {0}")]
    BadStream(String),
    /// A frame of a stream differs in size from the first.
    #[error("frame {frame} is {}×{} (width × height) but the first frame is {}×{}", found.1, found.0, expected.1, expected.0)]
    FrameSize {
        /// The frame (0-based, of the whole video).
        frame: usize,
        /// Its `(height, width)`.
        found: (usize, usize),
        /// The first frame's.
        expected: (usize, usize),
    },
}

/// The least number of frames the pipeline runs on: two flow fields are needed for the
/// outlier test and the temporal decomposition to mean anything.
pub const MIN_FRAMES: usize = 3;

/// Peak memory per pixel of each field a run holds at once, bytes ([`Pipeline::memory_estimate`]).
/// At the peak, inside a window's decomposition (3-D curvelets, the default): the window's
/// flow and camera planes (16 bytes a pixel, complex `f32`), the decomposition's `f`, `u`,
/// `v`, its work volume and the output spectrum of its band-by-band projection (40), the
/// curvelet plan's windows (about 11), and the rest (the frames waiting for their flow, the
/// detector's past magnitudes, the last window's share, allocator slack).
///
/// Measured as the slope of `/usr/bin/time -v`'s peak RSS of `shimmer detect --no-report`
/// between two sizes of one scene (courtyard1, seed 3; 192² × 120 frames and 384² × 80
/// frames, both in windows of 64 fields, 65 fields held): 189 and 685 MiB, 72.3 bytes per
/// pixel and field (`bench/README.md`, "Streaming pipeline"). It was 99 before the
/// decomposition stopped holding every curvelet coefficient (about 4 volumes) and a copy of
/// `V_c`, and the texture unless stage data is collected. The report's sample is not in it
/// (the command adds it).
pub const BYTES_PER_PIXEL_FIELD: u64 = 73;

/// Bytes per pixel of each field the detector holds for its temporal integration
/// (`detect.integrate − 1` of them beyond the one [`BYTES_PER_PIXEL_FIELD`] counts): the
/// field it detects on, its optical flow and its camera flow, three complex `f32` planes
/// (24 bytes), and its own magnitude for the refinement's thresholds (4). Counted, not
/// measured: [`BYTES_PER_PIXEL_FIELD`] was measured with `integrate = 1`.
pub const DETECTOR_BYTES_PER_PIXEL_FIELD: u64 = 28;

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
        if config.decompose.is_causal() {
            config.decompose.causal.validate()?;
        }
        config.detect.validate()?;
        config.track.validate()?;
        config.filter.validate()?;
        config.stream.validate()?;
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

    /// About how many bytes a run of `frames` frames of `h × w` holds at its peak (`None`:
    /// a stream of unknown length): [`BYTES_PER_PIXEL_FIELD`] for each pixel of the fields
    /// it holds at once, a window's (`W` fields, or the whole clip when it is shorter or
    /// `[stream] window` is 0) plus one, and [`DETECTOR_BYTES_PER_PIXEL_FIELD`] for each of
    /// the `integrate − 1` further fields the detector holds for its temporal integration.
    /// `None` when that is unbounded (a whole-clip stream of unknown length).
    pub fn memory_estimate(&self, frames: Option<usize>, (h, w): (usize, usize)) -> Option<u64> {
        let fields = if self.config.decompose.is_causal() {
            // No windows: a flow batch of fields at a time (one pair per thread), and the
            // history's spatial coefficients (one complex plane each, 8 of the 73 bytes).
            let batch = rayon::current_num_threads().max(1) as u64;
            batch + (self.config.decompose.causal.history as u64 * 8).div_ceil(BYTES_PER_PIXEL_FIELD)
        } else {
            self.config.stream.window_for(frames.map(|f| f.saturating_sub(1)))? as u64
        };
        let held = self.config.detect.integrate.saturating_sub(1) as u64;
        let per_pixel = BYTES_PER_PIXEL_FIELD * (fields + 1) + DETECTOR_BYTES_PER_PIXEL_FIELD * held;
        Some(per_pixel * h as u64 * w as u64)
    }

    /// [`Pipeline::check`] for a flow volume of `(T, H, W)`: stages 2 to 6, the
    /// decomposition planned for the stream's window (`W` fields, or the whole clip when it
    /// is shorter).
    fn check_fields(&self, shape: (usize, usize, usize)) -> Result<(), Error> {
        let (t, h, w) = shape;
        if t + 1 < MIN_FRAMES {
            return Err(Error::TooFewFrames {
                found: t + 1,
                needed: MIN_FRAMES,
            });
        }
        motion::Camera::new(h, w, &self.config.camera)?;
        if self.config.decompose.is_causal() {
            decompose::CausalDecomposer::new(self.config.decompose.causal, &self.config.decompose.params, (h, w))?;
            return Ok(());
        }
        let window = (self.config.stream.window_for(Some(t)).unwrap_or(t), h, w);
        if let Some(kind) = self.config.decompose.kind_for(window) {
            decompose::plan(&kind, window)?;
        }
        Ok(())
    }

    /// Runs every stage on `frames` (at least [`MIN_FRAMES`], all of one size): the
    /// [`Stream`](super::Stream) fed every frame, its results gathered with every stage's
    /// volumes.
    pub fn run(&self, frames: &[Image], progress: &dyn Progress) -> Result<PipelineOutput, Error> {
        self.run_collecting(frames, Collect::all_stages(), progress)
    }

    /// [`Pipeline::run`] gathering the stage data `collect` asks for: with
    /// `Collect::default()` the output's volumes are empty and the run holds no more than
    /// its windows (and the results).
    pub fn run_collecting(
        &self,
        frames: &[Image],
        collect: Collect,
        progress: &dyn Progress,
    ) -> Result<PipelineOutput, Error> {
        let dim = frames.first().map_or((0, 0), Image::dim);
        self.check(frames.len(), dim)?;
        let mut stream = self.stream(0, collect)?;
        let mut gathered = Gathered::default();
        progress.start(frames.len() as u64, "frames");
        for f in frames {
            gathered.add(stream.push_frame(f.clone())?);
            progress.advance(1);
        }
        let (last, timings) = stream.finish()?;
        gathered.add(last);
        progress.finish();
        Ok(gathered.output(timings))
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
    /// flow stage's time), so several configurations can share one flow computation: the
    /// [`Stream`](super::Stream) fed the fields.
    pub fn run_on_flow(
        &self,
        flow: FlowVolume,
        flow_seconds: f64,
        progress: &dyn Progress,
    ) -> Result<PipelineOutput, Error> {
        self.check_fields(flow.dim())?;
        let mut stream = self.stream(0, Collect::all_stages())?;
        let mut gathered = Gathered::default();
        let _ = progress;
        gathered.add(stream.push_fields(flow)?);
        let (last, mut timings) = stream.finish()?;
        gathered.add(last);
        timings[0].1 = flow_seconds;
        Ok(gathered.output(timings))
    }
}

/// A stream's updates gathered into a [`PipelineOutput`] (the stage volumes of the fields
/// whose [`FieldStages`] were added).
#[derive(Debug, Default)]
pub struct Gathered {
    fields: Vec<FieldResult>,
    stages: Vec<FieldStages>,
    states: Vec<(u64, TrackState)>,
}

impl Gathered {
    /// Adds an update.
    pub fn add(&mut self, u: StreamUpdate) {
        self.fields.extend(u.fields);
        self.stages.extend(u.stages);
        self.states.extend(u.states);
    }

    /// The fields gathered so far.
    pub fn fields(&self) -> usize {
        self.fields.len()
    }

    /// Everything gathered, with the stream's stage times.
    pub fn output(self, timings: Vec<(String, f64)>) -> PipelineOutput {
        let stack = |planes: Vec<Array2<Complex>>| {
            if planes.is_empty() {
                return FlowVolume::zeros(0, 0, 0);
            }
            let views: Vec<_> = planes.iter().map(|p| p.view()).collect();
            FlowVolume::from_complex(ndarray::stack(Axis(0), &views).expect("fields of one size"))
        };
        let mut flow = Vec::new();
        let mut camera = Vec::new();
        let mut compensated = Vec::new();
        let mut cartoon = Vec::new();
        let mut texture = Vec::new();
        for s in self.stages {
            flow.push(s.flow);
            camera.push(s.camera);
            compensated.push(s.compensated);
            if let Some((c, t)) = s.parts {
                cartoon.push(c);
                texture.push(t);
            }
        }
        let has_parts = !cartoon.is_empty();
        let mut tracks: Vec<Track> = Vec::new();
        let mut states = self.states;
        states.sort_by_key(|(id, s)| (*id, s.frame));
        for (id, s) in states {
            match tracks.last_mut() {
                Some(t) if t.id == id => t.states.push(s),
                _ => tracks.push(Track { id, states: vec![s] }),
            }
        }
        PipelineOutput {
            volumes: StageVolumes {
                flow: stack(flow),
                camera: stack(camera),
                compensated: stack(compensated),
                cartoon: has_parts.then(|| stack(cartoon)),
                texture: has_parts.then(|| stack(texture)),
            },
            outliers: self.fields.iter().filter(|f| f.outlier).map(|f| f.frame).collect(),
            thresholds: self.fields.iter().map(|f| f.threshold.value).collect(),
            threshold_stats: self.fields.iter().map(|f| f.threshold).collect(),
            peaks: self.fields.iter().map(|f| f.peak).collect(),
            detections: self.fields.into_iter().flat_map(|f| f.detections).collect(),
            tracks,
            timings,
        }
    }
}
