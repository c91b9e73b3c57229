//! Joining the tracks of the shards of one video into one run (issue 18), and measuring how
//! far a merged run is from a single-process one.
//!
//! Each shard ([`super::shard`]) ran the pipeline on its own frames plus an overlap and
//! numbered its tracks in the whole video's frames. The merge:
//!
//! 1. checks that the shards are the `N` shards of one input, each once, whose owned ranges
//!    tile the video (given in any order: they are put in order of their index);
//! 2. at each seam, between shard `i` and `i + 1`, associates the tracks that have states in
//!    the frames both read: the cost of a pair is `1 − mean IoU` of their boxes over the
//!    shared frames where both have one, pairs below [`MergeParams::min_iou`] (or with no
//!    common frame) are forbidden, and [`crate::track::assign`] picks the pairs (the most
//!    allowed pairs, then the least cost, as the tracker does);
//! 3. follows the associations across seams into chains (a track crossing several seams is
//!    one chain), and builds one track per chain from each member's states in **its own
//!    shard's owned frames** only: a shard is authoritative for the frames it owns, so a track
//!    that ends inside an overlap appears once, and the states a shard computed in its
//!    neighbour's frames (its warm-up, or its tail) are dropped;
//! 4. numbers the tracks from 1 in the order a single run confirms them: by the frame of
//!    their [`MergeParams::confirm_hits`]-th state (the tracker confirms a track at its
//!    `min_hits`-th consecutive match and numbers tracks in that order), then by first frame
//!    and box, so that identifiers are consistent over the whole video and, where the tracks
//!    are the same, equal to the single-process ones;
//! 5. ([`merge_shards`]) runs the motion check ([`crate::track::filter`]) on the joined
//!    tracks: it decides on a track's evidence up to a point of its life or over all of it,
//!    which no shard sees when the track crosses a seam, so shards defer it (they report every
//!    confirmed track of the tracker) and the merge decides as a streamed single run does, on
//!    the same evidence and at the same steps ([`crate::track::replay_online`]), and numbers
//!    the kept tracks in the order that run keeps them.
//!
//! A shard's detections need no association: the merged run takes each frame's detections
//! from the shard that owns it ([`super::ShardRange::owns`]).

use std::collections::BTreeMap;
use std::ops::Range;

use serde::{Deserialize, Serialize};

use super::ShardRange;
use crate::core::{BBox, Track, TrackState};

/// Errors of the merge; each `Display` text is one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Nothing to merge.
    #[error("no shard to merge")]
    NoShards,
    /// Shards of different splits (number of shards or input length).
    #[error("shard {index}: {what} is {found}, but shard {first} has {expected}: these are not shards of one split")]
    Mismatch {
        /// The shard that differs.
        index: usize,
        /// The shard it was compared with.
        first: usize,
        /// What differs.
        what: &'static str,
        /// The first shard's value.
        expected: usize,
        /// This shard's value.
        found: usize,
    },
    /// A shard given twice.
    #[error("shard {index} of {count} is given twice")]
    Duplicate {
        /// The shard.
        index: usize,
        /// Number of shards.
        count: usize,
    },
    /// Shards missing from the set.
    #[error("shard(s) {missing:?} of {count} are missing (shards are numbered 0 to {})", count - 1)]
    Missing {
        /// The missing indices.
        missing: Vec<usize>,
        /// Number of shards.
        count: usize,
    },
    /// Owned ranges that do not tile the input.
    #[error("shard {index} owns frames {start}..{end}, but the shards before it end at frame {expected}")]
    NotTiling {
        /// The shard.
        index: usize,
        /// Its first owned frame.
        start: usize,
        /// One past its last owned frame.
        end: usize,
        /// Where it should start.
        expected: usize,
    },
    /// The deferred motion check failed (its parameters, or a track without region flows).
    #[error("{reason}")]
    Filter {
        /// The tracking error's text.
        reason: String,
    },
    /// A parameter out of range.
    #[error("merge parameter {name} = {value}: {reason}")]
    BadParam {
        /// The field of [`MergeParams`].
        name: &'static str,
        /// The value given.
        value: String,
        /// The valid range.
        reason: &'static str,
    },
}

