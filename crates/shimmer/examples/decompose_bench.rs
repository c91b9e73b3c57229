//! Timing driver for `bench/decompose_bench.py` (not a test): runs one stage of issue 5 on a
//! volume or frame and prints one JSON line of timings.
//!
//! ```text
//! decompose_bench wavelet T H W LOOP ITER [IN.c64 OUT_PREFIX]
//!     LOOP = coef | signal | volume (`decompose`, `decompose_signal_domain`,
//!     `decompose_volume`); ITER iterations exactly (tolerance 0); the volume is read from
//!     IN.c64 (raw little-endian complex64, T×H×W) or made up; with OUT_PREFIX the cartoon and
//!     texture are written as OUT_PREFIX.u.c64 and OUT_PREFIX.v.c64.
//! decompose_bench transform T H W REPS      forward + inverse of wavelet3d db6, 3 levels
//! decompose_bench gaussian H W REPS [IN.f32 OUT.f32]
//!     the Gaussian camera model of one frame (u then v planes, raw little-endian f32)
//! ```

use std::io::{Read, Write};
use std::time::Instant;

use ndarray::Array3;
use shimmer::core::{Complex, Flow, FlowVolume, NoProgress};
use shimmer::decompose::{
    decompose, decompose_signal_domain, decompose_volume, plan, DecomposeParams, TransformKind, Wavelet3dParams,
};
use shimmer::motion::{GaussianParams, GaussianSmoother};

/// This process's CPU time (user + system, all threads) in seconds, from `/proc/self/stat`
/// (0 where that file does not exist).
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')').map_or(0, |i| i + 2)..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().unwrap_or(0.0) + f[12].parse::<f64>().unwrap_or(0.0);
    ticks / 100.0 // USER_HZ is 100 on Linux
}

fn arg(args: &[String], i: usize) -> usize {
    args[i].parse().expect("a number")
}

/// A volume with structure at every scale: smooth waves, a moving blob, hashed noise.
fn made_up(t: usize, h: usize, w: usize) -> Array3<Complex> {
    Array3::from_shape_fn((t, h, w), |(k, y, x)| {
        let (kf, yf, xf) = (k as f32, y as f32, x as f32);
        let hash = ((k * 73856093) ^ (y * 19349663) ^ (x * 83492791)) % 1000;
        let n = hash as f32 / 1000.0 - 0.5;
        let d2 = (xf - 50.0 - kf).powi(2) + (yf - h as f32 / 2.0).powi(2);
        Complex::new(
            (xf * 0.05 + kf * 0.1).sin() + 2.0 * (-d2 / 200.0).exp() + 0.3 * n,
            (yf * 0.03).cos() + 0.3 * if k % 2 == 0 { n } else { -n },
        )
    })
}

fn read_c64(path: &str, shape: (usize, usize, usize)) -> Array3<Complex> {
    let mut bytes = Vec::new();
    std::fs::File::open(path).unwrap().read_to_end(&mut bytes).unwrap();
    let vals: Vec<Complex> = bytes
        .chunks_exact(8)
        .map(|b| {
            Complex::new(
                f32::from_le_bytes(b[0..4].try_into().unwrap()),
                f32::from_le_bytes(b[4..8].try_into().unwrap()),
            )
        })
        .collect();
    Array3::from_shape_vec(shape, vals).expect("file size matches the shape")
}

