//! Tests of the scenes for issue 14's failure classes: each preset has the property that
//! defines its class, its ground truth stays exact, the options are off by default (and then
//! change nothing), and bad values are named errors.

use super::*;
use crate::core::{BBox, NoProgress};
use crate::motion::normalisation_px;

/// A preset without turbulence (boxes, labels and flows do not depend on it; the clean
/// frames are the frames), `frames` long.
fn clean_preset(name: &str, frames: usize) -> SceneParams {
    let mut p = preset(name).unwrap();
    p.turbulence = None;
    p.frames = frames;
    p
}

fn render(p: &SceneParams) -> SimulatedSequence {
    render_scene(p, &NoProgress).unwrap()
}

/// The box of object `id` in frame `k`, if it is boxed there.
fn bbox(s: &SimulatedSequence, id: u64, k: usize) -> Option<BBox> {
    s.tracks
        .iter()
        .find(|t| t.id == id)?
        .states
        .iter()
        .find(|st| st.frame == k)
        .map(|st| st.bbox)
}

fn centre(b: &BBox) -> (f64, f64) {
    (b.left + 0.5 * b.width, b.top + 0.5 * b.height)
}

/// Mean and largest |clean k − frame k + 1 rendered at x + flow(x)| over the pixels `keep`
/// selects outside occlusions (the renderer's own consistency, no image resampling), and
/// how many pixels were compared.
fn consistency(p: &SceneParams, frames: usize, keep: impl Fn(u8) -> bool) -> (f64, f64, usize) {
    let mut r = SceneRenderer::new(p).unwrap();
    let (mut sum, mut max, mut n) = (0.0f64, 0.0f64, 0usize);
    for k in 0..frames {
        let f = r.next_frame().unwrap().unwrap();
        let (flow, occ) = (f.flow.unwrap(), f.occlusion.unwrap());
        for ((row, c), &o) in occ.indexed_iter() {
            if o || !keep(f.labels[[row, c]]) {
                continue;
            }
            let (x, y) = (
                c as f64 + f64::from(flow.u()[[row, c]]),
                row as f64 + f64::from(flow.v()[[row, c]]),
            );
            let d = f64::from((r.composite(k + 1, x, y).0 - f.clean[[row, c]]).abs());
            sum += d;
            max = max.max(d);
            n += 1;
        }
    }
    (sum / n.max(1) as f64, max, n)
}

