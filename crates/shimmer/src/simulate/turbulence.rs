//! The turbulence model: tilt (a random displacement field, correlated in space and time),
//! short-exposure blur, and its physical parameterisation.
//!
//! ## Tilt
//! Each frame `k` gets a displacement field `t_k = (t_x, t_y)` in pixels, applied so that the
//! turbulent frame before blur and noise is `S_k(y) = C_k(y + t_k(y))`, `C_k` being the clean
//! frame: `t_k` is the flow, in the crate's convention, that maps the turbulent frame onto the
//! clean one, and the content seen at `y` comes from `y + t_k(y)`.
//!
//! Each component of `t_k` is a stationary Gaussian random field with RMS `σ` px per axis and
//! correlation `σ² exp(-r²/ℓ²)`: `ℓ` (`correlation_px`) is the distance at which the
//! correlation falls to `1/e`, a stand-in for the isoplanatic patch. Gaussian-correlated
//! fields are the usual simplification of image-plane warping simulators such as the one the
//! paper used (Tahtali, Fraser and Lambert, "Restoration of non-uniformly warped images using
//! a typical frame as prototype", IEEE TENCON 2005). In time, either
//! - AR(1): `t_{k+1} = ρ t_k + sqrt(1 − ρ²) n_{k+1}` with fresh fields `n` (lag-1 temporal
//!   correlation `ρ`), or
//! - frozen flow (Taylor's hypothesis): `t_k(x) = F(x − w k)` for one large screen `F`
//!   moving at the wind `w` px/frame (lag-1 correlation `exp(-|w|²/ℓ²)`).
//!
//! ## Physical amplitude
//! From the turbulence strength `D/r0`, the aperture `D`, the wavelength `λ` and the pixel's
//! instantaneous field of view (IFOV), the one-axis Zernike-tilt variance of Kolmogorov
//! turbulence (G. A. Tyler, "Bandwidth considerations for tracking through turbulence",
//! JOSA A 11(1), 1994, doi:10.1364/JOSAA.11.000358; J. W. Hardy, "Adaptive Optics for
//! Astronomical Telescopes", OUP 1998, §3.7) is
//! `σ² = 0.182 (D/r0)^(5/3) (λ/D)² rad²`, and `σ_px = σ / IFOV`.
//!
//! ## Blur
//! A Gaussian approximation of the short-exposure point-spread function. Its per-axis
//! variance is the diffraction core's plus the long-exposure turbulent spread with the tilt
//! taken out (D. L. Fried, "Optical resolution through a randomly inhomogeneous medium for
//! very long and very short exposures", JOSA 56(10), 1966, doi:10.1364/JOSA.56.001372):
//! `σ_SE² = (0.42 λ/D)² + max(0, σ_LE² − σ_tilt²)` with `σ_LE = 0.98 λ/r0 / (2 sqrt(2 ln 2))`
//! (the seeing disc's FWHM `0.98 λ/r0` taken as a Gaussian's) and `0.42 λ/D` the Gaussian fit
//! to the Airy core. It grows with `D/r0`. The blur may vary across the field: its width is
//! multiplied by `max(0, 1 + v g(x))`, `g` a unit smooth random field that evolves like the
//! tilt, with correlation length `2ℓ`.

use serde::{Deserialize, Serialize};

use super::error::{check_positive, check_range, Error};
use super::interp::{fill_pair, Boundary, Plane};
use super::noise::NoiseParams;
use super::random_field::{FieldGenerator, TiledField};
use super::seeds::Stream;
use crate::motion::fast_len;
use rustfft::num_complex::Complex32;

/// The one-axis Zernike-tilt coefficient of Kolmogorov turbulence, `σ² = C (D/r0)^(5/3) (λ/D)²`.
pub const TILT_COEFFICIENT: f64 = 0.182;

/// Largest FFT box side the tilt generator accepts (memory guard: 4096² complex samples
/// are 128 MiB).
const MAX_BOX: usize = 4096;

