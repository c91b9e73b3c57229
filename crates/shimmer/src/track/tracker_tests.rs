use super::*;
use crate::core::{Flow, RegionFlow};
use crate::track::{CameraFlows, CameraFn, MotionModel};

fn det(frame: usize, x: f64, y: f64) -> Detection {
    Detection {
        frame,
        centroid: (x, y),
        bbox: BBox::centred(x, y, 8.0, 6.0),
        area: 48,
        score: 2.0,
        flow: None,
    }
}

/// A small deterministic generator (64-bit LCG, Knuth's constants) in [-1, 1).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

#[test]
fn follows_one_target_and_learns_its_velocity() {
    for model in [MotionModel::ConstantVelocity, MotionModel::ConstantAcceleration] {
        let params = TrackerParams {
            model,
            ..TrackerParams::default()
        };
        let dets: Vec<Detection> = (0..30)
            .map(|k| det(k, 10.0 + 3.0 * k as f64, 40.0 - 1.0 * k as f64))
            .collect();
        let tracks = track_detections(&dets, 30, &params, None).unwrap();
        assert_eq!(tracks.len(), 1, "{model:?}");
        let t = &tracks[0];
        assert_eq!(t.id, 1);
        // Reported from the first detection on, tentative frames included, with the boxes.
        assert_eq!(t.states.len(), 30);
        assert!(t
            .states
            .iter()
            .zip(&dets)
            .all(|(s, d)| s.frame == d.frame && s.bbox == d.bbox && s.matched));
        // Noise-free straight motion: after 30 frames the velocity is (3, −1) px/frame to within
        // 0.05 px/frame (the filter's remaining lag, measured ≈ 0.01 for both models).
        let (vx, vy) = t.states.last().unwrap().velocity;
        assert!(
            (vx - 3.0).abs() < 0.05 && (vy + 1.0).abs() < 0.05,
            "{model:?}: ({vx}, {vy})"
        );
    }
}

#[test]
fn tentative_tracks_need_min_hits_frames_running() {
    let params = TrackerParams::default(); // min_hits 3
                                           // A 2-frame blip is never reported; a 3-frame one is.
    let blip: Vec<Detection> = (4..6).map(|k| det(k, 50.0, 50.0)).collect();
    assert!(track_detections(&blip, 10, &params, None).unwrap().is_empty());
    let three: Vec<Detection> = (4..7).map(|k| det(k, 50.0, 50.0)).collect();
    let tracks = track_detections(&three, 10, &params, None).unwrap();
    assert_eq!(tracks.len(), 1);
    assert_eq!(
        tracks[0].states.iter().map(|s| s.frame).collect::<Vec<_>>(),
        vec![4, 5, 6]
    );
    // Two hits, a miss, two hits: the tentative track dies at the miss, the second one never
    // reaches three hits.
    let broken: Vec<Detection> = [0, 1, 3, 4].iter().map(|&k| det(k, 50.0, 50.0)).collect();
    assert!(track_detections(&broken, 6, &params, None).unwrap().is_empty());
}

#[test]
fn confirmed_tracks_bridge_up_to_max_misses_frames() {
    let params = TrackerParams::default(); // max_misses 5
    let run = |gap: usize, params: &TrackerParams| {
        let dets: Vec<Detection> = (0..20)
            .filter(|&k| !(8..8 + gap).contains(&k))
            .map(|k| det(k, 20.0 + 2.0 * k as f64, 30.0))
            .collect();
        track_detections(&dets, 20, params, None).unwrap()
    };
    // A gap of 5 frames: one track, the gap not reported.
    let t = run(5, &params);
    assert_eq!(t.len(), 1);
    assert_eq!(t[0].states.len(), 15);
    assert!(t[0].states.iter().all(|s| s.matched));
    // With report_coasting, the 5 gap frames are there, unmatched, boxes on the prediction
    // (within 1 px of the true path: the motion is uniform and well learned by frame 8).
    let coasting = TrackerParams {
        report_coasting: true,
        ..params.clone()
    };
    let t = run(5, &coasting);
    assert_eq!(t[0].states.len(), 20);
    for s in t[0].states.iter().filter(|s| !s.matched) {
        let truth = 20.0 + 2.0 * s.frame as f64;
        assert!(
            (s.bbox.centre().0 - truth).abs() < 1.0,
            "frame {}: {:?}",
            s.frame,
            s.bbox
        );
    }
    // A gap of 6 frames ends the first track; the target is picked up again as track 2.
    let t = run(6, &params);
    assert_eq!(t.len(), 2);
    assert_eq!((t[0].id, t[0].states.len(), t[1].id, t[1].states.len()), (1, 8, 2, 6));
}

