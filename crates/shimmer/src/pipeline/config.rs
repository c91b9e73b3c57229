use serde::{Deserialize, Serialize};

use crate::decompose::curvelet::Finest;
use crate::decompose::{
    CausalParams, Curvelet2dParams, Curvelet3dParams, DecomposeParams, TransformKind, Wavelet2d1dParams,
    Wavelet3dParams,
};
use crate::detect::DetectParams;
use crate::flow::FlowParams;
use crate::motion::{CameraParams, OutlierParams};
use crate::track::{FilterParams, TrackerParams};

use super::stream::StreamParams;

/// Which frame the decomposition uses; `none` skips it (detection then runs on `V_c`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TransformChoice {
    /// No decomposition.
    None,
    /// The separable 3-D DWT over `(t, y, x)` (the paper's wavelet decomposition).
    Wavelet3d,
    /// A 2-D DWT in space ⊗ a 1-D DWT in time (the paper's future work).
    Wavelet2d1d,
    /// The 2-D curvelet transform of each frame.
    Curvelet2d,
    /// The 3-D curvelet transform over `(t, y, x)` (the paper's best method; the default).
    #[default]
    Curvelet3d,
    /// The causal decomposition of a stream ([`crate::decompose::causal`]): each field with
    /// the few before it, a 2-D DWT and a temporal update per field, no windows (the
    /// real-time preset's).
    Causal,
}

/// The decomposition stage: the frame, each frame's parameters (only the chosen one's are
/// used), and Algorithm 2's parameters.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DecomposeConfig {
    /// The frame. Default `curvelet3d`: the paper's best (its tables under figures 9–12:
    /// per-frame mean F1 0.59–0.74 against 0.29–0.40 for wavelets; these are means of each
    /// frame's F1, not the pooled F1 that `evaluate` headlines, see
    /// [`crate::metrics::paper`]), and ours on simulated sequences (`shimmer eval`, tables in
    /// `docs/choices.md`).
    pub transform: TransformChoice,
    /// Parameters of `wavelet3d`.
    pub wavelet3d: Wavelet3dParams,
    /// Parameters of `wavelet2d1d`.
    pub wavelet2d1d: Wavelet2d1dParams,
    /// Parameters of `curvelet2d`.
    pub curvelet2d: Curvelet2dParams,
    /// Parameters of `curvelet3d`.
    pub curvelet3d: Curvelet3dParams,
    /// Parameters of `causal`.
    pub causal: CausalParams,
    /// λ, μ, iterations, tolerance (Algorithm 2).
    #[serde(flatten)]
    pub params: DecomposeParams,
}

impl DecomposeConfig {
    /// The transform to plan for a `(T, H, W)` volume, `None` for no decomposition or the
    /// causal one ([`DecomposeConfig::is_causal`]).
    ///
    /// When `curvelet3d.nbscales` is not set, CurveLab's default `⌊log2 min(T, H, W)⌋ − 2`
    /// leaves no curvelet scale for clips of fewer than 33 frames (32 fields); shimmer then
    /// uses 3 scales (which need at least 12 samples on every axis), so that the default
    /// pipeline runs on short clips too. Shorter still, 6 to 11 fields take 2 scales with
    /// curvelets at the finest (the only 2-scale frame with a curvelet scale), and fewer than
    /// 6 fields, too few for any 3-D curvelet frame, the 2-D transform of each field
    /// (`curvelet2d` with its parameters).
    pub fn kind_for(&self, (t, h, w): (usize, usize, usize)) -> Option<TransformKind> {
        match (self.transform, self.curvelet3d.nbscales) {
            (TransformChoice::Curvelet3d, None) => {
                let shortest = t.min(h).min(w).max(1);
                let default = (shortest.ilog2() as usize).saturating_sub(2).max(3);
                let fits = |n: usize| curvelet3d_fits(shortest, n);
                let mut p = self.curvelet3d.clone();
                if fits(default) {
                    p.nbscales = Some(default);
                } else if fits(2) {
                    p.nbscales = Some(2);
                    p.finest = Finest::Curvelets;
                } else {
                    return Some(TransformKind::Curvelet2d(self.curvelet2d.clone()));
                }
                Some(TransformKind::Curvelet3d(p))
            }
            _ => self.kind(),
        }
    }

