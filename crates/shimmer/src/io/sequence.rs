use std::path::{Path, PathBuf};
use std::str::FromStr;

use image::{imageops, ImageBuffer, Luma};
use ndarray::{s, Array2};
use serde::Serialize;

use super::image_file::{read_dimensions, read_image};
use super::natsort::natural_cmp;
use super::video::{self, VideoFrames, VideoProbe};
use super::{BitDepth, Error, Result};
use crate::core::Image;

/// File extensions (lower case) taken as frames in a folder; other files are skipped.
pub const IMAGE_EXTENSIONS: &[&str] = &["png", "tif", "tiff", "jpg", "jpeg"];

/// A range of frames, 0-based, end exclusive: `START:END`, `START:` or `:END`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct FrameRange {
    /// First frame taken.
    pub start: usize,
    /// One past the last frame taken; `None` for "to the end".
    pub end: Option<usize>,
}

impl FromStr for FrameRange {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let (a, b) = s
            .split_once(':')
            .ok_or_else(|| format!("{s:?} is not START:END (0-based, END exclusive; either may be left out)"))?;
        let num = |t: &str| -> std::result::Result<Option<usize>, String> {
            let t = t.trim();
            if t.is_empty() {
                Ok(None)
            } else {
                t.parse().map(Some).map_err(|_| format!("{t:?} is not a frame number"))
            }
        };
        let range = FrameRange {
            start: num(a)?.unwrap_or(0),
            end: num(b)?,
        };
        if let Some(end) = range.end {
            if end <= range.start {
                return Err(format!("empty frame range {s:?}: END must be greater than START"));
            }
        }
        Ok(range)
    }
}

/// A crop rectangle in the file's pixels: `X,Y,W,H` (left, top, width, height).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Crop {
    /// Left column.
    pub x: usize,
    /// Top row.
    pub y: usize,
    /// Width (> 0).
    pub w: usize,
    /// Height (> 0).
    pub h: usize,
}

impl FromStr for Crop {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        let nums: Option<Vec<usize>> = parts.iter().map(|p| p.parse().ok()).collect();
        match nums.as_deref() {
            Some(&[x, y, w, h]) if w > 0 && h > 0 => Ok(Crop { x, y, w, h }),
            Some(&[_, _, _, _]) => Err(format!("crop {s:?} has zero width or height")),
            _ => Err(format!("{s:?} is not X,Y,W,H (four whole numbers of pixels)")),
        }
    }
}

/// How to read a sequence: which frames, what crop, what scale. Applied in that order: frames
/// are selected, cropped in the file's pixels, then downscaled.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReadOptions {
    /// Frames to take (default: all).
    pub frames: FrameRange,
    /// Crop (default: none).
    pub crop: Option<Crop>,
    /// Downscale factor in `(0, 1]` (default 1: none). Sizes are rounded to whole pixels;
    /// resampling uses a triangle (bilinear) filter widened to the scale, so it averages.
    pub scale: f64,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            frames: FrameRange::default(),
            crop: None,
            scale: 1.0,
        }
    }
}

/// Where a sequence's frames come from.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceKind {
    /// A folder of image files, in natural order of their names.
    Folder {
        /// The frame files taken (after `--frames`).
        files: Vec<PathBuf>,
    },
    /// A video decoded by ffmpeg.
    Video {
        /// Frames per second, as the container states it.
        fps: f64,
        /// The codec's name.
        codec: String,
    },
}

/// What a sequence is, as `shimmer info` reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SequenceInfo {
    /// The input path.
    pub path: PathBuf,
    /// `"folder"` or `"video"`.
    pub kind: &'static str,
    /// Frames in the input.
    pub total_frames: usize,
    /// Frames selected by `--frames`.
    pub frames: usize,
    /// Width of the frames as stored.
    pub file_width: usize,
    /// Height of the frames as stored.
    pub file_height: usize,
    /// Width after crop and scale (what the pipeline sees).
    pub width: usize,
    /// Height after crop and scale.
    pub height: usize,
    /// Bits per sample of the stored frames.
    pub bit_depth: u32,
    /// Frames per second (videos only).
    pub fps: Option<f64>,
}

