use super::*;
use crate::core::{BBox, Complex, Detection};
use crate::detect::Statistics;
use ndarray::Array3;

/// A deterministic generator (64-bit LCG) in [0, 1).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32) / (1u64 << 24) as f32
    }
}

/// The default parameters with each field detected on its own magnitude (the paper's
/// detector, `integrate = 1`): most tests here are of the per-field stages.
fn per_field() -> DetectParams {
    DetectParams {
        integrate: 1,
        ..DetectParams::default()
    }
}

const T: usize = 8;
const H: usize = 64;
const W: usize = 96;

/// Background noise in [0, 0.5) px/frame; in field i a disk of radius 4 and magnitude 3
/// centred on pixel (row 20 + i, col 10 + 5i), and a 2 × 2 square of magnitude 3 (too small to
/// be kept) at rows 50–51, cols 80–81.
fn synthetic() -> Array3<f32> {
    let mut rng = Lcg(42);
    let mut vol = Array3::from_shape_fn((T, H, W), |_| 0.5 * rng.next());
    for i in 0..T {
        let (r0, c0) = (20 + i, 10 + 5 * i);
        for r in r0 - 4..=r0 + 4 {
            for c in c0 - 4..=c0 + 4 {
                let (dr, dc) = (r as i64 - r0 as i64, c as i64 - c0 as i64);
                if dr * dr + dc * dc <= 16 {
                    vol[[i, r, c]] = 3.0;
                }
            }
        }
        for (r, c) in [(50, 80), (50, 81), (51, 80), (51, 81)] {
            vol[[i, r, c]] = 3.0;
        }
    }
    vol
}

#[test]
fn finds_the_moving_blob_and_drops_small_regions() {
    let vol = synthetic();
    let out = Detector::new(per_field())
        .unwrap()
        .detect_magnitudes(vol.view())
        .unwrap();
    assert_eq!(out.thresholds.len(), T);
    assert_eq!(out.detections.len(), T, "{:#?}", out.detections);
    for (i, d) in out.detections.iter().enumerate() {
        let (r0, c0) = ((20 + i) as f64, (10 + 5 * i) as f64);
        assert_eq!(d.frame, i);
        // The disk of radius 4 covers 49 pixels; opening (plus) and closing (diamond) leave a
        // disk unchanged; its centroid is its centre pixel's centre, exactly (symmetric sums).
        assert_eq!(d.area, 49);
        assert_eq!(d.centroid, (c0 + 0.5, r0 + 0.5));
        assert_eq!(d.bbox, BBox::new(c0 - 4.0, r0 - 4.0, 9.0, 9.0));
        let t = out.thresholds[i].value;
        assert!(t > 0.5 && t < 3.0, "threshold {t} must separate noise from the blob");
        assert_eq!(d.score, 3.0 / t);
    }
}

#[test]
fn flow_volumes_give_the_same_detections_as_their_magnitudes() {
    let mag = synthetic();
    // u = m, v = 0: |u + i·v| = m exactly, so both paths see the same numbers.
    let flows = FlowVolume::from_complex(mag.mapv(|m| Complex::new(m, 0.0)));
    let params = per_field();
    let a = detect_volume(&flows, &params).unwrap();
    let b = Detector::new(params).unwrap().detect_magnitudes(mag.view()).unwrap();
    assert_eq!(a, b);
}

#[test]
fn results_do_not_depend_on_the_number_of_threads() {
    let flows = FlowVolume::from_complex(synthetic().mapv(|m| Complex::new(0.6 * m, 0.8 * m)));
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| detect_volume(&flows, &per_field()).unwrap())
    };
    assert_eq!(run(1), run(3));
}

