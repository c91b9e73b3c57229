//! The detector: thresholds, masks and regions for every field of a volume (see
//! [`crate::detect`]).

use std::borrow::Cow;

use ndarray::{Array2, ArrayView2, ArrayView3, Axis};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::group::{cored, group_by_flow, split_incoherent};
use super::regions::{hysteresis, labelled_regions, mask_to_array, Morphology};
use super::threshold::{robust_thresholds, thresholds, FieldStats, Statistics, Threshold};
use super::{DetectParams, Error};
use crate::core::{Complex, Detection, FlowVolume, RegionFlow};

/// The optical flow `V` and the camera-model flow `M` of a volume, `T × H × W` each: given to
/// the detector, each detection carries their means over its region ([`RegionFlow`]).
#[derive(Debug, Clone, Copy)]
pub struct MotionVolumes<'a> {
    /// The optical flow `V`.
    pub image: &'a FlowVolume,
    /// The camera-model flow `M`.
    pub camera: &'a FlowVolume,
}

/// [`MotionVolumes`] as array views (`T × H × W` each), for a caller whose flows are not in
/// [`FlowVolume`]s (memory it does not own, such as a numpy array): see
/// [`Detector::detect_views`].
#[derive(Debug, Clone, Copy)]
pub struct MotionViews<'a> {
    /// The optical flow `V`.
    pub image: ArrayView3<'a, Complex>,
    /// The camera-model flow `M`.
    pub camera: ArrayView3<'a, Complex>,
}

impl<'a> From<MotionVolumes<'a>> for MotionViews<'a> {
    fn from(m: MotionVolumes<'a>) -> Self {
        MotionViews {
            image: m.image.as_complex().view(),
            camera: m.camera.as_complex().view(),
        }
    }
}

/// The detections of a whole volume, with each field's threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VolumeDetections {
    /// Detections ordered by frame, then by the raster order of each region's first pixel.
    pub detections: Vec<Detection>,
    /// `T_i` (with `𝔐_i`, `σ_i`) for each field `i`.
    pub thresholds: Vec<Threshold>,
}

/// A detector with validated parameters and its structuring elements.
#[derive(Debug, Clone)]
pub struct Detector {
    params: DetectParams,
    morphology: Morphology,
}

impl Detector {
    /// A detector; fails on parameters outside their documented ranges.
    pub fn new(params: DetectParams) -> Result<Self, Error> {
        params.validate()?;
        let morphology = Morphology::new(params.open_radius, params.close_radius);
        Ok(Detector { params, morphology })
    }

    /// The parameters in use.
    pub fn params(&self) -> &DetectParams {
        &self.params
    }

    /// The thresholds `T_i` of a `T × H × W` volume of magnitudes.
    pub fn thresholds(&self, magnitudes: ArrayView3<'_, f32>) -> Result<Vec<Threshold>, Error> {
        let stats = magnitudes
            .axis_iter(Axis(0))
            .into_par_iter()
            .enumerate()
            .map(|(i, plane)| FieldStats::of(i, plane))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(match self.params.statistics {
            Statistics::Paper => thresholds(&stats, self.params.window, self.params.k),
            Statistics::Robust => {
                let planes: Vec<ArrayView2<'_, f32>> = magnitudes.axis_iter(Axis(0)).collect();
                robust_thresholds(&planes, &stats, self.params.window, self.params.k)
            }
        })
    }

    /// The lower threshold `𝔐_i + grow_k·σ_i` that regions grow into, when it lies below `T_i`.
    fn grow_threshold(&self, threshold: &Threshold) -> Option<f64> {
        (self.params.grow_k < self.params.k).then_some(threshold.mean + self.params.grow_k * threshold.std)
    }

