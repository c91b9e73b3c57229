//! `shimmer detect`: the whole pipeline on a clip: tracks, detections, figures and a report.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context as _;
use serde::Serialize;
use shimmer::core::{FlowVolume, Image, Track};
use shimmer::io::mot::{detection_rows, read_mot, track_rows, write_mot, MotFile, MotRow};
use shimmer::io::run_record::{InputFingerprint, RunRecord, StageTime};
use shimmer::io::{flo::write_flo, write_bytes_atomic, Sequence};
use shimmer::pipeline::{Collect, FieldStages, Pipeline, PipelineConfig, PipelineOutput, Preset, StreamUpdate};

use crate::common::{bad_input, CameraArg, Context, InputArgs, OutArgs, TransformArg};
use crate::finals::{Kept, Latency};
use crate::live::LiveOutputs;
use crate::report;

pub const EXAMPLES: &str = "\
Examples:
  shimmer detect clip/ --out run/                      the paper's pipeline with its defaults
  shimmer detect clip.mp4 --out run/ --truth gt.txt    also score against ground truth
  shimmer detect clip/ --out run/ --transform none     detect on the compensated flow directly
  shimmer detect --print-config > my.toml              every parameter, as a file to edit
  shimmer detect clip/ --out run/ --config my.toml --save-stages
  shimmer detect clip.mp4 --out shards/1 --shard 1/4   the second of 4 frame ranges (then `shimmer merge`)
  shimmer detect clip.mp4 --out run/ --resume          continue a run that was stopped or killed";

/// `shimmer detect` options.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A folder of frames, a video file, or `-` for standard input (YUV4MPEG2 as
    /// `ffmpeg … -f yuv4mpegpipe -` writes it, or any format with `--input-format`).
    #[arg(required_unless_present = "print_config")]
    pub input: Option<PathBuf>,
    /// The format of standard input for ffmpeg to read (`-f` of ffmpeg: mpegts, h264,
    /// matroska, … or `auto`); without it, standard input must be YUV4MPEG2.
    #[arg(long, value_name = "FMT")]
    pub input_format: Option<String>,
    /// Folder to write into (created if missing; never an input folder).
    #[arg(long, short, value_name = "DIR", required_unless_present = "print_config")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub read: InputArgs,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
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
    /// id of the reported track whose grown region covers the pixel). Needs the clip in one
    /// window (`--window`).
    #[arg(long)]
    pub masks: bool,
    /// Also write one JSON line per frame as it becomes final (frame, time, detections,
    /// tracks with id, box, velocity, score) to FILE, or to standard output with `-`.
    #[arg(long, value_name = "FILE|-")]
    pub jsonl: Option<PathBuf>,
    /// Run the I-th (0-based) of N consecutive frame ranges of the input, e.g. `--shard
    /// $SLURM_ARRAY_TASK_ID/8` in a job array: outputs use the whole input's frame numbers,
    /// `shimmer merge` joins the shards, and a shard whose folder holds its finished output
    /// skips its work.
    #[arg(long, value_name = "I/N", conflicts_with_all = ["frames", "masks", "save_stages"])]
    pub shard: Option<shimmer::pipeline::ShardSpec>,
    /// Frames a shard reads beyond its own on each side (warm-up and association across the
    /// seam; docs/cluster.md says how the default was measured).
    #[arg(long, value_name = "K", default_value_t = crate::shard::DEFAULT_OVERLAP, requires = "shard")]
    pub shard_overlap: usize,
    /// Continue the unfinished run in --out from its last checkpoint (one is written after
    /// each window): same input and parameters required; a finished run is left as it is.
    #[arg(long, conflicts_with_all = ["shard", "print_config"])]
    pub resume: bool,
    /// Run even when the memory the run needs (estimated from the frame size and the window)
    /// exceeds what is available (MemAvailable, the cgroup's limit, SHIMMER_MEMORY_LIMIT).
    #[arg(long)]
    pub no_memory_check: bool,
}

/// The configuration at `path` (the defaults without one) and its validated pipeline: what
/// `eval` and `batch` run every case of a manifest with.
pub fn pipeline_from(path: Option<&Path>) -> anyhow::Result<(PipelineConfig, Pipeline)> {
    let cfg = match path {
        Some(p) => read_config(p)?,
        None => PipelineConfig::default(),
    };
    let pipeline = Pipeline::new(cfg.clone()).map_err(|e| bad_input(format!("configuration: {e}")))?;
    Ok((cfg, pipeline))
}

/// Reads a TOML configuration file; unknown keys and bad values are bad input naming the file.
/// A top-level `preset = "realtime"` key starts it from that preset.
pub fn read_config(path: &Path) -> anyhow::Result<PipelineConfig> {
    read_config_over(path, None)
}

