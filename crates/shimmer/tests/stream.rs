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
    let mut s = p.stream(range.start, Collect::all_stages()).unwrap();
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

/// What a stream's updates say, results and stage data, in a form that compares bit for bit
/// (floats by their bits).
fn fingerprint_of(updates: &[shimmer::pipeline::StreamUpdate]) -> (Vec<String>, Vec<Vec<u32>>) {
    let mut results = Vec::new();
    let mut stages = Vec::new();
    for u in updates {
        results.extend(u.fields.iter().map(|f| format!("{f:?}")));
        results.extend(u.states.iter().map(|s| format!("{s:?}")));
        for s in &u.stages {
            let mut bits = vec![s.frame as u32];
            let mut planes = vec![&s.flow, &s.camera, &s.compensated];
            if let Some((c, t)) = &s.parts {
                planes.extend([c, t]);
            }
            for p in planes {
                bits.extend(p.iter().flat_map(|z| [z.re.to_bits(), z.im.to_bits()]));
            }
            stages.push(bits);
        }
    }
    (results, stages)
}

#[test]
fn a_stream_stopped_at_every_window_and_resumed_from_its_checkpoint_gives_the_same_results() {
    use shimmer::pipeline::StreamCheckpoint;
    // 25 frames, 24 fields: windows of 8 fields every 4 end at fields 8, 12, …, 24, so the
    // stream ends with its last window (join centre then runs that window again on resume).
    let mut scene = preset("courtyard1").unwrap();
    (scene.width, scene.height, scene.frames, scene.seed) = (96, 96, 25, 3);
    let sim = render_scene(&scene, &NoProgress).unwrap();
    // Two threads, whatever the machine: the flow batches (one pair per thread) decide when
    // fields arrive, and so which windows run before the stream ends.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    pool.install(|| resumed_streams_agree(&sim));

    // A checkpoint resumes only with its own parameters, and torn bytes are refused.
    let p = short_windows(Join::Centre);
    let mut stream = p.stream(0, Collect::default()).unwrap();
    for f in &sim.frames[..12] {
        stream.push_frame(f.clone()).unwrap();
    }
    let ckpt = stream.checkpoint("");
    let mut cfg = p.config().clone();
    cfg.stream.overlap = 2;
    let other = Pipeline::new(cfg).unwrap();
    let e = other.resume(&ckpt, Collect::default()).err().unwrap().to_string();
    assert!(e.contains("other parameters"), "{e}");
    let bytes = ckpt.as_bytes();
    for torn in [
        &bytes[..bytes.len() - 1],
        &bytes[..10],
        b"SHIMCKPT and more bytes than the hash".as_slice(),
    ] {
        let e = StreamCheckpoint::from_bytes(torn.to_vec()).unwrap_err().to_string();
        assert!(e.starts_with("checkpoint: "), "{e}");
    }
}

/// Windows of 8 fields every 4, the curvelet scales following the window (3 would need 12
/// fields).
fn short_windows(join: Join) -> Pipeline {
    let mut cfg = with_window(8, 4, join).config().clone();
    cfg.decompose.curvelet3d.nbscales = None;
    Pipeline::new(cfg).unwrap()
}

