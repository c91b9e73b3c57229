//! The HTTP side of `shimmer annotate`: a `tiny_http` server on the loopback interface.
//!
//! Routes (nothing else is served; no route takes a file path from the client):
//! - `GET /`, `/app.js`, `/model.js`, `/app.css`: the page, shipped inside the binary;
//! - `GET /api/info`: the sequence (frames, size) and where saves go;
//! - `GET /api/state`: the tracks as last saved (or loaded), with a revision number;
//! - `GET /api/frame/{k}`: frame `k` (0-based in the selection) as an 8-bit grey PNG, 404
//!   outside `0 .. frames`;
//! - `POST /api/save`: `{"tracks": [...]}` (JSON, at most [`MAX_BODY`] bytes), validated
//!   (400 with `{"error": "..."}` when anything is wrong), then the keys file and GT.txt are
//!   written atomically.
//!
//! Requests whose `Host` (or `Origin`) is not this server's loopback address are refused
//! (403), so a web page elsewhere cannot reach the server through DNS rebinding; saves must be
//! `application/json`, which a cross-site form cannot send.
//!
//! One request cannot harm the next: a handler that panics (a bug) is answered 500 and the
//! worker goes on ([`handle`] catches the unwind), and the locks it held are taken back
//! rather than left poisoned. That is safe because of how the state changes: a save builds
//! the new annotations and writes both files before it touches the state, then replaces the
//! annotations and the revision together, so a panic at any point leaves the state as it was
//! (the frame cache, the only other shared thing, is emptied instead, see [`FrameCache`]).

use std::collections::{HashMap, VecDeque};
use std::io::{Cursor, Read};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use image::{ImageBuffer, ImageFormat, Luma};
use serde::Serialize;
use shimmer::io::mot::{write_mot, MotFile};
use shimmer::io::{write_bytes_atomic, Sequence};
use tiny_http::{Method, Request, Server};

use crate::loopback::{error, header_value, json, refuse_foreign, reply, reply_cached, Reply};

use super::model::{parse_save, Annotations, TrackDoc, DEFAULT_BOX};
use super::KeysFile;

/// Largest accepted body of a save, in bytes (a million keyframes fit).
pub const MAX_BODY: usize = 64 << 20;

/// Encoded frames kept in memory, in bytes.
const CACHE_BYTES: usize = 512 << 20;

const PAGE: &str = include_str!("page.html");
const APP_JS: &str = include_str!("app.js");
const MODEL_JS: &str = include_str!("model.js");
const APP_CSS: &str = include_str!("app.css");

/// What the server works on.
pub struct App {
    /// The frames.
    pub seq: Sequence,
    /// GT.txt.
    pub out: PathBuf,
    /// GT.txt.keys.json.
    pub keys_path: PathBuf,
    /// The keys file's header (sequence description), written with every save.
    pub keys_meta: KeysFile,
    /// Annotations as last saved or loaded, and their revision (0 = loaded, never saved);
    /// take it with [`App::state`].
    pub state: Mutex<(Annotations, u64)>,
    /// `host:port` values accepted in the `Host` header.
    pub hosts: Vec<String>,
    /// Encoded frames.
    pub cache: FrameCache,
}

impl App {
    /// The state, locked. A handler that panicked while holding the lock changed nothing
    /// (see the module docs), so a poisoned lock is taken back as it is.
    pub fn state(&self) -> MutexGuard<'_, (Annotations, u64)> {
        self.state.lock().unwrap_or_else(|poisoned| {
            self.state.clear_poison();
            poisoned.into_inner()
        })
    }
}

#[derive(Serialize)]
struct Info {
    input: String,
    out: String,
    keys: String,
    frames: usize,
    width: usize,
    height: usize,
    fps: Option<f64>,
    default_box: [f64; 2],
    max_body: usize,
}

#[derive(Serialize)]
struct State<'a> {
    revision: u64,
    tracks: &'a [TrackDoc],
}

/// Runs `workers` threads answering requests until `stop` is set; returns when all are done.
pub fn serve(app: Arc<App>, server: Arc<Server>, workers: usize, stop: Arc<AtomicBool>) {
    crate::loopback::serve(server, workers, stop, move |req| {
        let _ = handle(&app, req);
    });
}

/// Answers one request. A route that panics (a bug) is answered 500, and nothing it did
/// outlives it: see the module docs.
fn handle(app: &App, req: Request) -> std::io::Result<()> {
    crate::loopback::answer(req, |req| route(app, req))
}

