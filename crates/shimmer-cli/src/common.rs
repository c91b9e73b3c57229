//! What every subcommand shares: global flags, input options, the output folder, progress
#![allow(dead_code)] // a toolbox for every subcommand: not each one uses every part
//! bars and the mapping of errors to exit codes.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use shimmer::io::{Crop, FrameRange, ReadOptions, Sequence};

/// Flags accepted by every subcommand.
#[derive(Args, Debug, Clone)]
pub struct GlobalArgs {
    /// Print nothing but errors and results; no progress bars.
    #[arg(short, long, global = true)]
    pub quiet: bool,
    /// Say more about what is done (repeat for more).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
}

/// What a subcommand needs to know of the global flags.
pub struct Context {
    /// `--quiet`.
    pub quiet: bool,
    /// `-v` count.
    #[allow(dead_code)]
    pub verbose: u8,
}

impl Context {
    pub fn new(g: &GlobalArgs) -> Self {
        Context {
            quiet: g.quiet,
            verbose: g.verbose,
        }
    }

    /// A progress bar on stderr, hidden with `--quiet` or when stderr is not a terminal.
    pub fn progress(&self) -> Progress {
        let bar = if self.quiet || !std::io::stderr().is_terminal() {
            ProgressBar::hidden()
        } else {
            ProgressBar::new(0)
        };
        bar.set_style(
            ProgressStyle::with_template("{msg:>12} [{bar:30}] {pos}/{len} {elapsed_precise} (eta {eta})")
                .expect("valid template")
                .progress_chars("=> "),
        );
        Progress(bar)
    }

    /// Prints a line to stderr unless `--quiet`.
    pub fn say(&self, msg: impl AsRef<str>) {
        if !self.quiet {
            eprintln!("{}", msg.as_ref());
        }
    }
}

/// An indicatif bar behind the library's [`shimmer::core::Progress`] trait.
pub struct Progress(pub ProgressBar);

impl shimmer::core::Progress for Progress {
    fn start(&self, total: u64, what: &str) {
        self.0.reset();
        self.0.set_length(total);
        self.0.set_position(0);
        self.0.set_message(what.to_string());
    }

    fn advance(&self, n: u64) {
        self.0.inc(n);
    }

    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

/// Options for reading an input sequence.
#[derive(Args, Debug, Clone)]
pub struct InputArgs {
    /// Frames to use, 0-based, END exclusive: START:END, START: or :END.
    #[arg(long, value_name = "START:END")]
    pub frames: Option<FrameRange>,
    /// Crop each frame to this rectangle of the file's pixels (left, top, width, height),
    /// e.g. to cut the black borders of simulated sequences.
    #[arg(long, value_name = "X,Y,W,H")]
    pub crop: Option<Crop>,
    /// Downscale frames by this factor in (0, 1] before processing (after cropping).
    #[arg(long, value_name = "F", default_value_t = 1.0)]
    pub scale: f64,
}

impl InputArgs {
    pub fn read_options(&self) -> ReadOptions {
        ReadOptions {
            frames: self.frames.unwrap_or_default(),
            crop: self.crop,
            scale: self.scale,
        }
    }

