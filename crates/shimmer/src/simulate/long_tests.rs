//! Long sequences (issue 15): every camera mode over 2000 frames, the stream, and the short
//! outputs' identity.

use std::collections::BTreeMap;

use super::*;
use crate::core::NoProgress;

/// The tiny preset at `size`² without turbulence (the long-sequence behaviour does not depend
/// on it; the degrader is tested on its own), `frames` long.
fn small(size: usize, frames: usize, mode: CameraMode) -> SceneParams {
    let mut p = preset("tiny").unwrap();
    (p.width, p.height, p.frames) = (size, size, frames);
    p.turbulence = None;
    p.camera.mode = mode;
    if mode == CameraMode::Follow {
        // Within the follow camera's limit at this size: speed + 4 × the operator's error
        // under N/20 = 1.2 px/frame.
        (p.objects.speed_px, p.camera.speed_px) = (0.6, 0.1);
    }
    p
}

/// One camera mode over 2000 frames of 48²: it renders, the camera stays within its bounds,
/// the background window stays small, and objects come and go (one test per mode below, so
/// that each takes a few seconds in a debug build).
fn runs_2000_frames_in_bounds_with_objects_coming_and_going(mode: CameraMode) {
    let (size, frames) = (48usize, 2000usize);
    let p = small(size, frames, mode);
    let mut r = SceneRenderer::new(&p).unwrap_or_else(|e| panic!("{mode:?}: {e}"));
    assert!(
        r.tiled_background(),
        "{mode:?}: a long sequence's background is made in tiles"
    );
    // The camera's summed rates stay in the long sequences' band: A + 2B/π with A = 0.3,
    // B = A/10 for the rotations and sideways translations (the walls only zoom), plus
    // f64 rounding of a 2000-term sum. The follow camera's pan and tilt: the object turns
    // back past a norm of max(0.1, 0.3 − 2v/(0.2 N)) at up to 0.2 rad/frame, a half circle
    // of diameter 2v/0.2 px over which the camera turns on by at most that over N.
    let follow = mode == CameraMode::Follow;
    let n = 0.5 * size as f64;
    let mut pose = [0.0f64; 5];
    for m in r.camera_motion() {
        for (p, v) in pose.iter_mut().zip(m.omega.iter().chain(&m.t_over_z[..2])) {
            *p += v;
        }
        if follow {
            let turn = 2.0 * p.objects.speed_px / 0.2 / n;
            let bound = (0.3 - turn).max(0.1) + turn + 1e-9;
            assert!(pose[0].hypot(pose[1]) <= bound, "{mode:?}: pose {pose:?}");
        } else {
            assert!(
                pose.iter().all(|p| p.abs() <= 0.3 + 0.06 / std::f64::consts::PI + 1e-9),
                "{mode:?}: pose {pose:?}"
            );
        }
    }
    // Per id: its boxed frames; per frame, boxes in the frame and each id once.
    let mut boxed: BTreeMap<u64, Vec<usize>> = BTreeMap::new();
    let (mut with_box, mut largest_window) = (0usize, 0usize);
    for k in 0..frames {
        // Every 250th frame rendered in full, to check the boxes against the labels.
        let (boxes, label_ids, labels) = if k % 250 == 125 {
            let f = r.next().unwrap().unwrap();
            (f.boxes, f.label_ids, Some(f.labels))
        } else {
            let t = r.next_truth().unwrap().unwrap();
            (t.boxes, t.label_ids, None)
        };
        let (w, h) = r.canvas_size();
        largest_window = largest_window.max(w * h);
        with_box += usize::from(!boxes.is_empty());
        for (i, b) in boxes.iter().enumerate() {
            let bb = b.bbox;
            assert!(
                bb.left >= 0.0 && bb.top >= 0.0 && bb.right() <= size as f64 && bb.bottom() <= size as f64,
                "{mode:?} frame {k}: {bb:?} outside the frame"
            );
            assert!(b.visible >= 0.5 && b.visible <= 1.0 + 1e-12);
            assert!(
                boxes[..i].iter().all(|o| o.id < b.id),
                "{mode:?} frame {k}: ids not in order"
            );
            assert!(
                label_ids.contains(&Some(b.id)),
                "{mode:?} frame {k}: {} has no label",
                b.id
            );
            boxed.entry(b.id).or_default().push(k);
        }
        if let Some(labels) = labels {
            // Every pixel labelled with a boxed object lies in its box.
            for ((row, c), &l) in labels.indexed_iter() {
                let id = object_of_label(l).and_then(|s| label_ids[s as usize - 1]);
                if let Some(b) = id.and_then(|id| boxes.iter().find(|b| b.id == id)) {
                    assert!(
                        b.bbox.contains(c as f64 + 0.5, row as f64 + 0.5),
                        "{mode:?} {k}: {row},{c}"
                    );
                }
            }
        }
    }
    assert!(r.next().is_none());
    // Bounded memory: the background window, whatever the frame count. The leash's walls
    // keep every scene point the padded frame sees within ρ_max·N = 5.7 × 24 px of the
    // mean view's axis point, and a window holds that box with 8 + 32 px to spare on each
    // side: at most (2·137 + 80)² = 354² px.
    assert!(largest_window <= 354 * 354, "{mode:?}: window of {largest_window} px");
    // Each id's boxes form one spell (no occluder here: no near layer, and objects rarely
    // overlap), ids are never reused, and objects come and go: new ids appear after others
    // left. The followed object stays.
    for (id, ks) in &boxed {
        assert!(
            ks.windows(2).all(|w| w[1] == w[0] + 1),
            "{mode:?}: object {id} boxed in frames {:?}…",
            &ks[..ks.len().min(20)]
        );
        let o = &r.objects()[*id as usize - 1];
        let [a, b] = o.in_view.expect("a long sequence's objects have a spell");
        assert!(
            ks[0] >= a && *ks.last().unwrap() < b,
            "{mode:?}: {id} boxed outside its spell"
        );
    }
    if follow {
        assert_eq!(
            boxed.get(&1).map(Vec::len),
            Some(frames),
            "the followed object is boxed throughout"
        );
    } else {
        let left = r.objects().iter().filter(|o| o.left_at.is_some()).count();
        assert!(
            boxed.len() >= 5 && left >= 4,
            "{mode:?}: {} ids boxed, {left} left",
            boxed.len()
        );
        // New objects enter after old ones left: each replacement's first box comes after
        // the first spell's end.
        let first_end = r.objects()[0].in_view.unwrap()[1];
        assert!(boxed.keys().filter(|&&id| id > 1).all(|id| boxed[id][0] >= first_end));
        // A long clip keeps having objects: at 48² an object crosses in about 40 frames
        // and its replacement needs about 25 to come in, so well over a third of the
        // frames hold a box.
        assert!(
            with_box * 3 > frames,
            "{mode:?}: a box in {with_box} of {frames} frames"
        );
    }
}

