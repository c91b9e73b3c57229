//! The server in this process, so that a test-only route (`/api/test/panic`, compiled only
//! under `cfg(test)`) can stand for a handler with a bug, and the locks can be inspected.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use shimmer::io::{BitDepth, ReadOptions, Sequence};

use super::*;
use crate::annotate::{keys_path, KeysFile};

/// A server on a free loopback port, stopped (and its workers joined) on drop.
struct Running {
    app: Arc<App>,
    port: u16,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    _dir: tempfile::TempDir,
}

impl Running {
    fn start() -> Running {
        let dir = tempfile::tempdir().unwrap();
        let frames = dir.path().join("frames");
        std::fs::create_dir_all(&frames).unwrap();
        for k in 0..3 {
            let img = ndarray::Array2::from_elem((6, 8), (k * 40) as f32);
            shimmer::io::write_png(&frames.join(format!("f{k}.png")), &img, BitDepth::Eight).unwrap();
        }
        let seq = Sequence::open(&frames, &ReadOptions::default()).unwrap();
        let server = Arc::new(tiny_http::Server::http("127.0.0.1:0").unwrap());
        let port = server.server_addr().to_ip().unwrap().port();
        let out = dir.path().join("gt.txt");
        let app = Arc::new(App {
            keys_meta: KeysFile::describe(&seq),
            seq,
            keys_path: keys_path(&out),
            out,
            state: Mutex::new((Annotations::default(), 0)),
            hosts: vec![format!("127.0.0.1:{port}")],
            cache: FrameCache::default(),
        });
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (app, stop) = (app.clone(), stop.clone());
            std::thread::spawn(move || serve(app, server, 4, stop))
        };
        Running {
            app,
            port,
            stop,
            thread: Some(thread),
            _dir: dir,
        }
    }

    /// One HTTP/1.0 request; the status and the body.
    fn request(&self, method: &str, path: &str, body: &str) -> (u16, String) {
        let mut s = TcpStream::connect(("127.0.0.1", self.port)).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        let head = format!(
            "{method} {path} HTTP/1.0\r\nHost: 127.0.0.1:{}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
            self.port,
            body.len()
        );
        s.write_all(head.as_bytes()).unwrap();
        s.write_all(body.as_bytes()).unwrap();
        let mut raw = Vec::new();
        s.read_to_end(&mut raw).unwrap();
        // Frames are PNG: bodies are only looked at as text where they are JSON.
        let raw = String::from_utf8_lossy(&raw);
        let status = raw.split(' ').nth(1).unwrap().parse().unwrap();
        let body = raw.split_once("\r\n\r\n").map_or("", |(_, b)| b).to_string();
        (status, body)
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            t.join().unwrap();
        }
    }
}

const SAVE: &str = r#"{"tracks":[{"id":1,"keys":[{"frame":1,"cx":4,"cy":3,"w":2,"h":2}]}]}"#;

#[test]
fn a_panicking_handler_gets_500_and_every_later_request_is_served() {
    let s = Running::start();
    // More panics than there are workers (4): were a panic to end its worker, or to leave
    // the state lock poisoned for `lock().expect`, the later requests would go unanswered
    // or panic in turn.
    for _ in 0..10 {
        let (status, body) = s.request("GET", "/api/test/panic", "");
        assert_eq!(status, 500, "{body}");
        assert!(body.contains("internal error"), "{body}");
    }
    assert!(s.app.state.is_poisoned(), "the last panic left the lock poisoned");
    let (status, body) = s.request("GET", "/api/state", "");
    assert_eq!((status, body.as_str()), (200, r#"{"revision":0,"tracks":[]}"#));
    assert!(!s.app.state.is_poisoned(), "taken back and cleared by the next request");
    let (status, body) = s.request("POST", "/api/save", SAVE);
    assert_eq!(status, 200, "{body}");
    // A panic after a save leaves that save in place: the state is whole, not rolled back
    // nor half-written.
    assert_eq!(s.request("GET", "/api/test/panic", "").0, 500);
    let (status, body) = s.request("GET", "/api/state", "");
    assert_eq!(status, 200);
    let v: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(v["revision"], 1);
    assert_eq!(v["tracks"][0]["keys"][0]["cx"], 4.0);
    // Frames 1 and 2 (0-based) hold the keyframe's box: two rows.
    assert_eq!(std::fs::read_to_string(&s.app.out).unwrap().lines().count(), 2);
    assert_eq!(s.request("GET", "/api/frame/2", "").0, 200);
}

#[test]
fn a_poisoned_frame_cache_is_emptied_and_serves_again() {
    let s = Running::start();
    assert_eq!(s.request("GET", "/api/frame/0", "").0, 200);
    assert_eq!(s.app.cache.inner.lock().unwrap().map.len(), 1);
    // A thread that panics while it holds the cache lock, as a bug halfway through an
    // update would.
    let app = s.app.clone();
    let _ = std::thread::spawn(move || {
        let _held = app.cache.inner.lock().unwrap();
        panic!("a test panic while holding the cache lock");
    })
    .join();
    assert!(s.app.cache.inner.is_poisoned());
    let (status, _) = s.request("GET", "/api/frame/1", "");
    assert_eq!(status, 200);
    let c = s.app.cache.inner.lock().expect("the poison was cleared");
    // Emptied, then frame 1 added: frame 0's entry went with the possibly torn state.
    assert_eq!((c.map.len(), c.order.len()), (1, 1));
    assert_eq!(c.bytes, c.map[&1].len());
}
