//! The `shimmer` command: find and track moving objects in video through heat shimmer.
//!
//! `main` parses the flags (clap), runs the subcommand and maps errors to exit codes:
//! 0 success, 1 a failure while working, 2 bad usage or bad input (see [`common::exit_code`]).
//! Each subcommand lives in its own file; this is the only crate where files, flags and
//! algorithms meet.

mod annotate;
mod batch;
mod compare;
mod decompose;
mod demo;
mod detect;
mod eval;
mod evaluate;
mod figures;
mod finals;
mod flow;
mod flow_error;
mod info;
mod live;
mod loopback;
mod memory;
mod merge;
mod report;
mod resume;
mod shard;
mod watch;

use std::process::ExitCode;

// Shared with the library target (so that fuzz targets and tests reach the parsers); the
// subcommands refer to them as `crate::common` and `crate::simulate`.
use shimmer_cli::{common, simulate};

use clap::{Parser, Subcommand};

const EXAMPLES: &str = "\
Examples:
  shimmer demo                                   the whole pipeline on a simulated sequence
  shimmer info clip/                             frames, size and bit depth of a folder of frames
  shimmer info street.mp4 --json                 the same for a video, as JSON
  shimmer evaluate --truth gt.txt --pred t.txt   scores of tracks against ground truth
  shimmer eval eval/heldout.toml --out h/        the pipeline on every case of a manifest
  shimmer detect long.mp4 --shard 2/8 --out s/2  one shard of a long video (a cluster task)
  shimmer merge s/* --out merged/                join the shards into one run
  shimmer annotate clip/ --out gt.txt            make ground truth in a browser
  shimmer watch clip.mp4                         the pipeline live in a browser
  shimmer flow clip/ --out run --color           optical flow (TV-L1) with colour pictures
  shimmer flow-error --truth gt.flo run/flow/000001.flo   endpoint and angular error
  shimmer simulate scene --preset courtyard1 --out sim/c1
                                                 a 512² × 100 sequence with its ground truth
  shimmer help info                              one subcommand's options and examples

Frames come from a folder of PNG/TIFF/JPEG images (in natural order of their names) or a
video (MP4, AVI, MOV, MKV, OGG/OGV; needs the ffmpeg program). Exit codes: 0 success,
1 failure while working, 2 bad usage or bad input.";

/// Find and track moving objects in video shot through atmospheric turbulence.
#[derive(Parser)]
#[command(name = "shimmer", version, about, after_help = EXAMPLES, propagate_version = true)]
struct Cli {
    #[command(flatten)]
    global: common::GlobalArgs,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The whole pipeline on a built-in simulated sequence, with a report (start here).
    #[command(after_help = demo::EXAMPLES)]
    Demo(demo::Args),
    /// Run the paper's pipeline on a clip: tracks, detections, figures and a report.
    #[command(after_help = detect::EXAMPLES)]
    Detect(detect::Args),
    /// Compare decompositions (cartoon of wavelets/curvelets vs. the compensated flow) on a clip.
    #[command(after_help = compare::EXAMPLES)]
    Compare(compare::Args),
    /// Run the pipeline on every case of a manifest (tune and held-out splits) and score it.
    #[command(after_help = eval::EXAMPLES)]
    Eval(eval::Args),
    /// Join the shards of a video (`detect --shard`) into one run, or of a batch into its table.
    #[command(after_help = merge::EXAMPLES)]
    Merge(merge::Args),
    /// Run one shard of a manifest's cases (`--shard I/N`), each as `shimmer eval` runs it.
    #[command(after_help = batch::EXAMPLES)]
    Batch(batch::Args),
    /// Score predicted boxes or tracks against ground truth (paper scores, CLEAR-MOT, IDF1).
    #[command(after_help = evaluate::EXAMPLES)]
    Evaluate(evaluate::Args),
    /// Dense optical flow between consecutive frames (TV-L1, Horn–Schunck or DIS), as .flo files.
    #[command(after_help = flow::EXAMPLES)]
    Flow(flow::Args),
    /// Endpoint and angular error of .flo flow fields against ground truth.
    #[command(after_help = flow_error::EXAMPLES)]
    FlowError(flow_error::Args),
    /// Make ground truth in a browser: click object centres on keyframes, boxes are interpolated.
    #[command(after_help = annotate::EXAMPLES)]
    Annotate(annotate::Args),
    /// Rebuild a run folder's report.html from what it holds.
    #[command(after_help = report::EXAMPLES)]
    Report(report::Args),
    /// Describe a sequence (frames, size, bit depth, frame rate) or a .flo flow file.
    #[command(after_help = info::EXAMPLES)]
    Info(info::Args),
    /// Make sequences with known ground truth: degrade a clip by turbulence, or synthesise one.
    #[command(after_help = simulate::EXAMPLES)]
    Simulate(simulate::Args),
    /// Subtract camera motion from a folder of .flo flow fields, repair outlier frames, and
    /// split the rest into cartoon (coherent motion) and texture (turbulence).
    #[command(after_help = decompose::EXAMPLES)]
    Decompose(decompose::Args),
    /// Watch the pipeline live in a browser: annotated frames, tracks, frames per second and
    /// latency, from a clip, a video or a camera's stream on standard input.
    #[command(after_help = watch::EXAMPLES)]
    Watch(watch::Args),
}

fn main() -> ExitCode {
    // Before any other thread exists: freed planes go back to the system (bench/README.md, "1080p").
    shimmer::pipeline::return_large_blocks();
    let cli = Cli::parse();
    let ctx = common::Context::new(&cli.global);
    let result = match cli.command {
        Command::Demo(args) => demo::run(&ctx, args),
        Command::Detect(args) => detect::run(&ctx, args),
        Command::Compare(args) => compare::run(&ctx, args),
        Command::Eval(args) => eval::run(&ctx, args),
        Command::Merge(args) => merge::run(&ctx, args),
        Command::Batch(args) => batch::run(&ctx, args),
        Command::Evaluate(args) => evaluate::run(&ctx, args),
        Command::Flow(args) => flow::run(&ctx, args),
        Command::FlowError(args) => flow_error::run(&ctx, args),
        Command::Annotate(args) => annotate::run(&ctx, args),
        Command::Report(args) => report::run(&ctx, args),
        Command::Info(args) => info::run(&ctx, args),
        Command::Simulate(args) => simulate::run(&ctx, args),
        Command::Decompose(args) => decompose::run(&ctx, args),
        Command::Watch(args) => watch::run(&ctx, args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", common::one_line(&e));
            ExitCode::from(common::exit_code(&e))
        }
    }
}