#[test]
fn approach_grows_from_one_to_ten_percent_of_the_frame_with_exact_truth() {
    let p = clean_preset("approach", 48);
    let s = render(&p);
    let area = (p.width * p.height) as f64;
    let pixels = |k: usize| s.labels[k].iter().filter(|&&l| l == LABEL_OBJECT0).count() as f64;
    // The sprite is 24 × 15 px with rounded corners (r = w/4): 360 − (4 − π)·3.75² = 348 px², so
    // 0.94 % of 192²; antialiased edges count where alpha ≥ ½, which keeps the count within a
    // few pixels of the area. Bound: [0.8 %, 1.2 %].
    let first = pixels(0) / area;
    assert!((0.008..=0.012).contains(&first), "first frame: {:.3} %", 100.0 * first);
    // ×10 by construction, times the hand-held camera's own scale change at the object (the
    // divergence of its pan and tilt, 3(ωx·y − ωy·x), up to ~5e-3 per frame off-centre, of
    // either sign) and the pixel count's edge error (±2 % at the first size). Measured ×9.5
    // (0.95 % → 9.0 %). Bound: [8, 12], the issue's.
    let growth = pixels(47) / pixels(0);
    assert!((8.0..=12.0).contains(&growth), "pixel area ×{growth:.2}");
    let last = pixels(47) / area;
    assert!((0.08..=0.12).contains(&last), "last frame: {:.2} %", 100.0 * last);
    // The truth box grows with it: boxes are whole pixels holding every touched pixel, about
    // one pixel wider than the sprite on each side, which pulls the ratio of box areas below
    // the sprite's (26·17 / 24·15 at the start, 1.04 at the end: ×8.9 for an axis-aligned
    // sprite), and the heading (fixed: no turning) changes both boxes alike. Measured ×9.7.
    // Bound: [8, 12].
    let (b0, b1) = (bbox(&s, 1, 0).unwrap(), bbox(&s, 1, 47).unwrap());
    let ratio = b1.area() / b0.area();
    assert!((8.0..=12.0).contains(&ratio), "box area ×{ratio:.2}: {b0:?} → {b1:?}");
    assert_eq!(s.tracks[0].states.len(), 48, "boxed in every frame");
    // The true flow includes the expansion: the map on the object is the similarity of its
    // states, whose scale ratio f is the own growth g = 10^(1/94) = 1.0248 per frame times the
    // camera's scale change there, so the flow's divergence is 2(f cos Δθ − 1) ≈ 2(f − 1).
    // Measured by central differences inside the object, where the flow is affine: exact up
    // to the f32 rounding of ~5 px values (1e-6) and the turn's cos Δθ (Δθ ≲ 1e-2: 1e-4);
    // measured 6e-7 off.
    let g = 10f64.powf(1.0 / 94.0);
    let f_state = s.objects[0].states[21].scale / s.objects[0].states[20].scale;
    assert!(
        (f_state / g - 1.0).abs() < 0.01,
        "scale ratio {f_state} vs own growth {g}"
    );
    let (f, lab) = (&s.flows[20], &s.labels[20]);
    let (mut div, mut n) = (0.0, 0usize);
    for r in 1..p.height - 1 {
        for c in 1..p.width - 1 {
            let inside = [(r, c), (r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)]
                .iter()
                .all(|&rc| lab[rc] == LABEL_OBJECT0);
            if inside {
                div += 0.5 * f64::from(f.u()[[r, c + 1]] - f.u()[[r, c - 1]])
                    + 0.5 * f64::from(f.v()[[r + 1, c]] - f.v()[[r - 1, c]]);
                n += 1;
            }
        }
    }
    let div = div / n as f64;
    assert!(
        n > 500 && (div - 2.0 * (f_state - 1.0)).abs() < 2e-4,
        "divergence {div:.5} over {n} px vs {f_state}"
    );
    // And it is exact: frame k + 1 rendered where the flow takes each object pixel looks as
    // frame k did there (bounds of `the_renderer_is_consistent_with_its_true_flow`: mean 0.01,
    // max 0.3 grey levels, from the camera maps' interpolation; measured mean 6e-7, max 2e-5).
    let (mean, max, n) = consistency(&clean_preset("approach", 6), 5, |l| l == LABEL_OBJECT0);
    assert!(
        n > 1000 && mean < 0.01 && max < 0.3,
        "object: mean {mean:.4}, max {max:.3} over {n} px"
    );
}

#[test]
fn follow_keeps_the_object_near_the_centre_while_the_background_streams_past() {
    let p = clean_preset("follow", 48);
    let s = render(&p);
    let (cx, cy) = (0.5 * p.width as f64, 0.5 * p.height as f64);
    let speed = p.objects.speed_px;
    // The operator's error: AR(1) of RMS 0.3 px/frame (ρ = 0.85), a fifth corrected per frame:
    // the offset is a filtered AR(1) of stationary RMS 0.3 · 1.67 · 2.29 ≈ 1.1 px per axis,
    // 1.6 px in distance; the box centre adds at most ½ px of rounding each way. Bound: 5 px
    // (about 3 RMS, over 48 correlated frames); measured 2.1 px.
    let mut worst: f64 = 0.0;
    for k in 0..p.frames {
        let (x, y) = centre(&bbox(&s, 1, k).expect("boxed in every frame"));
        worst = worst.max((x - cx).hypot(y - cy));
    }
    assert!(worst < 5.0, "box centre up to {worst:.2} px from the frame centre");
    // The background streams past at the object's speed or more: at the centre the camera
    // flow cancels the object's own 1.5 px/frame up to the correction and the error (mean
    // magnitude ≈ 0.3 px: bound 0.8 × speed; measured 1.52); elsewhere eq. 1's pan and tilt
    // flow is 1 to 3 times the centre's (the singular values of its 2 × 2 matrix at a
    // corner), so its mean over the background is at least the speed (measured 2.06).
    let (mut at_centre, mut on_background, mut n) = (0.0, 0.0, 0usize);
    for k in 0..p.frames - 1 {
        let f = s.camera_flow(k);
        let m = |r: usize, c: usize| f64::from(f.u()[[r, c]]).hypot(f64::from(f.v()[[r, c]]));
        at_centre += m(p.height / 2, p.width / 2) / (p.frames - 1) as f64;
        for ((r, c), &l) in s.labels[k].indexed_iter() {
            if l == LABEL_FAR {
                on_background += m(r, c);
                n += 1;
            }
        }
    }
    let on_background = on_background / n as f64;
    assert!(
        at_centre >= 0.8 * speed,
        "camera flow at the centre: {at_centre:.3} px/frame"
    );
    assert!(
        on_background >= speed,
        "camera flow on the background: {on_background:.3} px/frame"
    );
    // Relative to the scene the object still moves at its own speed: its step minus the
    // camera's flow at its centre is `speed · scale` (the scale stays within 1 % of 1 without
    // translation or growth), to rounding.
    let o = &s.objects[0];
    for k in 0..p.frames - 1 {
        let (a, b) = (o.states[k].centre, o.states[k + 1].centre);
        let (u, v) = s.camera[k].flow_at(a[0], a[1], p.height, p.width, 1.0);
        let own = (b[0] - a[0] - u).hypot(b[1] - a[1] - v);
        assert!(
            (own - speed * o.states[k].scale).abs() < 1e-9,
            "frame {k}: own motion {own}"
        );
        assert!((o.states[k].scale - 1.0).abs() < 0.01);
    }
    // The truth camera flow is the recorded motion's eq. 1 (pure pan and tilt), as for every
    // mode, and the true flow on the background is that camera flow.
    assert!(s.camera.iter().all(|m| m.t_over_z == [0.0; 3] && m.omega[2] == 0.0));
    let f = &s.flows[10];
    let cam = s.camera_flow(10);
    for ((r, c), &l) in s.labels[10].indexed_iter() {
        if l == LABEL_FAR {
            assert_eq!((f.u()[[r, c]], f.v()[[r, c]]), (cam.u()[[r, c]], cam.v()[[r, c]]));
        }
    }
    // With no operator error the object does not move in the image: its centre stays at
    // the frame centre to the rounding of the 2 × 2 solve (1e-9 px).
    let mut still = p.clone();
    still.camera.speed_px = 0.0;
    still.frames = 12;
    let r = SceneRenderer::new(&still).unwrap();
    let c0 = r.objects()[0].states[0].centre;
    for st in &r.objects()[0].states {
        assert!((st.centre[0] - c0[0]).abs() < 1e-9 && (st.centre[1] - c0[1]).abs() < 1e-9);
    }
}

