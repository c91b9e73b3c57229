//! Flow accuracy on the reference data in `../shared/data/flow` (skipped with a message when
//! it is absent).
//!
//! Tolerance contract (mean over the 8 Middlebury "other" pairs with ground truth):
//! - TV-L1, default parameters: EPE ≤ 0.40 px (the bound; IPOL's C code gives 0.375,
//!   shimmer 0.3748) and AAE ≤ 5.0° (IPOL 4.74°, shimmer 4.74°).
//! - Horn–Schunck, default parameters: EPE ≤ 0.55 px (the bound; IPOL's C code with
//!   150 iterations 0.515, shimmer 0.515) and AAE ≤ 6.9° (IPOL 6.43°, shimmer 6.44°).
//!
//! - DIS, OpenCV's presets: see `dis_middlebury_mean_epe_per_preset`.
//!
//! The AAE bounds leave about 6 % over the reference for f32 rounding across platforms.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use shimmer::core::{is_known_flow, Flow, Image};
use shimmer::flow::{flow_accuracy, DisParams, DisPreset, FlowMethod, FlowParams, FlowSolver, TvL1Params};
use shimmer::io::flo::read_flo;
use shimmer::io::read_image;

fn data(sub: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/flow")
        .join(sub);
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipped: reference data {} not found", p.display());
        None
    }
}

fn solver(method: FlowMethod) -> FlowSolver {
    FlowSolver::new(&FlowParams {
        method,
        ..FlowParams::default()
    })
    .unwrap()
}

fn pair(dir: &Path, a: &str, b: &str, truth: &str) -> (Image, Image, Flow) {
    (
        read_image(&dir.join(a)).unwrap().image,
        read_image(&dir.join(b)).unwrap().image,
        read_flo(&dir.join(truth)).unwrap(),
    )
}

#[test]
fn middlebury_mean_errors_match_ipol() {
    let Some(root) = data("middlebury") else { return };
    let mut seqs: Vec<PathBuf> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("flow10.flo").is_file())
        .collect();
    seqs.sort();
    assert_eq!(seqs.len(), 8, "the 8 Middlebury pairs with ground truth");
    let pairs: Vec<_> = seqs
        .iter()
        .map(|s| pair(s, "frame10.png", "frame11.png", "flow10.flo"))
        .collect();
    for (method, max_epe, max_aae) in [(FlowMethod::TvL1, 0.40, 5.0), (FlowMethod::HornSchunck, 0.55, 6.9)] {
        let s = solver(method);
        // Pairs in parallel: each solve is deterministic whatever the threads.
        let acc: Vec<_> = pairs
            .par_iter()
            .map(|(i0, i1, t)| flow_accuracy(t, &s.compute(i0, i1).unwrap()).unwrap())
            .collect();
        for (seq, a) in seqs.iter().zip(&acc) {
            eprintln!(
                "{method:?} {}: EPE {:.4} AAE {:.3}",
                seq.file_name().unwrap().to_string_lossy(),
                a.epe,
                a.aae
            );
        }
        let epe = acc.iter().map(|a| a.epe).sum::<f64>() / 8.0;
        let aae = acc.iter().map(|a| a.aae).sum::<f64>() / 8.0;
        eprintln!("{method:?} mean: EPE {epe:.4} AAE {aae:.3}");
        assert!(epe <= max_epe, "{method:?}: mean EPE {epe} > {max_epe}");
        assert!(aae <= max_aae, "{method:?}: mean AAE {aae} > {max_aae}");
    }
}

#[test]
fn dis_middlebury_mean_epe_per_preset() {
    // Tolerance contract for DIS (mean EPE over the 8 pairs), per OpenCV preset. Measured
    // (shimmer, and OpenCV 5.1's cv2.DISOpticalFlow on the same files, bench/dis_compare.py):
    // ultrafast 0.8531 (OpenCV 0.8790), fast 0.7263 (0.7504), medium 0.6058 (0.6043). Bounds:
    // the requirement, OpenCV's EPE + 0.01 px, and for ultrafast and fast, where
    // shimmer is below OpenCV, about 2 % over the measured value so that a regression shows
    // before it reaches OpenCV's level. The computation is the same f32 operations on every
    // platform (no FMA contraction, no libm), so the margins are for changes, not for noise.
    let Some(root) = data("middlebury") else { return };
    let mut seqs: Vec<PathBuf> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("flow10.flo").is_file())
        .collect();
    seqs.sort();
    assert_eq!(seqs.len(), 8, "the 8 Middlebury pairs with ground truth");
    let pairs: Vec<_> = seqs
        .iter()
        .map(|s| pair(s, "frame10.png", "frame11.png", "flow10.flo"))
        .collect();
    for (preset, max_epe) in [
        (DisPreset::UltraFast, 0.87),
        (DisPreset::Fast, 0.74),
        (DisPreset::Medium, 0.6143),
    ] {
        let s = FlowSolver::new(&FlowParams {
            method: FlowMethod::Dis,
            dis: DisParams::preset(preset),
            ..FlowParams::default()
        })
        .unwrap();
        let acc: Vec<_> = pairs
            .par_iter()
            .map(|(i0, i1, t)| flow_accuracy(t, &s.compute(i0, i1).unwrap()).unwrap())
            .collect();
        let epe = acc.iter().map(|a| a.epe).sum::<f64>() / 8.0;
        eprintln!("DIS {preset:?} mean EPE {epe:.4}");
        assert!(epe <= max_epe, "DIS {preset:?}: mean EPE {epe} > {max_epe}");
    }
}

