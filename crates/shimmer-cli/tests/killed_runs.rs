//! Killed runs: `shimmer detect` on a small simulated clip, killed with SIGKILL at several
//! moments of a run (early, mid-run, and while it writes its results, figures and report),
//! must leave only whole files: every output is written to a
//! temporary file and renamed, so a file is either absent or complete (a stray hidden
//! `.*.tmp-shimmer*` file may stay, as `io::atomic` documents; the video's is
//! `.PID.tmp-shimmer.mp4`).
//!
//! What tells a finished run from an unfinished one: `run.json` says `"finished": true` in
//! its last write, after every other output. And a killed streamed run continues with
//! `detect --resume` from its last checkpoint, to the tracks of a run never killed.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn shimmer() -> Command {
    Command::new(env!("CARGO_BIN_EXE_shimmer"))
}

/// Whether a file is whole, by reading it as its kind of file.
fn whole(p: &Path) -> Result<(), String> {
    let bytes = std::fs::read(p).map_err(|e| e.to_string())?;
    match p.extension().and_then(|e| e.to_str()).unwrap_or("") {
        "png" | "gif" => image::load_from_memory(&bytes).map(drop).map_err(|e| e.to_string()),
        "txt" => shimmer::io::mot::read_mot(p).map(drop).map_err(|e| e.to_string()),
        "flo" => shimmer::io::flo::read_flo(p).map(drop).map_err(|e| e.to_string()),
        "json" => serde_json::from_slice::<serde_json::Value>(&bytes)
            .map(drop)
            .map_err(|e| e.to_string()),
        // The checkpoint (written atomically, with a SHA-256 of its bytes) and the journal of
        // results (appended in whole records, as tracks.txt in whole lines).
        "bin" => shimmer::pipeline::StreamCheckpoint::from_bytes(bytes)
            .map(drop)
            .map_err(|e| e.to_string()),
        "log" => match shimmer::pipeline::StreamUpdate::read_records(&bytes) {
            Ok((_, n)) if n == bytes.len() => Ok(()),
            Ok((_, n)) => Err(format!("{} byte(s) after the last whole record", bytes.len() - n)),
            Err(e) => Err(e.to_string()),
        },
        "html" | "svg" => {
            let end = if p.extension().unwrap() == "html" {
                "</html>"
            } else {
                "</svg>"
            };
            let text = String::from_utf8_lossy(&bytes);
            text.trim_end()
                .ends_with(end)
                .then_some(())
                .ok_or_else(|| format!("does not end in {end}"))
        }
        // The annotated video (written only where ffmpeg is installed): whole when ffprobe
        // reads its duration.
        "mp4" => {
            let out = Command::new("ffprobe")
                .args(["-v", "error", "-show_entries", "format=duration", "-of", "csv=p=0"])
                .arg(p)
                .output()
                .map_err(|e| format!("ffprobe: {e}"))?;
            out.status
                .success()
                .then_some(())
                .ok_or_else(|| String::from_utf8_lossy(&out.stderr).trim().to_string())
        }
        other => Err(format!("unexpected kind of output .{other}")),
    }
}

