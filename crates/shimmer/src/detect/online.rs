//! The detector fed one field at a time (issue 15): the same thresholds, masks and
//! detections as [`Detector::detect_flows_with`] on the whole volume, made as soon as the
//! fields they depend on have arrived.
//!
//! Field `i`'s threshold pools the magnitudes of fields `i − w + 1 … i` (the past), and with
//! [`DetectParams::integrate`] `= n` its magnitude is that of the mean of fields
//! `i − n/2 … i + n/2`; so field `i` is final once field `i + n/2` has arrived (or the stream
//! has ended), a delay of `n/2` fields (none without integration, and none with trailing
//! integration, [`DetectParams::integration`], which pools `i − n + 1 … i`). Between pushes
//! the detector keeps the last `n − 1` fields and the last `w − 1` fields' magnitudes: its
//! memory does not grow with the stream.

use std::collections::VecDeque;

use ndarray::{Array2, ArrayView2};
use rayon::prelude::*;

use super::detector::{mean_of, Scale};
use super::threshold::{pooled_threshold, robust_pooled_threshold_with, Buckets, FieldStats, Statistics, Threshold};
use super::{DetectParams, Detector, Error};
use crate::core::{Complex, Detection};

/// One field given to the [`OnlineDetector`]: the field detection runs on (the cartoon `u`,
/// or `V_c`) and, for the detections' region flows, the optical flow `V` and camera flow `M`.
#[derive(Debug, Clone)]
pub struct StreamField {
    /// The field detection runs on.
    pub on: Array2<Complex>,
    /// `V` and `M` of the same field, or `None` (no region flows).
    pub motion: Option<(Array2<Complex>, Array2<Complex>)>,
}

/// What the detector decided for one field.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldDetections {
    /// The field's index in the stream (0 for the first field pushed).
    pub field: usize,
    /// Its detections, in the raster order of each region's first pixel (`frame` = `field`).
    pub detections: Vec<Detection>,
    /// Its threshold `T_i` with `𝔐_i`, `σ_i`.
    pub threshold: Threshold,
    /// The largest magnitude of the field detection ran on (before integration), px / frame.
    pub peak: f32,
}

/// A [`Detector`] fed fields in order (module docs).
#[derive(Debug, Clone)]
pub struct OnlineDetector {
    detector: Detector,
    /// Fields from `held_from` on, as pushed.
    held: VecDeque<StreamField>,
    held_from: usize,
    /// Magnitudes and summaries of the last fields detected, oldest first, up to `w`.
    past: VecDeque<(Array2<f32>, FieldStats)>,
    /// The same for the fields' own magnitudes `|Ṽ_i|`, with refinement
    /// ([`DetectParams::refine`]); empty without.
    past_own: VecDeque<(Array2<f32>, FieldStats)>,
    /// With robust statistics, the [`Buckets`] of `past` and of `past_own`, in the same order
    /// (made once per field; not in a checkpoint, made again from the magnitudes).
    past_buckets: VecDeque<Buckets>,
    past_own_buckets: VecDeque<Buckets>,
    /// Fields pushed so far.
    pushed: usize,
    /// Fields decided so far.
    decided: usize,
}

crate::core::bin::bin_struct!(StreamField { on, motion });
crate::core::bin::bin_struct!(FieldStats { n, mean, m2 });

impl OnlineDetector {
    /// Encodes the state (not the parameters) for a checkpoint: the fields held for
    /// integration and the past magnitudes the thresholds pool.
    pub(crate) fn save(&self, out: &mut Vec<u8>) {
        use crate::core::bin::Bin;
        self.held.put(out);
        self.held_from.put(out);
        self.past.put(out);
        self.past_own.put(out);
        self.pushed.put(out);
        self.decided.put(out);
    }

    /// A detector with `params` in the state [`OnlineDetector::save`] encoded.
    pub(crate) fn restore(params: DetectParams, d: &mut crate::core::bin::Dec<'_>) -> Result<Self, String> {
        use crate::core::bin::Bin;
        let mut det = OnlineDetector::new(params).map_err(|e| e.to_string())?;
        det.held = Bin::get(d)?;
        det.held_from = Bin::get(d)?;
        det.past = Bin::get(d)?;
        det.past_own = Bin::get(d)?;
        det.past_buckets = det.buckets_of(det.past.iter().map(|(m, _)| m.view())).into();
        det.past_own_buckets = det.buckets_of(det.past_own.iter().map(|(m, _)| m.view())).into();
        det.pushed = Bin::get(d)?;
        det.decided = Bin::get(d)?;
        if det.held_from + det.held.len() != det.pushed || det.decided > det.pushed {
            return Err(format!(
                "detector state holds fields {} to {} of {} pushed, {} decided: not one state",
                det.held_from,
                det.held_from + det.held.len(),
                det.pushed,
                det.decided
            ));
        }
        Ok(det)
    }

