//! The HTTP side of `shimmer watch`: a `tiny_http` server on the loopback interface
//! ([`crate::loopback`]: the `Host`/`Origin` check, a panicking route answered 500).
//!
//! Routes (nothing else is served; none takes a file path from the client):
//! - `GET /`, `/app.js`, `/app.css`: the page, shipped inside the binary;
//! - `GET /state.json`: the [`State`](super::view::State) of the shown frame;
//! - `GET /frame.jpg`: the shown frame alone (404 before the first is final);
//! - `GET /stream.mjpg`: the annotated frames as they become final, as an MJPEG stream
//!   (`multipart/x-mixed-replace`, one JPEG a part). Each JPEG is followed at once by the
//!   boundary and the next part's head (`Content-Type` only: its length is not known yet),
//!   because chromium shows a part only once the next part's head is complete (measured:
//!   with the boundary alone after it, a frame stayed hidden until the next one came). The
//!   stream ends, after its last frame, without a closing delimiter (the last, empty part
//!   is left open, which browsers drop). A stream sends the newest frame whenever it is
//!   ready for one, so a slow client skips frames rather than make the server queue them;
//!   it ends after the last frame once the input has ended. Each stream has a thread of its
//!   own, at most [`MAX_STREAMS`] at once (more: 503).
//!
//! Why MJPEG and not JPEG over a WebSocket: an `<img>` element plays it with no script,
//! `tiny_http` serves it without a WebSocket implementation (no new crate), and it has the
//! one property a live view needs, the newest frame replacing the last; the state goes
//! beside it as small JSON polled by the page.
//!
//! The view is changed only by whole values (see [`View::lock`]), so a route that panics
//! leaves nothing half done.

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use tiny_http::{Method, Request};

use super::view::View;
use crate::loopback::{error, json, refuse_foreign, reply, Reply, SECURITY_HEADERS};

/// Streams open at once; a further one is answered 503 (each holds a thread).
pub const MAX_STREAMS: usize = 8;
/// The multipart boundary of `/stream.mjpg`.
pub const BOUNDARY: &str = "shimmerframe";

const PAGE: &str = include_str!("page.html");
const APP_JS: &str = include_str!("app.js");
const APP_CSS: &str = include_str!("app.css");

/// What the server works on.
pub struct App {
    /// The latest frame and state.
    pub view: Arc<View>,
    /// `host:port` values accepted in the `Host` header.
    pub hosts: Vec<String>,
    /// Set when the server stops: open streams end.
    pub stop: Arc<AtomicBool>,
}

/// Answers one request: the stream on a thread of its own, the rest here.
pub fn handle(app: &Arc<App>, req: Request) {
    let path = req.url().split(['?', '#']).next().unwrap_or("").to_string();
    if path == "/stream.mjpg" && *req.method() == Method::Get && refuse_foreign(&req, &app.hosts).is_none() {
        let opened = {
            let mut l = app.view.lock();
            (l.streams < MAX_STREAMS).then(|| {
                l.streams += 1;
                l.viewers += 1;
            })
        };
        if opened.is_none() {
            let _ = req.respond(error(503, format!("at most {MAX_STREAMS} streams at once")));
            return;
        }
        let app = app.clone();
        std::thread::spawn(move || {
            // A client gone, or a bug: the stream ends, the count goes down either way.
            let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| stream(&app, req)));
            app.view.change(|l| l.streams -= 1);
        });
        return;
    }
    let _ = crate::loopback::answer(req, |req| route(app, req));
}