/// The stream run in one go, and stopped after every window and resumed from its
/// checkpoint's bytes: the same updates.
fn resumed_streams_agree(sim: &Simulation) {
    use shimmer::pipeline::{StreamCheckpoint, StreamUpdate};
    for (join, integrate) in [(Join::Centre, 3), (Join::Crossfade, 1)] {
        let mut cfg = short_windows(join).config().clone();
        // Integration holds fields in the detector across a checkpoint.
        cfg.detect.integrate = integrate;
        let p = Pipeline::new(cfg).unwrap();
        let collect = Collect::all_stages();
        let mut whole = Vec::new();
        let mut stream = p.stream(500, collect).unwrap();
        for f in &sim.frames {
            whole.push(stream.push_frame(f.clone()).unwrap());
        }
        let windows = stream.windows();
        whole.push(stream.finish().unwrap().0);

        // The same frames, stopped after every window: checkpointed, the stream dropped, the
        // checkpoint's bytes read back and resumed from its frame.
        let mut got = Vec::new();
        let mut stream = p.stream(500, collect).unwrap();
        let mut next = 0;
        let mut stops = 0;
        while next < sim.frames.len() {
            let before = stream.windows();
            got.push(stream.push_frame(sim.frames[next].clone()).unwrap());
            next += 1;
            if stream.windows() > before {
                let ckpt = stream.checkpoint("note ✓");
                drop(stream);
                let ckpt = StreamCheckpoint::from_bytes(ckpt.as_bytes().to_vec()).unwrap();
                assert_eq!(ckpt.note(), "note ✓");
                assert_eq!(ckpt.windows(), stops + 1);
                // Frames are read again from the first buffered field's: W fields and the
                // frames of one flow batch at most.
                let from = ckpt.resume_frame() - 500;
                assert!(from < next && next - from <= 8 + 3, "from {from}, next {next}");
                stream = p.resume(&ckpt, collect).unwrap();
                next = from;
                stops += 1;
            }
        }
        got.push(stream.finish().unwrap().0);
        // On two threads fields arrive in pairs, so all five windows (ending at fields 8, 12,
        // 16, 20, 24) run before the stream ends: a stop after each.
        assert_eq!((stops, windows), (5, 5), "{join:?}");
        // Bit for bit: every field's detections, threshold, peak and outlier flag, every
        // track state, and the stage data of every field, in the same order.
        let (a, b) = (fingerprint_of(&whole), fingerprint_of(&got));
        assert_eq!(a.0, b.0, "{join:?}");
        assert!(a.1 == b.1, "{join:?}: stage data differ");
        assert_eq!(a.1.len(), 24);
        assert!(
            a.0.iter().any(|r| r.contains("matched: true")),
            "{join:?}: something is tracked"
        );

        // The journal's records give the results back, bit for bit; a torn last one is left out.
        let mut journal = Vec::new();
        for u in &whole {
            u.append_record(&mut journal);
        }
        let (read, n) = StreamUpdate::read_records(&journal[..journal.len() - 1]).unwrap();
        assert_eq!(read.len(), whole.len() - 1);
        assert!(n < journal.len());
        let (read, n) = StreamUpdate::read_records(&journal).unwrap();
        assert_eq!(n, journal.len());
        assert_eq!(fingerprint_of(&read).0, a.0);
    }
}

/// What a stream holds does not grow with its length (issue 15's bounded memory, at the
/// library's level): a synthetic flow fed field by field in windows of 8 (overlap 4)
/// and in both joins, the most planes held after any push over 120 fields equals that over
/// the first 40 (every window's share, buffer and detector state recur with the same shape;
/// a per-field accumulation brought back would add a plane a field, 80 more), and stays
/// within two planes a field of a window plus the detector's (2·8 + 8 + 8: buffered `V`, `M`,
/// the window's share, the camera fields waiting for tracking), with room for a window's
/// worth of fields made final in one push, plus what the detector's temporal integration
/// holds: three planes (`u`, `V`, `M`) for each of its `integrate − 1` further fields and the
/// refinement's `window − 1` own magnitudes (the default `integrate = 15`: 46 more).
#[test]
fn a_streams_held_state_does_not_grow_with_its_length() {
    // 120 fields of 32 × 40: a blob moving 1 px a field over a deterministic ripple.
    let flow = FlowVolume::from_complex(ndarray::Array3::from_shape_fn((120, 32, 40), |(i, r, c)| {
        let ripple = ((i * 131 + r * 31 + c * 17) % 23) as f32 / 46.0;
        let (cx, cy) = (4.0 + (i % 32) as f32, 16.0);
        let inside = (c as f32 - cx).hypot(r as f32 - cy) < 4.0;
        shimmer::core::Complex::new(ripple + if inside { 3.0 } else { 0.0 }, 0.2 * ripple)
    }));
    for join in [Join::Centre, Join::Crossfade] {
        let p = short_windows(join);
        let mut s = p.stream(0, Collect::default()).unwrap();
        let mut most = Vec::new();
        let mut peak = 0;
        for k in 0..flow.len() {
            let one = FlowVolume::from_complex(flow.as_complex().slice(ndarray::s![k..k + 1, .., ..]).to_owned());
            s.push_fields(one).unwrap();
            peak = peak.max(s.planes_held());
            most.push(peak);
        }
        assert_eq!(most[39], most[flow.len() - 1], "{join:?}: {most:?}");
        let d = &p.config().detect;
        let integration = 3 * (d.integrate - 1) + (d.window - 1);
        assert!(peak <= 2 * 8 + 8 + 8 + 8 + integration, "{join:?}: {peak} planes held");
    }
}

