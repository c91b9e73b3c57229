//! `shimmer eval` (issue 13): a manifest's per-case figures equal what `simulate scene`,
//! `detect` and `evaluate` give on the same case, and bad manifests are one-line errors.

use std::path::Path;
use std::process::Command;

fn shimmer(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_shimmer"))
        .args(args)
        .arg("--quiet")
        .output()
        .expect("shimmer runs")
}

fn ok(args: &[&str]) -> std::process::Output {
    let o = shimmer(args);
    assert!(
        o.status.success(),
        "shimmer {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn eval_equals_simulate_detect_and_evaluate() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let manifest = d.join("m.toml");
    std::fs::write(
        &manifest,
        r#"
[[case]]
name = "tiny-s5"
split = "heldout"
kind = "objects"
simulate = { preset = "tiny", seed = 5 }

[[case]]
name = "tiny-empty"
split = "tune"
kind = "still"
simulate = { preset = "tiny", seed = 6, objects = 0 }
"#,
    )
    .unwrap();
    let out = d.join("e");
    ok(&["eval", manifest.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let e = json(&out.join("eval.json"));
    let case = &e["cases"][0];
    assert_eq!(case["name"], "tiny-s5");
    let s = &case["scores"];

    // The same case by hand: the sequence as files, the pipeline, the scores.
    let sim = d.join("sim");
    ok(&[
        "simulate",
        "scene",
        "--preset",
        "tiny",
        "--seed",
        "5",
        "--out",
        sim.to_str().unwrap(),
    ]);
    let det = d.join("det");
    ok(&[
        "detect",
        sim.join("frames").to_str().unwrap(),
        "--truth",
        sim.join("gt.txt").to_str().unwrap(),
        "--out",
        det.to_str().unwrap(),
        "--no-report",
        "--masks",
    ]);
    // `--masks`: one label image per flow field (the tiny preset has 24 frames), labels that are
    // the ids of tracks.txt.
    let ids: std::collections::BTreeSet<u32> = std::fs::read_to_string(det.join("tracks.txt"))
        .unwrap()
        .lines()
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    let masks: Vec<_> = std::fs::read_dir(det.join("masks")).unwrap().collect();
    assert_eq!(masks.len(), 23);
    let first = shimmer::io::read_labels(&det.join("masks/000010.png")).unwrap();
    let labels: std::collections::BTreeSet<u32> = first.iter().copied().filter(|&l| l > 0).collect();
    assert!(labels.is_subset(&ids), "{labels:?} ⊄ {ids:?}");
    // Same frames (8-bit, as written), same pipeline: the same tracks, byte for byte.
    assert_eq!(
        std::fs::read_to_string(det.join("tracks.txt")).unwrap(),
        std::fs::read_to_string(out.join("cases/tiny-s5/tracks.txt")).unwrap()
    );
    let m = json(&det.join("metrics.json"));
    // The same counts through the same code: equal to the last bit.
    assert_eq!(s["f1"].as_f64(), m["paper"]["rates"]["f1"].as_f64());
    assert_eq!(s["frame_f1"].as_f64(), m["paper"]["frame_mean"]["rates"]["f1"].as_f64());
    assert_eq!(s["mota"].as_f64(), m["mot"]["mota"].as_f64());
    assert_eq!(s["idf1"].as_f64(), m["mot"]["idf1"].as_f64());
    assert_eq!(s["hota"].as_f64(), m["hota"]["hota"].as_f64());
    assert!(s["f1"].as_f64().unwrap() > 0.0, "the tiny scene's object is found: {s}");
    // And `evaluate` on the files eval wrote (its truth is the scored frames of gt.txt).
    let ev = ok(&[
        "evaluate",
        "--truth",
        out.join("cases/tiny-s5/gt.txt").to_str().unwrap(),
        "--pred",
        det.join("tracks.txt").to_str().unwrap(),
        "--json",
    ]);
    let ev: serde_json::Value = serde_json::from_slice(&ev.stdout).unwrap();
    assert_eq!(s["f1"].as_f64(), ev["paper"]["rates"]["f1"].as_f64());
    assert_eq!(s["hota"].as_f64(), ev["hota"]["hota"].as_f64());
    // Simulated cases have masks: mIoU is measured, in [0, 1].
    let miou = s["miou"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&miou), "{miou}");
    // And the camera model's EPE against the simulator's camera flow: on the background, a
    // finite figure of some pixels at most (the tiny scene's hand-held camera moves 0.6
    // px/frame); in the near layer none (the tiny scene has none: null).
    let far = s["camera_epe_far"].as_f64().unwrap();
    assert!(far > 0.0 && far < 2.0, "{far}");
    assert!(s["camera_epe_near"].is_null(), "{s}");

    // The still case: boxes per frame, and the split summaries.
    let still = &e["cases"][1];
    assert!(still["scores"]["boxes_per_frame"].as_f64().unwrap() >= 0.0);
    assert!(e["splits"]["heldout"]["objects"]["f1"]["mean"].is_number());
    assert!(e["splits"]["tune"]["still"]["boxes_per_frame"]["mean"].is_number());
    for f in [
        "eval.md",
        "eval.html",
        "cases/tiny-s5/tracks.png",
        "cases/tiny-s5/metrics.json",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }

    // A second run with --reuse-flow caches the flows, a third reuses them, same figures.
    let again = d.join("e2");
    let cache = d.join("cache");
    for _ in 0..2 {
        ok(&[
            "eval",
            manifest.to_str().unwrap(),
            "--out",
            again.to_str().unwrap(),
            "--reuse-flow",
            "--flow-cache",
            cache.to_str().unwrap(),
        ]);
    }
    let e2 = json(&again.join("eval.json"));
    assert_eq!(e2["cases"][0]["flow_cached"], true);
    assert_eq!(e2["cases"][0]["scores"], e["cases"][0]["scores"]);

    // Bounds: exit 1 with the case named.
    let o = shimmer(&[
        "eval",
        manifest.to_str().unwrap(),
        "--out",
        d.join("e3").to_str().unwrap(),
        "--fail-case-below",
        "1.01",
        "--only",
        "tiny-s5",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("tiny-s5 F1"));
}

#[test]
fn bad_manifests_exit_2_naming_the_case() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = dir.path().join("m.toml");
    std::fs::write(
        &manifest,
        "[[case]]\nname = \"broken\"\nsplit = \"heldout\"\nkind = \"objects\"\ninput = \"nowhere\"\ntruth = \"gt.txt\"\n",
    )
    .unwrap();
    let o = shimmer(&[
        "eval",
        manifest.to_str().unwrap(),
        "--out",
        dir.path().join("e").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("case \"broken\"") && err.contains("nowhere"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}