/// Checks every file of a run folder; returns the names of those present at its top.
fn check_folder(dir: &Path) -> Vec<String> {
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            if p.is_dir() {
                todo.push(p);
            } else if !(name.starts_with('.') && name.contains(".tmp-shimmer")) {
                whole(&p).unwrap_or_else(|e| panic!("torn file {}: {e}", p.display()));
            }
        }
    }
    let mut top: Vec<String> = std::fs::read_dir(dir)
        .map(|r| {
            r.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    top.sort();
    top
}

#[test]
fn a_killed_detect_leaves_only_whole_files_and_run_json_only_after_the_results() {
    let tmp = tempfile::tempdir().unwrap();
    let clip = tmp.path().join("clip");
    let sim = shimmer()
        .args(["simulate", "scene", "--preset", "tiny", "-q", "--out"])
        .arg(&clip)
        .output()
        .unwrap();
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    let frames = clip.join("frames");
    let detect = |out: &Path| {
        let mut c = shimmer();
        c.arg("detect").arg(&frames).arg("--out").arg(out).arg("-q");
        c.stdout(Stdio::null()).stderr(Stdio::null());
        c
    };

    let full = tmp.path().join("full");
    let start = Instant::now();
    assert!(detect(&full).status().unwrap().success());
    let t = start.elapsed();
    let finished = check_folder(&full);
    for name in ["run.json", "report.html", "tracks.txt", "detections.txt"] {
        assert!(finished.contains(&name.to_string()), "{name} in {finished:?}");
    }

    // Kill points: by time (early: reading and flow; mid-run: the decomposition), and by
    // what has appeared in the folder, polled every millisecond (the writes come in the
    // last tenth of a second: the first result file, the first figure, run.json before the
    // report).
    let has_file = |dir: &Path, name: &str| dir.join(name).is_file();
    let any_figure = |dir: &Path| std::fs::read_dir(dir.join("figures")).is_ok_and(|mut r| r.next().is_some());
    type When<'a> = Box<dyn Fn(&Path, Duration) -> bool + 'a>;
    let points: Vec<(&str, When)> = vec![
        (
            "at 5 % of the time",
            Box::new(|_: &Path, e: Duration| e >= t.mul_f64(0.05)),
        ),
        (
            "at 50 % of the time",
            Box::new(|_: &Path, e: Duration| e >= t.mul_f64(0.5)),
        ),
        (
            "once tracks.txt is there",
            Box::new(|d: &Path, _| has_file(d, "tracks.txt")),
        ),
        ("once a figure is there", Box::new(|d: &Path, _| any_figure(d))),
        (
            "once run.json is there",
            Box::new(|d: &Path, _| has_file(d, "run.json")),
        ),
    ];
    for (i, (when, kill_now)) in points.iter().enumerate() {
        let out = tmp.path().join(format!("killed{i}"));
        let mut child = detect(&out).spawn().unwrap();
        let start = Instant::now();
        let mut killed = false;
        while child.try_wait().unwrap().is_none() {
            if kill_now(&out, start.elapsed()) {
                child.kill().unwrap(); // SIGKILL
                killed = true;
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let _ = child.wait();
        let top = check_folder(&out);
        let has = |n: &str| top.contains(&n.to_string());
        // The order of the writes tells how far a run got, in a fresh folder.
        if has("report.html") {
            assert!(has("run.json"), "{top:?}");
        }
        if has("run.json") {
            assert!(has("tracks.txt") && has("detections.txt"), "{top:?}");
        }
        eprintln!(
            "{} {when}: {top:?}",
            if killed {
                "killed"
            } else {
                "finished before being killed"
            }
        );
    }
    // A bound for CI far above the ~3 s a run takes on 2 shared cores.
    assert!(t < Duration::from_secs(120), "{t:?}");
}

/// The files of a run folder that must agree byte for byte between two runs of one input.
fn results(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut names = vec!["tracks.txt".to_string(), "detections.txt".into(), "tracks.json".into()];
    let mut figures: Vec<String> = std::fs::read_dir(dir.join("figures"))
        .map(|r| {
            r.map(|e| format!("figures/{}", e.unwrap().file_name().to_string_lossy()))
                .collect()
        })
        .unwrap_or_default();
    figures.sort();
    names.extend(figures);
    names.push("annotated.gif".into());
    names
        .into_iter()
        .map(|n| {
            let bytes = std::fs::read(dir.join(&n)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(&n).display()));
            (n, bytes)
        })
        .collect()
}

fn record(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("run.json")).unwrap()).unwrap()
}