/// Optics and turbulence strength, for the physical parameterisation of tilt and blur.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Optics {
    /// `D/r0`: aperture over Fried's parameter, > 0 (0.1 to 50 in practice). Default 3
    /// (moderate turbulence for a small telescope).
    pub d_over_r0: f64,
    /// `D`, aperture diameter in metres, > 0. Default 0.1.
    pub aperture_m: f64,
    /// `λ`, wavelength in nanometres, > 0. Default 550 (green).
    pub wavelength_nm: f64,
    /// Instantaneous field of view of one pixel in microradians, > 0. Default 5 (a long lens:
    /// with the other defaults, σ ≈ 1.2 px of tilt).
    pub ifov_urad: f64,
}

impl Default for Optics {
    fn default() -> Self {
        Optics {
            d_over_r0: 3.0,
            aperture_m: 0.1,
            wavelength_nm: 550.0,
            ifov_urad: 5.0,
        }
    }
}

impl Optics {
    fn validate(&self) -> Result<(), Error> {
        check_positive("d_over_r0", self.d_over_r0, 1e3)?;
        check_positive("aperture_m", self.aperture_m, 100.0)?;
        check_positive("wavelength_nm", self.wavelength_nm, 1e6)?;
        check_positive("ifov_urad", self.ifov_urad, 1e6)?;
        Ok(())
    }

    /// `λ/D` in radians.
    pub fn lambda_over_d(&self) -> f64 {
        self.wavelength_nm * 1e-9 / self.aperture_m
    }

    /// One-axis RMS tilt in radians: `sqrt(0.182 (D/r0)^(5/3)) λ/D`.
    pub fn tilt_rms_rad(&self) -> f64 {
        (TILT_COEFFICIENT * self.d_over_r0.powf(5.0 / 3.0)).sqrt() * self.lambda_over_d()
    }

    /// One-axis RMS tilt in pixels.
    pub fn tilt_rms_px(&self) -> f64 {
        self.tilt_rms_rad() / (self.ifov_urad * 1e-6)
    }

    /// Per-axis standard deviation of the Gaussian short-exposure PSF, in pixels (module docs).
    pub fn short_exposure_sigma_px(&self) -> f64 {
        let ld = self.lambda_over_d();
        let diffraction = 0.42 * ld;
        let seeing = 0.98 * ld * self.d_over_r0 / (2.0 * (2.0 * std::f64::consts::LN_2).sqrt());
        let tilt = self.tilt_rms_rad();
        let var = diffraction * diffraction + (seeing * seeing - tilt * tilt).max(0.0);
        var.sqrt() / (self.ifov_urad * 1e-6)
    }
}

/// How the tilt's RMS amplitude is set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TiltAmplitude {
    /// Directly: `σ` in pixels per axis, ≥ 0.
    Pixels {
        /// RMS displacement per axis, pixels.
        sigma_px: f64,
    },
    /// From [`TurbulenceParams::optics`] with the Kolmogorov tilt variance (module docs).
    Kolmogorov,
}

/// How the tilt evolves from frame to frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TemporalModel {
    /// AR(1) with lag-1 correlation `ρ` in `[0, 1]` (1: a static field).
    Ar1 {
        /// `ρ`.
        rho: f64,
    },
    /// A frozen screen moving at `wind_px = (wx, wy)` pixels per frame.
    FrozenFlow {
        /// Wind velocity `(wx, wy)`, px/frame, each at most 64 in size.
        wind_px: [f64; 2],
    },
}

/// The point-spread function.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Psf {
    /// No blur.
    None,
    /// A Gaussian of standard deviation `sigma_px` per axis (0 to 20 px).
    Gaussian {
        /// Standard deviation, pixels.
        sigma_px: f64,
    },
    /// The Gaussian short-exposure approximation from [`TurbulenceParams::optics`].
    ShortExposure,
}

