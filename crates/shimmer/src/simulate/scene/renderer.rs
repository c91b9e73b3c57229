//! [`SceneRenderer`]: a scene rendered frame after frame, the stream other code reads a
//! simulation from (issue 15).

use ndarray::Array2;
use rayon::prelude::*;

use super::super::background::Background;
use super::super::camera::{self, CameraMode, PullbackMap};
use super::super::degrade::Degrader;
use super::super::error::Error;
use super::super::fence::NearLayerParams;
use super::super::interp::fill_pair;
use super::super::leash::{self, Leash};
use super::super::lifecycle::{self, Stage};
use super::super::objects::{self, ObjectPath, ObjectState};
use super::super::plume::Plume;
use super::super::turbulence::Turbulence;
use super::super::{follow, LONG_SEQUENCE};
use super::{ObjectBox, SceneParams, SimulatedFrame, LABEL_FAR, LABEL_NEAR, LABEL_OBJECT0, LABEL_PLUME, PURE};
use crate::core::{BBox, Flow};
use crate::motion::RigidMotion;

struct CleanRender {
    value: Vec<f32>,
    label: Vec<u8>,
    weight: Vec<f32>,
}

/// The objects drawn in one frame: indices into the scene's objects in drawing (id) order,
/// and which one each label slot holds.
struct Drawn {
    k: usize,
    list: Vec<usize>,
    by_slot: Vec<Option<usize>>,
}

/// The truth of one frame without its pixels ([`SceneRenderer::next_truth`]).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameTruth {
    /// 0-based frame number.
    pub index: usize,
    /// As [`SimulatedFrame::boxes`].
    pub boxes: Vec<ObjectBox>,
    /// As [`SimulatedFrame::label_ids`].
    pub label_ids: Vec<Option<u64>>,
}

/// A simulated scene as a stream: an iterator of [`SimulatedFrame`]s, each the frame, its
/// truth boxes ([`SimulatedFrame::boxes`]) and its labels with their ids
/// ([`SimulatedFrame::label_ids`]), rendered when asked for and holding only what the next
/// frame needs, so memory does not grow with the sequence (issue 15): the current clean
/// frame, the camera's coordinate maps, the turbulence's state, the dust alive, the
/// background (a window of it, made in tiles, for long sequences and the short ones the
/// simulator before issue 15 failed on; one canvas otherwise), and the plan: the camera motion
/// and the objects' states, some 50 bytes per frame and object.
///
/// Frame `k` depends on the frames before it only through that state: [`Iterator::nth`]
/// (and so [`Iterator::skip`]) carries the state past the frames it skips without rendering
/// them (a few times faster than rendering: the turbulence's random fields are still drawn),
/// and gives what rendering them would have left, bit for bit. [`super::render_scene`]
/// collects the whole stream in memory.
///
/// ```
/// use shimmer::simulate::{preset, SceneRenderer};
///
/// let mut p = preset("tiny").unwrap();
/// p.frames = 2000;
/// let mut stream = SceneRenderer::new(&p).unwrap();
/// let f = stream.nth(1500).unwrap().unwrap(); // frames 0 … 1499 are not rendered
/// assert_eq!(f.index, 1500);
/// for b in &f.boxes {
///     assert!(f.label_ids.contains(&Some(b.id)));
/// }
/// ```
pub struct SceneRenderer {
    params: SceneParams,
    rows: usize,
    cols: usize,
    motions: Vec<RigidMotion>,
    objects: Vec<ObjectPath>,
    background: Background,
    far: PullbackMap,
    near: Option<(NearLayerParams, PullbackMap)>,
    plume: Option<Plume>,
    turbulence: Option<Turbulence>,
    degrader: Option<Degrader>,
    next: usize,
    current: Option<CleanRender>,
    /// The number of label slots ([`SimulatedFrame::label_ids`]).
    slots: usize,
}

