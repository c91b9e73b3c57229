//! Algorithm 2 on synthetic volumes: both loops agree, the identity `u = P(f − v, 2λ)`
//! (so `u + v + shrunk = f`), and the separation of a moving blob from oscillations.

use ndarray::Array3;

use super::wavelet::tests::volume;
use super::*;
use crate::core::{Complex, FlowVolume, NoProgress};

fn rel_err(a: &Array3<Complex>, b: &Array3<Complex>) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| f64::from((x - y).norm_sqr())).sum();
    let den: f64 = b.iter().map(|y| f64::from(y.norm_sqr())).sum();
    (num / den).sqrt()
}

fn energy(a: &Array3<Complex>) -> f64 {
    a.iter().map(|z| f64::from(z.norm_sqr())).sum()
}

/// A volume with structure at every scale (noise plus a smooth ramp), scaled so that some
/// coefficients survive the thresholds and some do not.
fn test_volume(shape: (usize, usize, usize)) -> FlowVolume {
    let mut f = volume(shape, 11);
    for ((t, y, x), z) in f.indexed_iter_mut() {
        *z += Complex::new(
            (x as f32 * 0.3 + t as f32 * 0.2).sin() * 3.0,
            (y as f32 * 0.2).cos() * 2.0,
        );
    }
    FlowVolume::from_complex(f)
}

/// On an orthonormal plan the coefficient loop and the signal-domain loop run the same
/// iterations: 1e-4 relative allows for f32 rounding of ten transforms in the second.
#[test]
fn both_loops_give_the_same_decomposition() {
    let shape = (16, 32, 24);
    let plan = plan(
        &TransformKind::Wavelet3d(Wavelet3dParams {
            wavelet: Wavelet::Db2,
            levels: 2,
        }),
        shape,
    )
    .unwrap();
    assert_eq!(plan.new_coefficients().len(), 16 * 32 * 24, "unpadded: orthonormal");
    // λ ≠ μ and no early stop, so that every iteration changes something.
    let params = DecomposeParams {
        lambda: 0.02,
        mu: 0.05,
        max_iterations: 4,
        tolerance: 0.0,
    };
    let f = test_volume(shape);
    let a = decompose(f.clone(), plan.as_ref(), &params, &NoProgress).unwrap();
    let b = decompose_signal_domain(f, plan.as_ref(), &params, &NoProgress).unwrap();
    assert_eq!(a.iterations, b.iterations);
    assert!(rel_err(a.cartoon.as_complex(), b.cartoon.as_complex()) < 1e-4);
    assert!(rel_err(a.texture.as_complex(), b.texture.as_complex()) < 1e-4);
    // Changes agree to 1e-4 relative, or to 1e-5 absolute where they are down to the
    // rounding of the signal loop's transforms (‖f‖ ≈ 40, f32: ~1e-6 per transform).
    for (x, y) in a.changes.iter().zip(&b.changes) {
        let close = |p: f64, q: f64| (p - q).abs() <= 1e-4 * q + 1e-5;
        assert!(
            close(x.du, y.du) && close(x.dv, y.dv),
            "{:?} vs {:?}",
            a.changes,
            b.changes
        );
    }
}

