//! Named scenes after the shapes of the paper's Table 1: `courtyard1` … `courtyard4` (the
//! courtyard clips with simulated turbulence), `field1` … `field5` (the field clips, which had
//! natural turbulence: here stronger, faster and blurrier simulated turbulence with shot
//! noise), and `tiny` (96² × 24) for tests.
//!
//! The paper does not state its simulator's settings nor the car's speed; the values here
//! are chosen to look like its figures: a car of about 20 × 12 px at 512² (scaled with the
//! frame for the smaller clips), a hand-moved camera, and tilt of about one pixel.
//!
//! Five more presets make one scene of each failure class of issue 14 (item 8), to tune on:
//! `approach` (an object growing from 1 % to 10 % of the frame), `follow` (a camera panning to
//! keep the object in the middle while the background streams past), `poles` (a depth step:
//! poles in front of a trucking camera), `dust` (a plume trailing the object) and `crossing`
//! (two objects passing each other mid-clip). They are 192² × 48, the shape of every
//! `shimmer eval` case, so that they can join the held-out split without lengthening CI by
//! more than a few cases' time; their object is the 20 × 12 px car that the eval's courtyard
//! cases show at that size (`approach` starts from 24 × 15 px, 1 % of the frame), and their
//! turbulence is courtyard3's (σ = 0.8 px, ℓ = 16 px, ρ = 0.9, blur 0.8 px, read noise 1), the
//! courtyard preset nearest in size.

use super::camera::{CameraMode, CameraParams};
use super::error::Error;
use super::fence::NearLayerParams;
use super::noise::NoiseParams;
use super::objects::{ObjectParams, ObjectPaths};
use super::plume::PlumeParams;
use super::scene::SceneParams;
use super::turbulence::{Psf, TemporalModel, TiltAmplitude, TurbulenceParams};

/// The names [`preset`] knows, in order.
pub const PRESET_NAMES: &[&str] = &[
    "tiny",
    "courtyard1",
    "courtyard2",
    "courtyard3",
    "courtyard4",
    "field1",
    "field2",
    "field3",
    "field4",
    "field5",
    "approach",
    "follow",
    "poles",
    "dust",
    "crossing",
];

struct Shape {
    size: usize,
    frames: usize,
    speed: f64,
    objects: usize,
    camera: CameraMode,
    camera_speed: f64,
    fence: bool,
}

fn courtyard_turbulence(sigma: f64, ell: f64) -> TurbulenceParams {
    TurbulenceParams {
        tilt: TiltAmplitude::Pixels { sigma_px: sigma },
        correlation_px: ell,
        temporal: TemporalModel::Ar1 { rho: 0.9 },
        psf: Psf::Gaussian { sigma_px: 0.8 },
        ..TurbulenceParams::default()
    }
}

fn field_turbulence(sigma: f64, ell: f64, rho: f64) -> TurbulenceParams {
    TurbulenceParams {
        tilt: TiltAmplitude::Pixels { sigma_px: sigma },
        correlation_px: ell,
        temporal: TemporalModel::Ar1 { rho },
        psf: Psf::Gaussian { sigma_px: 1.3 },
        psf_variation: 0.3,
        noise: NoiseParams {
            read_sigma: 2.0,
            shot_gain: Some(8.0),
        },
        ..TurbulenceParams::default()
    }
}

/// The scenes of issue 14's failure classes (module docs), or `None` for another name.
fn failure_class(name: &str) -> Option<SceneParams> {
    // 192² × 48, a hand-held camera at 0.8 px/frame (courtyard2's and courtyard3's), one
    // 20 × 12 px car at 1.5 px/frame: what each class changes is set below.
    let base = SceneParams {
        width: 192,
        height: 192,
        frames: 48,
        objects: ObjectParams {
            count: 1,
            size_px: [20.0, 12.0],
            speed_px: 1.5,
            ..ObjectParams::default()
        },
        camera: CameraParams {
            mode: CameraMode::Handheld,
            speed_px: 0.8,
        },
        turbulence: Some(courtyard_turbulence(0.8, 16.0)),
        ..SceneParams::default()
    };
    Some(match name {
        // 24 × 15 px = 360 px², 0.98 % of 192², growing ×10 in area (×3.16 in length, to 76 × 47
        // px) over the clip; slow (0.5 px/frame at its first size) and straight, so that the
        // growth, not the turning, changes its box.
        "approach" => SceneParams {
            objects: ObjectParams {
                size_px: [24.0, 15.0],
                speed_px: 0.5,
                turn_rad: 0.0,
                growth: 10.0,
                ..base.objects
            },
            ..base
        },
        // The camera follows the car with an operator's error of 0.3 px/frame RMS: the car
        // stays within a few pixels of the centre and the background streams past at 1.5
        // px/frame (72 px over the clip).
        "follow" => SceneParams {
            camera: CameraParams {
                mode: CameraMode::Follow,
                speed_px: 0.3,
            },
            ..base
        },
        // Poles 2.5 times nearer than the background in front of a camera trucking at 1 px/frame
        // (the poles move 2.5 px/frame); the car drives at 1 px/frame behind them.
        "poles" => SceneParams {
            objects: ObjectParams {
                speed_px: 1.0,
                ..base.objects
            },
            camera: CameraParams {
                mode: CameraMode::Truck,
                speed_px: 1.0,
            },
            near_layer: Some(NearLayerParams::poles()),
            ..base
        },
        // The default plume: two blobs per frame, living 15 frames.
        "dust" => SceneParams {
            plume: Some(PlumeParams::default()),
            ..base
        },
        // Two cars at 1.5 px/frame on lines 0.6 widths (7 px) apart, meeting at the centre at
        // frame 23: 70 px apart at the start and the end.
        "crossing" => SceneParams {
            objects: ObjectParams {
                count: 2,
                paths: ObjectPaths::CROSSING,
                ..base.objects
            },
            ..base
        },
        _ => return None,
    })
}