#[test]
fn still_fields_give_nothing() {
    // Zero flow: T = 0 and nothing exceeds it. Constant flow: σ = 0, T = 𝔐, nothing exceeds.
    for value in [0.0f32, 1.5] {
        let vol = Array3::from_elem((4, 16, 16), value);
        let out = Detector::new(per_field())
            .unwrap()
            .detect_magnitudes(vol.view())
            .unwrap();
        assert!(out.detections.is_empty());
        assert!(out
            .thresholds
            .iter()
            .all(|t| t.value == f64::from(value) && t.std == 0.0));
    }
    let empty = FlowVolume::zeros(0, 8, 8);
    assert!(detect_volume(&empty, &per_field()).unwrap().detections.is_empty());
}

#[test]
fn the_window_starts_short_and_follows_a_change_of_background() {
    // Background noise in [0, 0.5) for 6 fields, then in [0, 2.5), no object. Uniform noise
    // never exceeds its mean + 5σ (its maximum is 1.73σ above the mean), and pooling quiet and
    // loud fields only raises σ: no detection either way. (These are the paper's statistics;
    // with the robust ones a window holding mostly quiet fields keeps the quiet fields' median
    // and MAD, so the first loud fields clear it: a sudden rise of the background is detected
    // until the window holds mostly loud fields.)
    let mut rng = Lcg(3);
    let vol = Array3::from_shape_fn((12, 32, 32), |(i, _, _)| if i < 6 { 0.5 } else { 2.5 } * rng.next());
    let detect = |window| {
        let p = DetectParams {
            window,
            min_area: 1,
            open_radius: 0,
            close_radius: 0,
            statistics: Statistics::Paper,
            ..per_field()
        };
        Detector::new(p).unwrap().detect_magnitudes(vol.view()).unwrap()
    };
    let (w1, w5) = (detect(1), detect(5));
    assert!(w1.detections.is_empty() && w5.detections.is_empty());
    // Field 0 pools itself only, whatever the window.
    assert_eq!(w5.thresholds[0], w1.thresholds[0]);
    // Field 6 pools 4 quiet fields and a loud one: 𝔐 lower than the loud field's alone.
    assert!(w5.thresholds[6].mean < 0.6 * w1.thresholds[6].mean);
    // From field 10 on the window holds loud fields only: pooled and single-field statistics
    // agree to sampling noise (1024 pixels a field: a few per cent; 10 % allowed).
    for i in 10..12 {
        assert!((w5.thresholds[i].value - w1.thresholds[i].value).abs() < 0.1 * w1.thresholds[i].value);
    }
}

#[test]
fn bad_input_is_an_error() {
    let mut vol = synthetic();
    vol[[5, 3, 7]] = f32::INFINITY;
    let e = Detector::new(per_field())
        .unwrap()
        .detect_magnitudes(vol.view())
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "detection: flow field 5 has a non-finite magnitude at row 3, column 7"
    );
    let e = Detector::new(DetectParams {
        k: f64::NAN,
        ..per_field()
    })
    .unwrap_err();
    assert!(e.to_string().starts_with("detection parameter k = NaN"));
}

/// One field with a large object: a 40 × 40 square (16 % of the 100 × 100 field) of magnitude
/// 4 on a background of magnitude in [0, 0.5), and a 10 × 10 patch of magnitude 4.5 at its
/// top-left corner (its fastest part).
fn large_object() -> Array3<f32> {
    let mut rng = Lcg(11);
    Array3::from_shape_fn((1, 100, 100), |(_, r, c)| {
        if (30..40).contains(&r) && (30..40).contains(&c) {
            4.5
        } else if (30..70).contains(&r) && (30..70).contains(&c) {
            4.0
        } else {
            0.5 * rng.next()
        }
    })
}

