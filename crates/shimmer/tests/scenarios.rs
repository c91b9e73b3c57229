//! Scenario checks on real clips (issue 7), run in release mode by `.ci/run`:
//! `cargo test --release -p shimmer --test scenarios -- --ignored --nocapture`.
//! They are `#[ignore]`d in the ordinary debug suite, where the full-size clips take
//! minutes; each skips with a message when `../shared/data` is absent.

use std::path::Path;

use shimmer::core::{BBox, NoProgress};
use shimmer::io::mot::{track_rows, MotRow};
use shimmer::io::{read_image, ReadOptions, Sequence};
use shimmer::metrics::{evaluate, MotParams};
use shimmer::pipeline::{Pipeline, PipelineConfig};
use shimmer::simulate::{degrade, TurbulenceParams};

mod common;
use common::data;

/// Ground truth from DAVIS masks: the box of each frame's foreground pixels, id 1.
fn mask_boxes(dir: &Path) -> Vec<MotRow> {
    let seq = Sequence::open(dir, &ReadOptions::default()).unwrap();
    seq.files()
        .iter()
        .enumerate()
        .filter_map(|(k, f)| {
            let m = read_image(f).unwrap().image;
            let (mut c0, mut r0, mut c1, mut r1) = (usize::MAX, usize::MAX, 0, 0);
            for ((r, c), &v) in m.indexed_iter() {
                if v > 0.0 {
                    (c0, r0, c1, r1) = (c0.min(c), r0.min(r), c1.max(c), r1.max(r));
                }
            }
            (c0 != usize::MAX).then(|| MotRow {
                frame: k,
                id: 1,
                bbox: BBox::new(c0 as f64, r0 as f64, (c1 - c0 + 1) as f64, (r1 - r0 + 1) as f64),
                conf: 1.0,
                world: [-1.0; 3],
            })
        })
        .collect()
}

#[test]
#[ignore = "release-mode scenario (see the module docs)"]
fn car_shadow_through_simulated_turbulence() {
    let Some(data) = data() else { return };
    let clip = data.join("moving_camera/car-shadow");
    let clean = Sequence::open(&clip.join("JPEGImages"), &ReadOptions::default())
        .unwrap()
        .read_all()
        .unwrap();
    // Moderate turbulence: 1 px RMS tilt over 24 px patches, the simulator's defaults.
    let turbulent = degrade(&clean, &TurbulenceParams::default(), 7, &NoProgress)
        .unwrap()
        .frames;
    let out = Pipeline::new(PipelineConfig::default())
        .unwrap()
        .run(&turbulent, &NoProgress)
        .unwrap();
    let truth: Vec<MotRow> = mask_boxes(&clip.join("Annotations"))
        .into_iter()
        .filter(|r| r.frame < out.volumes.flow.len())
        .collect();
    let e = evaluate(&truth, &track_rows(&out.tracks), &MotParams::default()).unwrap();
    let r = &e.paper.rates;
    eprintln!(
        "car-shadow + turbulence: F1 {:.3} PPV {:.3} FNR {:.3} ({} tracks); timings {:?}",
        r.f1,
        r.ppv,
        r.fnr,
        out.tracks.len(),
        out.timings
    );
    // The bound. Measured with the default size-scaled tracker gate (issue 14 item 6):
    // F1 1.000, PPV 1.000, FNR 0.000 (1 track). Before it, with the default temporal integration
    // and refinement (issue 14): F1 0.886, PPV 1.000, FNR 0.205 (3 tracks); with the refinement's flow rules
    // (eval/flow-rules.toml, off by default) 0.987. With the per-field detector
    // (`detect.integrate = 1`): F1 0.870, PPV 1.000 (3 tracks; 2 with the paper's threshold
    // statistics, `detect.statistics = "paper"`, which also gave 0.870); with turbulence seeds
    // 1, 2, 3 instead of 7 and the paper's statistics: 0.931, 0.960, 0.885, so seed 7 is no
    // lucky draw. This clip is in the tune split (eval/tune.toml). The paper's detector and
    // tracker (`eval/paper-detector.toml`: its statistics, no region growing, no motion check)
    // score 0.687: the car covers 16 % of the frame, too much for 𝔐 + 5σ, which then keeps
    // only fragments of it, each a false track.
    assert!(r.f1 >= 0.8, "F1 {:.3} < 0.8", r.f1);
}

#[test]
#[ignore = "release-mode scenario (see the module docs)"]
fn airport_real_turbulence_reports_almost_nothing() {
    let Some(data) = data() else { return };
    let frames = Sequence::open(&data.join("turbulence_static/airport"), &ReadOptions::default())
        .unwrap()
        .read_all()
        .unwrap();
    let out = Pipeline::new(PipelineConfig::default())
        .unwrap()
        .run(&frames, &NoProgress)
        .unwrap();
    let boxes: usize = out.tracks.iter().map(|t| t.states.len()).sum();
    let per_frame = boxes as f64 / frames.len() as f64;
    eprintln!(
        "airport: {} tracks, {boxes} boxes, {per_frame:.3} per frame",
        out.tracks.len()
    );
    // The bound: nothing moves, so at most 0.05 reported track boxes per frame.
    // Measured: 0 tracks. Without the tracker's motion check 19 tracks, 2.0 boxes per frame:
    // patches whose flow points one way for frames on end while they stay where they are.
    assert!(per_frame <= 0.05, "{per_frame:.3} track boxes per frame");
}