/// Parameters of the merge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MergeParams {
    /// Least mean IoU of two tracks' boxes over their common shared frames for them to be one
    /// object. In `(0, 1]`. Default 0.5, MOTChallenge's criterion for a box to match: two
    /// shards see the same pixels in the shared frames, so one object's boxes agree far
    /// better than that (measured: `bench/README.md`, "Shards"), while two objects' overlap
    /// that much only when they are merged into one region anyway.
    pub min_iou: f64,
    /// The tracker's `min_hits` ([`crate::track::TrackerParams::min_hits`]), to number merged
    /// tracks in the order a single run confirms them. ≥ 1. Default 3, the tracker's default;
    /// `shimmer merge` takes it from the shards' parameters.
    pub confirm_hits: usize,
}

impl Default for MergeParams {
    fn default() -> Self {
        MergeParams {
            min_iou: 0.5,
            confirm_hits: 3,
        }
    }
}

impl MergeParams {
    /// Checks every field against its documented range.
    ///
    /// # Errors
    /// [`Error::BadParam`].
    pub fn validate(&self) -> Result<(), Error> {
        if !(self.min_iou > 0.0 && self.min_iou <= 1.0) {
            return Err(Error::BadParam {
                name: "min_iou",
                value: self.min_iou.to_string(),
                reason: "must lie in (0, 1]",
            });
        }
        if self.confirm_hits == 0 {
            return Err(Error::BadParam {
                name: "confirm_hits",
                value: "0".into(),
                reason: "must be at least 1",
            });
        }
        Ok(())
    }
}

/// One shard's tracks, in the whole input's frames, with where the shard lies.
#[derive(Debug, Clone, PartialEq)]
pub struct ShardTracks {
    /// The shard.
    pub range: ShardRange,
    /// Its tracks (frames of the whole input, as a shard's `tracks.json` holds them).
    pub tracks: Vec<Track>,
}

/// What happened at one seam.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Seam {
    /// The seam: the first frame the right-hand shard owns.
    pub frame: usize,
    /// The frames both shards read.
    pub shared: Range<usize>,
    /// Tracks of the left shard with a state in the shared frames.
    pub left: usize,
    /// Tracks of the right shard with a state in the shared frames.
    pub right: usize,
    /// Pairs associated (one object seen by both shards).
    pub joined: usize,
    /// Mean IoU of the associated pairs' boxes over their common shared frames (`None` when
    /// no pair was associated).
    pub mean_iou: Option<f64>,
    /// Largest difference of an associated pair's boxes in a common shared frame, px: the
    /// largest of `|Δleft|`, `|Δtop|`, `|Δwidth|`, `|Δheight|` (`None` when none).
    pub max_box_diff: Option<f64>,
}

/// The merged tracks and what happened at each seam.
#[derive(Debug, Clone, PartialEq)]
pub struct Merged {
    /// The tracks, numbered from 1 (module docs, step 4).
    pub tracks: Vec<Track>,
    /// The seams, in frame order.
    pub seams: Vec<Seam>,
    /// The shards' positions in the input given, in index order.
    pub order: Vec<usize>,
}

