//! Whole synthetic sequences: a textured background (optionally behind a near fence, poles or
//! billboards), moving objects (optionally trailing dust), camera motion by the paper's eq. 1,
//! turbulence and sensor noise, with ground truth for every stage.
//!
//! Frame `k` is rendered by compositing, at each frame point `y`: the background plane at
//! `W_k(y)` (bicubic, from a canvas padded to cover every point any frame sees, or for long
//! sequences and cameras that travel farther a plane without bounds made in tiles around the
//! view, so no black borders), then the dust plume's blobs, oldest first ([`super::plume`]), then the
//! objects drawn in that frame in id order, then the near layer at its own map `W'_k(y)`.
//! The clean frame samples this at the pixel centres; the turbulent frame samples it at
//! `y + t_k(y)` and is then blurred and made noisy ([`super::degrade`]).
//!
//! Ground truth:
//! - camera flow `k`: eq. 1 for the motion `k → k+1` on the reference plane, exactly
//!   [`RigidMotion::flow`];
//! - layered camera flow `k` ([`layered_camera_flow`], [`SimulatedSequence::camera_flow_layered`]):
//!   the camera-induced flow of the static scene at each pixel's depth: eq. 1 at the near
//!   layer's depth where it dominates, on the reference plane elsewhere (under objects and dust
//!   too): the camera flow with the near layer's parallax, which a depth-aware camera model
//!   should reproduce; computed on demand from the labels and the motion;
//! - true flow `k`: per pixel, the flow of the surface that dominates it in the clean frame `k`
//!   (eq. 1 at the background's or the near layer's depth, the object's similarity, or a dust
//!   blob's);
//! - occlusion `k`: pixels whose flow is not backed by one surface visible in both frames:
//!   mixed pixels (no layer covers 99 %), pixels whose flow leaves the frame, and pixels whose
//!   target's 4 × 4 bicubic footprint in frame `k + 1` holds another or a mixed surface;
//! - boxes: in frame `k` an object gets a box when at least half of its sprite's coverage is
//!   visible (inside the frame and not hidden by the fence or a later object) and, in a long
//!   sequence, it is in view ([`super::lifecycle`]); the box is the smallest whole-pixel box
//!   holding every in-frame pixel the sprite touches (alpha > 0), so it contains the object's
//!   pixels.
//!
//! [`SceneRenderer`] renders a scene as a stream of frames in bounded memory (issue 15);
//! [`render_scene`] collects it.

use ndarray::Array2;
use serde::{Deserialize, Serialize};

use super::camera::{CameraMode, CameraParams};
use super::error::check_range;
use super::error::Error;
use super::fence::NearLayerParams;
use super::interp::fill_pair;
use super::objects::{ObjectParams, ObjectPath, ObjectPaths};
use super::plume::PlumeParams;
use super::texture::TextureParams;
use super::turbulence::{Turbulence, TurbulenceParams};
use crate::core::{BBox, Flow, Image, Progress, Track, TrackState};
use crate::motion::RigidMotion;

/// Label of background pixels in [`SimulatedFrame::labels`].
pub const LABEL_FAR: u8 = 0;
/// Label of near-layer (fence) pixels.
pub const LABEL_NEAR: u8 = 1;
/// Label of the object in label slot `s` is `LABEL_OBJECT0 + s`; slot `s` holds object
/// `s + 1`, except where a long sequence has replaced an object that left the view
/// ([`SimulatedFrame::label_ids`] gives each frame's).
pub const LABEL_OBJECT0: u8 = 2;
/// Label of pixels where a dust blob dominates ([`super::plume`]): not an object, although it
/// lies above [`LABEL_OBJECT0`] (objects take labels up to `LABEL_OBJECT0 + 249`); use
/// [`object_of_label`] to map labels to object ids.
pub const LABEL_PLUME: u8 = 255;

/// The object id (≥ 1) a label stands for, or `None` for the background, the near layer and
/// the dust, in a scene where no object was replaced (every sequence of at most
/// [`super::LONG_SEQUENCE`] frames; [`SimulatedFrame::object_of_label`] holds for every frame).
pub fn object_of_label(label: u8) -> Option<u64> {
    (LABEL_OBJECT0..LABEL_PLUME)
        .contains(&label)
        .then(|| u64::from(label - LABEL_OBJECT0) + 1)
}

