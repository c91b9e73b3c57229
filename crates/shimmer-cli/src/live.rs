//! The files of a streamed `detect` run that grow as the run goes (issue 15):
//! `tracks.txt` and `detections.txt` (MOTChallenge) and the optional `--jsonl` feed.
//!
//! Each update's rows are appended in one write and flushed, so a program that follows the
//! files sees whole lines only: every flushed prefix is a valid MOTChallenge file. Detection
//! rows come in frame order. Track rows come in the order their tracks were kept (the motion
//! check keeps a track once its evidence suffices), so a track kept late adds rows for frames
//! already written; within one flush rows are sorted by frame and id. These growing files are
//! the exception to the atomic writes of every other output: they are appended in place while
//! `run.json` says `"finished": false`, and when the run ends, before `run.json` says
//! `"finished": true`, `tracks.txt` is replaced atomically (temporary file, then rename) by
//! its final form, sorted by frame and id; `detections.txt`, appended in frame order, is its
//! final form already (a shard's is rewritten with its frame offset, streamed into a
//! temporary file and renamed: `crate::finals::finish_detections`), so the run never holds
//! its detections.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use shimmer::core::{Detection, Track, TrackState};
use shimmer::io::mot::{detection_rows, format_mot, track_rows, MotFile};
use shimmer::pipeline::StreamUpdate;

/// The growing outputs of a run.
pub struct LiveOutputs {
    tracks: (PathBuf, File),
    detections: (PathBuf, File),
    jsonl: Option<Box<dyn Write>>,
    fps: Option<f64>,
}

fn create(path: &Path) -> anyhow::Result<(PathBuf, File)> {
    let f = File::create(path).with_context(|| format!("{}: cannot create", path.display()))?;
    Ok((path.to_path_buf(), f))
}

fn append(file: &mut (PathBuf, File), text: &str) -> anyhow::Result<()> {
    if text.is_empty() {
        return Ok(());
    }
    let (path, f) = file;
    f.write_all(text.as_bytes())
        .and_then(|()| f.flush())
        .with_context(|| format!("{}: cannot write", path.display()))
}

impl LiveOutputs {
    /// Starts `dir/tracks.txt` and `dir/detections.txt` empty, and the JSON-lines feed at
    /// `jsonl` (`-` for standard output). `fps` gives each frame's time in the feed.
    pub fn create(dir: &Path, jsonl: Option<&Path>, fps: Option<f64>) -> anyhow::Result<Self> {
        Ok(LiveOutputs {
            tracks: create(&dir.join("tracks.txt"))?,
            detections: create(&dir.join("detections.txt"))?,
            jsonl: feed(jsonl)?,
            fps,
        })
    }

    /// The growing outputs of a resumed run (`detect --resume`): `tracks.txt` and
    /// `detections.txt` are replaced (atomically) by what the updates `replayed` had made of
    /// them, then grow from there; the feed starts over with their lines.
    pub fn resume(
        dir: &Path,
        jsonl: Option<&Path>,
        fps: Option<f64>,
        replayed: &[StreamUpdate],
    ) -> anyhow::Result<Self> {
        let (mut tracks, mut detections) = (String::new(), String::new());
        for u in replayed {
            let (t, d) = texts(u);
            tracks.push_str(&t);
            detections.push_str(&d);
        }
        let open = |name: &str, text: &str| -> anyhow::Result<(PathBuf, File)> {
            let path = dir.join(name);
            shimmer::io::write_bytes_atomic(&path, text.as_bytes())?;
            let f = std::fs::OpenOptions::new()
                .append(true)
                .open(&path)
                .with_context(|| format!("{}: cannot write", path.display()))?;
            Ok((path, f))
        };
        let mut live = LiveOutputs {
            tracks: open("tracks.txt", &tracks)?,
            detections: open("detections.txt", &detections)?,
            jsonl: feed(jsonl)?,
            fps,
        };
        for u in replayed {
            live.feed(u)?;
        }
        Ok(live)
    }

    /// Appends what became final and flushes.
    pub fn write(&mut self, update: &StreamUpdate) -> anyhow::Result<()> {
        let (tracks, detections) = texts(update);
        append(&mut self.detections, &detections)?;
        append(&mut self.tracks, &tracks)?;
        self.feed(update)
    }

