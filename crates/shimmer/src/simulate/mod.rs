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
//!   of issue 14 (`approach`, `follow`, `poles`, `dust`, `crossing`).
//!
//! Randomness comes from ChaCha8 streams seeded from the master seed and the frame (and row)
//! they serve, so the output is byte-identical whatever the number of threads.

mod blur;
pub mod camera;
mod degrade;
mod error;
pub mod fence;
pub mod follow;
mod interp;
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
    layered_camera_flow, object_of_label, render_scene, tracks_from_boxes, ObjectBox, SceneParams, SceneRenderer,
    SimulatedFrame, SimulatedSequence, LABEL_FAR, LABEL_NEAR, LABEL_OBJECT0, LABEL_PLUME,
};
pub use texture::TextureParams;
pub use turbulence::{Optics, Psf, TemporalModel, TiltAmplitude, Turbulence, TurbulenceParams};

/// Shorthand for results of this module.
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod class_tests;
#[cfg(test)]
mod tests;