fn write_c64(path: &str, a: &Array3<Complex>) {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    for z in a.iter() {
        out.write_all(&z.re.to_le_bytes()).unwrap();
        out.write_all(&z.im.to_le_bytes()).unwrap();
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("wavelet") => {
            let (t, h, w) = (arg(&args, 2), arg(&args, 3), arg(&args, 4));
            let mode = args[5].clone();
            let iterations = arg(&args, 6);
            let t0 = Instant::now();
            let f = match args.get(7) {
                Some(p) => read_c64(p, (t, h, w)),
                None => made_up(t, h, w),
            };
            let t_input = t0.elapsed().as_secs_f64();
            let kind = TransformKind::Wavelet3d(Wavelet3dParams::default());
            let p = plan(&kind, (t, h, w)).unwrap();
            let params = DecomposeParams {
                max_iterations: iterations,
                tolerance: 0.0,
                ..Default::default()
            };
            let t1 = Instant::now();
            let c1 = cpu_seconds();
            let f = FlowVolume::from_complex(f);
            let d = match mode.as_str() {
                "signal" => decompose_signal_domain(f, p.as_ref(), &params, &NoProgress),
                "volume" => decompose_volume(f, &kind, &params, &NoProgress),
                _ => decompose(f, p.as_ref(), &params, &NoProgress),
            }
            .unwrap();
            let secs = t1.elapsed().as_secs_f64();
            let cpu = cpu_seconds() - c1;
            if let Some(prefix) = args.get(8) {
                write_c64(&format!("{prefix}.u.c64"), d.cartoon.as_complex());
                write_c64(&format!("{prefix}.v.c64"), d.texture.as_complex());
            }
            println!(
                "{{\"stage\":\"wavelet\",\"loop\":\"{}\",\"shape\":[{t},{h},{w}],\"transform\":\"{}\",\"iterations\":{},\"seconds\":{secs:.4},\"cpu_seconds\":{cpu:.2},\"input_seconds\":{t_input:.4},\"threads\":{}}}",
                mode,
                p.name(),
                d.iterations,
                rayon::current_num_threads()
            );
        }
        Some("transform") => {
            let (t, h, w, reps) = (arg(&args, 2), arg(&args, 3), arg(&args, 4), arg(&args, 5));
            let f = made_up(t, h, w);
            let p = plan(&TransformKind::Wavelet3d(Wavelet3dParams::default()), (t, h, w)).unwrap();
            let mut c = p.new_coefficients();
            let mut back = Array3::<Complex>::zeros((t, h, w));
            let (mut fwd, mut inv) = (f64::INFINITY, f64::INFINITY);
            for _ in 0..reps {
                let t0 = Instant::now();
                p.forward(f.view(), &mut c);
                fwd = fwd.min(t0.elapsed().as_secs_f64());
                let t0 = Instant::now();
                p.inverse(&c, back.view_mut());
                inv = inv.min(t0.elapsed().as_secs_f64());
            }
            println!("{{\"stage\":\"transform\",\"shape\":[{t},{h},{w}],\"forward\":{fwd:.4},\"inverse\":{inv:.4}}}");
        }
        Some("gaussian") => {
            let (h, w, reps) = (arg(&args, 2), arg(&args, 3), arg(&args, 4));
            let flow = match args.get(5) {
                Some(p) => {
                    let mut bytes = Vec::new();
                    std::fs::File::open(p).unwrap().read_to_end(&mut bytes).unwrap();
                    let vals: Vec<f32> = bytes
                        .chunks_exact(4)
                        .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
                        .collect();
                    let u = ndarray::Array2::from_shape_vec((h, w), vals[..h * w].to_vec()).unwrap();
                    let v = ndarray::Array2::from_shape_vec((h, w), vals[h * w..].to_vec()).unwrap();
                    Flow::new(u, v)
                }
                None => Flow::new(
                    ndarray::Array2::from_shape_fn((h, w), |(r, c)| ((r * 31 + c * 17) % 97) as f32 / 97.0),
                    ndarray::Array2::from_shape_fn((h, w), |(r, c)| ((r * 13 + c * 7) % 89) as f32 / 89.0),
                ),
            };
            let t0 = Instant::now();
            let s = GaussianSmoother::new(h, w, &GaussianParams::default()).unwrap();
            let t_plan = t0.elapsed().as_secs_f64();
            let mut best = f64::INFINITY;
            let mut out = flow.clone();
            let c0 = cpu_seconds();
            for _ in 0..reps {
                let t0 = Instant::now();
                out = s.smooth_flow(&flow);
                best = best.min(t0.elapsed().as_secs_f64());
            }
            let cpu = (cpu_seconds() - c0) / reps as f64;
            if let Some(p) = args.get(6) {
                let mut o = std::io::BufWriter::new(std::fs::File::create(p).unwrap());
                for x in out.u().iter().chain(out.v().iter()) {
                    o.write_all(&x.to_le_bytes()).unwrap();
                }
            }
            let (sy, sx) = s.sigmas();
            println!(
                "{{\"stage\":\"gaussian\",\"size\":[{h},{w}],\"sigma\":[{sy},{sx}],\"frame_seconds\":{best:.5},\"frame_cpu_seconds\":{cpu:.4},\"plan_seconds\":{t_plan:.4},\"threads\":{}}}",
                rayon::current_num_threads()
            );
        }
        _ => {
            eprintln!("usage: see the doc comment of examples/decompose_bench.rs");
            std::process::exit(2);
        }
    }
}
