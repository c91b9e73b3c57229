//! Times a curvelet plan: planning, forward and inverse of a random complex volume, and
//! reports redundancy, round-trip error and the process's peak memory, as one JSON line.
//! Or, with `decompose`, the whole curvelet decomposition: Algorithm 2 with the default
//! `curvelet3d` plan, λ = μ = 1, exactly `iters` iterations (tolerance 0), on a seeded
//! synthetic flow volume (moving blobs, turbulence-like oscillations, noise).
//!
//! ```text
//! cargo run --release -p shimmer --example curvelet_bench -- 3d|2d T H W [reps]
//! cargo run --release -p shimmer --example curvelet_bench -- decompose T H W [iters]
//! ```

use std::time::Instant;

use ndarray::Array3;
use rand::{rngs::StdRng, RngExt, SeedableRng};
use shimmer::core::{Complex, FlowVolume, NoProgress};
use shimmer::decompose::curvelet::BandKind;
use shimmer::decompose::{
    decompose, plan, Curvelet2d, Curvelet2dParams, Curvelet3d, Curvelet3dParams, DecomposeParams, Transform,
    TransformKind,
};

/// Peak resident memory of this process in MiB (Linux `VmHWM`), 0 where unknown.
fn peak_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

/// CPU time (user + system, all threads) of this process in seconds, from `/proc/self/stat`.
fn cpu_s() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            let rest = s.rsplit_once(')')?.1;
            let f: Vec<&str> = rest.split_whitespace().collect();
            Some((f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?) / 100.0)
        })
        .unwrap_or(0.0)
}

/// A synthetic compensated-flow volume, seeded: four Gaussian blobs (σ 6–16 px) moving at
/// constant velocities of 0.5–2 px/frame, whose flow is their velocity (`u + i·v`); spatially
/// white oscillations of ±0.5 px that flip sign every frame (turbulence); white noise ±0.1 px.
fn flow_volume((t, h, w): (usize, usize, usize), seed: u64) -> FlowVolume {
    let mut rng = StdRng::seed_from_u64(seed);
    let blobs: Vec<[f32; 5]> = (0..4)
        .map(|_| {
            let speed = rng.random_range(0.5f32..2.0);
            let angle = rng.random_range(0.0f32..std::f32::consts::TAU);
            [
                rng.random_range(0.0..w as f32),
                rng.random_range(0.0..h as f32),
                speed * angle.cos(),
                speed * angle.sin(),
                rng.random_range(6.0f32..16.0),
            ]
        })
        .collect();
    let osc = Array3::from_shape_simple_fn((1, h, w), || {
        Complex::new(rng.random_range(-0.5f32..0.5), rng.random_range(-0.5f32..0.5))
    });
    let mut f = Array3::from_shape_simple_fn((t, h, w), || {
        Complex::new(rng.random_range(-0.1f32..0.1), rng.random_range(-0.1f32..0.1))
    });
    for ((k, y, x), z) in f.indexed_iter_mut() {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        *z += osc[[0, y, x]] * sign;
        for &[x0, y0, vx, vy, sigma] in &blobs {
            let (dx, dy) = (x as f32 - x0 - vx * k as f32, y as f32 - y0 - vy * k as f32);
            let r2 = dx * dx + dy * dy;
            if r2 < 9.0 * sigma * sigma {
                *z += Complex::new(vx, vy) * (-r2 / (2.0 * sigma * sigma)).exp();
            }
        }
    }
    FlowVolume::from_complex(f)
}