/// [`read_config`] starting from `preset` (`--preset`, which overrides the file's own
/// `preset` key); without either, the defaults. The file's keys override the preset's.
pub fn read_config_over(path: &Path, preset: Option<Preset>) -> anyhow::Result<PipelineConfig> {
    let text = std::fs::read_to_string(path).map_err(|e| bad_input(format!("{}: {e}", path.display())))?;
    let bad =
        |e: &dyn std::fmt::Display| bad_input(format!("{}: {}", path.display(), e.to_string().replace('\n', " ")));
    let table: toml::Table = toml::from_str(&text).map_err(|e| bad(&e))?;
    if preset.is_none() && !table.contains_key("preset") {
        // No preset: parsed from the text, so that errors give their line.
        return toml::from_str(&text).map_err(|e| bad(&e));
    }
    let file = serde_json::to_value(table).map_err(|e| bad(&e))?;
    PipelineConfig::with_preset(file, preset).map_err(|e| bad(&e))
}

/// The flags that choose the pipeline's parameters: `detect`'s, which `watch` shares so
/// that both run the same pipeline on the same flags.
#[derive(clap::Args, Debug, Clone)]
pub struct PipelineArgs {
    /// Start from this preset: `realtime` is DIS, the causal decomposition and detection 2
    /// fields behind the newest (over 30 frames per second at 512² on 2 cores, less
    /// accurate than the default; docs/choices.md, "The real-time preset").
    /// The config file and the other flags override it; it overrides the file's `preset`.
    #[arg(long, value_enum)]
    pub preset: Option<PresetArg>,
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
    /// Fields per temporal window of the decomposition (overrides `stream.window`; 0: the
    /// whole clip in one window, memory then grows with the clip).
    #[arg(long, value_name = "N")]
    pub window: Option<usize>,
    /// Fields shared by consecutive windows (overrides `stream.overlap`).
    #[arg(long, value_name = "N")]
    pub overlap: Option<usize>,
}

impl PipelineArgs {
    /// The configuration from `--config` and the flags that override it.
    pub fn config(&self) -> anyhow::Result<PipelineConfig> {
        let preset = self.preset.map(Preset::from);
        let mut cfg = match &self.config {
            Some(p) => read_config_over(p, preset)?,
            None => preset.unwrap_or_default().config(),
        };
        if let Some(f) = self.flow {
            cfg.flow.method = f.into();
        }
        if let Some(c) = self.camera {
            cfg.camera.model = c.into();
        }
        if let Some(t) = self.transform {
            cfg.decompose.transform = t.into();
        }
        if let Some(w) = self.window {
            cfg.stream.window = w;
        }
        if let Some(o) = self.overlap {
            cfg.stream.overlap = o;
        }
        Ok(cfg)
    }
}

/// `--preset`.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PresetArg {
    /// The paper's pipeline (TV-L1, 3-D curvelets in windows): the defaults.
    Default,
    /// DIS flow, the causal decomposition, detection a few fields behind: real time.
    Realtime,
}