/// After the last iteration `u = P(f − v, 2λ)` in normalised units, i.e. `f = u + v + s` with
/// `s = (f − v) − P(f − v, 2λ)` what the last shrinkage removed; checked on an orthonormal
/// plan (coefficient loop) and on padded ones (signal loop), to 1e-5 relative (f32 rounding
/// of one more forward and inverse transform).
#[test]
fn cartoon_texture_and_shrunk_part_add_up_to_the_input() {
    let kinds = [
        (
            (16, 32, 24),
            TransformKind::Wavelet3d(Wavelet3dParams {
                wavelet: Wavelet::Db2,
                levels: 2,
            }),
        ),
        (
            (15, 30, 23),
            TransformKind::Wavelet3d(Wavelet3dParams {
                wavelet: Wavelet::Haar,
                levels: 2,
            }),
        ),
        (
            (7, 30, 23),
            TransformKind::Wavelet2d1d(Wavelet2d1dParams {
                wavelet: Wavelet::Sym4,
                spatial_levels: 2,
                temporal_levels: 1,
            }),
        ),
    ];
    for (shape, kind) in kinds {
        let plan = plan(&kind, shape).unwrap();
        let f = test_volume(shape);
        let params = DecomposeParams {
            lambda: 0.02,
            mu: 0.03,
            max_iterations: 3,
            tolerance: 0.0,
        };
        let d = decompose(f.clone(), plan.as_ref(), &params, &NoProgress).unwrap();
        assert_eq!(d.iterations, 3);
        let s = d.scale;
        let fv = (f.as_complex() - d.texture.as_complex()).mapv(|z| z / s);
        let u = d.cartoon.as_complex().mapv(|z| z / s);
        let pu = shrink_projection(plan.as_ref(), fv.view(), 2.0 * params.lambda);
        assert!(rel_err(&u, &pu) < 1e-5, "{}: u ≠ P(f − v)", plan.name());
        let shrunk = &fv - &pu;
        // Something was shrunk away, and it is small next to f.
        let ratio = (energy(&shrunk) / energy(&f.as_complex().mapv(|z| z / s))).sqrt();
        assert!(ratio > 1e-3 && ratio < 0.5, "{}: shrunk part {ratio}", plan.name());
    }
}

/// A constant volume is all cartoon: the coarsest band holds it and is never shrunk.
#[test]
fn constant_volume_is_all_cartoon() {
    let shape = (24, 24, 24);
    let plan = plan(&TransformKind::Wavelet3d(Wavelet3dParams::default()), shape).unwrap();
    let f = FlowVolume::from_complex(Array3::from_elem(shape, Complex::new(1.5, 1.5)));
    let d = decompose(f.clone(), plan.as_ref(), &DecomposeParams::default(), &NoProgress).unwrap();
    assert_eq!(d.scale, 1.0);
    // f32 rounding of a db6 round trip: 1e-5 absolute on values 1.5.
    assert!(d
        .cartoon
        .as_complex()
        .iter()
        .all(|z| (z - Complex::new(1.5, 1.5)).norm() < 1e-5));
    assert!(d.texture.as_complex().iter().all(|z| z.norm() < 1e-5));
}

/// A smooth blob crossing the frame (1 px per frame on 32 frames of 64 columns), and spatially white oscillations that flip sign
/// every frame (the signature of turbulence in the compensated flow).
fn blob_and_oscillations(shape: (usize, usize, usize)) -> (Array3<Complex>, Array3<Complex>) {
    let (t, h, w) = shape;
    let sigma = 7.0f32;
    let blob = Array3::from_shape_fn(shape, |(k, y, x)| {
        let (cx, cy) = (16.0 + k as f32 * (w as f32 - 32.0) / t as f32, h as f32 / 2.0);
        let r2 = (x as f32 - cx).powi(2) + (y as f32 - cy).powi(2);
        Complex::new(1.0, 0.0) * (3.0 * (-r2 / (2.0 * sigma * sigma)).exp())
    });
    let noise = volume((1, h, w), 5);
    let osc = Array3::from_shape_fn((t, h, w), |(k, y, x)| {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        noise[[0, y, x]] * sign
    });
    (blob, osc)
}