fn route(app: &App, req: &mut Request) -> Reply {
    if let Some(refused) = refuse_foreign(req, &app.hosts) {
        return refused;
    }
    let path = req.url().split(['?', '#']).next().unwrap_or("").to_string();
    let method = req.method().clone();
    let get = method == Method::Get;
    match path.as_str() {
        "/" | "/index.html" if get => reply(200, "text/html; charset=utf-8", PAGE.into()),
        "/app.js" if get => reply(200, "text/javascript; charset=utf-8", APP_JS.into()),
        "/model.js" if get => reply(200, "text/javascript; charset=utf-8", MODEL_JS.into()),
        "/app.css" if get => reply(200, "text/css; charset=utf-8", APP_CSS.into()),
        "/api/info" if get => info(app),
        "/api/state" if get => {
            let st = app.state();
            json(
                200,
                &State {
                    revision: st.1,
                    tracks: &st.0.to_docs(),
                },
            )
        }
        "/api/save" if method == Method::Post => save(app, req),
        // Tests only: a handler with a bug, that panics while it holds the state lock.
        #[cfg(test)]
        "/api/test/panic" => {
            let _st = app.state();
            panic!("a test route that panics while holding the state lock");
        }
        p if get && p.starts_with("/api/frame/") => frame(app, &p["/api/frame/".len()..]),
        "/" | "/index.html" | "/app.js" | "/model.js" | "/app.css" | "/api/info" | "/api/state" | "/api/save" => {
            error(405, format!("{method} is not allowed on {path}"))
        }
        p if p.starts_with("/api/frame/") => error(405, format!("{method} is not allowed on {path}")),
        _ => error(404, format!("nothing at {path}")),
    }
}

fn info(app: &App) -> Reply {
    let (h, w) = app.seq.dim();
    let fps = match app.seq.source() {
        shimmer::io::SourceKind::Video { fps, .. } => Some(*fps),
        shimmer::io::SourceKind::Folder { .. } => None,
    };
    json(
        200,
        &Info {
            input: app.seq.path().display().to_string(),
            out: app.out.display().to_string(),
            keys: app.keys_path.display().to_string(),
            frames: app.seq.len(),
            width: w,
            height: h,
            fps,
            default_box: [DEFAULT_BOX.0, DEFAULT_BOX.1],
            max_body: MAX_BODY,
        },
    )
}

fn frame(app: &App, index: &str) -> Reply {
    let n = app.seq.len();
    let k = match index.parse::<usize>() {
        Ok(k) if index.bytes().all(|b| b.is_ascii_digit()) && k < n => k,
        _ => {
            return error(
                404,
                format!("no frame {index:?}: frames are 0 to {}", n.saturating_sub(1)),
            )
        }
    };
    match app.cache.get_or_encode(&app.seq, k) {
        // A frame never changes while the server runs.
        Ok(png) => reply_cached(200, "image/png", png.as_ref().clone(), "private, max-age=3600"),
        Err(e) => error(500, format!("cannot read frame {k}: {e}")),
    }
}

fn save(app: &App, req: &mut Request) -> Reply {
    let ct = header_value(req, "Content-Type").unwrap_or("");
    if ct.split(';').next().map(str::trim) != Some("application/json") {
        return error(415, "a save must be sent as application/json");
    }
    if req.body_length().is_some_and(|n| n > MAX_BODY) {
        return error(413, format!("body over the limit of {MAX_BODY} bytes"));
    }
    let mut body = Vec::new();
    if let Err(e) = req.as_reader().take(MAX_BODY as u64 + 1).read_to_end(&mut body) {
        return error(400, format!("cannot read the body: {e}"));
    }
    if body.len() > MAX_BODY {
        return error(413, format!("body over the limit of {MAX_BODY} bytes"));
    }
    let ann = match parse_save(&body, app.seq.len()) {
        Ok(a) => a,
        Err(e) => return error(400, e.0),
    };
    // The lock is held while the files are written, so that saves reach the disk in the order
    // of their revisions; the state changes only once both files are written.
    let mut st = app.state();
    match write_files(app, &ann) {
        Ok(rows) => {
            *st = (ann, st.1 + 1);
            json(
                200,
                &serde_json::json!({ "revision": st.1, "rows": rows, "out": app.out.display().to_string() }),
            )
        }
        Err(e) => error(500, format!("save failed: {}", crate::common::one_line(&e))),
    }
}

