//! The pipeline on a stream of frames, in bounded memory (issue 15).
//!
//! Frames are pushed one at a time; results come out as they become final:
//!
//! 1. **Flow**: frame pairs are solved as they arrive, a batch of one pair per thread at a
//!    time (pairs in parallel, as [`crate::flow::sequence_flow`]).
//! 2. **Camera model**: per field, as each field arrives.
//! 3. **Outlier frames** and 4. **decomposition**: over temporal windows of
//!    [`StreamParams::window`] fields that overlap by [`StreamParams::overlap`]; window `j`
//!    starts at field `j · (W − O)`. The outlier test (leave-one-out, κ) runs over each
//!    window's fields: κ is measured against the spread of the `W` fields of the window, not
//!    of the whole clip. Results are joined without seams ([`Join`]): each field is taken from
//!    the window whose centre it is nearest (`centre`, the default), or the overlaps are
//!    cross-faded (`crossfade`). The stream's last window is its last `W` fields, so every
//!    window has `W` fields (the transform is planned for one shape) unless the whole stream
//!    is shorter: then its one window is the whole clip, and the result is the whole-clip
//!    pipeline's.
//! 5. **Detection** ([`crate::detect::OnlineDetector`]): causal (the past `w` fields), plus
//!    `integrate / 2` fields ahead with centred temporal integration (none with trailing,
//!    [`crate::detect::DetectParams::integration`]).
//! 6. **Tracking** ([`crate::track::Tracker`]) is online, and 7. the **motion check**
//!    ([`crate::track::OnlineFilter`]) keeps a track as soon as its evidence suffices
//!    ([`crate::track::FilterParams::accept_travel`]) and decides the others when they end.
//!
//! A field's detections are final `W − O/2 + d` fields after it arrives at most (the rest of
//! its window, then the integration's delay `d`, [`crate::detect::DetectParams::delay`]); a
//! track's states once it is kept. The causal decomposition has no windows: its fields wait
//! for `d` fields only.
//! Memory holds about `W` fields of every stage, whatever the stream's length.
//!
//! [`Stream::checkpoint`] takes the stream's state after a window, and [`Pipeline::resume`]
//! continues from it to the same results (`pipeline/checkpoint.rs`).

use std::collections::VecDeque;
use std::time::Instant;

use ndarray::{Array2, Axis};
use serde::{Deserialize, Serialize};

use super::{Error, Pipeline, MIN_FRAMES};
use crate::core::{Complex, Detection, FlowVolume, Image, NoProgress, TrackState};
use crate::detect::{FieldDetections, OnlineDetector, StreamField, Threshold};
use crate::track::{CameraMotion, OnlineFilter, Tracker};
use crate::{decompose, flow, motion};

/// How the windows of a stream are joined where they overlap.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Join {
    /// Each field from the window whose centre it is nearest: the first `O/2` fields of an
    /// overlap from the earlier window, the rest from the later one.
    #[default]
    Centre,
    /// A linear cross-fade over the overlap, from the earlier window to the later one.
    Crossfade,
}

/// The stream's temporal windows (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StreamParams {
    /// `W`: fields per window; 0 runs the whole clip as one window (memory then grows with
    /// the clip). Otherwise at least 4 and more than `overlap`. Default 64 (measured:
    /// `docs/choices.md`, "Streaming").
    pub window: usize,
    /// `O`: fields shared by consecutive windows, less than `window`. Default 16.
    pub overlap: usize,
    /// How overlaps are joined. Default `centre`.
    pub join: Join,
}

impl Default for StreamParams {
    fn default() -> Self {
        StreamParams {
            window: 64,
            overlap: 16,
            join: Join::Centre,
        }
    }
}

impl StreamParams {
    /// Checks the window and overlap.
    ///
    /// # Errors
    /// [`Error::BadStream`] naming the parameter.
    pub fn validate(&self) -> Result<(), Error> {
        if self.window != 0 && self.window < 4 {
            return Err(Error::BadStream(format!(
                "window {} must be 0 (the whole clip) or at least 4 fields",
                self.window
            )));
        }
        if self.window != 0 && self.overlap >= self.window {
            return Err(Error::BadStream(format!(
                "overlap {} must be less than the window ({} fields)",
                self.overlap, self.window
            )));
        }
        Ok(())
    }

