use std::io::Cursor;
use std::path::Path;

use image::{DynamicImage, ImageBuffer, ImageFormat, ImageReader, Luma};
use ndarray::Array2;

use super::{write_bytes_atomic, Error, Result};
use crate::core::Image;

/// Rec. 601 luma weights for R, G, B.
const LUMA_601: [f32; 3] = [0.299, 0.587, 0.114];

/// Bits per sample of a file's pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum BitDepth {
    /// 8 bits per sample.
    Eight,
    /// 16 bits per sample.
    Sixteen,
    /// 32-bit floating-point samples (taken to be in `[0, 1]`).
    Float,
}

impl BitDepth {
    /// Bits per sample.
    pub fn bits(self) -> u32 {
        match self {
            BitDepth::Eight => 8,
            BitDepth::Sixteen => 16,
            BitDepth::Float => 32,
        }
    }
}

/// An image read from a file: the grey levels in `[0, 255]` and what the file held.
#[derive(Debug, Clone)]
pub struct ImageFile {
    /// Grey levels, `H × W`, in `[0, 255]`.
    pub image: Image,
    /// Bits per sample in the file.
    pub bit_depth: BitDepth,
    /// Colour channels in the file (1 grey, 2 grey + alpha, 3 RGB, 4 RGBA).
    pub channels: u8,
}

/// Reads one PNG, TIFF or JPEG image as grey levels in `[0, 255]` (16-bit samples divided by
/// 257, colour turned to Rec. 601 luma, alpha ignored).
pub fn read_image(path: &Path) -> Result<ImageFile> {
    Ok(to_grey(decode(path)?))
}

/// Reads an image held in memory as [`read_image`] reads a file (`path` names it in errors):
/// any byte string gives an image or an error, within `image`'s default memory limits.
pub fn read_image_bytes(path: &Path, bytes: &[u8]) -> Result<ImageFile> {
    Ok(to_grey(decode_reader(path, ImageReader::new(Cursor::new(bytes)))?))
}

/// Decodes an image file of any format `image` knows, guessed from its content.
fn decode(path: &Path) -> Result<DynamicImage> {
    decode_reader(path, ImageReader::open(path).map_err(|e| Error::io(path, e))?)
}

fn decode_reader<R: std::io::BufRead + std::io::Seek>(path: &Path, reader: ImageReader<R>) -> Result<DynamicImage> {
    let reader = reader.with_guessed_format().map_err(|e| Error::io(path, e))?;
    reader.decode().map_err(|e| decode_error(path, &e))
}

/// A decoder's error, on one line (some decoders end their messages with a newline, or
/// spread them over several: found by fuzzing, `crash-4bf68931…` in the image corpus).
fn decode_error(path: &Path, e: &image::ImageError) -> Error {
    let text = e.to_string();
    let lines: Vec<&str> = text.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
    Error::Decode {
        path: path.to_path_buf(),
        reason: lines.join(" "),
    }
}

/// The size in the header of an image held in memory (see [`read_dimensions`]).
pub(crate) fn dimensions_of_bytes(path: &Path, bytes: &[u8]) -> Result<(usize, usize)> {
    dimensions_reader(path, ImageReader::new(Cursor::new(bytes)))
}

/// Labels of an image held in memory (see [`read_labels`]).
pub(crate) fn labels_of_bytes(path: &Path, bytes: &[u8]) -> Result<Array2<u32>> {
    Ok(to_labels(decode_reader(path, ImageReader::new(Cursor::new(bytes)))?))
}

/// Reads only the header of an image: `(width, height)`.
pub(crate) fn read_dimensions(path: &Path) -> Result<(usize, usize)> {
    dimensions_reader(path, ImageReader::open(path).map_err(|e| Error::io(path, e))?)
}

fn dimensions_reader<R: std::io::BufRead + std::io::Seek>(
    path: &Path,
    reader: ImageReader<R>,
) -> Result<(usize, usize)> {
    let reader = reader.with_guessed_format().map_err(|e| Error::io(path, e))?;
    let (w, h) = reader.into_dimensions().map_err(|e| decode_error(path, &e))?;
    Ok((w as usize, h as usize))
}

fn to_grey(img: DynamicImage) -> ImageFile {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let channels = img.color().channel_count();
    let bit_depth = match img.color().bytes_per_pixel() / channels {
        1 => BitDepth::Eight,
        2 => BitDepth::Sixteen,
        _ => BitDepth::Float,
    };
    let data: Vec<f32> = match img {
        DynamicImage::ImageLuma8(b) => grey_levels(Samples::Eight(b.as_raw()), 1),
        DynamicImage::ImageLuma16(b) => grey_levels(Samples::Sixteen(b.as_raw()), 1),
        DynamicImage::ImageLumaA8(b) => grey_levels(Samples::Eight(b.as_raw()), 2),
        DynamicImage::ImageLumaA16(b) => grey_levels(Samples::Sixteen(b.as_raw()), 2),
        DynamicImage::ImageRgb8(b) => grey_levels(Samples::Eight(b.as_raw()), 3),
        DynamicImage::ImageRgba8(b) => grey_levels(Samples::Eight(b.as_raw()), 4),
        DynamicImage::ImageRgb16(b) => grey_levels(Samples::Sixteen(b.as_raw()), 3),
        DynamicImage::ImageRgba16(b) => grey_levels(Samples::Sixteen(b.as_raw()), 4),
        other => {
            let rgb = other.into_rgb32f();
            luma(rgb.as_raw(), 3, 255.0)
        }
    };
    ImageFile {
        image: Array2::from_shape_vec((h, w), data).expect("decoder returned h × w pixels"),
        bit_depth,
        channels,
    }
}