#[test]
fn poles_are_a_depth_step_in_the_camera_truth_and_never_boxed() {
    let p = clean_preset("poles", 6);
    let near = p.near_layer.unwrap();
    let s = render(&p);
    for k in 0..5 {
        let (cam, layered, flow) = (s.camera_flow(k), &s.camera_flow_layered(k), &s.flows[k]);
        let (mut n_near, mut n_far) = (0usize, 0usize);
        let (mut ratio, mut far_u) = (0.0, 0.0);
        for ((r, c), &l) in s.labels[k].indexed_iter() {
            let (cu, lu) = (f64::from(cam.u()[[r, c]]), f64::from(layered.u()[[r, c]]));
            match l {
                LABEL_NEAR => {
                    // A trucking camera: eq. 1 is its translation term alone, times the depth
                    // ratio at the poles' depth; f32 rounding of ~2.5 px values: 1e-5.
                    assert!((lu - near.depth_ratio * cu).abs() < 1e-5, "{r},{c}: {lu} vs {cu}");
                    assert_eq!(flow.u()[[r, c]], layered.u()[[r, c]]);
                    ratio += f64::from(flow.u()[[r, c]]);
                    n_near += 1;
                }
                LABEL_FAR => {
                    assert_eq!((lu, layered.v()[[r, c]]), (cu, cam.v()[[r, c]]));
                    far_u += f64::from(flow.u()[[r, c]]);
                    n_far += 1;
                }
                _ => assert_eq!(layered.u()[[r, c]], cam.u()[[r, c]], "under an object"),
            }
        }
        // Three poles of 6 px over the whole height of 192: about 3 · 6 · 192 = 3500 px.
        assert!(n_near > 2000, "frame {k}: {n_near} pole pixels");
        // In the image the poles move 2.5 times as fast as the background (the same eq. 1,
        // uniform for a trucking camera: the ratio of the means is the depth ratio, 1e-4).
        let r = (ratio / n_near as f64) / (far_u / n_far as f64);
        assert!((r - near.depth_ratio).abs() < 1e-4, "frame {k}: parallax ×{r:.5}");
    }
    // The poles are not objects: without objects there is no box at all, and with one the
    // poles change only whether it is boxed (when they hide it), never its box, which is the
    // one it has without the poles.
    let mut empty = p.clone();
    empty.objects.count = 0;
    let e = render(&empty);
    assert!(e.tracks.is_empty() && e.labels.iter().all(|l| l.iter().all(|&x| x <= LABEL_NEAR)));
    let full = clean_preset("poles", 48);
    let (with, without) = (
        render(&full),
        render(&SceneParams {
            near_layer: None,
            ..full.clone()
        }),
    );
    let mut hidden = 0;
    for k in 0..full.frames {
        match (bbox(&with, 1, k), bbox(&without, 1, k)) {
            (Some(a), Some(b)) => assert_eq!(a, b, "frame {k}"),
            (None, Some(_)) => hidden += 1,
            (a, b) => panic!("frame {k}: {a:?} with the poles, {b:?} without"),
        }
    }
    assert!(hidden < full.frames / 2, "hidden in {hidden} frames");
    // A billboard is a depth step too, over a large panel.
    let mut b = p.clone();
    b.near_layer = Some(NearLayerParams::billboard());
    let s = render(&b);
    let n = s.labels[0].iter().filter(|&&l| l == LABEL_NEAR).count();
    assert!(n > 3000, "{n} billboard pixels");
    let (cam, layered) = (s.camera_flow(0), &s.camera_flow_layered(0));
    let i = s.labels[0].iter().position(|&l| l == LABEL_NEAR).unwrap();
    let (r, c) = (i / b.width, i % b.width);
    assert!((f64::from(layered.u()[[r, c]]) - 2.5 * f64::from(cam.u()[[r, c]])).abs() < 1e-5);
}

