//! What the page of `shimmer watch` shows, made as the stream's results become final: the
//! [`Painter`] (on the pipeline's thread) keeps the frames whose fields are not yet final,
//! draws the newest final one with its tracks ([`shimmer::viz::annotate_frame`], as
//! `detect`'s annotated pictures), encodes it as JPEG and hands it with the state to the
//! [`View`], which the server's threads read.
//!
//! Memory: the view holds the latest JPEG and the latest state only; a client that reads
//! slowly gets the newest frame when it is ready for one, never a queue. The painter holds
//! the frames read whose fields are not final yet (at most the stream's window and its flow
//! batch, as the stream itself does; stored as 8-bit grey, a quarter of the stream's f32), the
//! last [`TRAIL`] centres of each track seen in that span, and the set of kept track ids
//! (16 bytes or so a track) to count them.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use ndarray::Array2;
use serde::Serialize;
use shimmer::core::{Image, TrackState};
use shimmer::pipeline::StreamUpdate;
use shimmer::viz::{annotate_frame, Annotation, TrackMark};

/// Centres of a track's trail drawn behind its box (as `detect`'s annotated frames).
pub const TRAIL: usize = 15;
/// JPEG quality of the streamed frames (0–100): boxes and labels stay crisp at about a
/// tenth of the raw frame's bytes.
const JPEG_QUALITY: u8 = 85;
/// Frames over which the recent rate (`fps`) is measured.
const RATE_FRAMES: usize = 64;

/// One track as the state shows it.
#[derive(Debug, Clone, Serialize)]
pub struct TrackNow {
    /// The track's id (as in `tracks.txt`).
    pub id: u64,
    /// `[left, top, width, height]` in pixels.
    #[serde(rename = "box")]
    pub bbox: [f64; 4],
    /// `[vx, vy]` in px/frame.
    pub velocity: [f64; 2],
    /// Whether a detection was matched to it in this frame (else it coasts).
    pub matched: bool,
}

/// The delay of the shown frame: from its arrival to its field's results being final.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Latency {
    /// Frames read after it before it became final.
    pub frames: usize,
    /// Seconds from its arrival to its results.
    pub seconds: f64,
}

/// `/state.json`.
#[derive(Debug, Clone, Default, Serialize)]
pub struct State {
    /// The input as given.
    pub input: String,
    /// Frame width in pixels.
    pub width: usize,
    /// Frame height in pixels.
    pub height: usize,
    /// The frames in the input, when known (a file; not a pipe).
    pub total: Option<usize>,
    /// The shown frame, 1-based (as in `tracks.txt`); null before the first is final.
    pub frame: Option<usize>,
    /// Frames read so far.
    pub frames_read: usize,
    /// The kept tracks at the shown frame, by id.
    pub tracks: Vec<TrackNow>,
    /// Tracks kept so far (ids seen).
    pub tracks_kept: usize,
    /// Frames read per second over the last [`RATE_FRAMES`] frames; null before two.
    pub fps: Option<f64>,
    /// Frames read per second since the first.
    pub fps_mean: Option<f64>,
    /// The shown frame's latency; null before the first is final.
    pub latency: Option<Latency>,
    /// JPEG frames made so far (the number of the one `/frame.jpg` serves).
    pub jpeg: u64,
    /// Whether the input has ended and every result is final.
    pub finished: bool,
    /// Why the run stopped, if it failed.
    pub error: Option<String>,
}

/// The latest frame and state, shared by the pipeline and the server.
#[derive(Default)]
pub struct View {
    latest: Mutex<Latest>,
    changed: Condvar,
}

/// What the view holds (take it with [`View::lock`]).
#[derive(Default)]
pub struct Latest {
    /// The newest annotated frame, as JPEG.
    pub jpeg: Option<Arc<Vec<u8>>>,
    /// The state.
    pub state: State,
    /// Whether the page (`/`) was served.
    pub page_served: bool,
    /// Requests from viewers answered (page, stream, state or frame).
    pub viewers: u64,
    /// Whether a `/state.json` with `finished` (or `error`) was answered.
    pub end_state_served: bool,
    /// Whether a stream has sent the last frame after the end.
    pub end_frame_streamed: bool,
    /// Streams open now.
    pub streams: usize,
}

