//! The whole pipeline on simulated sequences (issue 7's "must hold"): the default pipeline
//! finds a moving object seen through turbulence from a hand-held camera, and without the
//! decomposition the paper's per-field detector does measurably worse (the paper's point).
//! Kept small (160² × 40) so the suite stays fast in debug builds.

use shimmer::core::NoProgress;
use shimmer::io::mot::track_rows;
use shimmer::metrics::{evaluate, MotParams};
use shimmer::pipeline::{Pipeline, PipelineConfig, TransformChoice};
use shimmer::simulate::{preset, render_scene};

/// F1 of the pipeline with `transform` and `detect.integrate = integrate` on the courtyard1
/// scene at 160² × 40 (hand-held camera, simulated turbulence, one object at 1 px/frame scaled
/// to the size), for `seed`.
fn f1(transform: TransformChoice, integrate: usize, seed: u64) -> f64 {
    let mut scene = preset("courtyard1").unwrap();
    scene.width = 160;
    scene.height = 160;
    scene.frames = 40;
    scene.seed = seed;
    let sim = render_scene(&scene, &NoProgress).unwrap();
    let mut cfg = PipelineConfig::default();
    cfg.decompose.transform = transform;
    cfg.detect.integrate = integrate;
    let out = Pipeline::new(cfg).unwrap().run(&sim.frames, &NoProgress).unwrap();
    // Field k maps frame k to k + 1: the last frame has no field, so it is not scored.
    let truth: Vec<_> = track_rows(&sim.tracks)
        .into_iter()
        .filter(|r| r.frame < sim.frames.len() - 1)
        .collect();
    let pred = track_rows(&out.tracks);
    evaluate(&truth, &pred, &MotParams::default()).unwrap().paper.rates.f1
}

#[test]
fn default_pipeline_finds_the_object_and_decomposition_matters() {
    assert_eq!(
        PipelineConfig::default().decompose.transform,
        TransformChoice::Curvelet3d
    );
    let integrate = PipelineConfig::default().detect.integrate;
    for seed in [1, 2] {
        let with = f1(TransformChoice::Curvelet3d, integrate, seed);
        // The bound for the default pipeline, on both seeds (seed 1 is the scene of
        // `shimmer demo`). Measured: 1.000 and 0.974 (0.987 and 0.961 with the per-field
        // detector, `detect.integrate = 1`; both seeds are in the tune split).
        assert!(with >= 0.9, "seed {seed}: F1 {with:.3} < 0.9");
        // "Measurably worse" without the decomposition, the paper's point, holds for the
        // paper's per-field detector: at least 0.2 lower (measured: 0.987 vs 0.000 and 0.961
        // vs 0.000). With the default temporal integration (15 fields) the detector itself
        // averages the turbulence out over time, and this scene is found without the
        // decomposition too (measured: 1.000 on seed 1), so the comparison is made per field.
        let per_field = f1(TransformChoice::Curvelet3d, 1, seed);
        let without = f1(TransformChoice::None, 1, seed);
        eprintln!(
            "seed {seed}: F1 {with:.3} default, per field {per_field:.3} with curvelet3d, {without:.3} without decomposition"
        );
        assert!(per_field >= 0.9, "seed {seed}: per-field F1 {per_field:.3} < 0.9");
        assert!(
            without <= per_field - 0.2,
            "seed {seed}: per-field F1 without decomposition {without:.3} vs {per_field:.3}"
        );
    }
}

/// `Pipeline::check` refuses a shape that some stage cannot plan, and `run` refuses it before
/// the flow starts.
#[test]
fn every_stage_is_planned_for_the_shape_before_any_work() {
    use std::sync::atomic::{AtomicBool, Ordering};

    struct Watch(AtomicBool);
    impl shimmer::core::Progress for Watch {
        fn start(&self, _total: u64, _stage: &str) {
            self.0.store(true, Ordering::SeqCst);
        }
        fn advance(&self, _n: u64) {}
        fn finish(&self) {}
    }

    let mut cfg = PipelineConfig::default();
    cfg.decompose.transform = TransformChoice::Wavelet3d;
    let p = Pipeline::new(cfg).unwrap();
    // 6 frames make 5 fields, too few for one db6 level in time.
    let e = p.check(6, (64, 64)).unwrap_err().to_string();
    assert!(
        e.starts_with("decomposition:") && e.contains("time axis has 5 samples"),
        "{e}"
    );
    assert!(p.check(40, (64, 64)).is_ok());
    let too_small = p.check(40, (12, 64)).unwrap_err().to_string();
    assert!(too_small.contains("needs at least 16×16"), "{too_small}");
    assert!(p
        .check(2, (64, 64))
        .unwrap_err()
        .to_string()
        .contains("needs at least 3"));
    let frames = vec![shimmer::core::Image::zeros((64, 64)); 6];
    let watch = Watch(AtomicBool::new(false));
    assert!(p.run(&frames, &watch).is_err());
    assert!(
        !watch.0.load(Ordering::SeqCst),
        "the flow started before the plan was checked"
    );
}