    /// The transform to plan, `None` for no decomposition or the causal one, which plans no
    /// volume transform ([`DecomposeConfig::is_causal`]; CurveLab's defaults for any
    /// parameter left unset; see [`DecomposeConfig::kind_for`]).
    pub fn kind(&self) -> Option<TransformKind> {
        match self.transform {
            TransformChoice::None | TransformChoice::Causal => None,
            TransformChoice::Wavelet3d => Some(TransformKind::Wavelet3d(self.wavelet3d)),
            TransformChoice::Wavelet2d1d => Some(TransformKind::Wavelet2d1d(self.wavelet2d1d)),
            TransformChoice::Curvelet2d => Some(TransformKind::Curvelet2d(self.curvelet2d.clone())),
            TransformChoice::Curvelet3d => Some(TransformKind::Curvelet3d(self.curvelet3d.clone())),
        }
    }

    /// Whether the decomposition is the causal one (a stream decomposed field by field, no
    /// windows).
    pub fn is_causal(&self) -> bool {
        self.transform == TransformChoice::Causal
    }
}

/// Puts every key of `over` into `base`, object by object.
fn merge_json(base: &mut serde_json::Value, over: serde_json::Value) {
    match (base, over) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) if slot.is_object() && v.is_object() => merge_json(slot, v),
                    _ => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, o) => *b = o,
    }
}

/// Whether 3-D curvelets of `n ≥ 1` scales fit a volume whose shortest axis has `shortest`
/// samples: `n` scales need `3·2^(n − 1)` samples on every axis.
pub(crate) fn curvelet3d_fits(shortest: usize, n: usize) -> bool {
    n >= 1 && n < usize::BITS as usize - 2 && shortest >= 3 << (n - 1)
}

/// Every parameter of the pipeline, one section per stage. `Default` is the paper's pipeline:
/// TV-L1, the Gaussian camera model, outlier frames at κ = 5, the decomposition, a threshold
/// of 5σ over 5 frames, a constant-acceleration Kalman tracker, and our motion check. Read
/// from and written to TOML by `shimmer detect --config` / `--print-config`; unknown keys are
/// errors.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    /// Optical flow (stage 1).
    pub flow: FlowParams,
    /// Camera-motion model (stage 2).
    pub camera: CameraParams,
    /// Outlier frames (stage 3).
    pub outliers: OutlierParams,
    /// Cartoon + texture decomposition (stage 4).
    pub decompose: DecomposeConfig,
    /// Detection (stage 5).
    pub detect: DetectParams,
    /// Tracking (stage 6).
    pub track: TrackerParams,
    /// The motion check after the tracker (ours, [`crate::track::filter`]).
    pub filter: FilterParams,
    /// The temporal windows of the streaming pipeline ([`super::Stream`], issue 15).
    pub stream: StreamParams,
}

/// A named starting configuration: what `shimmer detect --preset` and a configuration
/// file's top-level `preset` key start from before any other key or flag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// [`PipelineConfig::default`]: the paper's pipeline (TV-L1, 3-D curvelets in windows).
    #[default]
    Default,
    /// [`PipelineConfig::realtime`]: DIS, the causal decomposition, detection a few fields
    /// behind the newest (issue 16).
    Realtime,
}

impl Preset {
    /// The preset's configuration.
    pub fn config(self) -> PipelineConfig {
        match self {
            Preset::Default => PipelineConfig::default(),
            Preset::Realtime => PipelineConfig::realtime(),
        }
    }
}

impl PipelineConfig {
    /// The configuration a file's keys give (`file`: its parsed table, as JSON) when they
    /// start from `preset`, or else from the file's own top-level `preset` key, or else from
    /// the defaults: the preset's configuration with every key of the file put over it,
    /// section by section. What `shimmer detect --config` and the Python module read.
    ///
    /// # Errors
    /// A text naming the key: an unknown preset, an unknown key or a bad value.
    pub fn with_preset(mut file: serde_json::Value, preset: Option<Preset>) -> Result<Self, String> {
        let own = match file.as_object_mut().and_then(|o| o.remove("preset")) {
            None => None,
            Some(v) => Some(
                serde_json::from_value::<Preset>(v)
                    .map_err(|e| format!("preset: {e} (the presets: default, realtime)"))?,
            ),
        };
        let base = preset.or(own).unwrap_or_default().config();
        let mut merged = serde_json::to_value(base).expect("a configuration serialises");
        merge_json(&mut merged, file);
        serde_json::from_value(merged).map_err(|e| e.to_string())
    }

