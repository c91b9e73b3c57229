//! The streaming pipeline (issue 15): windows joined without seams, frames pushed one at a
//! time giving what the whole clip gives, streams that start at any frame.

use shimmer::core::{FlowVolume, NoProgress};
use shimmer::io::mot::track_rows;
use shimmer::metrics::{evaluate, MotParams};
use shimmer::pipeline::{Collect, Gathered, Join, Pipeline, PipelineConfig, PipelineOutput};
use shimmer::simulate::{preset, render_scene, SimulatedSequence as Simulation};

/// courtyard1 (hand-held camera, one object) at 128² × `frames`.
fn clip(frames: usize, seed: u64) -> Simulation {
    let mut scene = preset("courtyard1").unwrap();
    scene.width = 128;
    scene.height = 128;
    scene.frames = frames;
    scene.seed = seed;
    render_scene(&scene, &NoProgress).unwrap()
}

fn with_window(window: usize, overlap: usize, join: Join) -> Pipeline {
    let mut cfg = PipelineConfig::default();
    // One transform for every window length: by default the number of curvelet scales
    // follows the clip's length (4 for the whole 71 fields, 3 for a 24-field window), and
    // that alone moves the cartoon by 0.70 of its norm; the join is measured with it fixed.
    cfg.decompose.curvelet3d.nbscales = Some(3);
    cfg.stream.window = window;
    cfg.stream.overlap = overlap;
    cfg.stream.join = join;
    Pipeline::new(cfg).unwrap()
}

fn f1(sim: &Simulation, out: &PipelineOutput) -> f64 {
    let fields = sim.frames.len() - 1;
    let truth: Vec<_> = track_rows(&sim.tracks)
        .into_iter()
        .filter(|r| r.frame < fields)
        .collect();
    evaluate(&truth, &track_rows(&out.tracks), &MotParams::default())
        .unwrap()
        .paper
        .rates
        .f1
}

/// `‖a − b‖ / ‖b‖` over whole volumes.
fn relative_l2(a: &FlowVolume, b: &FlowVolume) -> f64 {
    let (mut d, mut n) = (0.0f64, 0.0f64);
    for (x, y) in a.as_complex().iter().zip(b.as_complex()) {
        d += f64::from((x - y).norm_sqr());
        n += f64::from(y.norm_sqr());
    }
    (d / n).sqrt()
}

#[test]
fn windows_are_joined_close_to_the_whole_clip() {
    let sim = clip(72, 5);
    let whole_p = with_window(0, 0, Join::Centre);
    let (flow, secs) = whole_p.flow(&sim.frames, &NoProgress).unwrap();
    let whole = whole_p.run_on_flow(flow.clone(), secs, &NoProgress).unwrap();
    let f1_whole = f1(&sim, &whole);
    for join in [Join::Centre, Join::Crossfade] {
        let out = with_window(24, 8, join)
            .run_on_flow(flow.clone(), secs, &NoProgress)
            .unwrap();
        assert_eq!(out.volumes.flow.dim(), whole.volumes.flow.dim());
        // The optical and camera flows do not depend on windows at all.
        assert_eq!(out.volumes.flow.as_complex(), whole.volumes.flow.as_complex());
        assert_eq!(out.volumes.camera.as_complex(), whole.volumes.camera.as_complex());
        let d = relative_l2(
            out.volumes.cartoon.as_ref().unwrap(),
            whole.volumes.cartoon.as_ref().unwrap(),
        );
        let f = f1(&sim, &out);
        eprintln!("{join:?}: cartoon relative L2 {d:.4}, F1 {f:.3} (whole clip {f1_whole:.3})");
        // A 24-field window sees a third of the clip, normalised by its own range and
        // periodic in time over 24 fields, so the cartoon differs: measured 0.205 (centre)
        // and 0.204 (cross-fade). The bound, 0.3, is half again that, far below the √2 of
        // unrelated fields: a seam or a misplaced window (an off-by-one field) gives more.
        assert!(d < 0.3, "{join:?}: relative L2 {d}");
        // And detection holds: F1 within 0.1 of the whole clip's (F1 counts 71 frames here:
        // 0.1 is 7 frames of one object lost or found).
        assert!((f - f1_whole).abs() <= 0.1, "{join:?}: F1 {f} vs {f1_whole}");
    }
}

