//! `shimmer simulate`: sequences with known ground truth.
//!
//! - `shimmer simulate turbulence INPUT --out DIR`: degrades a clean sequence (tilt, blur,
//!   noise) and writes `frames/`, `clean/` (the input after `--frames/--crop/--scale`),
//!   `truth/tilt/`, `scene.json` and `run.json`.
//! - `shimmer simulate scene --preset NAME --out DIR`: synthesises a sequence and writes the
//!   layout of [`write_simulation`].
//!
//! Every option is checked before any file is written.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use clap::{Subcommand, ValueEnum};
use serde_json::json;
use shimmer::core::Progress as _;
use shimmer::io::mot::{format_mot, MotFile};
use shimmer::io::run_record::{InputFingerprint, RunRecord};
use shimmer::io::{flo::write_flo, write_atomic, write_png, BitDepth};
use shimmer::simulate::{
    self, CameraMode, Degrader, NearLayerParams, NearStyle, ObjectPaths, Optics, PlumeParams, Psf, SceneParams,
    SceneRenderer, TemporalModel, TiltAmplitude, TurbulenceParams,
};

use crate::common::{bad_input, Context, InputArgs, OutArgs};

mod write;

use write::{
    create_layout, frame_jobs, name, remove_stale, truth_rows, write_json, write_scene_json, writes_layered, Job,
    SceneDescription, WriterPool,
};
#[allow(unused_imports)] // the `demo` command (issue 7) writes its sequence with these
pub use write::{write_frame, write_simulation};

pub const EXAMPLES: &str = "\
Examples:
  shimmer simulate scene --preset courtyard1 --out sim/c1
  shimmer simulate scene --preset tiny --camera pan --objects 3 --object-speed 0.3 --out sim/slow
  shimmer simulate scene --preset approach --seed 3 --out sim/approach
  shimmer simulate scene --preset courtyard1 --size 256 --frames 64 --dust --camera follow --out sim/dusty
  shimmer simulate scene --preset field1 --d-over-r0 5 --aperture-m 0.1 --ifov-urad 4 --out sim/f1
  shimmer simulate scene --preset courtyard1 --size 256 --frames 20000 --out sim/long
  shimmer simulate turbulence clip/ --tilt-px 1.5 --correlation-px 20 --temporal-rho 0.9 --out sim/clip
  shimmer simulate turbulence street.mp4 --frames 0:50 --wind-px 1,0 --out sim/street

Output: frames/000001.png … (degraded), clean/ (without turbulence and noise), gt.txt
(MOTChallenge, one track per object), truth/camera/ and truth/flow/ (.flo, flow k maps
frame k to k+1: I1(x + u) = I0(x)), truth/camera_layered/ (.flo, with poles or billboards:
the camera flow with the near layer's parallax, eq. 1 at its depth where it dominates),
truth/occlusion/ (PNG, 255 where the true flow is not
backed by one surface in both frames), truth/tilt/ (.flo: degraded frame k at y shows clean
frame k at y + tilt(y)), scene.json (every parameter, the seed, the version), run.json.

Long sequences (more than 150 frames; up to 100000) are made in memory that does not grow with their
length, each frame written as it is made: the camera wanders about a mean view (each component of its
pose folded back within ±0.3 rad or T/Z, the frame's corners kept within 75° of the mean view's axis),
the background is generated in tiles as the camera reaches it, and objects drive out of view and are
replaced by new ones entering from the edges (new ids; each id's rows in gt.txt are one spell in view).
Sequences of at most 150 frames are made exactly as before, except those that failed (\"the camera travels
so far that the background would be …\"): they now render, bounded and tiled as long ones. Details:
docs/formats.md, \"Long sequences\".";

/// `shimmer simulate` options.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: SimCommand,
}

/// The two simulations.
#[derive(Subcommand, Debug)]
pub enum SimCommand {
    /// Degrade a clean sequence (folder of frames or video) by simulated turbulence.
    #[command(after_help = EXAMPLES)]
    Turbulence(Box<TurbulenceCmd>),
    /// Synthesise a sequence: background, moving objects, camera motion, turbulence, noise.
    #[command(after_help = EXAMPLES)]
    Scene(Box<SceneCmd>),
}

/// Bits per sample of the written frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BitDepthArg {
    /// 8-bit grey PNG.
    #[value(name = "8")]
    Eight,
    /// 16-bit grey PNG.
    #[value(name = "16")]
    Sixteen,
}

impl From<BitDepthArg> for BitDepth {
    fn from(b: BitDepthArg) -> Self {
        match b {
            BitDepthArg::Eight => BitDepth::Eight,
            BitDepthArg::Sixteen => BitDepth::Sixteen,
        }
    }
}

/// Camera motion modes (see the library's `CameraMode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CameraArg {
    /// No motion.
    Static,
    /// Constant pan: the scene moves left at --camera-speed px/frame.
    Pan,
    /// Constant tilt: the scene moves down.
    Tilt,
    /// Constant roll about the optical axis.
    Roll,
    /// Constant zoom-in (forward translation).
    Zoom,
    /// Sideways translation: parallax with the near layer.
    Truck,
    /// A hand-moved tripod head: slow pan plus smooth jitter.
    Handheld,
    /// A smooth random walk of all six rates (rotations and translations).
    Walk,
    /// Pan and tilt that keep object 1 near the frame centre (the background streams past);
    /// --camera-speed is the operator's error, px/frame RMS (0: the object stays still).
    Follow,
}

