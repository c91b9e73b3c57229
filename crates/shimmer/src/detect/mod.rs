//! Detection of moving objects on a flow volume by velocity thresholding (Ferrante, Gilles,
//! Parameswaran, §4.1 "Object Detection", after Gilles et al., "Detection of moving objects
//! through turbulent media", Image and Vision Computing 73, 40–55, 2018; issue 7).
//!
//! On the cartoon flow `u` (or the compensated flow `V_c` when there is no decomposition):
//!
//! 1. the magnitude `‖F(r, c, i)‖` per pixel of each field `i`;
//! 2. the threshold `T_i = 𝔐_i + k·σ_i` ([`threshold`]), where `𝔐_i` and `σ_i` are the mean
//!    and the standard deviation of the magnitude pooled over the `w` fields `i − w + 1 … i`
//!    (fewer at the start), `k = 5`, `w = 5` in the paper. The paper prints `σ_i` with
//!    `|·|` in place of the square under the root, a misprint for the standard deviation it
//!    names: we use `σ² = Σ (‖F‖ − 𝔐)² / (N − 1)` over the `N` pooled pixels. By default
//!    (ours, [`DetectParams::statistics`], issue 14) `𝔐_i` is the median of the pooled
//!    magnitudes and `σ_i = 1.4826 · MAD`: an object inflates the mean and σ with every pixel
//!    it covers, so a large one stops clearing `𝔐 + 5σ`, while the median and MAD move only
//!    once it covers half the pixels; `statistics = "paper"` gives the paper's mean and σ;
//! 3. the mask `‖F‖ > T_i`, opened then closed with disk structuring elements ([`regions`]);
//! 4. hysteresis (ours, [`DetectParams::grow_k`]): each region of that mask is grown into the
//!    connected pixels above the lower threshold `𝔐_i + grow_k·σ_i`, opened and closed alike.
//!    The paper's threshold decides whether there is an object; it cannot decide its extent
//!    for large objects, which inflate `σ_i` themselves: an object covering a fraction `p` of
//!    the pooled pixels at one speed clears `𝔐 + 5σ` only if `p < 1/26` (4 %), so a car
//!    filling 16 % of the frame shows only its fastest parts, in fragments, each one a false
//!    track beside the true one;
//! 5. 8-connected components of at least [`DetectParams::min_area`] pixels, each a
//!    [`crate::core::Detection`] with its centroid, bounding box, area and score `max ‖F‖ / T_i` over the
//!    region (> 1: how far the strongest pixel clears the threshold).
//!
//! Given the optical flow `V` and the camera flow `M` ([`MotionVolumes`]), each detection also
//! carries their means over its region ([`crate::core::RegionFlow`]), which the tracker uses to
//! tell objects (carried by `V`) from static scene points that only look like motion (carried
//! by `M`).
//!
//! A detection made on field `i` (frame `i` to `i + 1`) belongs to frame `i`, in frame `i`'s
//! coordinates. Fields are processed in parallel, each one sequentially, so results do not
//! depend on the number of threads.

mod detector;
mod group;
mod online;
pub mod regions;
pub mod threshold;

use serde::{Deserialize, Serialize};

pub use detector::{detect_volume, detect_volume_with, Detector, MotionViews, MotionVolumes, VolumeDetections};
pub use online::{FieldDetections, OnlineDetector, StreamField};
pub use threshold::{Statistics, Threshold};

/// The largest disk radius accepted for opening and closing, in pixels.
pub const MAX_RADIUS: u8 = 50;