impl From<PresetArg> for Preset {
    fn from(p: PresetArg) -> Self {
        match p {
            PresetArg::Default => Preset::Default,
            PresetArg::Realtime => Preset::Realtime,
        }
    }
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
///
/// Tracks and detections are written with `frame_offset` added to their frames (a shard's
/// frames in the whole input; 0 otherwise); scores are computed in `out`'s own frames, as the
/// truth is given.
pub fn write_results(
    dir: &Path,
    out: &PipelineOutput,
    save_stages: bool,
    truth: Option<&MotFile>,
    frame_offset: usize,
) -> anyhow::Result<Option<shimmer::metrics::Evaluation>> {
    let detections = shimmer::pipeline::offset_detections(&out.detections, frame_offset);
    write_mot(&dir.join("detections.txt"), &MotFile::new(detection_rows(&detections)))?;
    write_tracks_and_scores(dir, out, out.thresholds.len(), save_stages, truth, frame_offset)
}

/// [`write_results`] for a streamed run ([`detect_frames`]): `out` holds every track but
/// the detections of the report's sample only, so `detections.txt`, grown in its final
/// order, is finished from the file ([`crate::finals::finish_detections`]); `fields` is the
/// number of fields the run made final.
fn write_streamed_results(
    dir: &Path,
    out: &PipelineOutput,
    fields: usize,
    truth: Option<&MotFile>,
    frame_offset: usize,
) -> anyhow::Result<Option<shimmer::metrics::Evaluation>> {
    crate::finals::finish_detections(dir, frame_offset)?;
    write_tracks_and_scores(dir, out, fields, false, truth, frame_offset)
}

/// Tracks, `tracks.json`, optionally the stages, and the scores over the first `fields`
/// fields when truth is given.
fn write_tracks_and_scores(
    dir: &Path,
    out: &PipelineOutput,
    fields: usize,
    save_stages: bool,
    truth: Option<&MotFile>,
    frame_offset: usize,
) -> anyhow::Result<Option<shimmer::metrics::Evaluation>> {
    let pred = track_rows(&out.tracks);
    let tracks = shimmer::pipeline::offset_tracks(&out.tracks, frame_offset);
    write_mot(&dir.join("tracks.txt"), &MotFile::new(track_rows(&tracks)))?;
    write_bytes_atomic(&dir.join("tracks.json"), tracks_json(&tracks).as_bytes())?;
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
    /// Added to the frames of the written tracks and detections (a shard's first frame in
    /// the whole input; 0 otherwise).
    pub frame_offset: usize,
    /// A shard's motion check, deferred by its pipeline (`crate::shard::defer_motion_check`).
    pub shard_filter: Option<(&'a shimmer::track::FilterParams, &'a shimmer::track::TrackerParams)>,
    /// The JSON-lines feed (`-`: standard output).
    pub jsonl: Option<&'a Path>,
    /// Write a checkpoint after each window, for `--resume`, with this identity of the
    /// run's work ([`crate::resume::identity`]); `None`: no checkpoints.
    pub checkpoints: Option<&'a str>,
    /// The unfinished run to continue (its checkpoint's frame is the first of `Frames`).
    pub resume: Option<&'a crate::resume::Resume>,
    /// Told of every update once it is written (`shimmer watch --out`).
    pub observer: Option<&'a dyn Observer>,
}

/// Follows a detection run from outside ([`Outputs::observer`]).
pub trait Observer {
    /// `update` was written; `frames_in` frames have been read.
    fn update(&self, update: &StreamUpdate, frames_in: usize);
}

/// The frames a detection run reads, as they come.
pub struct Frames<'a> {
    /// The frames, read lazily.
    pub frames: FrameIter<'a>,
    /// How many there are, when known (a file; not a pipe).
    pub total: Option<usize>,
    /// Their `(height, width)`.
    pub dim: (usize, usize),
    /// Frames per second (a video), for the feed's times.
    pub fps: Option<f64>,
    /// The frames again from the first, when a resumed run's report needs them.
    pub again: Option<Box<dyn Fn() -> FrameIter<'a> + 'a>>,
}

/// Frames read lazily.
pub type FrameIter<'a> = Box<dyn Iterator<Item = anyhow::Result<Image>> + 'a>;

/// What a detection run found.
pub struct Summary {
    /// Tracks reported.
    pub tracks: usize,
    /// Detections.
    pub detections: usize,
    /// Frames read.
    pub frames: usize,
    /// Whether Ctrl+C stopped it before the input's end.
    pub interrupted: bool,
}

/// Set by Ctrl+C (SIGINT or SIGTERM) during a detection run.
static STOP: AtomicBool = AtomicBool::new(false);

/// Makes Ctrl+C (SIGINT or SIGTERM) set the flag [`stop_requested`] reads, once per process
/// (a second handler cannot be installed; `watch` and `detect_frames` share this one).
pub fn catch_stop() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = ctrlc::set_handler(|| STOP.store(true, Ordering::SeqCst));
    });
}