/// Near-layer styles (see the library's `NearStyle`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum NearStyleArg {
    /// Posts on two rails across the bottom of the frame.
    Fence,
    /// Isolated vertical poles over the whole frame height.
    Poles,
    /// Wide poster panels on legs in the upper half of the frame.
    Billboard,
}

impl NearStyleArg {
    /// The style's default near layer.
    fn params(self) -> NearLayerParams {
        match self {
            NearStyleArg::Fence => NearLayerParams::default(),
            NearStyleArg::Poles => NearLayerParams::poles(),
            NearStyleArg::Billboard => NearLayerParams::billboard(),
        }
    }

    fn matches(self, s: NearStyle) -> bool {
        matches!(
            (self, s),
            (NearStyleArg::Fence, NearStyle::Fence)
                | (NearStyleArg::Poles, NearStyle::Poles)
                | (NearStyleArg::Billboard, NearStyle::Billboard { .. })
        )
    }
}

/// Layouts of the objects' paths (see the library's `ObjectPaths`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PathsArg {
    /// Random headings, smooth turns, each path centred in the frame.
    Random,
    /// Objects 1 and 2 drive right and left on nearby straight lines, meeting at the frame
    /// centre at the middle frame (object 2 in front).
    Crossing,
}

impl From<CameraArg> for CameraMode {
    fn from(c: CameraArg) -> Self {
        match c {
            CameraArg::Static => CameraMode::Static,
            CameraArg::Pan => CameraMode::Pan,
            CameraArg::Tilt => CameraMode::Tilt,
            CameraArg::Roll => CameraMode::Roll,
            CameraArg::Zoom => CameraMode::Zoom,
            CameraArg::Truck => CameraMode::Truck,
            CameraArg::Handheld => CameraMode::Handheld,
            CameraArg::Walk => CameraMode::Walk,
            CameraArg::Follow => CameraMode::Follow,
        }
    }
}

