//! The annotation model behind `shimmer annotate`: tracks of keyframes, linearly interpolated
//! into one box per frame, as in the paper's MATLAB ground-truth app (Ferrante, Gilles and
//! Parameswaran, §"ground truth": click the object's centre on a few keyframes, positions are
//! interpolated between them, the 80 × 80 px box can be resized and its size carries forward).
//!
//! A track is a list of keyframes sorted by frame, one per frame at most. A keyframe is either
//! a box `(cx, cy, w, h)` (centre and size, in pixels of the frames the pipeline sees) or an
//! "absent from here" marker. The track is present from a visible keyframe until the next
//! absent marker (or the end of the sequence): between two visible keyframes its centre and
//! size are linearly interpolated, after the last visible keyframe before a marker (or the
//! end) the box is held. A don't-care track (`dont_care`) is the same thing written with
//! `conf = 0`: a region over a frame range is one keyframe and one marker.
//!
//! The same rules are implemented in `app.js` (the page draws them); the browser test checks
//! that both agree on every frame.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use shimmer::core::BBox;
use shimmer::io::mot::MotRow;

use crate::common::BadInput;

/// Size `(w, h)` in pixels of a new box when nothing carries one forward (the paper's app).
pub const DEFAULT_BOX: (f64, f64) = (80.0, 80.0);

/// Largest magnitude accepted for a coordinate or a size, in pixels: far beyond any frame,
/// small enough that sums and differences stay exact to well under 1/1000 px.
pub const MAX_COORD: f64 = 1e7;

/// Largest id accepted: JavaScript's largest safe integer (2^53 − 1), so the page never
/// rounds one.
pub const MAX_ID: i64 = (1 << 53) - 1;

/// Boxes in GT.txt are written rounded to this many decimals (1/1000 px, the precision of
/// MOTChallenge files; keyframes loaded from such a file write back unchanged).
const DECIMALS: i32 = 3;

/// A box by its centre and size, in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyBox {
    /// Centre x (columns, to the right).
    pub cx: f64,
    /// Centre y (rows, downwards).
    pub cy: f64,
    /// Width (> 0).
    pub w: f64,
    /// Height (> 0).
    pub h: f64,
}

impl KeyBox {
    /// The MOTChallenge box `(left, top, width, height)`, rounded to 1/1000 px.
    pub fn bbox(&self) -> BBox {
        let b = BBox::centred(self.cx, self.cy, self.w, self.h);
        BBox::new(round(b.left), round(b.top), round(b.width), round(b.height))
    }

    /// Linear interpolation from `self` (at `t = 0`) to `other` (at `t = 1`), of the centre
    /// and of the size alike.
    pub fn lerp(&self, other: &KeyBox, t: f64) -> KeyBox {
        let l = |a: f64, b: f64| a + (b - a) * t;
        KeyBox {
            cx: l(self.cx, other.cx),
            cy: l(self.cy, other.cy),
            w: l(self.w, other.w),
            h: l(self.h, other.h),
        }
    }
}

fn round(x: f64) -> f64 {
    let s = 10f64.powi(DECIMALS);
    let r = (x * s).round() / s;
    if r == 0.0 {
        0.0 // no "-0" in the file
    } else {
        r
    }
}

/// What a keyframe says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mark {
    /// The object is in this box.
    Visible(KeyBox),
    /// The object is absent from this frame on (until the next visible keyframe).
    Absent,
}

/// One keyframe of a track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keyframe {
    /// 0-based frame of the selection.
    pub frame: usize,
    /// Box or marker.
    pub mark: Mark,
}

/// A track: an id and its keyframes, sorted by frame, one per frame at most.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Identifier (1 ..= [`MAX_ID`]), unique among the tracks.
    pub id: i64,
    /// Whether the boxes are don't-care regions (`conf = 0`) rather than an object.
    pub dont_care: bool,
    /// Keyframes in increasing frame order.
    pub keys: Vec<Keyframe>,
}

