//! From a magnitude field and its threshold to regions: the mask `‖F‖ > T`, its opening then
//! closing with disks (paper §4.1: "mathematical morphology operations are applied on the mask
//! through image opening and closing"), and the 8-connected components with their centroid,
//! bounding box, area and peak magnitude ("the centroid and bounding box of each region are
//! computed in the mask").
//!
//! With hysteresis ([`hysteresis`]) the regions are the connected parts of a lower threshold's
//! cleaned mask that hold a pixel of the paper's cleaned mask: the paper's threshold decides
//! *whether* there is an object, the lower one *how far* it extends.
//!
//! Morphology and labelling are imageproc's (`grayscale_open`/`grayscale_close` with
//! `Mask::disk`, exact on 0/255 masks; `connected_components`); pixels beyond the border are
//! ignored by both (erosion treats them as foreground, dilation as background).

use image::{GrayImage, Luma};
use imageproc::morphology::{grayscale_close, grayscale_open, Mask};
use imageproc::region_labelling::{connected_components, Connectivity};
use ndarray::{Array2, ArrayView2};

use super::Error;
use crate::core::{BBox, Complex};

/// A connected region of the cleaned mask.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    /// Number of pixels.
    pub area: usize,
    /// Centroid `(x, y)`: the mean of the pixel centres `(col + 0.5, row + 0.5)`.
    pub centroid: (f64, f64),
    /// The smallest box covering the region's pixels.
    pub bbox: BBox,
    /// The largest magnitude over the region's pixels.
    pub peak: f32,
    /// The mean over the region's pixels of each plane passed to [`regions`] as `planes`,
    /// `(re, im)`, in the order given.
    pub means: Vec<(f64, f64)>,
}

/// Disk structuring elements, made once.
#[derive(Debug, Clone)]
pub struct Morphology {
    open: Option<Mask>,
    close: Option<Mask>,
}

impl Morphology {
    /// Disks of the given radii in pixels (0: that operation is skipped).
    pub fn new(open_radius: u8, close_radius: u8) -> Self {
        let disk = |r: u8| (r > 0).then(|| Mask::disk(r));
        Morphology {
            open: disk(open_radius),
            close: disk(close_radius),
        }
    }

    /// The mask `mag > threshold`, opened then closed: 255 inside, 0 outside.
    pub fn mask(&self, mag: ArrayView2<'_, f32>, threshold: f64) -> Result<GrayImage, Error> {
        let (h, w) = mag.dim();
        let too_large = || Error::TooLarge { width: w, height: h };
        let (wu, hu) = (
            u32::try_from(w).map_err(|_| too_large())?,
            u32::try_from(h).map_err(|_| too_large())?,
        );
        if (w as u64) * (h as u64) >= 1 << 32 {
            return Err(too_large());
        }
        // Row-major logical order whatever the view's strides.
        let raw: Vec<u8> = mag
            .iter()
            .map(|&m| if f64::from(m) > threshold { 255 } else { 0 })
            .collect();
        let mut img = GrayImage::from_raw(wu, hu, raw).expect("buffer holds w × h pixels");
        if w == 0 || h == 0 {
            return Ok(img); // imageproc's morphology needs at least one pixel
        }
        if let Some(disk) = &self.open {
            img = grayscale_open(&img, disk);
        }
        if let Some(disk) = &self.close {
            img = grayscale_close(&img, disk);
        }
        Ok(img)
    }
}

/// Keeps the 8-connected regions of the 0/255 mask `low` that hold at least one pixel of the
/// 0/255 mask `seeds` (hysteresis thresholding, as in Canny's edge detector: `low` is the
/// cleaned mask of a lower threshold, `seeds` the cleaned mask of the detection threshold).
///
/// # Panics
/// If the masks differ in size.
pub fn hysteresis(low: &GrayImage, seeds: &GrayImage) -> GrayImage {
    assert_eq!(low.dimensions(), seeds.dimensions(), "masks differ in size");
    let labels = connected_components(low, Connectivity::Eight, Luma([0u8]));
    let mut keep = vec![false; 1];
    for (&l, &s) in labels.as_raw().iter().zip(seeds.as_raw()) {
        let l = l as usize;
        if l >= keep.len() {
            keep.resize(l + 1, false);
        }
        keep[l] |= s != 0 && l != 0;
    }
    let kept = labels
        .as_raw()
        .iter()
        .map(|&l| if keep[l as usize] { 255 } else { 0 })
        .collect();
    GrayImage::from_raw(low.width(), low.height(), kept).expect("same size as the input")
}