/// Turbulence and sensor options; each one left out keeps the preset's (or the default) value.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct TurbulenceArgs {
    /// RMS tilt per axis in pixels (σ); overrides the value derived from --d-over-r0.
    #[arg(long, value_name = "PX", allow_negative_numbers = true)]
    pub tilt_px: Option<f64>,
    /// Tilt correlation length in pixels (ℓ, the isoplanatic patch: 1/e distance).
    #[arg(long, value_name = "PX", allow_negative_numbers = true)]
    pub correlation_px: Option<f64>,
    /// Lag-1 temporal correlation of the tilt (ρ in [0, 1], AR(1) evolution).
    #[arg(long, value_name = "RHO", allow_negative_numbers = true, conflicts_with = "wind_px")]
    pub temporal_rho: Option<f64>,
    /// Frozen-flow evolution instead of AR(1): the tilt screen moves at VX,VY px/frame.
    #[arg(long, value_name = "VX,VY", allow_hyphen_values = true)]
    pub wind_px: Option<String>,
    /// Turbulence strength D/r0 (> 0): derives the tilt and the blur from the optics.
    #[arg(long, value_name = "RATIO", allow_negative_numbers = true)]
    pub d_over_r0: Option<f64>,
    /// Aperture diameter D in metres [default with --d-over-r0: 0.1].
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub aperture_m: Option<f64>,
    /// Wavelength in nanometres [default with --d-over-r0: 550].
    #[arg(long, value_name = "NM", allow_negative_numbers = true)]
    pub wavelength_nm: Option<f64>,
    /// Instantaneous field of view of a pixel in microradians [default with --d-over-r0: 5].
    #[arg(long, value_name = "URAD", allow_negative_numbers = true)]
    pub ifov_urad: Option<f64>,
    /// Gaussian blur σ in pixels; overrides the short-exposure PSF derived from the optics.
    #[arg(long, value_name = "PX", allow_negative_numbers = true)]
    pub blur_px: Option<f64>,
    /// Relative RMS variation of the blur width across the field, in [0, 1].
    #[arg(long, value_name = "V", allow_negative_numbers = true)]
    pub blur_variation: Option<f64>,
    /// Gaussian read noise σ in grey levels.
    #[arg(long, value_name = "GREY", allow_negative_numbers = true)]
    pub read_noise: Option<f64>,
    /// Poisson shot noise with this gain in electrons per grey level (0: none).
    #[arg(long, value_name = "GAIN", allow_negative_numbers = true)]
    pub shot_noise: Option<f64>,
}

impl TurbulenceArgs {
    /// `base` with these options applied.
    pub fn apply(&self, mut t: TurbulenceParams) -> anyhow::Result<TurbulenceParams> {
        let any_optics = self.d_over_r0.is_some()
            || self.aperture_m.is_some()
            || self.wavelength_nm.is_some()
            || self.ifov_urad.is_some();
        if any_optics {
            let d = Optics::default();
            let base = t.optics.unwrap_or(d);
            t.optics = Some(Optics {
                d_over_r0: self.d_over_r0.unwrap_or(base.d_over_r0),
                aperture_m: self.aperture_m.unwrap_or(base.aperture_m),
                wavelength_nm: self.wavelength_nm.unwrap_or(base.wavelength_nm),
                ifov_urad: self.ifov_urad.unwrap_or(base.ifov_urad),
            });
            t.tilt = TiltAmplitude::Kolmogorov;
            t.psf = Psf::ShortExposure;
        }
        if let Some(s) = self.tilt_px {
            t.tilt = TiltAmplitude::Pixels { sigma_px: s };
        }
        if let Some(b) = self.blur_px {
            t.psf = if b == 0.0 {
                Psf::None
            } else {
                Psf::Gaussian { sigma_px: b }
            };
        }
        if let Some(l) = self.correlation_px {
            t.correlation_px = l;
        }
        if let Some(rho) = self.temporal_rho {
            t.temporal = TemporalModel::Ar1 { rho };
        }
        if let Some(w) = &self.wind_px {
            let parts: Vec<Option<f64>> = w.split(',').map(|p| p.trim().parse().ok()).collect();
            match parts.as_slice() {
                [Some(x), Some(y)] => t.temporal = TemporalModel::FrozenFlow { wind_px: [*x, *y] },
                _ => {
                    return Err(bad_input(format!(
                        "--wind-px {w:?}: expected VX,VY (two numbers, px/frame)"
                    )))
                }
            }
        }
        if let Some(v) = self.blur_variation {
            t.psf_variation = v;
        }
        if let Some(r) = self.read_noise {
            t.noise.read_sigma = r;
        }
        if let Some(g) = self.shot_noise {
            t.noise.shot_gain = (g != 0.0).then_some(g);
        }
        Ok(t)
    }
}

/// `shimmer simulate turbulence` options.
#[derive(clap::Args, Debug)]
pub struct TurbulenceCmd {
    /// The clean sequence: a folder of frames or a video.
    pub input: PathBuf,
    #[command(flatten)]
    pub read: InputArgs,
    #[command(flatten)]
    pub out: OutArgs,
    #[command(flatten)]
    pub turbulence: TurbulenceArgs,
    /// Master seed of the random streams.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Bits per sample of the written frames.
    #[arg(long, value_enum, default_value = "8")]
    pub bit_depth: BitDepthArg,
}