/// A sequence of grey frames from a folder or a video, read lazily: opening reads headers
/// only (every frame's, for a folder, to find size mismatches early; the container's, for a
/// video), and frames are decoded as they are iterated.
#[derive(Debug, Clone)]
pub struct Sequence {
    path: PathBuf,
    source: SourceKind,
    opts: ReadOptions,
    total: usize,
    first: usize,
    len: usize,
    file_dim: (usize, usize),
    out_dim: (usize, usize),
    bit_depth: BitDepth,
}

impl Sequence {
    /// Opens a folder of frames or a video file.
    pub fn open(path: &Path, opts: &ReadOptions) -> Result<Self> {
        let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
        let bad = |reason: String| Error::BadOption {
            path: path.to_path_buf(),
            reason,
        };
        if !(opts.scale > 0.0 && opts.scale <= 1.0) {
            return Err(bad(format!("--scale {} must lie in (0, 1]", opts.scale)));
        }
        let (source, total, file_dim, bit_depth, probe_files) = if meta.is_dir() {
            let files = list_frames(path)?;
            let first = read_image(&files[0])?;
            let (h, w) = first.image.dim();
            (
                SourceKind::Folder { files: vec![] },
                files.len(),
                (w, h),
                first.bit_depth,
                Some(files),
            )
        } else if video::is_video_path(path) {
            let VideoProbe {
                width,
                height,
                frames,
                fps,
                codec,
                bit_depth,
            } = video::probe(path)?;
            (
                SourceKind::Video { fps, codec },
                frames,
                (width, height),
                bit_depth,
                None,
            )
        } else {
            return Err(Error::UnknownInput {
                path: path.to_path_buf(),
            });
        };
        let first = opts.frames.start;
        let end = opts.frames.end.unwrap_or(total);
        if first >= total || end > total {
            return Err(bad(format!(
                "--frames {}:{} lies past the end: the input has {total} frame(s), numbered 0 to {}",
                first,
                opts.frames.end.map_or(String::new(), |e| e.to_string()),
                total.saturating_sub(1)
            )));
        }
        let source = match (source, probe_files) {
            (SourceKind::Folder { .. }, Some(files)) => {
                let taken = files[first..end].to_vec();
                check_sizes(&files[0], &taken, file_dim)?;
                SourceKind::Folder { files: taken }
            }
            (s, _) => s,
        };
        let (cw, ch) = match opts.crop {
            Some(c) => {
                if c.x + c.w > file_dim.0 || c.y + c.h > file_dim.1 {
                    return Err(bad(format!(
                        "--crop {},{},{},{} lies outside the {}×{} frame",
                        c.x, c.y, c.w, c.h, file_dim.0, file_dim.1
                    )));
                }
                (c.w, c.h)
            }
            None => file_dim,
        };
        let out_dim = (scaled(cw, opts.scale), scaled(ch, opts.scale));
        Ok(Sequence {
            path: path.to_path_buf(),
            source,
            opts: *opts,
            total,
            first,
            len: end - first,
            file_dim,
            out_dim,
            bit_depth,
        })
    }

    /// The input path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Number of frames selected.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no frame is selected (never true for an opened sequence).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// `(rows, cols)` of the frames the pipeline sees (after crop and scale).
    pub fn dim(&self) -> (usize, usize) {
        (self.out_dim.1, self.out_dim.0)
    }

    /// The source of the frames.
    pub fn source(&self) -> &SourceKind {
        &self.source
    }

    /// The reading options in force.
    pub fn options(&self) -> &ReadOptions {
        &self.opts
    }

