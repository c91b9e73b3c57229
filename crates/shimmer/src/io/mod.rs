//! Reading and writing files: image sequences (folders of PNG/TIFF/JPEG frames, or videos
//! decoded by the `ffmpeg` program), Middlebury `.flo` flow files, MOTChallenge text files,
//! the JSON run record, and atomic output.
//!
//! `io` knows nothing of the algorithms: it turns files into [`crate::core`] types and back.
//! Every error names the file it concerns ([`Error`]).

mod atomic;
mod error;
pub mod flo;
mod image_file;
pub mod mot;
mod natsort;
mod output;
pub mod pipe;
pub mod run_record;
mod sequence;
mod video;

pub use atomic::{write_atomic, write_bytes_atomic};
pub use pipe::PipeFrames;

/// Entry points for the fuzz targets (`fuzz/` at the repository root) and their corpus tests:
/// the parsers that shimmer otherwise reaches only through a file or a program's answer. Not
/// part of the API: names and results may change at any time.
#[doc(hidden)]
pub mod fuzzing {
    use std::path::Path;

    use super::Result;

    /// An image's size from its header, as every frame of a folder is probed.
    pub fn image_dimensions(path: &Path, bytes: &[u8]) -> Result<(usize, usize)> {
        super::image_file::dimensions_of_bytes(path, bytes)
    }

    /// An image read as labels (a mask).
    pub fn image_labels(path: &Path, bytes: &[u8]) -> Result<ndarray::Array2<u32>> {
        super::image_file::labels_of_bytes(path, bytes)
    }

    /// ffprobe's JSON answer about a video: `(width, height, frames, fps, bits per sample)`.
    pub fn ffprobe_answer(path: &Path, answer: &[u8]) -> Result<(usize, usize, usize, f64, u32)> {
        let p = super::video::parse_probe(path, answer)?;
        Ok((p.width, p.height, p.frames, p.fps, p.bit_depth.bits()))
    }
}
pub use error::Error;
pub use image_file::{
    grey_levels, read_image, read_image_bytes, read_labels, write_label_png, write_png, write_rgb_png, BitDepth,
    ImageFile, Samples,
};
pub use natsort::natural_cmp;
pub use output::prepare_out_dir;
pub use sequence::{
    read_label_folder, Crop, FrameRange, ReadOptions, Sequence, SequenceInfo, SourceKind, IMAGE_EXTENSIONS,
};
pub use video::{ffmpeg_available, VIDEO_EXTENSIONS};

/// Shorthand for results of this module.
pub type Result<T, E = Error> = std::result::Result<T, E>;
