//! `shimmer decompose` through the real binary: outputs of a synthetic run (camera motion,
//! a moving blob, a spike frame), the `shimmer flow` folder layout, and bad input.

use std::path::Path;
use std::process::{Command, Output};

use shimmer::core::Flow;
use shimmer::io::flo::{read_flo, write_flo};
use shimmer::motion::RigidMotion;

fn shimmer(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_shimmer")).args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `t` fields of `h × w`: a pan with a slight roll, a blob moving right, and a spike at
/// `spike` (a flow error of 60 px at one pixel).
fn write_fields(dir: &Path, t: usize, h: usize, w: usize, spike: Option<usize>) {
    std::fs::create_dir_all(dir).unwrap();
    let cam = RigidMotion {
        omega: [0.0, 0.01, 0.002],
        t_over_z: [0.0; 3],
    };
    for k in 0..t {
        let m = cam.flow(h, w);
        let (mut u, mut v) = m.into_components();
        let cx = 8.0 + k as f32 * 0.5;
        for r in 0..h {
            for c in 0..w {
                let d2 = (c as f32 - cx).powi(2) + (r as f32 - h as f32 / 2.0).powi(2);
                u[[r, c]] += 2.0 * (-d2 / 18.0).exp();
                // Turbulence-like: alternating sign each frame.
                let s = if (k + r * 7 + c * 3) % 2 == 0 { 0.2 } else { -0.2 };
                v[[r, c]] += s;
            }
        }
        if spike == Some(k) {
            u[[5, 6]] = 60.0;
        }
        write_flo(&dir.join(format!("frame_{}.flo", k + 1)), &Flow::new(u, v)).unwrap();
    }
}

#[test]
fn writes_every_stage_and_reports_the_spike_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("flows");
    // 30 fields (Algorithm 3 needs 27 to flag anything at κ = 5) of 32 × 40.
    write_fields(&input, 30, 32, 40, Some(12));
    let out = tmp.path().join("dec");
    let o = shimmer(&[
        "decompose",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--transform",
        "wavelet3d",
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for sub in ["camera", "compensated", "cartoon", "texture"] {
        for k in [1, 30] {
            let f = read_flo(&out.join(format!("{sub}/{k:06}.flo"))).unwrap();
            assert_eq!(f.dim(), (32, 40), "{sub}");
        }
        assert!(!out.join(format!("{sub}/000031.flo")).exists());
    }
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("outliers.json")).unwrap()).unwrap();
    assert_eq!(rep["flagged"], serde_json::json!([12]));
    assert_eq!(rep["flagged_files"], serde_json::json!(["000013.flo"]));
    assert_eq!(rep["kappa"], 5.0);
    assert_eq!(rep["frame_max"].as_array().unwrap().len(), 30);
    // The spike frame was replaced: its compensated flow has no 60 px value left.
    let c13 = read_flo(&out.join("compensated/000013.flo")).unwrap();
    assert!(c13.max_magnitude() < 10.0, "{}", c13.max_magnitude());
    // Camera + compensated = input on an untouched frame (exact up to f32 rounding).
    let v = read_flo(&input.join("frame_3.flo")).unwrap();
    let (m, vc) = (
        read_flo(&out.join("camera/000003.flo")).unwrap(),
        read_flo(&out.join("compensated/000003.flo")).unwrap(),
    );
    let err = (&(m.u() + vc.u()) - v.u())
        .iter()
        .chain((&(m.v() + vc.v()) - v.v()).iter())
        .fold(0f32, |a, b| a.max(b.abs()));
    assert!(err < 1e-5, "{err}");
    let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(rec["parameters"]["camera"]["model"], "gaussian");
    assert_eq!(rec["parameters"]["transform"]["kind"], "wavelet3d");
    assert_eq!(rec["parameters"]["decompose"]["lambda"], 1.0);
    assert_eq!(rec["results"]["outlier_frames"], serde_json::json!([12]));
    assert!(rec["results"]["transform"]
        .as_str()
        .unwrap()
        .starts_with("wavelet3d db6, 1 level"));
    assert!(rec["results"]["iterations"].as_u64().unwrap() >= 1);
    assert_eq!(rec["inputs"][0]["files"], 30);
}