/// `shimmer simulate scene` options.
#[derive(clap::Args, Debug)]
pub struct SceneCmd {
    #[command(flatten)]
    pub out: OutArgs,
    #[command(flatten)]
    pub scene: SceneOptions,
}

/// What `simulate scene` simulates (every option but `--out`; `shimmer eval` manifests take
/// the same options by their long names).
#[derive(clap::Args, Debug)]
pub struct SceneOptions {
    /// The preset: tiny, courtyard1 … courtyard4, field1 … field5 (the paper's Table 1 shapes),
    /// or a failure class of issue 14 at 192² × 48: approach (an object growing from 1 % to
    /// 10 % of the frame), follow (a camera following the object), poles (poles nearer than
    /// the background, trucking camera), dust (a dust plume behind the object), crossing (two
    /// objects passing each other mid-clip).
    #[arg(long, value_name = "NAME", default_value = "courtyard1")]
    pub preset: String,
    /// Frame size: WxH or N for N×N pixels (a wider or narrower field of view: object size,
    /// speeds and turbulence stay in pixels).
    #[arg(long, value_name = "WxH", allow_hyphen_values = true)]
    pub size: Option<String>,
    /// Number of frames, 2 to 100000; past 150 a long sequence (see below), in bounded memory.
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pub frames: Option<i64>,
    /// Master seed of every random choice.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Number of moving objects.
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pub objects: Option<i64>,
    /// Object sprite size LxW in pixels (length along its heading × width).
    #[arg(long, value_name = "LxW", allow_hyphen_values = true)]
    pub object_size: Option<String>,
    /// Object speed over the ground, px/frame (0.3 is the hard, slow case).
    #[arg(long, value_name = "PX", allow_negative_numbers = true)]
    pub object_speed: Option<f64>,
    /// Approach: each object's area at the last frame over its area at the first, in
    /// [0.01, 100] (1: constant size; 10: from 1 % to 10 % of the frame; < 1 recedes). The
    /// truth boxes and the true flow grow with it.
    #[arg(long, value_name = "RATIO", allow_negative_numbers = true)]
    pub object_growth: Option<f64>,
    /// Layout of the objects' paths: crossing needs at least 2 objects.
    #[arg(long, value_enum)]
    pub paths: Option<PathsArg>,
    /// Distance between the two crossing lines in sprite widths, in [0, 10] [default: 0.6]
    /// (0: object 2 hides object 1 as they pass); implies --paths crossing.
    #[arg(long, value_name = "WIDTHS", allow_negative_numbers = true)]
    pub crossing_offset: Option<f64>,
    /// Camera motion.
    #[arg(long, value_enum)]
    pub camera: Option<CameraArg>,
    /// Camera speed scale, px/frame.
    #[arg(long, value_name = "PX", allow_negative_numbers = true)]
    pub camera_speed: Option<f64>,
    /// A background image (PNG/TIFF/JPEG, mirrored beyond its edges) instead of the
    /// procedural texture.
    #[arg(long, value_name = "FILE")]
    pub background: Option<PathBuf>,
    /// Put a near fence in front of the scene (parallax under camera translation).
    #[arg(long, conflicts_with = "no_near_layer")]
    pub near_layer: bool,
    /// Remove the preset's near layer.
    #[arg(long, conflicts_with_all = ["near_style", "near_depth"])]
    pub no_near_layer: bool,
    /// Put a near layer of this style in front of the scene (replacing the preset's if its
    /// style differs): none of them gets a truth box.
    #[arg(long, value_enum)]
    pub near_style: Option<NearStyleArg>,
    /// Nearness of the near layer, Z / Z_near, in (1, 20] [default: 2.5]: its camera flow is
    /// the background's translation part times this; adds a fence if there is no near layer.
    #[arg(long, value_name = "RATIO", allow_negative_numbers = true)]
    pub near_depth: Option<f64>,
    /// A dust plume trailing every object: semi-transparent, expanding, fading blobs thrown
    /// up at its rear (not an object: no truth box).
    #[arg(long, conflicts_with = "no_dust")]
    pub dust: bool,
    /// Remove the preset's dust plume.
    #[arg(long, conflicts_with_all = ["dust_rate", "dust_life", "dust_opacity"])]
    pub no_dust: bool,
    /// Dust blobs emitted per frame by each object, in (0, 20] [default: 2]; implies --dust.
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pub dust_rate: Option<f64>,
    /// Frames a dust blob lives while it fades, in [2, 200] [default: 15]; implies --dust.
    #[arg(long, value_name = "FRAMES", allow_negative_numbers = true)]
    pub dust_life: Option<i64>,
    /// Peak opacity of a dust blob, in (0, 1] [default: 0.8]; implies --dust.
    #[arg(long, value_name = "ALPHA", allow_negative_numbers = true)]
    pub dust_opacity: Option<f64>,
    /// No turbulence, blur or noise: the frames equal the clean frames.
    #[arg(long)]
    pub no_turbulence: bool,
    #[command(flatten)]
    pub turbulence: TurbulenceArgs,
    /// Bits per sample of the written frames.
    #[arg(long, value_enum, default_value = "8")]
    pub bit_depth: BitDepthArg,
}

