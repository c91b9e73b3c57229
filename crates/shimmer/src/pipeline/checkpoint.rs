//! Checkpoints of a [`Stream`]: its state at a window boundary, as bytes, from which
//! [`Pipeline::resume`] continues so that the rest of the stream gives, bit for bit, what the
//! uninterrupted stream would have given (`docs/formats.md`, "Checkpoints"; `detect
//! --resume`).
//!
//! A checkpoint holds a few fields, not a window: the detector's fields held for temporal
//! integration and the past magnitudes its thresholds pool, the camera flows of the fields
//! not yet tracked, the tracker's live tracks (Kalman states and states so far) and the
//! motion check's evidence, the stream's counters, and with join `crossfade` the last
//! window's share of the overlap. The optical and camera flows of the buffered fields are
//! not kept: they depend only on each pair of frames, so the resumed stream is fed again
//! from [`StreamCheckpoint::resume_frame`] and computes them anew (the last `W` fields at
//! most: the stream's last window may reach back that far). With join `centre` the last
//! window's share is not kept either: it is used only when the stream ends with that
//! window, which is then run again on the same fields.

use std::collections::VecDeque;

use ndarray::Axis;
use sha2::{Digest, Sha256};

use super::stream::{Rest, Stream};
use super::{Collect, Error, Join, Pipeline, StreamUpdate};
use crate::core::bin::{Bin, Dec};
use crate::core::{Complex, FlowVolume};
use crate::detect::OnlineDetector;
use crate::track::{OnlineFilter, Tracker};

/// The first bytes of a checkpoint.
const MAGIC: &[u8; 8] = b"SHIMCKPT";
/// The layout's version, after the magic (2: a window's share holds what detection runs on,
/// and `V_c` and the texture only when collected).
const VERSION: u32 = 2;
/// A SHA-256 of everything before it ends the file.
const HASH: usize = 32;

/// A stream's state at a window boundary ([`Stream::checkpoint`]), as the bytes of a
/// checkpoint file ([`StreamCheckpoint::as_bytes`], [`StreamCheckpoint::from_bytes`]).
#[derive(Debug, Clone, PartialEq)]
pub struct StreamCheckpoint {
    bytes: Vec<u8>,
    head: Head,
}

/// What a checkpoint says of itself, read before the state.
#[derive(Debug, Clone, PartialEq)]
struct Head {
    /// The pipeline's configuration, as JSON.
    config: String,
    /// The caller's note, kept as given.
    note: String,
    first_frame: usize,
    /// Whether the stream was fed frames (else flow fields).
    frames_fed: bool,
    /// The first field the resumed stream is fed again.
    resume_field: usize,
    windows: usize,
}

crate::core::bin::bin_struct!(Head {
    config,
    note,
    first_frame,
    frames_fed,
    resume_field,
    windows
});

impl StreamCheckpoint {
    /// The checkpoint's bytes, to write to a file.
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// A checkpoint from the bytes of [`StreamCheckpoint::as_bytes`]: the layout and its
    /// SHA-256 are checked here, the state when it is resumed.
    ///
    /// # Errors
    /// [`Error::BadCheckpoint`] for bytes that are not a whole checkpoint of this version.
    pub fn from_bytes(bytes: Vec<u8>) -> Result<Self, Error> {
        let bad = |m: String| Error::BadCheckpoint(m);
        if bytes.len() < MAGIC.len() + 4 + HASH || &bytes[..MAGIC.len()] != MAGIC {
            return Err(bad("not a shimmer checkpoint".into()));
        }
        let (body, hash) = bytes.split_at(bytes.len() - HASH);
        if Sha256::digest(body).as_slice() != hash {
            return Err(bad("torn or altered (its SHA-256 does not match)".into()));
        }
        let mut d = Dec::new(&body[MAGIC.len()..]);
        let version = u32::get(&mut d).map_err(bad)?;
        if version != VERSION {
            return Err(bad(format!(
                "layout version {version}, but this shimmer reads version {VERSION}"
            )));
        }
        let head = Head::get(&mut d).map_err(bad)?;
        Ok(StreamCheckpoint { bytes, head })
    }