/// Checks that `ranges` are the `N` shards of one input, each once, tiling it; returns their
/// positions in index order.
///
/// # Errors
/// [`Error::NoShards`], [`Error::Mismatch`], [`Error::Duplicate`], [`Error::Missing`],
/// [`Error::NotTiling`].
pub fn check_shards<'a>(ranges: impl IntoIterator<Item = &'a ShardRange>) -> Result<Vec<usize>, Error> {
    let ranges: Vec<&ShardRange> = ranges.into_iter().collect();
    let first = *ranges.first().ok_or(Error::NoShards)?;
    let count = first.spec.count;
    let mut slot: Vec<Option<usize>> = vec![None; count];
    for (pos, r) in ranges.iter().enumerate() {
        let mismatch = |what, expected, found| Error::Mismatch {
            index: r.spec.index,
            first: first.spec.index,
            what,
            expected,
            found,
        };
        if r.spec.count != count {
            return Err(mismatch("the number of shards", count, r.spec.count));
        }
        if r.total != first.total {
            return Err(mismatch("the number of frames", first.total, r.total));
        }
        match slot.get_mut(r.spec.index) {
            Some(s @ None) => *s = Some(pos),
            Some(Some(_)) => {
                return Err(Error::Duplicate {
                    index: r.spec.index,
                    count,
                })
            }
            None => return Err(mismatch("the shard index", count - 1, r.spec.index)),
        }
    }
    let missing: Vec<usize> = (0..count).filter(|&i| slot[i].is_none()).collect();
    if !missing.is_empty() {
        return Err(Error::Missing { missing, count });
    }
    let order: Vec<usize> = slot.into_iter().map(|s| s.expect("checked")).collect();
    let mut expected = 0;
    for &pos in &order {
        let r = ranges[pos];
        if r.own.start != expected || r.own.is_empty() || r.own.end > r.total {
            return Err(Error::NotTiling {
                index: r.spec.index,
                start: r.own.start,
                end: r.own.end,
                expected,
            });
        }
        expected = r.own.end;
    }
    if expected != first.total {
        let last = ranges[*order.last().expect("count ≥ 1")];
        return Err(Error::NotTiling {
            index: last.spec.index,
            start: last.own.start,
            end: last.own.end,
            expected: first.total,
        });
    }
    Ok(order)
}

/// A track's box in each of its frames.
fn boxes(t: &Track) -> BTreeMap<usize, BBox> {
    t.states.iter().map(|s| (s.frame, s.bbox)).collect()
}

/// Mean IoU and largest box difference of two tracks over their common frames in `frames`
/// (`None` when they have none).
fn overlap_of(a: &BTreeMap<usize, BBox>, b: &BTreeMap<usize, BBox>, frames: &Range<usize>) -> Option<(f64, f64)> {
    let (mut sum, mut n, mut diff) = (0.0, 0usize, 0.0f64);
    for (f, ba) in a.range(frames.clone()) {
        if let Some(bb) = b.get(f) {
            sum += ba.iou(bb);
            n += 1;
            diff = diff.max(box_diff(ba, bb));
        }
    }
    (n > 0).then(|| (sum / n as f64, diff))
}

/// The largest of `|Δleft|`, `|Δtop|`, `|Δwidth|`, `|Δheight|`, px.
pub fn box_diff(a: &BBox, b: &BBox) -> f64 {
    (a.left - b.left)
        .abs()
        .max((a.top - b.top).abs())
        .max((a.width - b.width).abs())
        .max((a.height - b.height).abs())
}

/// Associates tracks across a seam; returns the pairs (left, right) and the seam's report.
fn join_seam(left: &ShardTracks, right: &ShardTracks, min_iou: f64) -> (Vec<(usize, usize)>, Seam) {
    let shared = left.range.shared_with(&right.range);
    let in_shared = |t: &Track| t.states.iter().any(|s| shared.contains(&s.frame));
    let l: Vec<usize> = (0..left.tracks.len()).filter(|&i| in_shared(&left.tracks[i])).collect();
    let r: Vec<usize> = (0..right.tracks.len())
        .filter(|&j| in_shared(&right.tracks[j]))
        .collect();
    let lb: Vec<_> = l.iter().map(|&i| boxes(&left.tracks[i])).collect();
    let rb: Vec<_> = r.iter().map(|&j| boxes(&right.tracks[j])).collect();
    let mut cost = vec![f64::NAN; l.len() * r.len()];
    let mut stats = vec![None; l.len() * r.len()];
    for (a, la) in lb.iter().enumerate() {
        for (b, rb) in rb.iter().enumerate() {
            if let Some((iou, diff)) = overlap_of(la, rb, &shared) {
                if iou >= min_iou {
                    cost[a * r.len() + b] = 1.0 - iou;
                    stats[a * r.len() + b] = Some((iou, diff));
                }
            }
        }
    }
    let pairs = crate::track::assign(l.len(), r.len(), &cost);
    let chosen: Vec<(f64, f64)> = pairs
        .iter()
        .map(|&(a, b)| stats[a * r.len() + b].expect("assign returns allowed pairs only"))
        .collect();
    let seam = Seam {
        frame: right.range.own.start,
        shared,
        left: l.len(),
        right: r.len(),
        joined: pairs.len(),
        mean_iou: (!chosen.is_empty()).then(|| chosen.iter().map(|c| c.0).sum::<f64>() / chosen.len() as f64),
        max_box_diff: chosen.iter().map(|c| c.1).reduce(f64::max),
    };
    (pairs.into_iter().map(|(a, b)| (l[a], r[b])).collect(), seam)
}

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