    /// The window's length for a clip of `fields` fields (`None`: unknown, a live stream):
    /// `W`, or the whole clip when it is shorter or `W` is 0.
    pub fn window_for(&self, fields: Option<usize>) -> Option<usize> {
        match (self.window, fields) {
            (0, f) => f,
            (w, Some(f)) => Some(w.min(f)),
            (w, None) => Some(w),
        }
    }
}

/// What a stream hands out besides detections and tracks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Collect {
    /// Each field's stage data ([`FieldStages`]) as it becomes final.
    pub stages: bool,
    /// With `stages`, only the fields of frames below this one (e.g. the first window's,
    /// for a report); `None`: every field. A window none of whose fields is collected keeps
    /// neither `V_c` past the decomposition nor the texture at all.
    pub stages_before: Option<usize>,
}

impl Collect {
    /// Every field's stage data.
    pub fn all_stages() -> Self {
        Collect {
            stages: true,
            stages_before: None,
        }
    }
}

/// The stage data of one field.
#[derive(Debug, Clone)]
pub struct FieldStages {
    /// The field's frame (of the whole video: the stream's first frame plus its index).
    pub frame: usize,
    /// `V`.
    pub flow: Array2<Complex>,
    /// `M`.
    pub camera: Array2<Complex>,
    /// `V_c`, outlier fields interpolated.
    pub compensated: Array2<Complex>,
    /// The cartoon `u` and texture `v` (`None` without a decomposition).
    pub parts: Option<(Array2<Complex>, Array2<Complex>)>,
}

/// What became final after a push: fields in order, track states in the order their tracks
/// were decided (each track's in frame order).
#[derive(Debug, Clone, Default)]
pub struct StreamUpdate {
    /// Per field: its frame, detections (frames of the whole video), threshold and peak.
    pub fields: Vec<FieldResult>,
    /// `(track identifier, state)`: states of kept tracks that became final.
    pub states: Vec<(u64, TrackState)>,
    /// Stage data of the fields that became final, when collected.
    pub stages: Vec<FieldStages>,
}

impl StreamUpdate {
    fn extend(&mut self, other: StreamUpdate) {
        self.fields.extend(other.fields);
        self.states.extend(other.states);
        self.stages.extend(other.stages);
    }
}

/// The detection result of one field.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldResult {
    /// The field's frame of the whole video.
    pub frame: usize,
    /// Its detections.
    pub detections: Vec<Detection>,
    /// Its threshold.
    pub threshold: Threshold,
    /// The largest magnitude of the field detection ran on.
    pub peak: f32,
    /// Whether the outlier test flagged and interpolated it.
    pub outlier: bool,
}

/// A field waiting in the window buffer: `V` and `M`.
pub(super) struct Buffered {
    flow: Array2<Complex>,
    camera: Array2<Complex>,
}

/// A field decomposed by the last window processed but not yet final.
pub(super) struct Rest {
    pub(super) field: usize,
    /// What detection runs on: the cartoon `u`, or `V_c` without a decomposition.
    pub(super) on: Array2<Complex>,
    /// The rest of its stage data, only when collected ([`Collect`]): `V_c` and the texture
    /// `v` (`None` without a decomposition).
    pub(super) stages: Option<(Array2<Complex>, Option<Array2<Complex>>)>,
    pub(super) outlier: bool,
}