pub fn run(ctx: &Context, args: Args) -> anyhow::Result<()> {
    match args.command {
        SimCommand::Turbulence(a) => run_turbulence(ctx, *a),
        SimCommand::Scene(a) => run_scene(ctx, *a),
    }
}

/// The command-line flag behind a library parameter name, for error messages.
fn flag_of(name: &str) -> &str {
    match name {
        "width" | "height" => "--size",
        "size" => "frame size",
        "frames" => "--frames",
        "objects" => "--objects",
        "object_size" => "--object-size",
        "object_speed" => "--object-speed",
        "object_growth" => "--object-growth",
        "paths" => "--paths",
        "crossing_offset" => "--crossing-offset",
        "camera" => "--camera",
        "near.depth_ratio" => "--near-depth",
        "dust.rate" => "--dust-rate",
        "dust.life_frames" => "--dust-life",
        "dust.opacity" => "--dust-opacity",
        "camera.speed_px" => "--camera-speed",
        "background" => "--background",
        "tilt_px" => "--tilt-px",
        "correlation_px" => "--correlation-px",
        "temporal_rho" => "--temporal-rho",
        "wind_px" => "--wind-px",
        "d_over_r0" | "optics" => "--d-over-r0",
        "aperture_m" => "--aperture-m",
        "wavelength_nm" => "--wavelength-nm",
        "ifov_urad" => "--ifov-urad",
        "blur_px" => "--blur-px",
        "blur_variation" => "--blur-variation",
        "read_noise" => "--read-noise",
        "shot_gain" => "--shot-noise",
        other => other,
    }
}

/// A simulator error as bad input (exit code 2), naming the flag.
pub fn sim_error(e: simulate::Error) -> anyhow::Error {
    match &e {
        simulate::Error::InvalidParameter { name, value, reason } => {
            bad_input(format!("{} {value}: {reason}", flag_of(name)))
        }
        _ => e.into(),
    }
}

/// `WxH` or `N` as `(w, h)`.
fn parse_pair(flag: &str, s: &str) -> anyhow::Result<(f64, f64)> {
    let bad = || bad_input(format!("{flag} {s:?}: expected WxH or N (positive numbers of pixels)"));
    let parts: Vec<&str> = s.split(['x', 'X', '×']).map(str::trim).collect();
    let num = |p: &str| p.parse::<f64>().ok().filter(|v| v.is_finite());
    let (w, h) = match parts.as_slice() {
        [n] => {
            let n = num(n).ok_or_else(bad)?;
            (n, n)
        }
        [w, h] => (num(w).ok_or_else(bad)?, num(h).ok_or_else(bad)?),
        _ => return Err(bad()),
    };
    if w <= 0.0 || h <= 0.0 {
        return Err(bad_input(format!("{flag} {s}: sizes must be positive")));
    }
    Ok((w, h))
}

