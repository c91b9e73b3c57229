//! Shards of one video (issue 18): the `I`-th of `N` consecutive frame ranges, read with `K`
//! frames of overlap on each side, so that a cluster's array job can run the pipeline on each
//! range in its own task and [`super::merge`] can join the tracks.
//!
//! Conventions (frames 0-based, ranges `[start, end)`):
//! - Shard `i` of `n` **owns** the frames `⌊i·T/n⌋ .. ⌊(i+1)·T/n⌋` of a `T`-frame video: the
//!   owned ranges tile the video, each frame owned by exactly one shard, sizes differing by at
//!   most one frame.
//! - It **reads** its owned range widened by the overlap `K` on both sides, clipped to the
//!   video: `max(0, start − K) .. min(T, end + K)`. Neighbouring shards therefore share `2K`
//!   frames around each seam (fewer at the ends). The frames before the owned range are the
//!   detector's and tracker's warm-up (the threshold's past `detect.window` fields, the tracker's
//!   `min_hits`, the decomposition's temporal support); those after it let a track that crosses
//!   the seam be confirmed and associated, and give the last owned frame its flow field (which
//!   needs the next frame), so `K ≥ 1` whenever there is more than one shard.
//! - **Windows.** A streamed pipeline ([`super::stream`]) decomposes windows of `W` fields
//!   starting at fields `j · (W − O)` of the video; a shard read from any other frame would cut
//!   its windows elsewhere, and its cartoon (normalised per window, periodic in time) would
//!   differ everywhere from a single run's. [`ShardRange::on_window_grid`] therefore moves the
//!   read range's start back onto that grid, far enough that the frames from `own.start − K`
//!   on come from the same windows as in a single run (the first `O/2` fields of a window,
//!   `O` with a cross-fade, are the previous window's there), and its end forward to the end
//!   of the first window whose final fields reach `own.end + K`. A shard then reads up to
//!   `W − O + O/2` more frames at its start and `W − O` at its end than `K` alone asks for.
//! - A shard's outputs are numbered in the whole video's frames: its pipeline runs on frames
//!   `0 .. read.len()` and [`ShardRange::offset`] (`read.start`) is added back
//!   ([`offset_tracks`], [`offset_detections`]).

use std::ops::Range;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::{Join, PipelineConfig, StreamParams, TransformChoice};
use crate::core::{Detection, Track};

/// The default overlap `K` (`shimmer detect --shard-overlap`): frames a shard reads beyond its
/// own on each side. Four times the measured warm-up of the pipeline's stages that are local in
/// time (4 frames: the threshold's past window; with 3 or more the merged run equals the single
/// run on the clips measured, with 2 or fewer it does not), which also holds the tracker's
/// confirmation and coasting; on the default pipeline it halves the boxes that differ from a
/// single run's against 8. The measurements are in the repository's `docs/cluster.md`.
pub const DEFAULT_OVERLAP: usize = 16;

/// Errors of shard planning; each `Display` text is one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A shard specification that is not `I/N` with `0 ≤ I < N`.
    #[error("shard {given:?}: {reason}")]
    BadSpec {
        /// The text given.
        given: String,
        /// What is wrong.
        reason: String,
    },
    /// More shards than frames: some shard would own no frame.
    #[error("{count} shard(s) of {total}: each shard must own at least one")]
    TooManyShards {
        /// Shards asked for.
        count: usize,
        /// Frames (or clips) to share out.
        total: usize,
    },
    /// No overlap between several shards: the last owned frame of a shard would have no flow
    /// field.
    #[error(
        "shard overlap 0 with {count} shards: each shard's last frame needs the next frame for its flow field; \
         use an overlap of at least 1"
    )]
    NoOverlap {
        /// Shards asked for.
        count: usize,
    },
}