#[test]
fn hysteresis_recovers_objects_too_large_for_the_threshold() {
    let vol = large_object();
    let run = |grow_k| {
        let p = DetectParams {
            grow_k,
            statistics: Statistics::Paper,
            ..per_field()
        };
        Detector::new(p).unwrap().detect_magnitudes(vol.view()).unwrap()
    };
    // 16 % of the pixels at ≈ 4 give 𝔐 ≈ 0.86, σ ≈ 1.39: T ≈ 7.8 for k = 5, above the whole
    // object, so k = 5 alone finds nothing (an object must cover < 1/26 of the field).
    let paper = run(5.0);
    assert!(paper.detections.is_empty(), "{:?}", paper.detections);
    // The robust statistics (the default) see through it: the median and MAD are the
    // background's (0.25 and 0.125 for uniform noise in [0, 0.5)), T ≈ 0.25 + 5·1.4826·0.125
    // ≈ 1.2, and the whole square is one detection at k = 5 without any growing.
    let robust = Detector::new(DetectParams {
        grow_k: 5.0,
        ..per_field()
    })
    .unwrap()
    .detect_magnitudes(vol.view())
    .unwrap();
    assert_eq!(robust.detections.len(), 1, "{:?}", robust.detections);
    assert_eq!(robust.detections[0].bbox, BBox::new(30.0, 30.0, 40.0, 40.0));
    // With k = 2.5 for the seeds (T ≈ 4.3, only the 4.5 patch clears it) and growth down to
    // grow_k = 1 (≈ 2.2): the fast patch alone, or the whole object.
    let seeds = Detector::new(DetectParams {
        k: 2.5,
        grow_k: 2.5,
        statistics: Statistics::Paper,
        ..per_field()
    })
    .unwrap()
    .detect_magnitudes(vol.view())
    .unwrap();
    assert_eq!(seeds.detections.len(), 1);
    assert_eq!(seeds.detections[0].bbox, BBox::new(30.0, 30.0, 10.0, 10.0));
    let grown = Detector::new(DetectParams {
        k: 2.5,
        grow_k: 1.0,
        statistics: Statistics::Paper,
        ..per_field()
    })
    .unwrap()
    .detect_magnitudes(vol.view())
    .unwrap();
    assert_eq!(grown.detections.len(), 1);
    let d = &grown.detections[0];
    // The whole square (the radius-1 opening rounds off its 4 corners), centred on it; the
    // score is still the seed's peak over T_i.
    assert_eq!(d.bbox, BBox::new(30.0, 30.0, 40.0, 40.0));
    assert_eq!(d.area, 1600 - 4);
    assert!((d.centroid.0 - 50.0).abs() < 0.1 && (d.centroid.1 - 50.0).abs() < 0.1);
    assert_eq!(d.score, seeds.detections[0].score);
    // A region of the low mask without a seed is not kept: growing never adds detections.
    let mut two = vol.clone();
    for r in 80..90 {
        for c in 80..90 {
            two[[0, r, c]] = 3.0; // above the low threshold only
        }
    }
    let p = DetectParams {
        k: 2.5,
        grow_k: 1.0,
        statistics: Statistics::Paper,
        ..per_field()
    };
    assert_eq!(
        Detector::new(p)
            .unwrap()
            .detect_magnitudes(two.view())
            .unwrap()
            .detections
            .len(),
        1
    );
}

#[test]
fn detections_carry_their_region_flows() {
    let mag = synthetic();
    let flows = FlowVolume::from_complex(mag.mapv(|m| Complex::new(m, 0.0)));
    // Optical flow: (x + 0.5, 1) px at column x, camera flow (0.25, −0.5) everywhere; a
    // region's mean optical flow is then (its centroid's x, 1), exactly up to rounding.
    let image = FlowVolume::from_complex(Array3::from_shape_fn((T, H, W), |(_, _, c)| {
        Complex::new(c as f32 + 0.5, 1.0)
    }));
    let camera = FlowVolume::from_complex(Array3::from_elem((T, H, W), Complex::new(0.25, -0.5)));
    let motion = MotionVolumes {
        image: &image,
        camera: &camera,
    };
    let with = detect_volume_with(&flows, motion, &per_field()).unwrap();
    let without = detect_volume(&flows, &per_field()).unwrap();
    assert_eq!(with.detections.len(), T);
    for (a, b) in with.detections.iter().zip(&without.detections) {
        assert_eq!(b.flow, None);
        let f = a.flow.expect("measured");
        // f64 sums of ≤ 100 values below 100: 1e-9 covers the rounding.
        assert!((f.image.0 - a.centroid.0).abs() < 1e-9 && (f.image.1 - 1.0).abs() < 1e-9);
        assert_eq!(f.camera, (0.25, -0.5));
        assert_eq!(
            Detection {
                flow: None,
                ..a.clone()
            },
            *b
        );
    }
    let short = FlowVolume::zeros(T - 1, H, W);
    let e = detect_volume_with(
        &flows,
        MotionVolumes {
            image: &image,
            camera: &short,
        },
        &per_field(),
    )
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        format!(
            "detection: the camera flow volume is ({}, {H}, {W}) (T, H, W), the detected flow ({T}, {H}, {W})",
            T - 1
        )
    );
}