/// The 8-connected regions of a 0/255 mask, in the raster order of their first pixel, with
/// their peak magnitude read from `mag` and the mean of each of `planes` (all of the same
/// size).
///
/// # Panics
/// If `mask`, `mag` and `planes` differ in size.
pub fn regions(mask: &GrayImage, mag: ArrayView2<'_, f32>, planes: &[ArrayView2<'_, Complex>]) -> Vec<Region> {
    let (h, w) = mag.dim();
    assert_eq!(
        (mask.width() as usize, mask.height() as usize),
        (w, h),
        "mask and magnitudes differ in size"
    );
    assert!(
        planes.iter().all(|p| p.dim() == (h, w)),
        "mask and planes differ in size"
    );
    let labels = connected_components(mask, Connectivity::Eight, Luma([0u8]));
    labelled_regions(labels.as_raw(), mag, planes)
}

/// The regions of a label image (`H × W` in raster order, 0 outside, regions numbered `1 …`
/// in the raster order of their first pixel), as [`regions`] makes them from a mask's
/// 8-connected components; a region need not be connected.
///
/// # Panics
/// If `labels`, `mag` and `planes` differ in size, or the labels are not numbered so.
pub fn labelled_regions(labels: &[u32], mag: ArrayView2<'_, f32>, planes: &[ArrayView2<'_, Complex>]) -> Vec<Region> {
    let (h, w) = mag.dim();
    assert_eq!(labels.len(), h * w, "labels and magnitudes differ in size");
    struct Acc {
        area: usize,
        sx: f64,
        sy: f64,
        c0: usize,
        c1: usize,
        r0: usize,
        r1: usize,
        peak: f32,
        sums: Vec<(f64, f64)>,
    }
    let mut acc: Vec<Acc> = Vec::new();
    // imageproc numbers labels 1, 2, … in raster order of first appearance.
    for (r, row) in labels.chunks_exact(w.max(1)).enumerate() {
        for (c, &l) in row.iter().enumerate() {
            if l == 0 {
                continue;
            }
            let k = l as usize - 1;
            if k == acc.len() {
                acc.push(Acc {
                    area: 0,
                    sx: 0.0,
                    sy: 0.0,
                    c0: c,
                    c1: c,
                    r0: r,
                    r1: r,
                    peak: f32::NEG_INFINITY,
                    sums: vec![(0.0, 0.0); planes.len()],
                });
            }
            let a = &mut acc[k];
            a.area += 1;
            a.sx += c as f64 + 0.5;
            a.sy += r as f64 + 0.5;
            a.c0 = a.c0.min(c);
            a.c1 = a.c1.max(c);
            a.r0 = a.r0.min(r);
            a.r1 = a.r1.max(r);
            a.peak = a.peak.max(mag[[r, c]]);
            for (s, p) in a.sums.iter_mut().zip(planes) {
                let z = p[[r, c]];
                s.0 += f64::from(z.re);
                s.1 += f64::from(z.im);
            }
        }
    }
    acc.into_iter()
        .map(|a| Region {
            area: a.area,
            centroid: (a.sx / a.area as f64, a.sy / a.area as f64),
            bbox: BBox::new(
                a.c0 as f64,
                a.r0 as f64,
                (a.c1 - a.c0 + 1) as f64,
                (a.r1 - a.r0 + 1) as f64,
            ),
            peak: a.peak,
            means: a
                .sums
                .iter()
                .map(|&(x, y)| (x / a.area as f64, y / a.area as f64))
                .collect(),
        })
        .collect()
}