/// Every parameter of the turbulence and sensor model.
///
/// No published values exist for the paper's simulated sequences (it used Tahtali, Fraser and
/// Lambert's simulator without stating its settings); the defaults give a visibly
/// shimmering, mildly blurred 512² sequence like the paper's Fig. 1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TurbulenceParams {
    /// Optics and `D/r0`, needed by [`TiltAmplitude::Kolmogorov`] and [`Psf::ShortExposure`].
    /// Default `None`.
    pub optics: Option<Optics>,
    /// Tilt amplitude. Default 1.0 px.
    pub tilt: TiltAmplitude,
    /// `ℓ`, the tilt's correlation length in pixels (1/e distance), in `[1, 1000]`. Default 24.
    pub correlation_px: f64,
    /// Temporal evolution. Default AR(1) with `ρ = 0.9`.
    pub temporal: TemporalModel,
    /// Blur. Default Gaussian, 0.8 px.
    pub psf: Psf,
    /// `v`, relative RMS variation of the blur width across the field, in `[0, 1]`. Default 0.
    pub psf_variation: f64,
    /// Sensor noise. Default: 1.5 grey levels of read noise, no shot noise.
    pub noise: NoiseParams,
}

impl Default for TurbulenceParams {
    fn default() -> Self {
        TurbulenceParams {
            optics: None,
            tilt: TiltAmplitude::Pixels { sigma_px: 1.0 },
            correlation_px: 24.0,
            temporal: TemporalModel::Ar1 { rho: 0.9 },
            psf: Psf::Gaussian { sigma_px: 0.8 },
            psf_variation: 0.0,
            noise: NoiseParams::default(),
        }
    }
}

/// Validated turbulence parameters with the physical ones turned into pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Turbulence {
    /// RMS tilt per axis, pixels.
    pub tilt_sigma_px: f64,
    /// Tilt correlation length, pixels.
    pub correlation_px: f64,
    /// Temporal evolution.
    pub temporal: TemporalModel,
    /// Blur standard deviation at the centre of its variation, pixels (0: none).
    pub blur_sigma_px: f64,
    /// Relative RMS variation of the blur width.
    pub blur_variation: f64,
    /// Sensor noise.
    pub noise: NoiseParams,
}

impl Turbulence {
    /// Validates `params` and resolves the physical parameterisation.
    pub fn new(params: &TurbulenceParams) -> Result<Self, Error> {
        if let Some(o) = &params.optics {
            o.validate()?;
        }
        let need_optics = |what: &str| {
            Error::invalid(
                "optics",
                "none",
                format!("{what} needs the optics (D/r0, aperture, wavelength, IFOV)"),
            )
        };
        let tilt_sigma_px = match params.tilt {
            TiltAmplitude::Pixels { sigma_px } => {
                check_range("tilt_px", sigma_px, 0.0, 50.0)?;
                sigma_px
            }
            TiltAmplitude::Kolmogorov => params
                .optics
                .ok_or_else(|| need_optics("Kolmogorov tilt"))?
                .tilt_rms_px(),
        };
        if tilt_sigma_px.is_nan() || tilt_sigma_px > 50.0 {
            return Err(Error::invalid(
                "tilt_px",
                format!("{tilt_sigma_px:.3} (from the optics)"),
                "must be at most 50 px: raise ifov_urad or lower d_over_r0",
            ));
        }
        check_range("correlation_px", params.correlation_px, 1.0, 1000.0)?;
        match params.temporal {
            TemporalModel::Ar1 { rho } => check_range("temporal_rho", rho, 0.0, 1.0)?,
            TemporalModel::FrozenFlow { wind_px } => {
                for w in wind_px {
                    check_range("wind_px", w, -64.0, 64.0)?;
                }
            }
        }
        let blur_sigma_px = match params.psf {
            Psf::None => 0.0,
            Psf::Gaussian { sigma_px } => {
                check_range("blur_px", sigma_px, 0.0, 20.0)?;
                sigma_px
            }
            Psf::ShortExposure => params
                .optics
                .ok_or_else(|| need_optics("the short-exposure PSF"))?
                .short_exposure_sigma_px(),
        };
        if blur_sigma_px.is_nan() || blur_sigma_px > 20.0 {
            return Err(Error::invalid(
                "blur_px",
                format!("{blur_sigma_px:.3} (from the optics)"),
                "must be at most 20 px: raise ifov_urad or lower d_over_r0",
            ));
        }
        check_range("blur_variation", params.psf_variation, 0.0, 1.0)?;
        params.noise.validate()?;
        Ok(Turbulence {
            tilt_sigma_px,
            correlation_px: params.correlation_px,
            temporal: params.temporal,
            blur_sigma_px,
            blur_variation: if blur_sigma_px > 0.0 { params.psf_variation } else { 0.0 },
            noise: params.noise,
        })
    }