impl Track {
    /// The track's box in `frame`, if the track is present there (see the module docs).
    pub fn box_at(&self, frame: usize) -> Option<KeyBox> {
        // The last keyframe at or before `frame`.
        let i = self.keys.partition_point(|k| k.frame <= frame).checked_sub(1)?;
        let Mark::Visible(a) = self.keys[i].mark else {
            return None;
        };
        let fa = self.keys[i].frame;
        match self.keys.get(i + 1) {
            Some(&Keyframe {
                frame: fb,
                mark: Mark::Visible(b),
            }) if frame > fa => Some(a.lerp(&b, (frame - fa) as f64 / (fb - fa) as f64)),
            _ => Some(a), // on the keyframe, or held until a marker or the end
        }
    }

    /// Every `(frame, box)` of the track in a sequence of `frames` frames, in frame order.
    pub fn boxes(&self, frames: usize) -> Vec<(usize, KeyBox)> {
        let start = self.keys.first().map_or(frames, |k| k.frame);
        (start..frames).filter_map(|f| self.box_at(f).map(|b| (f, b))).collect()
    }
}

/// All the annotations of a sequence: tracks sorted by id.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Annotations {
    /// The tracks, sorted by id.
    pub tracks: Vec<Track>,
}

impl Annotations {
    /// The ground-truth rows for a sequence of `frames` frames, ordered by frame then id:
    /// `conf = 1` for tracks, `conf = 0` for don't-care regions, world coordinates `-1`.
    pub fn gt_rows(&self, frames: usize) -> Vec<MotRow> {
        let mut rows: Vec<MotRow> = self
            .tracks
            .iter()
            .flat_map(|t| {
                t.boxes(frames).into_iter().map(move |(frame, b)| MotRow {
                    frame,
                    id: t.id,
                    bbox: b.bbox(),
                    conf: if t.dont_care { 0.0 } else { 1.0 },
                    world: [-1.0; 3],
                })
            })
            .collect();
        rows.sort_by_key(|r| (r.frame, r.id));
        rows
    }

    /// Tracks made from MOTChallenge rows, one keyframe per row, with an absent marker after
    /// each gap and after the last row (unless it is the last frame), so that
    /// [`Annotations::gt_rows`] gives the same boxes back. With `dont_care_rows`, rows with
    /// `conf = 0` make don't-care tracks (ground truth); otherwise `conf` is ignored (a
    /// tracker's scores). `what` names the file in errors.
    pub fn from_mot(rows: &[MotRow], frames: usize, dont_care_rows: bool, what: &Path) -> Result<Self, BadInput> {
        let bad = |m: String| BadInput(format!("{}: {m}", what.display()));
        let mut by_id: BTreeMap<i64, (bool, Vec<&MotRow>)> = BTreeMap::new();
        for r in rows {
            if !(1..=MAX_ID).contains(&r.id) {
                return Err(bad(format!(
                    "id {} on frame {} is not a track id (ids are 1 to {MAX_ID}; untracked detections have -1)",
                    r.id,
                    r.frame + 1
                )));
            }
            if r.frame >= frames {
                return Err(bad(format!(
                    "a row for frame {} (1-based), but the input has {frames} frames selected",
                    r.frame + 1
                )));
            }
            let dc = dont_care_rows && r.is_dont_care();
            let entry = by_id.entry(r.id).or_insert((dc, Vec::new()));
            if entry.0 != dc {
                return Err(bad(format!(
                    "id {} has rows with conf 0 and rows with conf ≠ 0; each id must be either an object or a don't-care region",
                    r.id
                )));
            }
            entry.1.push(r);
        }
        let mut tracks = Vec::with_capacity(by_id.len());
        for (id, (dont_care, mut rs)) in by_id {
            rs.sort_by_key(|r| r.frame);
            let mut keys = Vec::with_capacity(rs.len() + 1);
            for (i, r) in rs.iter().enumerate() {
                if let Some(prev) = i.checked_sub(1).map(|j| rs[j]) {
                    if prev.frame == r.frame {
                        return Err(bad(format!("id {id} has two rows for frame {}", r.frame + 1)));
                    }
                    if r.frame > prev.frame + 1 {
                        keys.push(Keyframe {
                            frame: prev.frame + 1,
                            mark: Mark::Absent,
                        });
                    }
                }
                let b = &r.bbox;
                if !(b.width > 0.0 && b.height > 0.0) {
                    return Err(bad(format!(
                        "id {id} on frame {}: box size {}×{} is not positive",
                        r.frame + 1,
                        b.width,
                        b.height
                    )));
                }
                let (cx, cy) = b.centre();
                let kb = KeyBox {
                    cx,
                    cy,
                    w: b.width,
                    h: b.height,
                };
                check_box(&kb).map_err(|m| bad(format!("id {id} on frame {}: {m}", r.frame + 1)))?;
                keys.push(Keyframe {
                    frame: r.frame,
                    mark: Mark::Visible(kb),
                });
            }
            let last = rs.last().expect("an id has rows").frame;
            if last + 1 < frames {
                keys.push(Keyframe {
                    frame: last + 1,
                    mark: Mark::Absent,
                });
            }
            tracks.push(Track { id, dont_care, keys });
        }
        Ok(Annotations { tracks })
    }

