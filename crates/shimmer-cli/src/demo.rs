//! `shimmer demo`: the whole pipeline on a built-in simulated sequence, with a report: a
//! courtyard-like scene (one car-like object, hand-held camera, simulated turbulence) is
//! rendered, written as frames with its ground truth, then `detect`, `evaluate` and `compare`
//! run on it.

use std::path::PathBuf;

use shimmer::io::mot::{track_rows, MotFile};
use shimmer::io::run_record::RunRecord;
use shimmer::io::BitDepth;
use shimmer::pipeline::{Pipeline, PipelineConfig};
use shimmer::simulate::{preset, render_scene, SceneParams};

use crate::common::Context;

pub const EXAMPLES: &str = "\
Examples:
  shimmer demo                      writes shimmer-demo/ in the current folder
  shimmer demo --out /tmp/demo --seed 3";

/// `shimmer demo` options.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Folder to write into.
    #[arg(long, short, value_name = "DIR", default_value = "shimmer-demo")]
    pub out: PathBuf,
    /// Seed of the simulated scene (same seed, same sequence and results).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// The demo scene: the `courtyard1` preset (hand-held camera, simulated turbulence, one
/// object), shrunk to 160² × 40 so that the whole demo finishes in well under two minutes on
/// two cores.
pub fn demo_scene(seed: u64) -> anyhow::Result<SceneParams> {
    let mut p = preset("courtyard1")?;
    p.width = 160;
    p.height = 160;
    p.frames = 40;
    p.seed = seed;
    Ok(p)
}

pub fn run(ctx: &Context, args: Args) -> anyhow::Result<()> {
    let dir = shimmer::io::prepare_out_dir(&args.out, &[])?;
    let scene = demo_scene(args.seed)?;
    ctx.say(format!(
        "simulating a {}×{} × {} sequence (courtyard1, seed {})",
        scene.width, scene.height, scene.frames, scene.seed
    ));
    let bar = ctx.progress();
    let sim = render_scene(&scene, &bar)?;
    bar.0.finish_and_clear();
    let seq_dir = dir.join("sequence");
    crate::simulate::write_simulation(&seq_dir, &sim, BitDepth::Eight, Some("courtyard1"))?;
    let truth = MotFile::new(track_rows(&sim.tracks));

    ctx.say("running the pipeline (detect)");
    let cfg = PipelineConfig::default();
    let pipeline = Pipeline::new(cfg.clone())?;
    let mut record = RunRecord::start(serde_json::to_value(&cfg)?);
    let frames_seq = shimmer::io::Sequence::open(&seq_dir.join("frames"), &Default::default())?;
    record.inputs.push(crate::detect::fingerprint(&frames_seq)?);
    let det_dir = dir.join("detect");
    std::fs::create_dir_all(&det_dir)?;
    let (_, eval) = crate::detect::detect_frames(
        ctx,
        &det_dir,
        crate::detect::Frames {
            frames: Box::new(sim.frames.iter().cloned().map(Ok)),
            total: Some(sim.frames.len()),
            dim: sim.frames[0].dim(),
            fps: None,
            again: None,
        },
        &pipeline,
        Some(&truth),
        &mut record,
        &crate::detect::Outputs {
            save_stages: false,
            report: true,
            masks: false,
            title: "demo: courtyard1 (simulated)",
            jsonl: None,
            frame_offset: 0,
            shard_filter: None,
            checkpoints: None,
            resume: None,
            observer: None,
        },
    )?;

    ctx.say("comparing decompositions (compare)");
    let cmp_dir = dir.join("compare");
    std::fs::create_dir_all(&cmp_dir)?;
    let cmp_record = RunRecord::start(serde_json::to_value(&cfg)?);
    let rows = crate::compare::compare_and_report(
        ctx,
        &cmp_dir,
        &sim.frames,
        &cfg,
        &truth,
        cmp_record,
        "demo: comparison of decompositions",
    )?;

    if let Some(e) = eval {
        let r = &e.paper.rates;
        println!(
            "detect (default pipeline): F1 {:.3}  PPV {:.3}  FNR {:.3}  MOTA {:.3}  IDF1 {:.3}",
            r.f1, r.ppv, r.fnr, e.mot.mota, e.mot.idf1
        );
    }
    println!();
    print!("{}", crate::compare::markdown(&crate::compare::table(&rows)));
    println!();
    println!("simulated sequence and ground truth: {}", seq_dir.display());
    println!(
        "report:                              {}",
        det_dir.join("report.html").display()
    );
    println!(
        "comparison:                          {}",
        cmp_dir.join("compare.md").display()
    );
    Ok(())
}