#[test]
fn a_killed_run_resumes_from_its_checkpoint_to_the_tracks_of_a_run_never_killed() {
    let tmp = tempfile::tempdir().unwrap();
    let clip = tmp.path().join("clip");
    let sim = shimmer()
        .args(["simulate", "scene", "--preset", "tiny", "--frames", "40", "-q", "--out"])
        .arg(&clip)
        .output()
        .unwrap();
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    let frames = clip.join("frames");
    // Windows of 8 fields every 6: 39 fields make 6 windows, a checkpoint after each.
    let detect_with = |overlap: &str, out: &Path, extra: &[&str]| {
        let mut c = shimmer();
        c.arg("detect")
            .arg(&frames)
            .args(["--window", "8", "--overlap", overlap, "-q", "--out"])
            .arg(out)
            .args(extra);
        c
    };
    let detect = |out: &Path, extra: &[&str]| detect_with("2", out, extra);

    let full = tmp.path().join("full");
    let start = Instant::now();
    let out = detect(&full, &[]).output().unwrap();
    let t_full = start.elapsed();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // A finished run leaves no checkpoint behind.
    assert!(!full.join("checkpoint.bin").exists() && !full.join("checkpoint.log").exists());
    let full_record = record(&full);
    let stage = |r: &serde_json::Value, name: &str| {
        r["stages"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["stage"] == name)
            .map(|s| s["seconds"].as_f64().unwrap())
    };
    let work: f64 = ["flow", "camera", "outliers", "decompose", "detect", "track", "filter"]
        .iter()
        .map(|s| stage(&full_record, s).unwrap())
        .sum();
    eprintln!(
        "uninterrupted run: {t_full:?}; pipeline stages {work:.3} s, checkpoints {:.4} s",
        stage(&full_record, "checkpoint").unwrap()
    );

    // Killed with SIGKILL once its checkpoint is that of the third window (of 6; polled every
    // millisecond): after the first, the last window may still reach back to frame 0.
    let killed = tmp.path().join("killed");
    let mut child = detect(&killed, &[])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut checkpoint_size = 0;
    while child.try_wait().unwrap().is_none() {
        // Written atomically: whole whenever it is there.
        let ckpt = std::fs::read(killed.join("checkpoint.bin"))
            .ok()
            .map(|b| shimmer::pipeline::StreamCheckpoint::from_bytes(b).unwrap());
        if let Some(c) = ckpt.filter(|c| c.windows() >= 3) {
            child.kill().unwrap();
            checkpoint_size = c.as_bytes().len();
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let _ = child.wait();
    assert!(
        checkpoint_size > 0,
        "the run finished before its third checkpoint was seen"
    );
    eprintln!("checkpoint.bin after the third window: {checkpoint_size} bytes");
    check_folder(&killed);
    assert_eq!(record(&killed)["finished"], false);
    let before = results_partial(&killed);

    // Another configuration, another input, a folder without a run, standard input: refused
    // with one line naming what is wrong, exit 2, and nothing written.
    let refused = |c: &mut Command, says: &str| {
        let out = c.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(says), "{err}");
    };
    refused(
        &mut detect_with("3", &killed, &["--resume"]),
        "other parameters: stream.overlap = 2 there, 3 here",
    );
    refused(
        detect(&killed, &["--resume"]).args(["--frames", "0:39"]),
        "another input",
    );
    refused(
        &mut detect(&tmp.path().join("empty"), &["--resume"]),
        "no run to resume",
    );
    refused(
        shimmer()
            .args(["detect", "-", "--resume", "-q", "--out"])
            .arg(&killed)
            .stdin(Stdio::null()),
        "--resume needs a file or folder",
    );
    assert!(
        results_partial(&killed) == before,
        "a refused resume changed the folder"
    );

    // Resumed: the same tracks, detections, tracks.json and figures, byte for byte.
    let start = Instant::now();
    let out = detect(&killed, &["--resume"]).output().unwrap();
    let t_resumed = start.elapsed();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    eprintln!("resumed run: {t_resumed:?}");
    let (a, b) = (results(&full), results(&killed));
    assert_eq!(a.len(), b.len());
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(x == y, "{name} differs from the uninterrupted run's");
    }
    assert!(!a[0].1.is_empty(), "the object is tracked");
    let r = record(&killed);
    assert_eq!(r["finished"], true);
    assert_eq!(r["frames_done"], 40);
    assert_eq!(r["results"]["tracks"], full_record["results"]["tracks"]);
    let from = r["results"]["resumed_from_frame"].as_u64().unwrap();
    assert!(from > 0 && from < 40, "resumed from frame {from}");
    assert!(!killed.join("checkpoint.bin").exists());
    check_folder(&killed);

    // A finished run is left as it is: nothing to do, exit 0, no file rewritten.
    let run_json = std::fs::read(killed.join("run.json")).unwrap();
    let out = detect(&killed, &["--resume"]).output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("nothing to do"));
    assert_eq!(std::fs::read(killed.join("run.json")).unwrap(), run_json);
}

/// The files of an unfinished run, to tell that a refused resume left them alone.
fn results_partial(dir: &Path) -> Vec<(String, Vec<u8>)> {
    [
        "tracks.txt",
        "detections.txt",
        "run.json",
        "checkpoint.bin",
        "checkpoint.log",
    ]
    .iter()
    .map(|n| (n.to_string(), std::fs::read(dir.join(n)).unwrap()))
    .collect()
}