/// A pipeline run on a stream (module docs); made by [`Pipeline::stream`].
pub struct Stream {
    pub(super) pipeline: Pipeline,
    pub(super) collect: Collect,
    pub(super) first_frame: usize,
    pub(super) dim: Option<(usize, usize)>,
    /// Frames waiting for their flow; the first is the last frame of the previous batch.
    pub(super) frames: Vec<Image>,
    pub(super) frames_in: usize,
    /// The last fields' `V` and `M`, from field `buf_from` on.
    pub(super) buf: VecDeque<Buffered>,
    pub(super) buf_from: usize,
    pub(super) fields_in: usize,
    /// Fields made final by the windows so far.
    pub(super) joined: usize,
    /// Start of the next window.
    pub(super) next_window: usize,
    /// End of the last window processed.
    pub(super) last_end: usize,
    /// The last window's fields past `joined`.
    pub(super) rest: Vec<Rest>,
    /// Whether `rest` was left out of the checkpoint this stream resumed from (join
    /// `centre` needs it only when the stream ends with that window, and then the window is
    /// run again).
    pub(super) rest_dropped: bool,
    /// Windows run so far.
    pub(super) windows: usize,
    pub(super) detector: OnlineDetector,
    /// `M` of the fields given to detection and not yet tracked (and the last one tracked).
    pub(super) cameras: VecDeque<(usize, FlowVolume)>,
    /// Fields flagged as outliers and not yet tracked.
    pub(super) outliers: VecDeque<usize>,
    pub(super) tracker: Tracker,
    pub(super) filter: OnlineFilter,
    /// The causal decomposition (`decompose.transform = "causal"`), planned when the first
    /// field arrives; then there are no windows.
    pub(super) causal: Option<decompose::CausalDecomposer>,
    pub(super) timings: Vec<(String, f64)>,
}

impl Pipeline {
    /// A stream whose first frame is frame `first_frame` of the whole video (0 for a
    /// video's start; frames of results count from it).
    pub fn stream(&self, first_frame: usize, collect: Collect) -> Result<Stream, Error> {
        let cfg = self.config();
        Ok(Stream {
            pipeline: self.clone(),
            collect,
            first_frame,
            dim: None,
            frames: Vec::new(),
            frames_in: 0,
            buf: VecDeque::new(),
            buf_from: 0,
            fields_in: 0,
            joined: 0,
            next_window: 0,
            last_end: 0,
            rest: Vec::new(),
            rest_dropped: false,
            windows: 0,
            detector: OnlineDetector::new(cfg.detect.clone())?,
            cameras: VecDeque::new(),
            outliers: VecDeque::new(),
            tracker: Tracker::new(cfg.track.clone())?,
            filter: OnlineFilter::new(cfg.filter.clone(), cfg.track.report_coasting)?,
            causal: None,
            timings: ["flow", "camera", "outliers", "decompose", "detect", "track", "filter"]
                .iter()
                .map(|s| (s.to_string(), 0.0))
                .collect(),
        })
    }
}

impl Stream {
    /// Frames pushed so far.
    pub fn frames_in(&self) -> usize {
        self.frames_in
    }

    /// Windows run so far (a [`Stream::checkpoint`] is worth taking after each).
    pub fn windows(&self) -> usize {
        self.windows
    }

    /// Wall time per stage so far: (stage, seconds).
    pub fn timings(&self) -> &[(String, f64)] {
        &self.timings
    }

    /// Planes of `h × w` the stream holds now: the frames waiting for their flow, `V` and
    /// `M` of the buffered fields, the last window's share, the camera fields waiting for
    /// tracking, the detector's ([`OnlineDetector::planes_held`]) and the causal
    /// decomposition's history. Bounded by the window
    /// (about `2 W` plus a flow batch), whatever the stream's length: what a test of bounded
    /// memory watches.
    pub fn planes_held(&self) -> usize {
        let rest: usize = self
            .rest
            .iter()
            .map(|r| 1 + r.stages.as_ref().map_or(0, |(_, x)| 1 + usize::from(x.is_some())))
            .sum();
        let causal = self.causal.as_ref().map_or(0, |c| c.planes_held());
        self.frames.len() + 2 * self.buf.len() + rest + self.cameras.len() + self.detector.planes_held() + causal
    }

    fn time(&mut self, stage: usize, t: Instant) {
        self.timings[stage].1 += t.elapsed().as_secs_f64();
    }