/// Mean endpoint error over the pixels whose ground truth passes `keep`.
fn epe_where(truth: &Flow, est: &Flow, keep: impl Fn(f32, f32) -> bool) -> f64 {
    let (mut s, mut n) = (0.0f64, 0usize);
    for ((&tu, &tv), (&eu, &ev)) in truth.u().iter().zip(truth.v()).zip(est.u().iter().zip(est.v())) {
        if is_known_flow(tu, tv) && keep(tu, tv) {
            s += f64::from((eu - tu).hypot(ev - tv));
            n += 1;
        }
    }
    s / n as f64
}

#[test]
fn yosemite_terrain_and_sky() {
    let Some(dir) = data("classic/yosemite") else { return };
    let (i0, i1, t) = pair(&dir, "yos9.png", "yos10.png", "correct_yos.flo");
    // The sky's ground truth is the clouds' motion, exactly (1, 0); the clouds change
    // brightness over a nearly flat sky, so both methods fill the sky in from the horizon
    // (about −0.6 px) and only the terrain measures accuracy. Measured (TV-L1 / HS): all
    // pixels 0.474 / 0.499 px, terrain 0.077 / 0.103 px. Bounds: about 1.3 × the terrain
    // values, 1.15 × the overall ones.
    let sky = |u: f32, v: f32| u == 1.0 && v == 0.0;
    for (method, max_terrain, max_all) in [(FlowMethod::TvL1, 0.10, 0.55), (FlowMethod::HornSchunck, 0.13, 0.58)] {
        let f = solver(method).compute(&i0, &i1).unwrap();
        let terrain = epe_where(&t, &f, |u, v| !sky(u, v));
        let all = flow_accuracy(&t, &f).unwrap().epe;
        eprintln!("{method:?} Yosemite: terrain EPE {terrain:.4}, all {all:.4}");
        assert!(terrain < max_terrain, "{method:?}: terrain EPE {terrain}");
        assert!(all < max_all, "{method:?}: EPE {all}");
    }
}

#[test]
fn translating_square() {
    let Some(dir) = data("classic/square") else { return };
    let (i0, i1, t) = pair(&dir, "square9.png", "square10.png", "correct_square.flo");
    // The ground truth is (4/3, −4/3) everywhere, also on the flat background where only the
    // smoothness term decides. Measured EPE: TV-L1 0.081, HS 0.208; bounds about 1.3 ×.
    for (method, max_epe) in [(FlowMethod::TvL1, 0.11), (FlowMethod::HornSchunck, 0.27)] {
        let f = solver(method).compute(&i0, &i1).unwrap();
        let epe = flow_accuracy(&t, &f).unwrap().epe;
        eprintln!("{method:?} square: EPE {epe:.4}");
        assert!(epe < max_epe, "{method:?}: EPE {epe}");
    }
}

#[test]
fn sine_grid_needs_a_single_scale() {
    let Some(dir) = data("classic/mysine") else { return };
    let (i0, i1, t) = pair(&dir, "mysine9.png", "mysine10.png", "correct_mysine.flo");
    // A grid of period ~12 px moving by (1, −1): the coarse pyramid levels alias it (the
    // default coarse-to-fine run locks onto a wrong period, tens of pixels off), but one scale
    // recovers it. Measured single-scale EPE: TV-L1 0.019, HS 0.008; bound 0.05 px (the
    // translation bound of the unit tests).
    let tvl1 = FlowSolver::new(&FlowParams {
        tvl1: TvL1Params {
            scales: 1,
            ..TvL1Params::default()
        },
        ..FlowParams::default()
    })
    .unwrap();
    let mut hs = FlowParams {
        method: FlowMethod::HornSchunck,
        ..FlowParams::default()
    };
    hs.horn_schunck.scales = 1;
    for (name, s) in [("TV-L1", tvl1), ("HS", FlowSolver::new(&hs).unwrap())] {
        let epe = flow_accuracy(&t, &s.compute(&i0, &i1).unwrap()).unwrap().epe;
        eprintln!("{name} mysine, one scale: EPE {epe:.4}");
        assert!(epe < 0.05, "{name}: EPE {epe}");
    }
}