#[test]
fn dust_trails_behind_the_object_outside_its_box_with_divergent_flow() {
    let p = clean_preset("dust", 24);
    let s = render(&p);
    let bare = render(&SceneParams {
        plume: None,
        ..p.clone()
    });
    // Not an object: the boxes (and the object's states) are those of the scene without it.
    assert_eq!(s.tracks, bare.tracks);
    assert!(object_of_label(LABEL_PLUME).is_none() && object_of_label(LABEL_OBJECT0) == Some(1));
    let o = &s.objects[0];
    for k in 6..p.frames {
        // Where the dust shows: the clean frame differs by more than 10 grey levels from the
        // scene without it (the dust's mean 190 is 70 above the background's mean; 10 levels
        // is alpha ≈ 0.15, inside 2 radii of a blob).
        let (mut n, mut behind, mut boxed) = (0usize, 0usize, 0usize);
        let st = &o.states[k];
        let (dx, dy) = (st.heading.cos(), st.heading.sin());
        let b = bbox(&s, 1, k).unwrap();
        for ((r, c), &g) in s.clean[k].indexed_iter() {
            if (g - bare.clean[k][[r, c]]).abs() <= 10.0 {
                continue;
            }
            n += 1;
            let (x, y) = (c as f64 - st.centre[0], r as f64 - st.centre[1]);
            if x * dx + y * dy < 0.0 {
                behind += 1;
            }
            if b.contains(c as f64 + 0.5, r as f64 + 0.5) {
                boxed += 1;
            }
        }
        // Six or more frames after the first emission about a dozen blobs are alive, each of
        // a few hundred pixels above the threshold.
        assert!(n > 300, "frame {k}: {n} dust pixels");
        // Blobs start a radius behind the rear and drift backwards: every contrasted pixel lies
        // behind the object's centre (bound 99 %; measured 100 %), and at most a few per cent
        // inside its box, in the box's corners around a turned sprite (bound 10 %; measured
        // 1.2 to 4.4 %).
        assert!(behind as f64 >= 0.99 * n as f64, "frame {k}: {behind}/{n} behind");
        assert!(boxed as f64 <= 0.10 * n as f64, "frame {k}: {boxed}/{n} inside the box");
    }
    // Where the dust dominates it has its own flow, divergent: each blob's radius grows by
    // 8 % per frame, so its flow's divergence is 2 · 0.08 = 0.16 per frame, times the camera's
    // scale change (±5e-3: ±1e-3). Pixels where two blobs meet break the affine flow, so the
    // median over the pixels whose four neighbours are dust too is taken, within 0.005
    // (measured 0.157).
    // Every dust pixel is in the occlusion mask (semi-transparent: no surface is 99 % of it).
    let mut divs = Vec::new();
    for k in 6..p.frames - 1 {
        let (f, lab) = (&s.flows[k], &s.labels[k]);
        for r in 1..p.height - 1 {
            for c in 1..p.width - 1 {
                if lab[[r, c]] != LABEL_PLUME {
                    continue;
                }
                assert!(s.occlusion[k][[r, c]], "frame {k}: dust at {r},{c} not occluded");
                let inside = [(r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)]
                    .iter()
                    .all(|&rc| lab[rc] == LABEL_PLUME);
                if inside {
                    divs.push(
                        0.5 * f64::from(f.u()[[r, c + 1]] - f.u()[[r, c - 1]])
                            + 0.5 * f64::from(f.v()[[r + 1, c]] - f.v()[[r - 1, c]]),
                    );
                }
            }
        }
    }
    divs.sort_by(f64::total_cmp);
    let median = divs.get(divs.len() / 2).copied().unwrap_or(f64::NAN);
    assert!(
        divs.len() > 1000 && (median - 0.16).abs() < 0.005,
        "dust divergence {median:.4} over {} px",
        divs.len()
    );
}