    /// The frame of the whole video the resumed stream is to be fed first (with frames; as
    /// a field index with flow fields, the same number).
    pub fn resume_frame(&self) -> usize {
        self.head.first_frame + self.head.resume_field
    }

    /// The stream's first frame ([`Pipeline::stream`]).
    pub fn first_frame(&self) -> usize {
        self.head.first_frame
    }

    /// Windows the stream had run.
    pub fn windows(&self) -> usize {
        self.head.windows
    }

    /// The note given to [`Stream::checkpoint`].
    pub fn note(&self) -> &str {
        &self.head.note
    }

    /// The configuration of the pipeline that made it, as JSON.
    pub fn config_json(&self) -> &str {
        &self.head.config
    }
}

fn config_json(p: &Pipeline) -> String {
    serde_json::to_string(p.config()).expect("a configuration is plain data")
}

impl Stream {
    /// The stream's state now, with the caller's `note` (anything a caller needs to resume
    /// with it, such as how much of its outputs the checkpoint covers). Meant for a window
    /// boundary ([`Stream::windows`] just grew), where it holds the fewest fields; valid at
    /// any point between pushes. A causal stream (`decompose.transform = "causal"`) has no
    /// windows: [`Pipeline::resume`] refuses its checkpoints.
    pub fn checkpoint(&self, note: &str) -> StreamCheckpoint {
        let s = self;
        let head = Head {
            config: config_json(&s.pipeline),
            note: note.to_string(),
            first_frame: s.first_frame,
            frames_fed: s.frames_in > 0,
            resume_field: s.buf_from,
            windows: s.windows,
        };
        let mut out = MAGIC.to_vec();
        VERSION.put(&mut out);
        head.put(&mut out);
        s.dim.put(&mut out);
        s.joined.put(&mut out);
        s.next_window.put(&mut out);
        s.last_end.put(&mut out);
        let centre = s.pipeline.config().stream.join == Join::Centre;
        // With join centre the rest is used only by a stream that ends with its window.
        let dropped = s.rest_dropped || (centre && !s.rest.is_empty());
        dropped.put(&mut out);
        if centre {
            0usize.put(&mut out);
        } else {
            s.rest.put(&mut out);
        }
        s.detector.save(&mut out);
        s.cameras.len().put(&mut out);
        for (k, m) in &s.cameras {
            k.put(&mut out);
            m.as_complex().index_axis(Axis(0), 0).to_owned().put(&mut out);
        }
        s.outliers.put(&mut out);
        s.tracker.save(&mut out);
        s.filter.save(&mut out);
        s.timings.put(&mut out);
        let hash = Sha256::digest(&out);
        out.extend_from_slice(&hash);
        StreamCheckpoint { bytes: out, head }
    }
}