/// Whether Ctrl+C was pressed since [`catch_stop`] (or the start of the last detection run).
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Everything `detect` does after opening its input, shared with `demo`: streams the frames
/// through the pipeline, writes the growing outputs as results become final (and `run.json`
/// with the frames done), then the final files, the figures and the report; returns what it
/// found and the scores.
///
/// The report and `--masks` need stage volumes: a clip that fits one window keeps them all,
/// as the whole-clip pipeline did; a longer one keeps those of its first window only (the
/// report then shows that window; `--masks` is refused before any work).
pub fn detect_frames(
    ctx: &Context,
    dir: &Path,
    input: Frames<'_>,
    pipeline: &Pipeline,
    truth: Option<&MotFile>,
    record: &mut RunRecord,
    outputs: &Outputs,
) -> anyhow::Result<(Summary, Option<shimmer::metrics::Evaluation>)> {
    let cfg = pipeline.config();
    let window = cfg.stream.window_for(input.total.map(|n| n.saturating_sub(1)));
    let fits = match (window, input.total) {
        (Some(w), Some(n)) => w + 1 >= n,
        _ => false,
    };
    // Stage fields kept for the figures and masks: all of a clip in one window (masks need
    // it), else the first window's, up to the report's budget (crate::memory).
    let sample = if outputs.masks {
        window.unwrap_or(usize::MAX)
    } else if outputs.report {
        crate::memory::report_sample(window, input.dim)
    } else {
        0
    };
    let run_json = dir.join("run.json");
    let resume = outputs.resume;
    // A resumed run makes its report's stage data again from the first frames, after its
    // own work (`sample_again`): its stream keeps none.
    let keep_below = if resume.is_some() { 0 } else { sample };
    let collect = Collect {
        stages: keep_below > 0 || outputs.save_stages,
        // Every field's stages are written with --save-stages; else only the report's keeps.
        stages_before: (!outputs.save_stages).then_some(keep_below),
    };
    // The results the end needs, bounded (crate::finals): the sample fields' whole results.
    let mut kept = Kept::new(sample, keep_below);
    let (mut live, mut stream, first) = match resume {
        None => (
            LiveOutputs::create(dir, outputs.jsonl, input.fps)?,
            pipeline.stream(0, collect)?,
            0,
        ),
        Some(r) => {
            let path = dir.join(crate::resume::CHECKPOINT);
            let checkpoint = r
                .take_checkpoint()
                .ok_or_else(|| anyhow::anyhow!("{}: the checkpoint was used already", path.display()))?;
            let stream = pipeline
                .resume(&checkpoint, collect)
                .map_err(|e| bad_input(format!("{}: {e}", path.display())))?;
            drop(checkpoint);
            for u in &r.replayed {
                kept.add(u.clone());
            }
            record.results.insert("resumed_from_frame".into(), r.frame.into());
            (
                LiveOutputs::resume(dir, outputs.jsonl, input.fps, &r.replayed)?,
                stream,
                r.frame,
            )
        }
    };
    let mut journal = match outputs.checkpoints {
        Some(_) => Some(crate::resume::Journal::open(dir, resume.map(|r| r.journal_bytes))?),
        None => None,
    };
    let mut checkpoint_seconds = 0.0;
    let mut windows_saved = stream.windows();
    let mut sample_frames: Vec<Image> = Vec::new();
    catch_stop();
    STOP.store(false, Ordering::SeqCst);
    let bar = ctx.progress();
    bar.0.set_style(
        indicatif::ProgressStyle::with_template(if input.total.is_some() {
            "{msg:>8} [{bar:30}] {pos}/{len} frames, {per_sec}, eta {eta}"
        } else {
            "{msg:>8} {pos} frames, {per_sec}, {elapsed_precise}"
        })
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.0.set_length(input.total.unwrap_or(0) as u64);
    bar.0.set_position(first as u64);
    bar.0.set_message("detect");
    let mut read_seconds = 0.0;
    let mut frames_in = first;
    let mut interrupted = false;
    let mut handle = |u: StreamUpdate,
                      kept: &mut Kept,
                      record: &mut RunRecord,
                      journal: &mut Option<crate::resume::Journal>,
                      done: usize|
     -> anyhow::Result<()> {
        live.write(&u)?;
        if let Some(o) = outputs.observer {
            o.update(&u, done);
        }
        if let Some(j) = journal.as_mut() {
            j.append(&u)?;
        }
        if outputs.save_stages {
            write_stages(dir, &u.stages)?;
        }
        let has_fields = !u.fields.is_empty();
        kept.add(u);
        if has_fields {
            record.frames_done = Some(done);
            record.write(&run_json)?;
        }
        Ok(())
    };
    let mut frames = input.frames;
    // When each frame was read, until its field's detections are written (latency).
    let mut arrivals: std::collections::VecDeque<(usize, std::time::Instant)> = Default::default();
    let mut latency = Latency::default();
    loop {
        if STOP.load(Ordering::SeqCst) {
            interrupted = true;
            break;
        }
        let t = std::time::Instant::now();
        let Some(frame) = frames.next() else { break };
        let frame = frame?;
        read_seconds += t.elapsed().as_secs_f64();
        if frames_in <= keep_below && keep_below > 0 {
            sample_frames.push(frame.clone());
        }
        arrivals.push_back((frames_in, std::time::Instant::now()));
        frames_in += 1;
        let u = stream.push_frame(frame)?;
        let finals: Vec<usize> = u.fields.iter().map(|f| f.frame).collect();
        handle(u, &mut kept, record, &mut journal, frames_in)?;
        latency.written(&finals, &mut arrivals, frames_in);
        if let (Some(id), true) = (outputs.checkpoints, stream.windows() > windows_saved) {
            // After the window's results are written: the checkpoint covers them.
            let t = std::time::Instant::now();
            let note = journal.as_ref().expect("opened with checkpoints").note(id);
            write_bytes_atomic(
                &dir.join(crate::resume::CHECKPOINT),
                stream.checkpoint(&note).as_bytes(),
            )?;
            checkpoint_seconds += t.elapsed().as_secs_f64();
            windows_saved = stream.windows();
        }
        bar.0.inc(1);
    }
    bar.0.finish_and_clear();
    let (last, timings) = stream.finish()?;
    handle(last, &mut kept, record, &mut journal, frames_in)?;
    // The growing files are closed before they are finished.
    drop(live);
    record.stages.push(StageTime {
        stage: "read".into(),
        seconds: read_seconds,
    });
    record.results.insert("latency".into(), latency.summary());
    if outputs.checkpoints.is_some() {
        record.stages.push(StageTime {
            stage: "checkpoint".into(),
            seconds: checkpoint_seconds,
        });
    }
    if let (Some(again), true) = (input.again.as_ref().filter(|_| resume.is_some()), sample > 0) {
        let (stages, frames) = record.time("report_stages", || sample_again(pipeline, again(), sample))?;
        kept.add_stages(stages);
        sample_frames = frames;
    }
    for (stage, seconds) in &timings {
        record.stages.push(StageTime {
            stage: stage.clone(),
            seconds: *seconds,
        });
    }
    let (fields, detections) = (kept.fields(), kept.detections());
    let mut out = kept.output(timings);
    if let Some((filter, tracker)) = outputs.shard_filter {
        record.time("shard_filter", || {
            crate::shard::defer_motion_check(dir, &mut out, fields, filter, tracker, outputs.frame_offset)
        })?;
    }
    let eval = record.time("write", || {
        write_streamed_results(dir, &out, fields, truth, outputs.frame_offset)
    })?;
    if outputs.masks {
        if !fits {
            // Refused before the run by `detect`; `demo` always fits.
            return Err(bad_input("--masks needs the whole clip in one window (raise --window)"));
        }
        record.time("masks", || write_masks(&dir.join("masks"), &out, &cfg.detect))?;
    }
    record.results.insert("tracks".into(), out.tracks.len().into());
    record.results.insert("detections".into(), detections.into());
    record
        .results
        .insert("outliers".into(), serde_json::to_value(&out.outliers)?);
    if let Some(e) = &eval {
        record.results.insert("metrics".into(), eval_json(e));
    }
    record.frames_done = Some(frames_in);
    if outputs.report && !out.volumes.flow.is_empty() {
        let rows: Option<&[MotRow]> = truth.map(|t| t.rows.as_slice());
        let figures = record.time("figures", || {
            crate::figures::write_figures(dir, &sample_frames, &out, rows)
        })?;
        record.write(&run_json)?;
        report::write_report(dir, outputs.title, &figures)?;
    }
    if interrupted {
        // Complete files for the frames read, but not the whole input: not finished.
        record.results.insert("stopped_at_frame".into(), frames_in.into());
        record.write(&run_json)?;
    } else {
        // The last write: the record marked finished, after every output.
        record.finish(&run_json, Some(frames_in))?;
        if outputs.checkpoints.is_some() {
            crate::resume::remove(dir)?;
        }
    }
    Ok((
        Summary {
            tracks: out.tracks.len(),
            detections,
            frames: frames_in,
            interrupted,
        },
        eval,
    ))
}

/// The stage data of the first `sample` fields as a fresh run keeps them for its report, and
/// the frames up to field `sample` (a resumed run's report: this runs the stream again over
/// its first windows, and stops once those fields are final).
fn sample_again(
    pipeline: &Pipeline,
    mut frames: FrameIter<'_>,
    sample: usize,
) -> anyhow::Result<(Vec<FieldStages>, Vec<Image>)> {
    let mut stream = pipeline.stream(
        0,
        Collect {
            stages: true,
            stages_before: Some(sample),
        },
    )?;
    let (mut stages, mut images) = (Vec::new(), Vec::new());
    while stages.len() < sample {
        let u = match frames.next() {
            Some(f) => {
                let f = f?;
                if images.len() <= sample {
                    images.push(f.clone());
                }
                stream.push_frame(f)?
            }
            None => {
                let (u, _) = stream.finish()?;
                stages.extend(u.stages.into_iter().filter(|s| s.frame < sample));
                break;
            }
        };
        stages.extend(u.stages.into_iter().filter(|s| s.frame < sample));
    }
    Ok((stages, images))
}

/// Writes the stage fields of one update under `dir/stages/STAGE/NNNNNN.flo`.
fn write_stages(dir: &Path, stages: &[FieldStages]) -> anyhow::Result<()> {
    for s in stages {
        let mut parts: Vec<(&str, &ndarray::Array2<shimmer::core::Complex>)> = vec![
            ("flow", &s.flow),
            ("camera", &s.camera),
            ("compensated", &s.compensated),
        ];
        if let Some((c, t)) = &s.parts {
            parts.push(("cartoon", c));
            parts.push(("texture", t));
        }
        for (name, plane) in parts {
            let sub = dir.join("stages").join(name);
            std::fs::create_dir_all(&sub).with_context(|| format!("{}: cannot create folder", sub.display()))?;
            let field = FlowVolume::from_complex(plane.clone().insert_axis(ndarray::Axis(0))).field(0);
            write_flo(&sub.join(format!("{:06}.flo", s.frame + 1)), &field)?;
        }
    }
    Ok(())
}

pub fn run(ctx: &Context, args: Args) -> anyhow::Result<()> {
    let cfg = args.pipeline.config()?;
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
    // --shard: the shard's frames of the whole input and its configuration (crate::shard).
    let shard = args
        .shard
        .map(|spec| crate::shard::DetectShard::plan(&input, &args.read, spec, args.shard_overlap, &cfg))
        .transpose()?;
    let cfg = shard.as_ref().map_or(cfg, |s| s.config.clone());
    let pipeline = Pipeline::new(shard.as_ref().map_or(cfg.clone(), |s| s.pipeline_config()))
        .map_err(|e| bad_input(format!("configuration: {e}")))?;
    if input == Path::new("-") {
        if args.resume {
            return Err(bad_input(
                "--resume needs a file or folder: a pipe cannot be read again from a frame",
            ));
        }
        if shard.is_some() {
            return Err(bad_input(
                "--shard needs a file or folder: a pipe's frames cannot be shared out",
            ));
        }
        return run_stdin(ctx, &args, &cfg, &pipeline, out_args);
    }
    let seq: Sequence = match &shard {
        Some(s) => s.open()?,
        None => args.read.open(&input)?,
    };
    seq.require_frames(shimmer::pipeline::MIN_FRAMES)?;
    // The default windows fitted to the frame size (crate::memory; not for a shard, whose
    // windows are the whole input's).
    let (cfg, pipeline) = match shard.is_none() && !windows_set(&args)? {
        true => fitted(ctx, &cfg, Some(seq.len()), seq.dim(), !args.no_report)?.unwrap_or((cfg, pipeline)),
        false => (cfg, pipeline),
    };
    // Every stage's plan for this clip's shape, before any frame is read.
    pipeline
        .check(seq.len(), seq.dim())
        .map_err(|e| bad_input(format!("{}: {e}", input.display())))?;
    if !args.no_memory_check {
        check_memory(&pipeline, &input, seq.len(), seq.dim())?;
    }
    if args.masks && !cfg.decompose.is_causal() && cfg.stream.window_for(Some(seq.len() - 1)) != Some(seq.len() - 1) {
        return Err(bad_input(format!(
            "{}: --masks needs the whole clip in one window, but its {} fields exceed --window {} (raise it, or 0 for \
             the whole clip)",
            input.display(),
            seq.len() - 1,
            cfg.stream.window
        )));
    }
    let truth = match (&shard, args.truth.as_deref()) {
        (Some(s), Some(p)) => Some(s.read_truth(p)?),
        (None, Some(p)) => Some(read_truth(p, seq.len())?),
        (_, None) => None,
    };
    let dir = out_args.prepare(&[&input])?;

    let mut record = RunRecord::start(serde_json::to_value(&cfg)?);
    match &shard {
        Some(s) => {
            if s.prepare_record(ctx, &mut record, &dir, args.truth.as_deref())? {
                return Ok(());
            }
        }
        None => record.inputs.push(fingerprint(&seq)?),
    }
    let identity = crate::resume::identity(&record, &format!("{:?}", args.read.read_options()));
    let resume = match args.resume {
        false => None,
        true => match crate::resume::plan(&dir, &record, &identity)? {
            crate::resume::Plan::Finished => {
                summary_line(
                    args.jsonl.as_deref() == Some(Path::new("-")),
                    format!(
                        "{} already holds the finished run of this input and these parameters: nothing to do",
                        dir.display()
                    ),
                );
                return Ok(());
            }
            crate::resume::Plan::Continue(r) => Some(r),
        },
    };
    let first = resume.as_ref().map_or(0, |r| r.frame);
    if first >= seq.len() {
        return Err(bad_input(format!(
            "{}: the checkpoint resumes at frame {first}, but {} has {} frame(s)",
            dir.join(crate::resume::CHECKPOINT).display(),
            input.display(),
            seq.len()
        )));
    }
    if shimmer::io::ffmpeg_available() {
        record.versions.insert("ffmpeg".into(), ffmpeg_version());
    }
    match first {
        0 => ctx.say(format!("reading {} frame(s) of {}", seq.len(), input.display())),
        k => ctx.say(format!(
            "resuming at frame {} of {} in {}",
            k + 1,
            seq.len(),
            input.display()
        )),
    }
    let title = input
        .file_name()
        .map_or("run".into(), |n| n.to_string_lossy().into_owned());
    let fps = seq.info().fps;
    let (summary, eval) = detect_frames(
        ctx,
        &dir,
        Frames {
            frames: Box::new(seq.frames_from(first).map(|f| f.map_err(anyhow::Error::from))),
            total: Some(seq.len()),
            dim: seq.dim(),
            fps,
            again: Some(Box::new(|| -> FrameIter<'_> {
                Box::new(seq.frames().map(|f| f.map_err(anyhow::Error::from)))
            })),
        },
        &pipeline,
        truth.as_ref(),
        &mut record,
        &Outputs {
            save_stages: args.save_stages,
            report: !args.no_report,
            masks: args.masks,
            title: &title,
            frame_offset: shard.as_ref().map_or(0, |s| s.range.offset()),
            shard_filter: shard.as_ref().map(|s| (&s.config.filter, &s.config.track)),
            jsonl: args.jsonl.as_deref(),
            // A causal run has no windows, so no checkpoint to write (and none to resume from).
            checkpoints: (shard.is_none() && !cfg.decompose.is_causal()).then_some(identity.as_str()),
            resume: resume.as_ref(),
            observer: None,
        },
    )?;
    finish_run(
        &summary,
        eval.as_ref(),
        &dir,
        args.jsonl.as_deref() == Some(Path::new("-")),
    );
    Ok(())
}