/// The scene parameters the options ask for (the preset with its overrides applied).
pub fn scene_params(a: &SceneOptions) -> anyhow::Result<SceneParams> {
    let mut p = simulate::preset(&a.preset).map_err(|e| bad_input(format!("--preset: {e}")))?;
    if let Some(s) = &a.size {
        let (w, h) = parse_pair("--size", s)?;
        if w.fract() != 0.0 || h.fract() != 0.0 {
            return Err(bad_input(format!("--size {s}: whole pixels expected")));
        }
        (p.width, p.height) = (w as usize, h as usize);
    }
    if let Some(n) = a.frames {
        p.frames = usize::try_from(n).map_err(|_| bad_input(format!("--frames {n}: must be at least 2")))?;
    }
    if let Some(s) = a.seed {
        p.seed = s;
    }
    if let Some(n) = a.objects {
        p.objects.count = usize::try_from(n).map_err(|_| bad_input(format!("--objects {n}: must be ≥ 0")))?;
    }
    if let Some(s) = &a.object_size {
        let (l, w) = parse_pair("--object-size", s)?;
        p.objects.size_px = [l, w];
    }
    if let Some(v) = a.object_speed {
        p.objects.speed_px = v;
    }
    if let Some(c) = a.camera {
        p.camera.mode = c.into();
    }
    if let Some(v) = a.camera_speed {
        p.camera.speed_px = v;
    }
    if let Some(g) = a.object_growth {
        p.objects.growth = g;
    }
    match a.paths {
        Some(PathsArg::Random) => p.objects.paths = ObjectPaths::Random,
        Some(PathsArg::Crossing) if !matches!(p.objects.paths, ObjectPaths::Crossing { .. }) => {
            p.objects.paths = ObjectPaths::CROSSING
        }
        _ => {}
    }
    if let Some(o) = a.crossing_offset {
        if a.paths == Some(PathsArg::Random) {
            return Err(bad_input("--crossing-offset goes with --paths crossing, not random"));
        }
        p.objects.paths = ObjectPaths::Crossing { offset_widths: o };
    }
    if a.near_layer && p.near_layer.is_none() {
        p.near_layer = Some(NearLayerParams::default());
    }
    if let Some(style) = a.near_style {
        if !p.near_layer.is_some_and(|n| style.matches(n.style)) {
            p.near_layer = Some(style.params());
        }
    }
    if let Some(d) = a.near_depth {
        p.near_layer.get_or_insert_with(NearLayerParams::default).depth_ratio = d;
    }
    if a.no_near_layer {
        p.near_layer = None;
    }
    if a.dust || a.dust_rate.is_some() || a.dust_life.is_some() || a.dust_opacity.is_some() {
        let d = p.plume.get_or_insert_with(PlumeParams::default);
        if let Some(r) = a.dust_rate {
            d.rate = r;
        }
        if let Some(n) = a.dust_life {
            d.life_frames =
                usize::try_from(n).map_err(|_| bad_input(format!("--dust-life {n}: must lie in [2, 200] frames")))?;
        }
        if let Some(o) = a.dust_opacity {
            d.opacity = o;
        }
    }
    if a.no_dust {
        p.plume = None;
    }
    if let Some(bg) = &a.background {
        p.background = Some(shimmer::io::read_image(bg)?.image);
    }
    p.turbulence = if a.no_turbulence {
        None
    } else {
        Some(a.turbulence.apply(p.turbulence.unwrap_or_default())?)
    };
    Ok(p)
}

fn run_scene(ctx: &Context, cmd: SceneCmd) -> anyhow::Result<()> {
    let a = &cmd.scene;
    let params = scene_params(a)?;
    let mut renderer = SceneRenderer::new(&params).map_err(sim_error)?;
    let out = cmd.out.prepare(&[])?;
    let mut record = RunRecord::start(json!({ "preset": a.preset, "scene": &params }));
    if let Some(bg) = &a.background {
        record
            .inputs
            .push(InputFingerprint::of_files(bg, std::slice::from_ref(bg))?);
    }
    let depth: BitDepth = a.bit_depth.into();
    let progress = ctx.progress();
    progress.start(params.frames as u64, "simulate");
    let t0 = std::time::Instant::now();
    let boxed = write_stream(&out, depth, &mut renderer, &progress)?;
    progress.finish();
    write_scene_json(
        &out.join("scene.json"),
        &SceneDescription {
            params: &params,
            preset: Some(&a.preset),
            background: a.background.as_deref(),
            turbulence: renderer
                .turbulence()
                .map(|t| serde_json::to_value(t).expect("plain data")),
            camera: renderer.camera_motion(),
            objects: renderer.objects(),
        },
    )?;
    record.stages.push(shimmer::io::run_record::StageTime {
        stage: "simulate".into(),
        seconds: t0.elapsed().as_secs_f64(),
    });
    record.results.insert("frames".into(), json!(params.frames));
    record.results.insert("gt_boxes".into(), json!(boxed));
    record.write(&out.join("run.json"))?;
    ctx.say(format!(
        "wrote {} frames of {}×{} with {} object(s) ({} boxes) to {}",
        params.frames,
        params.width,
        params.height,
        renderer.objects().len(),
        boxed,
        out.display()
    ));
    Ok(())
}

