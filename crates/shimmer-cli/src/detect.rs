//! `shimmer detect`: the whole pipeline on a clip: tracks, detections, figures and a report.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use serde::Serialize;
use shimmer::core::{FlowVolume, Image, Track};
use shimmer::io::mot::{detection_rows, read_mot, track_rows, write_mot, MotFile, MotRow};
use shimmer::io::run_record::{InputFingerprint, RunRecord, StageTime};
use shimmer::io::{flo::write_flo, write_bytes_atomic, Sequence};
use shimmer::pipeline::{Pipeline, PipelineConfig, PipelineOutput};

use crate::common::{bad_input, CameraArg, Context, InputArgs, OutArgs, TransformArg};
use crate::report;

pub const EXAMPLES: &str = "\
Examples:
  shimmer detect clip/ --out run/                      the paper's pipeline with its defaults
  shimmer detect clip.mp4 --out run/ --truth gt.txt    also score against ground truth
  shimmer detect clip/ --out run/ --transform none     detect on the compensated flow directly
  shimmer detect --print-config > my.toml              every parameter, as a file to edit
  shimmer detect clip/ --out run/ --config my.toml --save-stages";

/// `shimmer detect` options.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A folder of frames or a video file.
    #[arg(required_unless_present = "print_config")]
    pub input: Option<PathBuf>,
    /// Folder to write into (created if missing; never an input folder).
    #[arg(long, short, value_name = "DIR", required_unless_present = "print_config")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub read: InputArgs,
    /// Optical-flow method (overrides the config file).
    #[arg(long, value_enum)]
    pub flow: Option<crate::flow::Method>,
    /// Camera-motion model (overrides the config file).
    #[arg(long, value_enum)]
    pub camera: Option<CameraArg>,
    /// Decomposition frame (overrides the config file).
    #[arg(long, value_enum)]
    pub transform: Option<TransformArg>,
    /// A TOML file with any of the parameters `--print-config` shows.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Print every parameter with its default, as a TOML file, and exit.
    #[arg(long)]
    pub print_config: bool,
    /// Also write the intermediate flows (flow, camera, compensated, cartoon, texture) as .flo.
    #[arg(long)]
    pub save_stages: bool,
    /// Ground truth (MOTChallenge) to score the tracks against.
    #[arg(long, value_name = "GT.txt")]
    pub truth: Option<PathBuf>,
    /// Skip the figures and report.html.
    #[arg(long)]
    pub no_report: bool,
    /// Also write masks/000001.png …: one label image per frame (0 background, otherwise the
    /// id of the reported track whose grown region covers the pixel).
    #[arg(long)]
    pub masks: bool,
}

/// Reads a TOML configuration file; unknown keys and bad values are bad input naming the file.
pub fn read_config(path: &Path) -> anyhow::Result<PipelineConfig> {
    let text = std::fs::read_to_string(path).map_err(|e| bad_input(format!("{}: {e}", path.display())))?;
    toml::from_str(&text).map_err(|e| bad_input(format!("{}: {}", path.display(), e.to_string().replace('\n', " "))))
}

/// The configuration from `--config` and the flags that override it.
fn config_of(args: &Args) -> anyhow::Result<PipelineConfig> {
    let mut cfg = match &args.config {
        Some(p) => read_config(p)?,
        None => PipelineConfig::default(),
    };
    if let Some(f) = args.flow {
        cfg.flow.method = f.into();
    }
    if let Some(c) = args.camera {
        cfg.camera.model = c.into();
    }
    if let Some(t) = args.transform {
        cfg.decompose.transform = t.into();
    }
    Ok(cfg)
}

/// Reads ground truth and checks that its frames lie inside the input's `frames` frames.
pub fn read_truth(path: &Path, frames: usize) -> anyhow::Result<MotFile> {
    let gt = read_mot(path)?;
    if let Some(last) = gt.last_frame() {
        if last >= frames {
            return Err(bad_input(format!(
                "{}: ground truth names frame {} but the input has {frames} frame(s) (1-based frames 1 to {frames}); \
                 check --frames",
                path.display(),
                last + 1
            )));
        }
    }
    Ok(gt)
}

#[derive(Serialize)]
struct TrackJson {
    id: u64,
    frames: Vec<usize>,
    boxes: Vec<[f64; 4]>,
    velocities: Vec<[f64; 2]>,
    matched: Vec<bool>,
}