    /// The window length in force (`W`, or 0 for the whole clip).
    fn window(&self) -> usize {
        self.pipeline.config().stream.window
    }

    /// Adds the next frame; returns what became final.
    ///
    /// # Errors
    /// A frame of another size than the first ([`Error::FrameSize`]), too small a frame, or
    /// a stage's error.
    pub fn push_frame(&mut self, frame: Image) -> Result<StreamUpdate, Error> {
        let (h, w) = frame.dim();
        match self.dim {
            None => {
                flow::check_frame_size(w, h)?;
                self.dim = Some((h, w));
            }
            Some(d) if d != (h, w) => {
                return Err(Error::FrameSize {
                    frame: self.first_frame + self.frames_in,
                    found: (h, w),
                    expected: d,
                })
            }
            Some(_) => {}
        }
        self.frames_in += 1;
        self.frames.push(frame);
        if self.frames.len() > rayon::current_num_threads() {
            self.flow_batch()
        } else {
            Ok(StreamUpdate::default())
        }
    }

    /// Solves the flow of the frames waiting, keeping the last one for the next pair.
    fn flow_batch(&mut self) -> Result<StreamUpdate, Error> {
        if self.frames.len() < 2 {
            return Ok(StreamUpdate::default());
        }
        let t = Instant::now();
        let fields = flow::sequence_flow(&self.frames, &self.pipeline.config().flow, &NoProgress)?;
        let last = self.frames.pop().expect("two frames or more");
        self.frames.clear();
        self.frames.push(last);
        self.time(0, t);
        self.push_fields(FlowVolume::from_fields(&fields))
    }

    /// Adds the next flow fields `V` (a stream fed with flow rather than frames, e.g. a flow
    /// computed once and shared by several configurations); returns what became final.
    ///
    /// # Errors
    /// As [`Stream::push_frame`].
    pub fn push_fields(&mut self, fields: FlowVolume) -> Result<StreamUpdate, Error> {
        if fields.is_empty() {
            return Ok(StreamUpdate::default());
        }
        let (_, h, w) = fields.dim();
        if self.frames_in == 0 {
            // Fed with flow: the frames are implied.
            match self.dim {
                None => self.dim = Some((h, w)),
                Some(d) if d != (h, w) => {
                    return Err(Error::FrameSize {
                        frame: self.first_frame + self.fields_in,
                        found: (h, w),
                        expected: d,
                    })
                }
                Some(_) => {}
            }
        }
        let t = Instant::now();
        let mut compensated = fields.clone();
        let camera = motion::compensate_volume(&mut compensated, &self.pipeline.config().camera)?.camera;
        self.time(1, t);
        for (v, m) in fields
            .as_complex()
            .axis_iter(Axis(0))
            .zip(camera.as_complex().axis_iter(Axis(0)))
        {
            self.buf.push_back(Buffered {
                flow: v.to_owned(),
                camera: m.to_owned(),
            });
        }
        if self.pipeline.config().decompose.is_causal() {
            return self.push_causal(&compensated);
        }
        self.fields_in += fields.len();
        let mut update = StreamUpdate::default();
        let window = self.window();
        if window == 0 {
            return Ok(update);
        }
        while self.fields_in >= self.next_window + window {
            let start = self.next_window;
            update.extend(self.run_window(start, false)?);
            self.next_window = start + window - self.pipeline.config().stream.overlap;
        }
        // Keep the last W fields (the stream's last window may reach back that far).
        while self.buf.len() > window && self.buf_from < self.next_window {
            self.buf.pop_front();
            self.buf_from += 1;
        }
        Ok(update)
    }

