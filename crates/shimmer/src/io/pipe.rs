//! Frames from a pipe (issue 15): standard input as YUV4MPEG2 (`ffmpeg … -f yuv4mpegpipe -`),
//! or any format ffmpeg reads from a pipe, converted by an ffmpeg child process.
//!
//! A live source has no length and cannot be probed twice: the stream header gives the size,
//! frames are decoded as they arrive, and only the luma plane is kept (grey levels in
//! `[0, 255]`; samples of more than 8 bits are divided by `2^bits − 1` and scaled to 255).
//! `--frames START:END` skips and stops, `--crop` and `--scale` apply as for files.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use super::sequence::{resize_grey, scaled_dim, ReadOptions};
use super::{Error, Result};
use crate::core::Image;

/// The name a pipe is reported under in errors.
pub const STDIN_NAME: &str = "<stdin>";

/// Grey frames read from a YUV4MPEG2 stream.
pub struct PipeFrames {
    reader: Box<dyn BufRead + Send>,
    name: PathBuf,
    /// Stored `(width, height)` and bytes per sample.
    file_dim: (usize, usize),
    bytes: usize,
    max: f32,
    /// Bytes of the chroma planes after each luma plane.
    chroma: usize,
    opts: ReadOptions,
    out_dim: (usize, usize),
    /// Frames read from the stream so far (selected or not).
    read: usize,
    child: Option<Child>,
    done: bool,
}

impl std::fmt::Debug for PipeFrames {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PipeFrames")
            .field("name", &self.name)
            .field("file_dim", &self.file_dim)
            .finish_non_exhaustive()
    }
}

impl PipeFrames {
    /// Reads standard input: YUV4MPEG2 as it is when `format` is `None` or `"y4m"`, otherwise
    /// through `ffmpeg -f FORMAT -i pipe:0` (`format` `"auto"` lets ffmpeg guess).
    ///
    /// # Errors
    /// [`Error::Video`] for a stream that is not YUV4MPEG2 (naming what it starts with), a
    /// missing ffmpeg, or bad options.
    pub fn stdin(format: Option<&str>, opts: &ReadOptions) -> Result<Self> {
        let name = PathBuf::from(STDIN_NAME);
        match format {
            None | Some("y4m") | Some("yuv4mpegpipe") => {
                Self::from_reader(Box::new(BufReader::new(std::io::stdin())), &name, opts, None)
            }
            Some(fmt) => {
                if !super::ffmpeg_available() {
                    return Err(Error::Video {
                        path: name,
                        reason: format!(
                            "--input-format {fmt} needs the ffmpeg program, which is not installed \
                             (Debian: apt install ffmpeg); or pipe YUV4MPEG2 (-f yuv4mpegpipe)"
                        ),
                    });
                }
                let mut cmd = Command::new("ffmpeg");
                cmd.args(["-hide_banner", "-loglevel", "error", "-nostdin"]);
                if fmt != "auto" {
                    cmd.args(["-f", fmt]);
                }
                cmd.args([
                    "-i",
                    "pipe:0",
                    "-f",
                    "yuv4mpegpipe",
                    "-pix_fmt",
                    "gray",
                    "-strict",
                    "-1",
                    "pipe:1",
                ])
                .stdin(Stdio::inherit())
                .stdout(Stdio::piped())
                .stderr(Stdio::inherit());
                let mut child = cmd.spawn().map_err(|e| Error::Video {
                    path: name.clone(),
                    reason: format!("cannot start ffmpeg: {e}"),
                })?;
                let out = child.stdout.take().expect("piped");
                Self::from_reader(Box::new(BufReader::new(out)), &name, opts, Some(child))
            }
        }
    }

