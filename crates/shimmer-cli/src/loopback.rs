//! What the commands that serve a page to a browser (`annotate`, `watch`) share: a
//! `tiny_http` server on 127.0.0.1, its worker threads, the `Host`/`Origin` check and the
//! replies with their security headers.
//!
//! Requests whose `Host` (or `Origin`) is not this server's loopback address are refused
//! (403), so a web page elsewhere cannot reach the server through DNS rebinding. A handler
//! that panics (a bug) is answered 500 and its worker goes on ([`answer`] catches the
//! unwind); each command says in its own docs why its shared state survives that.

use std::io::Cursor;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use serde::Serialize;
use tiny_http::{Header, Request, Response, Server};

use crate::common::bad_input;

/// A whole reply, its body in memory.
pub type Reply = Response<Cursor<Vec<u8>>>;

/// A server listening on the loopback interface.
pub struct Loopback {
    /// The server.
    pub server: Arc<Server>,
    /// The port it listens on.
    pub port: u16,
    /// `host:port` values accepted in the `Host` header (and, after `http://`, `Origin`).
    pub hosts: Vec<String>,
}

impl Loopback {
    /// Listens on 127.0.0.1:`port`, a free port when `port` is `None`. A port that cannot
    /// be had (in use, say) is bad input naming it.
    pub fn listen(port: Option<u16>) -> anyhow::Result<Loopback> {
        let addr = format!("127.0.0.1:{}", port.unwrap_or(0));
        let server = Server::http(&addr).map_err(|e| match port {
            Some(p) => bad_input(format!("--port {p}: cannot listen on {addr}: {e}")),
            None => anyhow::anyhow!("cannot listen on {addr}: {e}"),
        })?;
        let port = server
            .server_addr()
            .to_ip()
            .map(|a| a.port())
            .context("the server has no IP address")?;
        Ok(Loopback {
            server: Arc::new(server),
            port,
            hosts: vec![format!("127.0.0.1:{port}"), format!("localhost:{port}")],
        })
    }

    /// The page's address, as printed for the user.
    pub fn url(&self) -> String {
        format!("http://127.0.0.1:{}/", self.port)
    }
}

/// Runs `workers` threads that hand each request to `handle` until `stop` is set; returns
/// when all are done.
pub fn serve<F>(server: Arc<Server>, workers: usize, stop: Arc<AtomicBool>, handle: F)
where
    F: Fn(Request) + Send + Sync + 'static,
{
    let handle = Arc::new(handle);
    let threads: Vec<_> = (0..workers)
        .map(|_| {
            let (server, stop, handle) = (server.clone(), stop.clone(), handle.clone());
            std::thread::spawn(move || {
                while !stop.load(Ordering::SeqCst) {
                    match server.recv_timeout(Duration::from_millis(200)) {
                        Ok(Some(req)) => {
                            // A client that hangs up before the answer is no concern of ours.
                            // Should answering itself panic, the request is dropped (tiny_http
                            // then sends 500) and this worker still goes on.
                            let _ = catch_unwind(AssertUnwindSafe(|| handle(req)));
                        }
                        Ok(None) => {}
                        Err(_) => break,
                    }
                }
            })
        })
        .collect();
    for t in threads {
        let _ = t.join();
    }
}

/// Answers `req` with what `route` makes of it; a route that panics (a bug) is answered 500.
pub fn answer(mut req: Request, route: impl FnOnce(&mut Request) -> Reply) -> std::io::Result<()> {
    let resp = catch_unwind(AssertUnwindSafe(|| route(&mut req))).unwrap_or_else(|_| {
        error(
            500,
            "internal error while answering this request (a bug in shimmer); the server goes on",
        )
    });
    req.respond(resp)
}

/// The 403 reply for a request whose `Host` or `Origin` is not one of `hosts`; `None` for
/// a request from the server's own page.
pub fn refuse_foreign(req: &Request, hosts: &[String]) -> Option<Reply> {
    let host_ok = header_value(req, "Host").is_some_and(|h| hosts.iter().any(|a| a == h));
    let origin_ok =
        header_value(req, "Origin").is_none_or(|o| hosts.iter().any(|a| o.strip_prefix("http://") == Some(a.as_str())));
    (!host_ok || !origin_ok).then(|| {
        error(
            403,
            "requests must come from this server's own page (Host/Origin mismatch)",
        )
    })
}

/// A header (name and value ASCII).
pub fn header(name: &str, value: &str) -> Header {
    Header::from_bytes(name.as_bytes(), value.as_bytes()).expect("ASCII header")
}

/// The security headers every reply carries, as `(name, value)`.
pub const SECURITY_HEADERS: [(&str, &str); 2] = [
    ("X-Content-Type-Options", "nosniff"),
    (
        "Content-Security-Policy",
        "default-src 'self'; img-src 'self' blob:; frame-ancestors 'none'",
    ),
];

/// A reply that must not be cached.
pub fn reply(status: u16, content_type: &str, body: Vec<u8>) -> Reply {
    reply_cached(status, content_type, body, "no-store")
}

/// A reply with this `Cache-Control`.
pub fn reply_cached(status: u16, content_type: &str, body: Vec<u8>, cache: &str) -> Reply {
    let mut r = Response::from_data(body)
        .with_status_code(status)
        .with_header(header("Content-Type", content_type))
        .with_header(header("Cache-Control", cache));
    for (name, value) in SECURITY_HEADERS {
        r = r.with_header(header(name, value));
    }
    r
}

/// A JSON reply.
pub fn json<T: Serialize>(status: u16, v: &T) -> Reply {
    reply(status, "application/json", serde_json::to_vec(v).expect("serialisable"))
}

/// `{"error": msg}` with this status.
pub fn error(status: u16, msg: impl Into<String>) -> Reply {
    json(status, &serde_json::json!({ "error": msg.into() }))
}

/// The value of the request's header `name` (case-insensitive), if any.
pub fn header_value<'a>(req: &'a Request, name: &str) -> Option<&'a str> {
    req.headers()
        .iter()
        .find(|h| h.field.as_str().as_str().eq_ignore_ascii_case(name))
        .map(|h| h.value.as_str())
}