    /// Whether every field held is `h × w`.
    pub(crate) fn planes_are(&self, h: usize, w: usize) -> bool {
        let d = (h, w);
        self.held
            .iter()
            .all(|f| f.on.dim() == d && f.motion.as_ref().is_none_or(|(v, m)| v.dim() == d && m.dim() == d))
            && self.past.iter().chain(&self.past_own).all(|(m, _)| m.dim() == d)
    }

    /// A detector for a stream of fields; fails on parameters out of range.
    pub fn new(params: DetectParams) -> Result<Self, Error> {
        Ok(OnlineDetector {
            detector: Detector::new(params)?,
            held: VecDeque::new(),
            held_from: 0,
            past: VecDeque::new(),
            past_own: VecDeque::new(),
            past_buckets: VecDeque::new(),
            past_own_buckets: VecDeque::new(),
            pushed: 0,
            decided: 0,
        })
    }

    /// Planes held now: each held field's (what detection runs on, and `V`, `M`) and the past
    /// magnitudes (and, with refinement, the fields' own); at most `integrate − 1` fields and
    /// `window − 1` magnitudes of each kind between pushes.
    pub fn planes_held(&self) -> usize {
        self.held
            .iter()
            .map(|f| 1 + 2 * usize::from(f.motion.is_some()))
            .sum::<usize>()
            + self.past.len()
            + self.past_own.len()
    }

    /// Fields a field waits for after it arrives: `integrate / 2`, none with trailing
    /// integration ([`DetectParams::delay`]).
    pub fn delay(&self) -> usize {
        self.detector.params().delay()
    }

    /// Adds the next fields and returns those that became final, in order.
    ///
    /// # Errors
    /// As [`Detector::detect_field`] (a non-finite magnitude, naming the field).
    pub fn push(&mut self, fields: Vec<StreamField>) -> Result<Vec<FieldDetections>, Error> {
        self.pushed += fields.len();
        self.held.extend(fields);
        let ready = self.pushed.saturating_sub(self.delay());
        self.decide(ready, false)
    }

    /// Decides every field still waiting (the stream has ended).
    ///
    /// # Errors
    /// As [`OnlineDetector::push`].
    pub fn finish(&mut self) -> Result<Vec<FieldDetections>, Error> {
        self.decide(self.pushed, true)
    }

