//! `shimmer flow` and `shimmer flow-error` end to end, on frames written by the test.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use shimmer::core::{Flow, Image};
use shimmer::io::flo::{read_flo, write_flo};
use shimmer::io::{write_png, BitDepth};

fn shimmer(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_shimmer"))
        .args(args)
        .output()
        .expect("the shimmer binary runs")
}

fn texture(x: f32, y: f32) -> f32 {
    128.0 + 50.0 * (0.35 * x + 0.2 * y).sin() + 40.0 * (0.15 * x - 0.3 * y).cos()
}

/// Three 48 × 40 frames of a texture moving by `d` per frame, as 16-bit PNGs (16 bits keep
/// the quantisation well below the motion's effect).
fn moving_frames(dir: &Path, d: (f32, f32)) {
    std::fs::create_dir_all(dir).unwrap();
    for k in 0..3 {
        let s = k as f32;
        let img = Image::from_shape_fn((40, 48), |(r, c)| texture(c as f32 - s * d.0, r as f32 - s * d.1));
        write_png(&dir.join(format!("f{k}.png")), &img, BitDepth::Sixteen).unwrap();
    }
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn flow_writes_fields_pictures_and_record() {
    let tmp = tempfile::tempdir().unwrap();
    let frames = tmp.path().join("frames");
    let out = tmp.path().join("out");
    let d = (1.0, -0.5);
    moving_frames(&frames, d);
    let o = shimmer(&[
        "-q",
        "flow",
        frames.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--color",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    for f in [
        "flow/000001.flo",
        "flow/000002.flo",
        "flow/000001.png",
        "flow/000002.png",
        "colorwheel.png",
        "run.json",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    assert!(!out.join("flow/000003.flo").exists());
    for k in 1..=2 {
        let f = read_flo(&out.join(format!("flow/{k:06}.flo"))).unwrap();
        assert_eq!(f.dim(), (40, 48));
        // Interior mean endpoint error: the library's own tests bound it at 0.05 px for float
        // frames; 16-bit PNG quantisation and the small frame leave it well under 0.1 px.
        let (mut s, mut n) = (0.0f64, 0);
        for r in 8..32 {
            for c in 8..40 {
                s += f64::from((f.u()[[r, c]] - d.0).hypot(f.v()[[r, c]] - d.1));
                n += 1;
            }
        }
        assert!(s / (n as f64) < 0.1, "field {k}: EPE {}", s / n as f64);
    }
    let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(rec["parameters"]["flow"]["method"], "tvl1");
    assert_eq!(rec["parameters"]["flow"]["tvl1"]["lambda"], 0.15);
    assert_eq!(rec["results"]["fields"], 2);
    assert_eq!(rec["inputs"][0]["files"], 3);
    let legend = std::fs::read(out.join("colorwheel.png")).unwrap();
    assert_eq!(&legend[1..4], b"PNG");
}

#[test]
fn frame_range_numbers_fields_in_the_input_and_hs_options_apply() {
    let tmp = tempfile::tempdir().unwrap();
    let frames = tmp.path().join("frames");
    let out = tmp.path().join("out");
    moving_frames(&frames, (0.5, 0.5));
    let o = shimmer(&[
        "-q",
        "flow",
        frames.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--frames",
        "1:3",
        "--method",
        "hs",
        "--alpha",
        "15",
        "--warps",
        "3",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(out.join("flow/000002.flo").is_file());
    assert!(!out.join("flow/000001.flo").exists());
    let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(rec["parameters"]["flow"]["method"], "horn_schunck");
    assert_eq!(rec["parameters"]["flow"]["horn_schunck"]["alpha"], 15.0);
    assert_eq!(rec["parameters"]["flow"]["horn_schunck"]["warps"], 3);
}

#[test]
fn dis_method_and_presets_apply() {
    let tmp = tempfile::tempdir().unwrap();
    let frames = tmp.path().join("frames");
    let out = tmp.path().join("out");
    moving_frames(&frames, (0.5, 0.25));
    let (f, o) = (frames.to_str().unwrap(), out.to_str().unwrap());
    let r = shimmer(&["-q", "flow", f, "--out", o, "--method", "dis", "--dis-preset", "medium"]);
    assert!(r.status.success(), "{}", text(&r));
    assert!(out.join("flow/000001.flo").is_file() && out.join("flow/000002.flo").is_file());
    let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(rec["parameters"]["flow"]["method"], "dis");
    // OpenCV's PRESET_MEDIUM.
    let dis = &rec["parameters"]["flow"]["dis"];
    assert_eq!(
        (dis["patch_stride"].as_u64(), dis["finest_scale"].as_u64()),
        (Some(3), Some(1))
    );
    assert_eq!(dis["grad_descent_iterations"], 25);
    // Without --dis-preset: fast (OpenCV's default).
    let out2 = tmp.path().join("out2");
    let r = shimmer(&["-q", "flow", f, "--out", out2.to_str().unwrap(), "--method", "dis"]);
    assert!(r.status.success(), "{}", text(&r));
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out2.join("run.json")).unwrap()).unwrap();
    assert_eq!(rec["parameters"]["flow"]["dis"]["grad_descent_iterations"], 16);
}

#[test]
fn detect_takes_dis_from_the_flag_and_the_config_file() {
    let r = shimmer(&["detect", "--print-config", "--flow", "dis"]);
    assert!(r.status.success(), "{}", text(&r));
    let cfg: shimmer::pipeline::PipelineConfig = toml::from_str(&String::from_utf8(r.stdout).unwrap()).unwrap();
    assert_eq!(cfg.flow.method, shimmer::flow::FlowMethod::Dis);
    assert_eq!(cfg.flow.dis, shimmer::flow::DisParams::default());
    let cfg: shimmer::pipeline::PipelineConfig =
        toml::from_str("[flow]\nmethod = \"dis\"\n\n[flow.dis]\npatch_stride = 3\nfinest_scale = 1\n").unwrap();
    assert_eq!(cfg.flow.method, shimmer::flow::FlowMethod::Dis);
    assert_eq!(
        (
            cfg.flow.dis.patch_stride,
            cfg.flow.dis.finest_scale,
            cfg.flow.dis.patch_size
        ),
        (3, 1, 8)
    );
}

#[test]
fn bad_flow_input_exits_2_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let frames = tmp.path().join("frames");
    moving_frames(&frames, (0.5, 0.0));
    let out = tmp.path().join("out");
    let (f, o) = (frames.to_str().unwrap(), out.to_str().unwrap());
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["flow", f, "--out", o, "--tau", "nan"], "tau = NaN"),
        (vec!["flow", f, "--out", o, "--lambda", "-1"], "lambda = -1"),
        (
            vec!["flow", f, "--out", o, "--alpha", "3"],
            "--alpha does not apply to --method tvl1",
        ),
        (
            vec!["flow", f, "--out", o, "--method", "hs", "--theta", "0.2"],
            "--theta does not apply",
        ),
        (
            vec![
                "flow", f, "--out", o, "--method", "dis", "--lambda", "0.1", "--warps", "2",
            ],
            "--lambda, --warps do not apply to --method dis",
        ),
        (
            vec!["flow", f, "--out", o, "--dis-preset", "fast"],
            "--dis-preset does not apply to --method tvl1",
        ),
        (vec!["flow", f, "--out", o, "--frames", "0:1"], "at least 2"),
        (
            vec!["flow", f, "--out", o, "--color", "--max-flow", "0"],
            "--max-flow 0",
        ),
        (vec!["flow", f, "--out", o, "--crop", "0,0,15,30"], "16×16"),
    ];
    for (args, want) in cases {
        let r = shimmer(&args);
        let msg = String::from_utf8_lossy(&r.stderr).into_owned();
        assert_eq!(r.status.code(), Some(2), "{args:?}: {msg}");
        assert!(msg.contains(want), "{args:?}: {msg}");
        assert_eq!(msg.trim_end().lines().count(), 1, "{args:?}: {msg}");
    }
    // Frames of different sizes.
    let odd = tmp.path().join("odd");
    std::fs::create_dir_all(&odd).unwrap();
    write_png(&odd.join("a.png"), &Image::zeros((20, 20)), BitDepth::Eight).unwrap();
    write_png(&odd.join("b.png"), &Image::zeros((20, 21)), BitDepth::Eight).unwrap();
    let r = shimmer(&["flow", odd.to_str().unwrap(), "--out", o]);
    assert_eq!(r.status.code(), Some(2), "{}", text(&r));
    assert!(String::from_utf8_lossy(&r.stderr).contains("b.png"), "{}", text(&r));
}