    /// The tracks as they travel in JSON (the page's state, the keys file).
    pub fn to_docs(&self) -> Vec<TrackDoc> {
        self.tracks.iter().map(TrackDoc::from).collect()
    }

    /// Validated annotations from their JSON form, for a sequence of `frames` frames: ids in
    /// `1 ..= MAX_ID` and unique, keyframe frames in range and unique within a track, finite
    /// coordinates, positive sizes. The message of an error names the track and keyframe.
    pub fn from_docs(docs: Vec<TrackDoc>, frames: usize) -> Result<Self, BadInput> {
        let mut tracks = Vec::with_capacity(docs.len());
        for (i, d) in docs.into_iter().enumerate() {
            let ctx = format!("track {} (number {} in the list)", d.id, i + 1);
            if !(1..=MAX_ID).contains(&d.id) {
                return Err(BadInput(format!("{ctx}: id must be a whole number from 1 to {MAX_ID}")));
            }
            let mut keys = Vec::with_capacity(d.keys.len());
            for k in d.keys {
                if k.frame < 0 || k.frame as u64 >= frames as u64 {
                    return Err(BadInput(format!(
                        "{ctx}: keyframe at frame {} is out of range (frames are 0 to {})",
                        k.frame,
                        frames.saturating_sub(1)
                    )));
                }
                let frame = k.frame as usize;
                let at = |m: String| BadInput(format!("{ctx}, keyframe at frame {frame}: {m}"));
                let mark = match (k.absent, k.cx, k.cy, k.w, k.h) {
                    (true, None, None, None, None) => Mark::Absent,
                    (true, ..) => return Err(at("an absent marker carries no box (cx, cy, w, h)".into())),
                    (false, Some(cx), Some(cy), Some(w), Some(h)) => {
                        let b = KeyBox { cx, cy, w, h };
                        check_box(&b).map_err(at)?;
                        Mark::Visible(b)
                    }
                    (false, ..) => return Err(at("a visible keyframe needs cx, cy, w and h".into())),
                };
                keys.push(Keyframe { frame, mark });
            }
            keys.sort_by_key(|k| k.frame);
            if let Some(w) = keys.windows(2).find(|w| w[0].frame == w[1].frame) {
                return Err(BadInput(format!("{ctx}: two keyframes at frame {}", w[0].frame)));
            }
            tracks.push(Track {
                id: d.id,
                dont_care: d.dont_care,
                keys,
            });
        }
        tracks.sort_by_key(|t| t.id);
        if let Some(w) = tracks.windows(2).find(|w| w[0].id == w[1].id) {
            return Err(BadInput(format!("two tracks have id {}", w[0].id)));
        }
        Ok(Annotations { tracks })
    }
}

/// The body of a save (`POST /api/save`): `{"tracks": [...]}`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SaveRequest {
    /// The tracks, as the page holds them.
    pub tracks: Vec<TrackDoc>,
}