/// `detect -`: frames from standard input, of unknown number.
fn run_stdin(
    ctx: &Context,
    args: &Args,
    cfg: &PipelineConfig,
    pipeline: &Pipeline,
    out_args: OutArgs,
) -> anyhow::Result<()> {
    let name = shimmer::io::pipe::STDIN_NAME;
    if args.masks {
        return Err(bad_input(format!(
            "{name}: --masks needs the whole clip in one window, and a pipe's length is not known"
        )));
    }
    let frames = shimmer::io::PipeFrames::stdin(args.input_format.as_deref(), &args.read.read_options())?;
    let dim = frames.dim();
    let fit = match windows_set(args)? {
        false => fitted(ctx, cfg, None, dim, !args.no_report)?,
        true => None,
    };
    let (cfg, pipeline) = match &fit {
        Some((c, p)) => (c, p),
        None => (cfg, pipeline),
    };
    // Every stage's plan for one window of this size (a pipe's length is not known).
    let window = if cfg.stream.window == 0 { 64 } else { cfg.stream.window };
    pipeline
        .check(window + 1, dim)
        .map_err(|e| bad_input(format!("{name}: {e}")))?;
    let truth = args.truth.as_deref().map(|p| read_truth(p, usize::MAX)).transpose()?;
    let dir = out_args.prepare(&[])?;
    let mut record = RunRecord::start(serde_json::to_value(cfg)?);
    record.results.insert("input".into(), name.into());
    if shimmer::io::ffmpeg_available() {
        record.versions.insert("ffmpeg".into(), ffmpeg_version());
    }
    ctx.say(format!("reading frames of {}×{} from standard input", dim.1, dim.0));
    let (summary, eval) = detect_frames(
        ctx,
        &dir,
        Frames {
            frames: Box::new(frames.map(|f| f.map_err(anyhow::Error::from))),
            total: None,
            dim,
            fps: None,
            again: None,
        },
        pipeline,
        truth.as_ref(),
        &mut record,
        &Outputs {
            save_stages: args.save_stages,
            report: !args.no_report,
            masks: false,
            title: "standard input",
            jsonl: args.jsonl.as_deref(),
            frame_offset: 0,
            shard_filter: None,
            checkpoints: None,
            resume: None,
            observer: None,
        },
    )?;
    finish_run(
        &summary,
        eval.as_ref(),
        &dir,
        args.jsonl.as_deref() == Some(Path::new("-")),
    );
    Ok(())
}