#[test]
fn frames_pushed_one_at_a_time_give_the_whole_clips_results_and_start_anywhere() {
    let sim = clip(40, 2);
    let p = with_window(16, 6, Join::Centre);
    let (flow, secs) = p.flow(&sim.frames, &NoProgress).unwrap();
    // Fed with flow fields at once…
    let from_flow = p.run_on_flow(flow, secs, &NoProgress).unwrap();
    // … or with frames one at a time, starting at frame 1000 of a longer video.
    let mut stream = p.stream(1000, Collect::default()).unwrap();
    let mut gathered = Gathered::default();
    let mut final_after = Vec::new();
    for (k, f) in sim.frames.iter().enumerate() {
        let u = stream.push_frame(f.clone()).unwrap();
        for field in &u.fields {
            final_after.push(k - (field.frame - 1000));
        }
        gathered.add(u);
    }
    let (last, _) = stream.finish().unwrap();
    gathered.add(last);
    let pushed = gathered.output(Vec::new());
    // The same detections and tracks, bit for bit, 1000 frames later.
    let shift = |mut d: shimmer::core::Detection| {
        d.frame -= 1000;
        d
    };
    let dets: Vec<_> = pushed.detections.into_iter().map(shift).collect();
    assert_eq!(dets, from_flow.detections);
    assert_eq!(pushed.tracks.len(), from_flow.tracks.len());
    for (a, b) in pushed.tracks.iter().zip(&from_flow.tracks) {
        assert_eq!(a.id, b.id);
        let frames: Vec<usize> = a.states.iter().map(|s| s.frame - 1000).collect();
        assert_eq!(frames, b.states.iter().map(|s| s.frame).collect::<Vec<_>>());
        assert_eq!(
            a.states.iter().map(|s| s.bbox).collect::<Vec<_>>(),
            b.states.iter().map(|s| s.bbox).collect::<Vec<_>>()
        );
    }
    assert!(!from_flow.tracks.is_empty(), "the object is tracked");
    // Latency: before the stream ends, a field is final at most W fields (a window's first
    // field waits for the window to fill) plus the flow batch (one pair per thread) and the
    // detector's integration delay after its frame arrived.
    let bound = 16 + rayon::current_num_threads() + PipelineConfig::default().detect.integrate / 2;
    assert!(
        !final_after.is_empty() && final_after.iter().all(|&d| d <= bound),
        "{final_after:?} > {bound}"
    );
}

#[test]
fn bad_streams_are_refused() {
    let mut cfg = PipelineConfig::default();
    cfg.stream.window = 8;
    cfg.stream.overlap = 8;
    let e = Pipeline::new(cfg.clone()).unwrap_err().to_string();
    assert!(e.contains("overlap 8 must be less than the window"), "{e}");
    cfg.stream.window = 3;
    cfg.stream.overlap = 1;
    let e = Pipeline::new(cfg).unwrap_err().to_string();
    assert!(e.contains("window 3 must be 0"), "{e}");
    // Frames of two sizes, and too short a stream.
    let p = Pipeline::new(PipelineConfig::default()).unwrap();
    let mut s = p.stream(0, Collect::default()).unwrap();
    s.push_frame(shimmer::core::Image::zeros((32, 40))).unwrap();
    let e = s
        .push_frame(shimmer::core::Image::zeros((32, 41)))
        .err()
        .unwrap()
        .to_string();
    assert_eq!(e, "frame 1 is 41×32 (width × height) but the first frame is 40×32");
    let mut s = p.stream(0, Collect::default()).unwrap();
    s.push_frame(shimmer::core::Image::zeros((32, 40))).unwrap();
    let e = s.finish().err().unwrap().to_string();
    assert!(e.contains("1 frame(s) given, but the pipeline needs at least 3"), "{e}");
}