/// Weight a layer must have in a pixel for the pixel to count as that layer alone.
pub(super) const PURE: f32 = 0.99;

/// Every parameter of a synthetic sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneParams {
    /// Frame width, pixels, in `[16, 8192]`. Default 512 (the paper's Courtyard1).
    pub width: usize,
    /// Frame height, pixels, in `[16, 8192]`. Default 512.
    pub height: usize,
    /// Number of frames, in `[2, 100000]`. Default 100.
    pub frames: usize,
    /// Master seed of every random choice. Default 1.
    pub seed: u64,
    /// The procedural background (unused when `background` is given).
    pub texture: TextureParams,
    /// A background image instead of the procedural one (mirrored beyond its edges; the
    /// centre of frame 0 sees its centre). Not serialised: record its file name instead.
    #[serde(skip)]
    pub background: Option<Image>,
    /// The near layer, if any. Default none.
    pub near_layer: Option<NearLayerParams>,
    /// The moving objects.
    pub objects: ObjectParams,
    /// The camera motion.
    pub camera: CameraParams,
    /// Turbulence, blur and noise; `None` renders frames equal to the clean ones.
    pub turbulence: Option<TurbulenceParams>,
    /// A dust plume trailing every object, if any ([`super::plume`]). Default none (not
    /// written to `scene.json`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plume: Option<PlumeParams>,
}

impl Default for SceneParams {
    fn default() -> Self {
        SceneParams {
            width: 512,
            height: 512,
            frames: 100,
            seed: 1,
            texture: TextureParams::default(),
            background: None,
            near_layer: None,
            objects: ObjectParams::default(),
            camera: CameraParams::default(),
            turbulence: Some(TurbulenceParams::default()),
            plume: None,
        }
    }
}

impl SceneParams {
    /// Checks every parameter (the renderer does so too; this lets a caller check before it
    /// writes anything).
    pub fn validate(&self) -> Result<(), Error> {
        for (name, v) in [("width", self.width), ("height", self.height)] {
            if !(16..=8192).contains(&v) {
                return Err(Error::invalid(name, v, "must lie in [16, 8192] px"));
            }
        }
        if !(2..=100_000).contains(&self.frames) {
            return Err(Error::invalid("frames", self.frames, "must lie in [2, 100000]"));
        }
        self.texture.validate()?;
        if let Some(bg) = &self.background {
            if bg.nrows() < 4 || bg.ncols() < 4 {
                return Err(Error::invalid(
                    "background",
                    format!("{}×{}", bg.ncols(), bg.nrows()),
                    "the image must be at least 4×4 px",
                ));
            }
        }
        if let Some(n) = &self.near_layer {
            n.validate()?;
        }
        self.objects.validate(self.height, self.width)?;
        self.camera.validate(self.height, self.width)?;
        if self.camera.mode == CameraMode::Follow {
            if self.objects.count == 0 {
                return Err(Error::invalid(
                    "camera",
                    "follow",
                    "the follow camera needs an object to follow (objects ≥ 1)",
                ));
            }
            if matches!(self.objects.paths, ObjectPaths::Crossing { .. }) {
                return Err(Error::invalid(
                    "camera",
                    "follow",
                    "cannot follow object 1 of crossing paths (they are placed to meet at the frame centre)",
                ));
            }
            // The pan and tilt per frame are about (speed + correction + jitter)/N rad: keep
            // them under the camera's limit of 0.05 rad (N/20 px/frame).
            let limit = crate::motion::normalisation_px(self.height, self.width) / 20.0;
            let need = self.objects.speed_px * self.objects.linear_growth() + 4.0 * self.camera.speed_px;
            check_range("object_speed", need, 0.0, limit).map_err(|_| {
                Error::invalid(
                    "object_speed",
                    self.objects.speed_px,
                    format!(
                        "a followed object's speed times its growth ({}) plus 4 × the camera speed ({}) must be at most N/20 = {limit} px/frame",
                        self.objects.linear_growth(),
                        self.camera.speed_px
                    ),
                )
            })?;
        }
        if let Some(p) = &self.plume {
            p.validate()?;
        }
        if let Some(t) = &self.turbulence {
            Turbulence::new(t)?;
        }
        Ok(())
    }
}