/// `I/N`: the `index`-th (0-based, as `$SLURM_ARRAY_TASK_ID` with `--array=0-(N−1)` and a
/// Kubernetes Indexed Job's `$JOB_COMPLETION_INDEX` give it) of `count` shards.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardSpec {
    /// `I`, in `0 .. count`.
    pub index: usize,
    /// `N`, at least 1.
    pub count: usize,
}

impl ShardSpec {
    /// `I/N`, checked: `count ≥ 1`, `index < count`.
    ///
    /// # Errors
    /// [`Error::BadSpec`].
    pub fn new(index: usize, count: usize) -> Result<Self, Error> {
        let given = format!("{index}/{count}");
        if count == 0 {
            return Err(Error::BadSpec {
                given,
                reason: "N must be at least 1".into(),
            });
        }
        if index >= count {
            return Err(Error::BadSpec {
                given,
                reason: format!("I is 0-based and must be below N: 0 to {}", count - 1),
            });
        }
        Ok(ShardSpec { index, count })
    }
}

impl FromStr for ShardSpec {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self, Error> {
        let bad = |reason: &str| Error::BadSpec {
            given: s.to_string(),
            reason: reason.to_string(),
        };
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| bad("expected I/N (0-based index / number of shards), e.g. 0/4"))?;
        let num = |t: &str| {
            t.trim()
                .parse::<usize>()
                .map_err(|_| bad("I and N must be whole numbers ≥ 0"))
        };
        ShardSpec::new(num(i)?, num(n)?).map_err(|e| match e {
            Error::BadSpec { reason, .. } => bad(&reason),
            other => other,
        })
    }
}

impl std::fmt::Display for ShardSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Where one shard lies in the whole input (see the module docs).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardRange {
    /// Which shard.
    pub spec: ShardSpec,
    /// Frames of the whole input, `T`.
    pub total: usize,
    /// The overlap `K` asked for (frames read beyond the owned range on each side).
    pub overlap: usize,
    /// The frames this shard owns: its outputs in the merged run.
    pub own: Range<usize>,
    /// The frames it reads: `own` widened by `overlap`, clipped to `0 .. total`.
    pub read: Range<usize>,
}

impl ShardRange {
    /// The whole-input frame of the shard's first frame: add it to a frame of the shard's own
    /// run to get the whole input's frame.
    pub fn offset(&self) -> usize {
        self.read.start
    }

    /// Whether this shard owns `frame` (of the whole input).
    pub fn owns(&self, frame: usize) -> bool {
        self.own.contains(&frame)
    }

    /// The frames this shard shares with `other` (both read them); empty when none.
    pub fn shared_with(&self, other: &ShardRange) -> Range<usize> {
        let start = self.read.start.max(other.read.start);
        let end = self.read.end.min(other.read.end).max(start);
        start..end
    }

    /// The frames read beyond the owned ones: the work a shard repeats of its neighbours'.
    pub fn overlap_frames(&self) -> usize {
        self.read.len() - self.own.len()
    }

    /// This range with its reads widened onto the window grid of a stream `stream` run over
    /// the whole input (module docs, "Windows"), so that every frame from `own.start − K` to
    /// `own.end + K` is decomposed in the same window, with the same fields, as in a single run.
    /// Unchanged for one shard, for a whole-clip stream (`window = 0`) and for an input of
    /// one window or less, where a single run has no grid to share.
    pub fn on_window_grid(mut self, stream: &StreamParams) -> ShardRange {
        let (w, o) = (stream.window, stream.overlap);
        let fields = self.total.saturating_sub(1);
        if self.spec.count == 1 || w == 0 || fields <= w || o >= w {
            return self;
        }
        let step = w - o;
        // A window's first `head` fields come from the window before it in a single run, and
        // its last `tail` from the window after it.
        let (head, tail) = match stream.join {
            Join::Centre => (o / 2, o - o / 2),
            Join::Crossfade => (o, o),
        };
        let from = self.own.start.saturating_sub(self.overlap);
        let start = if from == 0 {
            0
        } else {
            from.saturating_sub(head) / step * step
        };
        let to = self.own.end + self.overlap;
        // Windows `start + j·step` for j = 0..=J, J the least whose final fields reach `to`.
        let reach = (start + w).saturating_sub(tail);
        let j = to.saturating_sub(reach).div_ceil(step);
        let end = (start + j * step + w + 1).min(self.total);
        // Reading to the input's end, the shard also runs a single run's last window (its last
        // `W` fields), which needs the last whole window of the grid inside the shard.
        let start = if end == self.total {
            start.min((fields - w) / step * step)
        } else {
            start
        };
        self.read = start..end;
        self
    }
}

