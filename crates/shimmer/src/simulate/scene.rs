//! Whole synthetic sequences: a textured background (optionally behind a near fence, poles or
//! billboards), moving objects (optionally trailing dust), camera motion by the paper's eq. 1,
//! turbulence and sensor noise, with ground truth for every stage.
//!
//! Frame `k` is rendered by compositing, at each frame point `y`: the background plane at
//! `W_k(y)` (bicubic, from a canvas padded to cover every point any frame sees, so no black
//! borders), then the dust plume's blobs, oldest first ([`super::plume`]), then the objects in
//! id order, then the near layer at its own map `W'_k(y)`.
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
//!   visible (inside the frame and not hidden by the fence or a later object); the box is the
//!   smallest whole-pixel box holding every in-frame pixel the sprite touches (alpha > 0),
//!   so it contains the object's pixels.

use ndarray::Array2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::camera::CameraMode;
use super::camera::{self, CameraParams, PullbackMap};
use super::degrade::Degrader;
use super::error::check_range;
use super::error::Error;
use super::fence::NearLayerParams;
use super::follow;
use super::interp::{Boundary, Plane};
use super::objects::{self, ObjectParams, ObjectPath, ObjectPaths};
use super::plume::{Plume, PlumeParams};
use super::texture::{self, TextureParams};
use super::turbulence::{Turbulence, TurbulenceParams};
use crate::core::{BBox, Flow, Image, Progress, Track, TrackState};
use crate::motion::RigidMotion;

/// Label of background pixels in [`SimulatedFrame::labels`].
pub const LABEL_FAR: u8 = 0;
/// Label of near-layer (fence) pixels.
pub const LABEL_NEAR: u8 = 1;
/// Label of object `id` is `LABEL_OBJECT0 + id − 1`.
pub const LABEL_OBJECT0: u8 = 2;
/// Label of pixels where a dust blob dominates ([`super::plume`]): not an object, although it
/// lies above [`LABEL_OBJECT0`] (objects take labels up to `LABEL_OBJECT0 + 249`); use
/// [`object_of_label`] to map labels to object ids.
pub const LABEL_PLUME: u8 = 255;

/// The object id (≥ 1) a label stands for, or `None` for the background, the near layer and
/// the dust.
pub fn object_of_label(label: u8) -> Option<u64> {
    (LABEL_OBJECT0..LABEL_PLUME)
        .contains(&label)
        .then(|| u64::from(label - LABEL_OBJECT0) + 1)
}

/// Weight a layer must have in a pixel for the pixel to count as that layer alone.
const PURE: f32 = 0.99;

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
    /// [`LABEL_OBJECT0`] + id − 1, [`LABEL_PLUME`]).
    pub labels: Array2<u8>,
    /// The camera motion to the next frame (`None` for the last frame).
    pub camera: Option<RigidMotion>,
    /// The true flow to the next frame (`None` for the last frame).
    pub flow: Option<Flow>,
    /// Pixels where the true flow is not backed by one surface in both frames.
    pub occlusion: Option<Array2<bool>>,
    /// The boxes of the objects that are at least half visible.
    pub boxes: Vec<ObjectBox>,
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
    let mut u = vec![0.0f32; rows * cols];
    let mut v = vec![0.0f32; rows * cols];
    u.par_chunks_mut(cols)
        .zip(v.par_chunks_mut(cols))
        .enumerate()
        .for_each(|(r, (lu, lv))| {
            for c in 0..cols {
                let d = if labels[r * cols + c] == LABEL_NEAR {
                    near_depth_ratio
                } else {
                    1.0
                };
                let (a, b) = m.flow_at(c as f64, r as f64, rows, cols, d);
                lu[c] = a as f32;
                lv[c] = b as f32;
            }
        });
    Flow::new(
        Array2::from_shape_vec((rows, cols), u).expect("rows × cols"),
        Array2::from_shape_vec((rows, cols), v).expect("rows × cols"),
    )
}

struct CleanRender {
    value: Vec<f32>,
    label: Vec<u8>,
    weight: Vec<f32>,
}

/// Renders a scene frame after frame (an iterator of [`SimulatedFrame`]s), holding only the
/// current frame; [`render_scene`] collects it.
pub struct SceneRenderer {
    params: SceneParams,
    rows: usize,
    cols: usize,
    motions: Vec<RigidMotion>,
    objects: Vec<ObjectPath>,
    canvas: Image,
    offset: (f64, f64),
    boundary: Boundary,
    far: PullbackMap,
    near: Option<(NearLayerParams, PullbackMap)>,
    plume: Option<Plume>,
    turbulence: Option<Turbulence>,
    degrader: Option<Degrader>,
    next: usize,
    current: Option<CleanRender>,
}

