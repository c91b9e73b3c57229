//! `shimmer watch` (issue 16 item 4): the live view's server streams valid JPEG frames as
//! MJPEG, its state advances and shows the tracks `detect` writes for the same clip, it
//! refuses requests from other sites, and bad input exits 2 with a line naming it.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use shimmer::io::mot::{read_mot, MotRow};

fn shimmer() -> Command {
    Command::new(env!("CARGO_BIN_EXE_shimmer"))
}

/// A simulated `tiny` scene of `frames` frames in `dir` (frames/, gt.txt): one object.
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

/// The pipeline flags both commands get: windows of 8 fields, so that results become final
/// several times during a 30-frame clip.
const PIPELINE: [&str; 4] = ["--window", "8", "--overlap", "2"];

/// `detect` on `input` (its tracks.txt rows), standard input from `stdin`.
fn detect(input: &str, dir: &Path, stdin: Stdio) -> Vec<MotRow> {
    let out = shimmer()
        .arg("detect")
        .arg(input)
        .args(PIPELINE)
        .args(["--no-report", "-q", "--out"])
        .arg(dir)
        .stdin(stdin)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    read_mot(&dir.join("tracks.txt")).unwrap().rows
}

/// A running `shimmer watch` and its port (read from the URL it prints first).
struct Watch {
    child: Child,
    port: u16,
}

impl Watch {
    fn start(input: &str, extra: &[&str], stdin: Stdio) -> Watch {
        let mut child = shimmer()
            .arg("watch")
            .arg(input)
            .args(PIPELINE)
            .args(extra)
            .arg("-q")
            .stdin(stdin)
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
            .and_then(|s| s.strip_suffix('/'))
            .and_then(|p| p.parse().ok())
            .unwrap_or_else(|| panic!("not the page's URL: {line:?}"));
        Watch { child, port }
    }

    /// Waits for the process to exit by itself (`--exit-when-done`); its exit code.
    fn wait(mut self, limit: Duration) -> i32 {
        let t = Instant::now();
        loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                return st.code().unwrap_or(-1);
            }
            if t.elapsed() > limit {
                let _ = self.child.kill();
                panic!("shimmer watch did not exit within {limit:?}");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Watch {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// One request (`Connection: close`, so the reply ends with the connection); the status,
/// the head and the body (de-chunked when the reply is chunked).
fn get(port: u16, path: &str, extra_headers: &str) -> (u16, String, Vec<u8>) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
    let host = if extra_headers.contains("Host:") {
        String::new()
    } else {
        format!("Host: 127.0.0.1:{port}\r\n")
    };
    write!(
        s,
        "GET {path} HTTP/1.1\r\n{host}{extra_headers}Connection: close\r\n\r\n"
    )
    .unwrap();
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).unwrap();
    let split = raw.windows(4).position(|w| w == b"\r\n\r\n").expect("a head") + 4;
    let head = String::from_utf8(raw[..split].to_vec()).unwrap();
    let status = head.split(' ').nth(1).unwrap().parse().unwrap();
    let body = if head.to_ascii_lowercase().contains("transfer-encoding: chunked") {
        dechunk(&raw[split..])
    } else {
        raw[split..].to_vec()
    };
    (status, head, body)
}

/// The body of a chunked reply, which must end with its last (empty) chunk.
fn dechunk(mut b: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let eol = b.windows(2).position(|w| w == b"\r\n").expect("a chunk size line");
        let n = usize::from_str_radix(std::str::from_utf8(&b[..eol]).unwrap().trim(), 16).unwrap();
        b = &b[eol + 2..];
        if n == 0 {
            return out;
        }
        out.extend_from_slice(&b[..n]);
        assert_eq!(&b[n..n + 2], b"\r\n", "a chunk ends with CRLF");
        b = &b[n + 2..];
    }
}

fn state(port: u16) -> serde_json::Value {
    let (status, _, body) = get(port, "/state.json", "");
    assert_eq!(status, 200);
    serde_json::from_slice(&body).unwrap()
}

/// The JPEGs of a `multipart/x-mixed-replace` body as `watch` writes it: the boundary and a
/// part's head (`Content-Type: image/jpeg`) open the stream and follow every JPEG; the
/// stream ends after the last one, with that next part left empty.
fn mjpeg_parts(body: &[u8], boundary: &str) -> Vec<Vec<u8>> {
    let open = format!("--{boundary}\r\nContent-Type: image/jpeg\r\n\r\n");
    let next = format!("\r\n{open}");
    assert!(
        body.starts_with(open.as_bytes()),
        "the stream opens with its boundary and a part's head"
    );
    let mut rest = &body[open.len()..];
    let mut parts = Vec::new();
    while !rest.is_empty() {
        let end = rest
            .windows(next.len())
            .position(|w| w == next.as_bytes())
            .expect("every part is followed by the boundary and the next part's head");
        parts.push(rest[..end].to_vec());
        rest = &rest[end + next.len()..];
    }
    parts
}