    /// A description of the sequence.
    pub fn info(&self) -> SequenceInfo {
        SequenceInfo {
            path: self.path.clone(),
            kind: match self.source {
                SourceKind::Folder { .. } => "folder",
                SourceKind::Video { .. } => "video",
            },
            total_frames: self.total,
            frames: self.len,
            file_width: self.file_dim.0,
            file_height: self.file_dim.1,
            width: self.out_dim.0,
            height: self.out_dim.1,
            bit_depth: self.bit_depth.bits(),
            fps: match self.source {
                SourceKind::Video { fps, .. } => Some(fps),
                SourceKind::Folder { .. } => None,
            },
        }
    }

    /// Fails with [`Error::TooFewFrames`] unless at least `needed` frames are selected.
    pub fn require_frames(&self, needed: usize) -> Result<()> {
        if self.len < needed {
            return Err(Error::TooFewFrames {
                path: self.path.clone(),
                found: self.len,
                needed,
            });
        }
        Ok(())
    }

    /// The files behind the frames (folders only; empty for a video).
    pub fn files(&self) -> &[PathBuf] {
        match &self.source {
            SourceKind::Folder { files } => files,
            SourceKind::Video { .. } => &[],
        }
    }

    /// The selected frames, decoded one at a time, in order.
    pub fn frames(&self) -> Frames<'_> {
        self.frames_from(0)
    }

    /// The selected frames from frame `k` of the selection on (none when `k` is past the
    /// last), decoded one at a time, in order; the frames before `k` are not read (a video's
    /// decoder starts at frame `k`).
    pub fn frames_from(&self, k: usize) -> Frames<'_> {
        let k = k.min(self.len);
        let inner = match &self.source {
            SourceKind::Folder { files } => FramesInner::Folder(files[k.min(files.len())..].iter()),
            SourceKind::Video { .. } => FramesInner::Video {
                frames: None,
                started: false,
            },
        };
        Frames {
            seq: self,
            inner,
            done: k,
        }
    }

    /// Every selected frame, in memory.
    pub fn read_all(&self) -> Result<Vec<Image>> {
        self.frames().collect()
    }

    /// Frame `k` of the selection (0-based within it). For a video this starts a decoder
    /// for that one frame: iterate with [`Sequence::frames`] to read many.
    pub fn frame(&self, k: usize) -> Result<Image> {
        if k >= self.len {
            return Err(Error::BadOption {
                path: self.path.clone(),
                reason: format!("frame {k} requested, but only {} are selected", self.len),
            });
        }
        match &self.source {
            SourceKind::Folder { files } => self.finish(read_image(&files[k])?.image, &files[k]),
            SourceKind::Video { .. } => {
                let mut it = VideoFrames::spawn(&self.path, self.first + k, 1, self.file_dim, self.bit_depth)?;
                let img = it.next_frame()?.ok_or_else(|| Error::Video {
                    path: self.path.clone(),
                    reason: format!("ffmpeg delivered no frame {}", self.first + k),
                })?;
                self.finish(img, &self.path)
            }
        }
    }

    /// Crop, scale and size check of a decoded frame.
    fn finish(&self, img: Image, file: &Path) -> Result<Image> {
        let (h, w) = img.dim();
        if (w, h) != self.file_dim {
            let first = self.files().first().cloned().unwrap_or_else(|| self.path.clone());
            return Err(Error::SizeMismatch {
                path: file.to_path_buf(),
                first,
                expected_w: self.file_dim.0,
                expected_h: self.file_dim.1,
                found_w: w,
                found_h: h,
            });
        }
        let img = match self.opts.crop {
            Some(c) => img.slice(s![c.y..c.y + c.h, c.x..c.x + c.w]).to_owned(),
            None => img,
        };
        Ok(if self.opts.scale < 1.0 {
            resize(&img, self.out_dim.0, self.out_dim.1)
        } else {
            img
        })
    }
}

