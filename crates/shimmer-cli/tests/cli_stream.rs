//! `shimmer detect` on a stream of windows (issue 15): the growing files are valid
//! MOTChallenge at every flush, the JSON-lines feed agrees with them, `run.json` says how far
//! the run got and whether it finished, and Ctrl+C leaves complete files for the frames done.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use shimmer::io::mot::{parse_mot, read_mot};

fn shimmer() -> Command {
    Command::new(env!("CARGO_BIN_EXE_shimmer"))
}

/// A simulated `tiny` scene of `frames` frames in `dir` (frames/, gt.txt).
fn simulate(dir: &Path, frames: usize) {
    let out = shimmer()
        .args([
            "simulate",
            "scene",
            "--preset",
            "tiny",
            "--frames",
            &frames.to_string(),
            "-q",
            "--out",
        ])
        .arg(dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

fn run_json(dir: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("run.json")).ok()?;
    Some(serde_json::from_str(&text).expect("run.json is written atomically: always whole"))
}

#[test]
fn a_windowed_run_feeds_jsonl_and_its_files_agree() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    simulate(&sim, 30);
    let run = dir.path().join("run");
    let feed = dir.path().join("feed.jsonl");
    let out = shimmer()
        .arg("detect")
        .arg(sim.join("frames"))
        .args(["--window", "8", "--overlap", "2", "--no-report", "-q", "--out"])
        .arg(&run)
        .arg("--jsonl")
        .arg(&feed)
        .arg("--truth")
        .arg(sim.join("gt.txt"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // Scored over every field although no stage volume was kept (--no-report): the tiny
    // scene's one object is found (F1 well above 0.5; measured 0.86 on this clip).
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(metrics["mot"]["num_frames"], 29);
    assert!(
        metrics["paper"]["rates"]["f1"].as_f64().unwrap() > 0.5,
        "{}",
        metrics["paper"]["rates"]
    );
    let record = run_json(&run).unwrap();
    assert_eq!(record["finished"], true);
    assert_eq!(record["frames_done"], 30);
    assert_eq!(record["parameters"]["stream"]["window"], 8);
    // Latency, over the fields made final before the input ended (windows at 0, 6, 12, 18 of
    // 29 fields; the last window's are flushed by the end): a field waits at most for the
    // rest of its window (W = 8 fields) and the flow batch (one pair per thread, and this
    // machine has at most a few dozen), so a bound of 8 + 64 frames cannot fail by threads,
    // while a field reported before its frame arrived (a wrong frame index) or never
    // (none measured) fails it.
    let lat = &record["results"]["latency"];
    let n = lat["fields"].as_u64().expect("latency measured");
    assert!((12..29).contains(&n), "{lat}");
    let max = lat["frames"]["max"].as_u64().unwrap();
    assert!((2..=8 + 64).contains(&max), "{lat}");
    let (mean_s, max_s) = (
        lat["seconds"]["mean"].as_f64().unwrap(),
        lat["seconds"]["max"].as_f64().unwrap(),
    );
    assert!(mean_s > 0.0 && mean_s <= max_s, "{lat}");

    // One line per field (frames 1 … 29, each once and in order), then late lines.
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&feed)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let frames: Vec<u64> = lines
        .iter()
        .filter(|l| l.get("late").is_none())
        .map(|l| l["frame"].as_u64().unwrap())
        .collect();
    assert_eq!(frames, (1..=29).collect::<Vec<_>>());
    // The feed's track states are the rows of tracks.txt, and its detections those of
    // detections.txt.
    let mut fed: Vec<(u64, i64)> = lines
        .iter()
        .flat_map(|l| {
            let f = l["frame"].as_u64().unwrap();
            l["tracks"]
                .as_array()
                .unwrap()
                .iter()
                .map(move |t| (f, t["id"].as_i64().unwrap()))
        })
        .collect();
    fed.sort();
    let tracks = read_mot(&run.join("tracks.txt")).unwrap();
    let mut rows: Vec<(u64, i64)> = tracks.rows.iter().map(|r| (r.frame as u64 + 1, r.id)).collect();
    rows.sort();
    assert_eq!(fed, rows);
    assert!(!rows.is_empty(), "the object is tracked");
    let fed_dets: usize = lines
        .iter()
        .filter_map(|l| l.get("detections"))
        .map(|d| d.as_array().unwrap().len())
        .sum();
    assert_eq!(fed_dets, read_mot(&run.join("detections.txt")).unwrap().rows.len());
}

#[test]
fn the_realtime_preset_feeds_json_only_on_stdout_a_few_fields_behind() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    simulate(&sim, 40);
    let run = dir.path().join("run");
    let out = shimmer()
        .arg("detect")
        .arg(sim.join("frames"))
        .args(["--preset", "realtime", "--no-report", "-q", "--jsonl", "-", "--out"])
        .arg(&run)
        .arg("--truth")
        .arg(sim.join("gt.txt"))
        .env("RAYON_NUM_THREADS", "2")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // Standard output carries the feed alone: every line is JSON (the summary goes to
    // standard error), one per field in order.
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let frames: Vec<u64> = lines
        .iter()
        .filter(|l| l.get("late").is_none())
        .map(|l| l["frame"].as_u64().unwrap())
        .collect();
    assert_eq!(frames, (1..=39).collect::<Vec<_>>());
    assert!(String::from_utf8_lossy(&out.stderr).contains("results in"));
    // No windows: a field is final once its flow batch (one pair per thread, 2 threads here)
    // is solved and the detector's integration (5 fields: 2 ahead) has arrived; the
    // windowed default would wait up to 64 fields. So the largest latency is at least the
    // integration's 2 frames and at most 2 + the flow batch (2) + 1.
    let record = run_json(&run).unwrap();
    assert_eq!(record["parameters"]["decompose"]["transform"], "causal");
    let lat = &record["results"]["latency"];
    let max = lat["frames"]["max"].as_u64().expect("latency measured");
    assert!((2..=2 + 2 + 1).contains(&max), "{lat}");
    // The tiny scene's object is found by the preset too (F1 well above 0.5).
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("metrics.json")).unwrap()).unwrap();
    let f1 = metrics["paper"]["rates"]["f1"].as_f64().unwrap();
    assert!(f1 > 0.5, "F1 {f1}");
}

