//! `shimmer merge RUN_DIR… --out DIR`: joins the shards of one video (`detect --shard`) into
//! one run ([`shimmer::pipeline::merge_tracks`]), or the shards of a batch (`batch --shard`)
//! into its summary table ([`crate::batch::merge`]).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use serde::Deserialize;
use shimmer::core::{BBox, Track, TrackState};
use shimmer::io::mot::{read_mot, track_rows, write_mot, MotFile, MotRow};
use shimmer::io::run_record::{RunRecord, ShardRecord, ShardUnit};
use shimmer::io::{write_bytes_atomic, Crop, FrameRange, ReadOptions, Sequence};
use shimmer::pipeline::{agreement, merge_shards, MergeParams, PipelineConfig, ShardTracks};

use crate::common::{bad_input, Context};

pub const EXAMPLES: &str = "\
Examples:
  shimmer merge shards/0 shards/1 shards/2 shards/3 --out merged/     one run of the whole video
  shimmer merge shards/* --out merged/ --truth gt.txt                 also score it
  shimmer merge shards/* --out merged/ --compare single/              how it agrees with a single run
  shimmer merge batch/* --out summary/                                the summary of a sharded batch

Shards may be given in any order; every shard of the split must be there, finished.";

/// `shimmer merge` options.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The shards' folders (`detect --shard` or `batch --shard`), in any order.
    #[arg(required = true, value_name = "RUN_DIR")]
    pub run_dirs: Vec<PathBuf>,
    /// Folder to write the merged run into (created if missing; never a shard's folder).
    #[arg(long, short, value_name = "DIR")]
    pub out: PathBuf,
    /// Ground truth of the whole video (MOTChallenge) to score the merged tracks against.
    #[arg(long, value_name = "GT.txt")]
    pub truth: Option<PathBuf>,
    /// A single-process run folder of the same video: report how the merged tracks agree
    /// with its tracks (also written to run.json).
    #[arg(long, value_name = "RUN_DIR")]
    pub compare: Option<PathBuf>,
    /// Least mean IoU of two shards' boxes over the shared frames for their tracks to be
    /// joined.
    #[arg(long, value_name = "IOU", default_value_t = MergeParams::default().min_iou)]
    pub min_iou: f64,
    /// Skip report.html.
    #[arg(long)]
    pub no_report: bool,
}

/// One entry of `tracks.json` (see [`crate::detect::tracks_json`]).
#[derive(Deserialize)]
struct TrackEntry {
    id: u64,
    frames: Vec<usize>,
    boxes: Vec<[f64; 4]>,
    velocities: Vec<[f64; 2]>,
    matched: Vec<bool>,
}

#[derive(Deserialize)]
struct TracksFile {
    tracks: Vec<TrackEntry>,
}

/// Reads a run's `tracks.json`. The file holds no Kalman position: each state's position is
/// its box's centre.
pub fn read_tracks_json(path: &Path) -> anyhow::Result<Vec<Track>> {
    let text = std::fs::read_to_string(path).map_err(|e| bad_input(format!("{}: {e}", path.display())))?;
    let file: TracksFile = serde_json::from_str(&text)
        .map_err(|e| bad_input(format!("{}: not a shimmer tracks.json: {e}", path.display())))?;
    file.tracks
        .into_iter()
        .map(|t| {
            let n = t.frames.len();
            if t.boxes.len() != n || t.velocities.len() != n || t.matched.len() != n {
                return Err(bad_input(format!(
                    "{}: track {}: frames, boxes, velocities and matched differ in length",
                    path.display(),
                    t.id
                )));
            }
            if t.frames.contains(&0) || t.frames.windows(2).any(|w| w[0] >= w[1]) {
                return Err(bad_input(format!(
                    "{}: track {}: frames must be 1-based and increasing",
                    path.display(),
                    t.id
                )));
            }
            let states = (0..n)
                .map(|k| {
                    let [left, top, width, height] = t.boxes[k];
                    let bbox = BBox::new(left, top, width, height);
                    TrackState {
                        frame: t.frames[k] - 1,
                        bbox,
                        position: bbox.centre(),
                        velocity: (t.velocities[k][0], t.velocities[k][1]),
                        matched: t.matched[k],
                        measurement: None,
                    }
                })
                .collect();
            Ok(Track { id: t.id, states })
        })
        .collect()
}

/// A shard's folder, record and place.
pub struct ShardRun {
    pub dir: PathBuf,
    pub record: RunRecord,
    pub shard: ShardRecord,
}

/// Reads every shard's record; all must be of one unit (frames or cases).
fn read_shards(dirs: &[PathBuf]) -> anyhow::Result<(Vec<ShardRun>, ShardUnit)> {
    let mut runs = Vec::new();
    for d in dirs {
        let (record, shard) = crate::shard::read_shard_record(d)?;
        runs.push(ShardRun {
            dir: d.clone(),
            record,
            shard,
        });
    }
    let unit = runs[0].shard.unit;
    if let Some(r) = runs.iter().find(|r| r.shard.unit != unit) {
        return Err(bad_input(format!(
            "{}: a shard of a batch and a shard of a video cannot be merged together ({})",
            r.dir.display(),
            runs[0].dir.display()
        )));
    }
    Ok((runs, unit))
}

/// Checks that every shard ran on the same input with the same parameters and options as the
/// first one.
pub fn check_same_job(runs: &[ShardRun]) -> anyhow::Result<()> {
    let first = &runs[0];
    let sha = |r: &RunRecord| r.inputs.first().map(|i| i.sha256.clone());
    for r in &runs[1..] {
        let differs = |what: &str| {
            bad_input(format!(
                "{}: {what} differs from {}'s: these are not shards of one job",
                r.dir.display(),
                first.dir.display()
            ))
        };
        if sha(&r.record) != sha(&first.record) {
            return Err(differs("the input (its SHA-256)"));
        }
        if r.record.parameters != first.record.parameters {
            return Err(differs("the parameters"));
        }
        if r.shard.options != first.shard.options {
            return Err(differs("how the input was read"));
        }
    }
    Ok(())
}

pub fn run(ctx: &Context, args: Args) -> anyhow::Result<()> {
    let (runs, unit) = read_shards(&args.run_dirs)?;
    let inputs: Vec<&Path> = runs.iter().map(|r| r.dir.as_path()).collect();
    let dir = shimmer::io::prepare_out_dir(&args.out, &inputs)?;
    check_same_job(&runs)?;
    match unit {
        ShardUnit::Cases => crate::batch::merge(ctx, &runs, &dir),
        ShardUnit::Frames => merge_frames(ctx, &runs, &dir, &args),
    }
}

/// The frame of the input that a record's crop and scale give, for the report's overview.
fn first_frame(record: &RunRecord, shard: &ShardRecord) -> Option<shimmer::core::Image> {
    let input = record.inputs.first()?;
    let crop = match shard.options.get("crop")? {
        serde_json::Value::Null => None,
        c => {
            let n = |k: &str| c.get(k)?.as_u64().map(|v| v as usize);
            Some(Crop {
                x: n("x")?,
                y: n("y")?,
                w: n("w")?,
                h: n("h")?,
            })
        }
    };
    let scale = shard.options.get("scale")?.as_f64()?;
    let read = ReadOptions {
        frames: FrameRange { start: 0, end: Some(1) },
        crop,
        scale,
    };
    Sequence::open(&input.path, &read).ok()?.frame(0).ok()
}

fn merge_frames(ctx: &Context, runs: &[ShardRun], dir: &Path, args: &Args) -> anyhow::Result<()> {
    let mut shards = Vec::new();
    for r in runs {
        let range = crate::shard::range_of(&r.dir, &r.shard)?;
        let path = r.dir.join(crate::shard::UNFILTERED);
        let text = std::fs::read_to_string(&path).map_err(|e| bad_input(format!("{}: {e}", path.display())))?;
        let tracks: Vec<Track> = serde_json::from_str(&text)
            .map_err(|e| bad_input(format!("{}: not a shard's tracks: {e}", path.display())))?;
        shards.push(ShardTracks { range, tracks });
    }
    let first = &runs[0].record;
    let cfg: PipelineConfig = serde_json::from_value(first.parameters.clone())
        .map_err(|e| bad_input(format!("{}: run.json: parameters: {e}", runs[0].dir.display())))?;
    let params = MergeParams {
        min_iou: args.min_iou,
        confirm_hits: cfg.track.min_hits,
    };
    let t = Instant::now();
    let merged = merge_shards(&shards, &params, &cfg.filter, &cfg.track)?;
    let merge_seconds = t.elapsed().as_secs_f64();
    let total = shards[0].range.total;

    // Detections and outlier fields: each frame's from the shard that owns it.
    let mut detections: Vec<MotRow> = Vec::new();
    let mut outliers: Vec<usize> = Vec::new();
    for &pos in &merged.order {
        let (r, s) = (&runs[pos], &shards[pos]);
        let rows = read_mot(&r.dir.join("detections.txt"))?.rows;
        detections.extend(rows.into_iter().filter(|row| s.range.owns(row.frame)));
        let local: Vec<usize> = r
            .record
            .results
            .get("outliers")
            .and_then(|v| serde_json::from_value(v.clone()).ok())
            .unwrap_or_default();
        outliers.extend(
            local
                .into_iter()
                .map(|f| f + s.range.offset())
                .filter(|&f| s.range.owns(f)),
        );
    }

    let pred = track_rows(&merged.tracks);
    write_mot(&dir.join("tracks.txt"), &MotFile::new(pred.clone()))?;
    write_mot(&dir.join("detections.txt"), &MotFile::new(detections.clone()))?;
    write_bytes_atomic(
        &dir.join("tracks.json"),
        crate::detect::tracks_json(&merged.tracks).as_bytes(),
    )?;

    let mut record = RunRecord::start(first.parameters.clone());
    record.inputs = first.inputs.iter().take(1).cloned().collect();
    record.versions = first.versions.clone();
    record.stages = vec![shimmer::io::run_record::StageTime {
        stage: "merge".into(),
        seconds: merge_seconds,
    }];
    let res = &mut record.results;
    res.insert("tracks".into(), merged.tracks.len().into());
    res.insert("detections".into(), detections.len().into());
    res.insert("outliers".into(), serde_json::to_value(&outliers)?);
    res.insert("seams".into(), serde_json::to_value(&merged.seams)?);
    res.insert("merge_params".into(), serde_json::to_value(&params)?);
    let shard_list: Vec<serde_json::Value> = merged
        .order
        .iter()
        .map(|&p| {
            let r = &runs[p];
            serde_json::json!({
                "dir": r.dir, "index": r.shard.index, "own": r.shard.own, "read": r.shard.read,
                "seconds": r.record.total_seconds,
            })
        })
        .collect();
    res.insert("shards".into(), shard_list.into());

    if let Some(gt_path) = &args.truth {
        let gt = crate::detect::read_truth(gt_path, total)?;
        // As `detect`: the last frame has no flow field, so scores cover the others.
        let gt_rows: Vec<MotRow> = gt.rows.iter().filter(|r| r.frame + 1 < total).cloned().collect();
        let eval = shimmer::metrics::evaluate(&gt_rows, &pred, &shimmer::metrics::MotParams::default())?;
        let mut text = serde_json::to_string_pretty(&crate::detect::eval_json(&eval)).expect("plain data");
        text.push('\n');
        write_bytes_atomic(&dir.join("metrics.json"), text.as_bytes())?;
        record.results.insert("metrics".into(), crate::detect::eval_json(&eval));
        let r = &eval.paper.rates;
        println!(
            "F1 {:.3}  PPV {:.3}  FDR {:.3}  FNR {:.3}  MOTA {:.3}  IDF1 {:.3}",
            r.f1, r.ppv, r.fdr, r.fnr, eval.mot.mota, eval.mot.idf1
        );
    }
    if let Some(single) = &args.compare {
        let single_record = RunRecord::read(&single.join("run.json"))?;
        if single_record.inputs.first().map(|i| &i.sha256) != first.inputs.first().map(|i| &i.sha256) {
            return Err(bad_input(format!(
                "{}: --compare: this run read another input than the shards",
                single.display()
            )));
        }
        let theirs = read_tracks_json(&single.join("tracks.json"))?;
        let seams: Vec<_> = merged.seams.iter().map(|s| s.shared.clone()).collect();
        let a = agreement(&merged.tracks, &theirs, &seams, params.min_iou);
        println!(
            "against {}: {} of {} merged and {} single-run track(s) paired ({} with the same id), {} frame(s) \
             differ; boxes within {:.2} px outside the seams ({} frames), {:.2} px at the seams ({} frames); \
             same tracks: {}",
            single.display(),
            a.paired,
            a.tracks_a,
            a.tracks_b,
            a.same_ids,
            a.frames_differ,
            a.max_box_diff_outside,
            a.frames_outside_seams,
            a.max_box_diff_at_seams,
            a.frames_at_seams,
            if a.same_tracks() { "yes" } else { "no" }
        );
        let mut v = serde_json::to_value(&a)?;
        v["against"] = serde_json::json!(single);
        v["same_tracks"] = a.same_tracks().into();
        record.results.insert("compare".into(), v);
    }
    if !args.no_report {
        let mut figures = Vec::new();
        match first_frame(first, &runs[0].shard) {
            Some(frame) => {
                std::fs::create_dir_all(dir.join("figures"))
                    .with_context(|| format!("{}: cannot create folder", dir.display()))?;
                crate::figures::save_png(
                    &dir.join("figures/tracks.png"),
                    &crate::figures::tracks_overview(&frame, &merged.tracks),
                )?;
                figures.push(shimmer::viz::report::Figure {
                    path: "figures/tracks.png".into(),
                    caption: "Every merged track: its whole path and its last box, over the first frame".into(),
                });
            }
            None => ctx.say("merge: the input cannot be read from here; the report has no tracks figure"),
        }
        record.write(&dir.join("run.json"))?;
        let title = format!("merged: {} shards", runs.len());
        crate::report::write_report(dir, &title, &figures)?;
    }
    record.finish(&dir.join("run.json"), Some(total))?;
    let joined: usize = merged.seams.iter().map(|s| s.joined).sum();
    println!(
        "{} track(s), {} detection(s) in {} frame(s) from {} shard(s); {} track(s) joined across {} seam(s) in {:.3} s",
        merged.tracks.len(),
        detections.len(),
        total,
        runs.len(),
        joined,
        merged.seams.len(),
        merge_seconds
    );
    println!("results in {}", dir.display());
    Ok(())
}