/// The label images (masks) of a folder, one per frame, selected, cropped and scaled as `opts`
/// says for the frames they annotate: labels are read by [`super::read_labels`] and
/// downscaled by nearest neighbour (labels are not averaged).
pub fn read_label_folder(dir: &Path, opts: &ReadOptions) -> Result<Vec<Array2<u32>>> {
    let unscaled = ReadOptions { scale: 1.0, ..*opts };
    let seq = Sequence::open(dir, &unscaled)?;
    if seq.files().is_empty() {
        return Err(Error::BadOption {
            path: dir.to_path_buf(),
            reason: "masks must be a folder of PNG/TIFF images".into(),
        });
    }
    let (h, w) = seq.dim();
    let out = (scaled(w, opts.scale), scaled(h, opts.scale));
    seq.files()
        .iter()
        .map(|f| {
            let l = super::read_labels(f)?;
            let (fh, fw) = l.dim();
            if (fw, fh) != seq.file_dim {
                return Err(Error::SizeMismatch {
                    path: f.clone(),
                    first: seq.files()[0].clone(),
                    expected_w: seq.file_dim.0,
                    expected_h: seq.file_dim.1,
                    found_w: fw,
                    found_h: fh,
                });
            }
            let l = match opts.crop {
                Some(c) => l.slice(s![c.y..c.y + c.h, c.x..c.x + c.w]).to_owned(),
                None => l,
            };
            Ok(if out == (w, h) {
                l
            } else {
                // Nearest neighbour: output pixel centre (c + 0.5)·w/W − 0.5, rounded.
                Array2::from_shape_fn((out.1, out.0), |(r, c)| {
                    let src =
                        |i: usize, n: usize, m: usize| (((i as f64 + 0.5) * n as f64 / m as f64) as usize).min(n - 1);
                    l[[src(r, h, out.1), src(c, w, out.0)]]
                })
            })
        })
        .collect()
}

/// `(w, h)` scaled by `f` as frames are ([`ReadOptions::scale`]).
pub(super) fn scaled_dim((w, h): (usize, usize), f: f64) -> (usize, usize) {
    (scaled(w, f), scaled(h, f))
}

/// A grey image resampled to `w × h` as frames are ([`ReadOptions::scale`]).
pub(super) fn resize_grey(img: &Image, w: usize, h: usize) -> Image {
    resize(img, w, h)
}

fn scaled(n: usize, f: f64) -> usize {
    ((n as f64 * f).round() as usize).max(1)
}

fn resize(img: &Image, w: usize, h: usize) -> Image {
    let (ih, iw) = img.dim();
    // `image` clamps f32 samples to [0, 1] when it resamples: work in that range.
    let buf: ImageBuffer<Luma<f32>, Vec<f32>> =
        ImageBuffer::from_raw(iw as u32, ih as u32, img.iter().map(|g| g / 255.0).collect()).expect("h × w pixels");
    let out = imageops::resize(&buf, w as u32, h as u32, imageops::FilterType::Triangle);
    Array2::from_shape_vec((h, w), out.into_raw().into_iter().map(|g| g * 255.0).collect()).expect("h × w pixels")
}

/// The image files of a folder in natural order.
fn list_frames(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
        })
        .collect();
    if files.is_empty() {
        return Err(Error::EmptyFolder {
            path: dir.to_path_buf(),
        });
    }
    files.sort_by(|a, b| {
        natural_cmp(
            &a.file_name().unwrap().to_string_lossy(),
            &b.file_name().unwrap().to_string_lossy(),
        )
    });
    Ok(files)
}

/// Checks the header of every frame against the first frame's size.
fn check_sizes(first: &Path, files: &[PathBuf], (w, h): (usize, usize)) -> Result<()> {
    for f in files {
        let (fw, fh) = read_dimensions(f)?;
        if (fw, fh) != (w, h) {
            return Err(Error::SizeMismatch {
                path: f.clone(),
                first: first.to_path_buf(),
                expected_w: w,
                expected_h: h,
                found_w: fw,
                found_h: fh,
            });
        }
    }
    Ok(())
}

