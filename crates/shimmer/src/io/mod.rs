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
pub mod run_record;
mod sequence;
mod video;

pub use atomic::{write_atomic, write_bytes_atomic};
pub use error::Error;
pub use image_file::{read_image, read_labels, write_label_png, write_png, write_rgb_png, BitDepth, ImageFile};
pub use natsort::natural_cmp;
pub use output::prepare_out_dir;
pub use sequence::{
    read_label_folder, Crop, FrameRange, ReadOptions, Sequence, SequenceInfo, SourceKind, IMAGE_EXTENSIONS,
};
pub use video::{ffmpeg_available, VIDEO_EXTENSIONS};

/// Shorthand for results of this module.
pub type Result<T, E = Error> = std::result::Result<T, E>;
