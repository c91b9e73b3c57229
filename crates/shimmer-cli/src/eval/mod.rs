//! `shimmer eval`: the pipeline on every case of a manifest, scored, with a table per split.

mod camera_epe;
pub(crate) mod report;

use shimmer_cli::eval::manifest;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use ndarray::Array2;
use serde::{Deserialize, Serialize};
use shimmer::core::{FlowVolume, Image, NoProgress};
use shimmer::io::mot::{track_rows, write_mot, MotFile, MotRow};
use shimmer::io::{read_label_folder, write_bytes_atomic, Sequence};
use shimmer::metrics::{mask_scores, MaskScores, MotParams};
use shimmer::pipeline::{Pipeline, PipelineConfig, PipelineOutput};
use shimmer::simulate::{degrade, object_of_label, render_scene};

use crate::common::{bad_input, Context};
pub use manifest::{read_manifest, Case, Kind, Source, Split};

pub const EXAMPLES: &str = "\
Examples:
  shimmer eval eval/heldout.toml --out eval-out/              every case, tables per split
  shimmer eval eval/tune.toml --out t/ --config my.toml --reuse-flow
  shimmer eval eval/heldout.toml --out h/ --fail-below 0.8 --fail-case-below 0.5 --fail-boxes-above 0.05

A manifest lists cases; paths are relative to the manifest:
  [[case]]
  name = \"roundabout-turb-s1\"
  split = \"heldout\"                # or \"tune\": parameters are chosen on tune cases only
  kind = \"objects\"                 # scored against truth; \"still\": nothing moves (boxes per frame)
  input = \"clip/JPEGImages\"        # a folder of frames or a video
  masks = \"clip/Annotations\"       # label PNGs, one per frame (boxes of each label = truth
  truth = \"gt.txt\"                 #   when there is no MOTChallenge truth)
  degrade = { seed = 1 }           # any `simulate turbulence` option by its long name
  frames = \"0:60\"                  # also crop = \"X,Y,W,H\", scale = 0.5
  [[case]]
  name = \"field2-s101\"
  split = \"heldout\"
  kind = \"objects\"
  simulate = { preset = \"field2\", seed = 101, size = \"192\", frames = 48 }   # any `simulate scene` option

Writes eval.md, eval.json, eval.html and cases/NAME/ (tracks.txt, tracks.png, metrics.json).";

/// `shimmer eval` options.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The manifest (TOML, a list of [[case]]).
    pub manifest: PathBuf,
    /// Folder to write into (created if missing).
    #[arg(long, short, value_name = "DIR")]
    pub out: PathBuf,
    /// Pipeline parameters for every case (as `detect --config`).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Keep each case's optical flow in a cache keyed by the input's fingerprint, the case's
    /// source and the flow parameters, and reuse it when it is there.
    #[arg(long)]
    pub reuse_flow: bool,
    /// The flow cache's folder [default: OUT/flow-cache].
    #[arg(long, value_name = "DIR", requires = "reuse_flow")]
    pub flow_cache: Option<PathBuf>,
    /// Exit 1 when the mean F1 of a split's objects cases is below F1.
    #[arg(long, value_name = "F1")]
    pub fail_below: Option<f64>,
    /// Exit 1 when an objects case's F1 is below F1.
    #[arg(long, value_name = "F1")]
    pub fail_case_below: Option<f64>,
    /// Exit 1 when a still case reports more than B track boxes per frame.
    #[arg(long, value_name = "B")]
    pub fail_boxes_above: Option<f64>,
    /// Run only the cases whose name contains this text.
    #[arg(long, value_name = "TEXT")]
    pub only: Option<String>,
}

