//! `shimmer detect --shard I/N`: what a shard adds to a detect run. It plans the shard's
//! frames of the whole input ([`shimmer::pipeline::shard_range`]), pins the decomposition to
//! the whole input's shape ([`shimmer::pipeline::shard_config`]), reads the ground truth of
//! the whole input for the shard's frames, fingerprints the whole input, records the shard in
//! `run.json`, and skips the work when the output folder already holds the finished run of
//! the same shard (idempotent shards: a failed array job is resubmitted as it is).

use std::path::{Path, PathBuf};

use shimmer::io::mot::{MotFile, MotRow};
use shimmer::io::run_record::{InputFingerprint, RunRecord, ShardRecord, ShardUnit};
use shimmer::io::{write_bytes_atomic, FrameRange, ReadOptions, Sequence};
use shimmer::pipeline::{shard_config, shard_range, PipelineConfig, PipelineOutput, ShardRange, ShardSpec};
use shimmer::track::FilterParams;

use crate::common::{bad_input, Context, InputArgs};

/// The default `--shard-overlap` (the library's, docs/cluster.md).
pub const DEFAULT_OVERLAP: usize = shimmer::pipeline::shard::DEFAULT_OVERLAP;

/// A planned shard of a detect run.
pub struct DetectShard {
    /// Where the shard lies.
    pub range: ShardRange,
    /// The whole input (every frame), for its fingerprint and shape.
    whole: Sequence,
    /// How the shard's frames are read.
    read: ReadOptions,
    /// Whether the decomposition could be planned for the whole input's shape.
    same_transform: bool,
    /// The configuration the shard runs with.
    pub config: PipelineConfig,
}

impl DetectShard {
    /// Plans shard `spec` of `input` read with `read` (crop and scale; `--frames` is refused
    /// with `--shard` by the flags), `overlap` frames beyond its own on each side.
    pub fn plan(
        input: &Path,
        read: &InputArgs,
        spec: ShardSpec,
        overlap: usize,
        cfg: &PipelineConfig,
    ) -> anyhow::Result<DetectShard> {
        let whole = read.open(input)?;
        let range = shard_range(whole.len(), spec, overlap)
            .map_err(|e| {
                bad_input(format!(
                    "{}: {} frame(s), --shard {spec}: {e}",
                    input.display(),
                    whole.len()
                ))
            })?
            .on_window_grid(&cfg.stream);
        let read = ReadOptions {
            frames: FrameRange {
                start: range.read.start,
                end: Some(range.read.end),
            },
            ..read.read_options()
        };
        let (h, w) = whole.dim();
        // The decomposition's shape is a window's: the whole input's first window against the
        // shard's (one window when the shard is shorter than W).
        let window = |fields: usize| cfg.stream.window_for(Some(fields)).unwrap_or(fields);
        let (config, same_transform) = shard_config(
            cfg,
            (window(whole.len().saturating_sub(1)), h, w),
            (window(range.read.len().saturating_sub(1)), h, w),
        );
        Ok(DetectShard {
            range,
            whole,
            read,
            same_transform,
            config,
        })
    }

    /// The configuration the shard's pipeline runs: [`DetectShard::config`] with the motion
    /// check deferred to the merge, which decides on the joined tracks
    /// ([`shimmer::pipeline::merge_shards`]); [`defer_motion_check`] applies it to the shard's
    /// own outputs.
    pub fn pipeline_config(&self) -> PipelineConfig {
        let mut c = self.config.clone();
        c.filter.motion_check = false;
        c
    }

    /// The shard's frames.
    pub fn open(&self) -> anyhow::Result<Sequence> {
        Ok(Sequence::open(self.whole.path(), &self.read)?)
    }

    /// Ground truth of the whole input (checked against its frames), the rows of the shard's
    /// frames renumbered from the shard's first frame, as the shard's pipeline numbers them.
    pub fn read_truth(&self, path: &Path) -> anyhow::Result<MotFile> {
        let gt = crate::detect::read_truth(path, self.range.total)?;
        let rows: Vec<MotRow> = gt
            .rows
            .into_iter()
            .filter(|r| self.range.read.contains(&r.frame))
            .map(|r| MotRow {
                frame: r.frame - self.range.offset(),
                ..r
            })
            .collect();
        Ok(MotFile { rows, crlf: gt.crlf })
    }

    /// What `run.json` records of the shard.
    pub fn record(&self) -> ShardRecord {
        let o = self.whole.options();
        ShardRecord {
            unit: ShardUnit::Frames,
            index: self.range.spec.index,
            count: self.range.spec.count,
            total: self.range.total,
            overlap: self.range.overlap,
            own: [self.range.own.start, self.range.own.end],
            read: [self.range.read.start, self.range.read.end],
            options: serde_json::json!({ "crop": o.crop, "scale": o.scale }),
        }
    }