/// Joins the tracks of the shards of one input (module docs); `shards` in any order.
///
/// # Errors
/// [`Error::BadParam`] for parameters out of range, and as [`check_shards`].
pub fn merge_tracks(shards: &[ShardTracks], params: &MergeParams) -> Result<Merged, Error> {
    params.validate()?;
    let order = check_shards(shards.iter().map(|s| &s.range))?;
    // One node per (shard in index order, track); union-find over the associations.
    let mut base = Vec::with_capacity(order.len());
    let mut nodes = 0;
    for &pos in &order {
        base.push(nodes);
        nodes += shards[pos].tracks.len();
    }
    let mut parent: Vec<usize> = (0..nodes).collect();
    let mut seams = Vec::new();
    for k in 0..order.len().saturating_sub(1) {
        let (pairs, seam) = join_seam(&shards[order[k]], &shards[order[k + 1]], params.min_iou);
        for (a, b) in pairs {
            let (ra, rb) = (find(&mut parent, base[k] + a), find(&mut parent, base[k + 1] + b));
            parent[ra.max(rb)] = ra.min(rb);
        }
        seams.push(seam);
    }
    // Chains, in node order (deterministic), each member's states in its own shard's frames.
    let mut chains: BTreeMap<usize, Vec<TrackState>> = BTreeMap::new();
    for (k, &pos) in order.iter().enumerate() {
        let shard = &shards[pos];
        for (i, t) in shard.tracks.iter().enumerate() {
            let root = find(&mut parent, base[k] + i);
            let states = chains.entry(root).or_default();
            states.extend(t.states.iter().filter(|s| shard.range.owns(s.frame)).cloned());
        }
    }
    let mut tracks: Vec<Track> = chains
        .into_values()
        .filter(|s| !s.is_empty())
        .map(|mut states| {
            states.sort_by_key(|s| s.frame);
            Track { id: 0, states }
        })
        .collect();
    let key = |t: &Track| {
        let confirm = t.states[(params.confirm_hits - 1).min(t.states.len() - 1)].frame;
        let b = t.states[0].bbox;
        (confirm, t.states[0].frame, [b.top, b.left, b.width, b.height])
    };
    tracks.sort_by(|a, b| {
        let (ka, kb) = (key(a), key(b));
        (ka.0, ka.1).cmp(&(kb.0, kb.1)).then_with(|| {
            ka.2.iter()
                .zip(&kb.2)
                .map(|(x, y)| x.total_cmp(y))
                .find(|o| o.is_ne())
                .unwrap_or(std::cmp::Ordering::Equal)
        })
    });
    for (n, t) in tracks.iter_mut().enumerate() {
        t.id = n as u64 + 1;
    }
    Ok(Merged { tracks, seams, order })
}

/// [`merge_tracks`] on the shards' unfiltered tracks (every confirmed track of each shard's
/// tracker, with the evidence the motion check decides on), then the motion check `filter`
/// on the joined tracks as a streamed single run decides it ([`crate::track::replay_online`]
/// with the shards' `tracker` parameters), which keeps the tracks a single run keeps and
/// numbers them from 1 in the order it keeps them (module docs, step 5).
///
/// # Errors
/// As [`merge_tracks`]; [`Error::Filter`] when the motion check cannot decide.
pub fn merge_shards(
    shards: &[ShardTracks],
    params: &MergeParams,
    filter: &crate::track::FilterParams,
    tracker: &crate::track::TrackerParams,
) -> Result<Merged, Error> {
    let mut merged = merge_tracks(shards, params)?;
    // The tracker's last step is the video's last field, at its last frame but one.
    let last_frame = shards.first().map_or(0, |s| s.range.total.saturating_sub(2));
    merged.tracks = crate::track::replay_online(merged.tracks, filter, tracker, last_frame)
        .map_err(|e| Error::Filter { reason: e.to_string() })?;
    Ok(merged)
}