/// Parameters of the detector. `Default` gives the paper's `k = 5` over `w = 5` fields, with
/// robust statistics (median and MAD) in place of its mean and σ (`statistics = "paper"`
/// restores them); the paper applies an opening and a closing without giving their sizes,
/// and no minimum area: those defaults are ours.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectParams {
    /// `k`: the threshold is `T_i = 𝔐_i + k·σ_i`. Finite, ≥ 0. Default 5 (paper §4.1).
    pub k: f64,
    /// `w`: number of fields pooled for `𝔐_i` and `σ_i`, the current one included. ≥ 1.
    /// Default 5 (paper §4.1: "a set number of past frames (typically set to five)").
    pub window: usize,
    /// Radius in pixels of the disk that opens the mask (removes specks thinner than the
    /// disk); 0 skips the opening. At most [`MAX_RADIUS`]. Default 1 (ours: removes isolated
    /// pixels and one-pixel lines, keeps objects 3 px across).
    pub open_radius: u8,
    /// Radius in pixels of the disk that closes the opened mask (fills holes and joins parts
    /// of one object split by the threshold); 0 skips the closing. At most [`MAX_RADIUS`].
    /// Default 2 (ours).
    pub close_radius: u8,
    /// Smallest region kept, in pixels (after opening and closing). ≥ 1. Default 10 (ours:
    /// smaller regions are mostly residual turbulence).
    pub min_area: usize,
    /// `k` of the lower threshold `𝔐_i + grow_k·σ_i` into which each region is grown
    /// (hysteresis, see the module docs); `grow_k ≥ k` turns growing off (the paper's
    /// detector). Finite, ≥ 0. Default 3 (ours, measured in `docs/choices.md`: large objects
    /// come out whole, e.g. the car of DAVIS `car-shadow` in one region instead of up to six
    /// fragments, while regions stay clear of the residual turbulence around them).
    pub grow_k: f64,
    /// How `𝔐_i` and `σ_i` are estimated from the pooled magnitudes: `robust` (median and
    /// 1.4826 · MAD, which an object covering less than half the pooled pixels cannot inflate;
    /// the default, chosen on the tune split, `docs/choices.md`) or `paper` (mean and standard
    /// deviation, §4.1).
    pub statistics: Statistics,
    /// Temporal integration (ours, issue 14): each field is detected on the magnitude of the
    /// mean of the `integrate` fields centred on it (fewer at the clip's ends; or ending at
    /// it, [`DetectParams::integration`]), `|⟨Ṽ⟩_t|`, not
    /// on its own `|Ṽ|`. Turbulence's residual flow changes direction from field to field and
    /// averages out (its sum over `n` fields telescopes to a tilt difference), while an
    /// object's keeps its direction, so weak or slow objects rise above the threshold; an
    /// object moving `s` px per field is smeared by about `s·integrate` px along its path.
    /// Each detection's region flows ([`crate::core::RegionFlow`]) are then measured on the
    /// same windowed means of the optical and camera flows. ≥ 1, odd when centred; 1 is the paper's
    /// detector. Default 15, chosen on the tune split with [`DetectParams::refine`] and
    /// `filter.travel = 6` (`docs/choices.md`, "Issue 14: temporal integration with
    /// refinement": tune mean F1 0.548 with 1, 0.757 with 15; without refinement 15 scores
    /// 0.778 but lets 0.92 track boxes per frame through on the still airport clip, and
    /// smears boxes: MOTA 0.07 against 0.30). A field's detections wait for the `integrate/2`
    /// fields after it ([`DetectParams::integration`] `= "trailing"` waits for none).
    pub integrate: usize,
    /// Which fields [`DetectParams::integrate`] pools for field `i` (ours, issue 16):
    /// `centred`, `i − n/2 … i + n/2` (the default; `n` odd), or `trailing`, `i − n + 1 … i`,
    /// the field and those before it, so that a stream's detections wait for no later field
    /// (the integrated region of an object moving `s` px per field then lags it by about
    /// `s·(n − 1)/2` px; [`DetectParams::refine`] gives a strong object its own field's region
    /// back).
    pub integration: Integration,
    /// Refinement of integrated regions (ours, issue 14), with `integrate > 1`: each field is
    /// also thresholded on its own magnitude `|Ṽ_i|` (its own `𝔐_i + k·σ_i`, the same
    /// cleaning, regions of at least `min_area` pixels); those of its own regions that touch
    /// an integrated region replace every integrated region they touch, and the integrated
    /// regions that no such region touches are kept as they are. An object strong enough to
    /// clear the threshold in its own field keeps its own box (integration smears an object
    /// moving `s` px per field over about `s·integrate` px, and merges two objects that cross)
    /// and its own region flow; a weak object only integration finds keeps the integrated
    /// region; a region of the field's own that integration does not confirm (turbulence that
    /// changes direction from field to field) is dropped. Default true. Detections come in
    /// that order: the field's own regions, then the integrated ones, each in the raster order
    /// of its regions' first pixels.
    pub refine: bool,
    /// With [`DetectParams::refine`] (ours, issue 14): a field's own region whose flow points
    /// two ways, coherence `|Σ z| / Σ |z|` over its pixels below `split_coherence` (`z` the
    /// field's own cartoon), is split in two by 2-means on its pixels' flow values; each half
    /// of at least `min_area` pixels and at least this coherent becomes a region of its own,
    /// and a half that is not is dropped (flow pointing every way: dust thrown up beside an
    /// object), unless neither half is. Two objects that overlap while they cross come out as
    /// two. In `[0, 1]`; 0 splits nothing. Default 0 (off; 0.6 with the other flow rules on
    /// scores best on the tune split, but fails the still-case bound on the held-out split:
    /// `docs/choices.md`, "Refinement by flow"; `eval/flow-rules.toml` turns them on).
    pub split_coherence: f64,
    /// With [`DetectParams::refine`] (ours, issue 14): the field's own regions that touch one
    /// integrated region become one detection only where they move alike, mean flows `z̄`
    /// and the group's `ḡ` with `|z̄ − ḡ| ≤ group_difference · max(|z̄|, |ḡ|)`; otherwise they
    /// are separate detections. Finite, ≥ 0; 2 or more groups every own region of an
    /// integrated region. Default 2 (off; 1 with the other flow rules, `eval/flow-rules.toml`).
    pub group_difference: f64,
    /// With [`DetectParams::refine`] (ours, issue 14): each refined region keeps only its
    /// core, the pixels whose magnitude is at least `core` times the region's level
    /// ([`DetectParams::core_level`]; the field's own magnitude for its own regions, the
    /// integrated one for the integrated regions kept), and its box, centroid, area and
    /// region flows are the core's. A low-passed region is wider than its object, and dust or
    /// spray thrown up beside an object moves more slowly than the object. In `[0, 1)`; 0
    /// keeps the whole region.
    /// Default 0.6 of [`DetectParams::core_level`]'s quantile 0.75 (ours, chosen on the tune
    /// split: mean MOTA 0.253 → 0.327, F1 0.738 → 0.754; `docs/choices.md`, "Tight boxes";
    /// `eval/no-core.toml` turns it off, `eval/flow-rules.toml` sets 0.5 of the peak).
    pub core: f64,
    /// With [`DetectParams::core`] (ours, issue 14): the level that `core` is a fraction of, as
    /// a quantile of the region's magnitudes: 1 is its peak, 0.5 its median. A rigid object's
    /// low-passed region has a plateau near its peak, so any high quantile finds it; a
    /// non-rigid one (legs faster than the body) has a peak well above its body, which a
    /// fraction of the peak cuts away. In `(0, 1]`. Default 0.75 (on the tune split, 0.5 of
    /// the peak, `core_level = 1`, cut the large DAVIS animals to their legs: camel MOTA
    /// 0.483 → −0.640).
    pub core_level: f64,
}

