//! `shimmer detect`, `compare`, `report` and `demo` as a user runs them.

use std::path::Path;
use std::process::{Command, Output};

fn shimmer(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_shimmer")).args(args).output().unwrap()
}

fn assert_bad_input(out: &Output, what: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line expected: {err}");
    for w in what {
        assert!(err.contains(w), "{err} lacks {w}");
    }
}

fn simulate_tiny(dir: &Path) {
    let out = shimmer(&[
        "simulate",
        "scene",
        "--preset",
        "tiny",
        "--out",
        dir.to_str().unwrap(),
        "-q",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn detect_writes_tracks_report_and_scores() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    simulate_tiny(&sim);
    let run = dir.path().join("run");
    let frames = sim.join("frames");
    let gt = sim.join("gt.txt");
    let out = shimmer(&[
        "detect",
        frames.to_str().unwrap(),
        "--truth",
        gt.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
        "--save-stages",
        "-q",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in [
        "tracks.txt",
        "detections.txt",
        "tracks.json",
        "run.json",
        "metrics.json",
        "report.html",
        "annotated.gif",
    ] {
        assert!(run.join(f).is_file(), "{f} missing");
    }
    // 24 frames give 23 flow fields per stage.
    for s in ["flow", "camera", "compensated", "cartoon", "texture"] {
        assert_eq!(
            std::fs::read_dir(run.join("stages").join(s)).unwrap().count(),
            23,
            "{s}"
        );
    }
    let tracks = shimmer::io::mot::read_mot(&run.join("tracks.txt")).unwrap();
    assert!(tracks.rows.iter().all(|r| r.frame < 23 && r.id >= 1));
    let record = shimmer::io::run_record::RunRecord::read(&run.join("run.json")).unwrap();
    for stage in ["read", "flow", "camera", "outliers", "decompose", "detect", "track"] {
        assert!(record.stages.iter().any(|s| s.stage == stage), "no time for {stage}");
    }
    assert_eq!(record.inputs[0].files, 24);
    let html = std::fs::read_to_string(run.join("report.html")).unwrap();
    assert!(html.contains("id=\"metrics\"") && html.contains("figures/threshold.png"));
    // Every image the report names exists beside it.
    for part in html.split("src=\"").skip(1) {
        let path = &part[..part.find('"').unwrap()];
        assert!(run.join(path).is_file(), "report names missing {path}");
    }
    // The report can be rebuilt from the folder alone.
    std::fs::remove_file(run.join("report.html")).unwrap();
    let out = shimmer(&["report", run.to_str().unwrap(), "-q"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(std::fs::read_to_string(run.join("report.html"))
        .unwrap()
        .contains("id=\"metrics\""));
}

#[test]
fn print_config_round_trips_and_unknown_keys_are_named() {
    let out = shimmer(&["detect", "--print-config"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let cfg: shimmer::pipeline::PipelineConfig = toml::from_str(&text).unwrap();
    assert_eq!(cfg, shimmer::pipeline::PipelineConfig::default());

    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    simulate_tiny(&sim);
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[detect]\nk = 5.0\nwindoww = 3\n").unwrap();
    let frames = sim.join("frames");
    let out = shimmer(&[
        "detect",
        frames.to_str().unwrap(),
        "--out",
        dir.path().join("r").to_str().unwrap(),
        "--config",
        bad.to_str().unwrap(),
    ]);
    assert_bad_input(&out, &["bad.toml", "windoww"]);
}

#[test]
fn the_realtime_preset_is_a_flag_and_a_config_key_that_other_keys_override() {
    use shimmer::pipeline::{PipelineConfig, TransformChoice};
    let printed = |args: &[&str]| -> PipelineConfig {
        let out = shimmer(&[&["detect", "--print-config"], args].concat());
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        toml::from_str(&String::from_utf8(out.stdout).unwrap()).unwrap()
    };
    assert_eq!(printed(&["--preset", "realtime"]), PipelineConfig::realtime());
    assert_eq!(printed(&["--preset", "default"]), PipelineConfig::default());
    let dir = tempfile::tempdir().unwrap();
    // The file's keys override the preset's, the rest of each section stays the preset's.
    let cfg = dir.path().join("rt.toml");
    std::fs::write(
        &cfg,
        "preset = \"realtime\"\n[detect]\nk = 4.0\n[decompose.causal]\nhistory = 4\n",
    )
    .unwrap();
    let got = printed(&["--config", cfg.to_str().unwrap()]);
    let mut want = PipelineConfig::realtime();
    want.detect.k = 4.0;
    want.decompose.causal.history = 4;
    assert_eq!(got, want);
    // `--preset` overrides the file's preset, flags override both.
    let got = printed(&[
        "--config",
        cfg.to_str().unwrap(),
        "--preset",
        "default",
        "--transform",
        "causal",
    ]);
    let mut want = PipelineConfig::default();
    want.detect.k = 4.0;
    want.decompose.causal.history = 4;
    want.decompose.transform = TransformChoice::Causal;
    assert_eq!(got, want);
    // A bad preset name or a bad key under a preset is bad input naming the file; a value
    // out of range is named as a configuration error (as every other).
    let sim = dir.path().join("sim");
    simulate_tiny(&sim);
    let frames = sim.join("frames");
    for (name, text, what) in [
        ("p1.toml", "preset = \"fastest\"\n", ["p1.toml", "fastest"]),
        (
            "p2.toml",
            "preset = \"realtime\"\n[decompose.causal]\nhistory = 6\n",
            ["configuration", "history = 6"],
        ),
        (
            "p3.toml",
            "preset = \"realtime\"\n[detect]\nkk = 1\n",
            ["p3.toml", "kk"],
        ),
    ] {
        let bad = dir.path().join(name);
        std::fs::write(&bad, text).unwrap();
        let out = shimmer(&[
            "detect",
            frames.to_str().unwrap(),
            "--out",
            dir.path().join("r").to_str().unwrap(),
            "--config",
            bad.to_str().unwrap(),
        ]);
        assert_bad_input(&out, &what);
    }
    // The preset runs end to end and writes what the default writes.
    let run = dir.path().join("run");
    let out = shimmer(&[
        "detect",
        frames.to_str().unwrap(),
        "--preset",
        "realtime",
        "--truth",
        sim.join("gt.txt").to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
        "-q",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in [
        "tracks.txt",
        "detections.txt",
        "run.json",
        "metrics.json",
        "report.html",
    ] {
        assert!(run.join(f).is_file(), "{f} missing");
    }
}

#[test]
fn partial_configs_and_short_clips_work() {
    // A config file that sets a few keys of a section keeps the defaults of the rest, and a
    // clip of 8 frames (7 fields, too short for 3-scale 3-D curvelets) runs with the default
    // decomposition (2 scales, then per-field curvelets below 6 fields; docs/choices.md).
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    simulate_tiny(&sim);
    let cfg = dir.path().join("partial.toml");
    std::fs::write(
        &cfg,
        "[camera.smoothing]\ntruncate = 2.5\n\n[decompose.curvelet3d]\nnbdstz_coarse = 8\n",
    )
    .unwrap();
    let frames = sim.join("frames");
    for (range, name) in [("0:8", "r8"), ("0:5", "r5")] {
        let run = dir.path().join(name);
        let out = shimmer(&[
            "detect",
            frames.to_str().unwrap(),
            "--frames",
            range,
            "--out",
            run.to_str().unwrap(),
            "--config",
            cfg.to_str().unwrap(),
            "-q",
        ]);
        assert!(
            out.status.success(),
            "{range}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(run.join("tracks.txt").is_file());
    }
}

#[test]
fn detect_bad_inputs_exit_2_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    simulate_tiny(&sim);
    let frames = sim.join("frames");
    let run = dir.path().join("run");
    // Fewer than 3 frames.
    let out = shimmer(&[
        "detect",
        frames.to_str().unwrap(),
        "--frames",
        "0:2",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert_bad_input(&out, &["2 frame(s) selected", "at least 3"]);
    // A truth file naming frames past the input.
    let gt = dir.path().join("gt.txt");
    std::fs::write(&gt, "1,1,10,10,5,5,1,-1,-1,-1\n40,1,10,10,5,5,1,-1,-1,-1\n").unwrap();
    let out = shimmer(&[
        "detect",
        frames.to_str().unwrap(),
        "--truth",
        gt.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]);
    assert_bad_input(&out, &["gt.txt", "frame 40", "24 frame(s)"]);
    // Writing into the input folder is refused.
    let out = shimmer(&[
        "detect",
        frames.to_str().unwrap(),
        "--out",
        frames.join("x").to_str().unwrap(),
    ]);
    assert_bad_input(&out, &["refusing to write into the input folder"]);
    // A transform that cannot plan for the clip's shape (6 frames: 5 fields, too few for a
    // db6 level in time) is refused before any frame is read, naming the input.
    let out = shimmer(&[
        "detect",
        frames.to_str().unwrap(),
        "--frames",
        "0:6",
        "--transform",
        "wavelet3d",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert_bad_input(&out, &["frames", "decomposition", "time axis has 5 samples"]);
    assert!(!run.exists(), "nothing may be written for bad input");
}

#[test]
fn a_run_that_would_not_fit_in_memory_is_refused_before_the_work() {
    use shimmer::pipeline::{Pipeline, PipelineConfig};
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    simulate_tiny(&sim);
    let frames = sim.join("frames");
    let n = std::fs::read_dir(&frames).unwrap().count();
    let first = image::open(frames.join("000001.png")).unwrap();
    let dim = (first.height() as usize, first.width() as usize);
    // The estimates of the whole clip in one window and of windows of 8 fields; a limit
    // between them refuses the first and lets the second run (the way out the message gives).
    let estimate = |window: usize| {
        let mut cfg = PipelineConfig::default();
        (cfg.stream.window, cfg.stream.overlap) = (window, 2);
        Pipeline::new(cfg).unwrap().memory_estimate(Some(n), dim).unwrap()
    };
    let (whole, windowed) = (estimate(0), estimate(8));
    assert!(windowed < whole, "{windowed} {whole}");
    let limit = ((whole + windowed) / 2).to_string();
    let run = |extra: &[&str], out: &str| {
        Command::new(env!("CARGO_BIN_EXE_shimmer"))
            .args(["detect", frames.to_str().unwrap(), "--no-report", "-q", "--out"])
            .arg(dir.path().join(out))
            .args(extra)
            .env("SHIMMER_MEMORY_LIMIT", &limit)
            .output()
            .unwrap()
    };
    let refused = run(&["--window", "0"], "whole");
    assert_bad_input(
        &refused,
        &[
            "frames",
            "whole clip",
            "GiB",
            "--window",
            "--scale",
            "--no-memory-check",
        ],
    );
    assert!(!dir.path().join("whole").exists(), "refused before anything is written");
    // The ways out: smaller windows, or the check off.
    for (extra, out) in [
        (&["--window", "8", "--overlap", "2"][..], "windowed"),
        (&["--window", "0", "--no-memory-check"][..], "forced"),
    ] {
        let o = run(extra, out);
        assert!(o.status.success(), "{extra:?}: {}", String::from_utf8_lossy(&o.stderr));
        assert!(dir.path().join(out).join("tracks.txt").is_file());
    }
    // A limit that is not a size is named.
    let bad = Command::new(env!("CARGO_BIN_EXE_shimmer"))
        .args(["detect", frames.to_str().unwrap(), "-q", "--out"])
        .arg(dir.path().join("bad"))
        .env("SHIMMER_MEMORY_LIMIT", "lots")
        .output()
        .unwrap();
    assert_bad_input(&bad, &["SHIMMER_MEMORY_LIMIT", "lots"]);
}