/// Renders on this thread (rayon inside) while the writer pool writes each frame's files as
/// it is made, and appends each frame's truth rows to `gt.txt` (written atomically: a
/// temporary file beside it, renamed once the last frame is in); returns the number of boxes.
/// Memory does not grow with the number of frames.
fn write_stream(
    out: &Path,
    depth: BitDepth,
    renderer: &mut SceneRenderer,
    progress: &crate::common::Progress,
) -> anyhow::Result<usize> {
    let frames = renderer.params().frames;
    let layered = writes_layered(renderer.params());
    create_layout(out, layered.is_some())?;
    let pool = WriterPool::new();
    let mut failure = None;
    let mut boxed = 0;
    let gt = write_atomic(&out.join("gt.txt"), |w| {
        for f in renderer.by_ref() {
            let f = match f {
                Ok(f) => f,
                Err(e) => {
                    failure = Some(sim_error(e));
                    return Err(std::io::Error::other("the simulation failed"));
                }
            };
            let mut rows = truth_rows(&f.boxes, f.index);
            rows.sort_by_key(|r| r.id);
            boxed += rows.len();
            w.write_all(format_mot(&MotFile::new(rows)).as_bytes())?;
            if !frame_jobs(out, f, depth, layered).into_iter().all(|j| pool.submit(j)) {
                // A write failed: reported by finish(); no gt.txt without its frames.
                return Err(std::io::Error::other("a frame's file could not be written"));
            }
            progress.advance(1);
        }
        Ok(())
    });
    pool.finish()?;
    if let Some(e) = failure {
        return Err(e);
    }
    gt?;
    remove_stale(out, frames, layered.is_some())?;
    Ok(boxed)
}