    /// Fills `record` with the shard's inputs (the whole input's fingerprint, and the truth
    /// file's when given) and the shard; returns true, after saying so, when `dir` already
    /// holds the finished run of this same work, which is then not redone.
    pub fn prepare_record(
        &self,
        ctx: &Context,
        record: &mut RunRecord,
        dir: &Path,
        truth: Option<&Path>,
    ) -> anyhow::Result<bool> {
        record.inputs.push(crate::detect::fingerprint(&self.whole)?);
        if let Some(t) = truth {
            record.inputs.push(InputFingerprint::of_files(t, &[t.to_path_buf()])?);
        }
        record.shard = Some(self.record());
        if !self.same_transform {
            ctx.say(format!(
                "shard {}: {} frames are too few for the whole input's curvelet scales; this shard decomposes \
                 with fewer (use fewer shards, a larger --shard-overlap or set decompose.curvelet3d.nbscales)",
                self.range.spec,
                self.range.read.len()
            ));
        }
        record
            .results
            .insert("shard_same_transform".into(), self.same_transform.into());
        if finished_same_work(dir, record) {
            println!(
                "shard {}: {} already holds its finished output (same input, parameters and shard): nothing to do",
                self.range.spec,
                dir.display()
            );
            return Ok(true);
        }
        Ok(false)
    }
}

/// What a shard keeps for the merge: every confirmed track of its tracker, before the motion
/// check, with the evidence the check decides on, in the whole input's frames (serde's form of
/// [`shimmer::core::Track`]).
pub const UNFILTERED: &str = "shard-tracks.json";

/// After a shard's pipeline (run with [`DetectShard::pipeline_config`]): writes
/// [`UNFILTERED`] from `out.tracks`, then applies the motion check `filter` to `out.tracks`,
/// so that the shard's own outputs are those of a run with the check.
pub fn defer_motion_check(
    dir: &Path,
    out: &mut PipelineOutput,
    fields: usize,
    filter: &FilterParams,
    tracker: &shimmer::track::TrackerParams,
    frame_offset: usize,
) -> anyhow::Result<()> {
    let all = shimmer::pipeline::offset_tracks(&out.tracks, frame_offset);
    let mut text = serde_json::to_string(&all)?;
    text.push('\n');
    write_bytes_atomic(&dir.join(UNFILTERED), text.as_bytes())?;
    // Decided as a stream of the shard's frames decides it (its tracker's last step is its
    // last field).
    let last_frame = fields.saturating_sub(1);
    out.tracks = shimmer::track::replay_online(std::mem::take(&mut out.tracks), filter, tracker, last_frame)?;
    Ok(())
}

/// Whether `dir/run.json` is a finished run of the work `planned` describes, with its
/// outputs present (see [`RunRecord::finished_same_work`]).
pub fn finished_same_work(dir: &Path, planned: &RunRecord) -> bool {
    let outputs = ["tracks.txt", "tracks.json", "detections.txt", UNFILTERED];
    RunRecord::read(&dir.join("run.json")).is_ok_and(|r| r.finished_same_work(planned))
        && outputs.iter().all(|f| dir.join(f).is_file())
}

/// The shard a record describes, checked.
pub fn range_of(dir: &Path, r: &ShardRecord) -> anyhow::Result<ShardRange> {
    let bad = |msg: String| bad_input(format!("{}: run.json: {msg}", dir.display()));
    let spec = ShardSpec::new(r.index, r.count).map_err(|e| bad(e.to_string()))?;
    let range = ShardRange {
        spec,
        total: r.total,
        overlap: r.overlap,
        own: r.own[0]..r.own[1],
        read: r.read[0]..r.read[1],
    };
    if range.own.is_empty()
        || range.read.start > range.own.start
        || range.own.end > range.read.end
        || range.read.end > r.total
    {
        return Err(bad(format!(
            "shard {spec} owns frames {:?} and reads {:?} of {}: not a shard",
            range.own, range.read, r.total
        )));
    }
    Ok(range)
}

/// Reads `dir/run.json` of a shard: it must be finished and record a shard.
pub fn read_shard_record(dir: &Path) -> anyhow::Result<(RunRecord, ShardRecord)> {
    let path: PathBuf = dir.join("run.json");
    if !path.is_file() {
        return Err(bad_input(format!(
            "{}: no run.json: not a shimmer run folder",
            dir.display()
        )));
    }
    let record = RunRecord::read(&path)?;
    let Some(shard) = record.shard.clone() else {
        return Err(bad_input(format!(
            "{}: run.json records no shard: not made by `detect --shard` or `batch --shard`",
            dir.display()
        )));
    };
    if !record.finished {
        return Err(bad_input(format!(
            "{}: shard {}/{} has not finished (its run.json is not marked finished): run it again",
            dir.display(),
            shard.index,
            shard.count
        )));
    }
    Ok((record, shard))
}