/// `tracks.json`: per track, its 1-based frames, boxes `[left, top, width, height]` and
/// velocities `[vx, vy]` in px/frame.
pub fn tracks_json(tracks: &[Track]) -> String {
    let list: Vec<TrackJson> = tracks
        .iter()
        .map(|t| TrackJson {
            id: t.id,
            frames: t.states.iter().map(|s| s.frame + 1).collect(),
            boxes: t
                .states
                .iter()
                .map(|s| [s.bbox.left, s.bbox.top, s.bbox.width, s.bbox.height])
                .collect(),
            velocities: t.states.iter().map(|s| [s.velocity.0, s.velocity.1]).collect(),
            matched: t.states.iter().map(|s| s.matched).collect(),
        })
        .collect();
    let mut s = serde_json::to_string_pretty(&serde_json::json!({ "tracks": list })).expect("plain data");
    s.push('\n');
    s
}

fn write_volume(dir: &Path, vol: &FlowVolume) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create folder", dir.display()))?;
    for k in 0..vol.len() {
        write_flo(&dir.join(format!("{:06}.flo", k + 1)), &vol.field(k))?;
    }
    Ok(())
}

/// Writes a run's results into `dir`: tracks, detections, `tracks.json`, optionally the
/// stages, and the scores when truth is given (returned).
pub fn write_results(
    dir: &Path,
    out: &PipelineOutput,
    save_stages: bool,
    truth: Option<&MotFile>,
) -> anyhow::Result<Option<shimmer::metrics::Evaluation>> {
    let pred = track_rows(&out.tracks);
    write_mot(&dir.join("tracks.txt"), &MotFile::new(pred.clone()))?;
    write_mot(
        &dir.join("detections.txt"),
        &MotFile::new(detection_rows(&out.detections)),
    )?;
    write_bytes_atomic(&dir.join("tracks.json"), tracks_json(&out.tracks).as_bytes())?;
    if save_stages {
        let v = &out.volumes;
        write_volume(&dir.join("stages/flow"), &v.flow)?;
        write_volume(&dir.join("stages/camera"), &v.camera)?;
        write_volume(&dir.join("stages/compensated"), &v.compensated)?;
        if let (Some(c), Some(t)) = (&v.cartoon, &v.texture) {
            write_volume(&dir.join("stages/cartoon"), c)?;
            write_volume(&dir.join("stages/texture"), t)?;
        }
    }
    let Some(gt) = truth else { return Ok(None) };
    // Flow field k maps frame k to k + 1, so the last frame has no field and no detection:
    // scores cover the frames that have a flow field.
    let fields = out.volumes.flow.len();
    let gt_rows: Vec<MotRow> = gt.rows.iter().filter(|r| r.frame < fields).cloned().collect();
    let eval = shimmer::metrics::evaluate(&gt_rows, &pred, &shimmer::metrics::MotParams::default())?;
    let mut text = serde_json::to_string_pretty(&eval_json(&eval)).expect("plain data");
    text.push('\n');
    write_bytes_atomic(&dir.join("metrics.json"), text.as_bytes())?;
    Ok(Some(eval))
}

/// The scores as JSON: the paper's rates (pooled, per-frame mean, as its tables count) and
/// counts, and the MOT scores.
pub fn eval_json(e: &shimmer::metrics::Evaluation) -> serde_json::Value {
    serde_json::json!({
        "paper": {
            "rates": e.paper.rates,
            "counts": e.paper.pooled,
            "frame_mean": e.paper.frame_mean,
            "table_mean": e.paper.table_mean,
        },
        "mot": e.mot,
        "hota": e.hota,
    })
}

/// Writes `dir/000001.png …`: the reported tracks' regions, one label image per flow field
/// ([`shimmer::pipeline::track_masks`]); returns them.
pub fn write_masks(
    dir: &Path,
    out: &PipelineOutput,
    params: &shimmer::detect::DetectParams,
) -> anyhow::Result<Vec<ndarray::Array2<u32>>> {
    let masks = shimmer::pipeline::track_masks(out, params)?;
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create folder", dir.display()))?;
    for (k, m) in masks.iter().enumerate() {
        shimmer::io::write_label_png(&dir.join(format!("{:06}.png", k + 1)), m)?;
    }
    Ok(masks)
}

/// What a detection run writes besides its tracks.
pub struct Outputs<'a> {
    /// Also write the intermediate flows.
    pub save_stages: bool,
    /// Write figures and `report.html`.
    pub report: bool,
    /// Write `masks/`, the reported tracks' regions as label images.
    pub masks: bool,
    /// The report's title.
    pub title: &'a str,
}