/// What `detect` prints at the end (and its exit code after Ctrl+C): on standard output, or
/// on standard error when standard output carries the JSON lines (`--jsonl -`), so that it
/// holds JSON only.
fn finish_run(summary: &Summary, eval: Option<&shimmer::metrics::Evaluation>, dir: &Path, jsonl_on_stdout: bool) {
    let line = |s: String| summary_line(jsonl_on_stdout, s);
    line(format!(
        "{} track(s), {} detection(s) in {} frame(s)",
        summary.tracks, summary.detections, summary.frames
    ));
    if let Some(e) = eval {
        let r = &e.paper.rates;
        line(format!(
            "F1 {:.3}  PPV {:.3}  FDR {:.3}  FNR {:.3}  ACC {:.3}  MOTA {:.3}  IDF1 {:.3}",
            r.f1, r.ppv, r.fdr, r.fnr, r.acc, e.mot.mota, e.mot.idf1
        ));
    }
    line(format!("results in {}", dir.display()));
    if summary.interrupted {
        eprintln!(
            "stopped by Ctrl+C after {} frame(s): the files in {} are complete for those frames",
            summary.frames,
            dir.display()
        );
        std::process::exit(130);
    }
}

/// A line of the run's summary: on standard output, or on standard error when standard
/// output carries the JSON lines (`--jsonl -`).
fn summary_line(jsonl_on_stdout: bool, line: String) {
    if jsonl_on_stdout {
        eprintln!("{line}");
    } else {
        println!("{line}");
    }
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

/// Whether `--window`, `--overlap` or the configuration file set the windows.
fn windows_set(args: &Args) -> anyhow::Result<bool> {
    args.pipeline.windows_set()
}

impl PipelineArgs {
    /// Whether `--window`, `--overlap` or the configuration file set the windows.
    pub fn windows_set(&self) -> anyhow::Result<bool> {
        crate::memory::windows_set(self.window, self.overlap, self.config.as_deref())
    }
}

/// `cfg` and its pipeline, with the default windows fitted to frames of `dim` when no flag or
/// file set them ([`fitted`]), as `detect` runs an input that is not a shard.
pub fn fit_windows(
    ctx: &Context,
    args: &PipelineArgs,
    cfg: PipelineConfig,
    frames: Option<usize>,
    dim: (usize, usize),
    report: bool,
) -> anyhow::Result<(PipelineConfig, Pipeline)> {
    if !args.windows_set()? {
        if let Some(fit) = fitted(ctx, &cfg, frames, dim, report)? {
            return Ok(fit);
        }
    }
    let pipeline = Pipeline::new(cfg.clone()).map_err(|e| bad_input(format!("configuration: {e}")))?;
    Ok((cfg, pipeline))
}

/// The configuration with its default windows fitted to frames of `dim`
/// ([`crate::memory::fit_window`]) and its pipeline, when they had to shrink (said on the
/// terminal); `None` when the windows fit as they are.
fn fitted(
    ctx: &Context,
    cfg: &PipelineConfig,
    frames: Option<usize>,
    dim: (usize, usize),
    report: bool,
) -> anyhow::Result<Option<(PipelineConfig, Pipeline)>> {
    let budget = crate::memory::window_budget()?;
    let Some(fit) = crate::memory::fit_window(cfg, frames, dim, report, budget)? else {
        return Ok(None);
    };
    ctx.say(format!(
        "{}×{} frames: windows of {} fields (overlap {}) to stay within {:.2} GiB (SHIMMER_MEMORY_LIMIT); --window {} for the default's",
        dim.1,
        dim.0,
        fit.stream.window,
        fit.stream.overlap,
        budget as f64 / f64::from(1u32 << 30),
        cfg.stream.window
    ));
    let pipeline = Pipeline::new(fit.clone()).map_err(|e| bad_input(format!("configuration: {e}")))?;
    Ok(Some((fit, pipeline)))
}

/// Refuses, before any work, a run whose estimated peak memory
/// ([`Pipeline::memory_estimate`]) exceeds what is available
/// ([`crate::common::memory_available`]), with the estimate and the ways out in the message.
pub fn check_memory(pipeline: &Pipeline, input: &Path, frames: usize, (h, w): (usize, usize)) -> anyhow::Result<()> {
    let (Some(need), Some(have)) = (
        pipeline.memory_estimate(Some(frames), (h, w)),
        crate::common::memory_available()?,
    ) else {
        return Ok(());
    };
    if need <= have {
        return Ok(());
    }
    let gib = |b: u64| b as f64 / f64::from(1u32 << 30);
    let window = pipeline.config().stream.window;
    let held = match window {
        0 => format!("the whole clip ({} fields) in one window", frames - 1),
        w => format!("windows of {} fields", w.min(frames - 1)),
    };
    Err(bad_input(format!(
        "{}: {w}×{h} frames in {held} need about {:.2} GiB, but {:.2} GiB is available: use a smaller --window, \
         fewer pixels (--scale, --crop), or --no-memory-check to run anyway",
        input.display(),
        gib(need),
        gib(have)
    )))
}