/// A 0/255 mask as booleans (`H × W`), for pictures and saved stages.
pub fn mask_to_array(mask: &GrayImage) -> Array2<bool> {
    let (w, h) = (mask.width() as usize, mask.height() as usize);
    Array2::from_shape_vec((h, w), mask.as_raw().iter().map(|&p| p != 0).collect()).expect("w × h pixels")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mask_of(rows: &[&str]) -> (GrayImage, Array2<f32>) {
        let h = rows.len();
        let w = rows[0].len();
        let mag = Array2::from_shape_fn((h, w), |(r, c)| if rows[r].as_bytes()[c] == b'#' { 10.0 } else { 0.0 });
        let raw = mag.iter().map(|&m| if m > 0.0 { 255 } else { 0 }).collect();
        (GrayImage::from_raw(w as u32, h as u32, raw).unwrap(), mag)
    }

    /// Naive reference labelling: flood fill with 8-neighbours, regions in raster order.
    fn naive_regions(rows: &[&str]) -> Vec<(usize, (f64, f64), BBox)> {
        let (h, w) = (rows.len(), rows[0].len());
        let on = |r: usize, c: usize| rows[r].as_bytes()[c] == b'#';
        let mut seen = vec![false; h * w];
        let mut out = Vec::new();
        for r in 0..h {
            for c in 0..w {
                if !on(r, c) || seen[r * w + c] {
                    continue;
                }
                let mut stack = vec![(r, c)];
                seen[r * w + c] = true;
                let mut px = Vec::new();
                while let Some((y, x)) = stack.pop() {
                    px.push((y, x));
                    for dy in -1i64..=1 {
                        for dx in -1i64..=1 {
                            let (ny, nx) = (y as i64 + dy, x as i64 + dx);
                            if ny < 0 || nx < 0 || ny >= h as i64 || nx >= w as i64 {
                                continue;
                            }
                            let (ny, nx) = (ny as usize, nx as usize);
                            if on(ny, nx) && !seen[ny * w + nx] {
                                seen[ny * w + nx] = true;
                                stack.push((ny, nx));
                            }
                        }
                    }
                }
                let n = px.len() as f64;
                let cx = px.iter().map(|p| p.1 as f64 + 0.5).sum::<f64>() / n;
                let cy = px.iter().map(|p| p.0 as f64 + 0.5).sum::<f64>() / n;
                let c0 = px.iter().map(|p| p.1).min().unwrap();
                let c1 = px.iter().map(|p| p.1).max().unwrap();
                let r0 = px.iter().map(|p| p.0).min().unwrap();
                let r1 = px.iter().map(|p| p.0).max().unwrap();
                out.push((
                    px.len(),
                    (cx, cy),
                    BBox::new(c0 as f64, r0 as f64, (c1 - c0 + 1) as f64, (r1 - r0 + 1) as f64),
                ));
            }
        }
        out
    }

    #[test]
    fn regions_match_a_naive_flood_fill() {
        let rows = [
            "##......#.",
            "#.#....#..",
            "......#...",
            "..###.....",
            "..#.#...##",
            "..###...##",
        ];
        let (mask, mag) = mask_of(&rows);
        let got = regions(&mask, mag.view(), &[]);
        let want = naive_regions(&rows);
        assert_eq!(got.len(), want.len());
        for (g, (area, centroid, bbox)) in got.iter().zip(want) {
            assert_eq!(g.area, area);
            // Same sums in the same (raster) order: bit-identical.
            assert_eq!(g.centroid, centroid);
            assert_eq!(g.bbox, bbox);
            assert_eq!(g.peak, 10.0);
        }
        // The diagonal line (8-connected) is one region of 3 pixels.
        assert_eq!(got[1].area, 3);
    }

    #[test]
    fn opening_removes_specks_and_closing_fills_holes() {
        let mut mag = Array2::<f32>::zeros((20, 20));
        // A 7 × 7 square with a one-pixel hole, and an isolated pixel.
        for r in 3..10 {
            for c in 3..10 {
                mag[[r, c]] = 5.0;
            }
        }
        mag[[6, 6]] = 0.0;
        mag[[15, 15]] = 5.0;
        let m = Morphology::new(1, 2).mask(mag.view(), 1.0).unwrap();
        let regs = regions(&m, mag.view(), &[]);
        // Opening with the radius-1 disk (a plus) deletes the isolated pixel and the square's
        // four corners; closing with the radius-2 disk (a 13-pixel diamond) fills the hole but
        // not the corners, whose disk reaches past the dilated square: 49 − 4 pixels.
        assert_eq!(regs.len(), 1);
        assert_eq!(regs[0].bbox, BBox::new(3.0, 3.0, 7.0, 7.0));
        assert_eq!(regs[0].area, 45);
        assert_eq!(regs[0].centroid, (6.5, 6.5));
        // Radii 0: the raw mask, hole and speck included.
        let raw = Morphology::new(0, 0).mask(mag.view(), 1.0).unwrap();
        let regs = regions(&raw, mag.view(), &[]);
        assert_eq!(regs.iter().map(|r| r.area).collect::<Vec<_>>(), vec![48, 1]);
        assert!(mask_to_array(&raw)[[15, 15]]);
        // An empty field has no region (and does not trip the morphology).
        let empty = Array2::<f32>::zeros((0, 7));
        let m = Morphology::new(1, 2).mask(empty.view(), 0.0).unwrap();
        assert!(regions(&m, empty.view(), &[]).is_empty());
    }
}
