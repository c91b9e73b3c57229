//! Timing of detection, tracking and scoring (not a test; run by `bench/detect_track.sh`).
//!
//! `cargo bench -p shimmer --bench detect_track -- OUT_DIR [DATA_DIR]` builds a 100 × 512 × 512
//! flow volume (residual noise, each component uniform in ±0.3 px, and four moving objects),
//! times `detect_volume`, `track_detections` and `evaluate` (on TUD-Stadtmitte from DATA_DIR's
//! `mot_reference`, when present; with the files already read, and again reading them inside
//! the timer), on rayon's thread count (`RAYON_NUM_THREADS`; the script runs 1 and 2), and writes to OUT_DIR the magnitudes (`mag.f32`, raw
//! little-endian `T × H × W`) and `rust.json` (timings, detections), so that the peer script
//! can check its detections against ours and time the same work.

use std::path::PathBuf;
use std::time::Instant;

use ndarray::Array3;
use shimmer::core::{Complex, FlowVolume};
use shimmer::detect::{detect_volume, DetectParams};
use shimmer::io::mot::read_mot;
use shimmer::metrics::{evaluate, MotParams};
use shimmer::track::{track_detections, TrackerParams};

const T: usize = 100;
const H: usize = 512;
const W: usize = 512;

struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32) / (1u64 << 23) as f32 - 1.0
    }
}

fn volume() -> FlowVolume {
    let mut rng = Lcg(5);
    let mut data = Array3::from_shape_fn((T, H, W), |_| Complex::new(0.3 * rng.next(), 0.3 * rng.next()));
    // (x0, y0, vx, vy, radius): disks moving across the frame.
    let objects = [
        (40.0, 100.0, 3.0, 0.5, 10.0),
        (450.0, 200.0, -2.5, 1.0, 7.0),
        (250.0, 450.0, 0.5, -2.0, 12.0),
        (100.0, 300.0, 2.0, 2.0, 5.0),
    ];
    for k in 0..T {
        let kf = k as f64;
        for &(x0, y0, vx, vy, r) in &objects {
            let (cx, cy) = (x0 + vx * kf, y0 + vy * kf);
            let flow = Complex::new(vx as f32, vy as f32);
            let (r0, r1) = (
                (cy - r).floor().max(0.0) as usize,
                ((cy + r).ceil() as usize).min(H - 1),
            );
            let (c0, c1) = (
                (cx - r).floor().max(0.0) as usize,
                ((cx + r).ceil() as usize).min(W - 1),
            );
            for row in r0..=r1 {
                for col in c0..=c1 {
                    let (dx, dy) = (col as f64 + 0.5 - cx, row as f64 + 0.5 - cy);
                    if dx * dx + dy * dy <= r * r {
                        data[[k, row, col]] = flow;
                    }
                }
            }
        }
    }
    FlowVolume::from_complex(data)
}

/// Median of `n` timed runs, in seconds, and the last result.
fn time<R>(n: usize, mut f: impl FnMut() -> R) -> (f64, R) {
    let mut times = Vec::new();
    let mut out = None;
    for _ in 0..n {
        let t = Instant::now();
        out = Some(f());
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    (times[n / 2], out.expect("n ≥ 1"))
}

fn main() {
    // `cargo bench` passes `--bench`; keep the positional arguments only.
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let out = PathBuf::from(args.first().map_or("bench/out/detect_track", String::as_str));
    let data = PathBuf::from(args.get(1).map_or("../shared/data", String::as_str));
    std::fs::create_dir_all(&out).expect("output folder");

    let flows = volume();
    let mag = flows.magnitude();
    let raw: Vec<u8> = mag.iter().flat_map(|m| m.to_le_bytes()).collect();
    std::fs::write(out.join("mag.f32"), raw).expect("write magnitudes");

    let params = DetectParams::default();
    let (t_detect, found) = time(3, || detect_volume(&flows, &params).expect("valid input"));
    let (t_track, tracks) = time(3, || {
        track_detections(&found.detections, T, &TrackerParams::default(), None).expect("valid input")
    });
    let stadtmitte = data.join("mot_reference/TUD-Stadtmitte");
    // Scoring timed twice: with both files already read (the timer covers `evaluate` alone),
    // and reading them inside the timer.
    let (t_eval, t_eval_loading) = if stadtmitte.is_dir() {
        let gt = read_mot(&stadtmitte.join("gt.txt")).expect("gt.txt");
        let test = read_mot(&stadtmitte.join("test.txt")).expect("test.txt");
        let (t, s) = time(5, || {
            evaluate(&gt.rows, &test.rows, &MotParams::default()).expect("valid")
        });
        let (t_loading, _) = time(5, || {
            let gt = read_mot(&stadtmitte.join("gt.txt")).expect("gt.txt");
            let test = read_mot(&stadtmitte.join("test.txt")).expect("test.txt");
            evaluate(&gt.rows, &test.rows, &MotParams::default()).expect("valid")
        });
        println!("evaluate TUD-Stadtmitte: MOTA {:.6} IDF1 {:.6}", s.mot.mota, s.mot.idf1);
        (Some(t), Some(t_loading))
    } else {
        (None, None)
    };
    println!(
        "detect {T}×{H}×{W}: {:.3} s ({} detections, {} threads); track: {:.4} s ({} tracks); evaluate: {} (files read: {})",
        t_detect,
        found.detections.len(),
        rayon::current_num_threads(),
        t_track,
        tracks.len(),
        t_eval.map_or("skipped".into(), |t| format!("{t:.4} s")),
        t_eval_loading.map_or("skipped".into(), |t| format!("{t:.4} s")),
    );
    let json = serde_json::json!({
        "shape": [T, H, W],
        "params": params,
        "threads": rayon::current_num_threads(),
        "seconds": { "detect": t_detect, "track": t_track, "evaluate_stadtmitte": t_eval, "evaluate_stadtmitte_with_loading": t_eval_loading },
        "tracks": tracks.len(),
        "thresholds": found.thresholds.iter().map(|t| t.value).collect::<Vec<_>>(),
        "detections": found.detections.iter().map(|d| serde_json::json!({
            "frame": d.frame, "cx": d.centroid.0, "cy": d.centroid.1, "area": d.area,
            "bbox": [d.bbox.left, d.bbox.top, d.bbox.width, d.bbox.height],
        })).collect::<Vec<_>>(),
    });
    std::fs::write(out.join("rust.json"), serde_json::to_string(&json).expect("json")).expect("write rust.json");
}