impl View {
    /// The view, locked. Every change replaces whole values (a frame, a state), so a panic
    /// while it was held left it consistent, and a poisoned lock is taken back as it is.
    pub fn lock(&self) -> MutexGuard<'_, Latest> {
        self.latest.lock().unwrap_or_else(|poisoned| {
            self.latest.clear_poison();
            poisoned.into_inner()
        })
    }

    /// Changes the view and wakes the streams.
    pub fn change(&self, f: impl FnOnce(&mut Latest)) {
        f(&mut self.lock());
        self.changed.notify_all();
    }

    /// Waits until [`View::change`] is called or `timeout` passes; returns the lock.
    pub fn wait<'a>(&'a self, guard: MutexGuard<'a, Latest>, timeout: Duration) -> MutexGuard<'a, Latest> {
        match self.changed.wait_timeout(guard, timeout) {
            Ok((g, _)) => g,
            Err(poisoned) => {
                self.latest.clear_poison();
                poisoned.into_inner().0
            }
        }
    }

    /// Whether a viewer has seen the end (`--exit-when-done`): the final state answered and,
    /// when the page was loaded, its stream given the last frame; no stream left open.
    pub fn end_seen(&self) -> bool {
        let l = self.lock();
        let finished = l.state.finished || l.state.error.is_some();
        let frame_seen = !l.page_served || l.end_frame_streamed || l.jpeg.is_none();
        finished && l.end_state_served && frame_seen && l.streams == 0
    }
}

/// A track's last centres `(frame, (x, y))`, in frame order.
type Trail = VecDeque<(usize, (f64, f64))>;

/// Makes the view's frames and state from the stream's updates (module docs).
pub struct Painter {
    view: Arc<View>,
    state: State,
    /// Frames read whose fields are not final yet: (frame, grey levels, arrival).
    pending: VecDeque<(usize, Array2<u8>, Instant)>,
    /// Each track's last centres, by frame.
    trails: BTreeMap<u64, Trail>,
    ids: BTreeSet<u64>,
    arrivals: VecDeque<Instant>,
    started: Option<Instant>,
}

impl Painter {
    /// A painter for frames of `dim` (h, w) from `input`, of `total` frames when known.
    pub fn new(view: Arc<View>, input: String, dim: (usize, usize), total: Option<usize>) -> Painter {
        let state = State {
            input,
            width: dim.1,
            height: dim.0,
            total,
            ..State::default()
        };
        view.change(|l| l.state = state.clone());
        Painter {
            view,
            state,
            pending: VecDeque::new(),
            trails: BTreeMap::new(),
            ids: BTreeSet::new(),
            arrivals: VecDeque::new(),
            started: None,
        }
    }

    /// Frame `k` was read (before it goes into the stream).
    pub fn frame_read(&mut self, k: usize, frame: &Image) {
        let now = Instant::now();
        self.started.get_or_insert(now);
        self.pending
            .push_back((k, frame.mapv(|g| g.round().clamp(0.0, 255.0) as u8), now));
        self.arrivals.push_back(now);
        if self.arrivals.len() > RATE_FRAMES {
            self.arrivals.pop_front();
        }
        self.state.frames_read = k + 1;
    }

