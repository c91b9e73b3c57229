//! `shimmer compare`: the paper's comparison of decompositions on one clip, sharing one flow
//! computation: detection on the cartoon of each available frame (wavelets, and curvelets
//! once they exist) and on the compensated flow without decomposition.

use std::path::{Path, PathBuf};

use serde::Serialize;
use shimmer::core::Image;
use shimmer::io::mot::MotFile;
use shimmer::io::run_record::{RunRecord, StageTime};
use shimmer::io::write_bytes_atomic;
use shimmer::pipeline::{Pipeline, PipelineConfig, PipelineOutput, TransformChoice};
use shimmer::viz::report::Table;

use crate::common::{bad_input, Context, InputArgs, OutArgs};
use crate::detect::{eval_json, fingerprint, read_config, read_truth, write_results};

pub const EXAMPLES: &str = "\
Examples:
  shimmer compare clip/ --truth gt.txt --out cmp/
  shimmer compare clip.mp4 --truth gt.txt --out cmp/ --config my.toml";

/// `shimmer compare` options.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A folder of frames or a video file.
    pub input: PathBuf,
    /// Ground truth (MOTChallenge).
    #[arg(long, value_name = "GT.txt")]
    pub truth: PathBuf,
    #[command(flatten)]
    pub out: OutArgs,
    #[command(flatten)]
    pub read: InputArgs,
    /// A TOML file with the parameters shared by every variant (its `decompose.transform` is
    /// replaced by each variant's).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
}

/// One row of the comparison.
#[derive(Debug, Clone, Serialize)]
pub struct CompareRow {
    /// The paper's name of what detection ran on: `u_C`, `u_W`, `V_c`.
    pub flow: String,
    /// The decomposition frame.
    pub transform: String,
    /// F1, FDR, PPV, ACC, FNR.
    pub f1: f64,
    /// False discovery rate.
    pub fdr: f64,
    /// Positive predictive value.
    pub ppv: f64,
    /// Accuracy TP / (TP + FP + FN).
    pub acc: f64,
    /// False negative rate.
    pub fnr: f64,
    /// CLEAR-MOT accuracy.
    pub mota: f64,
    /// Identity F1.
    pub idf1: f64,
    /// Number of tracks reported.
    pub tracks: usize,
    /// Seconds for stages 2–6 (the flow is shared).
    pub seconds: f64,
}

/// The variants compared, in the paper's order.
pub fn variants() -> Vec<(&'static str, TransformChoice)> {
    vec![
        ("u_C", TransformChoice::Curvelet3d),
        ("u_W", TransformChoice::Wavelet3d),
        ("V_c", TransformChoice::None),
    ]
}

/// The table as text columns (also the report's table).
pub fn table(rows: &[CompareRow]) -> Table {
    Table {
        headers: [
            "Flow",
            "Transform",
            "F1",
            "FDR",
            "PPV",
            "ACC",
            "FNR",
            "MOTA",
            "IDF1",
            "tracks",
        ]
        .map(String::from)
        .to_vec(),
        rows: rows
            .iter()
            .map(|r| {
                // 0/0 ratios (no prediction at all) are undefined, not zero.
                let f = |x: f64| {
                    if x.is_nan() {
                        "–".to_string()
                    } else {
                        format!("{x:.3}")
                    }
                };
                vec![
                    r.flow.clone(),
                    r.transform.clone(),
                    f(r.f1),
                    f(r.fdr),
                    f(r.ppv),
                    f(r.acc),
                    f(r.fnr),
                    f(r.mota),
                    f(r.idf1),
                    r.tracks.to_string(),
                ]
            })
            .collect(),
    }
}

/// The table as Markdown.
pub fn markdown(t: &Table) -> String {
    let mut s = format!("| {} |\n|{}\n", t.headers.join(" | "), " --- |".repeat(t.headers.len()));
    for r in &t.rows {
        s.push_str(&format!("| {} |\n", r.join(" | ")));
    }
    s
}

