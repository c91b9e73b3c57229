//! The whole pipeline behind one configuration struct (issue 7): flow, camera model, outlier
//! frames, decomposition, detection and tracking, as the command line, the streaming mode and
//! a later Python package all run it.
//!
//! ```no_run
//! use shimmer::pipeline::{Pipeline, PipelineConfig};
//! # fn frames() -> Vec<shimmer::core::Image> { vec![] }
//! let pipeline = Pipeline::new(PipelineConfig::default()).unwrap();
//! let out = pipeline.run(&frames(), &shimmer::core::NoProgress).unwrap();
//! println!("{} tracks", out.tracks.len());
//! ```

mod config;
mod masks;
mod output;
mod run;
mod stream;

pub use config::{DecomposeConfig, PipelineConfig, TransformChoice};
pub use masks::track_masks;
pub use output::{PipelineOutput, StageVolumes};
pub use run::{Error, Gathered, Pipeline, MIN_FRAMES};
pub use stream::{Collect, FieldResult, FieldStages, Join, Stream, StreamParams, StreamUpdate};