/// Where an object is boxed in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObjectBox {
    /// The object's id (≥ 1).
    pub id: u64,
    /// The box, frame coordinates.
    pub bbox: BBox,
    /// Fraction of the sprite's coverage that is visible, in `[0.5, 1]`.
    pub visible: f64,
}

/// One rendered frame and its ground truth.
#[derive(Debug, Clone)]
pub struct SimulatedFrame {
    /// 0-based frame number.
    pub index: usize,
    /// The degraded frame (turbulence, blur, noise), grey levels in `[0, 255]`.
    pub frame: Image,
    /// The clean frame.
    pub clean: Image,
    /// The tilt applied: `S_k(y) = clean(y + tilt(y))` before blur and noise.
    pub tilt: Flow,
    /// Which surface dominates each pixel of the clean frame ([`LABEL_FAR`], [`LABEL_NEAR`],
    /// [`LABEL_OBJECT0`] + label slot, [`LABEL_PLUME`]).
    pub labels: Array2<u8>,
    /// The id of the object in each label slot in this frame (`None`: no object there): label
    /// `LABEL_OBJECT0 + s` is object `label_ids[s]` ([`SimulatedFrame::object_of_label`]).
    /// One slot per object of the scene's parameters (slot `s` holding object `s + 1`), or in
    /// a long sequence up to twice as many ([`super::lifecycle`]).
    pub label_ids: Vec<Option<u64>>,
    /// The camera motion to the next frame (`None` for the last frame).
    pub camera: Option<RigidMotion>,
    /// The true flow to the next frame (`None` for the last frame).
    pub flow: Option<Flow>,
    /// Pixels where the true flow is not backed by one surface in both frames.
    pub occlusion: Option<Array2<bool>>,
    /// The boxes of the objects that are at least half visible (and in view, in a long
    /// sequence), in id order: the frame's truth rows.
    pub boxes: Vec<ObjectBox>,
}

impl SimulatedFrame {
    /// The object id (≥ 1) a label of this frame stands for, or `None` for the background,
    /// the near layer and the dust.
    pub fn object_of_label(&self, label: u8) -> Option<u64> {
        object_of_label(label).and_then(|s| self.label_ids.get(s as usize - 1).copied().flatten())
    }
}

/// A whole simulated sequence in memory.
#[derive(Debug, Clone)]
pub struct SimulatedSequence {
    /// The parameters it was made with.
    pub params: SceneParams,
    /// The turbulence in pixels, when there is turbulence.
    pub turbulence: Option<Turbulence>,
    /// Degraded frames.
    pub frames: Vec<Image>,
    /// Clean frames.
    pub clean: Vec<Image>,
    /// Tilt per frame.
    pub tilt: Vec<Flow>,
    /// Surface labels per frame.
    pub labels: Vec<Array2<u8>>,
    /// The id in each label slot per frame ([`SimulatedFrame::label_ids`]).
    pub label_ids: Vec<Vec<Option<u64>>>,
    /// Camera motion `k → k+1`, `frames − 1` of them.
    pub camera: Vec<RigidMotion>,
    /// True flow `k → k+1`, `frames − 1` of them.
    pub flows: Vec<Flow>,
    /// Occlusion masks of the true flows.
    pub occlusion: Vec<Array2<bool>>,
    /// The objects' looks and paths.
    pub objects: Vec<ObjectPath>,
    /// Ground-truth tracks: one per object, a state per frame where it is boxed.
    pub tracks: Vec<Track>,
}

impl SimulatedSequence {
    /// Camera flow field `k` (eq. 1 on the reference plane).
    pub fn camera_flow(&self, k: usize) -> Flow {
        self.camera[k].flow(self.params.height, self.params.width)
    }