    /// The real-time preset (issue 16; choices and figures in `docs/choices.md`, "The
    /// real-time preset"): DIS optical flow (OpenCV's `ultrafast` preset searched down to
    /// full resolution, finest scale 0: the quarter resolution of its presets loses objects
    /// of 15 px, and its variational refinement smooths them away), the Gaussian camera
    /// model, the causal decomposition ([`crate::decompose::causal`], 8 fields of history),
    /// detection with a temporal integration of 5 fields (each field final 2 fields after it
    /// arrives), tracks confirmed after 5 hits rather than 3 (DIS's errors make more short
    /// false tracks), and a stricter motion check, `filter.straightness = 0.85` rather than
    /// 0.75 (DIS's errors on a still scene wander: on the tune split's still airport clip
    /// this removes the last false tracks, 0.43 → 0 boxes per frame, at no cost in F1).
    /// Everything else is the default's.
    pub fn realtime() -> Self {
        let mut cfg = PipelineConfig::default();
        cfg.flow.method = crate::flow::FlowMethod::Dis;
        cfg.flow.dis = crate::flow::DisParams {
            finest_scale: 0,
            ..crate::flow::DisParams::preset(crate::flow::DisPreset::UltraFast)
        };
        cfg.decompose.transform = TransformChoice::Causal;
        cfg.detect.integrate = 5;
        cfg.track.min_hits = 5;
        cfg.filter.straightness = 0.85;
        cfg
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decompose::plan;

    #[test]
    fn the_default_decomposition_plans_for_short_clips_too() {
        let cfg = DecomposeConfig::default();
        let scales = |shape| match cfg.kind_for(shape) {
            Some(TransformKind::Curvelet3d(p)) => Some((p.nbscales.unwrap(), p.finest)),
            _ => None,
        };
        // CurveLab's default from 33 fields on, at least 3 scales from 12, 2 from 6 (with
        // curvelets at the finest scale), per-field curvelets below.
        assert_eq!(scales((99, 512, 512)), Some((4, Finest::Wavelets)));
        assert_eq!(scales((39, 160, 160)), Some((3, Finest::Wavelets)));
        assert_eq!(scales((12, 160, 160)), Some((3, Finest::Wavelets)));
        assert_eq!(scales((9, 480, 512)), Some((2, Finest::Curvelets)));
        assert_eq!(scales((6, 64, 64)), Some((2, Finest::Curvelets)));
        assert!(matches!(cfg.kind_for((5, 64, 64)), Some(TransformKind::Curvelet2d(_))));
        // Each of them plans.
        for shape in [(39, 160, 160), (12, 40, 40), (9, 48, 52), (6, 24, 24), (2, 64, 64)] {
            let kind = cfg.kind_for(shape).unwrap();
            assert!(plan(&kind, shape).is_ok(), "{shape:?}: {kind:?}");
        }
        // An explicit number of scales is taken as given.
        let mut fixed = cfg.clone();
        fixed.curvelet3d.nbscales = Some(3);
        assert!(matches!(fixed.kind_for((9, 64, 64)), Some(TransformKind::Curvelet3d(p)) if p.nbscales == Some(3)));
    }

    #[test]
    fn partial_sections_take_the_defaults() {
        // A config file may give any subset of a section's keys; unknown keys are errors.
        let cfg: PipelineConfig =
            serde_json::from_str(r#"{"decompose": {"curvelet3d": {"nbscales": 2}}, "camera": {"fence": 2.0}}"#)
                .unwrap();
        assert_eq!(cfg.decompose.curvelet3d.nbscales, Some(2));
        assert_eq!(
            cfg.decompose.curvelet3d.nbdstz_coarse,
            Curvelet3dParams::default().nbdstz_coarse
        );
        assert_eq!(cfg.camera.fence, 2.0);
        assert_eq!(cfg.camera.smoothing, CameraParams::default().smoothing);
        let e = serde_json::from_str::<PipelineConfig>(r#"{"decompose": {"wavelet3d": {"level": 2}}}"#).unwrap_err();
        assert!(e.to_string().contains("unknown field `level`"), "{e}");
    }
}