/// The separation test: ≥ 90 % of a coherent blob's energy ends in `u` and ≥ 90 % of
/// the oscillations' energy in `v`, measured as `1 − ‖u − blob‖²/‖blob‖²` and
/// `1 − ‖v − osc‖²/‖osc‖²` (stricter than the energy of the projections: it also counts
/// what leaks into the wrong part). Default parameters: db6, 3 levels, λ = μ = 1.
#[test]
fn moving_blob_goes_to_cartoon_and_oscillations_to_texture() {
    // db6 takes 1 level on 32 frames, all 3 on 88; wavelet2d1d keeps 3 spatial levels on
    // 24 frames (and 1 in time).
    let cases = [
        ((32, 64, 64), TransformKind::Wavelet3d(Wavelet3dParams::default()), 1),
        ((88, 88, 88), TransformKind::Wavelet3d(Wavelet3dParams::default()), 3),
        (
            (24, 96, 96),
            TransformKind::Wavelet2d1d(Wavelet2d1dParams::default()),
            3,
        ),
    ];
    for (shape, kind, levels) in cases {
        let (blob, osc) = blob_and_oscillations(shape);
        let f = FlowVolume::from_complex(&blob + &osc);
        let plan = plan(&kind, shape).unwrap();
        assert!(plan.name().contains(&format!(" {levels} ")), "{}", plan.name());
        let d = decompose(f, plan.as_ref(), &DecomposeParams::default(), &NoProgress).unwrap();
        let in_u = 1.0 - energy(&(d.cartoon.as_complex() - &blob)) / energy(&blob);
        let in_v = 1.0 - energy(&(d.texture.as_complex() - &osc)) / energy(&osc);
        eprintln!(
            "{}: blob in u {in_u:.4}, oscillations in v {in_v:.4}, {} iterations",
            plan.name(),
            d.iterations
        );
        assert!(in_u >= 0.9, "{}: only {in_u:.3} of the blob in u", plan.name());
        assert!(in_v >= 0.9, "{}: only {in_v:.3} of the oscillations in v", plan.name());
    }
}

#[test]
fn bad_input_is_a_named_error() {
    let shape = (24, 24, 24);
    let plan = plan(&TransformKind::Wavelet3d(Wavelet3dParams::default()), shape).unwrap();
    let mut f = FlowVolume::zeros(24, 24, 24);
    f.as_complex_mut()[[3, 4, 5]] = Complex::new(f32::NAN, 0.0);
    let e = decompose(f, plan.as_ref(), &DecomposeParams::default(), &NoProgress).unwrap_err();
    assert_eq!(
        e,
        Error::NonFinite {
            frame: 3,
            row: 4,
            col: 5
        }
    );
    let e = decompose(
        FlowVolume::zeros(24, 24, 25),
        plan.as_ref(),
        &DecomposeParams::default(),
        &NoProgress,
    )
    .unwrap_err();
    assert!(matches!(e, Error::ShapeMismatch { .. }), "{e}");
    for p in [
        DecomposeParams {
            lambda: 0.0,
            ..Default::default()
        },
        DecomposeParams {
            mu: f32::NAN,
            ..Default::default()
        },
        DecomposeParams {
            max_iterations: 0,
            ..Default::default()
        },
        DecomposeParams {
            tolerance: -1.0,
            ..Default::default()
        },
    ] {
        let e = decompose(FlowVolume::zeros(24, 24, 24), plan.as_ref(), &p, &NoProgress).unwrap_err();
        assert!(matches!(e, Error::BadParameter { .. }), "{e}");
    }
}

/// `(blob in u, oscillations in v)` of Algorithm 2 (default parameters) with `kind` on
/// [`blob_and_oscillations`] of `shape`, measured as in the wavelet test above.
fn separation(kind: &TransformKind, shape: (usize, usize, usize)) -> (f64, f64) {
    let (blob, osc) = blob_and_oscillations(shape);
    let plan = plan(kind, shape).unwrap();
    let f = FlowVolume::from_complex(&blob + &osc);
    let d = decompose(f, plan.as_ref(), &DecomposeParams::default(), &NoProgress).unwrap();
    let in_u = 1.0 - energy(&(d.cartoon.as_complex() - &blob)) / energy(&blob);
    let in_v = 1.0 - energy(&(d.texture.as_complex() - &osc)) / energy(&osc);
    eprintln!(
        "{shape:?} {}: blob in u {in_u:.4}, oscillations in v {in_v:.4}",
        plan.name()
    );
    (in_u, in_v)
}