/// Writes the keys file, then GT.txt, each atomically; returns the number of GT rows.
pub fn write_files(app: &App, ann: &Annotations) -> anyhow::Result<usize> {
    let keys = app.keys_meta.with_tracks(ann.to_docs());
    let mut text = serde_json::to_vec_pretty(&keys)?;
    text.push(b'\n');
    write_bytes_atomic(&app.keys_path, &text)?;
    let rows = ann.gt_rows(app.seq.len());
    let n = rows.len();
    write_mot(&app.out, &MotFile::new(rows))?;
    Ok(n)
}

/// Encoded PNG frames, most recently used last, within [`CACHE_BYTES`]. Should a panic
/// leave its lock poisoned, it is emptied (it is only a cache) and goes on.
#[derive(Default)]
pub struct FrameCache {
    inner: Mutex<CacheInner>,
}

#[derive(Default)]
struct CacheInner {
    map: HashMap<usize, Arc<Vec<u8>>>,
    order: VecDeque<usize>,
    bytes: usize,
}

impl FrameCache {
    /// Frame `k` as PNG, from the cache or decoded and encoded now (outside the lock, so
    /// other requests go on meanwhile).
    pub fn get_or_encode(&self, seq: &Sequence, k: usize) -> anyhow::Result<Arc<Vec<u8>>> {
        if let Some(png) = self.get(k) {
            return Ok(png);
        }
        let png = Arc::new(encode_png(&seq.frame(k)?)?);
        self.insert(k, png.clone(), true);
        Ok(png)
    }

    /// The cache, locked; emptied if a panic left it poisoned (half-updated, perhaps).
    fn lock(&self) -> MutexGuard<'_, CacheInner> {
        self.inner.lock().unwrap_or_else(|poisoned| {
            self.inner.clear_poison();
            let mut c = poisoned.into_inner();
            *c = CacheInner::default();
            c
        })
    }

    fn get(&self, k: usize) -> Option<Arc<Vec<u8>>> {
        let mut c = self.lock();
        let png = c.map.get(&k).cloned()?;
        c.order.retain(|&j| j != k);
        c.order.push_back(k);
        Some(png)
    }

    /// Inserts a frame; with `evict`, older frames make room, otherwise a full cache refuses
    /// it (and says so by returning false).
    pub fn insert(&self, k: usize, png: Arc<Vec<u8>>, evict: bool) -> bool {
        let mut c = self.lock();
        if c.map.contains_key(&k) {
            return true;
        }
        while c.bytes + png.len() > CACHE_BYTES {
            if !evict {
                return false;
            }
            let Some(old) = c.order.pop_front() else { break };
            if let Some(p) = c.map.remove(&old) {
                c.bytes -= p.len();
            }
        }
        c.bytes += png.len();
        c.order.push_back(k);
        c.map.insert(k, png);
        true
    }
}

/// Decodes a video's frames once, in order, into the cache until it is full, so that moving
/// through a video does not start a decoder per frame (a folder's frames are read on demand).
/// Runs on its own thread until done or `stop`.
pub fn prefill(app: &Arc<App>, stop: Arc<AtomicBool>) {
    let app = app.clone();
    std::thread::spawn(move || {
        for (k, img) in app.seq.frames().enumerate() {
            if stop.load(Ordering::SeqCst) {
                break;
            }
            let Ok(png) = img.map_err(anyhow::Error::from).and_then(|i| encode_png(&i)) else {
                break; // a request for that frame reports the error
            };
            if !app.cache.insert(k, Arc::new(png), false) {
                break; // full
            }
        }
    });
}

/// An 8-bit grey PNG of an image (grey levels rounded and clamped to `0 ..= 255`).
pub fn encode_png(img: &shimmer::core::Image) -> anyhow::Result<Vec<u8>> {
    let (h, w) = img.dim();
    let px: Vec<u8> = img.iter().map(|&g| g.round().clamp(0.0, 255.0) as u8).collect();
    let buf: ImageBuffer<Luma<u8>, _> = ImageBuffer::from_raw(w as u32, h as u32, px).expect("h × w pixels");
    let mut out = Vec::new();
    buf.write_to(&mut Cursor::new(&mut out), ImageFormat::Png)?;
    Ok(out)
}

#[cfg(test)]
#[path = "server_tests.rs"]
mod tests;
