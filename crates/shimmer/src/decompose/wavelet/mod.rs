//! Orthonormal periodised discrete wavelet transforms of complex volumes, implementing
//! [`Transform`](super::Transform): [`Wavelet3d`] (the 3-D Mallat pyramid over `(t, y, x)`)
//! and [`Wavelet2d1d`] (a 2-D pyramid per frame ⊗ a 1-D pyramid along time).
//!
//! Conventions: PyWavelets' `mode="periodization"` (its coefficients are reproduced to f32
//! rounding, see the fixture test), filters from [`Wavelet`]. Sizes a level cannot halve are
//! zero-padded at the end of the axis and cropped back by the inverse (a Parseval frame, not
//! an error); an axis shorter than `2(L − 1)` samples for an `L`-tap filter cannot take a
//! single level and is an error ([`Error::TooShort`](super::Error::TooShort)).
//!
//! Implementation: plain slices, one pass per axis, vectorised `axpy`s over rows (see
//! `kernels`), frames in parallel with rayon; no volume-sized scratch (the forward works in
//! the caller's coefficients, the inverse in the caller's output), only the approximations of
//! intermediate levels (1/8 and 1/64 of the volume for wavelet3d) and a few padding frames.

pub(crate) mod filters;
pub(crate) mod frame;
mod kernels;
pub(crate) mod slots;
mod wavelet2d1d;
mod wavelet3d;

pub use filters::Wavelet;
pub use wavelet2d1d::{Wavelet2d1d, Wavelet2d1dParams};
pub use wavelet3d::{Wavelet3d, Wavelet3dParams};

#[cfg(test)]
pub(crate) mod tests;