/// The scene parameters of a preset.
pub fn preset(name: &str) -> Result<SceneParams, Error> {
    let unknown = || Error::UnknownPreset {
        name: name.to_string(),
        known: PRESET_NAMES.to_vec(),
    };
    if let Some(p) = failure_class(name) {
        return Ok(p);
    }
    let (shape, turbulence) = match name {
        "tiny" => (
            Shape {
                size: 96,
                frames: 24,
                speed: 1.2,
                objects: 1,
                camera: CameraMode::Handheld,
                camera_speed: 0.6,
                fence: false,
            },
            TurbulenceParams {
                tilt: TiltAmplitude::Pixels { sigma_px: 0.5 },
                correlation_px: 10.0,
                temporal: TemporalModel::Ar1 { rho: 0.8 },
                psf: Psf::Gaussian { sigma_px: 0.6 },
                noise: NoiseParams {
                    read_sigma: 1.0,
                    shot_gain: None,
                },
                ..TurbulenceParams::default()
            },
        ),
        "courtyard1" => (
            shape(512, 100, 1.0, 1, CameraMode::Handheld, 1.0, false),
            courtyard_turbulence(1.0, 24.0),
        ),
        "courtyard2" => (
            shape(350, 113, 0.5, 1, CameraMode::Handheld, 0.8, false),
            courtyard_turbulence(0.8, 18.0),
        ),
        "courtyard3" => (
            shape(300, 138, 0.8, 1, CameraMode::Walk, 0.8, true),
            courtyard_turbulence(0.8, 16.0),
        ),
        "courtyard4" => (
            shape(512, 100, 1.5, 1, CameraMode::Handheld, 1.5, false),
            courtyard_turbulence(1.2, 24.0),
        ),
        "field1" => (
            shape(512, 100, 1.0, 1, CameraMode::Handheld, 1.0, false),
            field_turbulence(2.0, 20.0, 0.6),
        ),
        "field2" => (
            shape(300, 100, 0.3, 1, CameraMode::Handheld, 0.6, false),
            field_turbulence(1.6, 14.0, 0.6),
        ),
        "field3" => (
            shape(512, 101, 1.2, 2, CameraMode::Pan, 1.0, false),
            field_turbulence(2.2, 20.0, 0.5),
        ),
        "field4" => (
            shape(300, 120, 0.8, 2, CameraMode::Truck, 0.6, true),
            field_turbulence(1.5, 14.0, 0.7),
        ),
        "field5" => (
            shape(300, 72, 0.6, 1, CameraMode::Handheld, 0.8, false),
            TurbulenceParams {
                temporal: TemporalModel::FrozenFlow { wind_px: [1.5, 0.4] },
                ..field_turbulence(1.8, 14.0, 0.0)
            },
        ),
        _ => return Err(unknown()),
    };
    let scale = shape.size as f64 / 512.0;
    let size_px = if name == "tiny" {
        [14.0, 8.0]
    } else {
        [(20.0 * scale).round(), (12.0 * scale).round()]
    };
    Ok(SceneParams {
        width: shape.size,
        height: shape.size,
        frames: shape.frames,
        objects: ObjectParams {
            count: shape.objects,
            size_px,
            speed_px: shape.speed,
            ..ObjectParams::default()
        },
        camera: CameraParams {
            mode: shape.camera,
            speed_px: shape.camera_speed,
        },
        near_layer: shape.fence.then(NearLayerParams::default),
        turbulence: Some(turbulence),
        ..SceneParams::default()
    })
}

fn shape(
    size: usize,
    frames: usize,
    speed: f64,
    objects: usize,
    camera: CameraMode,
    camera_speed: f64,
    fence: bool,
) -> Shape {
    Shape {
        size,
        frames,
        speed,
        objects,
        camera,
        camera_speed,
        fence,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_is_valid_and_has_its_table_1_shape() {
        let shapes = [
            ("courtyard1", 512, 100),
            ("courtyard2", 350, 113),
            ("courtyard3", 300, 138),
            ("courtyard4", 512, 100),
            ("field1", 512, 100),
            ("field2", 300, 100),
            ("field3", 512, 101),
            ("field4", 300, 120),
            ("field5", 300, 72),
            ("tiny", 96, 24),
            ("approach", 192, 48),
            ("follow", 192, 48),
            ("poles", 192, 48),
            ("dust", 192, 48),
            ("crossing", 192, 48),
        ];
        for (name, size, frames) in shapes {
            let p = preset(name).unwrap();
            p.validate().unwrap();
            assert_eq!((p.width, p.height, p.frames), (size, size, frames), "{name}");
        }
        assert_eq!(PRESET_NAMES.len(), shapes.len());
        let e = preset("courtyard9").unwrap_err().to_string();
        assert!(e.contains("courtyard9") && e.contains("field5"), "{e}");
    }
}
