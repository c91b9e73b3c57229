//! What `shimmer eval` writes: `eval.md`, `eval.json`, `eval.html`, and the bounds check.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;
use shimmer::io::write_bytes_atomic;
use shimmer::metrics::Evaluation;
use shimmer::pipeline::PipelineConfig;

use super::{CaseResult, Kind, Split};

/// The HOTA family into a case's scores.
pub fn hota_into(e: &Evaluation, put: &mut impl FnMut(&str, f64)) {
    let h = &e.hota;
    put("hota", h.hota);
    put("deta", h.det_a);
    put("assa", h.ass_a);
    put("loca", h.loc_a);
}

/// Mean, median and minimum of one score over a split's cases.
#[derive(Debug, Clone, Serialize)]
pub struct Stat {
    pub mean: f64,
    pub median: f64,
    pub min: f64,
    pub cases: usize,
}

impl Stat {
    fn of(mut v: Vec<f64>) -> Option<Stat> {
        v.retain(|x| x.is_finite());
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            (v[n / 2 - 1] + v[n / 2]) / 2.0
        };
        Some(Stat {
            mean: v.iter().sum::<f64>() / n as f64,
            median,
            min: v[0],
            cases: n,
        })
    }
}

/// Per split and kind, each score's statistics over the cases.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// split → kind → score → statistics.
    pub splits: BTreeMap<String, BTreeMap<String, BTreeMap<String, Stat>>>,
}

impl Summary {
    pub fn of(results: &[CaseResult]) -> Summary {
        let mut groups: BTreeMap<(Split, &str), Vec<&CaseResult>> = BTreeMap::new();
        for r in results {
            groups.entry((r.split, kind_name(r.kind))).or_default().push(r);
        }
        let mut splits: BTreeMap<String, BTreeMap<String, BTreeMap<String, Stat>>> = BTreeMap::new();
        for ((split, kind), rs) in groups {
            let mut names: Vec<&String> = rs.iter().flat_map(|r| r.scores.keys()).collect();
            names.sort();
            names.dedup();
            let stats = names
                .into_iter()
                .filter_map(|n| {
                    Stat::of(rs.iter().filter_map(|r| r.scores.get(n).copied()).collect()).map(|s| (n.clone(), s))
                })
                .collect();
            splits
                .entry(split.name().to_string())
                .or_default()
                .insert(kind.to_string(), stats);
        }
        Summary { splits }
    }

    fn get(&self, split: Split, kind: Kind, score: &str) -> Option<&Stat> {
        self.splits.get(split.name())?.get(kind_name(kind))?.get(score)
    }
}

fn kind_name(k: Kind) -> &'static str {
    match k {
        Kind::Objects => "objects",
        Kind::Still => "still",
    }
}

fn num(x: Option<f64>) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v:.3}"),
        _ => "–".into(),
    }
}

/// A case's headline in one line.
pub fn one_line(r: &CaseResult) -> String {
    let s = |k: &str| num(r.scores.get(k).copied());
    match r.kind {
        Kind::Objects => format!(
            "F1 {} (per-frame {})  MOTA {}  IDF1 {}  HOTA {}  mIoU {}  {} track(s)  {:.1} s",
            s("f1"),
            s("frame_f1"),
            s("mota"),
            s("idf1"),
            s("hota"),
            s("miou"),
            r.tracks,
            r.seconds
        ),
        Kind::Still => format!(
            "{} track box(es) per frame, {} track(s)  {:.1} s",
            s("boxes_per_frame"),
            r.tracks,
            r.seconds
        ),
    }
}

const OBJECT_COLUMNS: &[(&str, &str)] = &[
    ("F1", "f1"),
    ("F1 per frame", "frame_f1"),
    ("PPV", "ppv"),
    ("FNR", "fnr"),
    ("MOTA", "mota"),
    ("MOTP", "motp"),
    ("IDF1", "idf1"),
    ("HOTA", "hota"),
    ("DetA", "deta"),
    ("AssA", "assa"),
    ("LocA", "loca"),
    ("mIoU", "miou"),
    ("mDice", "mdice"),
    ("cam EPE near", "camera_epe_near"),
    ("cam EPE far", "camera_epe_far"),
];

