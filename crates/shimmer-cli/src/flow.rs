//! `shimmer flow`: dense optical flow between consecutive frames (TV-L1, Horn–Schunck or DIS).

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use clap::ValueEnum;
use serde::Serialize;
use shimmer::flow::{
    check_frame_size, sequence_flow, DisParams, DisPreset, FlowMethod, FlowParams, FlowSolver, HornSchunckParams,
    TvL1Params,
};
use shimmer::io::flo::write_flo;
use shimmer::io::run_record::{InputFingerprint, RunRecord};
use shimmer::io::{write_rgb_png, Sequence};
use shimmer::viz::colorwheel::{flow_to_rgb, known_max_magnitude, legend};

use crate::common::{bad_input, Context, InputArgs, OutArgs};

pub const EXAMPLES: &str = "\
Examples:
  shimmer flow ../shared/data/flow/middlebury/Venus --out venus-flow --color
  shimmer flow clip.mp4 --frames 0:50 --out run --method hs --alpha 15
  shimmer flow frames/ --out run --lambda 0.1 --warps 10 --color --max-flow 4
  shimmer flow clip.mp4 --out run --method dis --dis-preset medium

Writes DIR/flow/000001.flo (frame 1 → 2 of the input, numbered in the input even with
--frames), and so on, in Middlebury .flo format; with --color also DIR/flow/000001.png
(Middlebury colour wheel: hue = direction, saturation = length) and DIR/colorwheel.png (the
legend, its inscribed circle being --max-flow); DIR/run.json records what was run.
Solver options left out take the chosen method's defaults (the IPOL authors' settings for
TV-L1 and Horn–Schunck, OpenCV's presets for DIS).";

/// Side of the `colorwheel.png` legend, pixels.
const LEGEND_SIZE: usize = 256;

/// The flow method, as typed on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
pub enum Method {
    /// TV-L1 (Zach et al. 2007; IPOL 2013, Sánchez et al.).
    Tvl1,
    /// Horn–Schunck with warping in a pyramid (IPOL 2013, Meinhardt-Llopis et al.).
    Hs,
    /// DIS, dense inverse search (Kroeger et al. 2016), as OpenCV's DISOpticalFlow: much
    /// faster, less accurate.
    Dis,
}

impl Method {
    /// The name typed on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Method::Tvl1 => "tvl1",
            Method::Hs => "hs",
            Method::Dis => "dis",
        }
    }
}

impl From<Method> for FlowMethod {
    fn from(m: Method) -> Self {
        match m {
            Method::Tvl1 => FlowMethod::TvL1,
            Method::Hs => FlowMethod::HornSchunck,
            Method::Dis => FlowMethod::Dis,
        }
    }
}

/// A DIS preset, as typed on the command line (OpenCV's `DISOpticalFlow` presets).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PresetArg {
    /// Patch 8, stride 4, 12 iterations, no refinement, finest scale 2.
    Ultrafast,
    /// Patch 8, stride 4, 16 iterations, 5 refinement iterations, finest scale 2.
    Fast,
    /// Patch 8, stride 3, 25 iterations, 5 refinement iterations, finest scale 1.
    Medium,
}

impl From<PresetArg> for DisPreset {
    fn from(p: PresetArg) -> Self {
        match p {
            PresetArg::Ultrafast => DisPreset::UltraFast,
            PresetArg::Fast => DisPreset::Fast,
            PresetArg::Medium => DisPreset::Medium,
        }
    }
}