impl Default for DetectParams {
    fn default() -> Self {
        DetectParams {
            k: 5.0,
            window: 5,
            open_radius: 1,
            close_radius: 2,
            min_area: 10,
            grow_k: 3.0,
            statistics: Statistics::Robust,
            integrate: 15,
            integration: Integration::Centred,
            refine: true,
            split_coherence: 0.0,
            group_difference: 2.0,
            core: 0.6,
            core_level: 0.75,
        }
    }
}

impl DetectParams {
    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |name: &'static str, value: String, reason: String| Err(Error::InvalidParam { name, value, reason });
        if !(self.k.is_finite() && self.k >= 0.0) {
            return bad("k", self.k.to_string(), "must be a finite number ≥ 0".into());
        }
        if !(self.grow_k.is_finite() && self.grow_k >= 0.0) {
            return bad("grow_k", self.grow_k.to_string(), "must be a finite number ≥ 0".into());
        }
        if self.window == 0 {
            return bad("window", "0".into(), "must be at least 1".into());
        }
        for (name, r) in [("open_radius", self.open_radius), ("close_radius", self.close_radius)] {
            if r > MAX_RADIUS {
                return bad(name, r.to_string(), format!("must be at most {MAX_RADIUS}"));
            }
        }
        if !(0.0..=1.0).contains(&self.split_coherence) {
            return bad(
                "split_coherence",
                self.split_coherence.to_string(),
                "must be a number in [0, 1]".into(),
            );
        }
        if !(self.group_difference.is_finite() && self.group_difference >= 0.0) {
            return bad(
                "group_difference",
                self.group_difference.to_string(),
                "must be a finite number ≥ 0".into(),
            );
        }
        if !(0.0..1.0).contains(&self.core) {
            return bad("core", self.core.to_string(), "must be a number in [0, 1)".into());
        }
        if !(self.core_level > 0.0 && self.core_level <= 1.0) {
            return bad(
                "core_level",
                self.core_level.to_string(),
                "must be a number in (0, 1]".into(),
            );
        }
        if self.min_area == 0 {
            return bad("min_area", "0".into(), "must be at least 1".into());
        }
        if self.integrate == 0 {
            return bad("integrate", "0".into(), "must be at least 1 (1 for none)".into());
        }
        if self.integration == Integration::Centred && self.integrate.is_multiple_of(2) {
            return bad(
                "integrate",
                self.integrate.to_string(),
                "must be odd (a window centred on the field), 1 for none".into(),
            );
        }
        Ok(())
    }

    /// Fields a field's detections wait for after it arrives: `integrate / 2` centred, none
    /// trailing.
    pub fn delay(&self) -> usize {
        match self.integration {
            Integration::Centred => self.integrate / 2,
            Integration::Trailing => 0,
        }
    }

    /// The first and last field that field `i`'s integration pools, of fields `0 ..= last`
    /// ([`DetectParams::integration`]; `(i, i)` without integration).
    pub fn span(&self, i: usize, last: usize) -> (usize, usize) {
        let n = self.integrate.max(1);
        match self.integration {
            Integration::Centred => (i.saturating_sub(n / 2), (i + n / 2).min(last)),
            Integration::Trailing => (i.saturating_sub(n - 1), i.min(last)),
        }
    }
}

