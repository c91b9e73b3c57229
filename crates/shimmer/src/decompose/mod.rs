//! Cartoon + texture decomposition of flow volumes (issues 5 and 6): the paper's Section 3
//! (Ferrante, Gilles, Parameswaran; Gilles et al. 2018, doi:10.1016/j.imavis.2018.01.004).
//!
//! - [`Transform`]: every frame (wavelet, curvelet) is planned once for one volume shape and
//!   run many times, so the decomposition's loop does not depend on which frame it uses.
//!   [`plan`] makes one from a [`TransformKind`].
//! - [`wavelet`]: the orthonormal periodised DWTs [`Wavelet3d`] and [`Wavelet2d1d`].
//! - [`cshrink`]: the complex soft threshold `CShrink`.
//! - [`decompose()`]: Algorithm 2, returning the cartoon `u` and the texture `v`.
//! - [`causal`]: Algorithm 2 on a stream, one field at a time ([`CausalDecomposer`]).
//!
//! Paper symbols: `Ṽ = f` the compensated flow as a complex volume, `𝒞` the transform,
//! `λ` = [`DecomposeParams::lambda`], `μ` = [`DecomposeParams::mu`], `N_max` =
//! [`DecomposeParams::max_iterations`].

mod besov;
pub mod causal;
pub mod cshrink;
pub mod curvelet;
mod error;
mod plan;
mod transform;
pub mod wavelet;

pub use besov::{
    decompose, decompose_signal_domain, shrink_projection, DecomposeParams, Decomposition, IterationChange,
};
pub use causal::{decompose_causal, CausalDecomposer, CausalField, CausalParams};
pub use curvelet::{Curvelet2d, Curvelet2dParams, Curvelet3d, Curvelet3dParams};
pub use error::{Error, Result};
pub use plan::{decompose_volume, plan, TransformKind};
pub use transform::{Band, Coefficients, Transform};
pub use wavelet::{Wavelet, Wavelet2d1d, Wavelet2d1dParams, Wavelet3d, Wavelet3dParams};

#[cfg(test)]
mod tests;