/// Turbulence-like flow whose direction flips from field to field (its sum over two fields
/// cancels), uniform in [−1, 1]² px, and a slow object: a 12 × 12 square moving right by
/// 0.5 px a field with flow (1, 0) px, under the same flipping noise.
fn flickering(t: usize) -> FlowVolume {
    let mut rng = Lcg(9);
    let mut vol = FlowVolume::zeros(t, H, W);
    let planes = vol.as_complex_mut();
    let noise: Vec<Complex> = (0..H * W)
        .map(|_| Complex::new(2.0 * rng.next() - 1.0, 2.0 * rng.next() - 1.0))
        .collect();
    for i in 0..t {
        let s = if i % 2 == 0 { 1.0 } else { -1.0 };
        let c0 = 20 + i / 2;
        for r in 0..H {
            for c in 0..W {
                let mut z = noise[r * W + c] * s;
                if (26..38).contains(&r) && (c0..c0 + 12).contains(&c) {
                    z += Complex::new(1.0, 0.0);
                }
                planes[[i, r, c]] = z;
            }
        }
    }
    vol
}

/// One detection in each of `fields`, centred within 3 px of [`flickering`]'s square (its
/// centre moves 1/2 px per field; integration smears it by a pixel or two).
fn assert_finds_the_flickering_square(found: &VolumeDetections, fields: std::ops::Range<usize>) {
    for i in fields {
        let here: Vec<&Detection> = found.detections.iter().filter(|d| d.frame == i).collect();
        assert_eq!(here.len(), 1, "field {i}: {here:#?}");
        let cx = 20.0 + (i / 2) as f64 + 6.0;
        assert!(
            (here[0].centroid.0 - cx).abs() < 3.0 && (here[0].centroid.1 - 32.0).abs() < 3.0,
            "{:?}",
            here[0]
        );
    }
}

#[test]
fn temporal_integration_finds_a_weak_object_under_flickering_flow() {
    // Per field the object's |n + 1| ≤ 2.24 px never clears median + 5·1.4826·MAD of the
    // noise's magnitudes (about 0.77 + 5·1.4826·0.25 ≈ 2.6 px for the uniform square). The
    // mean over 5 centred fields leaves ±1/5 of the noise (≤ 0.28 px) and the object's 1 px,
    // far above the threshold: it is found in every field from field 3 on (at the start, the
    // windows hold 3 and 4 fields, in which this synthetic noise cancels to 1/3 and exactly 0,
    // and the statistics pooled over fields 0–2 are those of a mixture: field 2's threshold
    // is 1.15 px), its centroid within 3 px of the square's centre (the square moves 2 px over the window;
    // growing and closing add a pixel or two at the edges).
    let t = 12;
    let vol = flickering(t);
    let plain = Detector::new(per_field()).unwrap().detect_flows(&vol).unwrap();
    let on_object = |d: &Detection| (d.centroid.1 - 32.0).abs() < 6.0;
    assert!(
        plain.detections.iter().filter(|d| on_object(d)).count() == 0,
        "{:#?}",
        plain.detections
    );
    let params = DetectParams {
        integrate: 5,
        ..per_field()
    };
    let integrated = Detector::new(params).unwrap().detect_flows(&vol).unwrap();
    assert_finds_the_flickering_square(&integrated, 3..t);
    // An even window has no centre.
    let even = DetectParams {
        integrate: 4,
        ..per_field()
    };
    assert!(Detector::new(even).unwrap_err().to_string().contains("integrate = 4"));
}