#[test]
fn crossing_objects_meet_mid_clip_and_are_apart_at_both_ends() {
    let p = clean_preset("crossing", 48);
    let s = render(&p);
    let (first, last) = (0, p.frames - 1);
    for k in [first, last] {
        let (a, b) = (bbox(&s, 1, k).unwrap(), bbox(&s, 2, k).unwrap());
        // 1.5 px/frame each way for 23.5 frames: about 70 px apart, the sprites 20 px long.
        let d = centre(&a).0 - centre(&b).0;
        assert!(a.intersection(&b) == 0.0 && d.abs() > 50.0, "frame {k}: {a:?} {b:?}");
    }
    // Object 1 drives right, object 2 left: they have swapped sides at the end.
    let x = |id: u64, k: usize| centre(&bbox(&s, id, k).unwrap()).0;
    assert!(x(1, first) < x(2, first) && x(1, last) > x(2, last));
    // At the middle frame they meet at the centre: both boxed (object 1, 0.6 widths off
    // object 2's line, stays more than half visible), their boxes overlapping: the lines are
    // 7.2 px apart and the boxes 13 px tall, so they share about 6 of 13 rows over nearly their
    // whole length (bound: a quarter of the smaller box).
    let mid = (p.frames - 1) / 2;
    let (a, b) = (bbox(&s, 1, mid).unwrap(), bbox(&s, 2, mid).unwrap());
    assert!(
        a.intersection(&b) > 0.25 * a.area().min(b.area()),
        "frame {mid}: {a:?} {b:?}"
    );
    let (cx, cy) = centre(&a);
    assert!(
        (cx - 96.0).abs() < 4.0 && (cy - 96.0).abs() < 8.0,
        "object 1 at {cx},{cy}"
    );
    // Fixed occlusion order: where both sprites are opaque object 2 is in front.
    let (o1, o2) = (&s.objects[0], &s.objects[1]);
    let mut both = 0;
    for ((r, c), &l) in s.labels[mid].indexed_iter() {
        let (x, y) = (c as f64, r as f64);
        if o1.sample(mid, x, y).0 >= 1.0 && o2.sample(mid, x, y).0 >= 1.0 {
            both += 1;
            assert_eq!(l, LABEL_OBJECT0 + 1, "{r},{c}");
        }
    }
    assert!(both > 20, "{both} px where the two overlap");
    // With the lines 0 apart, object 2 hides object 1 at the crossing: it loses its box.
    let mut hide = p.clone();
    hide.objects.paths = ObjectPaths::Crossing { offset_widths: 0.0 };
    let h = render(&hide);
    assert!(bbox(&h, 1, mid).is_none() && bbox(&h, 2, mid).is_some());
}

#[test]
fn the_new_options_are_off_by_default_and_leave_scene_json_as_it_was() {
    // Off by default: the values that leave every path, layer and stream as before (the
    // renderer takes the old code's arithmetic for them: a scale factor of exactly 1.0, the
    // fence, no plume, random paths).
    let o = ObjectParams::default();
    assert_eq!((o.growth, o.paths), (1.0, ObjectPaths::Random));
    assert_eq!(o.growth_per_frame(48), 1.0);
    assert_eq!(o.linear_growth(), 1.0);
    assert_eq!(NearLayerParams::default().style, NearStyle::Fence);
    assert_eq!(SceneParams::default().plume, None);
    // scene.json of every earlier preset has no key for them, and one without them reads
    // back to the same parameters.
    for name in &PRESET_NAMES[..10] {
        let p = preset(name).unwrap();
        let text = serde_json::to_string(&p).unwrap();
        for key in ["growth", "paths", "style", "plume"] {
            assert!(!text.contains(&format!("\"{key}\"")), "{name}: {key} in {text}");
        }
        let back: SceneParams = serde_json::from_str(&text).unwrap();
        assert_eq!(back, p);
    }
    // The new ones are written, and read back.
    for name in &PRESET_NAMES[10..] {
        let p = preset(name).unwrap();
        let back: SceneParams = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
        assert_eq!(back, p, "{name}");
    }
}