/// Solver options; each left out takes the chosen method's default.
#[derive(clap::Args, Debug, Clone, Default)]
#[command(next_help_heading = "Solver options")]
pub struct SolverArgs {
    /// TV-L1 τ, time step of the dual scheme, in (0, 0.25] [default 0.25].
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    pub tau: Option<f32>,
    /// TV-L1 λ, weight of the data term (smaller: smoother flow) [default 0.15].
    #[arg(long, value_name = "L", allow_negative_numbers = true)]
    pub lambda: Option<f32>,
    /// TV-L1 θ, tightness of the relaxation [default 0.3].
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    pub theta: Option<f32>,
    /// TV-L1 ε, stopping threshold on the RMS change of the flow per iteration, px [default 0.01].
    #[arg(long, value_name = "E", allow_negative_numbers = true)]
    pub epsilon: Option<f32>,
    /// Horn–Schunck α, weight of the smoothness term [default 20].
    #[arg(long, value_name = "A", allow_negative_numbers = true)]
    pub alpha: Option<f32>,
    /// Horn–Schunck stopping threshold on the RMS change of the flow per iteration, px [default 0.001].
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    pub tolerance: Option<f32>,
    /// Most pyramid levels (capped so the coarsest keeps a ~16 px diagonal) [default: TV-L1 100, HS 10].
    #[arg(long, value_name = "N")]
    pub scales: Option<usize>,
    /// Zoom factor between pyramid levels, in (0, 1) [default 0.5].
    #[arg(long, value_name = "Z", allow_negative_numbers = true)]
    pub zoom: Option<f32>,
    /// Warps (re-linearisations) per pyramid level [default: TV-L1 5, HS 10].
    #[arg(long, value_name = "N")]
    pub warps: Option<usize>,
    /// Most iterations per warp [default: TV-L1 300, HS 150].
    #[arg(long, value_name = "N")]
    pub max_iterations: Option<usize>,
    /// DIS preset [default fast].
    #[arg(long, value_enum, value_name = "PRESET")]
    pub dis_preset: Option<PresetArg>,
}

impl SolverArgs {
    /// The flow parameters for `method`, refusing the other methods' options.
    pub fn params(&self, method: Method) -> anyhow::Result<FlowParams> {
        let wrong: Vec<&str> = match method {
            Method::Tvl1 => [
                ("--alpha", self.alpha.is_some()),
                ("--tolerance", self.tolerance.is_some()),
                ("--dis-preset", self.dis_preset.is_some()),
            ]
            .to_vec(),
            Method::Hs => [
                ("--tau", self.tau.is_some()),
                ("--lambda", self.lambda.is_some()),
                ("--theta", self.theta.is_some()),
                ("--epsilon", self.epsilon.is_some()),
                ("--dis-preset", self.dis_preset.is_some()),
            ]
            .to_vec(),
            Method::Dis => [
                ("--tau", self.tau.is_some()),
                ("--lambda", self.lambda.is_some()),
                ("--theta", self.theta.is_some()),
                ("--epsilon", self.epsilon.is_some()),
                ("--alpha", self.alpha.is_some()),
                ("--tolerance", self.tolerance.is_some()),
                ("--scales", self.scales.is_some()),
                ("--zoom", self.zoom.is_some()),
                ("--warps", self.warps.is_some()),
                ("--max-iterations", self.max_iterations.is_some()),
            ]
            .to_vec(),
        }
        .into_iter()
        .filter_map(|(name, given)| given.then_some(name))
        .collect();
        if !wrong.is_empty() {
            let verb = if wrong.len() == 1 { "does" } else { "do" };
            return Err(bad_input(format!(
                "{} {verb} not apply to --method {} (see shimmer flow --help)",
                wrong.join(", "),
                method.name()
            )));
        }
        let mut p = FlowParams {
            method: method.into(),
            ..FlowParams::default()
        };
        match method {
            Method::Tvl1 => {
                let t: &mut TvL1Params = &mut p.tvl1;
                set(&mut t.tau, self.tau);
                set(&mut t.lambda, self.lambda);
                set(&mut t.theta, self.theta);
                set(&mut t.epsilon, self.epsilon);
                set(&mut t.scales, self.scales);
                set(&mut t.zoom, self.zoom);
                set(&mut t.warps, self.warps);
                set(&mut t.max_iterations, self.max_iterations);
            }
            Method::Hs => {
                let h: &mut HornSchunckParams = &mut p.horn_schunck;
                set(&mut h.alpha, self.alpha);
                set(&mut h.tolerance, self.tolerance);
                set(&mut h.scales, self.scales);
                set(&mut h.zoom, self.zoom);
                set(&mut h.warps, self.warps);
                set(&mut h.max_iterations, self.max_iterations);
            }
            Method::Dis => {
                p.dis = DisParams::preset(self.dis_preset.map_or(DisPreset::Fast, DisPreset::from));
            }
        }
        Ok(p)
    }
}

fn set<T>(field: &mut T, value: Option<T>) {
    if let Some(v) = value {
        *field = v;
    }
}