macro_rules! long_run_tests {
    ($($name:ident: $mode:expr,)*) => {
        $(
            #[test]
            fn $name() {
                runs_2000_frames_in_bounds_with_objects_coming_and_going($mode);
            }
        )*
    };
}

long_run_tests! {
    a_static_camera_runs_2000_frames: CameraMode::Static,
    a_pan_runs_2000_frames: CameraMode::Pan,
    a_tilt_runs_2000_frames: CameraMode::Tilt,
    a_roll_runs_2000_frames: CameraMode::Roll,
    a_zoom_runs_2000_frames: CameraMode::Zoom,
    a_truck_runs_2000_frames: CameraMode::Truck,
    a_handheld_camera_runs_2000_frames: CameraMode::Handheld,
    a_walk_runs_2000_frames: CameraMode::Walk,
    a_follow_camera_runs_2000_frames: CameraMode::Follow,
}

#[test]
fn the_stream_gives_frame_k_without_rendering_the_others_and_the_same_as_rendering() {
    // A long sequence with turbulence, a near layer and dust: every piece of state the stream
    // carries from frame to frame.
    let mut p = preset("tiny").unwrap();
    (p.width, p.height, p.frames) = (48, 48, 400);
    p.near_layer = Some(NearLayerParams::poles());
    p.plume = Some(PlumeParams::default());
    p.camera.mode = CameraMode::Walk;
    let k = 230;
    let mut whole = SceneRenderer::new(&p).unwrap();
    let mut rendered = None;
    for i in 0..=k {
        let f = whole.next().unwrap().unwrap();
        if i == k {
            rendered = Some(f);
        }
    }
    let a = rendered.unwrap();
    let mut stream = SceneRenderer::new(&p).unwrap();
    assert_eq!(stream.position(), 0);
    let b = stream.nth(k).unwrap().unwrap();
    assert_eq!(stream.position(), k + 1);
    // Bit for bit: the skipped frames' state is carried exactly.
    assert_eq!(a.index, b.index);
    assert_eq!(a.frame, b.frame);
    assert_eq!(a.clean, b.clean);
    assert_eq!(a.tilt, b.tilt);
    assert_eq!(a.labels, b.labels);
    assert_eq!(a.label_ids, b.label_ids);
    assert_eq!(a.flow, b.flow);
    assert_eq!(a.occlusion, b.occlusion);
    assert_eq!(a.boxes, b.boxes);
    // The truth-only stream agrees with the rendered one.
    let mut t = SceneRenderer::new(&p).unwrap();
    let truth = t.nth(k - 1).map(|_| t.next_truth().unwrap().unwrap()).unwrap();
    assert_eq!(
        (truth.index, &truth.boxes, &truth.label_ids),
        (k, &a.boxes, &a.label_ids)
    );
}