/// The `index`-th of `count` shards of a `total`-frame input with `overlap` frames read beyond
/// the owned range on each side (module docs). With `overlap = 0` it also shares out a list
/// of clips (`shimmer batch`).
///
/// # Errors
/// [`Error::BadSpec`] for `count = 0` or `index ≥ count`, [`Error::TooManyShards`] when
/// `count > total`, [`Error::NoOverlap`] for `overlap = 0` with more than one shard.
pub fn shard_range(total: usize, spec: ShardSpec, overlap: usize) -> Result<ShardRange, Error> {
    let range = share(total, spec, overlap)?;
    if overlap == 0 && spec.count > 1 {
        return Err(Error::NoOverlap { count: spec.count });
    }
    Ok(range)
}

/// The `index`-th of `count` consecutive shares of `total` items without overlap: the clips
/// of a manifest that one task of `shimmer batch` runs.
///
/// # Errors
/// As [`shard_range`], without [`Error::NoOverlap`].
pub fn share_range(total: usize, spec: ShardSpec) -> Result<Range<usize>, Error> {
    Ok(share(total, spec, 0)?.own)
}

fn share(total: usize, spec: ShardSpec, overlap: usize) -> Result<ShardRange, Error> {
    let spec = ShardSpec::new(spec.index, spec.count)?;
    if spec.count > total {
        return Err(Error::TooManyShards {
            count: spec.count,
            total,
        });
    }
    // u128: index · total cannot overflow.
    let cut = |i: usize| (i as u128 * total as u128 / spec.count as u128) as usize;
    let own = cut(spec.index)..cut(spec.index + 1);
    let read = own.start.saturating_sub(overlap)..own.end.saturating_add(overlap).min(total);
    Ok(ShardRange {
        spec,
        total,
        overlap,
        own,
        read,
    })
}

/// The configuration a shard runs with: `cfg` with the decomposition's automatic choice
/// resolved for the volume a single run decomposes, `whole` (a window of the whole input:
/// `(min(W, T − 1), H, W)`, or `T − 1` fields without windows), instead of the shard's
/// `shard` (`(min(W, read.len() − 1), H, W)`), so that every shard decomposes in the same
/// frame as a single-process run. With windows a shard of a window or more decomposes
/// windows of the single run's shape anyway. Today that choice is the 3-D curvelets' number of scales when
/// `curvelet3d.nbscales` is not set ([`super::DecomposeConfig::kind_for`]: it grows with the
/// shortest axis, time included); it is pinned to the whole input's value when that many
/// scales fit the shard (`3·2^(n−1)` samples on every axis), and otherwise left to the shard's
/// own shape (the second element is then `false`: the shard's decomposition differs from the
/// single-process one, and its run record says so).
pub fn shard_config(
    cfg: &PipelineConfig,
    whole: (usize, usize, usize),
    shard: (usize, usize, usize),
) -> (PipelineConfig, bool) {
    let mut out = cfg.clone();
    if cfg.decompose.transform != TransformChoice::Curvelet3d || cfg.decompose.curvelet3d.nbscales.is_some() {
        return (out, true);
    }
    match cfg.decompose.kind_for(whole) {
        Some(crate::decompose::TransformKind::Curvelet3d(p)) => {
            let n = p.nbscales.expect("kind_for sets the number of scales");
            let shortest = shard.0.min(shard.1).min(shard.2);
            if super::config::curvelet3d_fits(shortest, n) {
                out.decompose.curvelet3d = p;
                (out, true)
            } else {
                (out, false)
            }
        }
        // The whole input is too short for 3-D curvelets: so is every shard of it.
        _ => (out, true),
    }
}