    /// The largest blur standard deviation that can occur (the variation field is clamped
    /// to ±4 of its RMS).
    pub fn max_blur_sigma_px(&self) -> f64 {
        self.blur_sigma_px * (1.0 + 4.0 * self.blur_variation)
    }

    /// Lag-1 temporal correlation of the tilt implied by the temporal model.
    pub fn lag1_correlation(&self) -> f64 {
        match self.temporal {
            TemporalModel::Ar1 { rho } => rho,
            TemporalModel::FrozenFlow { wind_px: [wx, wy] } => {
                (-(wx * wx + wy * wy) / (self.correlation_px * self.correlation_px)).exp()
            }
        }
    }
}

/// The statistics of a [`FieldSequence`]: RMS per component, correlation length (pixels) and
/// temporal model.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FieldSpec {
    pub sigma: f64,
    pub ell: f64,
    pub temporal: TemporalModel,
}

/// A sequence of smooth random displacement fields on a `rows × cols` grid: the tilt of each
/// frame in turn (or, with unit RMS, the blur-variation field).
pub(crate) struct FieldSequence {
    rows: usize,
    cols: usize,
    sigma: f32,
    seed: u64,
    stream: Stream,
    kind: Kind,
    next: usize,
    tmp: Vec<Complex32>,
}

enum Kind {
    Ar1 {
        gen: FieldGenerator,
        rho: f32,
        state: Vec<Complex32>,
    },
    Frozen {
        screen: Vec<f32>,
        screen_v: Vec<f32>,
        box_rows: usize,
        box_cols: usize,
        wind: [f64; 2],
        origin: [f64; 2],
    },
    /// Frozen flow whose screen travels farther than the frame's size over the sequence (long
    /// sequences, or one screen too large): a screen without bounds made in tiles ([`TiledField`]), of which a window
    /// around the frame's part is held and made anew when the wind carries the frame out of
    /// it (`room` px to spare on each side).
    FrozenTiled {
        field: TiledField,
        wind: [f64; 2],
        room: i64,
        window: Option<ScreenWindow>,
    },
    Zero,
}

/// The `rows × cols` part of a frozen-flow screen `(pu, pv)` whose pixel `(0, 0)` lies at the
/// screen's point `o`, times `sigma` (bicubic, the screen's edge repeated).
fn screen_part(pu: &Plane, pv: &Plane, o: [f64; 2], rows: usize, cols: usize, sigma: f32) -> (Vec<f32>, Vec<f32>) {
    fill_pair(rows, cols, |r, c| {
        let (x, y) = (c as f64 + o[0], r as f64 + o[1]);
        (
            pu.bicubic(x, y, Boundary::Clamp) * sigma,
            pv.bicubic(x, y, Boundary::Clamp) * sigma,
        )
    })
}

/// The part of an unbounded frozen-flow screen held now ([`Kind::FrozenTiled`]).
struct ScreenWindow {
    /// Its first integer point.
    origin: [i64; 2],
    /// Its width and height.
    w: usize,
    h: usize,
    /// Its two components.
    u: Vec<f32>,
    v: Vec<f32>,
}