/// Which fields temporal integration pools ([`DetectParams::integration`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integration {
    /// The `integrate` fields centred on the field (fewer at the clip's ends).
    #[default]
    Centred,
    /// The field and the `integrate − 1` before it (fewer at the clip's start): causal.
    Trailing,
}

/// Errors of the `detect` module; each `Display` text is one line.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter outside its documented range.
    #[error("detection parameter {name} = {value}: {reason}")]
    InvalidParam {
        /// Field name in [`DetectParams`].
        name: &'static str,
        /// The value given.
        value: String,
        /// The valid range.
        reason: String,
    },
    /// A magnitude that is NaN or infinite.
    #[error("detection: flow field {frame} has a non-finite magnitude at row {row}, column {col}")]
    NonFinite {
        /// The field (0-based).
        frame: usize,
        /// Row of the first such pixel.
        row: usize,
        /// Column of the first such pixel.
        col: usize,
    },
    /// A magnitude below 0 (given to the detector as magnitudes).
    #[error("detection: flow field {frame} has a negative magnitude at row {row}, column {col}")]
    Negative {
        /// The field (0-based).
        frame: usize,
        /// Row of the first such pixel.
        row: usize,
        /// Column of the first such pixel.
        col: usize,
    },
    /// A flow volume given for the region flows whose shape differs from the detected volume's.
    #[error("detection: the {name} volume is {found:?} (T, H, W), the detected flow {expected:?}")]
    ShapeMismatch {
        /// Which volume.
        name: &'static str,
        /// Its shape.
        found: (usize, usize, usize),
        /// The detected volume's shape.
        expected: (usize, usize, usize),
    },
    /// A frame too large for the image-processing routines (2³² pixels or more, or a side of
    /// 2³² or more).
    #[error("detection: flow fields of {width}×{height} pixels are too large")]
    TooLarge {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_are_validated() {
        assert!(DetectParams::default().validate().is_ok());
        for (p, name) in [
            (
                DetectParams {
                    k: -1.0,
                    ..Default::default()
                },
                "k = -1",
            ),
            (
                DetectParams {
                    window: 0,
                    ..Default::default()
                },
                "window = 0",
            ),
            (
                DetectParams {
                    open_radius: 51,
                    ..Default::default()
                },
                "open_radius = 51",
            ),
            (
                DetectParams {
                    min_area: 0,
                    ..Default::default()
                },
                "min_area = 0",
            ),
            (
                DetectParams {
                    split_coherence: 1.5,
                    ..Default::default()
                },
                "split_coherence = 1.5",
            ),
            (
                DetectParams {
                    group_difference: f64::NAN,
                    ..Default::default()
                },
                "group_difference = NaN",
            ),
            (
                DetectParams {
                    core: 1.0,
                    ..Default::default()
                },
                "core = 1",
            ),
            (
                DetectParams {
                    core_level: 0.0,
                    ..Default::default()
                },
                "core_level = 0",
            ),
        ] {
            let e = p.validate().unwrap_err().to_string();
            assert!(e.starts_with(&format!("detection parameter {name}:")), "{e}");
        }
    }
}