#[test]
fn gate_and_assignment_keep_crossing_targets_apart() {
    let params = TrackerParams::default();
    // Two targets crossing: A rightwards at y = 50, B leftwards at y = 56, meeting at frame 20.
    let mut dets = Vec::new();
    for k in 0..40 {
        let kf = k as f64;
        dets.push(det(k, 20.0 + 3.0 * kf, 50.0));
        dets.push(det(k, 140.0 - 3.0 * kf, 56.0));
    }
    // A far-away detection (beyond the 25 px gate of everything) in one frame only.
    dets.push(det(10, 150.0, 150.0));
    let tracks = track_detections(&dets, 40, &params, None).unwrap();
    assert_eq!(tracks.len(), 2);
    for t in &tracks {
        assert_eq!(t.states.len(), 40);
        let y0 = t.states[0].position.1;
        // Each track stays on its own row: no identity swap at the crossing.
        assert!(
            t.states.iter().all(|s| (s.bbox.centre().1 - y0).abs() < 1e-9),
            "track {}",
            t.id
        );
    }
}

/// Two targets 14 px apart moving slowly, seen by a shaking handheld camera: every frame the
/// whole image jumps by up to ±`amp` px per axis (uniform), plus a steady 2 px/frame pan, and
/// centroids carry ±0.5 px noise. Returns (tracks, frames covered by the longest track of each
/// target, identity errors: states whose box lies on the other target's path).
fn shaky_camera_run(camera_aware: bool, amp: f64) -> (usize, [usize; 2], usize) {
    let frames = 80;
    let mut rng = Lcg(7);
    let mut shift = vec![(0.0, 0.0); frames]; // camera displacement from frame k to k + 1
    for s in &mut shift {
        *s = (2.0 + amp * rng.next(), amp * rng.next());
    }
    let mut offset = (0.0, 0.0);
    let mut dets = Vec::new();
    let mut truth = Vec::new(); // per frame: the two targets' image positions
    for (k, step) in shift.iter().enumerate() {
        let kf = k as f64;
        let a = (60.0 + 0.8 * kf + offset.0, 100.0 + offset.1);
        let b = (60.0 + 0.8 * kf + offset.0, 114.0 + 0.1 * kf + offset.1);
        for p in [a, b] {
            dets.push(det(k, p.0 + 0.5 * rng.next(), p.1 + 0.5 * rng.next()));
        }
        truth.push([a, b]);
        offset.0 += step.0;
        offset.1 += step.1;
    }
    let params = TrackerParams {
        camera_aware,
        ..TrackerParams::default()
    };
    let camera = CameraFn(|k: usize, _x: f64, _y: f64| shift[k]);
    let tracks = track_detections(&dets, frames, &params, Some(&camera)).unwrap();
    let mut longest = [0usize; 2];
    let mut swaps = 0;
    for t in &tracks {
        // Which target the track starts on.
        let s0 = &t.states[0];
        let target = |s: &TrackState| {
            let c = s.bbox.centre();
            let [a, b] = truth[s.frame];
            usize::from((c.0 - a.0).hypot(c.1 - a.1) > (c.0 - b.0).hypot(c.1 - b.1))
        };
        let who = target(s0);
        longest[who] = longest[who].max(t.states.len());
        swaps += t.states.iter().filter(|s| target(s) != who).count();
    }
    (tracks.len(), longest, swaps)
}