/// Everything `detect` does after reading the frames, shared with `demo`: runs the pipeline,
/// writes results, figures and the report, and returns the output and scores.
pub fn detect_frames(
    ctx: &Context,
    dir: &Path,
    frames: &[Image],
    pipeline: &Pipeline,
    truth: Option<&MotFile>,
    record: &mut RunRecord,
    outputs: &Outputs,
) -> anyhow::Result<(PipelineOutput, Option<shimmer::metrics::Evaluation>)> {
    let Outputs {
        save_stages,
        report,
        masks,
        title,
    } = *outputs;
    let bar = ctx.progress();
    let out = pipeline.run(frames, &bar)?;
    bar.0.finish_and_clear();
    for (stage, seconds) in &out.timings {
        record.stages.push(StageTime {
            stage: stage.clone(),
            seconds: *seconds,
        });
    }
    let eval = record.time("write", || write_results(dir, &out, save_stages, truth))?;
    if masks {
        record.time("masks", || {
            write_masks(&dir.join("masks"), &out, &pipeline.config().detect)
        })?;
    }
    record.results.insert("tracks".into(), out.tracks.len().into());
    record.results.insert("detections".into(), out.detections.len().into());
    record
        .results
        .insert("outliers".into(), serde_json::to_value(&out.outliers)?);
    if let Some(e) = &eval {
        record.results.insert("metrics".into(), eval_json(e));
    }
    if report {
        let rows: Option<&[MotRow]> = truth.map(|t| t.rows.as_slice());
        let figures = record.time("figures", || crate::figures::write_figures(dir, frames, &out, rows))?;
        record.write(&dir.join("run.json"))?;
        report::write_report(dir, title, &figures)?;
    }
    record.write(&dir.join("run.json"))?;
    Ok((out, eval))
}

pub fn run(ctx: &Context, args: Args) -> anyhow::Result<()> {
    let cfg = config_of(&args)?;
    if args.print_config {
        print!(
            "{}",
            toml::to_string_pretty(&cfg).context("cannot format the configuration")?
        );
        return Ok(());
    }
    let input = args.input.clone().expect("clap requires INPUT without --print-config");
    let out_args = OutArgs {
        out: args.out.clone().expect("clap requires --out without --print-config"),
    };
    let pipeline = Pipeline::new(cfg.clone()).map_err(|e| bad_input(format!("configuration: {e}")))?;
    let seq: Sequence = args.read.open(&input)?;
    seq.require_frames(shimmer::pipeline::MIN_FRAMES)?;
    // Every stage's plan for this clip's shape, before any frame is read.
    pipeline
        .check(seq.len(), seq.dim())
        .map_err(|e| bad_input(format!("{}: {e}", input.display())))?;
    let truth = args.truth.as_deref().map(|p| read_truth(p, seq.len())).transpose()?;
    let dir = out_args.prepare(&[&input])?;

    let mut record = RunRecord::start(serde_json::to_value(&cfg)?);
    record.inputs.push(fingerprint(&seq)?);
    if shimmer::io::ffmpeg_available() {
        record.versions.insert("ffmpeg".into(), ffmpeg_version());
    }
    ctx.say(format!("reading {} frame(s) of {}", seq.len(), input.display()));
    let frames = record.time("read", || seq.read_all())?;
    let title = input
        .file_name()
        .map_or("run".into(), |n| n.to_string_lossy().into_owned());
    let (out, eval) = detect_frames(
        ctx,
        &dir,
        &frames,
        &pipeline,
        truth.as_ref(),
        &mut record,
        &Outputs {
            save_stages: args.save_stages,
            report: !args.no_report,
            masks: args.masks,
            title: &title,
        },
    )?;
    println!(
        "{} track(s), {} detection(s) in {} frame(s)",
        out.tracks.len(),
        out.detections.len(),
        frames.len()
    );
    if let Some(e) = eval {
        let r = &e.paper.rates;
        println!(
            "F1 {:.3}  PPV {:.3}  FDR {:.3}  FNR {:.3}  ACC {:.3}  MOTA {:.3}  IDF1 {:.3}",
            r.f1, r.ppv, r.fdr, r.fnr, r.acc, e.mot.mota, e.mot.idf1
        );
    }
    println!("results in {}", dir.display());
    Ok(())
}

/// The fingerprint of a sequence's files (the frames of a folder, or the video).
pub fn fingerprint(seq: &Sequence) -> anyhow::Result<InputFingerprint> {
    let files: Vec<PathBuf> = if seq.files().is_empty() {
        vec![seq.path().to_path_buf()]
    } else {
        seq.files().to_vec()
    };
    Ok(InputFingerprint::of_files(seq.path(), &files)?)
}

fn ffmpeg_version() -> String {
    std::process::Command::new("ffmpeg")
        .arg("-version")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .and_then(|s| {
            s.lines()
                .next()
                .map(|l| l.split_whitespace().nth(2).unwrap_or("").to_string())
        })
        .unwrap_or_default()
}