#[test]
fn trailing_integration_is_causal_and_finds_the_weak_object() {
    use crate::detect::Integration;
    // As in the centred test above, the mean of 5 fields (trailing: fields i − 4 … i) leaves
    // ±1/5 of the flickering noise and the object's 1 px: found in every field from field 5
    // on (field 4's threshold pools fields 0–4, and fields 0 and 2, means of one and three
    // fields, hold more of the noise: 1.2 px, above the object). The square moves 1/2 px
    // per field, so the mean of the last 5 fields lags it by about 1 px: its centroid within
    // 3 px of the square's centre, as in the centred test.
    let t = 12;
    let vol = flickering(t);
    let params = DetectParams {
        integrate: 5,
        integration: Integration::Trailing,
        ..per_field()
    };
    assert_eq!(params.delay(), 0);
    let det = Detector::new(params).unwrap();
    let whole = det.detect_flows(&vol).unwrap();
    assert_finds_the_flickering_square(&whole, 5..t);
    // Causal: field i's detections and threshold are the same when the clip ends at field i
    // (exactly: the same sums over the same fields).
    for end in [4, 8] {
        let part = FlowVolume::from_complex(vol.as_complex().slice(ndarray::s![..=end, .., ..]).to_owned());
        let cut = det.detect_flows(&part).unwrap();
        let at = |d: &VolumeDetections| -> Vec<Detection> {
            d.detections.iter().filter(|x| x.frame == end).cloned().collect()
        };
        assert_eq!(at(&cut), at(&whole), "field {end}");
        assert_eq!(cut.thresholds[end], whole.thresholds[end]);
    }
    // Centred integration of the same fields is not causal: field 3 pools fields 1 … 5, and
    // the clip cut at field 3 changes it.
    let centred = Detector::new(DetectParams {
        integrate: 5,
        ..per_field()
    })
    .unwrap();
    let part = FlowVolume::from_complex(vol.as_complex().slice(ndarray::s![..=3, .., ..]).to_owned());
    assert_ne!(
        centred.detect_flows(&part).unwrap().thresholds[3],
        centred.detect_flows(&vol).unwrap().thresholds[3]
    );
    // An integration length of 0 is refused whatever the window.
    let none = DetectParams {
        integrate: 0,
        integration: Integration::Trailing,
        ..per_field()
    };
    assert!(Detector::new(none).unwrap_err().to_string().contains("integrate = 0"));
}

/// `t` fields of faint noise (each component in ±0.25 px/frame) with an 8 × 8 square of flow
/// (3, 0) px/frame at rows 28–35 that moves 3 px to the right per field (from col 10), and the
/// same volume as the optical flow (the camera flow zero), for region flows.
fn fast_square(t: usize) -> FlowVolume {
    moving_squares(t, 5, &[(28, 10, 3)])
}

/// 8 × 8 squares over noise in [−0.25, 0.25) px per component (an [`Lcg`] of `seed`): each
/// `(top row, first column, step)` moves `step` px per field along the columns, with flow
/// `(step, 0)` added inside it.
fn moving_squares(t: usize, seed: u64, squares: &[(usize, i64, i64)]) -> FlowVolume {
    let mut rng = Lcg(seed);
    let mut vol = FlowVolume::zeros(t, H, W);
    let planes = vol.as_complex_mut();
    for i in 0..t {
        for r in 0..H {
            for c in 0..W {
                let mut z = Complex::new(0.5 * rng.next() - 0.25, 0.5 * rng.next() - 0.25);
                for &(top, left, step) in squares {
                    let c0 = left + step * i as i64;
                    if (top..top + 8).contains(&r) && (c0..c0 + 8).contains(&(c as i64)) {
                        z += Complex::new(step as f32, 0.0);
                    }
                }
                planes[[i, r, c]] = z;
            }
        }
    }
    vol
}