/// The annotations a save's body gives, for a sequence of `frames` frames: the JSON of a
/// [`SaveRequest`], validated by [`Annotations::from_docs`]. Any byte string gives either
/// annotations or a one-line reason (the server's 400 answer); nothing here panics.
pub fn parse_save(body: &[u8], frames: usize) -> Result<Annotations, BadInput> {
    let parsed: SaveRequest = serde_json::from_slice(body)
        .map_err(|e| BadInput(format!("not a valid save request: {}", escape_controls(&e.to_string()))))?;
    Annotations::from_docs(parsed.tracks, frames)
}

/// `s` with its control characters escaped (`\n`, `\u{c}`): serde_json's messages quote
/// unknown field names as they are, and a name may hold a newline (found by fuzzing:
/// `crash-39e71729…` in the annotate_save corpus).
fn escape_controls(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_default().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

/// Finite coordinates within ±[`MAX_COORD`], positive sizes.
fn check_box(b: &KeyBox) -> Result<(), String> {
    for (name, v) in [("cx", b.cx), ("cy", b.cy), ("w", b.w), ("h", b.h)] {
        if !v.is_finite() || v.abs() > MAX_COORD {
            return Err(format!("{name} = {v} is not a finite number within ±{MAX_COORD}"));
        }
    }
    if !(b.w > 0.0 && b.h > 0.0) {
        return Err(format!("box size {}×{} is not positive", b.w, b.h));
    }
    Ok(())
}

/// A keyframe in JSON: `{"frame": 3, "cx": …, "cy": …, "w": …, "h": …}` or
/// `{"frame": 9, "absent": true}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyDoc {
    /// 0-based frame.
    pub frame: i64,
    /// Whether this is an "absent from here" marker.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub absent: bool,
    /// Centre x, px.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cx: Option<f64>,
    /// Centre y, px.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cy: Option<f64>,
    /// Width, px.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub w: Option<f64>,
    /// Height, px.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub h: Option<f64>,
}

/// A track in JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackDoc {
    /// Identifier.
    pub id: i64,
    /// Don't-care region (`conf = 0`).
    #[serde(default)]
    pub dont_care: bool,
    /// Keyframes.
    pub keys: Vec<KeyDoc>,
}