/// The whole comparison of `frames` written into `dir` ([`compare_frames`], then the first
/// variant's figures, `run.json` from `record`, and `report.html` titled `title`); returns
/// the table's rows.
pub fn compare_and_report(
    ctx: &Context,
    dir: &Path,
    frames: &[Image],
    base: &PipelineConfig,
    truth: &MotFile,
    mut record: RunRecord,
    title: &str,
) -> anyhow::Result<Vec<CompareRow>> {
    let (rows, shown) = compare_frames(ctx, dir, frames, base, truth, &mut record)?;
    record.results.insert("tracks".into(), shown.tracks.len().into());
    record
        .results
        .insert("detections".into(), shown.detections.len().into());
    record
        .results
        .insert("outliers".into(), serde_json::to_value(&shown.outliers)?);
    let figures = crate::figures::write_figures(dir, frames, &shown, Some(&truth.rows))?;
    record.write(&dir.join("run.json"))?;
    crate::report::write_report(dir, title, &figures)?;
    Ok(rows)
}

/// Runs every variant on `frames` with one flow computation, writes each variant's results
/// under `dir/<flow>/`, `compare.md`, `compare.json`, and returns the rows and the output of
/// the first variant (for figures).
fn compare_frames(
    ctx: &Context,
    dir: &Path,
    frames: &[Image],
    base: &PipelineConfig,
    truth: &MotFile,
    record: &mut RunRecord,
) -> anyhow::Result<(Vec<CompareRow>, PipelineOutput)> {
    let first = Pipeline::new(base.clone()).map_err(|e| bad_input(format!("configuration: {e}")))?;
    let bar = ctx.progress();
    let (flow, flow_seconds) = first.flow(frames, &bar)?;
    record.stages.push(StageTime {
        stage: "flow".into(),
        seconds: flow_seconds,
    });
    let mut rows = Vec::new();
    let mut shown = None;
    for (name, choice) in variants() {
        let mut cfg = base.clone();
        cfg.decompose.transform = choice;
        let pipeline = Pipeline::new(cfg).map_err(|e| bad_input(format!("configuration: {e}")))?;
        let t = std::time::Instant::now();
        let out = pipeline.run_on_flow(flow.clone(), 0.0, &bar)?;
        let seconds = t.elapsed().as_secs_f64();
        record.stages.push(StageTime {
            stage: format!("variant {name}"),
            seconds,
        });
        let sub = dir.join(name);
        std::fs::create_dir_all(&sub)?;
        let eval = write_results(&sub, &out, false, Some(truth), 0)?.expect("truth was given");
        let r = &eval.paper.rates;
        rows.push(CompareRow {
            flow: name.to_string(),
            transform: format!("{choice:?}").to_lowercase(),
            f1: r.f1,
            fdr: r.fdr,
            ppv: r.ppv,
            acc: r.acc,
            fnr: r.fnr,
            mota: eval.mot.mota,
            idf1: eval.mot.idf1,
            tracks: out.tracks.len(),
            seconds,
        });
        record.results.insert(format!("metrics {name}"), eval_json(&eval));
        if shown.is_none() {
            shown = Some(out);
        }
    }
    bar.0.finish_and_clear();
    let t = table(&rows);
    write_bytes_atomic(&dir.join("compare.md"), markdown(&t).as_bytes())?;
    let mut json = serde_json::to_string_pretty(&serde_json::json!({ "rows": rows, "table": t }))?;
    json.push('\n');
    write_bytes_atomic(&dir.join("compare.json"), json.as_bytes())?;
    Ok((rows, shown.expect("at least one variant")))
}

pub fn run(ctx: &Context, args: Args) -> anyhow::Result<()> {
    let base = match &args.config {
        Some(p) => read_config(p)?,
        None => PipelineConfig::default(),
    };
    let seq = args.read.open(&args.input)?;
    seq.require_frames(shimmer::pipeline::MIN_FRAMES)?;
    let truth = read_truth(&args.truth, seq.len())?;
    let dir = args.out.prepare(&[&args.input])?;
    let mut record = RunRecord::start(serde_json::to_value(&base)?);
    record.inputs.push(fingerprint(&seq)?);
    let frames = record.time("read", || seq.read_all())?;
    let title = args
        .input
        .file_name()
        .map_or("compare".into(), |n| n.to_string_lossy().into_owned());
    let rows = compare_and_report(
        ctx,
        &dir,
        &frames,
        &base,
        &truth,
        record,
        &format!("{title}: comparison"),
    )?;
    print!("{}", markdown(&table(&rows)));
    println!("results in {}", dir.display());
    Ok(())
}