/// Pixels held in memory as interleaved samples (a frame from a decoder or a camera of the
/// caller's own, a numpy array), for [`grey_levels`].
#[derive(Debug, Clone, Copy)]
pub enum Samples<'a> {
    /// 8-bit samples.
    Eight(&'a [u8]),
    /// 16-bit samples.
    Sixteen(&'a [u16]),
    /// Samples already on the grey-level scale `[0, 255]` (taken as they are).
    Levels(&'a [f32]),
}

/// The grey levels of pixels held as interleaved samples, `channels` per pixel (1: grey, 2:
/// grey and alpha, 3: RGB, 4: RGBA), converted as [`read_image`] converts a file's: 8-bit
/// samples as they are, 16-bit ones divided by 257, colour to Rec. 601 luma, alpha ignored.
///
/// # Panics
/// If `channels` is not 1 to 4 (a programmer error: the caller knows its layout).
pub fn grey_levels(samples: Samples<'_>, channels: usize) -> Vec<f32> {
    assert!((1..=4).contains(&channels), "1 to 4 channels, not {channels}");
    match (samples, channels) {
        (Samples::Eight(raw), 1 | 2) => raw.iter().step_by(channels).map(|&s| f32::from(s)).collect(),
        (Samples::Sixteen(raw), 1 | 2) => raw.iter().step_by(channels).map(|&s| f32::from(s) / 257.0).collect(),
        (Samples::Levels(raw), 1 | 2) => raw.iter().step_by(channels).copied().collect(),
        (Samples::Eight(raw), _) => luma(raw, channels, 1.0),
        (Samples::Sixteen(raw), _) => luma(raw, channels, 1.0 / 257.0),
        (Samples::Levels(raw), _) => luma(raw, channels, 1.0),
    }
}

fn luma<T: Copy + Into<f64>>(raw: &[T], stride: usize, scale: f32) -> Vec<f32> {
    raw.chunks_exact(stride)
        .map(|p| {
            let y =
                LUMA_601[0] * p[0].into() as f32 + LUMA_601[1] * p[1].into() as f32 + LUMA_601[2] * p[2].into() as f32;
            y * scale
        })
        .collect()
}

/// Writes a grey image as PNG, atomically: grey levels in `[0, 255]` are rounded and clamped
/// to 8 bits, or scaled by 257 to 16 bits.
pub fn write_png(path: &Path, image: &Image, depth: BitDepth) -> Result<()> {
    let (h, w) = image.dim();
    match depth {
        BitDepth::Eight => write_grey_png(
            path,
            w,
            h,
            image.iter().map(|&g| g.round().clamp(0.0, 255.0) as u8).collect(),
        ),
        BitDepth::Sixteen | BitDepth::Float => write_grey_png(
            path,
            w,
            h,
            image
                .iter()
                .map(|&g| (g * 257.0).round().clamp(0.0, 65535.0) as u16)
                .collect(),
        ),
    }
}

/// Encodes `w × h` grey samples (8 or 16 bits) as PNG and writes them atomically.
fn write_grey_png<T>(path: &Path, w: usize, h: usize, px: Vec<T>) -> Result<()>
where
    T: image::Primitive,
    Luma<T>: image::Pixel<Subpixel = T> + image::PixelWithColorType,
    [T]: image::EncodableLayout,
{
    let buf: ImageBuffer<Luma<T>, Vec<T>> = ImageBuffer::from_raw(w as u32, h as u32, px).expect("h × w pixels");
    write_png_buffer(path, &buf)
}

/// Encodes an image buffer as PNG and writes it atomically.
fn write_png_buffer<P>(path: &Path, buf: &ImageBuffer<P, Vec<P::Subpixel>>) -> Result<()>
where
    P: image::Pixel + image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
{
    let mut bytes = Vec::new();
    buf.write_to(&mut Cursor::new(&mut bytes), ImageFormat::Png)
        .map_err(|e| Error::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e),
        })?;
    write_bytes_atomic(path, &bytes)
}

/// Reads a label image (a mask): every distinct pixel value is one label, 0 the background.
/// Grey files give their sample values (8 or 16 bits); colour files (RGB, palette) give
/// `r·2¹⁶ + g·2⁸ + b`, so that each colour of a palette mask is its own label; alpha is
/// ignored.
pub fn read_labels(path: &Path) -> Result<Array2<u32>> {
    Ok(to_labels(decode(path)?))
}