    /// Decides fields `decided .. ready`; `ended` when no field follows the last one pushed.
    fn decide(&mut self, ready: usize, ended: bool) -> Result<Vec<FieldDetections>, Error> {
        let first = self.decided;
        if ready <= first {
            return Ok(Vec::new());
        }
        let delay = self.delay();
        let params = self.detector.params().clone();
        let held: Vec<&StreamField> = self.held.iter().collect();
        let at = |i: usize| held[i - self.held_from];
        // The fields that field `i`'s integration pools, of those that exist (the stream's
        // end counts as the clip's end).
        let last = self.pushed - 1;
        let span = |i: usize| params.span(i, last);
        debug_assert!(ended || (first..ready).all(|i| i + delay <= last));
        let magnitudes: Vec<Array2<f32>> = (first..ready)
            .into_par_iter()
            .map(|i| {
                let (lo, hi) = span(i);
                let planes: Vec<ArrayView2<'_, Complex>> = (lo..=hi).map(|j| at(j).on.view()).collect();
                self.detector.magnitude_of(&planes, i - lo)
            })
            .collect();
        let stats = field_stats(&magnitudes, first)?;
        let buckets = self.buckets_of(magnitudes.iter().map(|m| m.view()));
        let thresholds = pool_thresholds(
            (&self.past, &self.past_buckets),
            (&magnitudes, &buckets),
            &stats,
            &params,
        );
        // With refinement, the fields' own magnitudes and thresholds too.
        let own: Option<(Vec<Array2<f32>>, Vec<FieldStats>)> = if self.detector.refines() {
            let mags: Vec<Array2<f32>> = (first..ready)
                .into_par_iter()
                .map(|i| at(i).on.mapv(|z| z.norm()))
                .collect();
            let sts = field_stats(&mags, first)?;
            Some((mags, sts))
        } else {
            None
        };
        let own_buckets = own.as_ref().map(|(m, _)| self.buckets_of(m.iter().map(|m| m.view())));
        let own_thresholds = own
            .as_ref()
            .zip(own_buckets.as_ref())
            .map(|((m, s), b)| pool_thresholds((&self.past_own, &self.past_own_buckets), (m, b), s, &params));
        let out = (first..ready)
            .into_par_iter()
            .map(|i| {
                let k = i - first;
                let field = at(i);
                let (lo, hi) = span(i);
                // Region flows over the same fields as the magnitudes: with integration, the
                // windowed means of the optical and camera flows.
                let means = field.motion.as_ref().and_then(|_| {
                    (params.integrate > 1 && last >= 1).then(|| {
                        let pick = |which: usize| {
                            mean_of((lo..=hi).map(|j| {
                                let (v, m) = at(j).motion.as_ref().expect("every field has its flows");
                                if which == 0 {
                                    v.view()
                                } else {
                                    m.view()
                                }
                            }))
                        };
                        (pick(0), pick(1))
                    })
                });
                let planes = match &means {
                    Some((v, c)) => Some((v.view(), c.view())),
                    None => field.motion.as_ref().map(|(v, m)| (v.view(), m.view())),
                };
                let field_motion = field.motion.as_ref().map(|(v, m)| (v.view(), m.view()));
                let detections = self.detector.detect_scales(
                    i,
                    Scale {
                        magnitude: magnitudes[k].view(),
                        threshold: &thresholds[k],
                        motion: planes,
                        field: None,
                    },
                    own.as_ref().zip(own_thresholds.as_ref()).map(|((m, _), t)| Scale {
                        magnitude: m[k].view(),
                        threshold: &t[k],
                        motion: field_motion,
                        field: Some(field.on.view()),
                    }),
                )?;
                let peak = field.on.iter().map(|z| z.norm()).fold(0.0, f32::max);
                Ok(FieldDetections {
                    field: i,
                    detections,
                    threshold: thresholds[k],
                    peak,
                })
            })
            .collect::<Result<Vec<_>, Error>>()?;
        // Keep the last `w − 1` magnitudes for the thresholds to come, and the fields that a
        // later field's integration still pools.
        keep_past(&mut self.past, magnitudes.into_iter().zip(stats), params.window);
        keep_past(&mut self.past_buckets, buckets, params.window);
        if let Some((m, s)) = own {
            keep_past(&mut self.past_own, m.into_iter().zip(s), params.window);
            keep_past(
                &mut self.past_own_buckets,
                own_buckets.unwrap_or_default(),
                params.window,
            );
        }
        self.decided = ready;
        let keep_from = params.span(ready, usize::MAX).0;
        while self.held_from < keep_from && !self.held.is_empty() {
            self.held.pop_front();
            self.held_from += 1;
        }
        Ok(out)
    }
}

/// The thresholds of fields in order: each pools the `w − 1` fields before it, those of
/// `past` first (with robust statistics, each field's [`Buckets`] beside it: `past.1` and
/// `new.1` in the order of `past.0` and `new.0`).
fn pool_thresholds(
    past: (&VecDeque<(Array2<f32>, FieldStats)>, &VecDeque<Buckets>),
    new: (&[Array2<f32>], &[Buckets]),
    stats: &[FieldStats],
    params: &DetectParams,
) -> Vec<Threshold> {
    let mut pool: Vec<(ArrayView2<'_, f32>, FieldStats)> = past.0.iter().map(|(m, s)| (m.view(), *s)).collect();
    pool.extend(new.0.iter().zip(stats).map(|(m, s)| (m.view(), *s)));
    let buckets: Vec<&Buckets> = past.1.iter().chain(new.1).collect();
    // Field k of the batch is pool entry `past.len() + k`; each threshold on its own thread.
    (past.0.len()..pool.len())
        .into_par_iter()
        .map(|end| {
            let from = (end + 1).saturating_sub(params.window);
            let (mags, sts): (Vec<_>, Vec<_>) = pool[from..=end].iter().cloned().unzip();
            match params.statistics {
                Statistics::Paper => pooled_threshold(&sts, params.k),
                Statistics::Robust => robust_pooled_threshold_with(&mags, &buckets[from..=end], &sts, params.k),
            }
        })
        .collect()
}

/// Keeps the last `w − 1` entries for the thresholds to come.
fn keep_past<T>(past: &mut VecDeque<T>, new: impl IntoIterator<Item = T>, window: usize) {
    for entry in new {
        past.push_back(entry);
        if past.len() > window.saturating_sub(1) {
            past.pop_front();
        }
    }
}

impl OnlineDetector {
    /// The [`Buckets`] of each of `planes` with robust statistics; none with the paper's.
    fn buckets_of<'a>(&self, planes: impl Iterator<Item = ArrayView2<'a, f32>>) -> Vec<Buckets> {
        match self.detector.params().statistics {
            Statistics::Robust => planes.collect::<Vec<_>>().into_par_iter().map(Buckets::of).collect(),
            Statistics::Paper => Vec::new(),
        }
    }
}