    /// The cleaned mask (0/255) whose regions are the detections: `‖F‖ > T_i`, opened, closed;
    /// with hysteresis, the cleaned mask of the lower threshold restricted to the regions that
    /// hold a pixel of that one.
    fn cleaned(&self, magnitude: ArrayView2<'_, f32>, threshold: &Threshold) -> Result<image::GrayImage, Error> {
        let seeds = self.morphology.mask(magnitude, threshold.value)?;
        match self.grow_threshold(threshold) {
            None => Ok(seeds),
            Some(low) => Ok(hysteresis(&self.morphology.mask(magnitude, low)?, &seeds)),
        }
    }

    /// The cleaned mask of one field (`‖F‖ > T_i`, opened, closed, grown), as booleans.
    pub fn mask(&self, magnitude: ArrayView2<'_, f32>, threshold: &Threshold) -> Result<Array2<bool>, Error> {
        Ok(mask_to_array(&self.cleaned(magnitude, threshold)?))
    }

    /// The labels of the cleaned mask's 8-connected regions (0 outside, `1 …` in the raster
    /// order of each region's first pixel, as [`Detector::detect_field`] numbers them) and
    /// each region's bounding box, so that a detection's pixels can be found again from its
    /// box.
    pub fn region_labels(
        &self,
        magnitude: ArrayView2<'_, f32>,
        threshold: &Threshold,
    ) -> Result<(Array2<u32>, Vec<crate::core::BBox>), Error> {
        let labels = components(&self.cleaned(magnitude, threshold)?);
        Ok(labelled(&[&labels], magnitude.dim()))
    }