impl SceneRenderer {
    /// Validates the parameters and plans the sequence: camera motions, object paths, and
    /// the background canvas.
    pub fn new(params: &SceneParams) -> Result<Self, Error> {
        params.validate()?;
        let (rows, cols, frames, seed) = (params.height, params.width, params.frames, params.seed);
        let turbulence = params.turbulence.as_ref().map(Turbulence::new).transpose()?;
        let degrader = turbulence
            .map(|t| Degrader::from_spec(t, rows, cols, frames, seed))
            .transpose()?;
        let tilt_reach = turbulence.map_or(0.0, |t| 4.0 * t.tilt_sigma_px);
        let margin = degrader.as_ref().map_or(0, Degrader::margin) + tilt_reach.ceil() as usize + 2;
        let followed = params.camera.mode == CameraMode::Follow;
        let motions = if followed {
            follow::trajectory(&params.camera, &params.objects, rows, cols, frames, seed)?
        } else {
            camera::trajectory(&params.camera, rows, cols, frames, seed)?
        };
        let objects = objects::plan(&params.objects, rows, cols, &motions, seed, followed);
        let plume = params
            .plume
            .map(|p| Plume::plan(&p, &objects, &motions, rows, cols, seed));
        let (canvas, offset, boundary) = match &params.background {
            Some(bg) => (
                bg.as_standard_layout().into_owned(),
                (
                    0.5 * (bg.ncols() as f64 - cols as f64),
                    0.5 * (bg.nrows() as f64 - rows as f64),
                ),
                Boundary::Reflect,
            ),
            None => {
                let e = camera::world_extent(&motions, rows, cols, margin);
                // Beyond the padded box the canvas repeats its edge (never black).
                let pad = camera::extent_pad(&e);
                let (x0, y0) = ((e[0] - pad).floor(), (e[2] - pad).floor());
                let (cw, ch) = ((e[1] + pad).ceil() - x0 + 1.0, (e[3] + pad).ceil() - y0 + 1.0);
                if cw.max(ch) > 16384.0 {
                    return Err(Error::invalid(
                        "camera.speed_px",
                        params.camera.speed_px,
                        format!("the camera travels so far that the background would be {cw}×{ch} px (at most 16384); lower the speed or the frame count"),
                    ));
                }
                let canvas = texture::procedural(ch as usize, cw as usize, &params.texture, seed);
                (canvas, (-x0, -y0), Boundary::Clamp)
            }
        };
        let near = params
            .near_layer
            .map(|n| (n, PullbackMap::identity(rows, cols, margin, n.depth_ratio)));
        Ok(SceneRenderer {
            params: params.clone(),
            rows,
            cols,
            motions,
            objects,
            canvas,
            offset,
            boundary,
            far: PullbackMap::identity(rows, cols, margin, 1.0),
            near,
            plume,
            turbulence,
            degrader,
            next: 0,
            current: None,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &SceneParams {
        &self.params
    }

    /// The turbulence in pixels, when there is turbulence.
    pub fn turbulence(&self) -> Option<&Turbulence> {
        self.turbulence.as_ref()
    }

    /// The camera motions `k → k+1`.
    pub fn camera_motion(&self) -> &[RigidMotion] {
        &self.motions
    }

    /// The objects' looks and paths.
    pub fn objects(&self) -> &[ObjectPath] {
        &self.objects
    }

    /// `(width, height)` of the background canvas.
    pub fn canvas_size(&self) -> (usize, usize) {
        (self.canvas.ncols(), self.canvas.nrows())
    }

    /// The composite at frame point `(x, y)` of frame `k`: grey level, dominant label and
    /// its weight.
    #[inline]
    pub(crate) fn composite(&self, k: usize, x: f64, y: f64) -> (f32, u8, f32) {
        let plane = Plane::new(
            self.canvas.as_slice().expect("standard layout"),
            self.canvas.nrows(),
            self.canvas.ncols(),
        );
        let (wx, wy) = self.far.at(x, y);
        let mut g = plane.bicubic(wx + self.offset.0, wy + self.offset.1, self.boundary);
        let (mut label, mut weight) = (LABEL_FAR, 1.0f32);
        if let Some(p) = &self.plume {
            if p.composite(k, x, y, &mut g, &mut weight).is_some() {
                label = LABEL_PLUME;
            }
        }
        for (i, o) in self.objects.iter().enumerate() {
            let (a, v) = o.sample(k, x, y);
            if a > 0.0 {
                g += a * (v - g);
                weight *= 1.0 - a;
                if a >= weight {
                    (label, weight) = (LABEL_OBJECT0 + i as u8, a);
                }
            }
        }
        if let Some((n, map)) = &self.near {
            let (nx, ny) = map.at(x, y);
            let (a, v) = n.sample(nx, ny, self.rows);
            if a > 0.0 {
                g += a * (v - g);
                weight *= 1.0 - a;
                if a >= weight {
                    (label, weight) = (LABEL_NEAR, a);
                }
            }
        }
        (g, label, weight)
    }

    fn render_clean(&self, k: usize) -> CleanRender {
        let n = self.rows * self.cols;
        let (mut value, mut label, mut weight) = (vec![0.0f32; n], vec![0u8; n], vec![0.0f32; n]);
        let cols = self.cols;
        value
            .par_chunks_mut(cols)
            .zip(label.par_chunks_mut(cols))
            .zip(weight.par_chunks_mut(cols))
            .enumerate()
            .for_each(|(r, ((gv, lv), wv))| {
                for c in 0..cols {
                    (gv[c], lv[c], wv[c]) = self.composite(k, c as f64, r as f64);
                }
            });
        CleanRender { value, label, weight }
    }

    /// Boxes of frame `k` (module docs for the rule).
    fn boxes(&self, k: usize) -> Vec<ObjectBox> {
        let mut out = Vec::new();
        for (i, o) in self.objects.iter().enumerate() {
            let st = &o.states[k];
            let reach = o.reach(k);
            let (c0, c1) = (
                (st.centre[0] - reach).floor() as i64,
                (st.centre[0] + reach).ceil() as i64,
            );
            let (r0, r1) = (
                (st.centre[1] - reach).floor() as i64,
                (st.centre[1] + reach).ceil() as i64,
            );
            let (mut total, mut visible) = (0.0f64, 0.0f64);
            let (mut bx0, mut bx1, mut by0, mut by1) = (i64::MAX, i64::MIN, i64::MAX, i64::MIN);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    let (x, y) = (c as f64, r as f64);
                    let a = f64::from(o.sample(k, x, y).0);
                    if a <= 0.0 {
                        continue;
                    }
                    total += a;
                    if c < 0 || r < 0 || c >= self.cols as i64 || r >= self.rows as i64 {
                        continue;
                    }
                    (bx0, bx1, by0, by1) = (bx0.min(c), bx1.max(c), by0.min(r), by1.max(r));
                    let mut w = a;
                    for later in &self.objects[i + 1..] {
                        w *= 1.0 - f64::from(later.sample(k, x, y).0);
                    }
                    if let Some((n, map)) = &self.near {
                        let (nx, ny) = map.at(x, y);
                        w *= 1.0 - f64::from(n.sample(nx, ny, self.rows).0);
                    }
                    visible += w;
                }
            }
            let frac = if total > 0.0 { visible / total } else { 0.0 };
            if frac >= 0.5 && bx0 <= bx1 {
                out.push(ObjectBox {
                    id: o.id,
                    bbox: BBox::new(bx0 as f64, by0 as f64, (bx1 - bx0 + 1) as f64, (by1 - by0 + 1) as f64),
                    visible: frac,
                });
            }
        }
        out
    }

    /// The true flow of frame `k` from its labels.
    fn true_flow(&self, k: usize, labels: &[u8]) -> Flow {
        let (rows, cols) = (self.rows, self.cols);
        let m = &self.motions[k];
        let near_d = self.near.as_ref().map_or(1.0, |(n, _)| n.depth_ratio);
        let mut u = vec![0.0f32; rows * cols];
        let mut v = vec![0.0f32; rows * cols];
        u.par_chunks_mut(cols)
            .zip(v.par_chunks_mut(cols))
            .enumerate()
            .for_each(|(r, (lu, lv))| {
                for c in 0..cols {
                    let (x, y) = (c as f64, r as f64);
                    let (a, b) = match labels[r * cols + c] {
                        LABEL_FAR => m.flow_at(x, y, rows, cols, 1.0),
                        LABEL_NEAR => m.flow_at(x, y, rows, cols, near_d),
                        LABEL_PLUME => self
                            .plume
                            .as_ref()
                            .and_then(|p| p.flow_at(k, x, y))
                            .unwrap_or_else(|| m.flow_at(x, y, rows, cols, 1.0)),
                        l => self.objects[usize::from(l - LABEL_OBJECT0)].flow_at(k, x, y),
                    };
                    lu[c] = a as f32;
                    lv[c] = b as f32;
                }
            });
        Flow::new(
            Array2::from_shape_vec((rows, cols), u).expect("rows × cols"),
            Array2::from_shape_vec((rows, cols), v).expect("rows × cols"),
        )
    }

    fn occlusion(&self, now: &CleanRender, next: &CleanRender, flow: &Flow) -> Array2<bool> {
        let (rows, cols) = (self.rows, self.cols);
        let (fu, fv) = (
            flow.u().as_slice().expect("standard"),
            flow.v().as_slice().expect("standard"),
        );
        // The label that fills the bicubic footprint (rows r−1..r+2, columns c−1..c+2, cut to
        // the frame) of each pixel of the next frame purely, or MIXED: one pass per axis.
        const MIXED: u8 = u8::MAX;
        let pure: Vec<u8> = next
            .label
            .iter()
            .zip(&next.weight)
            .map(|(&l, &w)| if w >= PURE { l } else { MIXED })
            .collect();
        let span = |n: usize, i: usize| (i.saturating_sub(1), (i + 2).min(n - 1));
        let mut across = vec![MIXED; rows * cols];
        across.par_chunks_mut(cols).enumerate().for_each(|(r, line)| {
            let src = &pure[r * cols..(r + 1) * cols];
            for (c, o) in line.iter_mut().enumerate() {
                let (a, b) = span(cols, c);
                let l = src[a];
                *o = if src[a..=b].iter().all(|&x| x == l) { l } else { MIXED };
            }
        });
        let mut block = vec![MIXED; rows * cols];
        block.par_chunks_mut(cols).enumerate().for_each(|(r, line)| {
            let (a, b) = span(rows, r);
            for (c, o) in line.iter_mut().enumerate() {
                let l = across[a * cols + c];
                *o = if (a..=b).all(|rr| across[rr * cols + c] == l) {
                    l
                } else {
                    MIXED
                };
            }
        });
        let mut occ = vec![false; rows * cols];
        occ.par_chunks_mut(cols).enumerate().for_each(|(r, line)| {
            for (c, o) in line.iter_mut().enumerate() {
                let i = r * cols + c;
                let (x, y) = (c as f64 + f64::from(fu[i]), r as f64 + f64::from(fv[i]));
                *o = if now.weight[i] < PURE
                    || !(x >= 0.0 && y >= 0.0 && x <= (cols - 1) as f64 && y <= (rows - 1) as f64)
                {
                    true
                } else {
                    block[y as usize * cols + x as usize] != now.label[i]
                };
            }
        });
        Array2::from_shape_vec((rows, cols), occ).expect("rows × cols")
    }

    /// Renders the next frame, or `None` after the last.
    pub fn next_frame(&mut self) -> Option<Result<SimulatedFrame, Error>> {
        let k = self.next;
        if k >= self.params.frames {
            return None;
        }
        self.next += 1;
        let mut now = match self.current.take() {
            Some(c) => c,
            None => self.render_clean(k),
        };
        let (rows, cols) = (self.rows, self.cols);
        // The labels and weights of `now` are still needed (flow, occlusion); its values are not.
        let clean = Array2::from_shape_vec((rows, cols), std::mem::take(&mut now.value)).expect("rows × cols");
        let degraded = match self.degrader.take() {
            Some(mut d) => {
                let out = d.next_with(|x, y| self.composite(k, x, y).0);
                self.degrader = Some(d);
                match out {
                    Ok(x) => x,
                    Err(e) => return Some(Err(e)),
                }
            }
            None => (clean.clone(), Flow::zeros(rows, cols)),
        };
        let boxes = self.boxes(k);
        let (camera, flow, occlusion) = if k + 1 < self.params.frames {
            let m = self.motions[k];
            let flow = self.true_flow(k, &now.label);
            self.far.advance(&m);
            if let Some((_, map)) = &mut self.near {
                map.advance(&m);
            }
            let next = self.render_clean(k + 1);
            let occ = self.occlusion(&now, &next, &flow);
            self.current = Some(next);
            (Some(m), Some(flow), Some(occ))
        } else {
            (None, None, None)
        };
        Some(Ok(SimulatedFrame {
            index: k,
            frame: degraded.0,
            clean,
            tilt: degraded.1,
            labels: Array2::from_shape_vec((rows, cols), now.label).expect("rows × cols"),
            camera,
            flow,
            occlusion,
            boxes,
        }))
    }
}

impl Iterator for SceneRenderer {
    type Item = Result<SimulatedFrame, Error>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_frame()
    }
}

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
                    let c = o.states[k].centre;
                    let (a, z) = if k + 1 < o.states.len() {
                        (k, k + 1)
                    } else {
                        (k.saturating_sub(1), k)
                    };
                    let (p, q) = (o.states[a].centre, o.states[z].centre);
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
        turbulence: r.turbulence,
        frames: Vec::with_capacity(n),
        clean: Vec::with_capacity(n),
        tilt: Vec::with_capacity(n),
        labels: Vec::with_capacity(n),
        camera: Vec::with_capacity(n),
        flows: Vec::with_capacity(n),
        occlusion: Vec::with_capacity(n),
        objects: r.objects.clone(),
        tracks: Vec::new(),
    };
    let mut boxes = Vec::with_capacity(n);
    while let Some(f) = r.next_frame() {
        let f = f?;
        seq.frames.push(f.frame);
        seq.clean.push(f.clean);
        seq.tilt.push(f.tilt);
        seq.labels.push(f.labels);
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
