//! `shimmer evaluate`: scores of a MOTChallenge file of predictions against ground truth.

use std::path::PathBuf;

use clap::ValueEnum;
use serde::Serialize;
use shimmer::io::mot::read_mot;
use shimmer::metrics::{evaluate, DontCare, Evaluation, MotParams};

use crate::common::Context;

pub const EXAMPLES: &str = "\
Examples:
  shimmer evaluate --truth gt.txt --pred run/tracks.txt
  shimmer evaluate --truth gt.txt --pred run/detections.txt --json > scores.json
  shimmer evaluate --truth gt.txt --pred tracks.txt --min-iou 0.3 --dont-care drop

Both files are MOTChallenge text (frame,id,left,top,width,height,conf,x,y,z; frames 1-based).
Paper scores: a prediction is a true positive when its centre lies in a ground-truth box, one to
one. CLEAR-MOT and identity scores follow py-motmetrics 1.4. Ground-truth rows with conf = 0 are
don't-care regions.";

/// What the CLEAR-MOT scores do with ground-truth rows of conf = 0.
#[derive(ValueEnum, Debug, Clone, Copy)]
pub enum DontCareArg {
    /// Not objects; predictions centred in them are dropped unless they match an object.
    Ignore,
    /// Removed; predictions on them are false positives (py-motmetrics' eval_motchallenge).
    Drop,
    /// Objects like any other (py-motmetrics' loadtxt default).
    Keep,
}

impl From<DontCareArg> for DontCare {
    fn from(a: DontCareArg) -> Self {
        match a {
            DontCareArg::Ignore => DontCare::Ignore,
            DontCareArg::Drop => DontCare::Drop,
            DontCareArg::Keep => DontCare::Keep,
        }
    }
}

/// `shimmer evaluate` options.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Ground-truth MOTChallenge file.
    #[arg(long, value_name = "GT.txt")]
    pub truth: PathBuf,
    /// Predicted MOTChallenge file (tracks, or detections with id -1).
    #[arg(long, value_name = "TRACKS.txt")]
    pub pred: PathBuf,
    /// Smallest IoU for a CLEAR-MOT match, in (0, 1].
    #[arg(long, value_name = "IOU", default_value_t = 0.5)]
    pub min_iou: f64,
    /// Ground-truth rows with conf = 0 in the CLEAR-MOT scores (the paper's scores always
    /// ignore them).
    #[arg(long, value_enum, default_value_t = DontCareArg::Ignore)]
    pub dont_care: DontCareArg,
    /// Print machine-readable JSON (with per-frame paper scores) instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct Report<'a> {
    truth: &'a PathBuf,
    pred: &'a PathBuf,
    params: &'a MotParams,
    #[serde(flatten)]
    scores: &'a Evaluation,
}

pub fn run(_ctx: &Context, args: Args) -> anyhow::Result<()> {
    let params = MotParams {
        min_iou: args.min_iou,
        dont_care: args.dont_care.into(),
    };
    params.validate()?;
    let truth = read_mot(&args.truth)?;
    let pred = read_mot(&args.pred)?;
    let scores = evaluate(&truth.rows, &pred.rows, &params)?;
    if args.json {
        let report = Report {
            truth: &args.truth,
            pred: &args.pred,
            params: &params,
            scores: &scores,
        };
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    print!("{}", text_report(&args, &scores));
    Ok(())
}

/// A ratio with 4 decimals, or "n/a" for 0/0.
fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.4}")
    } else {
        "n/a".into()
    }
}

/// The paper's five ratios as a row of the text table (F1, FDR, PPV, ACC, FNR).
fn rates_row(r: &shimmer::metrics::Rates) -> String {
    format!(
        "| {:<6} | {:<6} | {:<6} | {:<6} | {:<6} |",
        num(r.f1),
        num(r.fdr),
        num(r.ppv),
        num(r.acc),
        num(r.fnr)
    )
}

fn text_report(args: &Args, s: &Evaluation) -> String {
    let (p, r, m) = (&s.paper.pooled, &s.paper.rates, &s.mot);
    let mut out = String::new();
    let mut line = |l: String| {
        out.push_str(&l);
        out.push('\n');
    };
    line(format!("{} against {}", args.pred.display(), args.truth.display()));
    line(String::new());
    line(format!(
        "Paper scores (centre in box, pooled over {} frames)",
        s.paper.frames.len()
    ));
    line("| F1     | FDR    | PPV    | ACC    | FNR    |".into());
    line("| ------ | ------ | ------ | ------ | ------ |".into());
    line(rates_row(r));
    let dropped = if p.dropped > 0 {
        format!(" ({} predictions dropped in don't-care regions)", p.dropped)
    } else {
        String::new()
    };
    line(format!(
        "TP {}  FP {}  FN {}{dropped}",
        p.true_positives, p.false_positives, p.false_negatives
    ));
    line(String::new());
    for (what, m) in [
        ("Per-frame means (the paper's convention)", &s.paper.frame_mean),
        (
            "As the paper's tables count (a wrong prediction is no miss)",
            &s.paper.table_mean,
        ),
    ] {
        line(format!("{what}, over {} frames", m.frames));
        line(rates_row(&m.rates));
    }
    line(String::new());
    line(format!(
        "CLEAR-MOT and identity scores (IoU ≥ {}, don't-care rows: {})",
        args.min_iou,
        args.dont_care
            .to_possible_value()
            .map_or_else(String::new, |v| v.get_name().to_string())
    ));
    line("| MOTA   | MOTP   | IDF1   | IDP    | IDR    | IDs | FP  | FN  | FM  | MT | PT | ML |".into());
    line("| ------ | ------ | ------ | ------ | ------ | --- | --- | --- | --- | -- | -- | -- |".into());
    line(format!(
        "| {:<6} | {:<6} | {:<6} | {:<6} | {:<6} | {:<3} | {:<3} | {:<3} | {:<3} | {:<2} | {:<2} | {:<2} |",
        num(m.mota),
        num(m.motp),
        num(m.idf1),
        num(m.idp),
        num(m.idr),
        m.num_switches,
        m.num_false_positives,
        m.num_misses,
        m.num_fragmentations,
        m.mostly_tracked,
        m.partially_tracked,
        m.mostly_lost
    ));
    let h = &s.hota;
    line(String::new());
    line("HOTA (trackeval 1.3.0, every row, box IoU, means over α = 0.05 … 0.95)".into());
    line("| HOTA   | DetA   | AssA   | LocA   | DetRe  | DetPr  | AssRe  | AssPr  |".into());
    line("| ------ | ------ | ------ | ------ | ------ | ------ | ------ | ------ |".into());
    line(format!(
        "| {:<6} | {:<6} | {:<6} | {:<6} | {:<6} | {:<6} | {:<6} | {:<6} |",
        num(h.hota),
        num(h.det_a),
        num(h.ass_a),
        num(h.loc_a),
        num(h.det_re),
        num(h.det_pr),
        num(h.ass_re),
        num(h.ass_pr)
    ));
    line(format!(
        "{} objects, {} ground-truth boxes, {} predicted boxes, {} frames; MOTP is 1 − IoU (lower is better)",
        m.num_unique_objects, m.num_objects, m.num_predictions, m.num_frames
    ));
    out
}