fn run_turbulence(ctx: &Context, a: TurbulenceCmd) -> anyhow::Result<()> {
    let params = a.turbulence.apply(TurbulenceParams::default())?;
    let seq = a.read.open(&a.input)?;
    let (rows, cols) = seq.dim();
    let mut degrader = Degrader::new(&params, rows, cols, seq.len(), a.seed).map_err(sim_error)?;
    let out = a.out.prepare(&[&a.input])?;
    let mut record = RunRecord::start(json!({ "turbulence": &params, "seed": a.seed, "read": seq.options() }));
    let files: Vec<PathBuf> = if seq.files().is_empty() {
        vec![a.input.clone()]
    } else {
        seq.files().to_vec()
    };
    record.inputs.push(InputFingerprint::of_files(&a.input, &files)?);
    for d in ["frames", "clean", "truth/tilt"] {
        std::fs::create_dir_all(out.join(d))
            .with_context(|| format!("{}: cannot create folder", out.join(d).display()))?;
    }
    let depth: BitDepth = a.bit_depth.into();
    let progress = ctx.progress();
    progress.start(seq.len() as u64, "turbulence");
    let t0 = std::time::Instant::now();
    let pool = WriterPool::new();
    for (k, clean) in seq.frames().enumerate() {
        let clean = clean?;
        let (frame, tilt) = degrader.next_frame(&clean).map_err(sim_error)?;
        let path = |dir: &str, ext: &str| out.join(dir).join(name(k, ext));
        let jobs: [Job; 3] = [
            {
                let p = path("frames", "png");
                Box::new(move || Ok(write_png(&p, &frame, depth)?))
            },
            {
                let p = path("clean", "png");
                Box::new(move || Ok(write_png(&p, &clean, depth)?))
            },
            {
                let p = path("truth/tilt", "flo");
                Box::new(move || Ok(write_flo(&p, &tilt)?))
            },
        ];
        if !jobs.into_iter().all(|j| pool.submit(j)) {
            break;
        }
        progress.advance(1);
    }
    pool.finish()?;
    progress.finish();
    remove_stale(&out, seq.len(), true)?;
    record.stages.push(shimmer::io::run_record::StageTime {
        stage: "turbulence".into(),
        seconds: t0.elapsed().as_secs_f64(),
    });
    let description = json!({
        "kind": "turbulence",
        "shimmer_version": env!("CARGO_PKG_VERSION"),
        "input": &a.input,
        "read": seq.options(),
        "seed": a.seed,
        "width": cols,
        "height": rows,
        "frames": seq.len(),
        "params": &params,
        "turbulence_px": degrader.turbulence(),
        "conventions": {
            "tilt": "truth/tilt/k: degraded frame k (before blur and noise) at y shows clean frame k at y + tilt(y)",
            "files": "000001 is frame 0 of the selection",
        },
    });
    write_json(&out.join("scene.json"), &description)?;
    record.write(&out.join("run.json"))?;
    ctx.say(format!(
        "wrote {} degraded frames of {cols}×{rows} to {}",
        seq.len(),
        out.display()
    ));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{Args as _, FromArgMatches as _};

    fn options(args: &[&str]) -> SceneOptions {
        let cmd = SceneOptions::augment_args(clap::Command::new("scene").no_binary_name(true));
        SceneOptions::from_arg_matches(&cmd.try_get_matches_from(args).unwrap()).unwrap()
    }

    #[test]
    fn failure_class_options_map_to_the_library_params() {
        // A preset is the library's, with the seed applied.
        let p = scene_params(&options(&["--preset", "approach", "--seed", "3"])).unwrap();
        assert_eq!(
            p,
            SceneParams {
                seed: 3,
                ..simulate::preset("approach").unwrap()
            }
        );
        // Without the new options a preset is untouched.
        let c = scene_params(&options(&["--preset", "courtyard3"])).unwrap();
        assert_eq!(c, simulate::preset("courtyard3").unwrap());
        let p = scene_params(&options(&[
            "--preset",
            "tiny",
            "--objects",
            "2",
            "--object-growth",
            "4",
            "--crossing-offset",
            "0.2",
            "--near-style",
            "billboard",
            "--near-depth",
            "3",
            "--dust-rate",
            "3",
            "--dust-life",
            "9",
        ]))
        .unwrap();
        assert_eq!(p.objects.growth, 4.0);
        assert_eq!(p.objects.paths, ObjectPaths::Crossing { offset_widths: 0.2 });
        let n = p.near_layer.unwrap();
        assert!(matches!(n.style, NearStyle::Billboard { .. }) && n.depth_ratio == 3.0);
        let d = p.plume.unwrap();
        assert_eq!(
            (d.rate, d.life_frames, d.opacity),
            (3.0, 9, PlumeParams::default().opacity)
        );
        // The preset's own style is kept (with its geometry) when asked for again; --no-dust
        // and --no-near-layer remove them; follow is a camera mode.
        let q = scene_params(&options(&[
            "--preset",
            "poles",
            "--near-style",
            "poles",
            "--camera",
            "follow",
        ]))
        .unwrap();
        assert_eq!(q.near_layer, simulate::preset("poles").unwrap().near_layer);
        assert_eq!(q.camera.mode, CameraMode::Follow);
        let r = scene_params(&options(&[
            "--preset",
            "dust",
            "--no-dust",
            "--paths",
            "crossing",
            "--objects",
            "2",
        ]))
        .unwrap();
        assert!(r.plume.is_none() && r.objects.paths == ObjectPaths::CROSSING);
        assert!(scene_params(&options(&["--preset", "tiny", "--dust-life", "-1"])).is_err());
        assert!(scene_params(&options(&[
            "--preset",
            "tiny",
            "--paths",
            "random",
            "--crossing-offset",
            "1"
        ]))
        .is_err());
    }
}