impl FieldSequence {
    /// Fields for `frames` frames on a `rows × cols` grid with the statistics `spec`, from
    /// stream `(seed, stream)`.
    pub fn new(
        rows: usize,
        cols: usize,
        frames: usize,
        spec: FieldSpec,
        seed: u64,
        stream: Stream,
    ) -> Result<Self, Error> {
        let FieldSpec { sigma, ell, temporal } = spec;
        let margin = (3.0 * ell).ceil() as usize;
        let too_big = |side: usize| {
            Error::invalid(
                "correlation_px",
                ell,
                format!("with this frame size and wind the random screen would be {side} px wide (at most {MAX_BOX}); lower the correlation length or the wind"),
            )
        };
        let mut tmp = Vec::new();
        let kind = if sigma == 0.0 {
            Kind::Zero
        } else {
            match temporal {
                TemporalModel::Ar1 { rho } => {
                    let (br, bc) = (fast_len(rows + margin), fast_len(cols + margin));
                    if br.max(bc) > MAX_BOX {
                        return Err(too_big(br.max(bc)));
                    }
                    Kind::Ar1 {
                        gen: FieldGenerator::gaussian(br, bc, ell),
                        rho: rho as f32,
                        state: Vec::new(),
                    }
                }
                TemporalModel::FrozenFlow { wind_px }
                    if {
                        // Tiles where the screen travels farther than the frame, in a long
                        // sequence or where one screen would be too large (the simulator before
                        // issue 15 failed there): a short sequence it could make is made as it was.
                        let travel = |w: f64| (w.abs() * frames.saturating_sub(1) as f64).ceil() as usize;
                        let (tx, ty) = (travel(wind_px[0]), travel(wind_px[1]));
                        let one = fast_len(rows + ty + margin + 4).max(fast_len(cols + tx + margin + 4));
                        (tx > cols + margin + 4 || ty > rows + margin + 4)
                            && (frames > super::LONG_SEQUENCE || one > MAX_BOX)
                    } =>
                {
                    // Tiles of stride ≥ 4ℓ, so each tile's box holds eight correlation lengths.
                    let tile = ((4.0 * ell).ceil() as usize).next_power_of_two().clamp(64, 512);
                    let a = std::f64::consts::PI * std::f64::consts::PI * ell * ell;
                    Kind::FrozenTiled {
                        field: TiledField::new(tile, move |fy, fx| (-a * (fx * fx + fy * fy)).exp()),
                        wind: wind_px,
                        room: ((rows + cols) / 8).max(32) as i64,
                        window: None,
                    }
                }
                TemporalModel::FrozenFlow { wind_px } => {
                    let travel = |w: f64| (w.abs() * frames.saturating_sub(1) as f64).ceil() as usize;
                    // 4 extra samples for the bicubic taps.
                    let br = fast_len(rows + travel(wind_px[1]) + margin + 4);
                    let bc = fast_len(cols + travel(wind_px[0]) + margin + 4);
                    if br.max(bc) > MAX_BOX {
                        return Err(too_big(br.max(bc)));
                    }
                    let gen = FieldGenerator::gaussian(br, bc, ell);
                    let f = gen.sample(seed, stream, 0, &mut tmp);
                    // The region starts where the whole path stays inside the box.
                    let start = |w: f64, travel: usize| 1.0 + if w > 0.0 { travel as f64 } else { 0.0 };
                    Kind::Frozen {
                        screen: f.iter().map(|z| z.re).collect(),
                        screen_v: f.iter().map(|z| z.im).collect(),
                        box_rows: br,
                        box_cols: bc,
                        wind: wind_px,
                        origin: [
                            start(wind_px[0], travel(wind_px[0])),
                            start(wind_px[1], travel(wind_px[1])),
                        ],
                    }
                }
            }
        };
        Ok(FieldSequence {
            rows,
            cols,
            sigma: sigma as f32,
            seed,
            stream,
            kind,
            next: 0,
            tmp,
        })
    }