    /// The stream made `u` final, `frames_in` frames having been read: draws its newest
    /// field's frame with the tracks kept there, and publishes it with the state.
    pub fn update(&mut self, u: &StreamUpdate, frames_in: usize) -> anyhow::Result<()> {
        for (id, s) in &u.states {
            self.ids.insert(*id);
            let trail = self.trails.entry(*id).or_default();
            // A track kept late adds states of earlier frames: keep the trail in frame order.
            let at = trail.partition_point(|(f, _)| *f < s.frame);
            trail.insert(at, (s.frame, s.bbox.centre()));
        }
        self.state.tracks_kept = self.ids.len();
        self.state.frames_read = self.state.frames_read.max(frames_in);
        let Some(last) = u.fields.iter().map(|f| f.frame).max() else {
            self.publish(None);
            return Ok(());
        };
        // Trails older than TRAIL frames are of no use; tracks without any are forgotten.
        let from = last.saturating_sub(TRAIL);
        self.trails.retain(|_, t| {
            while t.front().is_some_and(|(f, _)| *f < from) {
                t.pop_front();
            }
            !t.is_empty()
        });
        while self.pending.front().is_some_and(|(k, _, _)| *k < last) {
            self.pending.pop_front();
        }
        let now: Vec<&(u64, TrackState)> = {
            let mut v: Vec<_> = u.states.iter().filter(|(_, s)| s.frame == last).collect();
            v.sort_by_key(|(id, _)| *id);
            v
        };
        self.state.frame = Some(last + 1);
        self.state.tracks = now
            .iter()
            .map(|(id, s)| TrackNow {
                id: *id,
                bbox: [s.bbox.left, s.bbox.top, s.bbox.width, s.bbox.height],
                velocity: [s.velocity.0, s.velocity.1],
                matched: s.matched,
            })
            .collect();
        let Some((_, grey, arrived)) = self.pending.pop_front().filter(|(k, _, _)| *k == last) else {
            // Not read through this painter (cannot happen when every frame is): state only.
            self.state.latency = None;
            self.publish(None);
            return Ok(());
        };
        self.state.latency = Some(Latency {
            frames: frames_in.saturating_sub(1 + last),
            seconds: arrived.elapsed().as_secs_f64(),
        });
        let marks: Vec<TrackMark> = now
            .iter()
            .map(|(id, s)| TrackMark {
                id: *id,
                bbox: s.bbox,
                trail: self.trails[id]
                    .iter()
                    .filter(|(f, _)| *f <= last)
                    .map(|(_, c)| *c)
                    .collect(),
            })
            .collect();
        let picture = annotate_frame(
            &grey.mapv(f32::from),
            &Annotation {
                tracks: marks,
                truth: Vec::new(),
                caption: Some(format!("frame {}", last + 1)),
            },
        );
        let jpeg = encode_jpeg(&picture)?;
        self.publish(Some(Arc::new(jpeg)));
        Ok(())
    }

    /// The input ended and every result is final (or the run failed with `error`).
    pub fn finish(&mut self, error: Option<String>) {
        self.state.finished = error.is_none();
        self.state.error = error;
        self.pending.clear();
        self.publish(None);
    }

    fn publish(&mut self, jpeg: Option<Arc<Vec<u8>>>) {
        let rate = |n: usize, span: Duration| (n > 1 && !span.is_zero()).then(|| (n - 1) as f64 / span.as_secs_f64());
        self.state.fps = match (self.arrivals.front(), self.arrivals.back()) {
            (Some(a), Some(b)) => rate(self.arrivals.len(), b.duration_since(*a)),
            _ => None,
        };
        self.state.fps_mean = match (self.started, self.arrivals.back()) {
            (Some(a), Some(b)) => rate(self.state.frames_read, b.duration_since(a)),
            _ => None,
        };
        if jpeg.is_some() {
            self.state.jpeg += 1;
        }
        let state = self.state.clone();
        self.view.change(|l| {
            if jpeg.is_some() {
                l.jpeg = jpeg;
            }
            l.state = state;
        });
    }
}

/// An RGB picture as JPEG.
pub fn encode_jpeg(img: &image::RgbImage) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::new();
    img.write_with_encoder(image::codecs::jpeg::JpegEncoder::new_with_quality(
        &mut out,
        JPEG_QUALITY,
    ))?;
    Ok(out)
}
