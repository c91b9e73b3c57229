use crate::core::{Detection, FlowVolume, Track};
use crate::detect::Threshold;

/// The flow volumes of every stage, each `T × H × W` with `T` = frames − 1.
#[derive(Debug, Clone)]
pub struct StageVolumes {
    /// The optical flow `V` (field `k`: frame `k` → `k + 1`).
    pub flow: FlowVolume,
    /// The camera-motion model `M`.
    pub camera: FlowVolume,
    /// The compensated flow `V_c = V − M`, outlier fields interpolated.
    pub compensated: FlowVolume,
    /// The cartoon part `u` of the decomposition (`None` when the transform is `none`).
    pub cartoon: Option<FlowVolume>,
    /// The texture part `v` of the decomposition.
    pub texture: Option<FlowVolume>,
}

/// Everything a pipeline run produced.
#[derive(Debug, Clone)]
pub struct PipelineOutput {
    /// The intermediate flows.
    pub volumes: StageVolumes,
    /// Flow fields flagged as outliers and interpolated (0-based field indices).
    pub outliers: Vec<usize>,
    /// The detection threshold `T_i` of each field (px / frame).
    pub thresholds: Vec<f64>,
    /// Each field's threshold with the statistics it came from (`𝔐_i`, `σ_i`).
    pub threshold_stats: Vec<Threshold>,
    /// The largest magnitude of each field that detection ran on (px / frame).
    pub peaks: Vec<f32>,
    /// Detections before tracking, by frame.
    pub detections: Vec<Detection>,
    /// Confirmed tracks.
    pub tracks: Vec<Track>,
    /// Wall time per stage, in the order the stages ran: (stage, seconds).
    pub timings: Vec<(String, f64)>,
}

impl PipelineOutput {
    /// The volume detection ran on: the cartoon `u`, or `V_c` without a decomposition.
    pub fn detected_on(&self) -> &FlowVolume {
        self.volumes.cartoon.as_ref().unwrap_or(&self.volumes.compensated)
    }
}