    /// Writes an update's lines to the feed, flushed.
    fn feed(&mut self, update: &StreamUpdate) -> anyhow::Result<()> {
        if let Some(out) = self.jsonl.as_mut() {
            let mut text = String::new();
            for line in feed_lines(update, self.fps) {
                text.push_str(&line);
                text.push('\n');
            }
            out.write_all(text.as_bytes())
                .and_then(|()| out.flush())
                .context("--jsonl: cannot write")?;
        }
        Ok(())
    }
}

/// The rows an update adds to `tracks.txt` and `detections.txt`.
fn texts(update: &StreamUpdate) -> (String, String) {
    let dets: Vec<Detection> = update.fields.iter().flat_map(|f| f.detections.clone()).collect();
    (
        format_mot(&MotFile::new(track_rows(&as_tracks(&update.states)))),
        format_mot(&MotFile::new(detection_rows(&dets))),
    )
}

/// The JSON-lines feed at `jsonl` (`-` for standard output).
fn feed(jsonl: Option<&Path>) -> anyhow::Result<Option<Box<dyn Write>>> {
    Ok(match jsonl {
        None => None,
        Some(p) if p == Path::new("-") => Some(Box::new(std::io::stdout())),
        Some(p) => Some(Box::new(
            File::create(p).with_context(|| format!("{}: cannot create", p.display()))?,
        )),
    })
}

/// States `(id, state)` as one-state tracks, for [`track_rows`].
pub fn as_tracks(states: &[(u64, TrackState)]) -> Vec<Track> {
    states
        .iter()
        .map(|(id, s)| Track {
            id: *id,
            states: vec![s.clone()],
        })
        .collect()
}

/// The JSON lines of one update: one per field whose detections became final
/// (`{"frame", "time", "detections", "tracks"}`, `tracks` the kept tracks' states at that
/// frame known by then), then one per earlier frame that a track kept late adds states to
/// (`"late": true`). Frames are 1-based, as in MOTChallenge; `time` is `(frame − 1) / fps`
/// in seconds for a video, `null` otherwise; boxes are `[left, top, width, height]`,
/// velocities `[vx, vy]` in px/frame, and a track's `score` is its matched detection's
/// (`max ‖F‖ / T_i`), `null` when it coasts.
pub fn feed_lines(update: &StreamUpdate, fps: Option<f64>) -> Vec<String> {
    use std::collections::BTreeMap;
    let mut by_frame: BTreeMap<usize, Vec<&(u64, TrackState)>> = BTreeMap::new();
    for s in &update.states {
        by_frame.entry(s.1.frame).or_default().push(s);
    }
    let time = |frame: usize| fps.filter(|f| *f > 0.0).map(|f| frame as f64 / f);
    let track_json = |(id, s): &(u64, TrackState), dets: &[Detection]| {
        let score = s
            .measurement
            .and_then(|m| dets.iter().find(|d| d.centroid == m.centroid).map(|d| d.score));
        serde_json::json!({
            "id": id,
            "box": [s.bbox.left, s.bbox.top, s.bbox.width, s.bbox.height],
            "velocity": [s.velocity.0, s.velocity.1],
            "matched": s.matched,
            "score": score,
        })
    };
    let mut lines = Vec::new();
    for f in &update.fields {
        let tracks: Vec<_> = by_frame
            .remove(&f.frame)
            .unwrap_or_default()
            .into_iter()
            .map(|s| track_json(s, &f.detections))
            .collect();
        let dets: Vec<_> = f
            .detections
            .iter()
            .map(|d| serde_json::json!({"box": [d.bbox.left, d.bbox.top, d.bbox.width, d.bbox.height], "score": d.score}))
            .collect();
        lines.push(
            serde_json::json!({
                "frame": f.frame + 1,
                "time": time(f.frame),
                "detections": dets,
                "tracks": tracks,
            })
            .to_string(),
        );
    }
    for (frame, states) in by_frame {
        let tracks: Vec<_> = states.into_iter().map(|s| track_json(s, &[])).collect();
        lines.push(
            serde_json::json!({"frame": frame + 1, "time": time(frame), "late": true, "tracks": tracks}).to_string(),
        );
    }
    lines
}
