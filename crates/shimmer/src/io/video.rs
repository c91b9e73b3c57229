//! Video input through the `ffmpeg` and `ffprobe` programs (Debian package `ffmpeg`):
//! `ffprobe` reads the container's header and counts packets without decoding, `ffmpeg` pipes
//! raw grey frames (8 or 16 bits) to shimmer one at a time, so memory stays bounded.

use std::io::Read;
use std::path::Path;
use std::process::{Child, ChildStdout, Command, Stdio};

use ndarray::Array2;

use super::{BitDepth, Error, Result};
use crate::core::Image;

/// File extensions (lower case) read as videos.
pub const VIDEO_EXTENSIONS: &[&str] = &["mp4", "avi", "mov", "mkv", "ogg", "ogv", "webm", "m4v"];

/// Whether the `ffmpeg` and `ffprobe` programs can be run.
pub fn ffmpeg_available() -> bool {
    ["ffmpeg", "ffprobe"].iter().all(|p| {
        Command::new(p)
            .arg("-version")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    })
}

pub(crate) fn is_video_path(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| VIDEO_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

pub(crate) struct VideoProbe {
    pub width: usize,
    pub height: usize,
    pub frames: usize,
    pub fps: f64,
    pub codec: String,
    pub bit_depth: BitDepth,
}

fn video_err(path: &Path, reason: impl Into<String>) -> Error {
    Error::Video {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn first_line(bytes: &[u8]) -> String {
    let s = String::from_utf8_lossy(bytes);
    s.lines()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("no message")
        .trim()
        .to_string()
}

fn spawn_error(path: &Path, e: std::io::Error) -> Error {
    if e.kind() == std::io::ErrorKind::NotFound {
        Error::FfmpegMissing {
            path: path.to_path_buf(),
        }
    } else {
        Error::io(path, e)
    }
}

/// Reads size, frame count, frame rate and codec with `ffprobe`.
pub(crate) fn probe(path: &Path) -> Result<VideoProbe> {
    let out = Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-select_streams",
            "v:0",
            "-count_packets",
            "-show_entries",
        ])
        .arg("stream=width,height,r_frame_rate,nb_read_packets,codec_name,pix_fmt,bits_per_raw_sample")
        .args(["-of", "json"])
        .arg(path)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| spawn_error(path, e))?;
    if !out.status.success() {
        return Err(video_err(path, first_line(&out.stderr)));
    }
    parse_probe(path, &out.stdout)
}

/// Largest frame side accepted from ffprobe, as for `.flo` headers: a guard against absurd
/// values, so that a frame's byte count cannot overflow and its buffer stays allocatable.
const MAX_SIDE: usize = 1 << 16;

/// Reads ffprobe's JSON answer (see [`probe`]); `path` names the video in errors. Any byte
/// string gives a probe or an [`Error::Video`].
pub(crate) fn parse_probe(path: &Path, answer: &[u8]) -> Result<VideoProbe> {
    let v: serde_json::Value =
        serde_json::from_slice(answer).map_err(|e| video_err(path, format!("unreadable ffprobe answer: {e}")))?;
    let stream = v["streams"].get(0).ok_or_else(|| video_err(path, "no video stream"))?;
    let int = |k: &str| -> Option<usize> {
        stream[k]
            .as_u64()
            .map(|x| x as usize)
            .or_else(|| stream[k].as_str().and_then(|s| s.parse().ok()))
    };
    let (width, height) = int("width")
        .zip(int("height"))
        .filter(|&(w, h)| w > 0 && h > 0)
        .ok_or_else(|| video_err(path, "video stream without a frame size"))?;
    if width > MAX_SIDE || height > MAX_SIDE {
        return Err(video_err(
            path,
            format!("absurd frame size {width}×{height} (sides up to {MAX_SIDE} are read)"),
        ));
    }
    let frames = int("nb_read_packets")
        .filter(|&n| n > 0)
        .ok_or_else(|| video_err(path, "video stream holds no frame"))?;
    let fps = stream["r_frame_rate"]
        .as_str()
        .and_then(|r| {
            let (a, b) = r.split_once('/')?;
            let (a, b): (f64, f64) = (a.parse().ok()?, b.parse().ok()?);
            (b != 0.0).then(|| a / b)
        })
        // "nan/1", "1e999/1", "-30/1": unknown, as a missing rate is.
        .filter(|r| r.is_finite() && *r >= 0.0)
        .unwrap_or(0.0);
    let bits = int("bits_per_raw_sample").unwrap_or(8);
    let pix_fmt = stream["pix_fmt"].as_str().unwrap_or("");
    let deep = bits > 8
        || ["10le", "12le", "16le", "10be", "12be", "16be"]
            .iter()
            .any(|s| pix_fmt.ends_with(s));
    Ok(VideoProbe {
        width,
        height,
        frames,
        fps,
        codec: stream["codec_name"].as_str().unwrap_or("unknown").to_string(),
        bit_depth: if deep { BitDepth::Sixteen } else { BitDepth::Eight },
    })
}