/// The detections of field `i`.
fn in_field(v: &VolumeDetections, i: usize) -> Vec<Detection> {
    v.detections.iter().filter(|d| d.frame == i).cloned().collect()
}

#[test]
fn refinement_keeps_a_fast_objects_own_box_where_integration_smears_it() {
    // Integrating 9 fields smears the square over its path: about 8 + 3·8 = 32 px wide in
    // the middle fields (less at the clip's ends, where fewer fields are pooled). The square
    // clears the threshold in its own field (3 px against noise ≤ 0.36 px), so refinement
    // replaces the smear by the field's own region: 8 px wide, or 10 with the grown edge
    // (growing into 𝔐 + 3σ and closing add at most a pixel a side), centred on the square
    // within 1 px, with the square's own region flow (3, 0) within the noise's mean over 64
    // pixels (≤ 0.25 px).
    let t = 12;
    let vol = fast_square(t);
    let zero = FlowVolume::zeros(t, H, W);
    let motion = MotionVolumes {
        image: &vol,
        camera: &zero,
    };
    let run = |refine: bool| {
        let params = DetectParams {
            integrate: 9,
            refine,
            ..per_field()
        };
        Detector::new(params)
            .unwrap()
            .detect_flows_with(&vol, Some(motion))
            .unwrap()
    };
    let smeared = run(false);
    let refined = run(true);
    for i in 4..t - 4 {
        let (s, r) = (in_field(&smeared, i), in_field(&refined, i));
        assert_eq!(s.len(), 1, "field {i}: {s:#?}");
        assert_eq!(r.len(), 1, "field {i}: {r:#?}");
        assert!(
            s[0].bbox.width >= 24.0,
            "field {i}: integration alone smears, {:?}",
            s[0].bbox
        );
        assert!(r[0].bbox.width <= 10.0, "field {i}: {:?}", r[0].bbox);
        let cx = 10.0 + 3.0 * i as f64 + 4.0;
        assert!((r[0].centroid.0 - cx).abs() <= 1.0, "field {i}: {:?}", r[0].centroid);
        let flow = r[0].flow.unwrap().image;
        assert!(
            (flow.0 - 3.0).abs() <= 0.25 && flow.1.abs() <= 0.25,
            "field {i}: {flow:?}"
        );
    }
    // Without integration refinement has nothing to refine: the paper's detector.
    let plain = |refine: bool| {
        Detector::new(DetectParams { refine, ..per_field() })
            .unwrap()
            .detect_flows(&vol)
            .unwrap()
    };
    assert_eq!(plain(true), plain(false));
}

#[test]
fn refinement_drops_a_fields_own_region_that_integration_does_not_confirm() {
    // A 6 × 6 patch of flow (1.2, 0) px/frame in one field only (field 6 of 13, rows 10–15,
    // cols 60–65): in its own field it clears the threshold (median + 5·1.4826·MAD of the
    // noise's magnitudes, 0.57 px), so the paper's per-field detector reports it; the mean
    // over 9 fields holds a ninth of it (0.13 px) plus the noise's mean, under the integrated
    // threshold (0.24 px; the noise's mean over 9 fields is about 0.06 px), so integration does not confirm it and refinement drops it.
    // The fast square is found in field 6 either way.
    let t = 13;
    let mut vol = fast_square(t);
    {
        let planes = vol.as_complex_mut();
        for r in 10..16 {
            for c in 60..66 {
                planes[[6, r, c]] += Complex::new(1.2, 0.0);
            }
        }
    }
    let on_patch = |d: &&Detection| d.frame == 6 && d.bbox.contains(62.5, 12.5);
    let plain = Detector::new(per_field()).unwrap().detect_flows(&vol).unwrap();
    assert_eq!(
        plain.detections.iter().filter(on_patch).count(),
        1,
        "{:#?}",
        plain.detections
    );
    let refined = Detector::new(DetectParams {
        integrate: 9,
        ..per_field()
    })
    .unwrap()
    .detect_flows(&vol)
    .unwrap();
    assert_eq!(
        refined.detections.iter().filter(on_patch).count(),
        0,
        "{:#?}",
        refined.detections
    );
    assert_eq!(refined.detections.iter().filter(|d| d.frame == 6).count(), 1);
}