    /// The next frame's field `(x component, y component)`, row-major `rows × cols`.
    pub fn next_field(&mut self) -> (Vec<f32>, Vec<f32>) {
        let (rows, cols, sigma) = (self.rows, self.cols, self.sigma);
        let k = self.next;
        self.next += 1;
        match &mut self.kind {
            Kind::Zero => (vec![0.0; rows * cols], vec![0.0; rows * cols]),
            Kind::Ar1 { gen, rho, state } => {
                let (_, bc) = gen.dim();
                let fresh = |tmp: &mut Vec<Complex32>| {
                    let f = gen.sample(self.seed, self.stream, k as u64, tmp);
                    let mut out = Vec::with_capacity(rows * cols);
                    for r in 0..rows {
                        out.extend_from_slice(&f[r * bc..r * bc + cols]);
                    }
                    out
                };
                if k == 0 {
                    // The stationary start: t_0 has the target variance.
                    *state = fresh(&mut self.tmp);
                } else if *rho < 1.0 {
                    // AR(1): t_k = ρ t_{k-1} + sqrt(1 − ρ²) n_k
                    let n = fresh(&mut self.tmp);
                    let c = (1.0 - *rho * *rho).sqrt();
                    for (s, z) in state.iter_mut().zip(&n) {
                        *s = *s * *rho + z * c;
                    }
                }
                (
                    state.iter().map(|z| z.re * sigma).collect(),
                    state.iter().map(|z| z.im * sigma).collect(),
                )
            }
            Kind::Frozen {
                screen,
                screen_v,
                box_rows,
                box_cols,
                wind,
                origin,
            } => {
                // Taylor's frozen flow: t_k(x) = F(x − w k)
                let pu = Plane::new(screen, *box_rows, *box_cols);
                let pv = Plane::new(screen_v, *box_rows, *box_cols);
                let ox = origin[0] - wind[0] * k as f64;
                let oy = origin[1] - wind[1] * k as f64;
                screen_part(&pu, &pv, [ox, oy], rows, cols, sigma)
            }
            Kind::FrozenTiled {
                field,
                wind,
                room,
                window,
            } => {
                // Taylor's frozen flow on the unbounded screen: t_k(x) = F(x − w k).
                let (ox, oy) = (-wind[0] * k as f64, -wind[1] * k as f64);
                let need = [
                    ox.floor() as i64 - 1,
                    oy.floor() as i64 - 1,
                    ox.floor() as i64 + cols as i64 + 2,
                    oy.floor() as i64 + rows as i64 + 2,
                ];
                let covered = window.as_ref().is_some_and(
                    |&ScreenWindow {
                         origin: [x0, y0], w, h, ..
                     }| {
                        need[0] >= x0 && need[1] >= y0 && need[2] < x0 + w as i64 && need[3] < y0 + h as i64
                    },
                );
                if !covered {
                    *window = None;
                    let origin = [need[0] - *room, need[1] - *room];
                    let (w, h) = (
                        (need[2] - need[0] + 1 + 2 * *room) as usize,
                        (need[3] - need[1] + 1 + 2 * *room) as usize,
                    );
                    // One part at a time (each tile drawn twice): half the memory of both.
                    let re = field.window_re(self.seed, Stream::TiltTiles, origin, w, h);
                    let im = field.window_im(self.seed, Stream::TiltTiles, origin, w, h);
                    *window = Some(ScreenWindow {
                        origin,
                        w,
                        h,
                        u: re,
                        v: im,
                    });
                }
                let ScreenWindow {
                    origin: [x0, y0],
                    w,
                    h,
                    u: su,
                    v: sv,
                } = window.as_ref().expect("a window");
                let pu = Plane::new(su, *h, *w);
                let pv = Plane::new(sv, *h, *w);
                screen_part(&pu, &pv, [ox - *x0 as f64, oy - *y0 as f64], rows, cols, sigma)
            }
        }
    }
}
