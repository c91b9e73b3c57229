//! `shimmer simulate` end to end: files, determinism across thread counts, ground truth
//! against eq. 1, and bad options.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use shimmer::io::flo::read_flo;
use shimmer::io::mot::read_mot;
use shimmer::io::{read_image, write_png, BitDepth};
use shimmer::motion::RigidMotion;

fn shimmer(args: &[&str], threads: Option<usize>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_shimmer"));
    c.args(args);
    if let Some(n) = threads {
        c.env("RAYON_NUM_THREADS", n.to_string());
    }
    c.output().expect("runs")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Every file under `dir` except `run.json` (which holds times), relative path → bytes.
fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.file_name().unwrap() != "run.json" {
                out.push((p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn scene_output_is_byte_identical_across_thread_counts_and_matches_eq1() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    for (out, threads) in [(&a, 1), (&b, 3)] {
        let o = shimmer(
            &[
                "simulate",
                "scene",
                "--preset",
                "tiny",
                "--frames",
                "6",
                "--near-layer",
                "--out",
                s(out),
            ],
            Some(threads),
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (fa, fb) = (files(&a), files(&b));
    // 6 frames, clean and tilt; 5 camera, flow and occlusion files; gt.txt and scene.json.
    assert_eq!(fa.len(), 3 * 6 + 3 * 5 + 2);
    assert_eq!(
        fa.iter().map(|f| &f.0).collect::<Vec<_>>(),
        fb.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for (x, y) in fa.iter().zip(&fb) {
        assert!(x.1 == y.1, "{} differs between 1 and 3 threads", x.0.display());
    }

    // truth/camera is eq. 1 for the motions recorded in scene.json, to 1e-4 px.
    let scene: serde_json::Value = serde_json::from_slice(&std::fs::read(a.join("scene.json")).unwrap()).unwrap();
    assert_eq!(scene["seed"], 1);
    assert!(scene["shimmer_version"].is_string());
    let motions: Vec<RigidMotion> = serde_json::from_value(scene["camera_motion"].clone()).unwrap();
    assert_eq!(motions.len(), 5);
    for (k, m) in motions.iter().enumerate() {
        let f = read_flo(&a.join(format!("truth/camera/{:06}.flo", k + 1))).unwrap();
        assert_eq!(f.dim(), (96, 96));
        for ((r, c), &u) in f.u().indexed_iter() {
            let (eu, ev) = m.flow_at(c as f64, r as f64, 96, 96, 1.0);
            assert!((f64::from(u) - eu).abs() < 1e-4 && (f64::from(f.v()[[r, c]]) - ev).abs() < 1e-4);
        }
    }

    // gt.txt: one track, 1-based frames, boxes inside the frame.
    let gt = read_mot(&a.join("gt.txt")).unwrap();
    assert_eq!(gt.rows.len(), 6);
    for (k, row) in gt.rows.iter().enumerate() {
        assert_eq!((row.frame, row.id), (k, 1));
        let b = row.bbox;
        assert!(b.left >= 0.0 && b.top >= 0.0 && b.right() <= 96.0 && b.bottom() <= 96.0 && b.area() > 20.0);
    }
    let f0 = read_image(&a.join("frames/000001.png")).unwrap();
    assert_eq!((f0.bit_depth, f0.image.dim()), (BitDepth::Eight, (96, 96)));

    // A shorter rerun into the same folder leaves no stale numbered files behind.
    let o = shimmer(
        &["simulate", "scene", "--preset", "tiny", "--frames", "3", "--out", s(&a)],
        None,
    );
    assert!(o.status.success());
    assert_eq!(files(&a).len(), 3 * 3 + 3 * 2 + 2);
}

#[test]
fn bad_options_exit_2_before_writing_anything() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    let cases: &[(&[&str], &str)] = &[
        (&["--preset", "nope"], "unknown preset"),
        (&["--preset", "tiny", "--size", "0"], "--size 0"),
        (&["--preset", "tiny", "--size", "-5"], "-5"),
        (&["--preset", "tiny", "--frames", "-3"], "--frames -3"),
        (&["--preset", "tiny", "--frames", "1"], "--frames 1"),
        // Any length up to 100000 frames renders in bounded memory; beyond is an error.
        (&["--preset", "tiny", "--frames", "100001"], "--frames 100001"),
        (&["--preset", "tiny", "--d-over-r0", "0"], "--d-over-r0 0"),
        (&["--preset", "tiny", "--d-over-r0", "-2"], "--d-over-r0 -2"),
        (&["--preset", "tiny", "--object-size", "200x10"], "does not fit"),
        (&["--preset", "tiny", "--object-size", "-4x3"], "--object-size"),
        (&["--preset", "tiny", "--temporal-rho", "1.5"], "--temporal-rho 1.5"),
        (&["--preset", "tiny", "--tilt-px", "-1"], "--tilt-px -1"),
        (&["--preset", "tiny", "--wind-px", "3"], "--wind-px"),
        (&["--preset", "tiny", "--background", "/no/such/file.png"], "file.png"),
    ];
    for (args, what) in cases {
        let mut all = vec!["simulate", "scene", "--out", s(&out)];
        all.extend_from_slice(args);
        let o = shimmer(&all, None);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(what), "{args:?}: {err}");
        assert!(err.lines().count() <= 4, "{args:?}: not a short message: {err}");
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
}

fn clean_folder(dir: &Path, n: usize) -> PathBuf {
    let input = dir.join("clean_in");
    std::fs::create_dir(&input).unwrap();
    for k in 0..n {
        let img = ndarray::Array2::from_shape_fn((40, 50), |(r, c)| ((r * 5 + c * 3 + k * 7) % 200) as f32 + 20.0);
        write_png(&input.join(format!("f{k}.png")), &img, BitDepth::Eight).unwrap();
    }
    input
}

#[test]
fn turbulence_degrades_a_folder_and_can_be_a_no_op() {
    let dir = tempfile::tempdir().unwrap();
    let input = clean_folder(dir.path(), 4);
    let out = dir.path().join("t");
    let o = shimmer(
        &[
            "simulate",
            "turbulence",
            s(&input),
            "--out",
            s(&out),
            "--tilt-px",
            "1.2",
            "--correlation-px",
            "6",
            "--bit-depth",
            "16",
        ],
        None,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let f = read_image(&out.join("frames/000004.png")).unwrap();
    assert_eq!((f.bit_depth, f.image.dim()), (BitDepth::Sixteen, (40, 50)));
    let t = read_flo(&out.join("truth/tilt/000001.flo")).unwrap();
    assert!(t.max_magnitude() > 0.1);
    let scene: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("scene.json")).unwrap()).unwrap();
    assert_eq!(scene["kind"], "turbulence");
    assert_eq!(scene["turbulence_px"]["tilt_sigma_px"], 1.2);
    assert!(out.join("run.json").exists());

    // No tilt, blur or noise: the frames are the input, exactly.
    let same = dir.path().join("same");
    let o = shimmer(
        &[
            "simulate",
            "turbulence",
            s(&input),
            "--out",
            s(&same),
            "--tilt-px",
            "0",
            "--blur-px",
            "0",
            "--read-noise",
            "0",
        ],
        None,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for k in 0..4 {
        let a = read_image(&input.join(format!("f{k}.png"))).unwrap().image;
        let b = read_image(&same.join(format!("frames/{:06}.png", k + 1)))
            .unwrap()
            .image;
        assert_eq!(a, b, "frame {k}");
    }

    // Writing into the input folder and bad physics are refused with exit code 2.
    let o = shimmer(
        &["simulate", "turbulence", s(&input), "--out", s(&input.join("x"))],
        None,
    );
    assert_eq!(o.status.code(), Some(2));
    let o = shimmer(
        &[
            "simulate",
            "turbulence",
            s(&input),
            "--out",
            s(&dir.path().join("n")),
            "--d-over-r0",
            "0",
        ],
        None,
    );
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!dir.path().join("n").exists());
}

#[test]
fn a_long_scene_is_written_as_it_is_made_with_objects_coming_and_going() {
    // 400 frames of 32² (a long sequence: over 150 frames), hand-held camera, no turbulence:
    // before issue 15 this failed ("the camera travels so far that the background would be
    // …"); now every frame is written and gt.txt holds each object's one spell in view.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("long");
    let args = [
        "simulate",
        "scene",
        "--preset",
        "tiny",
        "--size",
        "32",
        "--frames",
        "400",
        "--no-turbulence",
        "-q",
        "--out",
        s(&out),
    ];
    let o = shimmer(&args, None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let frames = std::fs::read_dir(out.join("frames")).unwrap().count();
    assert_eq!(frames, 400);
    assert_eq!(std::fs::read_dir(out.join("truth/flow")).unwrap().count(), 399);
    let gt = read_mot(&out.join("gt.txt")).unwrap();
    let mut spans: std::collections::BTreeMap<i64, Vec<usize>> = Default::default();
    for r in &gt.rows {
        let b = r.bbox;
        assert!(
            b.left >= 0.0 && b.top >= 0.0 && b.right() <= 32.0 && b.bottom() <= 32.0,
            "{r:?}"
        );
        spans.entry(r.id).or_default().push(r.frame);
    }
    // Rows in frame order, then id; one spell per id; several ids: objects left and were
    // replaced by new ones.
    assert!(gt
        .rows
        .windows(2)
        .all(|w| (w[0].frame, w[0].id) < (w[1].frame, w[1].id)));
    assert!(
        spans.values().all(|f| f.windows(2).all(|w| w[1] == w[0] + 1)),
        "{spans:?}"
    );
    assert!(spans.len() >= 3, "{} ids", spans.len());
    let scene: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("scene.json")).unwrap()).unwrap();
    let objects = scene["objects"].as_array().unwrap();
    assert!(objects.len() >= spans.len());
    assert!(objects.iter().skip(1).all(|o| o["first_frame"].as_u64().is_some()));
    let run: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["results"]["gt_boxes"].as_u64(), Some(gt.rows.len() as u64));
}