    /// Opens `path` with these options; errors are bad input (exit code 2).
    #[allow(dead_code)]
    pub fn open(&self, path: &Path) -> anyhow::Result<Sequence> {
        Ok(Sequence::open(path, &self.read_options())?)
    }
}

/// The output folder option.
#[derive(Args, Debug, Clone)]
pub struct OutArgs {
    /// Folder to write into (created if missing; never an input folder).
    #[arg(long, short, value_name = "DIR")]
    pub out: PathBuf,
}

impl OutArgs {
    /// Creates the folder, refusing one that is or lies inside an input folder.
    #[allow(dead_code)]
    pub fn prepare(&self, inputs: &[&Path]) -> anyhow::Result<PathBuf> {
        Ok(shimmer::io::prepare_out_dir(&self.out, inputs)?)
    }
}

/// An error that is the user's input's fault: exit code 2.
#[derive(Debug)]
pub struct BadInput(pub String);

impl std::fmt::Display for BadInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for BadInput {}

/// A bad-input error (exit code 2) with this message.
#[allow(dead_code)]
pub fn bad_input(msg: impl Into<String>) -> anyhow::Error {
    BadInput(msg.into()).into()
}

/// The exit code for an error: 2 when its cause is bad input (a [`BadInput`], or a library
/// error that describes the input or the parameters), 1 for a failure while working (an
/// operating-system error while writing, say).
pub fn exit_code(e: &anyhow::Error) -> u8 {
    for cause in e.chain() {
        if cause.is::<BadInput>() {
            return 2;
        }
        if cause.is::<shimmer::flow::Error>() {
            // Every flow error describes the frames or the parameters.
            return 2;
        }
        // Every simulator error describes a parameter or an input.
        if cause.is::<shimmer::simulate::Error>() {
            return 2;
        }
        // Every curvelet plan error is a shape or parameter problem.
        if cause.is::<shimmer::decompose::curvelet::Error>() {
            return 2;
        }
        if let Some(io) = cause.downcast_ref::<shimmer::io::Error>() {
            return match io {
                shimmer::io::Error::Io { .. } => 1,
                _ => 2,
            };
        }
        // Every error of these stages describes a parameter or the input data.
        if cause.is::<shimmer::detect::Error>()
            || cause.is::<shimmer::track::Error>()
            || cause.is::<shimmer::metrics::Error>()
            || cause.is::<shimmer::motion::Error>()
            || cause.is::<shimmer::decompose::Error>()
            || cause.is::<shimmer::pipeline::Error>()
            || cause.is::<shimmer::pipeline::shard::Error>()
            || cause.is::<shimmer::pipeline::merge::Error>()
        {
            return 2;
        }
    }
    1
}

/// The error and its causes on one line (`outer: inner: root`), without repeating a cause
/// whose text the outer message already holds.
pub fn one_line(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let s = cause.to_string();
        if !out.contains(&s) {
            if !out.is_empty() {
                out.push_str(": ");
            }
            out.push_str(&s);
        }
    }
    out.replace('\n', " ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curvelet_plan_errors_exit_with_2() {
        let e = shimmer::decompose::Curvelet3d::new((8, 64, 64), &Default::default()).unwrap_err();
        assert_eq!(exit_code(&anyhow::Error::new(e).context("decompose")), 2);
    }
}

/// Camera-motion models (`--camera`).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum CameraArg {
    /// Gaussian low-pass of each component, σ = 1/7 of each side (the paper's default).
    Gaussian,
    /// Rigid motion of eq. 1 fitted in closed form (Algorithm 1).
    Analytic,
    /// Least-squares quadratic of the low-passed flow on inlier pixels.
    Polynomial,
    /// The Gaussian low-pass fitted inside each region bounded by steps of the flow (near
    /// layers: poles, billboards), the background's elsewhere ([camera.segments]).
    Segmented,
    /// No camera motion.
    None,
}

impl From<CameraArg> for shimmer::motion::CameraModel {
    fn from(c: CameraArg) -> Self {
        use shimmer::motion::CameraModel as M;
        match c {
            CameraArg::Gaussian => M::Gaussian,
            CameraArg::Analytic => M::Analytic,
            CameraArg::Polynomial => M::Polynomial,
            CameraArg::Segmented => M::Segmented,
            CameraArg::None => M::None,
        }
    }
}