#[test]
fn camera_aware_prediction_helps_under_strong_camera_motion() {
    // Shake of ±20 px per axis and frame against the default 25 px gate. Measured (seed 7):
    // camera-aware, 2 tracks covering all 80 frames each, no identity error; plain prediction,
    // 21 tracks (the longest of each target 22 and 15 frames) and 36 states on the wrong
    // target. (At ±12 px both give 2 whole tracks; at ±16 px plain gives 12 tracks.)
    let (n_aware, longest_aware, swaps_aware) = shaky_camera_run(true, 20.0);
    let (n_plain, longest_plain, swaps_plain) = shaky_camera_run(false, 20.0);
    assert_eq!((n_aware, longest_aware, swaps_aware), (2, [80, 80], 0));
    assert!(n_plain >= 10, "plain prediction gave {n_plain} tracks");
    assert!(
        longest_plain.iter().all(|&l| l <= 40),
        "plain longest tracks {longest_plain:?}"
    );
    assert!(swaps_plain > 0);
}

#[test]
fn camera_aware_needs_camera_motion_and_flows_work_as_camera() {
    let params = TrackerParams {
        camera_aware: true,
        ..TrackerParams::default()
    };
    let dets: Vec<Detection> = (0..4).map(|k| det(k, 10.0 + 5.0 * k as f64, 10.0)).collect();
    let e = track_detections(&dets, 4, &params, None).unwrap_err();
    assert!(matches!(e, Error::MissingCamera { frame: 0 }), "{e}");
    // A uniform camera flow of +5 px in x explains the whole motion: the object's own velocity
    // stays 0 (exactly: every innovation is zero).
    let flows = vec![
        Flow::new(
            ndarray::Array2::from_elem((32, 64), 5.0),
            ndarray::Array2::zeros((32, 64))
        );
        3
    ];
    let tracks = track_detections(&dets, 4, &params, Some(&CameraFlows(&flows))).unwrap();
    assert_eq!(tracks.len(), 1);
    assert_eq!(tracks[0].states.last().unwrap().velocity, (0.0, 0.0));
}

#[test]
fn bad_frames_are_errors() {
    let mut t = Tracker::new(TrackerParams::default()).unwrap();
    t.step(3, &[], None).unwrap();
    assert!(matches!(
        t.step(5, &[], None),
        Err(Error::FrameOrder { previous: 3, frame: 5 })
    ));
    assert!(matches!(
        t.step(4, &[det(2, 1.0, 1.0)], None),
        Err(Error::DetectionFrame { frame: 4, found: 2 })
    ));
    let e = track_detections(&[det(9, 1.0, 1.0)], 5, &TrackerParams::default(), None).unwrap_err();
    assert_eq!(
        e.to_string(),
        "tracker: a detection of frame 9 lies past the sequence's 5 frames"
    );
    assert!(matches!(
        Tracker::new(TrackerParams::default())
            .unwrap()
            .step(0, &[det(0, f64::NAN, 1.0)], None),
        Err(Error::NonFinite { frame: 0 })
    ));
}

#[test]
fn matched_states_carry_their_detection_and_coasting_states_none() {
    // The motion check (`track::filter`) decides on these: each matched state holds its
    // detection's centroid and region flow exactly as given; coasting states hold nothing.
    let flow = Some(RegionFlow {
        image: (1.0, 0.5),
        camera: (0.25, 0.0),
    });
    let dets: Vec<Detection> = (0..12)
        .filter(|&k| k != 6)
        .map(|k| Detection {
            flow,
            ..det(k, 20.0 + k as f64, 30.0)
        })
        .collect();
    let params = TrackerParams {
        report_coasting: true,
        ..TrackerParams::default()
    };
    let tracks = track_detections(&dets, 12, &params, None).unwrap();
    assert_eq!(tracks.len(), 1);
    for s in &tracks[0].states {
        match s.measurement {
            Some(m) => {
                assert!(s.matched);
                assert_eq!(m.centroid, (20.0 + s.frame as f64, 30.0));
                assert_eq!(m.flow, flow);
            }
            None => assert!(!s.matched && s.frame == 6, "{s:?}"),
        }
    }
    assert_eq!(tracks[0].states.len(), 12, "frame 6 coasted and is reported");
}