impl Pipeline {
    /// The stream a checkpoint was taken of, to be fed from
    /// [`StreamCheckpoint::resume_frame`] on; what it gives from then on is what the stream
    /// would have given had it not stopped.
    ///
    /// # Errors
    /// [`Error::BadCheckpoint`] when the checkpoint was made with another configuration, or
    /// its state does not decode.
    pub fn resume(&self, checkpoint: &StreamCheckpoint, collect: Collect) -> Result<Stream, Error> {
        let head = &checkpoint.head;
        if self.config().decompose.is_causal() {
            // A causal stream has no windows, so none is ever taken; its decomposition's
            // history is not part of the state.
            return Err(Error::BadCheckpoint(
                "the causal decomposition runs without windows and so without checkpoints".into(),
            ));
        }
        if head.config != config_json(self) {
            return Err(Error::BadCheckpoint(
                "it was made with other parameters than these".into(),
            ));
        }
        let body = &checkpoint.bytes[MAGIC.len()..checkpoint.bytes.len() - HASH];
        let mut d = Dec::new(body);
        let state = (|| -> Result<Stream, String> {
            u32::get(&mut d)?;
            Head::get(&mut d)?;
            let cfg = self.config();
            let dim: Option<(usize, usize)> = Bin::get(&mut d)?;
            let joined: usize = Bin::get(&mut d)?;
            let next_window: usize = Bin::get(&mut d)?;
            let last_end: usize = Bin::get(&mut d)?;
            let rest_dropped: bool = Bin::get(&mut d)?;
            let rest: Vec<Rest> = Bin::get(&mut d)?;
            let detector = OnlineDetector::restore(cfg.detect.clone(), &mut d)?;
            let n: usize = Bin::get(&mut d)?;
            let mut cameras = VecDeque::new();
            for _ in 0..n.min(d.left()) {
                let k: usize = Bin::get(&mut d)?;
                let m: ndarray::Array2<Complex> = Bin::get(&mut d)?;
                cameras.push_back((k, FlowVolume::from_complex(m.insert_axis(Axis(0)))));
            }
            if cameras.len() != n {
                return Err("ends early".into());
            }
            let outliers: VecDeque<usize> = Bin::get(&mut d)?;
            let tracker = Tracker::restore(cfg.track.clone(), &mut d)?;
            let filter = OnlineFilter::restore(cfg.filter.clone(), cfg.track.report_coasting, &mut d)?;
            let timings: Vec<(String, f64)> = Bin::get(&mut d)?;
            if d.left() != 0 {
                return Err(format!("{} byte(s) left after the state", d.left()));
            }
            let r = head.resume_field;
            if !(r <= next_window && next_window <= joined && joined <= last_end) {
                return Err(format!(
                    "fields from {r}, next window at {next_window}, {joined} joined, last window to {last_end}: \
                     not one state"
                ));
            }
            let planes_fit = |(h, w): (usize, usize)| {
                rest.iter().all(|f| f.on.dim() == (h, w))
                    && cameras.iter().all(|(_, m)| m.dim() == (1, h, w))
                    && detector.planes_are(h, w)
            };
            if dim.is_some_and(|d| !planes_fit(d)) {
                return Err("its fields are not of the stream's size".into());
            }
            Ok(Stream {
                pipeline: self.clone(),
                collect,
                first_frame: head.first_frame,
                dim,
                frames: Vec::new(),
                frames_in: if head.frames_fed { r } else { 0 },
                buf: VecDeque::new(),
                buf_from: r,
                fields_in: r,
                joined,
                next_window,
                last_end,
                rest,
                rest_dropped,
                windows: head.windows,
                detector,
                cameras,
                causal: None,
                outliers,
                tracker,
                filter,
                timings,
            })
        })();
        state.map_err(Error::BadCheckpoint)
    }
}

impl StreamUpdate {
    /// Appends the update's results (its fields and track states; not its stage data) to
    /// `out` as one record: its length (8 bytes, little-endian), then the results. A run's
    /// journal of what became final is a sequence of such records
    /// ([`StreamUpdate::read_records`]).
    pub fn append_record(&self, out: &mut Vec<u8>) {
        let mut body = Vec::new();
        self.fields.put(&mut body);
        self.states.put(&mut body);
        body.len().put(out);
        out.extend_from_slice(&body);
    }

    /// The updates of the whole records at the start of `bytes` (results only, no stage
    /// data), and the number of bytes they take; a torn last record is left out.
    ///
    /// # Errors
    /// [`Error::BadCheckpoint`] for a whole record that does not decode.
    pub fn read_records(bytes: &[u8]) -> Result<(Vec<StreamUpdate>, usize), Error> {
        let mut d = Dec::new(bytes);
        let mut updates = Vec::new();
        let mut whole = 0;
        while d.left() >= 8 {
            let n = usize::get(&mut d).map_err(Error::BadCheckpoint)?;
            if n > d.left() {
                break;
            }
            let body = d.take(n).map_err(Error::BadCheckpoint)?;
            let mut r = Dec::new(body);
            let record = (|| -> Result<StreamUpdate, String> {
                let u = StreamUpdate {
                    fields: Bin::get(&mut r)?,
                    states: Bin::get(&mut r)?,
                    stages: Vec::new(),
                };
                if r.left() != 0 {
                    return Err(format!("{} byte(s) left in a record", r.left()));
                }
                Ok(u)
            })()
            .map_err(|e| Error::BadCheckpoint(format!("record at byte {whole}: {e}")))?;
            updates.push(record);
            whole += 8 + n;
        }
        Ok((updates, whole))
    }
}