fn to_labels(img: DynamicImage) -> Array2<u32> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let values: Vec<u32> = match img {
        DynamicImage::ImageLuma8(b) => b.into_raw().into_iter().map(u32::from).collect(),
        DynamicImage::ImageLumaA8(b) => b.pixels().map(|p| u32::from(p.0[0])).collect(),
        DynamicImage::ImageLuma16(b) => b.into_raw().into_iter().map(u32::from).collect(),
        DynamicImage::ImageLumaA16(b) => b.pixels().map(|p| u32::from(p.0[0])).collect(),
        other => other
            .to_rgb8()
            .pixels()
            .map(|p| (u32::from(p.0[0]) << 16) | (u32::from(p.0[1]) << 8) | u32::from(p.0[2]))
            .collect(),
    };
    Array2::from_shape_vec((h, w), values).expect("h × w pixels")
}

/// Writes a label image as a grey PNG, atomically: 8 bits when every label is below 256,
/// otherwise 16 bits (labels above 65535 are clamped).
pub fn write_label_png(path: &Path, labels: &Array2<u32>) -> Result<()> {
    let (h, w) = labels.dim();
    if labels.iter().all(|&l| l < 256) {
        write_grey_png(path, w, h, labels.iter().map(|&l| l as u8).collect())
    } else {
        write_grey_png(path, w, h, labels.iter().map(|&l| l.min(65535) as u16).collect())
    }
}

/// Writes an `H × W × 3` RGB picture (8 bits per channel) as PNG, atomically.
///
/// # Panics
/// If the last axis is not of length 3 (a programmer error: pictures are made as RGB).
pub fn write_rgb_png(path: &Path, rgb: &ndarray::Array3<u8>) -> Result<()> {
    let (h, w, ch) = rgb.dim();
    assert_eq!(ch, 3, "an RGB picture has 3 channels");
    let px: Vec<u8> = rgb.iter().copied().collect();
    let buf: ImageBuffer<image::Rgb<u8>, _> = ImageBuffer::from_raw(w as u32, h as u32, px).expect("h × w × 3 bytes");
    write_png_buffer(path, &buf)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{Rgb, RgbImage};

    #[test]
    fn sixteen_bit_tiff_scales_to_0_255() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.tif");
        let buf: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_raw(3, 1, vec![0, 257, 65535]).unwrap();
        buf.save(&p).unwrap();
        let f = read_image(&p).unwrap();
        assert_eq!(f.bit_depth, BitDepth::Sixteen);
        assert_eq!(f.channels, 1);
        // 257 / 257 and 65535 / 257 are exact in f32.
        assert_eq!(f.image.as_slice().unwrap(), &[0.0, 1.0, 255.0]);
    }

    #[test]
    fn rgb_becomes_rec601_luma() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.png");
        let mut img = RgbImage::new(2, 1);
        img.put_pixel(0, 0, Rgb([255, 0, 0]));
        img.put_pixel(1, 0, Rgb([100, 200, 50]));
        img.save(&p).unwrap();
        let f = read_image(&p).unwrap();
        assert_eq!(f.channels, 3);
        // f32 weighted sums: a few ulps of 255.
        assert!((f.image[[0, 0]] - 0.299 * 255.0).abs() < 1e-4);
        assert!((f.image[[0, 1]] - (0.299 * 100.0 + 0.587 * 200.0 + 0.114 * 50.0)).abs() < 1e-4);
    }

    #[test]
    fn png_round_trip_8_and_16_bit() {
        let dir = tempfile::tempdir().unwrap();
        let img = Array2::from_shape_vec((2, 2), vec![0.0, 1.0, 128.0, 255.0]).unwrap();
        for depth in [BitDepth::Eight, BitDepth::Sixteen] {
            let p = dir.path().join(format!("x{}.png", depth.bits()));
            write_png(&p, &img, depth).unwrap();
            let back = read_image(&p).unwrap();
            assert_eq!(back.bit_depth, depth);
            // Integer grey levels survive both depths exactly (k * 257 / 257 = k).
            assert_eq!(back.image, img);
        }
    }

    #[test]
    fn rgb_png_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("rgb.png");
        let rgb = ndarray::Array3::from_shape_fn((2, 3, 3), |(r, c, b)| (r * 100 + c * 30 + b) as u8);
        write_rgb_png(&p, &rgb).unwrap();
        let back = image::open(&p).unwrap().into_rgb8();
        assert_eq!(back.dimensions(), (3, 2));
        assert_eq!(back.get_pixel(2, 1).0, [160, 161, 162]);
    }

    #[test]
    fn truncated_png_is_a_decode_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.png");
        let img = Array2::from_elem((32, 32), 7.0f32);
        write_png(&p, &img, BitDepth::Eight).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
        let err = read_image(&p).unwrap_err();
        assert!(matches!(err, Error::Decode { .. }), "{err}");
        assert!(err.to_string().contains("t.png"));
    }
}
