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

    /// One HTTP/1.0 request (no chunked answers); returns the status, the headers (lower-case
    /// names) and the body.
    fn request(&self, method: &str, path: &str, headers: &[(&str, &str)], body: &[u8]) -> Reply {
        let mut s = TcpStream::connect(("127.0.0.1", self.port)).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        let mut head = format!("{method} {path} HTTP/1.0\r\n");
        if !headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("host")) {
            head.push_str(&format!("Host: 127.0.0.1:{}\r\n", self.port));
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
