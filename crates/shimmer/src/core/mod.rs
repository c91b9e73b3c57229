//! Core types shared by every stage: images, flow fields and volumes, boxes, detections and
//! tracks. Nothing here reads files or runs an algorithm.

pub(crate) mod bin;
mod flow;
mod geometry;
mod progress;

pub use flow::{is_known_flow, Flow, FlowVolume, UNKNOWN_FLOW_THRESHOLD};
pub use geometry::{BBox, Detection, Measurement, RegionFlow, Track, TrackState};
pub use progress::{NoProgress, Progress};

/// A grey image: row-major `H × W`, grey levels in `[0, 255]`.
pub type Image = ndarray::Array2<f32>;

/// The complex sample type of flow volumes: `Vx + i·Vy`.
pub type Complex = num_complex::Complex32;