/// A running ffmpeg that delivers raw grey frames.
pub(crate) struct VideoFrames {
    path: std::path::PathBuf,
    child: Child,
    stdout: ChildStdout,
    dim: (usize, usize),
    depth: BitDepth,
    buf: Vec<u8>,
}

impl VideoFrames {
    /// Starts decoding `count` frames from frame `first` (0-based).
    pub(crate) fn spawn(path: &Path, first: usize, count: usize, dim: (usize, usize), depth: BitDepth) -> Result<Self> {
        let pix = if depth == BitDepth::Sixteen { "gray16le" } else { "gray" };
        let select = format!("select=between(n\\,{}\\,{})", first, first + count - 1);
        let mut child = Command::new("ffmpeg")
            .args(["-nostdin", "-v", "error", "-i"])
            .arg(path)
            .args(["-map", "0:v:0", "-vf", &select, "-fps_mode", "passthrough", "-frames:v"])
            .arg(count.to_string())
            .args(["-f", "rawvideo", "-pix_fmt", pix, "-"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| spawn_error(path, e))?;
        let stdout = child.stdout.take().expect("stdout was piped");
        let bytes = dim.0 * dim.1 * if depth == BitDepth::Sixteen { 2 } else { 1 };
        Ok(VideoFrames {
            path: path.to_path_buf(),
            child,
            stdout,
            dim,
            depth,
            buf: vec![0; bytes],
        })
    }

    /// The next frame, `None` at the end of the stream.
    pub(crate) fn next_frame(&mut self) -> Result<Option<Image>> {
        let mut filled = 0;
        while filled < self.buf.len() {
            match self.stdout.read(&mut self.buf[filled..]) {
                Ok(0) => break,
                Ok(n) => filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(Error::io(&self.path, e)),
            }
        }
        if filled == 0 {
            let mut err = Vec::new();
            if let Some(mut s) = self.child.stderr.take() {
                let _ = s.read_to_end(&mut err);
            }
            let status = self.child.wait().map_err(|e| Error::io(&self.path, e))?;
            if !status.success() {
                return Err(video_err(&self.path, first_line(&err)));
            }
            return Ok(None);
        }
        if filled < self.buf.len() {
            return Err(video_err(&self.path, "ffmpeg delivered a partial frame"));
        }
        let (w, h) = self.dim;
        let data: Vec<f32> = match self.depth {
            BitDepth::Sixteen => self
                .buf
                .chunks_exact(2)
                .map(|b| f32::from(u16::from_le_bytes([b[0], b[1]])) / 257.0)
                .collect(),
            _ => self.buf.iter().map(|&b| f32::from(b)).collect(),
        };
        Ok(Some(Array2::from_shape_vec((h, w), data).expect("h × w pixels")))
    }
}

impl Drop for VideoFrames {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
