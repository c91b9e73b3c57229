//! `shimmer annotate`'s HTTP API, through the real binary on a free loopback port: frames by
//! index, save and reload, rejection of bad requests, loading a ground truth, Ctrl+C.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use shimmer::io::mot::parse_mot;

#[path = "../../shimmer/tests/common/mod.rs"]
mod common;
use common::data;

/// A running `shimmer annotate`; killed if a test fails before stopping it.
struct Server {
    child: Option<Child>,
    port: u16,
}

impl Server {
    fn start(args: &[&str]) -> Server {
        let mut child = Command::new(env!("CARGO_BIN_EXE_shimmer"))
            .arg("annotate")
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let port = line
            .trim()
            .strip_prefix("http://127.0.0.1:")
            .and_then(|r| r.strip_suffix('/'))
            .and_then(|p| p.parse().ok())
            .unwrap_or_else(|| {
                let mut err = String::new();
                let _ = child.stderr.take().unwrap().read_to_string(&mut err);
                panic!("no URL line: {line:?}; stderr: {err}")
            });
        Server {
            child: Some(child),
            port,
        }
    }

    /// One HTTP/1.0 request (see [`request`]).
    fn request(&self, method: &str, path: &str, headers: &[(&str, &str)], body: &[u8]) -> Reply {
        request(self.port, method, path, headers, body)
    }

    fn get(&self, path: &str) -> Reply {
        self.request("GET", path, &[], b"")
    }

    fn save(&self, body: &str) -> Reply {
        self.request(
            "POST",
            "/api/save",
            &[("Content-Type", "application/json")],
            body.as_bytes(),
        )
    }

    /// Sends SIGINT (what Ctrl+C sends) and waits for the exit.
    fn interrupt(mut self) -> Output {
        let child = self.child.take().unwrap();
        let ok = Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .unwrap();
        assert!(ok.success());
        let start = Instant::now();
        let out = child.wait_with_output().unwrap();
        assert!(start.elapsed() < Duration::from_secs(5), "slow to stop");
        out
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// One HTTP/1.0 request (no chunked answers) to the server on `port`, with its `Host` and
/// `Content-Length` unless `headers` give them; returns the status, the headers (lower-case
/// names) and the body.
fn request(port: u16, method: &str, path: &str, headers: &[(&str, &str)], body: &[u8]) -> Reply {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let mut head = format!("{method} {path} HTTP/1.0\r\n");
    if !headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("host")) {
        head.push_str(&format!("Host: 127.0.0.1:{port}\r\n"));
    }
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    if !headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("content-length")) {
        head.push_str(&format!("Content-Length: {}\r\n", body.len()));
    }
    head.push_str("\r\n");
    s.write_all(head.as_bytes()).unwrap();
    s.write_all(body).unwrap();
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).unwrap();
    parse_reply(&raw)
}

fn parse_reply(raw: &[u8]) -> Reply {
    let split = raw.windows(4).position(|w| w == b"\r\n\r\n").expect("end of headers");
    let head = String::from_utf8_lossy(&raw[..split]).to_string();
    let mut lines = head.lines();
    let status = lines.next().unwrap().split(' ').nth(1).unwrap().parse().unwrap();
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    Reply {
        status,
        headers,
        body: raw[split + 4..].to_vec(),
    }
}

struct Reply {
    status: u16,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
}

impl Reply {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers.iter().find(|(k, _)| k == name).map(|(_, v)| v.as_str())
    }

    fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&self.body)))
    }

    fn error(&self) -> String {
        self.json()["error"].as_str().unwrap_or_default().to_string()
    }
}

