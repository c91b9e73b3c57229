//! Issue 5's stages on a synthetic flow volume, as one picture: the flow `V` (camera pan and
//! roll, a blob moving right, turbulence-like oscillations, one frame with a flow error), the
//! Gaussian camera model `M`, the compensated flow `V_c` (outlier frame repaired), and its
//! cartoon `u` and texture `v` (wavelet3d, Algorithm 2), then x–t slices of `|V_c|`, `|u|`
//! and `|v|` through the blob's row.
//!
//! ```text
//! cargo run --release -p shimmer --example decompose_stages [OUT.png]   # default decompose-stages.png
//! ```

use image::RgbImage;
use ndarray::{Array2, Array3};
use shimmer::core::{Complex, Flow, FlowVolume, NoProgress};
use shimmer::decompose::{decompose, plan, DecomposeParams, TransformKind, Wavelet3dParams};
use shimmer::io::write_rgb_png;
use shimmer::motion::{compensate_volume, repair_outlier_frames, CameraParams, OutlierParams, RigidMotion};
use shimmer::viz::colorwheel::flow_to_rgb;
use shimmer::viz::{colour_map, hstack, label_tile, xt_slice};

const T: usize = 48;
const H: usize = 96;
const W: usize = 128;

fn synthetic() -> FlowVolume {
    let cam = RigidMotion {
        omega: [0.0, 0.02, 0.01],
        t_over_z: [0.0, 0.0, 0.01],
    };
    let m = cam.flow(H, W);
    let mut s = 12345u32;
    let mut noise = move || {
        s = s.wrapping_mul(1664525).wrapping_add(1013904223);
        (s >> 8) as f32 / (1 << 24) as f32 - 0.5
    };
    let pattern = Array2::from_shape_simple_fn((H, W), || Complex::new(noise(), noise()));
    let mut v = FlowVolume::zeros(T, H, W);
    for ((k, r, c), z) in v.as_complex_mut().indexed_iter_mut() {
        let cx = 20.0 + 1.8 * k as f32;
        let d2 = (c as f32 - cx).powi(2) + (r as f32 - H as f32 / 2.0).powi(2);
        let blob = 2.5 * (-d2 / 60.0).exp();
        let sign = if k % 2 == 0 { 0.8 } else { -0.8 };
        *z = Complex::new(m.u()[[r, c]] + blob, m.v()[[r, c]]) + pattern[[r, c]] * sign;
    }
    // A flow error: one frame with a 40 px spike.
    v.as_complex_mut()[[30, 10, 10]] = Complex::new(40.0, -25.0);
    v
}

fn tile(flow: &Flow, scale: f32, title: &str) -> RgbImage {
    let rgb = flow_to_rgb(flow, scale);
    let (h, w, _) = rgb.dim();
    let img = RgbImage::from_raw(w as u32, h as u32, rgb.into_raw_vec_and_offset().0).expect("h × w × 3");
    label_tile(&img, title)
}

fn max_mag(v: &FlowVolume) -> f32 {
    v.as_complex().iter().map(|z| z.norm()).fold(0.0, f32::max)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "decompose-stages.png".into());
    let v = synthetic();
    let k = 20;
    let mut vc = v.clone();
    let comp = compensate_volume(&mut vc, &CameraParams::default())?;
    let report = repair_outlier_frames(&mut vc, &OutlierParams::default())?;
    println!("outlier frames: {:?}", report.flagged);
    let transform = plan(&TransformKind::Wavelet3d(Wavelet3dParams::default()), vc.dim())?;
    let d = decompose(vc.clone(), transform.as_ref(), &DecomposeParams::default(), &NoProgress)?;
    println!("{}: {} iterations", transform.name(), d.iterations);
    let (sv, sc) = (max_mag(&v).min(8.0), max_mag(&vc));
    let row1 = hstack(
        &[
            tile(&v.field(k), sv, "V"),
            tile(&comp.camera.field(k), sv, "camera M"),
            tile(&vc.field(k), sc, "Vc = V - M"),
            tile(&d.cartoon.field(k), sc, "cartoon u"),
            tile(&d.texture.field(k), sc, "texture v"),
        ],
        4,
    );
    let slice = |a: &FlowVolume, title: &str| {
        let mag: Array3<f32> = a.magnitude();
        label_tile(&colour_map(&xt_slice(&mag, H / 2), sc), title)
    };
    let row2 = hstack(
        &[
            slice(&vc, "|Vc| x-t"),
            slice(&d.cartoon, "|u| x-t"),
            slice(&d.texture, "|v| x-t"),
        ],
        4,
    );
    let mut img = RgbImage::new(row1.width().max(row2.width()), row1.height() + row2.height() + 4);
    image::imageops::replace(&mut img, &row1, 0, 0);
    image::imageops::replace(&mut img, &row2, 0, i64::from(row1.height() + 4));
    let (w, h) = img.dimensions();
    let arr = Array3::from_shape_vec((h as usize, w as usize, 3), img.into_raw())?;
    write_rgb_png(std::path::Path::new(&out), &arr)?;
    println!("wrote {out}");
    Ok(())
}