    /// Reads a YUV4MPEG2 stream from `reader` (`name` for errors).
    ///
    /// # Errors
    /// As [`PipeFrames::stdin`].
    pub fn from_reader(
        mut reader: Box<dyn BufRead + Send>,
        name: &Path,
        opts: &ReadOptions,
        child: Option<Child>,
    ) -> Result<Self> {
        let bad = |reason: String| Error::Video {
            path: name.to_path_buf(),
            reason,
        };
        let mut header = Vec::new();
        reader
            .read_until(b'\n', &mut header)
            .map_err(|e| bad(format!("cannot read: {e}")))?;
        if !header.starts_with(b"YUV4MPEG2") {
            let shown: String = String::from_utf8_lossy(&header[..header.len().min(16)])
                .escape_debug()
                .collect();
            return Err(bad(if header.is_empty() {
                "no data on the pipe".into()
            } else {
                format!(
                    "not a YUV4MPEG2 stream (it starts with \"{shown}\"): pipe ffmpeg's -f yuv4mpegpipe, or give \
                     --input-format (e.g. mpegts, h264, matroska) to have ffmpeg convert it"
                )
            }));
        }
        let text = String::from_utf8_lossy(&header).trim_end().to_string();
        let (mut w, mut h, mut colour) = (0usize, 0usize, "420jpeg".to_string());
        for tok in text.split(' ').skip(1) {
            let (tag, val) = tok.split_at(1);
            match tag {
                "W" => {
                    w = val
                        .parse()
                        .map_err(|_| bad(format!("bad width {val:?} in the header")))?
                }
                "H" => {
                    h = val
                        .parse()
                        .map_err(|_| bad(format!("bad height {val:?} in the header")))?
                }
                "C" => colour = val.to_string(),
                _ => {}
            }
        }
        if w == 0 || h == 0 {
            return Err(bad(format!("the header {text:?} gives no frame size")));
        }
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        // C420jpeg, C420paldv, C420mpeg2, C422, C444 (8 bits), C420p10, C444p12 … (more), Cmono.
        let (layout, rest) = colour.split_at(colour.len().min(3));
        let bits: u32 = match (colour.as_str(), rest.strip_prefix('p')) {
            ("mono", _) => 8,
            ("mono16", _) => 16,
            (_, Some(b)) if !b.is_empty() && b.bytes().all(|c| c.is_ascii_digit()) => {
                b.parse().map_err(|_| bad(format!("unknown colour space C{colour}")))?
            }
            _ if rest.bytes().all(|c| c.is_ascii_alphanumeric()) => 8,
            _ => return Err(bad(format!("unknown colour space C{colour}"))),
        };
        let chroma_samples = match (colour.starts_with("mono"), layout) {
            (true, _) => 0,
            (false, "420") => 2 * cw * ch,
            (false, "422") => 2 * cw * h,
            (false, "444") => 2 * w * h,
            _ => return Err(bad(format!("unknown colour space C{colour}"))),
        };
        if !(1..=16).contains(&bits) {
            return Err(bad(format!("unsupported {bits}-bit samples (C{colour})")));
        }
        let bytes = if bits > 8 { 2 } else { 1 };
        let file_dim = (w, h);
        let (cw_, ch_) = match opts.crop {
            Some(c) => {
                if c.x + c.w > w || c.y + c.h > h {
                    return Err(Error::BadOption {
                        path: name.to_path_buf(),
                        reason: format!("--crop {},{},{},{} lies outside the {w}×{h} frame", c.x, c.y, c.w, c.h),
                    });
                }
                (c.w, c.h)
            }
            None => file_dim,
        };
        Ok(PipeFrames {
            reader,
            name: name.to_path_buf(),
            file_dim,
            bytes,
            max: ((1u32 << bits) - 1) as f32,
            chroma: chroma_samples * bytes,
            opts: *opts,
            out_dim: scaled_dim((cw_, ch_), opts.scale),
            read: 0,
            child,
            done: false,
        })
    }

    /// The frames' `(height, width)` after crop and scale (what the pipeline sees).
    pub fn dim(&self) -> (usize, usize) {
        (self.out_dim.1, self.out_dim.0)
    }

    /// Reads the next frame of the stream, `None` at its end.
    fn next_raw(&mut self) -> Result<Option<Image>> {
        let bad = |reason: String| Error::Video {
            path: self.name.clone(),
            reason,
        };
        let mut line = Vec::new();
        let n = self
            .reader
            .read_until(b'\n', &mut line)
            .map_err(|e| bad(format!("cannot read frame {}: {e}", self.read)))?;
        if n == 0 {
            return Ok(None);
        }
        if !line.starts_with(b"FRAME") {
            return Err(bad(format!("frame {} does not start with FRAME", self.read)));
        }
        let (w, h) = self.file_dim;
        let mut luma = vec![0u8; w * h * self.bytes];
        self.reader.read_exact(&mut luma).map_err(|e| {
            bad(format!(
                "frame {} is cut short ({e}): the stream ended inside a frame",
                self.read
            ))
        })?;
        let mut skip = (&mut self.reader).take(self.chroma as u64);
        let skipped = std::io::copy(&mut skip, &mut std::io::sink())
            .map_err(|e| bad(format!("cannot read frame {}: {e}", self.read)))?;
        if skipped != self.chroma as u64 {
            return Err(bad(format!(
                "frame {} is cut short: the stream ended inside a frame",
                self.read
            )));
        }
        self.read += 1;
        let scale = 255.0 / self.max;
        let values: Vec<f32> = if self.bytes == 1 {
            luma.iter().map(|&v| f32::from(v) * scale).collect()
        } else {
            luma.chunks_exact(2)
                .map(|c| f32::from(u16::from_le_bytes([c[0], c[1]])) * scale)
                .collect()
        };
        Ok(Some(Image::from_shape_vec((h, w), values).expect("w × h samples")))
    }