/// The tables: per split, the objects cases then the still cases, each followed by its mean,
/// median and minimum.
pub fn markdown(manifest: &Path, results: &[CaseResult], summary: &Summary) -> String {
    let mut out = format!(
        "# shimmer eval: {}\n\nF1, PPV, FNR: the paper's scores pooled over the frames (centre in box); \
         F1 per frame: the paper's convention (each frame's F1, averaged); MOTA, IDF1 at IoU ≥ 0.5; \
         MOTP: py-motmetrics' mean 1 − IoU of the matched boxes (lower is tighter); HOTA, DetA, \
         AssA, LocA as trackeval; mIoU, mDice of the reported tracks' regions where the \
         case has masks; cam EPE near / far: the camera model's mean end-point error (px) against the \
         simulator's camera-induced flow inside the near layer / on the background, objects left \
         out (simulated cases). Still cases: reported track boxes per frame (nothing moves).\n",
        manifest.display()
    );
    for split in [Split::Tune, Split::Heldout] {
        let objects: Vec<&CaseResult> = results
            .iter()
            .filter(|r| r.split == split && r.kind == Kind::Objects)
            .collect();
        let still: Vec<&CaseResult> = results
            .iter()
            .filter(|r| r.split == split && r.kind == Kind::Still)
            .collect();
        if objects.is_empty() && still.is_empty() {
            continue;
        }
        out.push_str(&format!("\n## Split `{}`\n", split.name()));
        if !objects.is_empty() {
            out.push_str("\n| case | frames × size |");
            for (h, _) in OBJECT_COLUMNS {
                out.push_str(&format!(" {h} |"));
            }
            out.push_str(" tracks | s | MiB |\n| --- | --- |");
            out.push_str(&" --- |".repeat(OBJECT_COLUMNS.len() + 3));
            out.push('\n');
            for r in &objects {
                out.push_str(&format!(
                    "| {} | {}×{}×{} |",
                    r.name, r.shape[0], r.shape[2], r.shape[1]
                ));
                for (_, k) in OBJECT_COLUMNS {
                    out.push_str(&format!(" {} |", num(r.scores.get(*k).copied())));
                }
                out.push_str(&format!(
                    " {} | {:.1} | {} |\n",
                    r.tracks,
                    r.seconds,
                    r.peak_mib.map_or("–".into(), |m| format!("{m:.0}"))
                ));
            }
            for (label, pick) in [("mean", 0usize), ("median", 1), ("min", 2)] {
                out.push_str(&format!("| **{label}** | |"));
                for (_, k) in OBJECT_COLUMNS {
                    let v = summary
                        .get(split, Kind::Objects, k)
                        .map(|s| [s.mean, s.median, s.min][pick]);
                    out.push_str(&format!(" {} |", num(v)));
                }
                out.push_str(" | | |\n");
            }
        }
        if !still.is_empty() {
            out.push_str("\n| still case | frames × size | track boxes per frame | tracks | s | MiB |\n");
            out.push_str("| --- | --- | --- | --- | --- | --- |\n");
            for r in &still {
                out.push_str(&format!(
                    "| {} | {}×{}×{} | {} | {} | {:.1} | {} |\n",
                    r.name,
                    r.shape[0],
                    r.shape[2],
                    r.shape[1],
                    num(r.scores.get("boxes_per_frame").copied()),
                    r.tracks,
                    r.seconds,
                    r.peak_mib.map_or("–".into(), |m| format!("{m:.0}"))
                ));
            }
            if let Some(s) = summary.get(split, Kind::Still, "boxes_per_frame") {
                out.push_str(&format!(
                    "| **mean / median / max** | | {} / {} / {} | | | |\n",
                    num(Some(s.mean)),
                    num(Some(s.median)),
                    num(still
                        .iter()
                        .filter_map(|r| r.scores.get("boxes_per_frame").copied())
                        .reduce(f64::max))
                ));
            }
        }
    }
    out
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `eval.html`: a row per case with its tracks figure as a thumbnail.
fn html(manifest: &Path, results: &[CaseResult]) -> String {
    let mut rows = String::new();
    for r in results {
        rows.push_str(&format!(
            "<tr><td><a href=\"cases/{n}/tracks.png\"><img src=\"cases/{n}/tracks.png\" alt=\"tracks of {n}\" loading=\"lazy\"></a></td>\
             <td><b>{n}</b><br>{split}, {kind}<br>{f}×{w}×{h}</td><td>{line}</td></tr>\n",
            n = escape(&r.name),
            split = r.split.name(),
            kind = kind_name(r.kind),
            f = r.shape[0],
            w = r.shape[2],
            h = r.shape[1],
            line = escape(&one_line(r)),
        ));
    }
    format!(
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>shimmer eval: {m}</title>\n\
         <style>body{{font-family:system-ui,sans-serif;margin:1.5em;color:#222}}table{{border-collapse:collapse}}\
         td{{border-bottom:1px solid #ddd;padding:6px 10px;vertical-align:top}}img{{width:160px;image-rendering:pixelated}}</style>\n\
         </head><body>\n<h1>shimmer eval</h1>\n<p>{m}: {n} case(s). Tables: <a href=\"eval.md\">eval.md</a>, \
         <a href=\"eval.json\">eval.json</a>.</p>\n<table>\n{rows}</table>\n</body></html>\n",
        m = escape(&manifest.display().to_string()),
        n = results.len(),
    )
}

/// Writes `eval.md`, `eval.json` and `eval.html` into `dir`, atomically.
pub fn write_all(
    dir: &Path,
    manifest: &Path,
    cfg: &PipelineConfig,
    results: &[CaseResult],
    summary: &Summary,
) -> anyhow::Result<()> {
    write_bytes_atomic(&dir.join("eval.md"), markdown(manifest, results, summary).as_bytes())?;
    let json = serde_json::json!({
        "manifest": manifest,
        "shimmer_version": env!("CARGO_PKG_VERSION"),
        "config": cfg,
        "cases": results,
        "splits": summary.splits,
    });
    let mut text = serde_json::to_string_pretty(&json)?;
    text.push('\n');
    write_bytes_atomic(&dir.join("eval.json"), text.as_bytes())?;
    write_bytes_atomic(&dir.join("eval.html"), html(manifest, results).as_bytes())?;
    Ok(())
}

/// The bounds that the results break, each as a phrase.
pub fn failures(
    results: &[CaseResult],
    summary: &Summary,
    split_mean: Option<f64>,
    case_min: Option<f64>,
    boxes_max: Option<f64>,
) -> Vec<String> {
    let mut out = Vec::new();
    if let Some(b) = split_mean {
        for split in [Split::Tune, Split::Heldout] {
            if let Some(s) = summary.get(split, Kind::Objects, "f1") {
                if s.mean < b {
                    out.push(format!("split {} mean F1 {:.3} < {b}", split.name(), s.mean));
                }
            }
        }
    }
    for r in results {
        match r.kind {
            Kind::Objects => {
                let f1 = r.scores.get("f1").copied().unwrap_or(f64::NAN);
                if case_min.is_some_and(|b| f1.is_nan() || f1 < b) {
                    out.push(format!("{} F1 {:.3} < {}", r.name, f1, case_min.unwrap_or(0.0)));
                }
            }
            Kind::Still => {
                let v = r.scores.get("boxes_per_frame").copied().unwrap_or(f64::NAN);
                if boxes_max.is_some_and(|b| v.is_nan() || v > b) {
                    out.push(format!(
                        "{} {:.3} track boxes per frame > {}",
                        r.name,
                        v,
                        boxes_max.unwrap_or(0.0)
                    ));
                }
            }
        }
    }
    out
}