/// Issue 6: curvelet3d separates the moving blob from the oscillations at least as well as
/// wavelet3d, on the volumes of the wavelet test above, when both frames' coarsest bands cut
/// at the same frequency.
///
/// Why that condition: with λ = μ = 1 the thresholds (2, on data of unit range) exceed nearly
/// every coefficient outside the coarsest band here (all curvelet ones, at most 0.58; db6's
/// at most 0.74 on 32×64×64, a few of its coarsest details reach 3.2 on 88³), so `u` is about
/// the coarsest band's low-pass of `f` and `v` the rest, and the two fractions measure how
/// much of the blob that low-pass keeps (the oscillations, at the temporal Nyquist frequency,
/// lie outside every coarsest band). What the blob loses lies at high temporal frequencies
/// (mostly its jump back at the periodic wrap from the last frame to the first); its spatial
/// spectrum (σ = 7 px) lies almost wholly inside every coarsest band here. The coarsest band of `J` wavelet levels
/// is the half band `J` times over, cut-off `N/2^(J+1)` on an `N`-sample axis; that of `L`
/// curvelet scales is flat up to `M_0 = N/3 · 2^−(L−1)` and 0 from `2M_0` (CurveLab's
/// `fdct3d`), centred on `N/2^L`: the same cut-off for `L = J + 1`.
///
/// - 88³: db6 takes its default 3 levels and CurveLab's default is 4 scales, so the default
///   plans match: curvelet3d 0.9811 / 0.9817 against wavelet3d 0.9778 / 0.9795.
/// - 32×64×64: db6 fits 1 level only on 32 frames, while CurveLab's default keeps 3 scales
///   (`⌊log2 32⌋ − 2`), which low-passes twice as hard: 0.9758 / 0.9565 against
///   0.9887 / 0.9775 (still ≥ 90 %, asserted). At wavelet3d's cut-off (2 scales, which need
///   curvelets at the finest scale) curvelet3d separates better: 0.9901 / 0.9827. The pipeline
///   does not take 2 scales: on the scenes of `tests/pipeline.rs` they lower F1 from
///   0.93 / 0.88 to 0.70 / 0.64 (wavelet3d: 0.68 / 0.56), since real turbulence is not at the
///   Nyquist frequency and a wider temporal low-pass keeps more of it.
///
/// All figures are deterministic (fixed volumes, no randomness in the transforms), so the
/// comparisons are exact, with no tolerance.
#[test]
fn curvelet3d_separates_at_least_as_well_as_wavelet3d() {
    use super::curvelet::{Curvelet3d, Curvelet3dParams, Finest};
    for shape in [(32, 64, 64), (88, 88, 88)] {
        let wavelet = TransformKind::Wavelet3d(Wavelet3dParams::default());
        let levels = Wavelet3d::new(shape, &Wavelet3dParams::default()).unwrap().levels();
        let (wu, wv) = separation(&wavelet, shape);
        // The curvelet plan with the wavelet plan's cut-off; 2 scales need curvelets at the
        // finest scale, more keep CurveLab's wavelets.
        let nbscales = levels + 1;
        let matched = Curvelet3dParams {
            nbscales: Some(nbscales),
            finest: if nbscales == 2 {
                Finest::Curvelets
            } else {
                Finest::Wavelets
            },
            ..Default::default()
        };
        let (cu, cv) = separation(&TransformKind::Curvelet3d(matched.clone()), shape);
        assert!(
            cu >= wu,
            "{shape:?}: blob in u {cu:.4} with curvelet3d, {wu:.4} with wavelet3d"
        );
        assert!(
            cv >= wv,
            "{shape:?}: oscillations in v {cv:.4} with curvelet3d, {wv:.4} with wavelet3d"
        );
        let default = Curvelet3d::new(shape, &Curvelet3dParams::default()).unwrap();
        if default.params() == &matched {
            // 88³: the default plans themselves.
            assert_eq!((levels, nbscales), (3, 4), "{shape:?}");
            continue;
        }
        // 32×64×64: the default curvelet plan meets the wavelet test's bounds.
        assert_eq!((levels, default.params().nbscales), (1, Some(3)), "{shape:?}");
        let (du, dv) = separation(&TransformKind::Curvelet3d(Curvelet3dParams::default()), shape);
        assert!(du >= 0.9, "{shape:?}: only {du:.3} of the blob in u");
        assert!(dv >= 0.9, "{shape:?}: only {dv:.3} of the oscillations in v");
    }
}