fn route(app: &App, req: &mut Request) -> Reply {
    if let Some(refused) = refuse_foreign(req, &app.hosts) {
        return refused;
    }
    let path = req.url().split(['?', '#']).next().unwrap_or("").to_string();
    let method = req.method().clone();
    if method != Method::Get {
        return match path.as_str() {
            "/" | "/index.html" | "/app.js" | "/app.css" | "/state.json" | "/frame.jpg" | "/stream.mjpg" => {
                error(405, format!("{method} is not allowed on {path}"))
            }
            _ => error(404, format!("nothing at {path}")),
        };
    }
    match path.as_str() {
        "/" | "/index.html" => {
            app.view.change(|l| {
                l.page_served = true;
                l.viewers += 1;
            });
            reply(200, "text/html; charset=utf-8", PAGE.into())
        }
        "/app.js" => reply(200, "text/javascript; charset=utf-8", APP_JS.into()),
        // Asked for by browsers; nothing to show, and no error in the page's console.
        "/favicon.ico" => reply(204, "image/x-icon", Vec::new()),
        "/app.css" => reply(200, "text/css; charset=utf-8", APP_CSS.into()),
        "/state.json" => {
            let mut l = app.view.lock();
            l.viewers += 1;
            if l.state.finished || l.state.error.is_some() {
                l.end_state_served = true;
            }
            json(200, &l.state)
        }
        "/frame.jpg" => {
            let jpeg = {
                let mut l = app.view.lock();
                l.viewers += 1;
                l.jpeg.clone()
            };
            match jpeg {
                Some(j) => reply(200, "image/jpeg", j.as_ref().clone()),
                None => error(404, "no frame is final yet"),
            }
        }
        // The stream is answered by `handle`; here only when the route check above refused it.
        _ => error(404, format!("nothing at {path}")),
    }
}

/// The body of a streamed reply: chunked for HTTP/1.1 (one chunk a part, flushed), plain
/// until the connection closes for HTTP/1.0.
struct Body {
    out: Box<dyn Write + Send>,
    chunked: bool,
}

impl Body {
    fn send(&mut self, parts: &[&[u8]]) -> std::io::Result<()> {
        if self.chunked {
            let len: usize = parts.iter().map(|p| p.len()).sum();
            write!(self.out, "{len:x}\r\n")?;
        }
        for p in parts {
            self.out.write_all(p)?;
        }
        if self.chunked {
            self.out.write_all(b"\r\n")?;
        }
        self.out.flush()
    }

    fn end(mut self) -> std::io::Result<()> {
        if self.chunked {
            self.out.write_all(b"0\r\n\r\n")?;
        }
        self.out.flush()
    }
}

/// Writes `/stream.mjpg` until the input has ended and its last frame is sent, the client
/// hangs up, or the server stops.
fn stream(app: &App, req: Request) -> std::io::Result<()> {
    let chunked = *req.http_version() >= (1, 1);
    let mut head = format!(
        "HTTP/1.{} 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary={BOUNDARY}\r\nCache-Control: no-store\r\n",
        if chunked { 1 } else { 0 }
    );
    for (name, value) in SECURITY_HEADERS {
        head.push_str(&format!("{name}: {value}\r\n"));
    }
    head.push_str(if chunked {
        "Transfer-Encoding: chunked\r\n\r\n"
    } else {
        "Connection: close\r\n\r\n"
    });
    let mut body = Body {
        out: req.into_writer(),
        chunked,
    };
    body.out.write_all(head.as_bytes())?;
    let next_head = format!("--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n\r\n");
    body.send(&[next_head.as_bytes()])?;
    let mut sent = 0u64;
    loop {
        let (jpeg, number, ended) = {
            let mut l = app.view.lock();
            while l.state.jpeg == sent
                && !(l.state.finished || l.state.error.is_some())
                && !app.stop.load(Ordering::SeqCst)
            {
                l = app.view.wait(l, Duration::from_millis(200));
            }
            let ended = l.state.finished || l.state.error.is_some() || app.stop.load(Ordering::SeqCst);
            (l.jpeg.clone(), l.state.jpeg, ended)
        };
        if number > sent {
            if let Some(j) = jpeg {
                body.send(&[&j, b"\r\n", next_head.as_bytes()])?;
            }
            sent = number;
        }
        if ended && app.view.lock().state.jpeg == sent {
            break;
        }
    }
    if !app.stop.load(Ordering::SeqCst) {
        app.view.change(|l| l.end_frame_streamed = true);
    }
    body.end()
}