/// What one case measured (its `metrics.json`; `shimmer merge` reads it back for a batch).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CaseResult {
    pub name: String,
    pub split: Split,
    pub kind: Kind,
    /// Frames × height × width processed.
    pub shape: [usize; 3],
    /// Every score (objects cases) or the boxes per frame (still cases). A score without a
    /// value (PPV of a case that reported nothing: NaN) is written as JSON `null` and read
    /// back as NaN.
    #[serde(deserialize_with = "scores_with_nan")]
    pub scores: BTreeMap<String, f64>,
    pub tracks: usize,
    pub detections: usize,
    /// Wall seconds of the whole case (reading, simulation, pipeline, scoring).
    pub seconds: f64,
    /// Wall seconds per stage.
    pub stages: BTreeMap<String, f64>,
    /// Peak resident memory of the case (MiB), where the system tells it.
    pub peak_mib: Option<f64>,
    /// Whether the flow came from the cache.
    pub flow_cached: bool,
    pub source: serde_json::Value,
}

/// Reads [`CaseResult::scores`], `null` (how serde_json writes NaN) as NaN.
fn scores_with_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<BTreeMap<String, f64>, D::Error> {
    let raw: BTreeMap<String, Option<f64>> = Deserialize::deserialize(d)?;
    Ok(raw.into_iter().map(|(k, v)| (k, v.unwrap_or(f64::NAN))).collect())
}

/// A case's frames with its truth boxes and masks.
struct Loaded {
    frames: Vec<Image>,
    truth: Option<Vec<MotRow>>,
    masks: Option<Vec<Array2<u32>>>,
    /// The simulator's camera truth (simulated cases).
    camera: Option<camera_epe::CameraTruth>,
    /// What identifies the frames, for the flow cache.
    key: serde_json::Value,
}

/// Each label's box in each frame, as ground truth (id = label).
fn boxes_of_masks(masks: &[Array2<u32>]) -> Vec<MotRow> {
    let mut rows = Vec::new();
    for (k, m) in masks.iter().enumerate() {
        let mut boxes: BTreeMap<u32, (usize, usize, usize, usize)> = BTreeMap::new();
        for ((r, c), &l) in m.indexed_iter() {
            if l != 0 {
                let b = boxes.entry(l).or_insert((c, r, c, r));
                *b = (b.0.min(c), b.1.min(r), b.2.max(c), b.3.max(r));
            }
        }
        for (l, (c0, r0, c1, r1)) in boxes {
            rows.push(MotRow {
                frame: k,
                id: i64::from(l),
                bbox: shimmer::core::BBox::new(c0 as f64, r0 as f64, (c1 - c0 + 1) as f64, (r1 - r0 + 1) as f64),
                conf: 1.0,
                world: [-1.0; 3],
            });
        }
    }
    rows
}

fn load(case: &Case) -> anyhow::Result<Loaded> {
    // Errors keep their type (for the exit code); `run` names the case.
    match &case.source {
        Source::Simulate(params) => {
            let sim = render_scene(params, &NoProgress).map_err(crate::simulate::sim_error)?;
            let masks = sim
                .labels
                .iter()
                // Objects only: the near layer and dust are not objects.
                .map(|l| l.mapv(|v| object_of_label(v).map_or(0, |id| u32::try_from(id).unwrap_or(u32::MAX))))
                .collect();
            // The frames as `simulate scene` writes them (8-bit PNG), so that a case gives what
            // `simulate scene` + `detect` give on the written sequence.
            let frames = sim
                .frames
                .into_iter()
                .map(|f| f.mapv(|g| g.round().clamp(0.0, 255.0)))
                .collect();
            let camera = camera_epe::CameraTruth {
                near_depth: sim.params.near_layer.map_or(1.0, |n| n.depth_ratio),
                motions: sim.camera,
                labels: sim.labels,
            };
            Ok(Loaded {
                truth: Some(track_rows(&sim.tracks)),
                masks: Some(masks),
                camera: Some(camera),
                key: serde_json::to_value(params.as_ref())?,
                frames,
            })
        }
        Source::Input {
            path,
            read,
            truth,
            masks,
            degrade: deg,
        } => {
            let seq = Sequence::open(path, read)?;
            seq.require_frames(shimmer::pipeline::MIN_FRAMES)?;
            let masks = match masks {
                None => None,
                Some(m) => {
                    let labels = read_label_folder(m, read)?;
                    if labels.len() != seq.len() || labels.first().map(|l| l.dim()) != Some(seq.dim()) {
                        return Err(bad_input(format!(
                            "{}: {} mask(s) of {:?} for {} frame(s) of {:?}",
                            m.display(),
                            labels.len(),
                            labels.first().map(|l| l.dim()),
                            seq.len(),
                            seq.dim()
                        )));
                    }
                    Some(labels)
                }
            };
            let truth = match (truth, &masks) {
                (Some(t), _) => Some(crate::detect::read_truth(t, seq.len())?.rows),
                (None, Some(m)) => Some(boxes_of_masks(m)),
                (None, None) => None,
            };
            let fingerprint = crate::detect::fingerprint(&seq)?;
            let mut frames = seq.read_all()?;
            if let Some((params, seed)) = deg.as_deref() {
                frames = degrade(&frames, params, *seed, &NoProgress)
                    .map_err(crate::simulate::sim_error)?
                    .frames;
            }
            Ok(Loaded {
                frames,
                truth,
                masks,
                camera: None,
                key: serde_json::json!({
                    "sha256": fingerprint.sha256,
                    "read": read,
                    "degrade": deg.as_deref().map(|(p, s)| serde_json::json!({"params": p, "seed": s})),
                }),
            })
        }
    }
}