/// `shimmer flow` options.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A folder of frames or a video file.
    pub input: PathBuf,
    #[command(flatten)]
    pub read: InputArgs,
    #[command(flatten)]
    pub out: OutArgs,
    /// The flow method.
    #[arg(long, value_enum, default_value_t = Method::Tvl1)]
    pub method: Method,
    #[command(flatten)]
    pub solver: SolverArgs,
    /// Also write a colour-coded PNG of each field and the colorwheel.png legend.
    #[arg(long)]
    pub color: bool,
    /// Flow length (px) drawn at full colour with --color [default: the sequence's largest].
    #[arg(long, value_name = "PX", requires = "color", allow_negative_numbers = true)]
    pub max_flow: Option<f32>,
}

/// What `run.json` records as parameters.
#[derive(Serialize)]
struct Recorded<'a> {
    flow: &'a FlowParams,
    read: &'a shimmer::io::ReadOptions,
    color: bool,
    max_flow: Option<f32>,
}

pub fn run(ctx: &Context, args: Args) -> anyhow::Result<()> {
    let params = args.solver.params(args.method)?;
    FlowSolver::new(&params)?; // bad parameters fail before any reading
    if let Some(m) = args.max_flow {
        if !(m.is_finite() && m > 0.0) {
            return Err(bad_input(format!("--max-flow {m} must be a positive number of pixels")));
        }
    }
    let seq = args.read.open(&args.input)?;
    seq.require_frames(2)?;
    let (h, w) = seq.dim();
    check_frame_size(w, h).with_context(|| seq.path().display().to_string())?;
    let out = args.out.prepare(&[&args.input])?;
    // Through text, so f32 parameters are recorded as typed (0.15, not 0.15000000596046448).
    let recorded = serde_json::to_string(&Recorded {
        flow: &params,
        read: seq.options(),
        color: args.color,
        max_flow: args.max_flow,
    })?;
    let mut record = RunRecord::start(serde_json::from_str(&recorded)?);
    record.inputs.push(fingerprint(&seq)?);

    let frames = record.time("read", || seq.read_all())?;
    ctx.say(format!(
        "{}: {} frames of {}×{}, {} flow fields by {}",
        seq.path().display(),
        frames.len(),
        seq.dim().1,
        seq.dim().0,
        frames.len() - 1,
        args.method.name()
    ));
    let progress = ctx.progress();
    let flows = record.time("flow", || sequence_flow(&frames, &params, &progress))?;

    let dir = out.join("flow");
    std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create folder", dir.display()))?;
    let first = seq.options().frames.start;
    let max_seen = flows.iter().map(known_max_magnitude).fold(0.0, f32::max);
    let scale = args.max_flow.unwrap_or(max_seen);
    record.time("write", || -> anyhow::Result<()> {
        for (k, f) in flows.iter().enumerate() {
            let name = format!("{:06}", first + k + 1);
            write_flo(&dir.join(format!("{name}.flo")), f)?;
            if args.color {
                write_rgb_png(&dir.join(format!("{name}.png")), &flow_to_rgb(f, scale))?;
            }
        }
        if args.color {
            write_rgb_png(&out.join("colorwheel.png"), &legend(LEGEND_SIZE))?;
        }
        Ok(())
    })?;
    let mean_mag = flows
        .iter()
        .map(|f| f64::from(f.magnitude().mean().unwrap_or(0.0)))
        .sum::<f64>()
        / flows.len() as f64;
    record.results.insert("fields".into(), flows.len().into());
    record
        .results
        .insert("first_field".into(), format!("{:06}.flo", first + 1).into());
    record
        .results
        .insert("max_magnitude_px".into(), round6(f64::from(max_seen)).into());
    record
        .results
        .insert("mean_magnitude_px".into(), round6(mean_mag).into());
    if args.color {
        record
            .results
            .insert("color_scale_px".into(), round6(f64::from(scale)).into());
    }
    record.write(&out.join("run.json"))?;
    ctx.say(format!(
        "wrote {} flow fields to {} (largest motion {max_seen:.2} px)",
        flows.len(),
        dir.display()
    ));
    Ok(())
}

/// `x` to 6 decimals (f32 results carry no more).
fn round6(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}

/// The fingerprint of a sequence's files (a video is one file).
fn fingerprint(seq: &Sequence) -> anyhow::Result<InputFingerprint> {
    let files: Vec<PathBuf> = if seq.files().is_empty() {
        vec![seq.path().to_path_buf()]
    } else {
        seq.files().to_vec()
    };
    Ok(InputFingerprint::of_files(seq.path(), &files)?)
}

/// Whether `p` names a `.flo` file (by its extension).
pub fn is_flo(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("flo"))
}