/// How two runs' tracks of one input agree (a merged run against the single-process run):
/// tracks are paired one to one by [`crate::track::assign`] on `1 − mean IoU` over their
/// common frames, pairs below `min_iou` forbidden, as the merge associates tracks at a seam.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Agreement {
    /// Tracks of the first run (`a`, e.g. merged).
    pub tracks_a: usize,
    /// Tracks of the second run (`b`, e.g. single-process).
    pub tracks_b: usize,
    /// Pairs found.
    pub paired: usize,
    /// Pairs whose identifiers are equal.
    pub same_ids: usize,
    /// Frames in which one track of a pair has a state and the other not, summed over pairs.
    pub frames_differ: usize,
    /// Frames of pairs' states, both tracks having one, away from the seams.
    pub frames_outside_seams: usize,
    /// Largest box difference ([`box_diff`]) of a pair in a common frame away from the seams,
    /// px (0 when there is none).
    pub max_box_diff_outside: f64,
    /// Frames of pairs' states, both tracks having one, in the seams' frames.
    pub frames_at_seams: usize,
    /// Largest box difference of a pair in a common frame at a seam, px.
    pub max_box_diff_at_seams: f64,
    /// Common frames (anywhere) where a pair's boxes differ by more than 1 px.
    pub frames_over_1px: usize,
}

impl Agreement {
    /// Whether the runs have the same tracks: every track paired, each pair in the same
    /// frames.
    pub fn same_tracks(&self) -> bool {
        self.paired == self.tracks_a && self.paired == self.tracks_b && self.frames_differ == 0
    }
}

/// Compares two runs' tracks; `seams` are the frames counted as "at the seams" (a merge's
/// shared frames, [`Seam::shared`]).
pub fn agreement(a: &[Track], b: &[Track], seams: &[Range<usize>], min_iou: f64) -> Agreement {
    let ab: Vec<_> = a.iter().map(boxes).collect();
    let bb: Vec<_> = b.iter().map(boxes).collect();
    let all = 0..usize::MAX;
    let mut cost = vec![f64::NAN; a.len() * b.len()];
    for (i, x) in ab.iter().enumerate() {
        for (j, y) in bb.iter().enumerate() {
            if let Some((iou, _)) = overlap_of(x, y, &all) {
                if iou >= min_iou {
                    cost[i * b.len() + j] = 1.0 - iou;
                }
            }
        }
    }
    let pairs = crate::track::assign(a.len(), b.len(), &cost);
    let at_seam = |f: usize| seams.iter().any(|s| s.contains(&f));
    let mut out = Agreement {
        tracks_a: a.len(),
        tracks_b: b.len(),
        paired: pairs.len(),
        same_ids: pairs.iter().filter(|&&(i, j)| a[i].id == b[j].id).count(),
        frames_differ: 0,
        frames_outside_seams: 0,
        max_box_diff_outside: 0.0,
        frames_at_seams: 0,
        max_box_diff_at_seams: 0.0,
        frames_over_1px: 0,
    };
    for &(i, j) in &pairs {
        let (x, y) = (&ab[i], &bb[j]);
        out.frames_differ += x.keys().filter(|f| !y.contains_key(f)).count();
        out.frames_differ += y.keys().filter(|f| !x.contains_key(f)).count();
        for (f, bx) in x {
            let Some(by) = y.get(f) else { continue };
            let d = box_diff(bx, by);
            if d > 1.0 {
                out.frames_over_1px += 1;
            }
            if at_seam(*f) {
                out.frames_at_seams += 1;
                out.max_box_diff_at_seams = out.max_box_diff_at_seams.max(d);
            } else {
                out.frames_outside_seams += 1;
                out.max_box_diff_outside = out.max_box_diff_outside.max(d);
            }
        }
    }
    out
}

#[cfg(test)]
#[path = "merge_tests.rs"]
mod tests;
