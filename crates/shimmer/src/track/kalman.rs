//! A linear Kalman filter on a track's centroid (Kalman, "A new approach to linear filtering
//! and prediction problems", J. Basic Eng. 82(1), 1960, doi:10.1115/1.3662552).
//!
//! The state is `[x, y, vx, vy]` (constant velocity) or `[x, y, vx, vy, ax, ay]` (constant
//! acceleration, the paper's choice, §4.2), in pixels and frames. The model follows MATLAB's
//! `configureKalmanFilter` (the paper's authors worked in MATLAB): per axis the transition is
//! `[1 1; 0 1]` or `[1 1 ½; 0 1 1; 0 0 1]`, the process noise `Q` is diagonal (one variance
//! for position, velocity and acceleration, the same on both axes), the measurement is the
//! position with covariance `σ_m² I`.

use nalgebra::{DMatrix, DVector};

use super::MotionModel;

/// Noise levels of the filter, as standard deviations (see [`super::TrackerParams`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Noise {
    /// Per-frame process noise on position, velocity, acceleration.
    pub process: [f64; 3],
    /// Measurement noise σ_m.
    pub measurement: f64,
    /// Initial uncertainty of velocity and acceleration.
    pub initial: [f64; 2],
}

/// One track's filter.
#[derive(Debug, Clone)]
pub(crate) struct Kalman {
    /// State mean.
    x: DVector<f64>,
    /// State covariance.
    p: DMatrix<f64>,
    /// Transition F.
    f: DMatrix<f64>,
    /// Process noise Q.
    q: DMatrix<f64>,
    /// Measurement noise R.
    r: DMatrix<f64>,
}

crate::core::bin::bin_struct!(Kalman { x, p, f, q, r });

impl Kalman {
    /// A filter started at a measured position with zero velocity (and acceleration).
    pub fn new(model: MotionModel, noise: &Noise, position: (f64, f64)) -> Self {
        let orders = match model {
            MotionModel::ConstantVelocity => 2,
            MotionModel::ConstantAcceleration => 3,
        };
        let n = 2 * orders;
        // Block (i, j) of F is c_ij · I₂ with c = [1 1 ½; 0 1 1; 0 0 1] (truncated for CV):
        // x_{k+1} = x_k + v_k + a_k/2, v_{k+1} = v_k + a_k, a_{k+1} = a_k.
        let coef = [[1.0, 1.0, 0.5], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]];
        let mut f = DMatrix::zeros(n, n);
        let mut q = DMatrix::zeros(n, n);
        let mut p = DMatrix::zeros(n, n);
        let p0 = [noise.measurement, noise.initial[0], noise.initial[1]];
        for i in 0..orders {
            for j in 0..orders {
                for axis in 0..2 {
                    f[(2 * i + axis, 2 * j + axis)] = coef[i][j];
                }
            }
            for axis in 0..2 {
                q[(2 * i + axis, 2 * i + axis)] = noise.process[i].powi(2);
                p[(2 * i + axis, 2 * i + axis)] = p0[i].powi(2);
            }
        }
        let mut x = DVector::zeros(n);
        x[0] = position.0;
        x[1] = position.1;
        Kalman {
            x,
            p,
            f,
            q,
            r: DMatrix::identity(2, 2) * noise.measurement.powi(2),
        }
    }

    /// Time update: `x ← F x + [d; 0]`, `P ← F P Fᵀ + Q`, where `d` is the camera's
    /// displacement of the track's position (zero without camera-aware prediction).
    pub fn predict(&mut self, camera: (f64, f64)) {
        self.x = &self.f * &self.x;
        self.x[0] += camera.0;
        self.x[1] += camera.1;
        self.p = &self.f * &self.p * self.f.transpose() + &self.q;
    }

    /// Measurement update with a measured position (Joseph form, so `P` stays symmetric
    /// positive definite): `K = P Hᵀ (H P Hᵀ + R)⁻¹`, `x ← x + K (z − H x)`,
    /// `P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ`. With `sigma`, this measurement's own noise
    /// σ_m (`R = σ_m² I`), kept for later updates without one.
    pub fn update(&mut self, z: (f64, f64), sigma: Option<f64>) {
        if let Some(sigma) = sigma {
            self.r = DMatrix::identity(2, 2) * sigma.powi(2);
        }
        let n = self.x.len();
        let s = self.p.view((0, 0), (2, 2)) + &self.r;
        // S is R (positive definite) plus a covariance block: always invertible.
        let s_inv = s.try_inverse().expect("innovation covariance is positive definite");
        // H = [I₂ 0], so P Hᵀ is P's first two columns and K H is K in the first two columns.
        let k = self.p.columns(0, 2) * s_inv;
        let y = DVector::from_column_slice(&[z.0 - self.x[0], z.1 - self.x[1]]);
        self.x += &k * y;
        let mut i_kh = DMatrix::identity(n, n);
        let mut first = i_kh.columns_mut(0, 2);
        first -= &k;
        self.p = &i_kh * &self.p * i_kh.transpose() + &k * &self.r * k.transpose();
    }

    /// Estimated position `(x, y)`.
    pub fn position(&self) -> (f64, f64) {
        (self.x[0], self.x[1])
    }

    /// Estimated velocity `(vx, vy)`.
    pub fn velocity(&self) -> (f64, f64) {
        (self.x[2], self.x[3])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise() -> Noise {
        Noise {
            process: [0.1, 0.1, 0.05],
            measurement: 1.0,
            initial: [10.0, 2.0],
        }
    }

    #[test]
    fn constant_acceleration_is_learned_exactly_without_noise() {
        // Noise-free measurements of x = 3 + 2k + 0.25k², y = 5 − k: after 40 frames the
        // estimate must sit on the trajectory. Tolerance 0.05 px: with process noise the filter
        // keeps a small lag proportional to Q/R (measured ≈ 1e-3 px here).
        let mut kf = Kalman::new(MotionModel::ConstantAcceleration, &noise(), (3.0, 5.0));
        for k in 1..=40 {
            let kf64 = f64::from(k);
            kf.predict((0.0, 0.0));
            kf.update((3.0 + 2.0 * kf64 + 0.25 * kf64 * kf64, 5.0 - kf64), None);
        }
        let (x, y) = kf.position();
        let (vx, vy) = kf.velocity();
        assert!((x - (3.0 + 80.0 + 400.0)).abs() < 0.05, "x {x}");
        assert!((y - (5.0 - 40.0)).abs() < 0.05, "y {y}");
        assert!((vx - (2.0 + 0.5 * 40.0)).abs() < 0.05, "vx {vx}");
        assert!((vy + 1.0).abs() < 0.05, "vy {vy}");
        // The covariance stays symmetric (Joseph form).
        assert!((&kf.p - kf.p.transpose()).amax() < 1e-9);
    }

    #[test]
    fn camera_displacement_shifts_the_prediction() {
        let mut a = Kalman::new(MotionModel::ConstantVelocity, &noise(), (10.0, 10.0));
        let mut b = a.clone();
        a.predict((0.0, 0.0));
        b.predict((4.0, -3.0));
        assert_eq!(b.position(), (a.position().0 + 4.0, a.position().1 - 3.0));
        assert_eq!(b.velocity(), a.velocity());
    }
}
