//! Killed runs: `shimmer detect` on a small simulated clip, killed with SIGKILL at several
//! moments of a run (early, mid-run, and while it writes its results, figures and report),
//! must leave only whole files: every output is written to a
//! temporary file and renamed, so a file is either absent or complete (a stray hidden
//! `.*.tmp-shimmer*` file may stay, as `io::atomic` documents; the video's is
//! `.PID.tmp-shimmer.mp4`).
//!
//! What tells a finished run from an unfinished one today: `run.json` is written once the
//! results are (and again after the report), and `report.html` last. So in a fresh folder,
//! no `run.json` means the run did not get past its results, and no `report.html` means it
//! did not finish. `run.json` itself carries no "finished" mark: a run killed while it
//! rewrites an old folder leaves the old run's record in place (not checked here).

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