#[test]
fn new_features_are_deterministic_and_independent_of_the_thread_count() {
    // Every new feature at once, small: a followed, growing object trailing dust behind a
    // billboard.
    let mut p = preset("dust").unwrap();
    p.frames = 5;
    p.width = 128;
    p.height = 112;
    p.camera = CameraParams {
        mode: CameraMode::Follow,
        speed_px: 0.2,
    };
    p.objects.growth = 2.0;
    p.near_layer = Some(NearLayerParams::billboard());
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| render(&p))
    };
    let (a, b) = (run(1), run(3));
    assert_eq!(a.frames, b.frames);
    assert_eq!(a.flows, b.flows);
    assert_eq!(a.camera_flow_layered(2), b.camera_flow_layered(2));
    assert_eq!(a.labels, b.labels);
    assert_eq!(a.tracks, b.tracks);
    assert!(a.labels.iter().any(|l| l.iter().any(|&x| x == LABEL_PLUME)));
    // The dust's blobs come from their own stream: another seed moves them.
    p.seed += 1;
    assert_ne!(render(&p).clean, a.clean);
}

#[test]
fn bad_values_of_the_new_options_are_named_errors() {
    let base = preset("tiny").unwrap();
    let check = |p: SceneParams, what: &str| {
        let e = SceneRenderer::new(&p).err().expect("must fail").to_string();
        assert!(e.contains(what), "{what}: {e}");
    };
    let with = |f: &dyn Fn(&mut SceneParams)| {
        let mut p = base.clone();
        f(&mut p);
        p
    };
    check(with(&|p| p.objects.growth = 0.0), "object_growth = 0");
    check(with(&|p| p.objects.growth = f64::NAN), "object_growth = NaN");
    check(with(&|p| p.objects.growth = 80.0), "does not fit");
    check(
        with(&|p| p.objects.paths = ObjectPaths::CROSSING),
        "needs at least 2 objects",
    );
    check(
        with(&|p| {
            p.objects.count = 2;
            p.objects.paths = ObjectPaths::Crossing { offset_widths: -1.0 };
        }),
        "crossing_offset = -1",
    );
    check(
        with(&|p| {
            p.camera.mode = CameraMode::Follow;
            p.objects.count = 0;
        }),
        "needs an object to follow",
    );
    check(
        with(&|p| {
            p.camera.mode = CameraMode::Follow;
            p.objects.speed_px = 3.0;
        }),
        "object_speed = 3",
    );
    check(
        with(&|p| {
            p.camera.mode = CameraMode::Follow;
            p.objects.count = 2;
            p.objects.paths = ObjectPaths::CROSSING;
        }),
        "crossing",
    );
    let dust = |f: &dyn Fn(&mut PlumeParams)| {
        let mut d = PlumeParams::default();
        f(&mut d);
        with(&|p| p.plume = Some(d))
    };
    check(dust(&|d| d.rate = 0.0), "dust.rate = 0");
    check(dust(&|d| d.life_frames = 1), "dust.life_frames = 1");
    check(dust(&|d| d.opacity = 1.5), "dust.opacity = 1.5");
    check(dust(&|d| d.radius = -1.0), "dust.radius = -1");
    let near = |n: NearLayerParams| with(&|p| p.near_layer = Some(n));
    check(
        near(NearLayerParams {
            depth_ratio: 0.5,
            ..NearLayerParams::poles()
        }),
        "near.depth_ratio = 0.5",
    );
    check(
        near(NearLayerParams {
            style: NearStyle::Billboard {
                bottom_fraction: 0.1,
                leg_px: 4.0,
            },
            ..NearLayerParams::billboard()
        }),
        "near.bottom_fraction = 0.1",
    );
    // The follow camera cannot be planned without its object.
    let cam = CameraParams {
        mode: CameraMode::Follow,
        speed_px: 0.3,
    };
    assert!(camera::trajectory(&cam, 64, 64, 5, 1).is_err());
    // The followed object's speed limit is the camera's, N/20 px/frame.
    assert!(normalisation_px(96, 96) / 20.0 < 3.0);
}