/// `tracks` with every state's frame moved by `offset` (a shard's frames to the whole input's).
pub fn offset_tracks(tracks: &[Track], offset: usize) -> Vec<Track> {
    let mut out = tracks.to_vec();
    for t in &mut out {
        for s in &mut t.states {
            s.frame += offset;
        }
    }
    out
}

/// `detections` with every frame moved by `offset`.
pub fn offset_detections(detections: &[Detection], offset: usize) -> Vec<Detection> {
    let mut out = detections.to_vec();
    for d in &mut out {
        d.frame += offset;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(i: usize, n: usize) -> ShardSpec {
        ShardSpec::new(i, n).unwrap()
    }

    #[test]
    fn owned_ranges_tile_the_input_and_reads_add_the_overlap() {
        // 297 frames in 4: cuts at ⌊297·i/4⌋ = 0, 74, 148, 222, 297.
        let r: Vec<ShardRange> = (0..4).map(|i| shard_range(297, spec(i, 4), 16).unwrap()).collect();
        let own: Vec<_> = r.iter().map(|s| s.own.clone()).collect();
        assert_eq!(own, vec![0..74, 74..148, 148..222, 222..297]);
        let read: Vec<_> = r.iter().map(|s| s.read.clone()).collect();
        assert_eq!(read, vec![0..90, 58..164, 132..238, 206..297]);
        assert_eq!(r[1].offset(), 58);
        assert_eq!(r[1].shared_with(&r[2]), 132..164);
        assert!(r[0].shared_with(&r[3]).is_empty());
        assert_eq!(r[1].overlap_frames(), 32);
        assert!(r[1].owns(74) && !r[1].owns(148));
        // Every size of input and number of shards: each frame owned exactly once, sizes
        // differing by at most one.
        for total in 1..40 {
            for n in 1..=total {
                let mut owner = vec![0; total];
                let sizes: Vec<usize> = (0..n)
                    .map(|i| {
                        let s = shard_range(total, spec(i, n), 3).unwrap();
                        for f in s.own.clone() {
                            owner[f] += 1;
                        }
                        assert!(s.read.start <= s.own.start && s.own.end <= s.read.end && s.read.end <= total);
                        s.own.len()
                    })
                    .collect();
                assert!(owner.iter().all(|&c| c == 1), "{total}/{n}");
                assert!(sizes.iter().max().unwrap() - sizes.iter().min().unwrap() <= 1);
            }
        }
    }

    #[test]
    fn reads_move_onto_the_window_grid() {
        // W = 64, O = 16: windows start every 48 fields; a window's first and last 8 fields
        // are its neighbours' in a single run (centre join).
        let stream = StreamParams::default();
        let r: Vec<ShardRange> = (0..4)
            .map(|i| shard_range(297, spec(i, 4), 16).unwrap().on_window_grid(&stream))
            .collect();
        let read: Vec<_> = r.iter().map(|s| s.read.clone()).collect();
        // Shard 1: K before its own is frame 58; minus 8 is 50, on the grid 48. The window at
        // 48 + 2·48 = 144 is the first whose final fields (to 144 + 56) reach 148 + 16, and it
        // ends at field 208, frame 209. The last shard runs the single run's last window
        // (fields 232..296), so it starts at the grid's last whole window, 192.
        assert_eq!(read, vec![0..113, 48..209, 96..257, 192..297]);
        assert_eq!(r[1].own, 74..148, "owned frames do not move");
        // With a cross-fade a window's first and last 16 fields are shared.
        let fade = StreamParams {
            join: Join::Crossfade,
            ..StreamParams::default()
        };
        assert_eq!(
            shard_range(297, spec(1, 4), 16).unwrap().on_window_grid(&fade).read,
            0..209
        );
        // Nothing to align: one shard, a whole-clip stream, an input of one window.
        let whole = StreamParams {
            window: 0,
            ..StreamParams::default()
        };
        assert_eq!(
            shard_range(297, spec(1, 4), 16).unwrap().on_window_grid(&whole).read,
            58..164
        );
        assert_eq!(
            shard_range(297, spec(0, 1), 16).unwrap().on_window_grid(&stream).read,
            0..297
        );
        assert_eq!(
            shard_range(60, spec(1, 2), 4).unwrap().on_window_grid(&stream).read,
            26..60
        );
    }

    #[test]
    fn bad_shards_are_refused() {
        assert!(matches!(
            shard_range(3, spec(0, 4), 1),
            Err(Error::TooManyShards { .. })
        ));
        assert_eq!(shard_range(10, spec(1, 2), 0), Err(Error::NoOverlap { count: 2 }));
        assert_eq!(shard_range(10, spec(0, 1), 0).unwrap().read, 0..10);
        assert_eq!(share_range(10, spec(2, 3)).unwrap(), 6..10);
        for (text, says) in [
            ("3", "expected I/N"),
            ("4/4", "below N: 0 to 3"),
            ("0/0", "at least 1"),
            ("a/2", "whole numbers"),
            ("-1/2", "whole numbers"),
        ] {
            let e = text.parse::<ShardSpec>().unwrap_err().to_string();
            assert!(e.contains(says) && e.contains(text), "{text}: {e}");
        }
        assert_eq!(" 2/ 5".parse::<ShardSpec>().unwrap(), spec(2, 5));
        assert_eq!(spec(2, 5).to_string(), "2/5");
    }

    #[test]
    fn the_decomposition_is_planned_for_the_whole_input() {
        let cfg = PipelineConfig::default();
        // A 296-field video at 178 × 413 takes ⌊log2 178⌋ − 2 = 5 scales; a 105-field shard
        // alone would take 4. 5 scales need 48 samples on every axis, which the shard has.
        let scales = |c: &PipelineConfig, shape| match c.decompose.kind_for(shape) {
            Some(crate::decompose::TransformKind::Curvelet3d(p)) => p.nbscales,
            _ => None,
        };
        assert_eq!(scales(&cfg, (105, 178, 413)), Some(4));
        let (pinned, same) = shard_config(&cfg, (296, 178, 413), (105, 178, 413));
        assert!(same);
        assert_eq!(scales(&pinned, (105, 178, 413)), Some(5));
        // A 40-field shard cannot hold 5 scales: it keeps its own, and says so.
        let (own, same) = shard_config(&cfg, (296, 178, 413), (40, 178, 413));
        assert!(!same);
        assert_eq!(own, cfg);
        // An explicit number of scales, or another transform, is kept as given.
        let mut fixed = cfg.clone();
        fixed.decompose.curvelet3d.nbscales = Some(3);
        assert_eq!(
            shard_config(&fixed, (296, 178, 413), (40, 178, 413)),
            (fixed.clone(), true)
        );
    }

    #[test]
    fn offsets_move_frames_only() {
        use crate::core::{BBox, TrackState};
        let t = Track {
            id: 4,
            states: vec![TrackState {
                frame: 2,
                bbox: BBox::new(1.0, 2.0, 3.0, 4.0),
                position: (2.5, 4.0),
                velocity: (0.0, 0.0),
                matched: true,
                measurement: None,
            }],
        };
        let moved = offset_tracks(std::slice::from_ref(&t), 10);
        assert_eq!(moved[0].states[0].frame, 12);
        assert_eq!(moved[0].states[0].bbox, t.states[0].bbox);
        assert_eq!(moved[0].id, 4);
    }
}
