//! Label images of the reported tracks (issue 13): per frame, the pixels of the grown region
//! that each reported track was matched to, labelled with the track's id, so that shimmer's
//! output can be scored as a segmentation (mask IoU, Dice) beside box-based methods.

use ndarray::Array2;
use rayon::prelude::*;

use super::{Error, PipelineOutput};
use crate::detect::{DetectParams, Detector};

/// One `H × W` label image per field of `out` (field `k` belongs to frame `k`): 0 for the
/// background, otherwise the id of the reported track whose detection covers the pixel.
///
/// A track's state in a frame where it was matched to a detection has that detection's box;
/// the region is found again as the region of the cleaned (and grown) mask with that box, in
/// the volume detection ran on, with the thresholds of the run. Frames where a track only
/// coasts (no detection: [`crate::track::TrackerParams::report_coasting`]) have no pixels for
/// it. `params` must be the detection parameters of the run that made `out`.
pub fn track_masks(out: &PipelineOutput, params: &DetectParams) -> Result<Vec<Array2<u32>>, Error> {
    let detector = Detector::new(params.clone())?;
    let on = out.detected_on();
    let (t, h, w) = on.dim();
    let mut states: Vec<Vec<(u32, crate::core::BBox)>> = vec![Vec::new(); t];
    for track in &out.tracks {
        let id = u32::try_from(track.id).unwrap_or(u32::MAX);
        for s in track.states.iter().filter(|s| s.matched && s.frame < t) {
            states[s.frame].push((id, s.bbox));
        }
    }
    // With refinement the fields were also thresholded on their own magnitudes: their
    // thresholds are those the detector makes on the volume without integration (the same
    // pooled statistics, streamed or not).
    let own = |k: usize| on.as_complex().index_axis(ndarray::Axis(0), k).mapv(|z| z.norm());
    let own_thresholds = if detector.refines() {
        let single = Detector::new(DetectParams {
            integrate: 1,
            ..params.clone()
        })?;
        let mags: Vec<Array2<f32>> = (0..t).into_par_iter().map(own).collect();
        let views: Vec<_> = mags.iter().map(|m| m.view()).collect();
        Some(single.thresholds(ndarray::stack(ndarray::Axis(0), &views).expect("equal planes").view())?)
    } else {
        None
    };
    (0..t)
        .into_par_iter()
        .map(|k| {
            let mut labels = Array2::<u32>::zeros((h, w));
            if states[k].is_empty() {
                return Ok(labels);
            }
            let magnitude = detector.field_magnitude(on, k);
            let single = own_thresholds.as_ref().map(|th| (own(k), th[k]));
            let (regions, boxes) = detector.scale_labels(
                (magnitude.view(), &out.threshold_stats[k]),
                single
                    .as_ref()
                    .map(|(m, th)| (m.view(), th, on.as_complex().index_axis(ndarray::Axis(0), k))),
            )?;
            for &(id, bbox) in &states[k] {
                if let Some(r) = boxes.iter().position(|b| *b == bbox) {
                    let region = r as u32 + 1;
                    labels.zip_mut_with(&regions, |l, &g| {
                        if g == region {
                            *l = id;
                        }
                    });
                }
            }
            Ok(labels)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::NoProgress;
    use crate::pipeline::{Pipeline, PipelineConfig};
    use crate::simulate::{preset, render_scene};

    #[test]
    fn masks_cover_the_tracked_boxes_and_nothing_else() {
        // The test preset (96² × 24): every labelled pixel lies inside the box of its track's
        // state in that frame, every matched state has pixels, and the labels are track ids.
        let scene = render_scene(&preset("tiny").unwrap(), &NoProgress).unwrap();
        let cfg = PipelineConfig::default();
        let out = Pipeline::new(cfg.clone())
            .unwrap()
            .run(&scene.frames, &NoProgress)
            .unwrap();
        assert!(!out.tracks.is_empty(), "the tiny scene has a track");
        let masks = track_masks(&out, &cfg.detect).unwrap();
        assert_eq!(masks.len(), out.volumes.flow.len());
        let mut matched = 0;
        for track in &out.tracks {
            for s in track.states.iter().filter(|s| s.matched) {
                let m = &masks[s.frame];
                let mut inside = 0;
                for ((r, c), &l) in m.indexed_iter() {
                    if l == track.id as u32 {
                        assert!(s.bbox.contains(c as f64 + 0.5, r as f64 + 0.5), "pixel outside its box");
                        inside += 1;
                    }
                }
                assert!(inside > 0, "track {} frame {} has no pixels", track.id, s.frame);
                matched += 1;
            }
        }
        assert!(matched > 0);
        let ids: std::collections::BTreeSet<u32> = masks.iter().flatten().copied().filter(|&l| l > 0).collect();
        let tracks: std::collections::BTreeSet<u32> = out.tracks.iter().map(|t| t.id as u32).collect();
        assert!(ids.is_subset(&tracks));
    }
}