#[test]
fn the_causal_decomposition_runs_field_by_field_as_the_library_does() {
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("flows");
    write_fields(&input, 12, 32, 40, None);
    let out = tmp.path().join("dec");
    let o = shimmer(&[
        "decompose",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--transform",
        "causal",
        "--wavelet",
        "db2",
        "--levels",
        "2",
        "--time-levels",
        "2",
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(rec["parameters"]["causal"]["history"], 4);
    assert_eq!(rec["results"]["transform"], "causal db2, 2 levels, 4 fields");
    // The files are the library's causal decomposition of the compensated fields (12 fields,
    // too few for the outlier test to flag any), bit for bit: the same code on the same input.
    let read = |sub: &str| -> Vec<shimmer::core::Flow> {
        (1..=12)
            .map(|k| read_flo(&out.join(format!("{sub}/{k:06}.flo"))).unwrap())
            .collect()
    };
    let vc = shimmer::core::FlowVolume::from_fields(&read("compensated"));
    let params = shimmer::decompose::CausalParams {
        wavelet: shimmer::decompose::Wavelet::Db2,
        spatial_levels: 2,
        history: 4,
    };
    let d = shimmer::decompose::decompose_causal(&vc, params, &shimmer::decompose::DecomposeParams::default()).unwrap();
    assert_eq!(shimmer::core::FlowVolume::from_fields(&read("cartoon")), d.cartoon);
    assert_eq!(shimmer::core::FlowVolume::from_fields(&read("texture")), d.texture);
    // A history that is not a power of two (--time-levels gives 2^N, so only an out-of-range
    // N can make one) is refused before any work.
    let o = shimmer(&[
        "decompose",
        input.to_str().unwrap(),
        "--out",
        tmp.path().join("bad").to_str().unwrap(),
        "--transform",
        "causal",
        "--time-levels",
        "7",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("history"), "{}", stderr(&o));
    assert!(!tmp.path().join("bad").join("cartoon").exists());
}

#[test]
fn reads_the_flow_folder_of_a_run_and_writes_beside_it() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    write_fields(&run.join("flow"), 6, 30, 30, None);
    let r = run.to_str().unwrap();
    // 6 frames are too few for a db6 level in time: wavelet3d refuses, wavelet2d1d works.
    let o = shimmer(&["decompose", r, "--out", r, "--transform", "wavelet3d", "-q"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("time axis has 6 samples"), "{}", stderr(&o));
    assert!(
        !run.join("camera").exists(),
        "work started before the options were checked"
    );
    let o = shimmer(&[
        "decompose",
        r,
        "--out",
        r,
        "--transform",
        "wavelet2d1d",
        "--camera",
        "analytic",
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(run.join("texture/000006.flo").is_file());
    let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    assert_eq!(rec["results"]["camera_motion"].as_array().unwrap().len(), 6);
    // --transform none: no cartoon or texture; a later run removes nothing it did not write.
    let out2 = tmp.path().join("none");
    let o = shimmer(&[
        "decompose",
        r,
        "--out",
        out2.to_str().unwrap(),
        "--transform",
        "none",
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out2.join("compensated/000006.flo").is_file() && !out2.join("cartoon").exists());
    // --color: a PNG beside every .flo and the legend.
    let out3 = tmp.path().join("color");
    let o = shimmer(&[
        "decompose",
        r,
        "--out",
        out3.to_str().unwrap(),
        "--transform",
        "wavelet2d1d",
        "--color",
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for sub in ["camera", "compensated", "cartoon", "texture"] {
        assert!(out3.join(format!("{sub}/000006.png")).is_file(), "{sub}");
    }
    assert!(out3.join("colorwheel.png").is_file());
    // Writing into the folder of .flo files is refused.
    let f = run.join("flow");
    let o = shimmer(&[
        "decompose",
        r,
        "--out",
        f.join("x").to_str().unwrap(),
        "--transform",
        "wavelet2d1d",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn bad_input_exits_2_with_a_named_error() {
    let tmp = tempfile::tempdir().unwrap();
    let good = tmp.path().join("good");
    write_fields(&good, 24, 24, 24, None);
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let mixed = tmp.path().join("mixed");
    write_fields(&mixed, 3, 24, 24, None);
    write_flo(&mixed.join("frame_4.flo"), &Flow::zeros(24, 25)).unwrap();
    let unknown = tmp.path().join("unknown");
    write_fields(&unknown, 2, 24, 24, None);
    let mut f = Flow::zeros(24, 24);
    f.components_mut().0[[3, 4]] = 1e10;
    write_flo(&unknown.join("frame_3.flo"), &f).unwrap();
    let tiny = tmp.path().join("tiny");
    write_fields(&tiny, 2, 12, 12, None);
    let out = tmp.path().join("out");
    let o = out.to_str().unwrap();
    let g = good.to_str().unwrap();
    let missing = tmp.path().join("missing");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec![missing.to_str().unwrap()], "no such folder"),
        (vec![empty.to_str().unwrap()], "holds no .flo files"),
        (
            vec![mixed.to_str().unwrap(), "--transform", "none"],
            "frame_4.flo: flow is 25×24",
        ),
        (
            vec![unknown.to_str().unwrap(), "--transform", "none"],
            "frame_3.flo: unknown or non-finite flow at row 3, column 4",
        ),
        (vec![g, "--lambda", "0"], "lambda = 0"),
        (vec![g, "--iterations", "0"], "iterations = 0"),
        (vec![g, "--transform", "wavelet3d", "--levels", "0"], "levels = 0"),
        (vec![g, "--kappa=-1"], "--kappa -1"),
        (vec![g, "--color", "--max-flow", "0"], "--max-flow 0"),
        (
            vec![tiny.to_str().unwrap(), "--camera", "analytic", "--transform", "none"],
            "analytic camera model needs frames of at least 13×13",
        ),
    ];
    for (args, want) in cases {
        let mut full = vec!["decompose"];
        full.extend(args.iter());
        full.extend(["--out", o, "--quiet"]);
        let r = shimmer(&full);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {}", stderr(&r));
        assert!(stderr(&r).contains(want), "{args:?}: {}", stderr(&r));
        assert_eq!(stderr(&r).trim().lines().count(), 1, "{args:?}: {}", stderr(&r));
    }
}

#[test]
fn curvelets_run_through_the_same_loop() {
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("flows");
    write_fields(&input, 4, 48, 48, None);
    let out = tmp.path().join("out");
    let o = shimmer(&[
        "decompose",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--transform",
        "curvelet2d",
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(rec["parameters"]["transform"]["kind"], "curvelet2d");
    assert!(read_flo(&out.join("cartoon/000004.flo")).unwrap().dim() == (48, 48));
}

/// The cartoon of `shimmer decompose` equals the one `detect`'s pipeline makes from the same
/// flow fields, for the default frame and for wavelets on a shape they pad: one choice of
/// transform per shape (`DecomposeConfig::kind_for`), one loop (`decompose_volume`), the
/// same borders.
#[test]
fn decompose_and_the_pipeline_make_the_same_cartoon() {
    use shimmer::core::{FlowVolume, NoProgress};
    use shimmer::pipeline::{Pipeline, PipelineConfig, TransformChoice};

    let tmp = tempfile::tempdir().unwrap();
    // 30 fields of 32 × 40: 3-D curvelets with 3 scales by default; wavelet3d pads 30 to 32
    // in time. 7 fields of 24 × 24: 2-scale curvelets. 4 fields: 2-D curvelets per field.
    let cases = [
        ((30, 32, 40), None, "curvelet3d"),
        ((30, 32, 40), Some("wavelet3d"), "wavelet3d"),
        ((7, 24, 24), None, "curvelet3d"),
        ((4, 48, 48), None, "curvelet2d"),
    ];
    for (n, ((t, h, w), transform, kind)) in cases.into_iter().enumerate() {
        let input = tmp.path().join(format!("flows{n}"));
        write_fields(&input, t, h, w, None);
        let out = tmp.path().join(format!("dec{n}"));
        let mut args = vec![
            "decompose",
            input.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "-q",
        ];
        if let Some(tr) = transform {
            args.extend(["--transform", tr]);
        }
        let o = shimmer(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let rec: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
        assert_eq!(rec["parameters"]["transform"]["kind"], kind, "case {n}");

        let fields: Vec<Flow> = (0..t)
            .map(|k| read_flo(&input.join(format!("frame_{}.flo", k + 1))).unwrap())
            .collect();
        let mut cfg = PipelineConfig::default();
        if transform.is_some() {
            cfg.decompose.transform = TransformChoice::Wavelet3d;
        }
        let piped = Pipeline::new(cfg)
            .unwrap()
            .run_on_flow(FlowVolume::from_fields(&fields), 0.0, &NoProgress)
            .unwrap();
        let cartoon = piped.volumes.cartoon.expect("a decomposition ran");
        for k in 0..t {
            let cli = read_flo(&out.join(format!("cartoon/{:06}.flo", k + 1))).unwrap();
            let lib = cartoon.field(k);
            // Exactly equal: the same code on the same f32 values, in a fixed order.
            assert_eq!(cli.u(), lib.u(), "case {n}, field {k}");
            assert_eq!(cli.v(), lib.v(), "case {n}, field {k}");
        }
    }
}