/// The whole curvelet decomposition of a `shape` volume with `iters` iterations, as one JSON
/// line (wall and CPU seconds of the plan and of Algorithm 2, the process's peak memory).
fn bench_decompose(shape: (usize, usize, usize), iters: usize) {
    let f = flow_volume(shape, 1);
    let (t0, c0) = (Instant::now(), cpu_s());
    let kind = TransformKind::Curvelet3d(Curvelet3dParams::default());
    let plan = plan(&kind, shape).expect("valid shape");
    let (plan_s, plan_cpu) = (t0.elapsed().as_secs_f64(), cpu_s() - c0);
    let params = DecomposeParams {
        lambda: 1.0,
        mu: 1.0,
        max_iterations: iters,
        tolerance: 0.0,
    };
    let (t1, c1) = (Instant::now(), cpu_s());
    let d = decompose(f, plan.as_ref(), &params, &NoProgress).expect("a finite volume");
    let (dec_s, dec_cpu) = (t1.elapsed().as_secs_f64(), cpu_s() - c1);
    let (total_s, total_cpu) = (t0.elapsed().as_secs_f64(), cpu_s() - c0);
    let energy = |v: &FlowVolume| v.as_complex().iter().map(|z| f64::from(z.norm_sqr())).sum::<f64>();
    println!(
        "{{\"run\": \"decompose\", \"transform\": \"{}\", \"shape\": [{}, {}, {}], \"threads\": {}, \"iterations\": {}, \"plan_s\": {plan_s:.2}, \"plan_cpu_s\": {plan_cpu:.2}, \"decompose_s\": {dec_s:.2}, \"decompose_cpu_s\": {dec_cpu:.2}, \"total_s\": {total_s:.2}, \"total_cpu_s\": {total_cpu:.2}, \"cartoon_energy\": {:.4e}, \"texture_energy\": {:.4e}, \"peak_mib\": {:.0}}}",
        plan.name(),
        shape.0,
        shape.1,
        shape.2,
        rayon::current_num_threads(),
        d.iterations,
        energy(&d.cartoon),
        energy(&d.texture),
        peak_mib()
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 4 {
        eprintln!("usage: curvelet_bench 2d|3d T H W [reps]  |  curvelet_bench decompose T H W [iters]");
        std::process::exit(2);
    }
    let dim: Vec<usize> = args[1..4]
        .iter()
        .map(|a| a.parse().expect("sizes are integers"))
        .collect();
    let shape = (dim[0], dim[1], dim[2]);
    if args[0] == "decompose" {
        let iters: usize = args.get(4).map_or(5, |a| a.parse().expect("iters is an integer"));
        bench_decompose(shape, iters);
        return;
    }
    let reps: usize = args.get(4).map_or(1, |a| a.parse().expect("reps is an integer"));

    let mut rng = StdRng::seed_from_u64(1);
    let x = Array3::from_shape_simple_fn(shape, || {
        Complex::new(rng.random::<f32>() - 0.5, rng.random::<f32>() - 0.5)
    });

    let (t0, c0) = (Instant::now(), cpu_s());
    // Frequency samples covered by the windows of all bands but the wavelet one, per grid
    // sample (the plan stores one f32 window value for each).
    let support = |bands: Vec<shimmer::decompose::curvelet::BandInfo>, per: usize| {
        bands
            .iter()
            .filter(|b| b.kind != BandKind::Wavelet)
            .map(|b| b.support)
            .sum::<usize>() as f64
            / per as f64
    };
    let (plan, support_per_sample): (Box<dyn Transform>, f64) = match args[0].as_str() {
        "3d" => {
            let p = Curvelet3d::new(shape, &Curvelet3dParams::default()).expect("valid shape");
            let s = support(p.bands(), shape.0 * shape.1 * shape.2);
            (Box::new(p), s)
        }
        "2d" => {
            let p = Curvelet2d::new(shape, &Curvelet2dParams::default()).expect("valid shape");
            let s = support(p.bands(), shape.1 * shape.2);
            (Box::new(p), s)
        }
        other => {
            eprintln!("unknown transform {other}");
            std::process::exit(2);
        }
    };
    let plan_s = t0.elapsed().as_secs_f64();
    let plan_cpu = cpu_s() - c0;
    let mut c = plan.new_coefficients();
    let mut y = Array3::<Complex>::zeros(shape);
    let (mut fwd, mut inv, mut fwd_cpu, mut inv_cpu) = (f64::INFINITY, f64::INFINITY, 0.0, 0.0);
    for _ in 0..reps {
        let (t, c0) = (Instant::now(), cpu_s());
        plan.forward(x.view(), &mut c);
        let w = t.elapsed().as_secs_f64();
        if w < fwd {
            (fwd, fwd_cpu) = (w, cpu_s() - c0);
        }
        let (t, c0) = (Instant::now(), cpu_s());
        plan.inverse(&c, y.view_mut());
        let w = t.elapsed().as_secs_f64();
        if w < inv {
            (inv, inv_cpu) = (w, cpu_s() - c0);
        }
    }
    let nx: f64 = x.iter().map(|z| f64::from(z.norm_sqr())).sum::<f64>().sqrt();
    let err: f64 = x
        .iter()
        .zip(&y)
        .map(|(a, b)| f64::from((a - b).norm_sqr()))
        .sum::<f64>()
        .sqrt()
        / nx;
    let redundancy = c.len() as f64 / x.len() as f64;
    println!(
        "{{\"transform\": \"{}\", \"shape\": [{}, {}, {}], \"threads\": {}, \"plan_s\": {plan_s:.3}, \"plan_cpu_s\": {plan_cpu:.2}, \"forward_s\": {fwd:.3}, \"forward_cpu_s\": {fwd_cpu:.2}, \"inverse_s\": {inv:.3}, \"inverse_cpu_s\": {inv_cpu:.2}, \"redundancy\": {redundancy:.3}, \"window_samples_per_sample\": {support_per_sample:.2}, \"bands\": {}, \"rel_error\": {err:.2e}, \"peak_mib\": {:.0}}}",
        plan.name(),
        shape.0,
        shape.1,
        shape.2,
        rayon::current_num_threads(),
        c.bands.len(),
        peak_mib()
    );
}
