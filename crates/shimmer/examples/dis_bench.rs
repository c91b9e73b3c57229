//! Times shimmer's DIS flow at OpenCV's presets on the Middlebury pairs and scores it; the
//! Rust side of `bench/dis_compare.py`.
//!
//! ```text
//! RAYON_NUM_THREADS=1 cargo run --release -p shimmer --example dis_bench -- \
//!     [--preset ultrafast|fast|medium|all] [--data DIR] [--repeat N] [--json]
//! ```
//!
//! `DIR` holds one folder per sequence with `frame10.png`, `frame11.png` and `flow10.flo`
//! (default: `../shared/data/flow/middlebury` from the workspace root). Every pair is read
//! first; then each pair's solve alone is timed (wall clock, rayon's threads), `N` times
//! (default 5), and the fastest run counts.

use std::path::PathBuf;
use std::time::Instant;

use shimmer::flow::{flow_accuracy, Dis, DisParams, DisPreset};
use shimmer::io::flo::read_flo;
use shimmer::io::read_image;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // The allocator setting the `shimmer` command and the Python module make at start, so
    // the solves here allocate as they do there (freed planes reused, not mapped anew).
    shimmer::pipeline::return_large_blocks();
    let mut presets = vec![DisPreset::UltraFast, DisPreset::Fast, DisPreset::Medium];
    let mut data = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/flow/middlebury");
    let mut json = false;
    let mut repeat = 5usize;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--preset" => {
                presets = match args.next().as_deref() {
                    Some("ultrafast") => vec![DisPreset::UltraFast],
                    Some("fast") => vec![DisPreset::Fast],
                    Some("medium") => vec![DisPreset::Medium],
                    Some("all") => presets,
                    other => return Err(format!("--preset ultrafast|fast|medium|all, not {other:?}").into()),
                }
            }
            "--data" => data = args.next().ok_or("--data needs a folder")?.into(),
            "--repeat" => repeat = args.next().ok_or("--repeat needs a count")?.parse()?,
            "--json" => json = true,
            other => return Err(format!("unknown argument {other:?}").into()),
        }
    }
    let repeat = repeat.max(1);
    let mut seqs: Vec<PathBuf> = std::fs::read_dir(&data)
        .map_err(|e| format!("{}: {e}", data.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("flow10.flo").is_file())
        .collect();
    seqs.sort();
    let mut pairs = Vec::new();
    for s in &seqs {
        let name = s.file_name().unwrap_or_default().to_string_lossy().into_owned();
        let i0 = read_image(&s.join("frame10.png"))?.image;
        let i1 = read_image(&s.join("frame11.png"))?.image;
        pairs.push((name, i0, i1, read_flo(&s.join("flow10.flo"))?));
    }
    let threads = rayon::current_num_threads();
    let mut out = Vec::new();
    for preset in presets {
        let solver = Dis::new(DisParams::preset(preset))?;
        let (mut total, mut sum_epe) = (0.0f64, 0.0f64);
        let mut rows = Vec::new();
        for (name, i0, i1, truth) in &pairs {
            let mut best = f64::INFINITY;
            let mut flow = None;
            for _ in 0..repeat {
                let t = Instant::now();
                let f = solver.compute(i0, i1)?;
                best = best.min(t.elapsed().as_secs_f64());
                flow = Some(f);
            }
            let acc = flow_accuracy(truth, &flow.expect("repeat ≥ 1"))?;
            total += best;
            sum_epe += acc.epe;
            if !json {
                println!("{preset:?} {name:<12} {:>8.2} ms  EPE {:.4}", best * 1e3, acc.epe);
            }
            rows.push(serde_json::json!({"sequence": name, "seconds": best, "epe": acc.epe, "aae": acc.aae}));
        }
        let n = pairs.len().max(1) as f64;
        if !json {
            println!(
                "{preset:?}: {} pairs, total {:.2} ms, mean EPE {:.4} ({threads} threads, best of {repeat})",
                pairs.len(),
                total * 1e3,
                sum_epe / n
            );
        }
        out.push(
            serde_json::json!({"preset": preset, "threads": threads, "repeat": repeat, "pairs": rows,
            "total_seconds": total, "mean_epe": sum_epe / n}),
        );
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    }
    Ok(())
}