/// A JPEG's start and end markers, and that it decodes to `w × h`.
fn assert_jpeg(jpeg: &[u8], (w, h): (u32, u32)) {
    assert_eq!(&jpeg[..2], [0xff, 0xd8], "SOI");
    assert_eq!(&jpeg[jpeg.len() - 2..], [0xff, 0xd9], "EOI");
    let img = image::load_from_memory_with_format(jpeg, image::ImageFormat::Jpeg).unwrap();
    assert_eq!((img.width(), img.height()), (w, h));
}

/// The rows of `rows` at 1-based frame `frame`, as (id, box) sorted by id.
fn rows_at(rows: &[MotRow], frame: u64) -> Vec<(u64, [f64; 4])> {
    let mut v: Vec<_> = rows
        .iter()
        .filter(|r| r.frame as u64 + 1 == frame)
        .map(|r| (r.id as u64, [r.bbox.left, r.bbox.top, r.bbox.width, r.bbox.height]))
        .collect();
    v.sort_by_key(|(id, _)| *id);
    v
}

/// A state's tracks as (id, box).
fn state_tracks(s: &serde_json::Value) -> Vec<(u64, [f64; 4])> {
    s["tracks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            let b: Vec<f64> = t["box"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            (t["id"].as_u64().unwrap(), [b[0], b[1], b[2], b[3]])
        })
        .collect()
}

#[test]
fn frames_stream_state_advances_and_tracks_are_detects() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    simulate(&sim, 30);
    let frames = sim.join("frames");
    let frames = frames.to_str().unwrap();
    let det = detect(frames, &dir.path().join("det"), Stdio::null());
    assert!(!det.is_empty(), "the tiny scene's object is tracked by detect");

    // --rate 20: the 30 frames take at least 1.5 s, so that polling sees the state advance;
    // --wait: nothing is read before the first request answered.
    let out = dir.path().join("watch-out");
    let w = Watch::start(
        frames,
        &[
            "--rate",
            "20",
            "--wait",
            "--exit-when-done",
            "--out",
            out.to_str().unwrap(),
        ],
        Stdio::null(),
    );
    let port = w.port;

    // Requests of another site are refused before they count as a viewer.
    let (status, _, body) = get(port, "/state.json", "Host: evil.example:80\r\n");
    assert_eq!(status, 403, "{}", String::from_utf8_lossy(&body));
    let (status, _, _) = get(port, "/state.json", &format!("Origin: http://evil.example:{port}\r\n"));
    assert_eq!(status, 403);
    let (status, _, _) = get(port, "/nothing", "");
    assert_eq!(status, 404);

    let streamed = std::thread::spawn(move || get(port, "/stream.mjpg", ""));
    let t = Instant::now();
    let mut states = Vec::new();
    loop {
        let s = state(port);
        let done = s["finished"] == true;
        assert!(s["error"].is_null(), "{s}");
        states.push(s);
        if done {
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(120), "not finished after 120 s");
        std::thread::sleep(Duration::from_millis(30));
    }

    // The state advances: frames never go back, and more than two distinct frames were
    // shown (results become final window by window, every 6 fields, so 5 times in 29
    // fields over at least 1.5 s, while the state is polled every 30 ms or so).
    let shown: Vec<u64> = states.iter().filter_map(|s| s["frame"].as_u64()).collect();
    assert!(shown.windows(2).all(|p| p[0] <= p[1]), "{shown:?}");
    let mut distinct = shown.clone();
    distinct.dedup();
    assert!(distinct.len() > 2, "the shown frame advanced: {distinct:?}");
    let last = states.last().unwrap();
    assert_eq!(last["frames_read"], 30);
    assert_eq!(last["total"], 30);
    // 30 frames, 29 flow fields: the last field's frame is the last one shown.
    assert_eq!(last["frame"], 29);
    assert!(last["fps_mean"].as_f64().unwrap() > 0.0);
    // --rate 20 caps the reading rate at 20 frames per second (sleeps only lengthen it).
    assert!(last["fps_mean"].as_f64().unwrap() <= 20.0 + 1e-9, "{last}");
    let lat = &last["latency"];
    assert!(
        lat["seconds"].as_f64().unwrap() >= 0.0 && lat["frames"].as_u64().unwrap() < 30,
        "{lat}"
    );

    // The tracks shown are detect's: exactly (both are the same f64, written in full), at
    // every frame shown, but for tracks kept later than the frame was shown (their states
    // for earlier frames come with a later result: detect has them, the state then did not).
    let ids: std::collections::BTreeSet<u64> = det.iter().map(|r| r.id as u64).collect();
    assert_eq!(last["tracks_kept"].as_u64().unwrap() as usize, ids.len());
    assert_eq!(state_tracks(last), rows_at(&det, 29));
    for s in &states {
        let Some(f) = s["frame"].as_u64() else { continue };
        let expected = rows_at(&det, f);
        for t in state_tracks(s) {
            assert!(expected.contains(&t), "frame {f}: {t:?} not in detect's {expected:?}");
        }
    }
    // --out writes what detect writes: the same tracks and detections, byte for byte.
    for name in ["tracks.txt", "detections.txt"] {
        assert_eq!(
            std::fs::read(out.join(name)).unwrap(),
            std::fs::read(dir.path().join("det").join(name)).unwrap(),
            "{name}"
        );
    }

    // The stream: one JPEG of the clip's size per result; it ends once the input has ended.
    let (status, head, body) = streamed.join().unwrap();
    assert_eq!(status, 200);
    assert!(
        head.contains("Content-Type: multipart/x-mixed-replace; boundary=shimmerframe\r\n"),
        "{head}"
    );
    let parts = mjpeg_parts(&body, "shimmerframe");
    // At most one part per JPEG made (a stream sends the newest when its client is ready,
    // so a slow one skips frames; this one reads as fast as it can), and at least 2 of the 5
    // results (the first and the final one, at the least, once the stream opened in time).
    let made = last["jpeg"].as_u64().unwrap() as usize;
    assert!((2..=made).contains(&parts.len()), "{} part(s) of {made}", parts.len());
    for jpeg in &parts {
        assert_jpeg(jpeg, (96, 96));
    }
    // The final state was answered and the stream had the last frame: the server stops.
    assert_eq!(w.wait(Duration::from_secs(30)), 0);
}

