//! `shimmer decompose`: camera-motion compensation, outlier frames, and the cartoon + texture
//! decomposition of a folder of `.flo` flow fields (the paper's Sections 2 and 3).

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use clap::ValueEnum;
use serde::Serialize;
use shimmer::core::{is_known_flow, Complex, FlowVolume};
use shimmer::decompose::{
    decompose_causal, decompose_volume, plan, CausalDecomposer, CausalParams, DecomposeParams, Transform,
    TransformKind, Wavelet, Wavelet2d1dParams, Wavelet3dParams,
};
use shimmer::io::flo::{read_flo, read_flo_dimensions, write_flo};
use shimmer::io::run_record::{InputFingerprint, RunRecord};
use shimmer::io::{natural_cmp, write_bytes_atomic, write_rgb_png};
use shimmer::motion::{compensate_volume, repair_outlier_frames, Camera, CameraParams, OutlierParams};
use shimmer::pipeline::DecomposeConfig;
use shimmer::viz::colorwheel::{flow_to_rgb, legend};

use crate::common::{bad_input, CameraArg, Context, OutArgs, TransformArg};

pub const EXAMPLES: &str = "\
Examples:
  shimmer decompose run1 --out run1              reads run1/flow/*.flo, writes run1/camera/ … run1/texture/
  shimmer decompose flows/ --out dec --camera analytic --transform wavelet2d1d --levels 4
  shimmer decompose run1/flow --out dec --wavelet db2 --iterations 10 --kappa 4

Writes camera/, compensated/, cartoon/ and texture/ (000001.flo … one per input field;
with --color also 000001.png … and colorwheel.png),
outliers.json (Algorithm 3's report; flagged frames are replaced by interpolation in time
unless --keep-outliers) and run.json. With --transform none, cartoon/ and texture/ are not
written: the detection stage then reads compensated/.";

/// Wavelets (`--wavelet`).
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaveletArg {
    Haar,
    Db2,
    Db4,
    Db6,
    Sym4,
}

impl From<WaveletArg> for Wavelet {
    fn from(w: WaveletArg) -> Self {
        match w {
            WaveletArg::Haar => Wavelet::Haar,
            WaveletArg::Db2 => Wavelet::Db2,
            WaveletArg::Db4 => Wavelet::Db4,
            WaveletArg::Db6 => Wavelet::Db6,
            WaveletArg::Sym4 => Wavelet::Sym4,
        }
    }
}

/// `shimmer decompose` options.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Folder of .flo flow fields: a `shimmer flow` output folder (its flow/ subfolder is
    /// read) or a folder of .flo files, taken in natural order of their names.
    pub flow_dir: PathBuf,
    #[command(flatten)]
    pub out: OutArgs,
    /// Camera-motion model subtracted from the flow.
    #[arg(long, value_enum, default_value_t = CameraArg::Gaussian)]
    pub camera: CameraArg,
    /// Frame of the cartoon + texture decomposition (the default is `detect`'s: 3-D
    /// curvelets, with as many scales as the clip allows).
    #[arg(long, value_enum, default_value_t = TransformArg::Curvelet3d)]
    pub transform: TransformArg,
    /// Wavelet of the decomposition.
    #[arg(long, value_enum, default_value_t = WaveletArg::Db6)]
    pub wavelet: WaveletArg,
    /// Decomposition levels, at most (wavelet3d; the spatial levels of wavelet2d1d); fewer
    /// when the shortest axis is too short.
    #[arg(long, default_value_t = 3, value_name = "N")]
    pub levels: usize,
    /// Temporal levels of wavelet2d1d, at most (0: none); with causal, the history is
    /// 2^N fields (the field and the 2^N − 1 before it).
    #[arg(long, default_value_t = 3, value_name = "N")]
    pub time_levels: usize,
    /// λ: weight of the cartoon (threshold 2λ on data normalised to a unit range).
    #[arg(long, default_value_t = 1.0)]
    pub lambda: f32,
    /// μ: weight of the texture (threshold 2μ).
    #[arg(long, default_value_t = 1.0)]
    pub mu: f32,
    /// Largest number of iterations of the decomposition.
    #[arg(long, default_value_t = 5, value_name = "N")]
    pub iterations: usize,
    /// Stop when max(‖Δu‖, ‖Δv‖) falls below this (normalised units).
    #[arg(long, default_value_t = 1e-4)]
    pub tolerance: f64,
    /// κ of the outlier-frame test (standard deviations; nothing can be flagged in fewer
    /// than 27 frames at κ = 5).
    #[arg(long, default_value_t = 5.0)]
    pub kappa: f64,
    /// Report outlier frames in outliers.json but leave them as they are.
    #[arg(long)]
    pub keep_outliers: bool,
    /// Also write a colour-coded PNG beside each .flo (Middlebury colour wheel) and the
    /// colorwheel.png legend.
    #[arg(long)]
    pub color: bool,
    /// Flow length (px) drawn at full colour with --color [default: each folder's largest].
    #[arg(long, value_name = "PX", requires = "color", allow_negative_numbers = true)]
    pub max_flow: Option<f32>,
}

#[derive(Serialize)]
struct Parameters {
    camera: CameraParams,
    transform: Option<TransformKind>,
    /// The causal decomposition's parameters, when it is the one run.
    #[serde(skip_serializing_if = "Option::is_none")]
    causal: Option<CausalParams>,
    decompose: DecomposeParams,
    outliers: OutlierParams,
    replace_outliers: bool,
}

#[derive(Serialize)]
struct OutliersFile<'a> {
    #[serde(flatten)]
    report: &'a shimmer::motion::OutlierReport,
    /// Flagged frames as 1-based file numbers.
    flagged_files: Vec<String>,
    replaced: bool,
}

pub fn run(ctx: &Context, args: Args) -> anyhow::Result<()> {
    let (source, files) = flo_files(&args.flow_dir)?;
    let (w, h) = read_flo_dimensions(&files[0])?;
    let t = files.len();

    // Validate every option before any work.
    let camera = CameraParams {
        model: args.camera.into(),
        ..Default::default()
    };
    Camera::new(h, w, &camera)?;
    // The pipeline's own choice of frame for this shape (`DecomposeConfig::kind_for`), so
    // that `decompose` and `detect` plan the same transform, run the same loop
    // (`decompose_volume`) and treat the borders alike for every shape.
    let config = DecomposeConfig {
        transform: args.transform.into(),
        wavelet3d: Wavelet3dParams {
            wavelet: args.wavelet.into(),
            levels: args.levels,
        },
        wavelet2d1d: Wavelet2d1dParams {
            wavelet: args.wavelet.into(),
            spatial_levels: args.levels,
            temporal_levels: args.time_levels,
        },
        causal: CausalParams {
            wavelet: args.wavelet.into(),
            spatial_levels: args.levels,
            history: 1usize.checked_shl(args.time_levels as u32).unwrap_or(0),
        },
        ..DecomposeConfig::default()
    };
    let causal = config.is_causal().then_some(config.causal);
    let kind = config.kind_for((t, h, w));
    let transform: Option<Box<dyn Transform>> = kind.as_ref().map(|k| plan(k, (t, h, w))).transpose()?;
    let dparams = DecomposeParams {
        lambda: args.lambda,
        mu: args.mu,
        max_iterations: args.iterations,
        tolerance: args.tolerance,
    };
    dparams.validate()?;
    if let Some(c) = causal {
        CausalDecomposer::new(c, &dparams, (h, w))?;
    }
    let oparams = OutlierParams { kappa: args.kappa };
    if !(oparams.kappa.is_finite() && oparams.kappa > 0.0) {
        return Err(bad_input(format!(
            "--kappa {}: must be a finite number > 0",
            args.kappa
        )));
    }
    // The folder holding the .flo files is the input: a run folder around it may take the outputs.
    if let Some(m) = args.max_flow {
        if !(m.is_finite() && m > 0.0) {
            return Err(bad_input(format!("--max-flow {m}: must be a finite length > 0 (px)")));
        }
    }
    let out = args.out.prepare(&[&source])?;
    let color = args.color.then_some(Colour {
        max_flow: args.max_flow,
    });

    let mut record = RunRecord::start(serde_json::to_value(Parameters {
        camera,
        transform: kind.clone(),
        causal,
        decompose: dparams,
        outliers: oparams,
        replace_outliers: !args.keep_outliers,
    })?);
    record.inputs.push(InputFingerprint::of_files(&source, &files)?);
    ctx.say(format!(
        "{t} flow fields of {w}×{h} from {}; camera {}, {}",
        source.display(),
        camera.model.name(),
        match (&transform, causal) {
            (Some(p), _) => p.name(),
            (None, Some(c)) => causal_name(&c),
            (None, None) => "no decomposition".to_string(),
        }
    ));

    let progress = ctx.progress();
    let mut volume = record.time("read", || read_volume(&files, (t, h, w), &progress))?;
    let comp = record.time("camera", || compensate_volume(&mut volume, &camera))?;
    record.time("write camera", || {
        write_volume(&out.join("camera"), &comp.camera, color, &progress)
    })?;
    if !comp.motions.is_empty() {
        record
            .results
            .insert("camera_motion".into(), serde_json::to_value(&comp.motions)?);
    }
    drop(comp);

    let report = record.time("outliers", || {
        if args.keep_outliers {
            shimmer::motion::find_outlier_frames(&volume, &oparams)
        } else {
            repair_outlier_frames(&mut volume, &oparams)
        }
    })?;
    let outliers = OutliersFile {
        report: &report,
        flagged_files: report.flagged.iter().map(|&k| file_name(k)).collect(),
        replaced: !args.keep_outliers,
    };
    let mut text = serde_json::to_string_pretty(&outliers)?;
    text.push('\n');
    write_bytes_atomic(&out.join("outliers.json"), text.as_bytes())?;
    if !report.flagged.is_empty() {
        ctx.say(format!(
            "outlier frames {}{}",
            outliers.flagged_files.join(", "),
            if args.keep_outliers {
                " (kept)"
            } else {
                " replaced by interpolation"
            }
        ));
    }
    record
        .results
        .insert("outlier_frames".into(), serde_json::to_value(&report.flagged)?);
    record.time("write compensated", || {
        write_volume(&out.join("compensated"), &volume, color, &progress)
    })?;

    if let Some(transform) = transform {
        let kind = kind.as_ref().expect("a transform was planned for it");
        let d = record.time("decompose", || decompose_volume(volume, kind, &dparams, &progress))?;
        record.results.insert("transform".into(), transform.name().into());
        record.results.insert("iterations".into(), d.iterations.into());
        record
            .results
            .insert("changes".into(), serde_json::to_value(&d.changes)?);
        record
            .results
            .insert("normalisation_scale".into(), f64::from(d.scale).into());
        record.time("write decomposition", || -> anyhow::Result<()> {
            write_volume(&out.join("cartoon"), &d.cartoon, color, &progress)?;
            write_volume(&out.join("texture"), &d.texture, color, &progress)
        })?;
        ctx.say(format!(
            "decomposed in {} iteration(s) with {}",
            d.iterations,
            transform.name()
        ));
    } else if let Some(c) = causal {
        let d = record.time("decompose", || decompose_causal(&volume, c, &dparams))?;
        record.results.insert("transform".into(), causal_name(&c).into());
        record.results.insert("iterations".into(), d.iterations.into());
        record.time("write decomposition", || -> anyhow::Result<()> {
            write_volume(&out.join("cartoon"), &d.cartoon, color, &progress)?;
            write_volume(&out.join("texture"), &d.texture, color, &progress)
        })?;
        ctx.say(format!("decomposed field by field with {}", causal_name(&c)));
    }
    if color.is_some() {
        write_rgb_png(&out.join("colorwheel.png"), &legend(LEGEND_SIZE))?;
    }
    record.write(&out.join("run.json"))?;
    ctx.say(format!("wrote {}", out.display()));
    Ok(())
}

/// The causal decomposition's name for reports, e.g. `"causal db6, 3 levels, 8 fields"`.
fn causal_name(c: &CausalParams) -> String {
    format!(
        "causal {}, {} levels, {} fields",
        c.wavelet.name(),
        c.spatial_levels,
        c.history
    )
}

/// The `.flo` files to read, in natural order, and the folder they are in.
fn flo_files(dir: &Path) -> anyhow::Result<(PathBuf, Vec<PathBuf>)> {
    if !dir.exists() {
        return Err(bad_input(format!("{}: no such folder", dir.display())));
    }
    if !dir.is_dir() {
        return Err(bad_input(format!(
            "{}: not a folder (FLOW_DIR is a folder of .flo files)",
            dir.display()
        )));
    }
    let list = |d: &Path| -> anyhow::Result<Vec<PathBuf>> {
        let mut files: Vec<PathBuf> = std::fs::read_dir(d)
            .with_context(|| format!("{}: cannot list the folder", d.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && p.extension().is_some_and(|e| e.eq_ignore_ascii_case("flo")))
            .collect();
        files.sort_by(|a, b| {
            natural_cmp(
                &a.file_name().unwrap().to_string_lossy(),
                &b.file_name().unwrap().to_string_lossy(),
            )
        });
        Ok(files)
    };
    let sub = dir.join("flow");
    if sub.is_dir() {
        let files = list(&sub)?;
        if !files.is_empty() {
            return Ok((sub, files));
        }
    }
    let files = list(dir)?;
    if files.is_empty() {
        return Err(bad_input(format!(
            "{}: holds no .flo files (nor does its flow/ subfolder)",
            dir.display()
        )));
    }
    Ok((dir.to_path_buf(), files))
}

/// Reads every field into one volume, checking sizes and that every value is known.
fn read_volume(
    files: &[PathBuf],
    (t, h, w): (usize, usize, usize),
    progress: &crate::common::Progress,
) -> anyhow::Result<FlowVolume> {
    use shimmer::core::Progress as _;
    progress.start(t as u64, "read");
    let mut volume = FlowVolume::zeros(t, h, w);
    for (k, path) in files.iter().enumerate() {
        let flow = read_flo(path)?;
        if flow.dim() != (h, w) {
            let (fh, fw) = flow.dim();
            return Err(bad_input(format!(
                "{}: flow is {fw}×{fh}, but {} is {w}×{h} (width × height)",
                path.display(),
                files[0].display()
            )));
        }
        let mut plane = volume.as_complex_mut().index_axis_mut(ndarray::Axis(0), k);
        for (((r, c), z), (&u, &v)) in plane.indexed_iter_mut().zip(flow.u().iter().zip(flow.v().iter())) {
            if !is_known_flow(u, v) {
                return Err(bad_input(format!(
                    "{}: unknown or non-finite flow at row {r}, column {c} (decompose needs dense flow)",
                    path.display()
                )));
            }
            *z = Complex::new(u, v);
        }
        progress.advance(1);
    }
    progress.finish();
    Ok(volume)
}

/// `000001.flo` for field 0.
fn file_name(k: usize) -> String {
    format!("{:06}.flo", k + 1)
}

/// Side of the `colorwheel.png` legend, pixels (as `shimmer flow`).
const LEGEND_SIZE: usize = 256;

/// `--color`: PNGs beside the .flo files, lengths relative to `max_flow` or, without it, to
/// the largest magnitude of the folder's volume (one scale per folder, the same for every
/// frame, so that frames compare).
#[derive(Clone, Copy)]
struct Colour {
    max_flow: Option<f32>,
}

/// Whether `name` is one of the files `write_volume` writes (`000001.flo`, `000001.png`).
fn is_output_name(name: &str) -> bool {
    name.len() == 10
        && (name.ends_with(".flo") || name.ends_with(".png"))
        && name[..6].bytes().all(|b| b.is_ascii_digit())
}

/// Writes every field of `volume` into `dir` as `000001.flo …` (and `000001.png …` with
/// `color`), after removing files of those patterns left by an earlier run.
fn write_volume(
    dir: &Path,
    volume: &FlowVolume,
    color: Option<Colour>,
    progress: &crate::common::Progress,
) -> anyhow::Result<()> {
    use shimmer::core::Progress as _;
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create the folder", dir.display()))?;
    for entry in std::fs::read_dir(dir).with_context(|| format!("{}: cannot list the folder", dir.display()))? {
        let p = entry?.path();
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if is_output_name(&name) {
            std::fs::remove_file(&p).with_context(|| format!("{}: cannot remove an earlier output", p.display()))?;
        }
    }
    let scale = color.map(|c| {
        c.max_flow
            .unwrap_or_else(|| volume.as_complex().iter().map(|z| z.norm()).fold(0.0, f32::max))
    });
    progress.start(
        volume.len() as u64,
        dir.file_name().and_then(|n| n.to_str()).unwrap_or("write"),
    );
    for k in 0..volume.len() {
        let field = volume.field(k);
        write_flo(&dir.join(file_name(k)), &field)?;
        if let Some(scale) = scale {
            // A zero scale (an all-zero volume) draws white, not the field's own maximum.
            let rgb = flow_to_rgb(&field, if scale > 0.0 { scale } else { f32::MAX });
            write_rgb_png(&dir.join(format!("{:06}.png", k + 1)), &rgb)?;
        }
        progress.advance(1);
    }
    progress.finish();
    Ok(())
}