    /// Ends the stream: flushes every stage and returns what became final, with the stage
    /// times.
    ///
    /// # Errors
    /// [`Error::TooFewFrames`] for a stream of fewer than [`MIN_FRAMES`] frames; as
    /// [`Stream::push_frame`].
    pub fn finish(mut self) -> Result<(StreamUpdate, Vec<(String, f64)>), Error> {
        let mut update = self.flow_batch()?;
        let frames = self.fields_in + 1;
        if frames < MIN_FRAMES {
            return Err(Error::TooFewFrames {
                found: if self.frames_in > 0 { self.frames_in } else { frames },
                needed: MIN_FRAMES,
            });
        }
        let n = self.fields_in;
        if self.joined < n && !self.pipeline.config().decompose.is_causal() {
            if self.last_end == n && !self.rest_dropped {
                // The last window processed ends with the stream: its rest is final as it is.
                let rest = std::mem::take(&mut self.rest);
                update.extend(self.emit(rest)?);
            } else {
                let window = self.window();
                let start = if window == 0 { 0 } else { n.saturating_sub(window) };
                update.extend(self.run_window(start, true)?);
            }
        }
        let t = Instant::now();
        let last = self.detector.finish()?;
        self.time(4, t);
        update.extend(self.track(last)?);
        let t = Instant::now();
        let ended = self.tracker.finish();
        let states = self.filter.update(std::iter::empty(), ended)?;
        self.timings[6].1 += t.elapsed().as_secs_f64();
        update.states.extend(states);
        Ok((update, self.timings))
    }

    /// The causal path: each field decomposed with the few before it as it arrives, then
    /// handed to detection at once. No outlier test (a leave-one-out at κ = 5 needs 27
    /// fields or more; `docs/choices.md`, "A causal decomposition").
    fn push_causal(&mut self, compensated: &FlowVolume) -> Result<StreamUpdate, Error> {
        let cfg = self.pipeline.config();
        let (n, h, w) = compensated.dim();
        if self.causal.is_none() {
            self.causal = Some(decompose::CausalDecomposer::new(
                cfg.decompose.causal,
                &cfg.decompose.params,
                (h, w),
            )?);
        }
        let start = self.fields_in;
        let end = start + n;
        let (collect, first_frame) = (self.collect, self.first_frame);
        let wanted = |k: usize| collects(collect, first_frame, k);
        let t = Instant::now();
        // `V_c` as the camera stage left it, borrowed; copied only for collected fields.
        let views: Vec<_> = compensated.as_complex().axis_iter(Axis(0)).collect();
        let texture = (start..end).any(wanted);
        let parts = self.causal.as_mut().expect("planned above").push(&views, texture)?;
        drop(views);
        // Counted once decomposed: a failed push leaves the stream as it was.
        self.fields_in = end;
        self.time(3, t);
        let rest: Vec<Rest> = parts
            .into_iter()
            .enumerate()
            .map(|(k, p)| Rest {
                field: start + k,
                on: p.cartoon,
                stages: wanted(start + k).then(|| (compensated.plane(k).to_owned(), p.texture)),
                outlier: false,
            })
            .collect();
        let update = self.emit(rest)?;
        while self.buf_from < self.joined && !self.buf.is_empty() {
            self.buf.pop_front();
            self.buf_from += 1;
        }
        Ok(update)
    }