    /// [`Detector::region_labels`] of a field detected from two scales
    /// ([`Detector::detect_scales`]): with refinement and `single` (the field's own magnitude
    /// and threshold, with the field's own values it is the magnitude of), the regions of
    /// both refined masks, numbered in the order the detections come (the field's own
    /// regions first).
    pub fn scale_labels(
        &self,
        integrated: (ArrayView2<'_, f32>, &Threshold),
        single: Option<(ArrayView2<'_, f32>, &Threshold, ArrayView2<'_, Complex>)>,
    ) -> Result<(Array2<u32>, Vec<crate::core::BBox>), Error> {
        match single.filter(|_| self.refines()) {
            None => self.region_labels(integrated.0, integrated.1),
            Some((m, t, z)) => {
                let (sharp, rest) = self.refined_labels(integrated, (m, t), Some(z))?;
                Ok(labelled(&[&sharp, &rest], integrated.0.dim()))
            }
        }
    }

    /// The detections of one field `frame` given its threshold; with `motion` (that field's
    /// optical flow and camera-model flow), each carries its [`RegionFlow`].
    pub fn detect_field(
        &self,
        frame: usize,
        magnitude: ArrayView2<'_, f32>,
        threshold: &Threshold,
        motion: Option<(ArrayView2<'_, Complex>, ArrayView2<'_, Complex>)>,
    ) -> Result<Vec<Detection>, Error> {
        let labels = components(&self.cleaned(magnitude, threshold)?);
        Ok(self.detections_in(frame, &labels, magnitude, threshold, motion))
    }

    /// The detections of the regions of a label image ([`labelled_regions`]), their peaks
    /// read from `magnitude` (scored against `threshold`) and their region flows from `motion`.
    fn detections_in(
        &self,
        frame: usize,
        labels: &[u32],
        magnitude: ArrayView2<'_, f32>,
        threshold: &Threshold,
        motion: Option<(ArrayView2<'_, Complex>, ArrayView2<'_, Complex>)>,
    ) -> Vec<Detection> {
        // T_i > 0 whenever the mask holds a pixel (magnitudes are ≥ 0 and one exceeds T_i);
        // the floor only guards the division.
        let t = threshold.value.max(f64::MIN_POSITIVE);
        let planes: Vec<ArrayView2<'_, Complex>> = motion.into_iter().flat_map(|(v, m)| [v, m]).collect();
        labelled_regions(labels, magnitude, &planes)
            .into_iter()
            .filter(|r| r.area >= self.params.min_area)
            .map(|r| Detection {
                frame,
                centroid: r.centroid,
                bbox: r.bbox,
                area: r.area,
                score: f64::from(r.peak) / t,
                flow: (r.means.len() == 2).then(|| RegionFlow {
                    image: r.means[0],
                    camera: r.means[1],
                }),
            })
            .collect()
    }

    /// Whether detection refines integrated regions by the field's own (see
    /// [`DetectParams::refine`]): integration on and refinement asked for.
    pub fn refines(&self) -> bool {
        self.params.integrate > 1 && self.params.refine
    }

    /// The two label images of a refined detection ([`DetectParams::refine`]), numbered as
    /// [`labelled_regions`] wants them: the regions of the field's own cleaned mask (`single`,
    /// those of at least `min_area` pixels; with `field`, its own values, those whose flow
    /// points two ways split by [`split_incoherent`]) that touch the integrated mask, grouped
    /// by the integrated region they touch (one that touches several goes with the first in
    /// label order) and, with `field`, by flow ([`group_by_flow`]), and the integrated regions
    /// that none of those touches.
    fn refined_labels(
        &self,
        integrated: (ArrayView2<'_, f32>, &Threshold),
        single: (ArrayView2<'_, f32>, &Threshold),
        field: Option<ArrayView2<'_, Complex>>,
    ) -> Result<(Vec<u32>, Vec<u32>), Error> {
        let wide = components(&self.cleaned(integrated.0, integrated.1)?);
        let mut own = without_small(components(&self.cleaned(single.0, single.1)?), self.params.min_area);
        if let Some(z) = field {
            split_incoherent(&mut own, z, self.params.min_area, self.params.split_coherence);
        }
        let count = |l: &[u32]| l.iter().copied().max().unwrap_or(0) as usize + 1;
        // Each own region's integrated region: the smallest label it touches, 0 for none.
        let mut key = vec![0u32; count(&own)];
        for (&o, &w) in own.iter().zip(&wide) {
            if o != 0 && w != 0 && (key[o as usize] == 0 || w < key[o as usize]) {
                key[o as usize] = w;
            }
        }
        // Grouped by integrated region and flow.
        let of = group_by_flow(&own, &key, field, self.params.group_difference);
        let mut sharp: Vec<u32> = own.iter().map(|&o| of[o as usize]).collect();
        let mut touched = vec![false; count(&wide)];
        for (&s, &w) in sharp.iter().zip(&wide) {
            touched[w as usize] |= s != 0 && w != 0;
        }
        let mut rest: Vec<u32> = wide.iter().map(|&w| if touched[w as usize] { 0 } else { w }).collect();
        cored(
            &mut sharp,
            single.0,
            self.params.core,
            self.params.core_level,
            self.params.min_area,
        );
        cored(
            &mut rest,
            integrated.0,
            self.params.core,
            self.params.core_level,
            self.params.min_area,
        );
        Ok((renumbered(&sharp), renumbered(&rest)))
    }

    /// The detections of one field from its two scales: with [`Detector::refines`] and
    /// `single` given, the refined detection ([`DetectParams::refine`]; the field's own
    /// regions first, scored and measured on `single`, then the integrated regions left,
    /// on `integrated`), otherwise [`Detector::detect_field`] on `integrated`.
    pub(super) fn detect_scales(
        &self,
        frame: usize,
        integrated: Scale<'_>,
        single: Option<Scale<'_>>,
    ) -> Result<Vec<Detection>, Error> {
        match single.filter(|_| self.refines()) {
            None => self.detect_field(frame, integrated.magnitude, integrated.threshold, integrated.motion),
            Some(single) => {
                let (sharp, rest) = self.refined_labels(
                    (integrated.magnitude, integrated.threshold),
                    (single.magnitude, single.threshold),
                    single.field,
                )?;
                let mut out = self.detections_in(frame, &sharp, single.magnitude, single.threshold, single.motion);
                out.extend(self.detections_in(
                    frame,
                    &rest,
                    integrated.magnitude,
                    integrated.threshold,
                    integrated.motion,
                ));
                Ok(out)
            }
        }
    }

    /// The magnitudes field `i` of `flows` is detected on: `|Ṽ_i|`, or with
    /// [`DetectParams::integrate`] `= n > 1` the magnitude of the mean of the `n` fields
    /// that [`DetectParams::span`] pools for `i` (those inside the clip).
    pub fn field_magnitude(&self, flows: &FlowVolume, i: usize) -> Array2<f32> {
        self.view_magnitude(flows.as_complex().view(), i)
    }

    /// [`Detector::field_magnitude`] of a `T × H × W` view.
    fn view_magnitude(&self, flows: ArrayView3<'_, Complex>, i: usize) -> Array2<f32> {
        match self.field_mean(flows, i) {
            Some(mean) => mean.mapv(|z| z.norm()),
            None => flows.index_axis(Axis(0), i).mapv(|z| z.norm()),
        }
    }

    /// With [`DetectParams::integrate`] `= n > 1`, the mean of the `n` fields of `volume`
    /// that [`DetectParams::span`] pools for field `i` (those inside the clip); `None`
    /// without integration.
    fn field_mean(&self, volume: ArrayView3<'_, Complex>, i: usize) -> Option<Array2<Complex>> {
        let len = volume.len_of(Axis(0));
        if self.params.integrate < 2 || len < 2 {
            return None;
        }
        let (lo, hi) = self.params.span(i, len - 1);
        Some(mean_of((lo..=hi).map(|j| volume.index_axis(Axis(0), j))))
    }

    /// The magnitudes of one field detection runs on, from the fields its integration pools
    /// (`planes`: the field alone, or the fields [`DetectParams::span`] pools for it, in
    /// order), as [`Detector::field_magnitude`] makes them.
    pub(super) fn magnitude_of(&self, planes: &[ArrayView2<'_, Complex>], centre: usize) -> Array2<f32> {
        if self.params.integrate < 2 || planes.len() < 2 {
            return planes[centre].mapv(|z| z.norm());
        }
        mean_of(planes.iter().cloned()).mapv(|z| z.norm())
    }

    /// Detections on a `T × H × W` volume of magnitudes (field `i` gives frame `i`).
    pub fn detect_magnitudes(&self, magnitudes: ArrayView3<'_, f32>) -> Result<VolumeDetections, Error> {
        let th = self.thresholds(magnitudes)?;
        let per_field = magnitudes
            .axis_iter(Axis(0))
            .into_par_iter()
            .zip(th.par_iter())
            .enumerate()
            .map(|(i, (plane, t))| self.detect_field(i, plane, t, None))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(VolumeDetections {
            detections: per_field.into_iter().flatten().collect(),
            thresholds: th,
        })
    }

    /// Detections on the magnitude `|Vx + i·Vy|` of a flow volume (field `i` gives frame `i`),
    /// one field's magnitude at a time.
    pub fn detect_flows(&self, flows: &FlowVolume) -> Result<VolumeDetections, Error> {
        self.detect_flows_with(flows, None)
    }

    /// [`Detector::detect_flows`], with each detection's [`RegionFlow`] measured on `motion`
    /// (of the same shape as `flows`; a mismatch is [`Error::ShapeMismatch`]).
    pub fn detect_flows_with(
        &self,
        flows: &FlowVolume,
        motion: Option<MotionVolumes<'_>>,
    ) -> Result<VolumeDetections, Error> {
        self.detect_views(flows.as_complex().view(), motion.map(MotionViews::from))
    }

    /// [`Detector::detect_flows_with`] on array views of the flows (any strides), so that a
    /// caller need not copy memory it does not own into a [`FlowVolume`].
    pub fn detect_views(
        &self,
        flows: ArrayView3<'_, Complex>,
        motion: Option<MotionViews<'_>>,
    ) -> Result<VolumeDetections, Error> {
        let len = flows.len_of(Axis(0));
        if let Some(m) = motion {
            for (name, v) in [("optical flow", m.image), ("camera flow", m.camera)] {
                if v.dim() != flows.dim() {
                    return Err(Error::ShapeMismatch {
                        name,
                        found: v.dim(),
                        expected: flows.dim(),
                    });
                }
            }
        }
        // The field's own magnitudes `|Ṽ_i|`, for the refinement.
        let own = |i: usize| flows.index_axis(Axis(0), i).mapv(|z| z.norm());
        let integrated = self.scale_thresholds(len, |i| self.view_magnitude(flows, i))?;
        let single = if self.refines() {
            Some(self.scale_thresholds(len, own)?)
        } else {
            None
        };
        let per_field = (0..len)
            .into_par_iter()
            .map(|i| {
                // Region flows over the same fields as the magnitudes: with integration, the
                // windowed means of the optical and camera flows.
                let means = motion.and_then(|m| Some((self.field_mean(m.image, i)?, self.field_mean(m.camera, i)?)));
                let field_motion = motion.map(|m| {
                    (
                        m.image.index_axis_move(Axis(0), i),
                        m.camera.index_axis_move(Axis(0), i),
                    )
                });
                let planes = match &means {
                    Some((v, c)) => Some((v.view(), c.view())),
                    None => field_motion,
                };
                let wide = integrated.field(i, |i| self.view_magnitude(flows, i));
                let sharp = single.as_ref().map(|s| (s.field(i, own), &s.thresholds[i]));
                self.detect_scales(
                    i,
                    Scale {
                        magnitude: wide.view(),
                        threshold: &integrated.thresholds[i],
                        motion: planes,
                        field: None,
                    },
                    sharp.as_ref().map(|(m, t)| Scale {
                        magnitude: m.view(),
                        threshold: t,
                        motion: field_motion,
                        field: Some(flows.index_axis(Axis(0), i)),
                    }),
                )
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(VolumeDetections {
            detections: per_field.into_iter().flatten().collect(),
            thresholds: integrated.thresholds,
        })
    }

    /// The thresholds of `len` fields whose magnitudes `magnitude(i)` makes. The robust
    /// statistics need every field's magnitudes at once: they are computed once and kept for
    /// the statistics and the detection. The paper's need only each field's summary: each
    /// field's magnitudes are made where they are used and dropped.
    fn scale_thresholds(
        &self,
        len: usize,
        magnitude: impl Fn(usize) -> Array2<f32> + Sync,
    ) -> Result<ScaleThresholds, Error> {
        let kept: Option<Vec<Array2<f32>>> = match self.params.statistics {
            Statistics::Robust => Some((0..len).into_par_iter().map(&magnitude).collect()),
            Statistics::Paper => None,
        };
        let scale = ScaleThresholds {
            kept,
            thresholds: Vec::new(),
        };
        let stats = (0..len)
            .into_par_iter()
            .map(|i| FieldStats::of(i, scale.field(i, &magnitude).view()))
            .collect::<Result<Vec<_>, _>>()?;
        let thresholds = match &scale.kept {
            None => thresholds(&stats, self.params.window, self.params.k),
            Some(mags) => {
                let views: Vec<ArrayView2<'_, f32>> = mags.iter().map(|m| m.view()).collect();
                robust_thresholds(&views, &stats, self.params.window, self.params.k)
            }
        };
        Ok(ScaleThresholds { thresholds, ..scale })
    }
}

/// The thresholds of one scale of a volume, with its magnitudes where the statistics kept them.
struct ScaleThresholds {
    kept: Option<Vec<Array2<f32>>>,
    thresholds: Vec<Threshold>,
}

impl ScaleThresholds {
    /// Field `i`'s magnitudes: kept, or made by `magnitude`.
    fn field(&self, i: usize, magnitude: impl Fn(usize) -> Array2<f32>) -> Cow<'_, Array2<f32>> {
        match &self.kept {
            Some(m) => Cow::Borrowed(&m[i]),
            None => Cow::Owned(magnitude(i)),
        }
    }
}

/// The mean of `planes` (at least one), summed in order then divided: the windowed mean of
/// [`DetectParams::integrate`].
pub(super) fn mean_of<'a>(mut planes: impl Iterator<Item = ArrayView2<'a, Complex>>) -> Array2<Complex> {
    let mut sum = planes.next().expect("at least one plane").to_owned();
    let mut n = 1usize;
    for p in planes {
        sum += &p;
        n += 1;
    }
    let n = n as f32;
    sum.mapv_inplace(|z| z / n);
    sum
}

/// One scale of a field given to [`Detector::detect_scales`]: the magnitudes detection runs
/// on, their threshold and the flows the region flows are measured on.
#[derive(Clone, Copy)]
pub(super) struct Scale<'a> {
    pub magnitude: ArrayView2<'a, f32>,
    pub threshold: &'a Threshold,
    pub motion: Option<(ArrayView2<'a, Complex>, ArrayView2<'a, Complex>)>,
    /// The complex values `magnitude` is the magnitude of (the field's own cartoon), for the
    /// refinement's flow rules ([`DetectParams::split_coherence`],
    /// [`DetectParams::group_difference`]); `None` for the integrated scale.
    pub field: Option<ArrayView2<'a, Complex>>,
}

/// A label image with its regions of fewer than `min_area` pixels set to 0 (the others keep
/// their labels, so the numbering may have gaps).
fn without_small(mut labels: Vec<u32>, min_area: usize) -> Vec<u32> {
    let mut area = vec![0usize; labels.iter().copied().max().unwrap_or(0) as usize + 1];
    for &l in &labels {
        area[l as usize] += 1;
    }
    for l in &mut labels {
        if area[*l as usize] < min_area {
            *l = 0;
        }
    }
    labels
}

/// `labels` (gaps allowed) renumbered `1 …` in the raster order of each label's first pixel,
/// as [`labelled_regions`] wants them.
fn renumbered(labels: &[u32]) -> Vec<u32> {
    let mut to = vec![0u32; labels.iter().copied().max().unwrap_or(0) as usize + 1];
    let mut next = 0u32;
    labels
        .iter()
        .map(|&l| {
            if l != 0 && to[l as usize] == 0 {
                next += 1;
                to[l as usize] = next;
            }
            to[l as usize]
        })
        .collect()
}

/// The 8-connected components of a 0/255 mask, numbered `1 …` in the raster order of their
/// first pixel (0 outside), as a raster-order label image.
fn components(mask: &image::GrayImage) -> Vec<u32> {
    imageproc::region_labelling::connected_components(
        mask,
        imageproc::region_labelling::Connectivity::Eight,
        image::Luma([0u8]),
    )
    .into_raw()
}

/// One label image and the boxes of its regions from label images of disjoint regions
/// (each numbered as [`labelled_regions`] wants), numbered image by image.
fn labelled(parts: &[&[u32]], (h, w): (usize, usize)) -> (Array2<u32>, Vec<crate::core::BBox>) {
    let zeros = Array2::<f32>::zeros((h, w));
    let mut out = Array2::<u32>::zeros((h, w));
    let mut boxes = Vec::new();
    for labels in parts {
        let offset = boxes.len() as u32;
        boxes.extend(labelled_regions(labels, zeros.view(), &[]).into_iter().map(|r| r.bbox));
        for (o, &l) in out.iter_mut().zip(labels.iter()) {
            if l != 0 {
                *o = l + offset;
            }
        }
    }
    (out, boxes)
}

/// Detections on a flow volume with the given parameters ([`Detector::detect_flows`]).
pub fn detect_volume(flows: &FlowVolume, params: &DetectParams) -> Result<VolumeDetections, Error> {
    Detector::new(params.clone())?.detect_flows(flows)
}

/// Detections on a flow volume, each with the mean optical and camera flows over its region
/// ([`Detector::detect_flows_with`]).
pub fn detect_volume_with(
    flows: &FlowVolume,
    motion: MotionVolumes<'_>,
    params: &DetectParams,
) -> Result<VolumeDetections, Error> {
    Detector::new(params.clone())?.detect_flows_with(flows, Some(motion))
}

#[cfg(test)]
#[path = "detector_tests.rs"]
mod tests;