impl From<&Track> for TrackDoc {
    fn from(t: &Track) -> Self {
        TrackDoc {
            id: t.id,
            dont_care: t.dont_care,
            keys: t
                .keys
                .iter()
                .map(|k| match k.mark {
                    Mark::Visible(b) => KeyDoc {
                        frame: k.frame as i64,
                        absent: false,
                        cx: Some(b.cx),
                        cy: Some(b.cy),
                        w: Some(b.w),
                        h: Some(b.h),
                    },
                    Mark::Absent => KeyDoc {
                        frame: k.frame as i64,
                        absent: true,
                        cx: None,
                        cy: None,
                        w: None,
                        h: None,
                    },
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vis(frame: usize, cx: f64, cy: f64, w: f64, h: f64) -> Keyframe {
        Keyframe {
            frame,
            mark: Mark::Visible(KeyBox { cx, cy, w, h }),
        }
    }

    fn absent(frame: usize) -> Keyframe {
        Keyframe {
            frame,
            mark: Mark::Absent,
        }
    }

    fn track(id: i64, keys: Vec<Keyframe>) -> Track {
        Track {
            id,
            dont_care: false,
            keys,
        }
    }

    #[test]
    fn interpolates_centre_and_size_between_keyframes() {
        let t = track(1, vec![vis(2, 10.0, 20.0, 80.0, 40.0), vis(6, 30.0, 0.0, 40.0, 80.0)]);
        assert_eq!(t.box_at(0), None, "before the first keyframe");
        assert_eq!(t.box_at(1), None);
        // Frame 3 is a quarter of the way: every value is a multiple of 1/4 of a small integer
        // span, so the interpolation is exact in binary floating point (no tolerance).
        assert_eq!(
            t.box_at(3),
            Some(KeyBox {
                cx: 15.0,
                cy: 15.0,
                w: 70.0,
                h: 50.0
            })
        );
        assert_eq!(t.box_at(4).unwrap().cx, 20.0);
        assert_eq!(t.box_at(6).unwrap().w, 40.0, "on the second keyframe");
        // Held after the last keyframe until the end of the sequence.
        assert_eq!(t.box_at(9), t.box_at(6));
        assert_eq!(t.boxes(10).len(), 8, "frames 2 to 9");
    }

    #[test]
    fn interpolation_matches_a_naive_formula_on_uneven_spans() {
        // Against the textbook formula p(f) = pa + (pb − pa)(f − fa)/(fb − fa), evaluated
        // independently; the implementation evaluates exactly this expression, so the two
        // must agree to the last bit (tolerance 0). On a keyframe itself the keyframe's own
        // values come back, exactly (the formula at f = fb may miss pb by an ulp).
        let (fa, fb) = (3usize, 10usize);
        let t = track(
            1,
            vec![vis(fa, 1.1, 7.3, 33.3, 81.7), vis(fb, 100.9, -5.5, 12.25, 90.0)],
        );
        assert_eq!(
            t.box_at(fb),
            Some(KeyBox {
                cx: 100.9,
                cy: -5.5,
                w: 12.25,
                h: 90.0
            })
        );
        for f in fa..fb {
            let s = (f - fa) as f64 / (fb - fa) as f64;
            let b = t.box_at(f).unwrap();
            assert_eq!(b.cx, 1.1 + (100.9 - 1.1) * s);
            assert_eq!(b.cy, 7.3 + (-5.5 - 7.3) * s);
            assert_eq!(b.w, 33.3 + (12.25 - 33.3) * s);
            assert_eq!(b.h, 81.7 + (90.0 - 81.7) * s);
        }
    }

    #[test]
    fn absent_markers_end_and_split_a_track() {
        let t = track(
            4,
            vec![
                vis(0, 0.0, 0.0, 10.0, 10.0),
                vis(4, 8.0, 0.0, 10.0, 10.0),
                absent(6),
                vis(8, 50.0, 50.0, 20.0, 20.0),
                absent(9),
            ],
        );
        let frames: Vec<usize> = t.boxes(12).iter().map(|(f, _)| *f).collect();
        assert_eq!(frames, vec![0, 1, 2, 3, 4, 5, 8]);
        // Between a visible keyframe and a marker the box is held, not interpolated.
        assert_eq!(t.box_at(5).unwrap().cx, 8.0);
        assert_eq!(t.box_at(7), None);
    }

    #[test]
    fn gt_rows_are_sorted_rounded_and_flag_dont_care() {
        let mut region = track(2, vec![vis(1, 50.0, 50.0, 20.0, 10.0), absent(3)]);
        region.dont_care = true;
        let a = Annotations {
            tracks: vec![
                track(1, vec![vis(0, 10.0, 10.0, 80.0, 80.0), vis(3, 11.0, 10.0, 80.0, 80.0)]),
                region,
            ],
        };
        let rows = a.gt_rows(4);
        let keys: Vec<(usize, i64, f64)> = rows.iter().map(|r| (r.frame, r.id, r.conf)).collect();
        assert_eq!(
            keys,
            vec![
                (0, 1, 1.0),
                (1, 1, 1.0),
                (1, 2, 0.0),
                (2, 1, 1.0),
                (2, 2, 0.0),
                (3, 1, 1.0)
            ]
        );
        // Frame 1: cx = 10 + 1/3, left = cx − 40 = −29.666…, written as −29.667.
        assert_eq!(rows[1].bbox, BBox::new(-29.667, -30.0, 80.0, 80.0));
        assert_eq!(rows[2].bbox, BBox::new(40.0, 45.0, 20.0, 10.0));
    }

    #[test]
    fn mot_rows_round_trip_through_keyframes() {
        let text = "1,1,399,182,121,229,1,-1,-1,-1\n2,1,400.5,183,120,229,1,-1,-1,-1\n\
                    4,1,113.84,274.5,57.307,130.05,1,-1,-1,-1\n2,7,10,10,5,5,0,-1,-1,-1\n";
        let file = shimmer::io::mot::parse_mot(Path::new("gt.txt"), text).unwrap();
        let a = Annotations::from_mot(&file.rows, 6, true, Path::new("gt.txt")).unwrap();
        assert_eq!(a.tracks.len(), 2);
        assert!(a.tracks[1].dont_care);
        // The gap at frame 3 (0-based 2) and the end after frame 4 become markers.
        assert_eq!(a.tracks[0].keys[2], absent(2));
        assert_eq!(a.tracks[0].keys.last(), Some(&absent(4)));
        let mut want = file.rows.clone();
        want.sort_by_key(|r| (r.frame, r.id));
        assert_eq!(a.gt_rows(6), want);
    }

    #[test]
    fn bad_mot_rows_are_refused_with_the_reason() {
        let p = Path::new("gt.txt");
        for (text, frames, what) in [
            ("1,-1,1,1,5,5,1\n", 10, "not a track id"),
            ("11,1,1,1,5,5,1\n", 10, "10 frames selected"),
            ("1,1,1,1,5,5,1\n1,1,2,2,5,5,1\n", 10, "two rows for frame 1"),
            ("1,1,1,1,5,5,1\n2,1,1,1,5,5,0\n", 10, "conf 0 and rows with conf"),
            ("1,1,1,1,0,5,1\n", 10, "not positive"),
        ] {
            let rows = shimmer::io::mot::parse_mot(p, text).unwrap().rows;
            let e = Annotations::from_mot(&rows, frames, true, p).unwrap_err().0;
            assert!(e.starts_with("gt.txt: ") && e.contains(what), "{e}");
        }
    }

    #[test]
    fn docs_round_trip_and_validation_names_the_fault() {
        let a = Annotations {
            tracks: vec![track(3, vec![vis(0, 1.5, 2.5, 80.0, 80.0), absent(5)])],
        };
        let json = serde_json::to_string(&a.to_docs()).unwrap();
        assert_eq!(
            json,
            r#"[{"id":3,"dont_care":false,"keys":[{"frame":0,"cx":1.5,"cy":2.5,"w":80.0,"h":80.0},{"frame":5,"absent":true}]}]"#
        );
        let back: Vec<TrackDoc> = serde_json::from_str(&json).unwrap();
        assert_eq!(Annotations::from_docs(back, 6).unwrap(), a);

        for (json, what) in [
            (r#"[{"id":0,"keys":[]}]"#, "id must be"),
            (
                r#"[{"id":1,"keys":[{"frame":6,"cx":1,"cy":1,"w":1,"h":1}]}]"#,
                "out of range",
            ),
            (r#"[{"id":1,"keys":[{"frame":-1,"absent":true}]}]"#, "out of range"),
            (
                r#"[{"id":1,"keys":[{"frame":1,"cx":1,"cy":1,"w":0,"h":1}]}]"#,
                "not positive",
            ),
            (
                r#"[{"id":1,"keys":[{"frame":1,"cx":1e300,"cy":1,"w":1,"h":1}]}]"#,
                "not a finite number",
            ),
            (
                r#"[{"id":1,"keys":[{"frame":1,"cx":1,"cy":1,"w":1}]}]"#,
                "needs cx, cy, w and h",
            ),
            (
                r#"[{"id":1,"keys":[{"frame":1,"absent":true,"cx":1}]}]"#,
                "carries no box",
            ),
            (
                r#"[{"id":1,"keys":[{"frame":1,"absent":true},{"frame":1,"absent":true}]}]"#,
                "two keyframes",
            ),
            (r#"[{"id":2,"keys":[]},{"id":2,"keys":[]}]"#, "two tracks have id 2"),
        ] {
            let docs: Vec<TrackDoc> = serde_json::from_str(json).unwrap();
            let e = Annotations::from_docs(docs, 6).unwrap_err().0;
            assert!(e.contains(what), "{json}: {e}");
        }
    }
}
