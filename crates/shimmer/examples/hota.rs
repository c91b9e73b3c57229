//! Prints shimmer's HOTA scores of one MOTChallenge prediction file against its ground truth,
//! as JSON (for `bench/hota_compare.py`).
//!
//! ```text
//! cargo run --release -p shimmer --example hota -- GT.txt TEST.txt
//! ```
//!
//! The JSON is [`shimmer::metrics::HotaScores`] with one more field, `seconds`: the wall time
//! from reading the two files to the scores (file reading and parsing included).

use std::path::PathBuf;
use std::time::Instant;

use shimmer::io::mot::read_mot;
use shimmer::metrics::hota_scores;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [truth, pred] = args.as_slice() else {
        return Err("usage: hota GT.txt TEST.txt".into());
    };
    let start = Instant::now();
    let (truth, pred) = (read_mot(truth)?, read_mot(pred)?);
    let scores = hota_scores(&truth.rows, &pred.rows);
    let seconds = start.elapsed().as_secs_f64();
    let mut json = serde_json::to_value(&scores)?;
    json["seconds"] = seconds.into();
    println!("{json}");
    Ok(())
}