/// A detection with a `w` × `h` box centred on its centroid and an area of the box's.
fn sized(frame: usize, x: f64, y: f64, w: f64, h: f64) -> Detection {
    Detection {
        bbox: BBox::centred(x, y, w, h),
        area: (w * h) as usize,
        ..det(frame, x, y)
    }
}

#[test]
fn size_gate_keeps_a_large_object_whose_centroid_jumps() {
    // A 60 × 60 px object moving 2 px/frame whose region gains a side at frame 10: from then
    // on its centroid lies 30 px further right. The fixed 25 px gate loses it (a second
    // track starts, the first ends), a gate of 0.6 × 60 = 36 px keeps it.
    let dets: Vec<Detection> = (0..30)
        .map(|k| {
            let x = 60.0 + 2.0 * k as f64 + if k >= 10 { 30.0 } else { 0.0 };
            sized(k, x, 80.0, 60.0, 60.0)
        })
        .collect();
    let fixed = TrackerParams {
        size_gate: 0.0,
        ..TrackerParams::default()
    };
    assert_eq!(track_detections(&dets, 30, &fixed, None).unwrap().len(), 2);
    let scaled = TrackerParams {
        size_gate: 0.6,
        ..TrackerParams::default()
    };
    let tracks = track_detections(&dets, 30, &scaled, None).unwrap();
    assert_eq!(tracks.len(), 1);
    assert_eq!(tracks[0].states.len(), 30);
    // A small object (8 × 6 px) gets no wider gate: the same jump still splits its track.
    let small: Vec<Detection> = dets.iter().map(|d| det(d.frame, d.centroid.0, d.centroid.1)).collect();
    assert_eq!(track_detections(&small, 30, &scaled, None).unwrap().len(), 2);
}

#[test]
fn parts_of_a_tracked_object_are_joined_into_one_detection() {
    // A 40 × 20 px object moving 2 px/frame, seen whole for 10 frames, then split by the
    // detector into its left and right halves (two 20 × 20 detections 20 px apart) for 10.
    let mut dets = Vec::new();
    for k in 0..20 {
        let x = 50.0 + 2.0 * k as f64;
        if k < 10 {
            dets.push(sized(k, x, 60.0, 40.0, 20.0));
        } else {
            dets.push(sized(k, x - 10.0, 60.0, 20.0, 20.0));
            dets.push(sized(k, x + 10.0, 60.0, 20.0, 20.0));
        }
    }
    // Without joining, the track follows one half and the other half becomes a track.
    let apart = track_detections(&dets, 20, &TrackerParams::default(), None).unwrap();
    assert_eq!(apart.len(), 2);
    let params = TrackerParams {
        merge_overlap: 0.5,
        ..TrackerParams::default()
    };
    let tracks = track_detections(&dets, 20, &params, None).unwrap();
    assert_eq!(tracks.len(), 1);
    let t = &tracks[0];
    assert_eq!(t.states.len(), 20);
    // The joined detection is the union of the halves: the whole object's box and centroid
    // (exact up to rounding: the halves are equal, so the area-weighted mean is the midpoint).
    for s in &t.states[10..] {
        let x = 50.0 + 2.0 * s.frame as f64;
        let m = s.measurement.unwrap();
        assert!((m.centroid.0 - x).abs() < 1e-9, "{s:?}");
        assert!((s.bbox.width - 40.0).abs() < 1e-9 && (s.bbox.height - 20.0).abs() < 1e-9);
    }
    // Parts of two tracked objects are not joined across them: two objects 60 px apart, each
    // split in frames 10–19, stay two tracks.
    let mut two = dets.clone();
    two.extend(
        dets.iter()
            .map(|d| sized(d.frame, d.centroid.0, 120.0, d.bbox.width, d.bbox.height)),
    );
    assert_eq!(track_detections(&two, 20, &params, None).unwrap().len(), 2);
}

