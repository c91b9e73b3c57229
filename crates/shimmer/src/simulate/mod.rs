//! Turbulence and moving-platform sequences with exact ground truth (issue 3).
//!
//! The paper (Ferrante, Gilles, Parameswaran) filmed a remote-control car with a hand-moved
//! camera and added simulated turbulence (Tahtali, Fraser and Lambert's warping simulator) to
//! the clean clips. This module does the same in memory, deterministically:
//! - [`degrade`] / [`Degrader`] add turbulence to any clean sequence: tilt (a Gaussian random
//!   displacement field correlated in space and in time, with its amplitude given in pixels or
//!   derived from `D/r0` by the Kolmogorov tilt variance), a Gaussian short-exposure blur, and
//!   sensor noise ([`turbulence`] for the model and its sources);
//! - [`render_scene`] / [`SceneRenderer`] synthesise whole sequences: a procedural background
//!   at several scales (or a given image), an optional near layer for parallax (a fence, poles
//!   or billboards), moving vehicle-like sprites (on random or crossing paths, optionally
//!   approaching the camera and trailing dust), camera motion by the paper's eq. 1
//!   ([`crate::motion::RigidMotion`]), scripted, random or following an object, then
//!   turbulence and noise; with the clean frames, the camera flow (also with the near layer's
//!   parallax), the true flow, its occlusions, the tilt fields and the objects' boxes as
//!   ground truth;
//! - [`preset`] names scenes after the paper's Table 1, and one scene for each failure class
//!   of issue 14 (`approach`, `follow`, `poles`, `dust`, `crossing`);
//! - any of them any number of frames long (issue 15): [`SceneRenderer`] is a stream of frames
//!   in memory that does not grow with the sequence, and past [`LONG_SEQUENCE`] frames the
//!   camera wanders about a mean view ([`leash`]), the background is made in tiles as the
//!   camera reaches it, and objects leave the view and are replaced by new ones
//!   ([`lifecycle`]); shorter sequences are made exactly as before wherever the simulator
//!   before issue 15 could make them.
//!
//! Randomness comes from ChaCha8 streams seeded from the master seed and the frame (and row)
//! they serve, so the output is byte-identical whatever the number of threads.

mod background;
mod blur;
pub mod camera;
mod degrade;
mod error;
pub mod fence;
pub mod follow;
mod interp;
pub mod leash;
pub mod lifecycle;
pub mod noise;
pub mod objects;
pub mod plume;
mod presets;
mod random_field;
pub mod scene;
mod seeds;
pub mod texture;
pub mod turbulence;

pub use camera::{CameraMode, CameraParams};
pub use degrade::{degrade, Degraded, Degrader};
pub use error::Error;
pub use fence::{NearLayerParams, NearStyle};
pub use noise::NoiseParams;
pub use objects::{ObjectParams, ObjectPath, ObjectPaths, ObjectState};
pub use plume::PlumeParams;
pub use presets::{preset, PRESET_NAMES};
pub use scene::{
    layered_camera_flow, object_of_label, render_scene, tracks_from_boxes, FrameTruth, ObjectBox, SceneParams,
    SceneRenderer, SimulatedFrame, SimulatedSequence, LABEL_FAR, LABEL_NEAR, LABEL_OBJECT0, LABEL_PLUME,
};
pub use texture::TextureParams;
pub use turbulence::{Optics, Psf, TemporalModel, TiltAmplitude, Turbulence, TurbulenceParams};

/// Sequences longer than this many frames are *long*: their camera keeps near its mean view
/// ([`leash`]), their background is made in tiles as the camera reaches it, their objects'
/// paths are laid out over the first this many frames, and objects that leave the view are
/// replaced by new ones ([`lifecycle`]). A shorter sequence is made exactly as before the
/// long-sequence behaviour existed (issue 15) wherever the simulator then could make it; where
/// it failed (its background would have been over 16384 px a side) the camera's pose is
/// bounded and the background tiled as in a long one.
pub const LONG_SEQUENCE: usize = 150;

/// Shorthand for results of this module.
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod class_tests;
#[cfg(test)]
mod long_tests;
#[cfg(test)]
mod tests;
