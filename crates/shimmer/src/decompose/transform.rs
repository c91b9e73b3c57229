use ndarray::{ArrayView3, ArrayViewMut3};

use super::cshrink::Shrink;
use crate::core::Complex;

/// A linear transform of complex `T × H × W` volumes into bands of coefficients, planned for
/// one volume shape (like RustFFT's plans: plan once, run many times).
///
/// Implementations are Parseval tight frames: `inverse(forward(x)) = x` and
/// `‖forward(x)‖₂ = ‖x‖₂` (orthonormal when not redundant), so a threshold on coefficients
/// has the same meaning whichever frame is used, and `inverse` is the adjoint of `forward`.
pub trait Transform: Send + Sync {
    /// The `(T, H, W)` shape of the volumes this plan accepts.
    fn shape(&self) -> (usize, usize, usize);

    /// A zeroed coefficient container with the band layout of this plan, to be reused across
    /// calls.
    fn new_coefficients(&self) -> Coefficients;

    /// Forward transform of `x` into `out` (which must come from
    /// [`Transform::new_coefficients`] of this plan).
    ///
    /// # Panics
    /// If `x` is not of [`Transform::shape`] or `out` has another layout.
    fn forward(&self, x: ArrayView3<'_, Complex>, out: &mut Coefficients);

    /// Inverse (adjoint) transform of `c` into `out`.
    ///
    /// # Panics
    /// If `out` is not of [`Transform::shape`] or `c` has another layout.
    fn inverse(&self, c: &Coefficients, out: ArrayViewMut3<'_, Complex>);

    /// A short description for reports, e.g. `"wavelet3d db6, 3 levels"`.
    fn name(&self) -> String;

    /// Number of coefficients of this plan ([`Coefficients::len`] of
    /// [`Transform::new_coefficients`]) when the frame knows it without allocating them;
    /// `None` otherwise (the default: the caller makes one set and counts it).
    fn coefficient_len(&self) -> Option<usize> {
        None
    }

    /// The shrinkage projection in place, `x ← W*(S(W x))` with `S` applied to every band
    /// ([`Shrink::apply_band`]): bit for bit [`Transform::forward`], the shrinkage, then
    /// [`Transform::inverse`]. `scratch` holds the coefficients between calls (an empty
    /// container is filled with [`Transform::new_coefficients`] on first use). A frame may
    /// override it to visit its bands a few at a time and never hold every coefficient at
    /// once (the 3-D curvelets: their coefficients are about 4 times the volume).
    fn shrink_project(&self, x: ArrayViewMut3<'_, Complex>, shrink: Shrink, scratch: &mut Coefficients) {
        project_by_coefficients(self, x, shrink, scratch);
    }
}

/// [`Transform::shrink_project`] through a whole set of coefficients (the default).
pub(crate) fn project_by_coefficients<T: Transform + ?Sized>(
    t: &T,
    mut x: ArrayViewMut3<'_, Complex>,
    shrink: Shrink,
    scratch: &mut Coefficients,
) {
    if scratch.bands.is_empty() {
        *scratch = t.new_coefficients();
    }
    t.forward(x.view(), scratch);
    for band in &mut scratch.bands {
        shrink.apply_band(&mut band.data, band.coarsest);
    }
    t.inverse(scratch, x.view_mut());
}

/// One band of coefficients. The layout of `data` inside a band is the transform's business;
/// the decomposition only needs to visit every coefficient and to know which band is the
/// coarsest (approximation) band, which the complex shrinkage leaves untouched.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Whether this is the coarsest (approximation / low-pass) band.
    pub coarsest: bool,
    /// Scale index: 0 for the coarsest, increasing towards fine scales.
    pub scale: usize,
    /// Direction (wedge, sub-band orientation) index within the scale.
    pub direction: usize,
    /// The coefficients.
    pub data: Vec<Complex>,
}

/// The coefficients of a volume: its bands, in the transform's order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Coefficients {
    /// The bands.
    pub bands: Vec<Band>,
}

impl Coefficients {
    /// Total number of coefficients (the redundancy is this over the volume's size).
    pub fn len(&self) -> usize {
        self.bands.iter().map(|b| b.data.len()).sum()
    }

    /// Whether there is no coefficient.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Squared ℓ² norm of all coefficients, accumulated in f64 band by band.
    pub fn norm_sqr(&self) -> f64 {
        self.bands
            .iter()
            .map(|b| b.data.iter().map(|z| f64::from(z.norm_sqr())).sum::<f64>())
            .sum()
    }
}