/// Two 8 × 8 squares crossing: A in rows 24–31 moving (+2, 0) px per field from col 20, B in
/// rows 32–39 moving (−2, 0) from col 68 (they pass each other at field 12, in touching rows).
fn crossing_squares(t: usize) -> FlowVolume {
    moving_squares(t, 9, &[(24, 20, 2), (32, 68, -2)])
}

#[test]
fn crossing_objects_stay_two_detections_by_their_flow() {
    // Integrating 9 fields smears each square over 32 px along its path, so from field 4 on
    // the two smears touch and make one integrated region. Grouping every own region of an
    // integrated region together (group_difference 2, no splitting: the rule before issue
    // 14's flow rules) then gives one detection in fields 8–16; grouping by flow gives two,
    // and in field 12, where the squares' columns coincide and their own regions join into
    // one (touching rows; the closing of radius 2 joins them while they are within about
    // 4 px, fields 9–15), the split by flow separates them again. In fields 8 and 16 (8 px
    // apart) the own regions are separate, so grouping by flow alone gives two there. Each
    // detection must be centred on its square within 1.5 px (the grown edge and the closing
    // add at most a pixel a side) and carry its square's flow within 0.25 px (the noise's
    // mean over 64 pixels is well under that).
    let t = 25;
    let vol = crossing_squares(t);
    let zero = FlowVolume::zeros(t, H, W);
    let motion = MotionVolumes {
        image: &vol,
        camera: &zero,
    };
    let run = |split_coherence: f64, group_difference: f64| {
        let params = DetectParams {
            integrate: 9,
            split_coherence,
            group_difference,
            core: 0.5,
            ..per_field()
        };
        Detector::new(params)
            .unwrap()
            .detect_flows_with(&vol, Some(motion))
            .unwrap()
    };
    // The flow rules as eval/flow-rules.toml turns them on (off by default).
    let by_flow = run(0.6, 1.0);
    let unsplit = run(0.0, 1.0);
    let together = run(0.0, 2.0);
    for i in 8..=16 {
        assert_eq!(
            in_field(&together, i).len(),
            1,
            "field {i}: {:#?}",
            in_field(&together, i)
        );
        if [8, 12, 16].contains(&i) {
            assert_eq!(
                in_field(&unsplit, i).len(),
                if i == 12 { 1 } else { 2 },
                "field {i}: {:#?}",
                in_field(&unsplit, i)
            );
        }
        let d = in_field(&by_flow, i);
        assert_eq!(d.len(), 2, "field {i}: {d:#?}");
        for (centre, vx) in [((20 + 2 * i + 4) as f64, 2.0), ((68 - 2 * i + 4) as f64, -2.0)] {
            let row = if vx > 0.0 { 28.0 } else { 36.0 };
            let found = d.iter().find(|d| (d.flow.unwrap().image.0 - vx).abs() <= 0.25);
            let found = found.unwrap_or_else(|| panic!("field {i}: no detection moving {vx}: {d:#?}"));
            assert!(
                (found.centroid.0 - centre).abs() <= 1.5 && (found.centroid.1 - row).abs() <= 1.5,
                "field {i}: {:?} against ({centre}, {row})",
                found.centroid
            );
            assert!(found.flow.unwrap().image.1.abs() <= 0.25, "field {i}: {found:?}");
        }
    }
}