    /// Layered camera flow field `k` (module docs): the near layer's parallax included; the
    /// camera flow itself in scenes without a near layer.
    pub fn camera_flow_layered(&self, k: usize) -> Flow {
        let depth = self.params.near_layer.map_or(1.0, |n| n.depth_ratio);
        layered_camera_flow(&self.camera[k], &self.labels[k], depth)
    }
}

/// The layered camera flow (module docs) of the motion `m` for frame labels `labels`: eq. 1
/// at `near_depth_ratio` where [`LABEL_NEAR`] dominates, on the reference plane elsewhere.
pub fn layered_camera_flow(m: &RigidMotion, labels: &Array2<u8>, near_depth_ratio: f64) -> Flow {
    let (rows, cols) = labels.dim();
    let labels = labels.as_standard_layout();
    let labels = labels.as_slice().expect("standard layout");
    let (u, v) = fill_pair(rows, cols, |r, c| {
        let d = if labels[r * cols + c] == LABEL_NEAR {
            near_depth_ratio
        } else {
            1.0
        };
        let (a, b) = m.flow_at(c as f64, r as f64, rows, cols, d);
        (a as f32, b as f32)
    });
    Flow::new(
        Array2::from_shape_vec((rows, cols), u).expect("rows × cols"),
        Array2::from_shape_vec((rows, cols), v).expect("rows × cols"),
    )
}

mod renderer;

pub use renderer::{FrameTruth, SceneRenderer};

/// Ground-truth tracks from per-frame boxes: one track per object id, a state per boxed
/// frame, position the object's centre, velocity its centre's displacement to the next frame.
pub fn tracks_from_boxes(objects: &[ObjectPath], boxes: &[Vec<ObjectBox>]) -> Vec<Track> {
    objects
        .iter()
        .map(|o| {
            let states = boxes
                .iter()
                .enumerate()
                .filter_map(|(k, bs)| bs.iter().find(|b| b.id == o.id).map(|b| (k, b)))
                .map(|(k, b)| {
                    let at = |k: usize| o.state(k).map(|s| s.centre);
                    let c = at(k).expect("a boxed object has a state");
                    let (p, q) = match (at(k + 1), k.checked_sub(1).and_then(at)) {
                        (Some(q), _) => (c, q),
                        (None, Some(p)) => (p, c),
                        (None, None) => (c, c),
                    };
                    TrackState {
                        frame: k,
                        bbox: b.bbox,
                        position: (c[0], c[1]),
                        velocity: (q[0] - p[0], q[1] - p[1]),
                        matched: true,
                        measurement: None,
                    }
                })
                .collect();
            Track { id: o.id, states }
        })
        .collect()
}

/// Renders a whole scene in memory.
pub fn render_scene(params: &SceneParams, progress: &dyn Progress) -> Result<SimulatedSequence, Error> {
    let mut r = SceneRenderer::new(params)?;
    let n = params.frames;
    progress.start(n as u64, "simulate");
    let mut seq = SimulatedSequence {
        params: params.clone(),
        turbulence: r.turbulence().copied(),
        frames: Vec::with_capacity(n),
        clean: Vec::with_capacity(n),
        tilt: Vec::with_capacity(n),
        labels: Vec::with_capacity(n),
        label_ids: Vec::with_capacity(n),
        camera: Vec::with_capacity(n),
        flows: Vec::with_capacity(n),
        occlusion: Vec::with_capacity(n),
        objects: r.objects().to_vec(),
        tracks: Vec::new(),
    };
    let mut boxes = Vec::with_capacity(n);
    while let Some(f) = r.next_frame() {
        let f = f?;
        seq.frames.push(f.frame);
        seq.clean.push(f.clean);
        seq.tilt.push(f.tilt);
        seq.labels.push(f.labels);
        seq.label_ids.push(f.label_ids);
        seq.camera.extend(f.camera);
        seq.flows.extend(f.flow);
        seq.occlusion.extend(f.occlusion);
        boxes.push(f.boxes);
        progress.advance(1);
    }
    progress.finish();
    seq.tracks = tracks_from_boxes(&seq.objects, &boxes);
    Ok(seq)
}