fn flo(dir: &Path, name: &str, f: &Flow) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join(name);
    write_flo(&p, f).unwrap();
    p
}

#[test]
fn flow_error_scores_files_and_folders() {
    let tmp = tempfile::tempdir().unwrap();
    let (gt, est) = (tmp.path().join("gt"), tmp.path().join("est"));
    // Pixel 0: truth (3, 4), estimate (0, 0): EE 5. Pixel 1: exact. Pixel 2: unknown truth.
    let row = |x: [f32; 3]| Image::from_shape_vec((1, 3), x.to_vec()).unwrap();
    let t = Flow::new(row([3.0, 1.0, 1e10]), row([4.0, 1.0, 1e10]));
    let e = Flow::new(row([0.0, 1.0, 7.0]), row([0.0, 1.0, 7.0]));
    let t1 = flo(&gt, "frame_2.flo", &t);
    let e1 = flo(&est, "000001.flo", &e);
    flo(&gt, "frame_10.flo", &t);
    flo(&est, "000002.flo", &t);
    let r = shimmer(&[
        "flow-error",
        "--truth",
        t1.to_str().unwrap(),
        e1.to_str().unwrap(),
        "--json",
    ]);
    assert!(r.status.success(), "{}", text(&r));
    let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    // EE (5 + 0) / 2 known pixels, exact in f64.
    assert_eq!(j["mean_epe"], 2.5);
    assert_eq!(j["pairs"][0]["known_pixels"], 2);
    assert_eq!(j["pairs"][0]["unknown_pixels"], 1);
    // Folders pair in natural order: frame_2 ↔ 000001, frame_10 ↔ 000002 (exact, EE 0).
    let r = shimmer(&[
        "flow-error",
        "--truth",
        gt.to_str().unwrap(),
        est.to_str().unwrap(),
        "--json",
    ]);
    assert!(r.status.success(), "{}", text(&r));
    let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(j["pairs"][0]["epe"], 2.5);
    assert_eq!(j["pairs"][1]["epe"], 0.0);
    assert_eq!(j["mean_epe"], 1.25);
    let r = shimmer(&["flow-error", "--truth", gt.to_str().unwrap(), est.to_str().unwrap()]);
    assert!(
        String::from_utf8_lossy(&r.stdout).contains("mean over 2 fields: EPE 1.2500 px"),
        "{}",
        text(&r)
    );
}

#[test]
fn flow_error_bad_input_exits_2() {
    let tmp = tempfile::tempdir().unwrap();
    let a = flo(tmp.path(), "a.flo", &Flow::zeros(2, 3));
    let b = flo(tmp.path(), "b.flo", &Flow::zeros(3, 2));
    let junk = tmp.path().join("junk.flo");
    std::fs::write(&junk, b"not a flow").unwrap();
    let (a, b, j) = (a.to_str().unwrap(), b.to_str().unwrap(), junk.to_str().unwrap());
    let dir = tmp.path().to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["flow-error", "--truth", a, b], "differ in size"),
        (vec!["flow-error", "--truth", a, j], "junk.flo"),
        (
            vec!["flow-error", "--truth", a, "missing.flo"],
            "missing.flo: no such file",
        ),
        (
            vec!["flow-error", "--truth", dir, a],
            "must both be .flo files or both folders",
        ),
    ];
    for (args, want) in cases {
        let r = shimmer(&args);
        let msg = String::from_utf8_lossy(&r.stderr).into_owned();
        assert_eq!(r.status.code(), Some(2), "{args:?}: {msg}");
        assert!(msg.contains(want), "{args:?}: {msg}");
    }
}