/// Iterator over a sequence's frames (see [`Sequence::frames`]).
pub struct Frames<'a> {
    seq: &'a Sequence,
    inner: FramesInner<'a>,
    done: usize,
}

enum FramesInner<'a> {
    Folder(std::slice::Iter<'a, PathBuf>),
    Video { frames: Option<VideoFrames>, started: bool },
}

impl Iterator for Frames<'_> {
    type Item = Result<Image>;

    fn next(&mut self) -> Option<Result<Image>> {
        if self.done >= self.seq.len {
            return None;
        }
        let item = match &mut self.inner {
            FramesInner::Folder(files) => {
                let f = files.next()?;
                read_image(f).and_then(|img| self.seq.finish(img.image, f))
            }
            FramesInner::Video { frames, started } => {
                if !*started {
                    *started = true;
                    match VideoFrames::spawn(
                        &self.seq.path,
                        self.seq.first + self.done,
                        self.seq.len - self.done,
                        self.seq.file_dim,
                        self.seq.bit_depth,
                    ) {
                        Ok(v) => *frames = Some(v),
                        Err(e) => {
                            self.done = self.seq.len;
                            return Some(Err(e));
                        }
                    }
                }
                let v = frames.as_mut()?;
                match v.next_frame() {
                    Ok(Some(img)) => self.seq.finish(img, &self.seq.path),
                    Ok(None) => Err(Error::Video {
                        path: self.seq.path.clone(),
                        reason: format!(
                            "ffmpeg stopped after {} frame(s), but the container announced {}",
                            self.seq.first + self.done,
                            self.seq.total
                        ),
                    }),
                    Err(e) => Err(e),
                }
            }
        };
        self.done += 1;
        if item.is_err() {
            self.done = self.seq.len;
        }
        Some(item)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = self.seq.len - self.done;
        (n, Some(n))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::write_png;

    fn folder(n: usize, dim: (usize, usize)) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        for k in 0..n {
            let img = Array2::from_elem(dim, k as f32);
            write_png(&dir.path().join(format!("f{k}.png")), &img, BitDepth::Eight).unwrap();
        }
        dir
    }

    #[test]
    fn label_folders_select_crop_and_scale_by_nearest_neighbour() {
        // Three 6 × 4 (w × h) masks; frame k has label k + 1 in its left half, 300 (16-bit) in
        // the right half of the last one.
        let dir = tempfile::tempdir().unwrap();
        for k in 0..3u32 {
            let m = Array2::from_shape_fn((4, 6), |(_, c)| {
                if c < 3 {
                    k + 1
                } else if k == 2 {
                    300
                } else {
                    0
                }
            });
            crate::io::write_label_png(&dir.path().join(format!("{k:05}.png")), &m).unwrap();
        }
        let opts = ReadOptions {
            frames: FrameRange { start: 1, end: None },
            crop: Some(Crop { x: 1, y: 0, w: 4, h: 4 }),
            scale: 0.5,
        };
        let l = read_label_folder(dir.path(), &opts).unwrap();
        // Frames 1 and 2, cropped to columns 1..5, halved to 2 × 2 (columns 2 and 4, rows 1 and 3):
        // nearest neighbour keeps labels whole (no averaged values).
        assert_eq!(l.len(), 2);
        assert_eq!(l[0], ndarray::array![[2u32, 0], [2, 0]]);
        assert_eq!(l[1], ndarray::array![[3u32, 300], [3, 300]]);
    }

    #[test]
    fn parses_ranges_and_crops() {
        assert_eq!(
            "2:5".parse::<FrameRange>().unwrap(),
            FrameRange { start: 2, end: Some(5) }
        );
        assert_eq!(
            ":5".parse::<FrameRange>().unwrap(),
            FrameRange { start: 0, end: Some(5) }
        );
        assert_eq!("3:".parse::<FrameRange>().unwrap(), FrameRange { start: 3, end: None });
        assert!("5:5".parse::<FrameRange>().is_err());
        assert!("a:b".parse::<FrameRange>().is_err());
        assert_eq!("1,2,3,4".parse::<Crop>().unwrap(), Crop { x: 1, y: 2, w: 3, h: 4 });
        assert!("1,2,0,4".parse::<Crop>().is_err());
        assert!("1,2,3".parse::<Crop>().is_err());
    }

    #[test]
    fn folder_in_natural_order_with_selection_crop_and_scale() {
        let dir = folder(12, (8, 10));
        std::fs::write(dir.path().join("notes.txt"), "not a frame").unwrap();
        let seq = Sequence::open(dir.path(), &ReadOptions::default()).unwrap();
        assert_eq!(seq.len(), 12);
        let values: Vec<f32> = seq.frames().map(|f| f.unwrap()[[0, 0]]).collect();
        assert_eq!(values, (0..12).map(|k| k as f32).collect::<Vec<_>>());
        let opts = ReadOptions {
            frames: "9:11".parse().unwrap(),
            crop: Some("2,1,6,4".parse().unwrap()),
            scale: 0.5,
        };
        let seq = Sequence::open(dir.path(), &opts).unwrap();
        assert_eq!((seq.len(), seq.dim()), (2, (2, 3)));
        let f = seq.frame(1).unwrap();
        assert_eq!(f.dim(), (2, 3));
        // A constant image stays constant through a normalised resampling filter (f32 sums).
        assert!(f.iter().all(|&g| (g - 10.0).abs() < 1e-4), "{f:?}");
    }

    #[test]
    fn bad_folders_and_options_are_named_errors() {
        let dir = tempfile::tempdir().unwrap();
        let e = Sequence::open(dir.path(), &ReadOptions::default()).unwrap_err();
        assert!(matches!(e, Error::EmptyFolder { .. }), "{e}");
        let e = Sequence::open(&dir.path().join("nope"), &ReadOptions::default()).unwrap_err();
        assert!(matches!(e, Error::NotFound { .. }), "{e}");

        let dir = folder(3, (8, 10));
        write_png(&dir.path().join("f10.png"), &Array2::zeros((9, 10)), BitDepth::Eight).unwrap();
        let e = Sequence::open(dir.path(), &ReadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("f10.png") && e.contains("10×9") && e.contains("10×8"), "{e}");

        let dir = folder(3, (8, 10));
        let opts = |frames: &str, crop: Option<&str>| ReadOptions {
            frames: frames.parse().unwrap(),
            crop: crop.map(|c| c.parse().unwrap()),
            scale: 1.0,
        };
        let e = Sequence::open(dir.path(), &opts("2:4", None)).unwrap_err().to_string();
        assert!(e.contains("past the end") && e.contains("3 frame"), "{e}");
        let e = Sequence::open(dir.path(), &opts(":", Some("5,0,6,8")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("outside the 10×8 frame"), "{e}");
        let seq = Sequence::open(dir.path(), &opts("2:", None)).unwrap();
        let e = seq.require_frames(2).unwrap_err().to_string();
        assert!(e.contains("1 frame(s) selected") && e.contains("at least 2"), "{e}");
    }

    #[test]
    fn undecodable_image_among_frames_is_an_error() {
        let dir = folder(2, (8, 8));
        std::fs::write(dir.path().join("f5.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
        let e = Sequence::open(dir.path(), &ReadOptions::default())
            .map(|s| s.read_all().map(|_| ()))
            .and_then(|r| r)
            .unwrap_err()
            .to_string();
        assert!(e.contains("f5.png") && e.contains("decode"), "{e}");
    }
}
