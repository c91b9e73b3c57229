//! The whole pipeline behind one configuration struct (issue 7): flow, camera model, outlier
//! frames, decomposition, detection and tracking, as the command line, the streaming mode and
//! a later Python package all run it; and the shards of a long video on a cluster
//! ([`shard`]: which frames each task runs) with the join of their tracks ([`merge`]).
//!
//! ```no_run
//! use shimmer::pipeline::{Pipeline, PipelineConfig};
//! # fn frames() -> Vec<shimmer::core::Image> { vec![] }
//! let pipeline = Pipeline::new(PipelineConfig::default()).unwrap();
//! let out = pipeline.run(&frames(), &shimmer::core::NoProgress).unwrap();
//! println!("{} tracks", out.tracks.len());
//! ```

mod allocator;
mod checkpoint;
mod config;
mod fit;
mod masks;
pub mod merge;
mod output;
mod run;
pub mod shard;
mod stream;

pub use allocator::{return_large_blocks, MMAP_THRESHOLD, TRIM_THRESHOLD};
pub use checkpoint::StreamCheckpoint;
pub use config::{DecomposeConfig, PipelineConfig, Preset, TransformChoice};
pub use fit::{fit_window, SHORTEST_FITTED_WINDOW, WINDOW_BUDGET};
pub use masks::track_masks;
pub use merge::{agreement, merge_shards, merge_tracks, Agreement, MergeParams, Merged, ShardTracks};
pub use output::{PipelineOutput, StageVolumes};
pub use run::{Error, Gathered, Pipeline, BYTES_PER_PIXEL_FIELD, DETECTOR_BYTES_PER_PIXEL_FIELD, MIN_FRAMES};
pub use shard::{offset_detections, offset_tracks, shard_config, shard_range, share_range, ShardRange, ShardSpec};
pub use stream::{Collect, FieldResult, FieldStages, Join, Stream, StreamParams, StreamUpdate};