    fn finish(&self, img: Image) -> Image {
        let img = match self.opts.crop {
            Some(c) => img.slice(ndarray::s![c.y..c.y + c.h, c.x..c.x + c.w]).to_owned(),
            None => img,
        };
        if self.opts.scale < 1.0 {
            resize_grey(&img, self.out_dim.0, self.out_dim.1)
        } else {
            img
        }
    }
}

impl Iterator for PipeFrames {
    type Item = Result<Image>;

    fn next(&mut self) -> Option<Result<Image>> {
        if self.done {
            return None;
        }
        loop {
            if self.opts.frames.end.is_some_and(|e| self.read >= e) {
                self.done = true;
                return None;
            }
            match self.next_raw() {
                Ok(Some(img)) => {
                    if self.read > self.opts.frames.start {
                        return Some(Ok(self.finish(img)));
                    }
                }
                Ok(None) => {
                    self.done = true;
                    // ffmpeg's own failure (bad input) ends its output: say so.
                    if let Some(mut c) = self.child.take() {
                        if let Ok(status) = c.wait() {
                            if !status.success() {
                                return Some(Err(Error::Video {
                                    path: self.name.clone(),
                                    reason: format!("ffmpeg could not read the pipe ({status})"),
                                }));
                            }
                        }
                    }
                    return None;
                }
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
    }
}

impl Drop for PipeFrames {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Writes frames as a YUV4MPEG2 stream (`C mono`, 8 bits, grey levels rounded and clamped):
/// what [`PipeFrames`] reads; for tests and for piping simulated frames.
pub fn write_y4m(out: &mut dyn Write, frames: &[Image], fps: u32) -> std::io::Result<()> {
    let (h, w) = frames.first().map_or((0, 0), Image::dim);
    writeln!(out, "YUV4MPEG2 W{w} H{h} F{fps}:1 Ip A1:1 Cmono")?;
    for f in frames {
        out.write_all(b"FRAME\n")?;
        let bytes: Vec<u8> = f.iter().map(|&g| g.round().clamp(0.0, 255.0) as u8).collect();
        out.write_all(&bytes)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(n: usize) -> Vec<Image> {
        (0..n)
            .map(|k| Image::from_shape_fn((6, 8), |(r, c)| ((r * 8 + c + k * 3) % 256) as f32))
            .collect()
    }

    fn read(bytes: Vec<u8>, opts: &ReadOptions) -> Result<Vec<Image>> {
        PipeFrames::from_reader(Box::new(std::io::Cursor::new(bytes)), Path::new("<t>"), opts, None)?.collect()
    }

    #[test]
    fn y4m_round_trips_and_options_apply() {
        let f = frames(5);
        let mut bytes = Vec::new();
        write_y4m(&mut bytes, &f, 25).unwrap();
        // Whole-number grey levels survive 8 bits exactly.
        assert_eq!(read(bytes.clone(), &ReadOptions::default()).unwrap(), f);
        let opts = ReadOptions {
            frames: "1:3".parse().unwrap(),
            crop: Some("2,1,4,3".parse().unwrap()),
            scale: 1.0,
        };
        let got = read(bytes, &opts).unwrap();
        assert_eq!(got.len(), 2);
        assert_eq!(got[0], f[1].slice(ndarray::s![1..4, 2..6]).to_owned());
    }

    #[test]
    fn colour_planes_are_skipped_and_bad_streams_named() {
        // 4:2:0, 8 bits: a 4 × 2 luma plane, then two 2 × 1 chroma planes.
        let mut s = b"YUV4MPEG2 W4 H2 F25:1 C420jpeg\nFRAME\n".to_vec();
        s.extend([10, 20, 30, 40, 50, 60, 70, 80, 1, 2, 3, 4]);
        s.extend(b"FRAME\n");
        s.extend([0; 12]);
        let got = read(s, &ReadOptions::default()).unwrap();
        assert_eq!(got.len(), 2);
        assert_eq!(
            got[0].as_slice().unwrap(),
            &[10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0]
        );
        // 10 bits, little-endian: 1023 is white.
        let mut s = b"YUV4MPEG2 W1 H1 C444p10\nFRAME\n".to_vec();
        s.extend([0xff, 0x03, 0, 0, 0, 0]);
        assert_eq!(read(s, &ReadOptions::default()).unwrap()[0][[0, 0]], 255.0);
        // Not a stream, a torn frame, an empty pipe.
        let e = read(b"\x89PNG\r\n".to_vec(), &ReadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("not a YUV4MPEG2 stream") && e.contains("--input-format"),
            "{e}"
        );
        let e = read(
            b"YUV4MPEG2 W4 H2 Cmono\nFRAME\n\x01\x02".to_vec(),
            &ReadOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("frame 0 is cut short"), "{e}");
        let e = read(Vec::new(), &ReadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("no data on the pipe"), "{e}");
    }
}
