//! `shimmer detect --shard`, `shimmer merge` and `shimmer batch` as a cluster job runs them
//! (issue 18): shards numbered in the whole clip's frames, merged into the single run's tracks,
//! idempotent, and bad sets of shards refused.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use shimmer::io::run_record::RunRecord;
use shimmer::pipeline::agreement;

fn shimmer(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_shimmer")).args(args).output().unwrap()
}

fn ok(out: &Output) -> String {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn assert_bad_input(out: &Output, what: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line expected: {err}");
    for w in what {
        assert!(err.contains(w), "{err} lacks {w}");
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The `tiny` preset (96², one object) at 60 frames: one track through the whole clip.
fn simulate(dir: &Path) -> PathBuf {
    ok(&shimmer(&[
        "simulate",
        "scene",
        "--preset",
        "tiny",
        "--frames",
        "60",
        "--out",
        s(dir),
        "-q",
    ]));
    dir.to_path_buf()
}

fn detect_shard(frames: &Path, out: &Path, shard: &str, overlap: &str, extra: &[&str]) -> String {
    let mut args = vec![
        "detect",
        s(frames),
        "--out",
        s(out),
        "--shard",
        shard,
        "--shard-overlap",
        overlap,
        "--no-report",
        "-q",
    ];
    args.extend_from_slice(extra);
    ok(&shimmer(&args))
}

fn tracks(dir: &Path) -> Vec<shimmer::core::Track> {
    // tracks.txt holds what tracks.json holds, less the velocities: read it as tracks.
    let rows = shimmer::io::mot::read_mot(&dir.join("tracks.txt")).unwrap().rows;
    let mut by_id: std::collections::BTreeMap<i64, Vec<shimmer::core::TrackState>> = Default::default();
    for r in rows {
        by_id.entry(r.id).or_default().push(shimmer::core::TrackState {
            frame: r.frame,
            bbox: r.bbox,
            position: r.bbox.centre(),
            velocity: (0.0, 0.0),
            matched: true,
            measurement: None,
        });
    }
    by_id
        .into_iter()
        .map(|(id, states)| shimmer::core::Track { id: id as u64, states })
        .collect()
}

/// Runs `frames` whole and in three shards (10 frames of overlap, run out of order, merged
/// out of order) with the extra detect options; returns the single run's and the merged run's
/// folders and how their tracks agree.
fn single_and_merged(
    dir: &Path,
    frames: &Path,
    extra: &[&str],
    truth: &Path,
) -> (PathBuf, PathBuf, shimmer::pipeline::Agreement) {
    let single = dir.join("single");
    let mut args = vec![
        "detect",
        s(frames),
        "--out",
        s(&single),
        "--truth",
        s(truth),
        "--no-report",
        "-q",
    ];
    args.extend_from_slice(extra);
    ok(&shimmer(&args));
    let shard = |i: usize| dir.join(format!("shard{i}"));
    let mut with_truth = vec!["--truth", s(truth)];
    with_truth.extend_from_slice(extra);
    for i in [2, 0, 1] {
        detect_shard(frames, &shard(i), &format!("{i}/3"), "10", &with_truth);
    }
    let merged = dir.join("merged");
    let out = ok(&shimmer(&[
        "merge",
        s(&shard(1)),
        s(&shard(2)),
        s(&shard(0)),
        "--out",
        s(&merged),
        "--truth",
        s(truth),
        "--compare",
        s(&single),
        "-q",
    ]));
    assert!(out.contains("against"), "{out}");
    let record = RunRecord::read(&merged.join("run.json")).unwrap();
    let seams: Vec<_> = record.results["seams"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["shared"]["start"].as_u64().unwrap() as usize..s["shared"]["end"].as_u64().unwrap() as usize)
        .collect();
    assert_eq!(seams, vec![10..30, 30..50]);
    let g = agreement(&tracks(&merged), &tracks(&single), &seams, 0.5);
    (single, merged, g)
}

#[test]
fn shards_merge_into_the_single_run() {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate(&dir.path().join("sim"));
    let frames = sim.join("frames");
    let gt = sim.join("gt.txt");

    // With the pipeline's stages local in time (no decomposition, no outlier test: flow per
    // pair, camera per field, a threshold over the past 5 fields, the tracker, and the motion
    // check that shards defer to the merge), every owned frame of a shard is computed from the
    // same frames as in the single run once the overlap covers the warm-up (10 ≥ the 5-field
    // window and the tracker's 3 hits): the merged run is the single run, exactly (0 px).
    let local = dir.path().join("local");
    std::fs::create_dir_all(&local).unwrap();
    let cfg = local.join("local.toml");
    std::fs::write(&cfg, "[outliers]\nkappa = 1e9\n[decompose]\ntransform = \"none\"\n").unwrap();
    let (single, merged, g) = single_and_merged(&local, &frames, &["--config", s(&cfg)], &gt);
    assert!(g.same_tracks() && g.same_ids == g.tracks_b && g.tracks_b == 1, "{g:?}");
    assert_eq!((g.max_box_diff_outside, g.max_box_diff_at_seams), (0.0, 0.0), "{g:?}");
    let text = |p: PathBuf| std::fs::read_to_string(p).unwrap();
    assert_eq!(text(merged.join("tracks.txt")), text(single.join("tracks.txt")));
    assert_eq!(text(merged.join("metrics.json")), text(single.join("metrics.json")));

    // Each shard records where it lies and is numbered in the whole clip's frames.
    let shard1 = local.join("shard1");
    let r1 = RunRecord::read(&shard1.join("run.json")).unwrap();
    let rec = r1.shard.clone().unwrap();
    assert_eq!((rec.index, rec.count, rec.total, rec.overlap), (1, 3, 60, 10));
    assert_eq!((rec.own, rec.read), ([20, 40], [10, 50]));
    assert!(r1.finished);
    assert_eq!(r1.frames_done, Some(40));
    let rows = shimmer::io::mot::read_mot(&shard1.join("tracks.txt")).unwrap().rows;
    assert!(
        !rows.is_empty() && rows.iter().all(|r| (10..49).contains(&r.frame)),
        "{rows:?}"
    );
    // Its scores are of its own frames, in metrics.json.
    assert!(shard1.join("metrics.json").is_file());
    for f in [
        "tracks.txt",
        "tracks.json",
        "detections.txt",
        "run.json",
        "metrics.json",
        "report.html",
    ] {
        assert!(merged.join(f).is_file(), "{f} missing");
    }
    let record = RunRecord::read(&merged.join("run.json")).unwrap();
    assert!(record.finished && record.results["compare"]["same_tracks"] == true);
    // The object crosses both seams: one track, joined at each.
    let seams = record.results["seams"].as_array().unwrap();
    assert!(seams.iter().all(|s| s["joined"] == 1), "{seams:?}");

    // The default pipeline has two stages over the whole clip: the outlier test (a z-score
    // over every field) and the decomposition (its volume normalised by its own range, the 3-D
    // transform periodic in time), so each shard's cartoon differs a little from the single
    // run's everywhere, and a thresholded region's edge moves by a pixel or, where a region
    // splits, by up to half the object. Measured here: the same track and id, boxes within 7 px
    // (of a 14 px object) away from the seams and 3 px at them (docs/cluster.md). The bound is
    // half the object's 14 px: a box that moved more would be another object.
    let default = dir.path().join("default");
    std::fs::create_dir_all(&default).unwrap();
    let (single, merged, g) = single_and_merged(&default, &frames, &[], &gt);
    assert!(g.same_tracks() && g.same_ids == 1, "{g:?}");
    assert!(g.max_box_diff_at_seams <= 7.0 && g.max_box_diff_outside <= 7.0, "{g:?}");
    // The scores: F1 within 0.05 of the single run's (measured: 0.966 merged, 0.983 single).
    let f1 = |p: &Path| {
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
        v["paper"]["rates"]["f1"].as_f64().unwrap()
    };
    let (fm, fs) = (f1(&merged.join("metrics.json")), f1(&single.join("metrics.json")));
    assert!((fm - fs).abs() <= 0.05, "merged F1 {fm}, single {fs}");
}

#[test]
fn a_finished_shard_skips_its_work_and_an_unfinished_one_redoes_it() {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate(&dir.path().join("sim"));
    let frames = sim.join("frames");
    let out = dir.path().join("shard");
    detect_shard(&frames, &out, "0/2", "6", &[]);
    let first = RunRecord::read(&out.join("run.json")).unwrap();
    let tracks_before = std::fs::read(out.join("tracks.txt")).unwrap();
    // The same shard again: nothing is redone (run.json is the first run's, byte for byte).
    let said = detect_shard(&frames, &out, "0/2", "6", &[]);
    assert!(said.contains("nothing to do"), "{said}");
    assert_eq!(RunRecord::read(&out.join("run.json")).unwrap(), first);
    // A run killed before its last write (run.json not marked finished) is redone.
    let text = std::fs::read_to_string(out.join("run.json")).unwrap();
    std::fs::write(
        out.join("run.json"),
        text.replace("\"finished\": true", "\"finished\": false"),
    )
    .unwrap();
    let said = detect_shard(&frames, &out, "0/2", "6", &[]);
    assert!(!said.contains("nothing to do"), "{said}");
    let redone = RunRecord::read(&out.join("run.json")).unwrap();
    assert!(redone.finished && redone.started_unix > first.started_unix);
    // The same input and parameters give the same tracks.
    assert_eq!(std::fs::read(out.join("tracks.txt")).unwrap(), tracks_before);
    // Another overlap, other parameters or another read of the input is other work.
    for extra in [
        &["--shard-overlap", "7"][..],
        &["--transform", "none"][..],
        &["--scale", "0.5"][..],
    ] {
        let mut args = vec![
            "detect",
            s(&frames),
            "--out",
            s(&out),
            "--shard",
            "0/2",
            "--no-report",
            "-q",
        ];
        if extra[0] != "--shard-overlap" {
            args.extend_from_slice(&["--shard-overlap", "6"]);
        }
        args.extend_from_slice(extra);
        let said = ok(&shimmer(&args));
        assert!(!said.contains("nothing to do"), "{extra:?}: {said}");
    }
}

#[test]
fn bad_shards_and_bad_sets_of_shards_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate(&dir.path().join("sim"));
    let frames = sim.join("frames");
    let out = dir.path().join("x");
    // A shard index past N, or no I/N at all: clap's usage error (exit 2).
    for bad in ["3/3", "1", "a/b"] {
        let o = shimmer(&["detect", s(&frames), "--out", s(&out), "--shard", bad]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        assert!(String::from_utf8_lossy(&o.stderr).contains("--shard"), "{bad}");
    }
    // --frames, --masks and --save-stages do not go with --shard; --shard-overlap needs it.
    for extra in [&["--frames", "0:10"][..], &["--masks"][..], &["--save-stages"][..]] {
        let mut args = vec!["detect", s(&frames), "--out", s(&out), "--shard", "0/2"];
        args.extend_from_slice(extra);
        assert_eq!(shimmer(&args).status.code(), Some(2), "{extra:?}");
    }
    let o = shimmer(&["detect", s(&frames), "--out", s(&out), "--shard-overlap", "4"]);
    assert_eq!(o.status.code(), Some(2));
    // More shards than frames, or no overlap: one line naming the input.
    let o = shimmer(&["detect", s(&frames), "--out", s(&out), "--shard", "0/61"]);
    assert_bad_input(&o, &["frames", "60 frame(s), --shard 0/61: 61 shard(s) of 60"]);
    let o = shimmer(&[
        "detect",
        s(&frames),
        "--out",
        s(&out),
        "--shard",
        "0/2",
        "--shard-overlap",
        "0",
    ]);
    assert_bad_input(&o, &["frames", "overlap 0"]);
    assert!(!out.exists(), "nothing is written for bad input");

    let a = dir.path().join("a");
    let b = dir.path().join("b");
    detect_shard(&frames, &a, "0/3", "4", &[]);
    detect_shard(&frames, &b, "2/3", "4", &[]);
    let m = dir.path().join("m");
    // A missing shard.
    assert_bad_input(
        &shimmer(&["merge", s(&a), s(&b), "--out", s(&m), "-q"]),
        &["shard(s) [1] of 3 are missing"],
    );
    // The same shard twice.
    assert_bad_input(
        &shimmer(&["merge", s(&a), s(&a), "--out", s(&m), "-q"]),
        &["shard 0 of 3 is given twice"],
    );
    // A shard of other parameters.
    let c = dir.path().join("c");
    detect_shard(&frames, &c, "1/3", "4", &["--transform", "none"]);
    assert_bad_input(
        &shimmer(&["merge", s(&a), s(&c), s(&b), "--out", s(&m), "-q"]),
        &["the parameters differ"],
    );
    // An unfinished shard.
    let text = std::fs::read_to_string(c.join("run.json")).unwrap();
    std::fs::write(
        c.join("run.json"),
        text.replace("\"finished\": true", "\"finished\": false"),
    )
    .unwrap();
    assert_bad_input(
        &shimmer(&["merge", s(&a), s(&c), s(&b), "--out", s(&m), "-q"]),
        &["has not finished"],
    );
    // A run that is not a shard, and a folder that is not a run.
    let single = dir.path().join("single");
    ok(&shimmer(&[
        "detect",
        s(&frames),
        "--out",
        s(&single),
        "--no-report",
        "--transform",
        "none",
        "-q",
    ]));
    assert_bad_input(
        &shimmer(&["merge", s(&single), "--out", s(&m), "-q"]),
        &["records no shard"],
    );
    assert_bad_input(
        &shimmer(&["merge", s(&sim.join("truth")), "--out", s(&m), "-q"]),
        &["no run.json"],
    );
}

#[test]
fn a_sharded_batch_merges_into_the_eval_tables() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = dir.path().join("m.toml");
    let case = |name: &str, seed: u32| {
        format!(
            "[[case]]\nname = \"{name}\"\nsplit = \"heldout\"\nkind = \"objects\"\n\
             simulate = {{ preset = \"tiny\", seed = {seed}, frames = 12 }}\n"
        )
    };
    std::fs::write(&manifest, [case("a", 1), case("b", 2), case("c", 3)].concat()).unwrap();
    let shard = |i: usize| dir.path().join(format!("b{i}"));
    // Given out of order; 3 cases in 2 shares: 0..1 and 1..3.
    for i in [1, 0] {
        let out = ok(&shimmer(&[
            "batch",
            s(&manifest),
            "--shard",
            &format!("{i}/2"),
            "--out",
            s(&shard(i)),
            "-q",
        ]));
        assert!(out.contains(&format!("shard {i}/2")), "{out}");
    }
    assert!(shard(0).join("cases/a/metrics.json").is_file());
    assert!(shard(1).join("cases/b/metrics.json").is_file() && shard(1).join("cases/c/metrics.json").is_file());
    assert!(!shard(0).join("cases/b").exists());
    // Resubmitted, a finished case is skipped (its run.json is not rewritten).
    let before = std::fs::read(shard(1).join("cases/c/run.json")).unwrap();
    let o = shimmer(&["batch", s(&manifest), "--shard", "1/2", "--out", s(&shard(1))]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("c: finished before, skipped"));
    assert_eq!(std::fs::read(shard(1).join("cases/c/run.json")).unwrap(), before);

    let merged = dir.path().join("merged");
    let out = ok(&shimmer(&[
        "merge",
        s(&shard(1)),
        s(&shard(0)),
        "--out",
        s(&merged),
        "-q",
    ]));
    for f in [
        "eval.md",
        "eval.json",
        "eval.html",
        "cases/a/tracks.png",
        "cases/c/metrics.json",
    ] {
        assert!(merged.join(f).is_file(), "{f} missing");
    }
    // Every case once, in the manifest's order, and the same scores as `shimmer eval` gives.
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(merged.join("eval.json")).unwrap()).unwrap();
    let names: Vec<&str> = eval["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["a", "b", "c"]);
    assert!(out.contains("| a ") || out.contains("a |"), "{out}");
    let whole = dir.path().join("whole");
    ok(&shimmer(&["eval", s(&manifest), "--out", s(&whole), "-q"]));
    let direct: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(whole.join("eval.json")).unwrap()).unwrap();
    for (x, y) in eval["cases"]
        .as_array()
        .unwrap()
        .iter()
        .zip(direct["cases"].as_array().unwrap())
    {
        // The same pipeline on the same simulated frames: the same scores, exactly.
        assert_eq!(x["scores"], y["scores"], "{}", x["name"]);
    }
    assert_eq!(eval["splits"], direct["splits"]);
    // A share of more shards than cases is refused.
    assert_bad_input(
        &shimmer(&[
            "batch",
            s(&manifest),
            "--shard",
            "0/4",
            "--out",
            s(&dir.path().join("z")),
            "-q",
        ]),
        &["m.toml: 3 case(s), --shard 0/4: 4 shard(s) of 3"],
    );
}