/// Resets the process's peak resident memory (Linux `clear_refs` 5); false where unsupported.
fn reset_peak_memory() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// The process's peak resident memory since the last reset, in MiB (Linux `VmHWM`).
fn peak_memory_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// The flow cache's file for a case: SHA-256 of the frames' key and the flow parameters.
fn cache_file(dir: &Path, key: &serde_json::Value, cfg: &PipelineConfig) -> anyhow::Result<PathBuf> {
    let text = serde_json::to_string(&serde_json::json!({ "frames": key, "flow": cfg.flow, "version": 1 }))?;
    let hash = shimmer::io::run_record::sha256_hex(text.as_bytes());
    Ok(dir.join(format!("{hash}.flowvol")))
}

/// A flow volume as `T H W` (u64, little endian) then `T·H·W` pairs of f32.
fn write_flow_cache(path: &Path, flow: &FlowVolume) -> anyhow::Result<()> {
    let (t, h, w) = flow.dim();
    let mut bytes = Vec::with_capacity(24 + t * h * w * 8);
    for n in [t, h, w] {
        bytes.extend_from_slice(&(n as u64).to_le_bytes());
    }
    for z in flow.as_complex().iter() {
        bytes.extend_from_slice(&z.re.to_le_bytes());
        bytes.extend_from_slice(&z.im.to_le_bytes());
    }
    Ok(write_bytes_atomic(path, &bytes)?)
}

fn read_flow_cache(path: &Path, expected: (usize, usize, usize)) -> Option<FlowVolume> {
    let bytes = std::fs::read(path).ok()?;
    let head = |i: usize| {
        u64::from_le_bytes(bytes.get(8 * i..8 * i + 8)?.try_into().ok()?)
            .try_into()
            .ok()
    };
    let dim: (usize, usize, usize) = (head(0)?, head(1)?, head(2)?);
    if dim != expected || bytes.len() != 24 + dim.0 * dim.1 * dim.2 * 8 {
        return None;
    }
    let f = |i: usize| f32::from_le_bytes(bytes[i..i + 4].try_into().expect("4 bytes"));
    let data: Vec<shimmer::core::Complex> = (0..dim.0 * dim.1 * dim.2)
        .map(|k| shimmer::core::Complex::new(f(24 + 8 * k), f(28 + 8 * k)))
        .collect();
    let arr = ndarray::Array3::from_shape_vec(dim, data).ok()?;
    Some(FlowVolume::from_complex(arr))
}

/// Truth and predicted label images, frame by frame.
type MaskPair<'a> = (&'a [Array2<u32>], &'a [Array2<u32>]);