#[test]
fn growing_files_parse_at_every_look_and_ctrl_c_leaves_complete_files() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    simulate(&sim, 90);
    let run = dir.path().join("run");
    let mut child = shimmer()
        .arg("detect")
        .arg(sim.join("frames"))
        .args(["--window", "8", "--overlap", "2", "--no-report", "-q", "--out"])
        .arg(&run)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Look at the growing files while the run goes; stop it once a few windows are done.
    let start = Instant::now();
    let mut looks = 0;
    let mut done_when_stopped = None;
    while start.elapsed() < Duration::from_secs(300) {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("finished before it was stopped: {status}");
        }
        for name in ["tracks.txt", "detections.txt"] {
            if let Ok(text) = std::fs::read_to_string(run.join(name)) {
                // Whole lines only: every flush ends a line.
                assert!(text.is_empty() || text.ends_with('\n'), "{name}: torn line");
                parse_mot(&run.join(name), &text).unwrap_or_else(|e| panic!("{name} at a flush: {e}"));
                looks += 1;
            }
        }
        if let Some(r) = run_json(&run) {
            assert_eq!(r["finished"], false, "finished while it is running");
            let done = r["frames_done"].as_u64().unwrap();
            if done >= 20 {
                done_when_stopped = Some(done);
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let done = done_when_stopped.expect("the run reported its progress in run.json");
    // Ctrl+C.
    let pid = child.id().to_string();
    assert!(Command::new("kill").args(["-INT", &pid]).status().unwrap().success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("stopped by Ctrl+C"), "{err}");
    assert!(looks > 0);
    let r = run_json(&run).unwrap();
    assert_eq!(r["finished"], false);
    let stopped = r["results"]["stopped_at_frame"].as_u64().unwrap();
    assert!(
        stopped >= done && stopped < 90,
        "stopped at {stopped}, {done} done before"
    );
    // Complete files for the frames read: every field before the last frame read is scored.
    let dets = read_mot(&run.join("detections.txt")).unwrap();
    let tracks = read_mot(&run.join("tracks.txt")).unwrap();
    assert!(dets.rows.iter().all(|r| (r.frame as u64) < stopped));
    assert!(tracks.rows.iter().all(|r| (r.frame as u64) < stopped));
    assert!(run.join("tracks.json").is_file());
    // Sorted by frame, then id, in their final form.
    let keys: Vec<_> = tracks.rows.iter().map(|r| (r.frame, r.id)).collect();
    assert!(keys.windows(2).all(|w| w[0] <= w[1]));
}

#[test]
fn standard_input_gives_the_tracks_of_the_file() {
    if Command::new("ffmpeg").arg("-version").output().is_err() {
        eprintln!("skipped: ffmpeg is not installed (CI installs it)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    simulate(&sim, 24);
    let detect = |out: &str, extra: &[&str], stdin: Stdio| {
        let o = shimmer()
            .arg("detect")
            .args(extra)
            .args(["--no-report", "-q", "--out"])
            .arg(dir.path().join(out))
            .stdin(stdin)
            .output()
            .unwrap();
        assert!(o.status.success(), "{out}: {}", String::from_utf8_lossy(&o.stderr));
        (
            std::fs::read_to_string(dir.path().join(out).join("tracks.txt")).unwrap(),
            std::fs::read_to_string(dir.path().join(out).join("detections.txt")).unwrap(),
        )
    };
    let file = detect("file", &[sim.join("frames").to_str().unwrap()], Stdio::null());
    assert!(!file.0.is_empty());
    // YUV4MPEG2 from ffmpeg (8-bit grey frames pass exactly).
    let mut y4m = Command::new("ffmpeg")
        .args(["-loglevel", "error", "-i"])
        .arg(sim.join("frames/%06d.png"))
        .args(["-f", "yuv4mpegpipe", "-pix_fmt", "gray", "-strict", "-1", "-"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let piped = Stdio::from(y4m.stdout.take().unwrap());
    assert_eq!(detect("y4m", &["-"], piped), file);
    assert!(y4m.wait().unwrap().success());
    // Any format ffmpeg reads from a pipe, with --input-format: here the PNG files themselves.
    let mut pngs: Vec<_> = std::fs::read_dir(sim.join("frames"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    pngs.sort();
    let mut cat = Command::new("cat").args(&pngs).stdout(Stdio::piped()).spawn().unwrap();
    let piped = Stdio::from(cat.stdout.take().unwrap());
    assert_eq!(detect("png", &["-", "--input-format", "image2pipe"], piped), file);
    assert!(cat.wait().unwrap().success());
    // Something else on the pipe: one line naming standard input, exit 2.
    let mut echo = Command::new("echo")
        .arg("hello")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let o = shimmer()
        .args(["detect", "-", "-q", "--out"])
        .arg(dir.path().join("bad"))
        .stdin(Stdio::from(echo.stdout.take().unwrap()))
        .output()
        .unwrap();
    echo.wait().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("<stdin>") && err.contains("not a YUV4MPEG2 stream"),
        "{err}"
    );
}