#[test]
fn standard_input_and_the_single_frame() {
    // A Y4M stream on standard input, as ffmpeg's `-f yuv4mpegpipe` writes it.
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    simulate(&sim, 20);
    let seq = shimmer::io::Sequence::open(&sim.join("frames"), &Default::default()).unwrap();
    let images: Vec<_> = seq.frames().map(|f| f.unwrap()).collect();
    let y4m = dir.path().join("clip.y4m");
    let mut bytes = Vec::new();
    shimmer::io::pipe::write_y4m(&mut bytes, &images, 25).unwrap();
    std::fs::write(&y4m, &bytes).unwrap();
    let det = detect(
        "-",
        &dir.path().join("det"),
        Stdio::from(std::fs::File::open(&y4m).unwrap()),
    );

    let w = Watch::start(
        "-",
        &["--exit-when-done", "--port", "0"],
        Stdio::from(std::fs::File::open(&y4m).unwrap()),
    );
    let t = Instant::now();
    let last = loop {
        let s = state(w.port);
        if s["finished"] == true {
            break s;
        }
        assert!(t.elapsed() < Duration::from_secs(120), "not finished after 120 s");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(last["input"], "<stdin>");
    assert_eq!(last["total"], serde_json::Value::Null, "a pipe's length is not known");
    assert_eq!(last["frames_read"], 20);
    assert_eq!(state_tracks(&last), rows_at(&det, 19));
    // The shown frame alone.
    let (status, head, jpeg) = get(w.port, "/frame.jpg", "");
    assert_eq!(status, 200);
    assert!(head.contains("Content-Type: image/jpeg"));
    assert_jpeg(&jpeg, (96, 96));
    // No page was loaded: the final state answered is the end seen.
    assert_eq!(w.wait(Duration::from_secs(30)), 0);
}

#[test]
fn bad_input_exits_2_with_a_line_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    simulate(&sim, 6);
    let not_video = dir.path().join("notes.mp4");
    std::fs::write(&not_video, "not a video\n").unwrap();
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let busy_port = busy.local_addr().unwrap().port().to_string();
    let frames = sim.join("frames").display().to_string();
    let missing = dir.path().join("missing").display().to_string();
    let cases: [(Vec<&str>, &str, &str); 5] = [
        (vec![&missing], "", "missing"),
        (vec![not_video.to_str().unwrap()], "", "notes.mp4"),
        (vec![&frames, "--port", &busy_port], "", &busy_port),
        (vec![&frames, "--rate", "0"], "", "--rate"),
        (vec!["-"], "plain text, no video\n", "YUV4MPEG2"),
    ];
    for (args, stdin, named) in cases {
        let mut child = shimmer()
            .arg("watch")
            .args(&args)
            .arg("-q")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let _ = child.stdin.take().unwrap().write_all(stdin.as_bytes());
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: one line: {err}");
        assert!(err.starts_with("error: ") && err.contains(named), "{args:?}: {err}");
        assert!(
            out.stdout.is_empty(),
            "{args:?}: no URL printed before the input is checked"
        );
    }
    drop(busy);
}