/// Every score of an objects case, by name.
fn object_scores(
    truth: &[MotRow],
    out: &PipelineOutput,
    masks: Option<MaskPair<'_>>,
) -> anyhow::Result<BTreeMap<String, f64>> {
    let pred = track_rows(&out.tracks);
    let e = shimmer::metrics::evaluate(truth, &pred, &MotParams::default())?;
    let mut s = BTreeMap::new();
    let mut put = |k: &str, v: f64| {
        s.insert(k.to_string(), v);
    };
    let (r, m, t) = (&e.paper.rates, &e.paper.frame_mean.rates, &e.paper.table_mean.rates);
    for (prefix, rates) in [("", r), ("frame_", m), ("table_", t)] {
        put(&format!("{prefix}f1"), rates.f1);
        put(&format!("{prefix}ppv"), rates.ppv);
        put(&format!("{prefix}fdr"), rates.fdr);
        put(&format!("{prefix}fnr"), rates.fnr);
        put(&format!("{prefix}acc"), rates.acc);
    }
    put("mota", e.mot.mota);
    put("motp", e.mot.motp);
    put("idf1", e.mot.idf1);
    put("id_switches", e.mot.num_switches as f64);
    crate::eval::report::hota_into(&e, &mut put);
    if let Some((truth_masks, pred_masks)) = masks {
        let MaskScores { miou, mdice, .. } = mask_scores(truth_masks, pred_masks);
        put("miou", miou);
        put("mdice", mdice);
    }
    Ok(s)
}

/// The cases' input folders (frames and masks), which an output folder must never be in.
pub(crate) fn input_folders(cases: &[Case]) -> Vec<&Path> {
    cases
        .iter()
        .flat_map(|c| match &c.source {
            Source::Input { path, masks, .. } => vec![Some(path.as_path()), masks.as_deref()],
            Source::Simulate(_) => vec![],
        })
        .flatten()
        .filter(|p| p.is_dir())
        .collect()
}

/// Runs one case and writes `cases/NAME/` (also for `shimmer batch`).
pub(crate) fn run_case(
    ctx: &Context,
    case: &Case,
    pipeline: &Pipeline,
    dir: &Path,
    cache: Option<&Path>,
) -> anyhow::Result<CaseResult> {
    let t0 = Instant::now();
    let peak_ok = reset_peak_memory();
    let mut stages = BTreeMap::new();
    let t = Instant::now();
    let loaded = load(case)?;
    stages.insert("load".to_string(), t.elapsed().as_secs_f64());
    let (h, w) = loaded.frames[0].dim();
    let fields = loaded.frames.len() - 1;
    let cached_path = cache
        .map(|c| cache_file(c, &loaded.key, pipeline.config()))
        .transpose()?;
    let cached = cached_path.as_deref().and_then(|p| read_flow_cache(p, (fields, h, w)));
    let flow_cached = cached.is_some();
    let (flow, flow_seconds) = match cached {
        Some(f) => (f, 0.0),
        None => {
            let bar = ctx.progress();
            let f = pipeline.flow(&loaded.frames, &bar)?;
            bar.0.finish_and_clear();
            if let Some(p) = &cached_path {
                write_flow_cache(p, &f.0)?;
            }
            f
        }
    };
    let t = Instant::now();
    let camera_epe = match &loaded.camera {
        Some(c) => Some(camera_epe::camera_epe(&flow, c, &pipeline.config().camera)?),
        None => None,
    };
    stages.insert("camera_epe".to_string(), t.elapsed().as_secs_f64());
    let out = pipeline.run_on_flow(flow, flow_seconds, &NoProgress)?;
    for (stage, seconds) in &out.timings {
        stages.insert(stage.clone(), *seconds);
    }
    let case_dir = dir.join("cases").join(&case.name);
    std::fs::create_dir_all(&case_dir).with_context(|| format!("{}: cannot create folder", case_dir.display()))?;
    let pred = track_rows(&out.tracks);
    write_mot(&case_dir.join("tracks.txt"), &MotFile::new(pred))?;
    let truth: Option<Vec<MotRow>> = loaded
        .truth
        .as_ref()
        .map(|t| t.iter().filter(|r| r.frame < fields).cloned().collect());
    if let Some(t) = &truth {
        write_mot(&case_dir.join("gt.txt"), &MotFile::new(t.clone()))?;
    }
    let t = Instant::now();
    let mut scores = BTreeMap::new();
    match case.kind {
        Kind::Objects => {
            let truth = truth.as_deref().unwrap_or(&[]);
            let pred_masks = match &loaded.masks {
                Some(_) => Some(shimmer::pipeline::track_masks(&out, &pipeline.config().detect)?),
                None => None,
            };
            let masks = loaded
                .masks
                .as_ref()
                .zip(pred_masks.as_ref())
                .map(|(t, p)| (&t[..fields], &p[..]));
            scores = object_scores(truth, &out, masks)?;
        }
        Kind::Still => {
            let boxes: usize = out.tracks.iter().map(|t| t.states.len()).sum();
            scores.insert("boxes_per_frame".into(), boxes as f64 / loaded.frames.len() as f64);
            scores.insert("track_boxes".into(), boxes as f64);
        }
    }
    if let Some((near, far)) = camera_epe {
        scores.insert("camera_epe_near".into(), near);
        scores.insert("camera_epe_far".into(), far);
    }
    stages.insert("score".to_string(), t.elapsed().as_secs_f64());
    crate::figures::save_png(
        &case_dir.join("tracks.png"),
        &crate::figures::tracks_overview(&loaded.frames[0], &out.tracks),
    )?;
    let result = CaseResult {
        name: case.name.clone(),
        split: case.split,
        kind: case.kind,
        shape: [loaded.frames.len(), h, w],
        scores,
        tracks: out.tracks.len(),
        detections: out.detections.len(),
        seconds: t0.elapsed().as_secs_f64(),
        stages,
        peak_mib: if peak_ok { peak_memory_mib() } else { None },
        flow_cached,
        source: case.description.clone(),
    };
    let mut text = serde_json::to_string_pretty(&result)?;
    text.push('\n');
    write_bytes_atomic(&case_dir.join("metrics.json"), text.as_bytes())?;
    Ok(result)
}