/// FNV-1a, 64 bits: a fixed hash of the renderer's output, for the identity test.
struct Fnv(u64);

impl Fnv {
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 = (self.0 ^ u64::from(x)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn f32s<'a>(&mut self, v: impl IntoIterator<Item = &'a f32>) {
        for x in v {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
}

/// The hash of everything the renderer gives for `p`: every frame's pixels, tilt, labels,
/// camera motion, true flow, occlusion and boxes, and the objects' paths as `scene.json`
/// writes them.
fn output_hash(p: &SceneParams) -> u64 {
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    let r = SceneRenderer::new(p).unwrap();
    h.bytes(serde_json::to_string(r.objects()).unwrap().as_bytes());
    for f in r {
        let f = f.unwrap();
        h.f32s(f.frame.iter().chain(&f.clean).chain(f.tilt.u()).chain(f.tilt.v()));
        h.bytes(f.labels.as_slice().unwrap());
        if let (Some(m), Some(fl), Some(o)) = (f.camera, &f.flow, &f.occlusion) {
            h.f64s(&m.omega);
            h.f64s(&m.t_over_z);
            h.f32s(fl.u().iter().chain(fl.v()));
            h.bytes(&o.iter().map(|&b| u8::from(b)).collect::<Vec<_>>());
        }
        for b in &f.boxes {
            h.bytes(&b.id.to_le_bytes());
            h.f64s(&[b.bbox.left, b.bbox.top, b.bbox.width, b.bbox.height, b.visible]);
        }
    }
    h.0
}

#[test]
fn short_sequences_are_what_they_were_before_long_sequences_existed() {
    // Presets at their own sizes and lengths, seed 3 (the `simulate scene` default is the
    // preset's seed 1; 3 is the seed the identity was checked with against the simulator
    // before issue 15, over every case of eval/tune.toml and eval/heldout.toml, the demo and
    // every preset: every frame and truth file byte-identical). The cheapest presets that
    // cover hand-held, follow (and its object), truck with poles, dust, crossing objects and
    // an approaching one. A change here means short sequences changed: the tune and held-out
    // manifests, CI's gates and the tests that pin outputs no longer see what they were made
    // on. Exact equality: the simulator is deterministic whatever the thread count.
    let expected: [(&str, u64); 6] = [
        ("tiny", 620673696261172578),
        ("approach", 1719621029427461284),
        ("follow", 11992265225596217336),
        ("poles", 9826688155908260431),
        ("dust", 8801450798595496012),
        ("crossing", 11907976412440876215),
    ];
    let got: Vec<(&str, u64)> = expected
        .iter()
        .map(|&(name, _)| {
            let mut p = preset(name).unwrap();
            p.seed = 3;
            (name, output_hash(&p))
        })
        .collect();
    assert_eq!(got, expected);
    // render_scene collects the same stream.
    let mut p = preset("tiny").unwrap();
    p.seed = 3;
    let s = render_scene(&p, &NoProgress).unwrap();
    assert_eq!(s.frames.len(), 24);
    assert!(s.label_ids.iter().all(|l| l == &vec![Some(1)]));
}

#[test]
fn short_sequences_the_old_simulator_could_make_are_planned_as_they_were() {
    // Two short sequences the simulator before issue 15 made, whose camera the bounds of a
    // bounded short sequence would change: courtyard3 at its own size (300² × 138, walk), whose
    // frame corner passes Φ_in = 79° near frame 120, and the follow preset (seed 1), whose view
    // reaches 18 N from the mean view's axis point, so that its canvas is many frames large.
    // Both are planned without bounds and their background is one canvas, so their bytes are
    // as before: the camera is the unbounded plan exactly.
    let p = preset("courtyard3").unwrap();
    let r = SceneRenderer::new(&p).unwrap();
    assert!(!r.tiled_background());
    let planned = camera::trajectory(&p.camera, p.height, p.width, p.frames, p.seed).unwrap();
    assert_eq!(r.camera_motion(), &planned[..]);
    let mut bounded = planned.clone();
    leash::Leash::for_sequence(p.height, p.width, p.frames).apply(&mut bounded);
    assert_ne!(bounded, planned, "the test case no longer reaches the short bounds");

    let mut p = preset("follow").unwrap();
    p.turbulence = None;
    let r = SceneRenderer::new(&p).unwrap();
    assert!(!r.tiled_background());
    let plan = |bounded| {
        follow::trajectory(&p.camera, &p.objects, p.height, p.width, p.frames, p.seed, 2, bounded)
            .unwrap()
            .0
    };
    assert_eq!(r.camera_motion(), &plan(false)[..]);
    let (w, h) = r.canvas_size();
    assert!(w * h > 16 * 192 * 192, "the test case no longer sees far: {w}×{h}");
}

#[test]
fn a_short_sequence_the_old_simulator_failed_on_is_bounded_and_renders() {
    // tiny with a pan over 150 frames: 0.6 px/frame at 96² turns 1.9 rad, and the simulator
    // before issue 15 failed ("the background would be 4141×47924 px"). Now the pose is folded
    // within the short band (A = 0.5, B = A/10: |pose| ≤ A + 2B/π, plus f64 rounding of a
    // 149-term sum) and the background made in tiles.
    let mut p = preset("tiny").unwrap();
    (p.frames, p.camera.mode) = (150, CameraMode::Pan);
    let mut r = SceneRenderer::new(&p).unwrap();
    assert!(r.tiled_background());
    let mut pose = 0.0f64;
    for m in r.camera_motion() {
        pose += m.omega[1];
        assert!(pose.abs() <= 0.5 + 0.1 / std::f64::consts::PI + 1e-9, "{pose}");
    }
    let last = r.nth(149).unwrap().unwrap();
    assert_eq!(last.index, 149);
    assert!(last.frame.iter().all(|g| g.is_finite()));
}