impl SceneRenderer {
    /// Validates the parameters and plans the sequence: camera motions, object paths, and
    /// the background.
    pub fn new(params: &SceneParams) -> Result<Self, Error> {
        params.validate()?;
        let (rows, cols, frames, seed) = (params.height, params.width, params.frames, params.seed);
        let turbulence = params.turbulence.as_ref().map(Turbulence::new).transpose()?;
        let degrader = turbulence
            .map(|t| Degrader::from_spec(t, rows, cols, frames, seed))
            .transpose()?;
        let tilt_sigma = turbulence.map_or(0.0, |t| t.tilt_sigma_px);
        let blur = degrader.as_ref().map_or(0, Degrader::margin);
        let margin = blur + (4.0 * tilt_sigma).ceil() as usize + 2;
        let followed = params.camera.mode == CameraMode::Follow;
        // The camera's plan, its pose bounded or not (`bounded`: [`leash`], [`follow`]).
        let plan = |bounded: bool| -> Result<(Vec<RigidMotion>, Option<Vec<ObjectState>>), Error> {
            if followed {
                let (m, s) = follow::trajectory(
                    &params.camera,
                    &params.objects,
                    rows,
                    cols,
                    frames,
                    seed,
                    margin,
                    bounded,
                )?;
                Ok((m, Some(s)))
            } else {
                let mut m = camera::trajectory(&params.camera, rows, cols, frames, seed)?;
                if bounded {
                    Leash::for_sequence(rows, cols, frames).apply(&mut m);
                    leash::steady(&mut m, rows, cols, margin, frames);
                }
                Ok((m, None))
            }
        };
        // A sequence the simulator before issue 15 could make (short, and its background one
        // canvas of at most 16384 px a side) is made as it was; any other has its pose bounded
        // and its background made in tiles.
        let as_before = if frames <= LONG_SEQUENCE {
            let (m, s) = plan(false)?;
            match &params.background {
                Some(bg) => Some((m, s, Background::image(bg, rows, cols))),
                None => Background::one_canvas_extent(&m, rows, cols, margin)
                    .map(|e| (m, s, Background::canvas(&params.texture, &e, seed))),
            }
        } else {
            None
        };
        let (motions, followed_states, background) = match as_before {
            Some(x) => x,
            None => {
                let (m, s) = plan(true)?;
                let bg = match &params.background {
                    Some(bg) => Background::image(bg, rows, cols),
                    None => Background::tiles(&params.texture, rows, cols, seed),
                };
                (m, s, bg)
            }
        };
        let objects = if frames > LONG_SEQUENCE {
            // A sample's reach beyond the frame: the blur's, then ten tilt σ (module docs of
            // `lifecycle`).
            let stage = Stage {
                rows,
                cols,
                reach_px: blur as f64 + 10.0 * tilt_sigma + 2.0,
            };
            lifecycle::plan(&params.objects, stage, &motions, seed, followed_states.as_deref())
        } else {
            objects::plan(&params.objects, rows, cols, &motions, seed, followed_states.as_deref())
        };
        let plume = params.plume.map(|p| Plume::new(&p, rows, cols, frames, seed));
        let near = params
            .near_layer
            .map(|n| (n, PullbackMap::identity(rows, cols, margin, n.depth_ratio)));
        let far = PullbackMap::identity(rows, cols, margin, 1.0);

        let slots = objects
            .iter()
            .map(|o| usize::from(o.label_slot()) + 1)
            .max()
            .unwrap_or(0)
            .max(params.objects.count);
        let mut r = SceneRenderer {
            params: params.clone(),
            rows,
            cols,
            motions,
            objects,
            background,
            far,
            near,
            plume,
            turbulence,
            degrader,
            next: 0,
            current: None,
            slots,
        };
        r.background.cover(r.far.extent());
        Ok(r)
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

    /// The objects' looks and paths: every object the sequence will have, in id order (in a
    /// long sequence also those that replace the ones that leave,
    /// [`super::super::lifecycle`]).
    pub fn objects(&self) -> &[ObjectPath] {
        &self.objects
    }

    /// `(width, height)` of the background canvas, or of the window of it held now when the
    /// background is made in tiles ([`SceneRenderer::tiled_background`]).
    pub fn canvas_size(&self) -> (usize, usize) {
        self.background.size()
    }

    /// Whether the background is made in tiles around the view (long sequences, and short ones
    /// whose one canvas would be over 16384 px a side) rather than one canvas.
    pub fn tiled_background(&self) -> bool {
        self.background.is_tiled()
    }

    /// The number of the next frame [`Iterator::next`] gives.
    pub fn position(&self) -> usize {
        self.next
    }

    /// The objects drawn in frame `k`.
    fn drawn(&self, k: usize) -> Drawn {
        let list: Vec<usize> = (0..self.objects.len()).filter(|&i| self.objects[i].drawn(k)).collect();
        let mut by_slot = vec![None; self.slots];
        for &i in &list {
            by_slot[usize::from(self.objects[i].label_slot())] = Some(i);
        }
        Drawn { k, list, by_slot }
    }

    /// The composite at frame point `(x, y)` of frame `k`: grey level, dominant label and
    /// its weight (for tests: it finds the objects drawn in frame `k` at every call).
    #[cfg(test)]
    pub(crate) fn composite(&self, k: usize, x: f64, y: f64) -> (f32, u8, f32) {
        self.composite_in(&self.drawn(k), x, y)
    }

    /// The composite at frame point `(x, y)` of the frame whose objects are `d`: grey level,
    /// dominant label and its weight.
    #[inline]
    fn composite_in(&self, d: &Drawn, x: f64, y: f64) -> (f32, u8, f32) {
        let k = d.k;
        let (wx, wy) = self.far.at(x, y);
        let mut g = self.background.sample(wx, wy);
        let (mut label, mut weight) = (LABEL_FAR, 1.0f32);
        if let Some(p) = &self.plume {
            if p.composite(k, x, y, &mut g, &mut weight).is_some() {
                label = LABEL_PLUME;
            }
        }
        for &i in &d.list {
            let o = &self.objects[i];
            let (a, v) = o.sample(k, x, y);
            if a > 0.0 {
                g += a * (v - g);
                weight *= 1.0 - a;
                if a >= weight {
                    (label, weight) = (LABEL_OBJECT0 + o.label_slot(), a);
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

    fn render_clean(&self, d: &Drawn) -> CleanRender {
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
                    (gv[c], lv[c], wv[c]) = self.composite_in(d, c as f64, r as f64);
                }
            });
        CleanRender { value, label, weight }
    }

    /// Boxes of frame `d.k` (module docs of [`super`] for the rule; in a long sequence only
    /// objects in view, [`ObjectPath::can_box`]).
    fn boxes(&self, d: &Drawn) -> Vec<ObjectBox> {
        let k = d.k;
        let mut out = Vec::new();
        for (n, &i) in d.list.iter().enumerate() {
            let o = &self.objects[i];
            if !o.can_box(k) {
                continue;
            }
            let [c0, c1, r0, r1] = o.pixel_span(k);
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
                    for &later in &d.list[n + 1..] {
                        w *= 1.0 - f64::from(self.objects[later].sample(k, x, y).0);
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

    /// The true flow of frame `d.k` from its labels.
    fn true_flow(&self, d: &Drawn, labels: &[u8]) -> Flow {
        let (rows, cols, k) = (self.rows, self.cols, d.k);
        let m = &self.motions[k];
        let near_d = self.near.as_ref().map_or(1.0, |(n, _)| n.depth_ratio);
        let (u, v) = fill_pair(rows, cols, |r, c| {
            let (x, y) = (c as f64, r as f64);
            let (a, b) = match labels[r * cols + c] {
                LABEL_FAR => m.flow_at(x, y, rows, cols, 1.0),
                LABEL_NEAR => m.flow_at(x, y, rows, cols, near_d),
                LABEL_PLUME => self
                    .plume
                    .as_ref()
                    .and_then(|p| p.flow_at(k, x, y))
                    .unwrap_or_else(|| m.flow_at(x, y, rows, cols, 1.0)),
                l => {
                    let i = d.by_slot[usize::from(l - LABEL_OBJECT0)].expect("a drawn object's label");
                    self.objects[i].flow_at(k, x, y)
                }
            };
            (a as f32, b as f32)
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

    /// Carries the coordinate maps from frame `k` to `k + 1` and makes sure the background
    /// holds what frame `k + 1` sees.
    fn advance_maps(&mut self, k: usize) {
        let m = self.motions[k];
        self.far.advance(&m);
        if let Some((_, map)) = &mut self.near {
            map.advance(&m);
        }
        self.background.cover(self.far.extent());
    }

    /// Carries the state past the next `n` frames without rendering them ([`Iterator::nth`]).
    pub fn skip_frames(&mut self, n: usize) -> Result<(), Error> {
        let frames = self.params.frames;
        for _ in 0..n {
            let k = self.next;
            if k >= frames {
                break;
            }
            self.next += 1;
            self.current = None;
            if let Some(d) = &mut self.degrader {
                d.skip_frame()?;
            }
            if k + 1 < frames {
                self.advance_maps(k);
            }
        }
        Ok(())
    }

    /// The truth of the next frame without its pixels: what [`SceneRenderer::next_frame`]
    /// would give as its boxes and label ids, and the stream moves on by one frame without
    /// rendering it (for checks of a long sequence's truth; the frames after it are the same
    /// as if it had been rendered).
    pub fn next_truth(&mut self) -> Option<Result<FrameTruth, Error>> {
        let k = self.next;
        if k >= self.params.frames {
            return None;
        }
        let drawn = self.drawn(k);
        let truth = FrameTruth {
            index: k,
            boxes: self.boxes(&drawn),
            label_ids: self.label_ids(&drawn),
        };
        Some(self.skip_frames(1).map(|()| truth))
    }

    fn label_ids(&self, d: &Drawn) -> Vec<Option<u64>> {
        d.by_slot.iter().map(|i| i.map(|i| self.objects[i].id)).collect()
    }

    /// Renders the next frame, or `None` after the last.
    pub fn next_frame(&mut self) -> Option<Result<SimulatedFrame, Error>> {
        let k = self.next;
        let frames = self.params.frames;
        if k >= frames {
            return None;
        }
        self.next += 1;
        if let Some(p) = &mut self.plume {
            // The blobs of frames k and k + 1.
            p.advance_to(k + 1, &self.objects, &self.motions);
        }
        let drawn = self.drawn(k);
        let mut now = match self.current.take() {
            Some(c) => c,
            None => self.render_clean(&drawn),
        };
        let (rows, cols) = (self.rows, self.cols);
        // The labels and weights of `now` are still needed (flow, occlusion); its values are not.
        let clean = Array2::from_shape_vec((rows, cols), std::mem::take(&mut now.value)).expect("rows × cols");
        let degraded = match self.degrader.take() {
            Some(mut d) => {
                let out = d.next_with(|x, y| self.composite_in(&drawn, x, y).0);
                self.degrader = Some(d);
                match out {
                    Ok(x) => x,
                    Err(e) => return Some(Err(e)),
                }
            }
            None => (clean.clone(), Flow::zeros(rows, cols)),
        };
        let boxes = self.boxes(&drawn);
        let (camera, flow, occlusion) = if k + 1 < frames {
            let m = self.motions[k];
            let flow = self.true_flow(&drawn, &now.label);
            self.advance_maps(k);
            let next = self.render_clean(&self.drawn(k + 1));
            let occ = self.occlusion(&now, &next, &flow);
            self.current = Some(next);
            (Some(m), Some(flow), Some(occ))
        } else {
            (None, None, None)
        };
        let label_ids = self.label_ids(&drawn);
        Some(Ok(SimulatedFrame {
            index: k,
            frame: degraded.0,
            clean,
            tilt: degraded.1,
            labels: Array2::from_shape_vec((rows, cols), now.label).expect("rows × cols"),
            label_ids,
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

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.params.frames - self.next;
        (left, Some(left))
    }

    /// Frame `position + n` without rendering the `n` before it ([`SceneRenderer::skip_frames`]).
    fn nth(&mut self, n: usize) -> Option<Self::Item> {
        if let Err(e) = self.skip_frames(n) {
            return Some(Err(e));
        }
        self.next_frame()
    }
}

impl ExactSizeIterator for SceneRenderer {}