pub fn run(ctx: &Context, args: Args) -> anyhow::Result<()> {
    let cases = read_manifest(&args.manifest)?;
    let (cfg, pipeline) = crate::detect::pipeline_from(args.config.as_deref())?;
    for (flag, v) in [
        ("--fail-below", args.fail_below),
        ("--fail-case-below", args.fail_case_below),
        ("--fail-boxes-above", args.fail_boxes_above),
    ] {
        if v.is_some_and(|v| !v.is_finite() || v < 0.0) {
            return Err(bad_input(format!("{flag}: must be a number ≥ 0")));
        }
    }
    let dir = shimmer::io::prepare_out_dir(&args.out, &input_folders(&cases))?;
    let cache = args
        .reuse_flow
        .then(|| args.flow_cache.clone().unwrap_or_else(|| dir.join("flow-cache")));
    if let Some(c) = &cache {
        std::fs::create_dir_all(c).with_context(|| format!("{}: cannot create folder", c.display()))?;
    }
    let selected: Vec<&Case> = cases
        .iter()
        .filter(|c| args.only.as_ref().is_none_or(|o| c.name.contains(o.as_str())))
        .collect();
    if selected.is_empty() {
        return Err(bad_input(format!(
            "{}: no case matches --only {:?}",
            args.manifest.display(),
            args.only.as_deref().unwrap_or("")
        )));
    }
    let mut results = Vec::new();
    for (i, case) in selected.iter().enumerate() {
        ctx.say(format!("[{}/{}] {}", i + 1, selected.len(), case.name));
        let r =
            run_case(ctx, case, &pipeline, &dir, cache.as_deref()).with_context(|| format!("case {:?}", case.name))?;
        ctx.say(format!("    {}", report::one_line(&r)));
        results.push(r);
    }
    let summary = report::Summary::of(&results);
    report::write_all(&dir, &args.manifest, &cfg, &results, &summary)?;
    print!("{}", report::markdown(&args.manifest, &results, &summary));
    println!("results in {}", dir.display());
    let failures = report::failures(
        &results,
        &summary,
        args.fail_below,
        args.fail_case_below,
        args.fail_boxes_above,
    );
    if !failures.is_empty() {
        anyhow::bail!("below the bounds: {}", failures.join("; "));
    }
    Ok(())
}