#[test]
fn a_track_lost_for_a_few_frames_keeps_its_identifier() {
    // A target moving 2 px/frame, unseen in frames 8..8 + gap, reappearing `offset` px off
    // its path.
    let run = |gap: usize, offset: f64, params: &TrackerParams| {
        let dets: Vec<Detection> = (0..40)
            .filter(|&k| !(8..8 + gap).contains(&k))
            .map(|k| {
                let off = if k >= 8 + gap { offset } else { 0.0 };
                det(k, 20.0 + 2.0 * k as f64 + off, 30.0)
            })
            .collect();
        track_detections(&dets, 40, params, None).unwrap()
    };
    let reid = TrackerParams {
        reid_frames: 10,
        ..TrackerParams::default()
    }; // max_misses 5: kept lost up to 15 misses
       // A gap of 10 frames: two tracks by default, one with re-identification.
    assert_eq!(run(10, 0.0, &TrackerParams::default()).len(), 2);
    let t = run(10, 0.0, &reid);
    assert_eq!(t.len(), 1);
    assert_eq!((t[0].id, t[0].states.len()), (1, 30));
    // With coasting reported, only the max_misses coasting frames are there, not the lost ones.
    let coasting = TrackerParams {
        report_coasting: true,
        ..reid.clone()
    };
    let t = run(10, 0.0, &coasting);
    assert_eq!(t.len(), 1);
    assert_eq!(t[0].states.iter().filter(|s| !s.matched).count(), 5);
    // Reappearing 40 px off its path (beyond the 25 px gate): a new track.
    assert_eq!(run(10, 40.0, &reid).len(), 2);
    // A gap of 16 frames (past max_misses + reid_frames = 15): a new track.
    assert_eq!(run(15, 0.0, &reid).len(), 1);
    assert_eq!(run(16, 0.0, &reid).len(), 2);
}

#[test]
fn size_scaled_noise_smooths_a_large_objects_jittery_centroid() {
    // An 80 × 80 px object moving (2, 1) px/frame whose region's centroid jitters by up to
    // ±8 px per axis (uniform, a tenth of its size) as its shape changes. With σ_m scaled to
    // 0.1 × 80 = 8 px the filter's velocity stays nearer the truth than with the fixed 2 px:
    // mean velocity error over frames 10–59, measured 0.99 against 1.78 px/frame (the jitter is
    // a fixed draw, so these are exact); asserted as at least 1.5 times lower, and both tracks
    // must hold the object throughout.
    let mut rng = Lcg(3);
    let dets: Vec<Detection> = (0..60)
        .map(|k| {
            let (x, y) = (
                60.0 + 2.0 * k as f64 + 8.0 * rng.next(),
                80.0 + k as f64 + 8.0 * rng.next(),
            );
            sized(k, x, y, 80.0, 80.0)
        })
        .collect();
    let error = |size_noise: f64| {
        let params = TrackerParams {
            size_noise,
            ..TrackerParams::default()
        };
        let tracks = track_detections(&dets, 60, &params, None).unwrap();
        assert_eq!(
            (tracks.len(), tracks[0].states.len()),
            (1, 60),
            "size_noise {size_noise}"
        );
        let late = &tracks[0].states[10..];
        late.iter()
            .map(|s| (s.velocity.0 - 2.0).hypot(s.velocity.1 - 1.0))
            .sum::<f64>()
            / late.len() as f64
    };
    let (fixed, scaled) = (error(0.0), error(0.1));
    assert!(scaled * 1.5 < fixed, "fixed {fixed:.3}, scaled {scaled:.3}");
}