/// The causal path (`decompose.transform = "causal"`, the real-time preset's): no windows, so
/// a field's results come out as soon as the detector's integration allows; fields pushed one
/// at a time or in batches give the same results bit for bit; and what the stream holds is the
/// history of the decomposition (8 planes of spatial coefficients), a push's fields and the
/// detector's, whatever the stream's length.
#[test]
fn the_causal_stream_gives_each_field_at_once_whatever_the_batches() {
    let flow = FlowVolume::from_complex(ndarray::Array3::from_shape_fn((90, 32, 40), |(i, r, c)| {
        let ripple = ((i * 131 + r * 31 + c * 17) % 23) as f32 / 46.0;
        let (cx, cy) = (4.0 + (i % 32) as f32, 16.0);
        let inside = (c as f32 - cx).hypot(r as f32 - cy) < 4.0;
        shimmer::core::Complex::new(ripple + if inside { 3.0 } else { 0.0 }, 0.2 * ripple)
    }));
    let mut cfg = PipelineConfig::realtime();
    cfg.decompose.causal.spatial_levels = 2;
    let p = Pipeline::new(cfg).unwrap();
    let delay = p.config().detect.integrate / 2;
    let run = |batch: usize| {
        let mut s = p.stream(0, Collect::default()).unwrap();
        let mut fields = Vec::new();
        let mut states = Vec::new();
        let mut peak = 0;
        for k in (0..flow.len()).step_by(batch) {
            let end = (k + batch).min(flow.len());
            let part = FlowVolume::from_complex(flow.as_complex().slice(ndarray::s![k..end, .., ..]).to_owned());
            let u = s.push_fields(part).unwrap();
            // Every field pushed is final once `delay` more have come: no window to wait for.
            fields.extend(u.fields.iter().map(|f| (f.frame, f.detections.clone())));
            assert_eq!(
                fields.len(),
                end.saturating_sub(delay),
                "batch {batch}, fields to {end}"
            );
            states.extend(u.states);
            peak = peak.max(s.planes_held());
        }
        let (last, _) = s.finish().unwrap();
        fields.extend(last.fields.iter().map(|f| (f.frame, f.detections.clone())));
        states.extend(last.states);
        (fields, states, peak)
    };
    let (one, one_states, peak) = run(1);
    assert_eq!(one.len(), flow.len());
    assert!(one.iter().any(|(_, d)| !d.is_empty()), "the blob is detected");
    for batch in [3, 8] {
        let (f, s, _) = run(batch);
        assert_eq!(f, one, "detections, batch {batch}");
        assert_eq!(s, one_states, "track states, batch {batch}");
    }
    // Held, one field at a time: the history (8), `V` and `M` of the field in flight (2), the
    // camera fields waiting for tracking (at most the delay + 1) and the detector's (3 planes
    // for each of its `integrate` fields and `window − 1` past magnitudes of each kind).
    let d = &p.config().detect;
    let bound = 8 + 2 + (delay + 1) + 3 * d.integrate + 2 * (d.window - 1);
    assert!(peak <= bound, "{peak} planes held, bound {bound}");
}