/// A 12 × 12 square moving 2 px per field along the columns (top row 26, first column 8 at
/// field 0) whose flow `(2, 0)` is low-passed by a Gaussian of σ = 2 px, as the cartoon of a
/// rigid object is, over noise in [−0.05, 0.05) px per component.
fn blurred_square(t: usize) -> FlowVolume {
    let sigma = 2.0f32;
    let taps: Vec<f32> = (-6i32..=6)
        .map(|d| (-((d * d) as f32) / (2.0 * sigma * sigma)).exp())
        .collect();
    let norm: f32 = taps.iter().sum();
    let inside = |r: i64, c: i64, i: usize| (26..38).contains(&r) && (8 + 2 * i as i64..20 + 2 * i as i64).contains(&c);
    let mut rng = Lcg(7);
    let mut vol = FlowVolume::zeros(t, H, W);
    let planes = vol.as_complex_mut();
    for i in 0..t {
        for r in 0..H as i64 {
            for c in 0..W as i64 {
                // The separable Gaussian of the square's indicator, by direct sums.
                let mut v = 0.0f32;
                for (a, ta) in taps.iter().enumerate() {
                    for (b, tb) in taps.iter().enumerate() {
                        if inside(r + a as i64 - 6, c + b as i64 - 6, i) {
                            v += ta * tb;
                        }
                    }
                }
                let z = Complex::new(
                    2.0 * v / (norm * norm) + 0.1 * rng.next() - 0.05,
                    0.1 * rng.next() - 0.05,
                );
                planes[[i, r as usize, c as usize]] = z;
            }
        }
    }
    vol
}

#[test]
fn the_core_cuts_a_low_passed_objects_region_to_the_object() {
    // Grown down to 𝔐 + 3σ of the noise (a few hundredths of a px), the square's region takes
    // in its blurred skirt, which stays above that for about 2σ = 4 px outside each edge: the
    // box is 20 px wide (at least 15 asserted: 1.28σ a side, where the skirt is 0.1 of the
    // plateau, already gives 17). The default core keeps the
    // pixels above 0.6 of the region's 0.75 quantile, which is the plateau (2 px) within a
    // few per cent: the 0.57 contour of a blurred edge lies 0.18σ ≈ 0.4 px inside it, so the
    // box is 12 px within 1.5 (the 0.4 px, and half a pixel of rounding on each side).
    let t = 12;
    let vol = blurred_square(t);
    let run = |core: f64| {
        let params = DetectParams {
            integrate: 9,
            core,
            ..DetectParams::default()
        };
        Detector::new(params).unwrap().detect_flows(&vol).unwrap()
    };
    let whole = run(0.0);
    let cored = run(DetectParams::default().core);
    for i in 4..t - 4 {
        let (w, c) = (in_field(&whole, i), in_field(&cored, i));
        assert_eq!(w.len(), 1, "field {i}: {w:#?}");
        assert_eq!(c.len(), 1, "field {i}: {c:#?}");
        assert!(
            w[0].bbox.width >= 15.0 && w[0].bbox.height >= 15.0,
            "field {i}: {:?}",
            w[0].bbox
        );
        for side in [c[0].bbox.width, c[0].bbox.height] {
            assert!((side - 12.0).abs() <= 1.5, "field {i}: {:?}", c[0].bbox);
        }
        // Centred on the square within half a pixel (the cut is symmetric).
        let (cx, cy) = (8.0 + 2.0 * i as f64 + 6.0, 26.0 + 6.0);
        assert!(
            (c[0].centroid.0 - cx).abs() <= 0.5 && (c[0].centroid.1 - cy).abs() <= 0.5,
            "field {i}: {:?}",
            c[0].centroid
        );
    }
}