/// `n` frames of `h × w`, frame k filled with the grey level 10·k except one pixel (k, 0)
/// set to 255, so that frames tell apart and orientation shows.
fn write_frames(dir: &Path, n: usize, h: usize, w: usize) {
    std::fs::create_dir_all(dir).unwrap();
    for k in 0..n {
        let mut img = ndarray::Array2::from_elem((h, w), (k * 10 % 250) as f32);
        img[[0, k % w]] = 255.0;
        shimmer::io::write_png(&dir.join(format!("f{k:04}.png")), &img, shimmer::io::BitDepth::Eight).unwrap();
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn frames_are_served_by_index_as_png() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    write_frames(&frames, 5, 12, 16);
    let server = Server::start(&[s(&frames), "--out", s(&dir.path().join("gt.txt"))]);

    let info = server.get("/api/info").json();
    assert_eq!(
        (info["frames"].as_u64(), info["width"].as_u64(), info["height"].as_u64()),
        (Some(5), Some(16), Some(12))
    );
    for k in [0usize, 3, 4] {
        let r = server.get(&format!("/api/frame/{k}"));
        assert_eq!((r.status, r.header("content-type")), (200, Some("image/png")));
        let img = image::load_from_memory(&r.body).unwrap().into_luma8();
        assert_eq!(img.dimensions(), (16, 12));
        // 8-bit frames go out unchanged: exact equality.
        assert_eq!(img.get_pixel(5, 6).0[0] as usize, k * 10);
        assert_eq!(img.get_pixel(k as u32, 0).0[0], 255);
    }
    for bad in ["5", "99", "-1", "abc", "1e1", "+1", "", "0/../../etc/passwd"] {
        let r = server.get(&format!("/api/frame/{bad}"));
        assert_eq!(r.status, 404, "frame {bad:?}");
        assert!(r.error().contains("frames are 0 to 4"), "{}", r.error());
    }
    // The page and its assets.
    let page = server.get("/");
    assert_eq!(page.status, 200);
    assert!(String::from_utf8_lossy(&page.body).contains("<canvas id=\"canvas\""));
    assert!(String::from_utf8_lossy(&server.get("/model.js").body).contains("export function boxAt"));
    assert_eq!(
        server.get("/app.js").header("content-type"),
        Some("text/javascript; charset=utf-8")
    );
    assert_eq!(server.get("/nope").status, 404);
    assert_eq!(server.get("/../Cargo.toml").status, 404);
}

#[test]
fn save_writes_gt_and_keys_and_a_restart_resumes_them() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    write_frames(&frames, 10, 8, 8);
    let gt = dir.path().join("out/gt.txt");
    let keys = dir.path().join("out/gt.txt.keys.json");
    let server = Server::start(&[s(&frames), "--out", s(&gt)]);
    assert_eq!(
        server.get("/api/state").json(),
        serde_json::json!({"revision": 0, "tracks": []})
    );

    // Track 1: keyframes on frames 1 and 4, absent from 6; region 2: frames 0 to 1.
    let tracks = serde_json::json!([
        {"id": 1, "dont_care": false, "keys": [
            {"frame": 1, "cx": 50.0, "cy": 60.0, "w": 80.0, "h": 80.0},
            {"frame": 4, "cx": 56.0, "cy": 63.0, "w": 20.0, "h": 40.0},
            {"frame": 6, "absent": true}]},
        {"id": 2, "dont_care": true, "keys": [
            {"frame": 0, "cx": 5.0, "cy": 5.0, "w": 4.0, "h": 2.0},
            {"frame": 2, "absent": true}]}
    ]);
    let r = server.save(&serde_json::json!({ "tracks": tracks }).to_string());
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    assert_eq!(
        (r.json()["rows"].as_u64(), r.json()["revision"].as_u64()),
        (Some(7), Some(1))
    );
    // Frames 2 and 3 are a third and two thirds of the way: cx 52, 54; cy 61, 62; w 60, 40;
    // h 66.667, 53.333 (rounded to 1/1000 px). Frame 5 holds frame 4's box.
    let want = "\
1,2,3,4,4,2,0,-1,-1,-1
2,1,10,20,80,80,1,-1,-1,-1
2,2,3,4,4,2,0,-1,-1,-1
3,1,22,27.667,60,66.667,1,-1,-1,-1
4,1,34,35.333,40,53.333,1,-1,-1,-1
5,1,46,43,20,40,1,-1,-1,-1
6,1,46,43,20,40,1,-1,-1,-1
";
    assert_eq!(std::fs::read_to_string(&gt).unwrap(), want);
    let state = server.get("/api/state").json();
    assert_eq!((state["revision"].as_u64(), &state["tracks"]), (Some(1), &tracks));

    let out = server.interrupt();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("stopped"));
    // No temporary file is left beside the outputs.
    let names: Vec<String> = std::fs::read_dir(gt.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");

    // A new session resumes from the keys file, even when --truth names another file.
    let other = dir.path().join("other.txt");
    std::fs::write(&other, "1,9,0,0,1,1,1\n").unwrap();
    let server = Server::start(&[s(&frames), "--out", s(&gt), "--truth", s(&other)]);
    let state = server.get("/api/state").json();
    assert_eq!((state["revision"].as_u64(), &state["tracks"]), (Some(0), &tracks));
    assert!(keys.is_file());
    drop(server);

    // Without its keys file, an existing GT.txt is loaded: its rows become keyframes and
    // give the same file back.
    std::fs::remove_file(&keys).unwrap();
    let server = Server::start(&[s(&frames), "--out", s(&gt)]);
    let state = server.get("/api/state").json();
    let r = server.save(&serde_json::json!({ "tracks": state["tracks"] }).to_string());
    assert_eq!(r.status, 200);
    assert_eq!(std::fs::read_to_string(&gt).unwrap(), want);
}