/// Decomposition frames (`--transform`).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum TransformArg {
    /// 3-D curvelets (FDCT via wrapping) over (t, y, x): the paper's best method.
    Curvelet3d,
    /// 2-D curvelets of each frame.
    Curvelet2d,
    /// 3-D wavelet transform over (t, y, x) (the paper's wavelet method).
    Wavelet3d,
    /// 2-D wavelet transform per frame ⊗ 1-D along time (keeps spatial scales on short clips).
    Wavelet2d1d,
    /// Causal: each field with the `history − 1` before it (2-D wavelets ⊗ Haar in time), no
    /// windows: the real-time preset's
    Causal,
    /// No decomposition.
    None,
}

impl From<TransformArg> for shimmer::pipeline::TransformChoice {
    fn from(t: TransformArg) -> Self {
        use shimmer::pipeline::TransformChoice as T;
        match t {
            TransformArg::Curvelet3d => T::Curvelet3d,
            TransformArg::Curvelet2d => T::Curvelet2d,
            TransformArg::Wavelet3d => T::Wavelet3d,
            TransformArg::Wavelet2d1d => T::Wavelet2d1d,
            TransformArg::Causal => T::Causal,
            TransformArg::None => T::None,
        }
    }
}

/// The memory this process may still use, bytes, when it can be told: the least of
/// `MemAvailable` (`/proc/meminfo`), the cgroup's limit less its use (`memory.max` −
/// `memory.current`, cgroup v2: a Slurm job's `--mem`, a container's limit) and
/// `SHIMMER_MEMORY_LIMIT` (bytes, or with a `K`, `M` or `G` suffix, powers of 1024), which a
/// user sets to keep a run below what the machine has.
pub fn memory_available() -> anyhow::Result<Option<u64>> {
    let mut least: Option<u64> = None;
    let mut take = |v: u64| least = Some(least.map_or(v, |l| l.min(v)));
    if let Ok(text) = std::env::var("SHIMMER_MEMORY_LIMIT") {
        take(parse_bytes(&text).ok_or_else(|| {
            bad_input(format!(
                "SHIMMER_MEMORY_LIMIT={text:?}: expected bytes, or a number with K, M or G (e.g. 8G)"
            ))
        })?);
    }
    if let Ok(info) = std::fs::read_to_string("/proc/meminfo") {
        if let Some(kib) = info
            .lines()
            .find_map(|l| l.strip_prefix("MemAvailable:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        {
            take(kib * 1024);
        }
    }
    let cg = |f: &str| {
        std::fs::read_to_string(Path::new("/sys/fs/cgroup").join(f))
            .ok()
            .and_then(|t| t.trim().parse::<u64>().ok())
    };
    if let (Some(max), Some(current)) = (cg("memory.max"), cg("memory.current")) {
        take(max.saturating_sub(current));
    }
    Ok(least)
}

/// `123`, `64K`, `512M`, `8G` (powers of 1024; `k`, `m`, `g` too, and a trailing `B`).
pub fn parse_bytes(text: &str) -> Option<u64> {
    let t = text.trim().trim_end_matches(['B', 'b']);
    let (num, unit) = match t.char_indices().last()? {
        (i, c) if c.is_ascii_alphabetic() => (&t[..i], c.to_ascii_uppercase()),
        _ => (t, ' '),
    };
    let scale: u64 = match unit {
        ' ' => 1,
        'K' => 1 << 10,
        'M' => 1 << 20,
        'G' => 1 << 30,
        _ => return None,
    };
    let v: f64 = num.trim().parse().ok()?;
    (v.is_finite() && v >= 0.0).then_some((v * scale as f64) as u64)
}

#[cfg(test)]
mod memory_tests {
    #[test]
    fn sizes_parse_in_powers_of_1024() {
        use super::parse_bytes;
        assert_eq!(parse_bytes("123"), Some(123));
        assert_eq!(parse_bytes("64K"), Some(65_536));
        assert_eq!(parse_bytes("1.5g"), Some(1_610_612_736));
        assert_eq!(parse_bytes("512MB"), Some(536_870_912));
        for bad in ["", "G", "-1G", "8T", "lots"] {
            assert_eq!(parse_bytes(bad), None, "{bad}");
        }
    }
}