/// `decompose_volume` is `decompose` on sizes the plan takes as they are, and on sizes it
/// pads it still separates blob from oscillations (≥ 90 %, as above) with `f`'s own
/// normalisation scale, and returns volumes of `f`'s shape.
#[test]
fn decompose_volume_pads_and_crops() {
    let shape = (32, 64, 64);
    let (blob, osc) = blob_and_oscillations(shape);
    let f = FlowVolume::from_complex(&blob + &osc);
    let kind = TransformKind::Wavelet3d(Wavelet3dParams::default());
    let p = plan(&kind, shape).unwrap();
    let a = decompose(f.clone(), p.as_ref(), &DecomposeParams::default(), &NoProgress).unwrap();
    let b = decompose_volume(f, &kind, &DecomposeParams::default(), &NoProgress).unwrap();
    assert_eq!(a, b);
    for (shape, kind) in [
        ((33, 63, 61), TransformKind::Wavelet3d(Wavelet3dParams::default())),
        ((21, 90, 93), TransformKind::Wavelet2d1d(Wavelet2d1dParams::default())),
    ] {
        let (blob, osc) = blob_and_oscillations(shape);
        let f = FlowVolume::from_complex(&blob + &osc);
        let want_scale = {
            let (lo, hi) = f.as_complex().iter().fold((f32::MAX, f32::MIN), |(l, h), z| {
                (l.min(z.re).min(z.im), h.max(z.re).max(z.im))
            });
            hi - lo
        };
        let d = decompose_volume(f, &kind, &DecomposeParams::default(), &NoProgress).unwrap();
        assert_eq!(d.cartoon.dim(), shape);
        assert_eq!(d.scale, want_scale);
        let in_u = 1.0 - energy(&(d.cartoon.as_complex() - &blob)) / energy(&blob);
        let in_v = 1.0 - energy(&(d.texture.as_complex() - &osc)) / energy(&osc);
        eprintln!("{kind:?} {shape:?}: blob in u {in_u:.4}, oscillations in v {in_v:.4}");
        assert!(in_u >= 0.9 && in_v >= 0.9, "{shape:?}: {in_u} {in_v}");
    }
}

/// The 3-D curvelets' band-by-band projection (`Transform::shrink_project`, never holding every
/// coefficient) against the plain one through a whole set of coefficients (forward, shrink
/// each band, inverse): the same operations in the same order, so equal bit for bit (no
/// tolerance), for both shrinkages, with the wavelet finest band and without, at thresholds
/// that keep some coefficients and zero others.
#[test]
fn band_by_band_curvelet_projection_equals_the_plain_one_exactly() {
    use super::cshrink::Shrink;
    let shape = (16, 20, 24);
    for finest in [curvelet::Finest::Wavelets, curvelet::Finest::Curvelets] {
        let params = Curvelet3dParams {
            nbscales: Some(3),
            finest,
            ..Curvelet3dParams::default()
        };
        let t = Curvelet3d::new(shape, &params).unwrap();
        let x = test_volume(shape).into_complex();
        for shrink in [Shrink::Soft(0.05), Shrink::Residual(0.05), Shrink::Soft(0.5)] {
            let mut fused = x.clone();
            t.shrink_project(fused.view_mut(), shrink, &mut Coefficients::default());
            let mut plain = x.clone();
            transform::project_by_coefficients(&t, plain.view_mut(), shrink, &mut Coefficients::default());
            assert!(fused == plain, "{finest:?} {shrink:?}: {}", rel_err(&fused, &plain));
            assert!(fused != x, "{finest:?} {shrink:?}: the projection changed nothing");
        }
    }
}