    /// Outliers and decomposition over fields `start .. start + W` (to the stream's end when
    /// `last`), then the fields that became final go on to detection.
    fn run_window(&mut self, start: usize, last: bool) -> Result<StreamUpdate, Error> {
        let cfg = self.pipeline.config().clone();
        let end = if last {
            self.fields_in
        } else {
            start + cfg.stream.window
        };
        let (h, w) = self.dim.expect("fields arrived before a window");
        let t_len = end - start;
        let mut vc = FlowVolume::zeros(t_len, h, w);
        for (k, mut plane) in vc.as_complex_mut().axis_iter_mut(Axis(0)).enumerate() {
            let b = &self.buf[start + k - self.buf_from];
            ndarray::Zip::from(&mut plane)
                .and(&b.flow)
                .and(&b.camera)
                .for_each(|d, &v, &m| *d = v - m);
        }
        let t = Instant::now();
        let flagged = motion::repair_outlier_frames(&mut vc, &cfg.outliers)?.flagged;
        self.time(2, t);
        let t = Instant::now();
        // Only fields not yet final are handed on; of those, only collected ones keep `V_c`
        // and the texture (the volume `V_c` then goes into the decomposition, not a copy).
        let from = self.joined.max(start);
        let (collect, first_frame) = (self.collect, self.first_frame);
        let wanted = |k: usize| collects(collect, first_frame, k);
        let keep_stages = (from..end).any(wanted);
        // `on`: what detection runs on; `kept`: `V_c` beside the cartoon, when collected.
        let (on, kept, texture) = match cfg.decompose.kind_for(vc.dim()) {
            None => (vc, None, None),
            Some(kind) => {
                let (input, kept) = if keep_stages {
                    (vc.clone(), Some(vc))
                } else {
                    (vc, None)
                };
                let d = decompose::decompose_volume(input, &kind, &cfg.decompose.params, &NoProgress)?;
                // Without a collected field the texture is dropped here.
                (d.cartoon, kept, keep_stages.then_some(d.texture))
            }
        };
        self.time(3, t);
        let fields: Vec<Rest> = (from - start..t_len)
            .map(|k| Rest {
                field: start + k,
                on: on.plane(k).to_owned(),
                stages: wanted(start + k).then(|| {
                    // Without a decomposition `on` is `V_c` itself.
                    let compensated = kept.as_ref().unwrap_or(&on).plane(k).to_owned();
                    (compensated, texture.as_ref().map(|x| x.plane(k).to_owned()))
                }),
                outlier: flagged.contains(&k),
            })
            .collect();
        drop((on, kept, texture));
        // Final now: up to the stream's end, or up to where the next window's share begins.
        let overlap = cfg.stream.overlap;
        let final_end = match (last, cfg.stream.join) {
            (true, _) => end,
            (false, Join::Centre) => end - (overlap - overlap / 2),
            (false, Join::Crossfade) => end - overlap,
        };
        let previous = std::mem::take(&mut self.rest);
        let mut now = Vec::new();
        let mut later = Vec::new();
        for mut f in fields {
            if cfg.stream.join == Join::Crossfade {
                if let Some(p) = previous.iter().find(|p| p.field == f.field) {
                    // The earlier window's share falls from 1 to 0 across the overlap.
                    let (from, to) = (previous[0].field, previous[previous.len() - 1].field + 1);
                    let a = ((f.field - from) as f32 + 0.5) / (to - from) as f32;
                    blend(&mut f.on, &p.on, a);
                    if let (Some((vc, x)), Some((pvc, px))) = (f.stages.as_mut(), p.stages.as_ref()) {
                        blend(vc, pvc, a);
                        if let (Some(x), Some(px)) = (x.as_mut(), px.as_ref()) {
                            blend(x, px, a);
                        }
                    }
                    f.outlier |= p.outlier;
                }
            }
            if f.field < final_end {
                now.push(f);
            } else {
                later.push(f);
            }
        }
        self.rest = later;
        self.rest_dropped = false;
        self.last_end = end;
        self.windows += 1;
        self.emit(now)
    }