#[test]
fn bad_requests_are_refused_and_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    write_frames(&frames, 4, 8, 8);
    let gt = dir.path().join("gt.txt");
    let server = Server::start(&[s(&frames), "--out", s(&gt)]);
    let key = |frame: &str, cx: &str, w: &str| format!(r#"{{"frame":{frame},"cx":{cx},"cy":1,"w":{w},"h":1}}"#);
    let one = |k: String| format!(r#"{{"tracks":[{{"id":1,"keys":[{k}]}}]}}"#);
    for (body, what) in [
        ("", "not a valid save request"),
        ("{", "not a valid save request"),
        ("[]", "not a valid save request"),
        (r#"{"tracks":[],"extra":1}"#, "unknown field"),
        (r#"{"tracks":[{"id":0,"keys":[]}]}"#, "id must be"),
        (r#"{"tracks":[{"id":-3,"keys":[]}]}"#, "id must be"),
        (r#"{"tracks":[{"id":1.5,"keys":[]}]}"#, "not a valid save request"),
        (
            r#"{"tracks":[{"id":1,"keys":[]},{"id":1,"keys":[]}]}"#,
            "two tracks have id 1",
        ),
        (&one(key("4", "1", "1")), "out of range"),
        (&one(key("-1", "1", "1")), "out of range"),
        (&one(key("0", "NaN", "1")), "not a valid save request"),
        (&one(key("0", "1e999", "1")), "not a valid save request"),
        (&one(key("0", "1e300", "1")), "not a finite number"),
        (&one(key("0", "1", "0")), "not positive"),
        (&one(key("0", "1", "-2")), "not positive"),
        (&one(r#"{"frame":0,"cx":1}"#.into()), "needs cx, cy, w and h"),
        (&one(r#"{"frame":0,"absent":true,"w":3}"#.into()), "carries no box"),
        (&one(r#"{"frame":0,"file":"/etc/passwd"}"#.into()), "unknown field"),
    ] {
        let r = server.save(body);
        assert_eq!(r.status, 400, "{body}");
        assert!(r.error().contains(what), "{body}: {}", r.error());
    }
    let valid = r#"{"tracks":[]}"#.as_bytes();
    // Not JSON by its type: a cross-site form could send this.
    let r = server.request("POST", "/api/save", &[("Content-Type", "text/plain")], valid);
    assert_eq!(r.status, 415);
    // Over the size limit, by its declared length (the body is never read).
    let r = server.request(
        "POST",
        "/api/save",
        &[("Content-Type", "application/json"), ("Content-Length", "100000000")],
        b"",
    );
    assert_eq!(r.status, 413, "{}", r.error());
    // Another Host or Origin (DNS rebinding, another site's page).
    let r = server.request("GET", "/api/info", &[("Host", "attacker.example:80")], b"");
    assert_eq!(r.status, 403);
    let origin = ("Origin", "http://attacker.example");
    let r = server.request(
        "POST",
        "/api/save",
        &[("Content-Type", "application/json"), origin],
        valid,
    );
    assert_eq!(r.status, 403);
    // The wrong method.
    assert_eq!(server.request("GET", "/api/save", &[], b"").status, 405);
    assert_eq!(server.request("DELETE", "/api/frame/0", &[], b"").status, 405);
    assert!(!gt.exists(), "nothing was saved");
    // And a good save still goes through, with the page's own Origin.
    let own = format!("http://localhost:{}", server.port);
    let host = format!("localhost:{}", server.port);
    let r = server.request(
        "POST",
        "/api/save",
        &[
            ("Content-Type", "application/json; charset=utf-8"),
            ("Origin", &own),
            ("Host", &host),
        ],
        valid,
    );
    assert_eq!(r.status, 200, "{}", r.error());
    assert_eq!(std::fs::read_to_string(&gt).unwrap(), "");
}

#[test]
fn a_real_ground_truth_loads_as_keyframes_and_saves_back_unchanged() {
    let Some(data) = data() else { return };
    let truth = data.join("mot_reference/TUD-Campus/gt.txt");
    let text = std::fs::read_to_string(&truth).unwrap();
    let original = parse_mot(&truth, &text).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    // 71 frames, as TUD-Campus has; their size does not matter to the boxes.
    write_frames(&frames, 71, 4, 4);
    let gt = dir.path().join("edited.txt");
    let server = Server::start(&[s(&frames), "--out", s(&gt), "--truth", s(&truth)]);
    let state = server.get("/api/state").json();
    assert_eq!(state["tracks"].as_array().unwrap().len(), 8);
    let r = server.save(&serde_json::json!({ "tracks": state["tracks"] }).to_string());
    assert_eq!(r.status, 200);
    let mut want = original.rows.clone();
    want.sort_by_key(|r| (r.frame, r.id));
    let saved = parse_mot(&gt, &std::fs::read_to_string(&gt).unwrap()).unwrap();
    // Integer boxes, conf 1, world −1 in the source: the rows come back exactly.
    assert_eq!(saved.rows, want);
}

#[test]
fn starting_from_tracks_and_bad_command_lines() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    write_frames(&frames, 6, 8, 8);
    let run = |args: &[&str]| -> Output {
        Command::new(env!("CARGO_BIN_EXE_shimmer"))
            .arg("annotate")
            .args(args)
            .stdin(Stdio::null())
            .output()
            .unwrap()
    };
    let assert_bad = |out: &Output, what: &str| {
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.starts_with("error: ") && err.contains(what), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    };
    let gt = dir.path().join("gt.txt");

    // A tracker's rows (fractional, scores for conf) become keyframes.
    let tracks = dir.path().join("tracks.txt");
    std::fs::write(
        &tracks,
        "2,4,1.5,2.25,3,4,0.8,-1,-1,-1\n3,4,2.5,2.25,3,4,0.9,-1,-1,-1\n",
    )
    .unwrap();
    let server = Server::start(&[s(&frames), "--out", s(&gt), "--from-tracks", s(&tracks)]);
    let t = &server.get("/api/state").json()["tracks"];
    assert_eq!(
        t,
        &serde_json::json!([{"id": 4, "dont_care": false, "keys": [
            {"frame": 1, "cx": 3.0, "cy": 4.25, "w": 3.0, "h": 4.0},
            {"frame": 2, "cx": 4.0, "cy": 4.25, "w": 3.0, "h": 4.0},
            {"frame": 3, "absent": true}]}])
    );
    drop(server);

    std::fs::write(&tracks, "1,-1,1,1,3,4,0.8\n").unwrap();
    assert_bad(
        &run(&[s(&frames), "--out", s(&gt), "--from-tracks", s(&tracks)]),
        "not a track id",
    );
    std::fs::write(&tracks, "7,1,1,1,3,4,1\n").unwrap();
    assert_bad(
        &run(&[s(&frames), "--out", s(&gt), "--truth", s(&tracks)]),
        "6 frames selected",
    );
    assert_bad(&run(&[s(&frames), "--out", s(dir.path())]), "is a folder");
    assert_bad(
        &run(&[s(&frames), "--out", s(&frames.join("gt.txt"))]),
        "refusing to write into the input",
    );
    assert_bad(
        &run(&[s(&dir.path().join("none")), "--out", s(&gt)]),
        "no such file or folder",
    );

    // A keys file made for other frames.
    let keys = dir.path().join("gt.txt.keys.json");
    std::fs::write(&keys, "{nonsense").unwrap();
    assert_bad(&run(&[s(&frames), "--out", s(&gt)]), "not a keys file");
    std::fs::remove_file(&keys).unwrap();
    let server = Server::start(&[s(&frames), "--out", s(&gt), "--frames", "1:"]);
    assert_eq!(server.save(r#"{"tracks":[]}"#).status, 200);
    drop(server);
    assert_bad(
        &run(&[s(&frames), "--out", s(&gt)]),
        "made for 5 frames of 8×8 from input frame 1",
    );

    // A port already taken.
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = busy.local_addr().unwrap().port().to_string();
    std::fs::remove_file(&keys).unwrap();
    std::fs::remove_file(&gt).unwrap();
    assert_bad(
        &run(&[s(&frames), "--out", s(&gt), "--port", &port]),
        &format!("--port {port}"),
    );
}

/// Every file under `dir`, as paths relative to it with `/` separators, sorted.
fn tree(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().to_string_lossy().replace('\\', "/"));
            }
        }
    }
    out.sort();
    out
}

/// The files a session of `frames` frames in `frames/` and saves to `out/gt.txt` may leave.
fn expected_tree(frames: usize) -> Vec<String> {
    let mut want: Vec<String> = (0..frames).map(|k| format!("frames/f{k:04}.png")).collect();
    want.extend(["out/gt.txt".to_string(), "out/gt.txt.keys.json".to_string()]);
    want.sort();
    want
}

#[test]
fn a_thousand_mixed_requests_fifty_at_a_time_fail_none_and_lose_no_save() {
    const THREADS: usize = 50;
    const PER_THREAD: usize = 20; // 1,000 requests in all
    const FRAMES: usize = 10;
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    write_frames(&frames, FRAMES, 8, 8);
    let gt = dir.path().join("out/gt.txt");
    let server = Server::start(&[s(&frames), "--out", s(&gt)]);
    let port = server.port;

    // Thread t's j-th request: a save when (t + j) % 4 == 0 (250 saves), else a read of the
    // state, of a frame or of the info. Each save is different: one track, id t + 1, with
    // one keyframe on frame j % 10 at cx = t + j/100.
    let save_tracks = |t: usize, j: usize| {
        serde_json::json!([{"id": t + 1, "dont_care": false, "keys": [
            {"frame": j % FRAMES, "cx": t as f64 + j as f64 / 100.0, "cy": 3.0, "w": 4.0, "h": 2.0}]}])
    };
    let start = Instant::now();
    #[derive(Default)]
    struct Seen {
        saves: Vec<(u64, serde_json::Value)>,
        states: Vec<(u64, serde_json::Value)>,
        failures: Vec<String>,
    }
    let seen: Vec<Seen> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..THREADS)
            .map(|t| {
                scope.spawn(move || {
                    let mut seen = Seen::default();
                    for j in 0..PER_THREAD {
                        let (what, r) = match (t + j) % 4 {
                            0 => {
                                let body = serde_json::json!({ "tracks": save_tracks(t, j) }).to_string();
                                let h = [("Content-Type", "application/json")];
                                ("save", request(port, "POST", "/api/save", &h, body.as_bytes()))
                            }
                            1 => ("state", request(port, "GET", "/api/state", &[], b"")),
                            2 => (
                                "frame",
                                request(port, "GET", &format!("/api/frame/{}", j % FRAMES), &[], b""),
                            ),
                            _ => ("info", request(port, "GET", "/api/info", &[], b"")),
                        };
                        let ok = r.status == 200
                            && match what {
                                "save" => {
                                    let rev = r.json()["revision"].as_u64().unwrap();
                                    seen.saves.push((rev, save_tracks(t, j)));
                                    true
                                }
                                "state" => {
                                    let v = r.json();
                                    seen.states.push((v["revision"].as_u64().unwrap(), v["tracks"].clone()));
                                    true
                                }
                                "frame" => r.body.starts_with(b"\x89PNG\r\n\x1a\n"),
                                _ => r.json()["frames"] == FRAMES,
                            };
                        if !ok {
                            seen.failures.push(format!(
                                "thread {t} request {j} ({what}): {} {}",
                                r.status,
                                String::from_utf8_lossy(&r.body)
                            ));
                        }
                    }
                    seen
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let elapsed = start.elapsed();
    eprintln!("1,000 requests, 50 at a time: {elapsed:.2?}");

    let failures: Vec<&String> = seen.iter().flat_map(|s| &s.failures).collect();
    assert!(
        failures.is_empty(),
        "{} failed, e.g. {:?}",
        failures.len(),
        &failures[..failures.len().min(3)]
    );
    // Every save was applied exactly once, one after another: the revisions they were given
    // are 1 to 250, each once (a lost or merged save would leave a gap or a repeat).
    let mut saves: Vec<(u64, serde_json::Value)> = seen.iter().flat_map(|s| s.saves.clone()).collect();
    saves.sort_by_key(|(rev, _)| *rev);
    let n = (THREADS * PER_THREAD / 4) as u64;
    assert_eq!(
        saves.iter().map(|(rev, _)| *rev).collect::<Vec<_>>(),
        (1..=n).collect::<Vec<_>>()
    );
    // Every read saw exactly one save's tracks, the one of the revision it was told: never
    // a mixture, never a save that was not acknowledged.
    for (rev, tracks) in seen.iter().flat_map(|s| &s.states) {
        let want = match rev {
            0 => serde_json::json!([]),
            r => saves[*r as usize - 1].1.clone(),
        };
        assert_eq!(tracks, &want, "state read at revision {rev}");
    }
    // What stays is the last save, in the server and in both files.
    let (last_rev, last) = saves.last().unwrap().clone();
    let state = server.get("/api/state").json();
    assert_eq!((state["revision"].as_u64(), &state["tracks"]), (Some(last_rev), &last));
    let keys: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("out/gt.txt.keys.json")).unwrap()).unwrap();
    assert_eq!(keys["tracks"], last);
    let rows = parse_mot(&gt, &std::fs::read_to_string(&gt).unwrap()).unwrap().rows;
    let key = &last[0]["keys"][0];
    let (f0, cx) = (key["frame"].as_u64().unwrap() as usize, key["cx"].as_f64().unwrap());
    // The one keyframe's box, held from its frame to the last.
    assert_eq!(rows.len(), FRAMES - f0);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!((r.frame, r.id), (f0 + i, last[0]["id"].as_i64().unwrap()));
        // Boxes are written rounded to 1/1000 px: within half of that of cx − w/2.
        assert!((r.bbox.left - (cx - 2.0)).abs() <= 5e-4, "{:?}", r.bbox);
        assert_eq!((r.bbox.top, r.bbox.width, r.bbox.height), (2.0, 4.0, 2.0));
    }
    // Nothing but the two outputs was written, and no temporary file is left.
    assert_eq!(tree(dir.path()), expected_tree(FRAMES));
    // A bound for CI, far above the ~1–3 s this takes on 2 shared cores (a deadlock or a
    // per-request stall would blow it).
    assert!(elapsed < Duration::from_secs(60), "{elapsed:?}");
}

/// Sends `bytes` as they are and reads the answer to the end; the writing goes on in its own
/// thread, so that a server that answers before reading everything cannot stall the test.
fn raw_request(port: u16, bytes: Vec<u8>) -> Reply {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let mut w = s.try_clone().unwrap();
    let writer = std::thread::spawn(move || {
        // The server may close early (after answering); that is not the test's concern.
        let _ = w.write_all(&bytes);
        let _ = w.shutdown(std::net::Shutdown::Write);
    });
    let mut raw = Vec::new();
    let _ = s.read_to_end(&mut raw);
    writer.join().unwrap();
    parse_reply(&raw)
}

#[test]
fn each_bad_request_class_gets_4xx_and_the_next_request_is_served() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    write_frames(&frames, 4, 8, 8);
    let gt = dir.path().join("out/gt.txt");
    let server = Server::start(&[s(&frames), "--out", s(&gt)]);
    let port = server.port;
    let json = ("Content-Type", "application/json");
    let good = br#"{"tracks":[{"id":1,"keys":[{"frame":0,"cx":2,"cy":2,"w":2,"h":2}]}]}"#;
    let revision = std::cell::Cell::new(0u64);
    // After each refusal, a read and a save go through as if nothing had happened.
    let still_serves = |what: &str| {
        let r = server.get("/api/state");
        assert_eq!(r.status, 200, "after {what}: {}", r.error());
        assert_eq!(
            r.json()["revision"],
            revision.get(),
            "after {what}: the refusal changed nothing"
        );
        let r = server.request("POST", "/api/save", &[json], good);
        assert_eq!(r.status, 200, "after {what}: {}", r.error());
        revision.set(revision.get() + 1);
        assert_eq!(r.json()["revision"], revision.get());
    };

    let host = |h: String| ("Host", h);
    let wrong_hosts = [
        "attacker.example".to_string(),
        format!("127.0.0.1:{}", port.wrapping_add(1)),
        format!("127.0.0.1:{port}.attacker.example"),
        format!("attacker.example:{port}"),
        String::new(),
    ];
    for h in wrong_hosts {
        let (k, v) = host(h.clone());
        let r = server.request("GET", "/api/state", &[(k, &v)], b"");
        assert_eq!(r.status, 403, "Host {h:?}");
        still_serves(&format!("Host {h:?}"));
    }
    // No Host at all (HTTP/1.0 allows leaving it out).
    let r = raw_request(port, b"GET /api/state HTTP/1.0\r\n\r\n".to_vec());
    assert_eq!(r.status, 403);
    still_serves("no Host");

    for origin in [
        "http://attacker.example".to_string(),
        "null".to_string(),
        format!("https://127.0.0.1:{port}"),
        format!("http://127.0.0.1:{port}.attacker.example"),
        format!("http://127.0.0.1:{port}/"),
    ] {
        let r = server.request("POST", "/api/save", &[json, ("Origin", &origin)], good);
        assert_eq!(r.status, 403, "Origin {origin:?}");
        still_serves(&format!("Origin {origin:?}"));
    }

    // Over the limit by the declared length (refused unread), and by what is actually sent
    // without declaring a length (chunked; refused once the limit is passed).
    let r = server.request("POST", "/api/save", &[json, ("Content-Length", "67108865")], b"");
    assert_eq!(r.status, 413, "{}", r.error());
    still_serves("a declared length over the limit");
    let max_body = server.get("/api/info").json()["max_body"].as_u64().unwrap() as usize;
    let mut chunked = format!(
        "POST /api/save HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\n\
         Transfer-Encoding: chunked\r\nConnection: close\r\n\r\n"
    )
    .into_bytes();
    let chunk = vec![b' '; 1 << 20];
    for _ in 0..=max_body / chunk.len() {
        chunked.extend_from_slice(format!("{:x}\r\n", chunk.len()).as_bytes());
        chunked.extend_from_slice(&chunk);
        chunked.extend_from_slice(b"\r\n");
    }
    chunked.extend_from_slice(b"0\r\n\r\n");
    let r = raw_request(port, chunked);
    assert_eq!(r.status, 413, "{}", r.error());
    still_serves("a chunked body over the limit");

    let r = server.request("POST", "/api/save", &[("Content-Type", "text/plain")], good);
    assert_eq!(r.status, 415);
    still_serves("a body that is not JSON by its type");

    let deep = "[".repeat(100_000);
    let deep_tracks = format!(r#"{{"tracks":{}"#, "[".repeat(10_000));
    let malformed: [&[u8]; 9] = [
        b"",
        b"{",
        b"\xff\xfe{\"tracks\":[]}",
        b"{\"tracks\":[]}\0",
        b"{\"tracks\":[],\"tracks\":[]}",
        b"{\"tracks\":[{\"id\":1e400,\"keys\":[]}]}",
        br#"{"tracks":[{"id":1,"keys":[{"frame":18446744073709551616,"absent":true}]}]}"#,
        deep.as_bytes(),
        deep_tracks.as_bytes(),
    ];
    for body in malformed {
        let r = server.request("POST", "/api/save", &[json], body);
        let shown = String::from_utf8_lossy(&body[..body.len().min(40)]).into_owned();
        assert_eq!(r.status, 400, "{shown}");
        assert!(
            r.error().starts_with("not a valid save request"),
            "{shown}: {}",
            r.error()
        );
        still_serves(&format!("malformed JSON {shown:?}"));
    }

    // No route takes a path from the client: traversals name nothing.
    for path in [
        "/../../etc/passwd",
        "/%2e%2e/%2e%2e/etc/passwd",
        "/api/frame/..%2f..%2fCargo.toml",
        "/api/frame/0/../../../../etc/passwd",
        "//etc/passwd",
        "/app.js/../../Cargo.toml",
        "/..\\..\\Cargo.toml",
        "/api/../../out/gt.txt",
    ] {
        let r = server.get(path);
        assert_eq!(r.status, 404, "GET {path}");
        still_serves(&format!("GET {path}"));
    }
    for path in [
        "/api/save/../../../evil.txt",
        "/api/save/%2e%2e%2fevil.txt",
        "/out/gt.txt",
    ] {
        let r = server.request("POST", path, &[json], good);
        assert_eq!(r.status, 404, "POST {path}");
        still_serves(&format!("POST {path}"));
    }
    // A query is no way to choose the file either: the save goes to --out as ever.
    let r = server.request("POST", "/api/save?out=../evil.txt&path=/tmp/evil.txt", &[json], good);
    assert_eq!(r.status, 200, "{}", r.error());
    revision.set(revision.get() + 1);
    assert_eq!(r.json()["out"].as_str(), Some(s(&gt)));
    for method in ["PUT", "DELETE", "PATCH"] {
        assert_eq!(
            server.request(method, "/api/save", &[json], good).status,
            405,
            "{method}"
        );
        still_serves(method);
    }

    // Every good save went through (revision counted them) and nothing was written but the
    // two outputs.
    assert_eq!(server.get("/api/state").json()["revision"], revision.get());
    assert_eq!(tree(dir.path()), expected_tree(4));
}