/// Per field of a stream fed `flow`'s fields `range` (frames of the whole video): its cartoon
/// and its detections, keyed by the whole video's frame.
type FieldsByFrame =
    std::collections::BTreeMap<usize, (ndarray::Array2<shimmer::core::Complex>, Vec<shimmer::core::Detection>)>;

fn stream_fields(p: &Pipeline, flow: &FlowVolume, range: std::ops::Range<usize>) -> FieldsByFrame {
    let part = FlowVolume::from_complex(flow.as_complex().slice(ndarray::s![range.clone(), .., ..]).to_owned());
    let mut s = p.stream(range.start, Collect { stages: true }).unwrap();
    let mut updates = vec![s.push_fields(part).unwrap()];
    updates.push(s.finish().unwrap().0);
    let mut out = FieldsByFrame::new();
    for u in updates {
        for st in u.stages {
            out.entry(st.frame).or_default().0 = st.parts.unwrap().0;
        }
        for f in u.fields {
            out.entry(f.frame).or_default().1 = f.detections;
        }
    }
    out
}

#[test]
fn shards_on_the_window_grid_decompose_as_the_single_run() {
    use shimmer::pipeline::{shard_range, ShardSpec};
    let mut scene = preset("courtyard1").unwrap();
    (scene.width, scene.height, scene.frames, scene.seed) = (64, 64, 64, 7);
    let sim = render_scene(&scene, &NoProgress).unwrap();
    let (flow, _) = Pipeline::new(PipelineConfig::default())
        .unwrap()
        .flow(&sim.frames, &NoProgress)
        .unwrap();
    let fields = flow.len();
    for join in [Join::Centre, Join::Crossfade] {
        // Windows of 12 fields, stepping by 8: 63 fields give windows at 0, 8, …, 48 and a
        // last one at 51; the number of curvelet scales is the default's for 12 fields.
        let mut cfg = PipelineConfig::default();
        cfg.stream.window = 12;
        cfg.stream.overlap = 4;
        cfg.stream.join = join;
        let p = Pipeline::new(cfg.clone()).unwrap();
        let single = stream_fields(&p, &flow, 0..fields);
        assert_eq!(single.len(), fields);
        let k = 6;
        let mut unaligned_differs = false;
        for i in 0..4 {
            let plain = shard_range(sim.frames.len(), ShardSpec::new(i, 4).unwrap(), k).unwrap();
            let r = plain.clone().on_window_grid(&cfg.stream);
            assert!(
                r.read.start <= plain.read.start && r.read.end >= plain.read.end,
                "{r:?}"
            );
            assert!(r.read.start.is_multiple_of(8), "{r:?}");
            // The shard's fields are those between its frames (the last frame has none).
            let shard = stream_fields(&p, &flow, r.read.start..r.read.end - 1);
            // From K frames before its own to K after, every field is the single run's, bit
            // for bit: same windows of the same fields, so no tolerance.
            let same = r.own.start.saturating_sub(k)..(r.own.end + k).min(fields);
            for f in same.clone() {
                assert_eq!(shard[&f].0, single[&f].0, "{join:?} shard {i}: cartoon of field {f}");
            }
            // Detections too, on the frames it owns: the threshold's past window (5 fields;
            // no look-ahead: `integrate` is 1) lies inside the K = 6 frames before them.
            for f in r.own.start..r.own.end.min(fields) {
                assert_eq!(shard[&f].1, single[&f].1, "{join:?} shard {i}: detections of field {f}");
            }
            // Off the grid, a shard's windows are other windows: its cartoon differs.
            if plain.read != r.read {
                let off = stream_fields(&p, &flow, plain.read.start..plain.read.end - 1);
                unaligned_differs |= same.clone().any(|f| off.get(&f).map(|x| &x.0) != Some(&single[&f].0));
            }
        }
        assert!(
            unaligned_differs,
            "{join:?}: the grid made no difference, so the test shows nothing"
        );
    }
}