    /// Hands fields made final by the windows to detection and tracking, a few at a time
    /// (twice the threads: detection runs them in parallel), so that the copies of `V` and
    /// `M` handed to detection are held for those few only; the results are those of one
    /// push of all (detection decides fields in order, each from the fields before it).
    fn emit(&mut self, fields: Vec<Rest>) -> Result<StreamUpdate, Error> {
        let Some(last) = fields.last() else {
            return Ok(StreamUpdate::default());
        };
        self.joined = last.field + 1;
        let batch = 2 * rayon::current_num_threads().max(1);
        let mut update = StreamUpdate::default();
        let mut fields = fields.into_iter().peekable();
        while fields.peek().is_some() {
            let mut stages = Vec::new();
            let mut pushed = Vec::with_capacity(batch);
            for f in fields.by_ref().take(batch) {
                let b = &self.buf[f.field - self.buf_from];
                let (flow, camera) = (b.flow.clone(), b.camera.clone());
                if f.outlier {
                    self.outliers.push_back(f.field);
                }
                self.cameras
                    .push_back((f.field, FlowVolume::from_complex(camera.clone().insert_axis(Axis(0)))));
                let on = match &f.stages {
                    Some((compensated, texture)) => {
                        stages.push(FieldStages {
                            frame: self.first_frame + f.field,
                            flow: flow.clone(),
                            camera: camera.clone(),
                            compensated: compensated.clone(),
                            parts: texture.as_ref().map(|x| (f.on.clone(), x.clone())),
                        });
                        f.on
                    }
                    None => f.on,
                };
                pushed.push(StreamField {
                    on,
                    motion: Some((flow, camera)),
                });
            }
            let t = Instant::now();
            let decided = self.detector.push(pushed)?;
            self.time(4, t);
            let mut u = self.track(decided)?;
            u.stages = stages;
            update.extend(u);
        }
        Ok(update)
    }

    /// Tracks and filters the fields detection decided.
    fn track(&mut self, decided: Vec<FieldDetections>) -> Result<StreamUpdate, Error> {
        let mut update = StreamUpdate::default();
        let camera_aware = self.pipeline.config().track.camera_aware;
        for fd in decided {
            let frame = self.first_frame + fd.field;
            let detections: Vec<Detection> = fd
                .detections
                .into_iter()
                .map(|mut d| {
                    d.frame = frame;
                    d
                })
                .collect();
            let t = Instant::now();
            // The camera of the field before this one (camera-aware prediction).
            while self.cameras.len() > 1 && self.cameras[1].0 < fd.field {
                self.cameras.pop_front();
            }
            let previous = self
                .cameras
                .front()
                .filter(|(k, _)| k + 1 == fd.field)
                .map(|(k, m)| OneField {
                    frame: self.first_frame + k,
                    volume: m,
                });
            let camera: Option<&dyn CameraMotion> = if camera_aware {
                previous.as_ref().map(|c| c as &dyn CameraMotion)
            } else {
                None
            };
            self.tracker.step(frame, &detections, camera)?;
            self.timings[5].1 += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let ended = self.tracker.take_ended();
            let states = self.filter.update(self.tracker.confirmed(), ended)?;
            self.timings[6].1 += t.elapsed().as_secs_f64();
            update.states.extend(states);
            while self.outliers.front().is_some_and(|&k| k < fd.field) {
                self.outliers.pop_front();
            }
            let outlier = self.outliers.front() == Some(&fd.field);
            update.fields.push(FieldResult {
                frame,
                detections,
                threshold: fd.threshold,
                peak: fd.peak,
                outlier,
            });
        }
        Ok(update)
    }
}

/// Whether the stage data of field `field` of a stream whose first frame is `first_frame`
/// is collected.
fn collects(collect: Collect, first_frame: usize, field: usize) -> bool {
    collect.stages && collect.stages_before.is_none_or(|n| first_frame + field < n)
}

/// `dst = (1 − a)·earlier + a·dst`.
fn blend(dst: &mut Array2<Complex>, earlier: &Array2<Complex>, a: f32) {
    ndarray::Zip::from(dst)
        .and(earlier)
        .for_each(|d, &e| *d = e * (1.0 - a) + *d * a);
}

/// One camera flow field, for the tracker's camera-aware prediction.
struct OneField<'a> {
    frame: usize,
    /// The field, as a volume of one.
    volume: &'a FlowVolume,
}

impl CameraMotion for OneField<'_> {
    fn displacement(&self, frame: usize, x: f64, y: f64) -> Option<(f64, f64)> {
        (frame == self.frame).then(|| self.volume.displacement(0, x, y))?
    }
}

crate::core::bin::bin_struct!(Rest {
    field,
    on,
    stages,
    outlier
});
crate::core::bin::bin_struct!(Threshold { mean, std, value });
crate::core::bin::bin_struct!(FieldResult {
    frame,
    detections,
    threshold,
    peak,
    outlier
});