/// The summary statistics of consecutive fields' magnitudes, the first being field `first`.
fn field_stats(magnitudes: &[Array2<f32>], first: usize) -> Result<Vec<FieldStats>, Error> {
    magnitudes
        .par_iter()
        .zip(first..first + magnitudes.len())
        .map(|(m, i)| FieldStats::of(i, m.view()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::FlowVolume;
    use crate::detect::{Detector, MotionVolumes};
    use ndarray::Array3;

    /// A volume of `t` fields with a blob moving over a textured background, and flows `V`
    /// and `M` to go with it.
    fn volumes(t: usize) -> (FlowVolume, FlowVolume, FlowVolume) {
        let (h, w) = (40, 48);
        let noise = |i: usize, r: usize, c: usize| ((i * 131 + r * 31 + c * 17) % 23) as f32 / 46.0;
        let on = Array3::from_shape_fn((t, h, w), |(i, r, c)| {
            let (cx, cy) = (8.0 + 1.5 * i as f32, 20.0);
            let inside = (c as f32 - cx).hypot(r as f32 - cy) < 5.0;
            Complex::new(noise(i, r, c) + if inside { 6.0 } else { 0.0 }, 0.1 * noise(i, c, r))
        });
        let v = on.mapv(|z| z + Complex::new(0.5, 0.0));
        let m = Array3::from_elem((t, h, w), Complex::new(0.5, 0.0));
        (
            FlowVolume::from_complex(on),
            FlowVolume::from_complex(v),
            FlowVolume::from_complex(m),
        )
    }

    #[test]
    fn fields_pushed_in_any_batches_give_the_whole_volumes_detections() {
        let (on, v, m) = volumes(17);
        use super::super::Integration::{Centred, Trailing};
        for (integrate, statistics, integration) in [
            (1, Statistics::Robust, Centred),
            (5, Statistics::Robust, Centred),
            (3, Statistics::Paper, Centred),
            (5, Statistics::Robust, Trailing),
            (4, Statistics::Paper, Trailing),
        ] {
            let params = DetectParams {
                integrate,
                statistics,
                integration,
                ..DetectParams::default()
            };
            // Centred integration waits for the `integrate / 2` fields after a field; trailing
            // waits for none.
            let delay = if integration == Centred { integrate / 2 } else { 0 };
            let whole = Detector::new(params.clone())
                .unwrap()
                .detect_flows_with(&on, Some(MotionVolumes { image: &v, camera: &m }))
                .unwrap();
            for batch in [1, 4, 17] {
                let mut det = OnlineDetector::new(params.clone()).unwrap();
                let mut got = Vec::new();
                let fields: Vec<StreamField> = (0..on.len())
                    .map(|i| StreamField {
                        on: on.plane(i).to_owned(),
                        motion: Some((v.plane(i).to_owned(), m.plane(i).to_owned())),
                    })
                    .collect();
                let mut pushed = 0;
                for chunk in fields.chunks(batch) {
                    pushed += chunk.len();
                    let out = det.push(chunk.to_vec()).unwrap();
                    // Every field is final `delay` fields after it arrives, not later.
                    assert_eq!(got.len() + out.len(), pushed.saturating_sub(delay));
                    // What it holds between pushes: at most `integrate − 1` fields (3 planes
                    // each) for the integration and `w − 1` magnitudes of each scale.
                    assert!(det.planes_held() <= 3 * (integrate - 1) + 2 * (params.window - 1));
                    got.extend(out);
                }
                got.extend(det.finish().unwrap());
                assert_eq!(got.len(), on.len());
                // Bit for bit: the same sums in the same order.
                let dets: Vec<Detection> = got.iter().flat_map(|f| f.detections.clone()).collect();
                let what = format!("integrate {integrate} {integration:?}, batch {batch}");
                assert_eq!(dets, whole.detections, "{what}");
                let th: Vec<Threshold> = got.iter().map(|f| f.threshold).collect();
                assert_eq!(th, whole.thresholds, "{what}");
                assert!(!dets.is_empty());
            }
        }
    }
}
