use serde::{Deserialize, Serialize};

/// An axis-aligned box in pixels: `(left, top, width, height)`, MOTChallenge's layout.
///
/// The pixel `(col, row)` covers `[col, col + 1) × [row, row + 1)`, so a box that covers
/// exactly pixels `c0..=c1` has `left = c0` and `width = c1 - c0 + 1`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BBox {
    /// Left edge (x of the first column covered).
    pub left: f64,
    /// Top edge (y of the first row covered).
    pub top: f64,
    /// Width in pixels (≥ 0).
    pub width: f64,
    /// Height in pixels (≥ 0).
    pub height: f64,
}

impl BBox {
    /// A box from its left, top, width and height.
    pub fn new(left: f64, top: f64, width: f64, height: f64) -> Self {
        BBox {
            left,
            top,
            width,
            height,
        }
    }

    /// A box of the given size centred on `(cx, cy)`.
    pub fn centred(cx: f64, cy: f64, width: f64, height: f64) -> Self {
        BBox::new(cx - width / 2.0, cy - height / 2.0, width, height)
    }

    /// Right edge (`left + width`).
    pub fn right(&self) -> f64 {
        self.left + self.width
    }

    /// Bottom edge (`top + height`).
    pub fn bottom(&self) -> f64 {
        self.top + self.height
    }

    /// Centre `(x, y)`.
    pub fn centre(&self) -> (f64, f64) {
        (self.left + self.width / 2.0, self.top + self.height / 2.0)
    }

    /// Area in square pixels.
    pub fn area(&self) -> f64 {
        self.width.max(0.0) * self.height.max(0.0)
    }

    /// Whether the point `(x, y)` lies inside the box (left and top edges included, right and
    /// bottom edges excluded).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.left && x < self.right() && y >= self.top && y < self.bottom()
    }

    /// Area of the intersection with `other`.
    pub fn intersection(&self, other: &BBox) -> f64 {
        let w = self.right().min(other.right()) - self.left.max(other.left);
        let h = self.bottom().min(other.bottom()) - self.top.max(other.top);
        w.max(0.0) * h.max(0.0)
    }

    /// Intersection over union with `other`, in `[0, 1]`; 0 when both boxes are empty.
    pub fn iou(&self, other: &BBox) -> f64 {
        let inter = self.intersection(other);
        let union = self.area() + other.area() - inter;
        if union > 0.0 {
            inter / union
        } else {
            0.0
        }
    }
}

/// One object found in one frame, before tracking.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// The 0-based frame the detection belongs to (for a detection made on flow field `k`,
    /// frame `k`).
    pub frame: usize,
    /// Centroid `(x, y)` in pixels, in the frame's coordinates.
    pub centroid: (f64, f64),
    /// Bounding box of the detected region.
    pub bbox: BBox,
    /// Area of the region in pixels.
    pub area: usize,
    /// Detection strength; for the paper's detector, the peak magnitude over the threshold.
    pub score: f64,
    /// How the region's pixels move, when the detector was given the flows to measure it
    /// (see [`RegionFlow`]); `None` otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flow: Option<RegionFlow>,
}

/// The mean flows over a detected region's pixels, in pixels per frame, from its frame to the
/// next: the two hypotheses a tracker can test. A moving object's region is carried by the
/// optical flow (its centroid moves by [`RegionFlow::image`]); a static scene point that only
/// looks like motion (turbulence, a flow error) stays with the scene, so its region moves with
/// the camera (by [`RegionFlow::camera`]). Their difference is the region's mean compensated
/// flow `V_c = V − M`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RegionFlow {
    /// Mean optical flow `V` over the region `(x, y)`.
    pub image: (f64, f64),
    /// Mean camera-model flow `M` over the region `(x, y)`.
    pub camera: (f64, f64),
}

/// The state of a track in one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackState {
    /// The 0-based frame.
    pub frame: usize,
    /// The box reported for the track in this frame.
    pub bbox: BBox,
    /// Estimated position `(x, y)` in pixels.
    pub position: (f64, f64),
    /// Estimated velocity `(vx, vy)` in pixels per frame.
    pub velocity: (f64, f64),
    /// Whether a detection was matched to the track in this frame (false: predicted only).
    pub matched: bool,
    /// The matched detection's centroid and region flow, as the tracker saw them (`None`
    /// for coasting states and for tracks not made by the tracker, e.g. ground truth): the
    /// evidence that [`crate::track::filter`] decides on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measurement: Option<Measurement>,
}

/// What a track state's matched detection measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// The detection's centroid `(x, y)`, pixels.
    pub centroid: (f64, f64),
    /// The detection's region flow, when the detector measured it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flow: Option<RegionFlow>,
}

/// A tracked object: an identifier and its states, in increasing frame order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Track {
    /// Identifier, unique within a run (≥ 1, as MOTChallenge files use).
    pub id: u64,
    /// Per-frame states, sorted by frame, at most one per frame.
    pub states: Vec<TrackState>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_geometry() {
        let a = BBox::new(0.0, 0.0, 10.0, 10.0);
        let b = BBox::new(5.0, 5.0, 10.0, 10.0);
        assert_eq!(a.intersection(&b), 25.0);
        // 25 / (100 + 100 - 25), exact in binary floating point up to one rounding.
        assert!((a.iou(&b) - 25.0 / 175.0).abs() < 1e-15);
        assert!(a.contains(0.0, 0.0));
        assert!(!a.contains(10.0, 5.0));
        assert_eq!(BBox::centred(5.0, 5.0, 10.0, 10.0), a);
        assert_eq!(BBox::new(0.0, 0.0, 0.0, 0.0).iou(&BBox::new(0.0, 0.0, 0.0, 0.0)), 0.0);
    }
}
