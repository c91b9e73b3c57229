//! A small binary encoding for checkpoints (`docs/formats.md`, "Checkpoints"): values in a
//! fixed order, little-endian, without names. Integers are `u64`, floats their IEEE bits (so
//! a value reads back bit for bit, NaN and infinities included), a `bool` or an `Option`'s
//! tag one byte, a sequence its length then its items, an array its shape then its elements
//! in row-major order (a complex number as re, im).
//!
//! Reading never trusts a length: a sequence or an array longer than the bytes left is an
//! error, so a torn or foreign file cannot make the reader allocate without bound.

use std::collections::VecDeque;

use nalgebra::{DMatrix, DVector};
use ndarray::Array2;

use super::{BBox, Complex, Detection, Measurement, RegionFlow, Track, TrackState};

/// Bytes being read, with the position reached.
pub(crate) struct Dec<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Dec<'a> {
    pub(crate) fn new(bytes: &'a [u8]) -> Self {
        Dec { bytes, at: 0 }
    }

    /// Bytes not read yet.
    pub(crate) fn left(&self) -> usize {
        self.bytes.len() - self.at
    }

    /// The next `n` bytes.
    pub(crate) fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        if n > self.left() {
            return Err(format!(
                "ends early: {n} byte(s) wanted at byte {}, {} left",
                self.at,
                self.left()
            ));
        }
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }

    /// A length of items of at least `min` bytes each, checked against the bytes left.
    fn len(&mut self, min: usize) -> Result<usize, String> {
        let n = u64::get(self)?;
        match usize::try_from(n).ok().and_then(|n| n.checked_mul(min).map(|b| (n, b))) {
            Some((n, b)) if b <= self.left() => Ok(n),
            _ => Err(format!(
                "a length of {n} at byte {} exceeds the {} byte(s) left",
                self.at,
                self.left()
            )),
        }
    }
}

/// A value with a binary encoding.
pub(crate) trait Bin: Sized {
    fn put(&self, out: &mut Vec<u8>);
    fn get(d: &mut Dec<'_>) -> Result<Self, String>;
}

macro_rules! bin_number {
    ($($t:ty),*) => {$(
        impl Bin for $t {
            fn put(&self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn get(d: &mut Dec<'_>) -> Result<Self, String> {
                let b = d.take(std::mem::size_of::<$t>())?;
                Ok(<$t>::from_le_bytes(b.try_into().expect("sized above")))
            }
        }
    )*};
}
bin_number!(u8, u32, u64, f32, f64);

impl Bin for usize {
    fn put(&self, out: &mut Vec<u8>) {
        (*self as u64).put(out);
    }
    fn get(d: &mut Dec<'_>) -> Result<Self, String> {
        let v = u64::get(d)?;
        usize::try_from(v).map_err(|_| format!("{v} does not fit this machine's usize"))
    }
}

impl Bin for bool {
    fn put(&self, out: &mut Vec<u8>) {
        out.push(u8::from(*self));
    }
    fn get(d: &mut Dec<'_>) -> Result<Self, String> {
        match d.take(1)?[0] {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(format!("byte {b} is not a boolean")),
        }
    }
}

impl<T: Bin> Bin for Option<T> {
    fn put(&self, out: &mut Vec<u8>) {
        self.is_some().put(out);
        if let Some(v) = self {
            v.put(out);
        }
    }
    fn get(d: &mut Dec<'_>) -> Result<Self, String> {
        Ok(if bool::get(d)? { Some(T::get(d)?) } else { None })
    }
}

impl<T: Bin> Bin for Vec<T> {
    fn put(&self, out: &mut Vec<u8>) {
        self.len().put(out);
        for v in self {
            v.put(out);
        }
    }
    fn get(d: &mut Dec<'_>) -> Result<Self, String> {
        // Every encoded value takes at least one byte.
        let n = d.len(1)?;
        (0..n).map(|_| T::get(d)).collect()
    }
}

impl<T: Bin> Bin for VecDeque<T> {
    fn put(&self, out: &mut Vec<u8>) {
        self.len().put(out);
        for v in self {
            v.put(out);
        }
    }
    fn get(d: &mut Dec<'_>) -> Result<Self, String> {
        Ok(Vec::<T>::get(d)?.into())
    }
}

impl Bin for String {
    fn put(&self, out: &mut Vec<u8>) {
        self.len().put(out);
        out.extend_from_slice(self.as_bytes());
    }
    fn get(d: &mut Dec<'_>) -> Result<Self, String> {
        let n = d.len(1)?;
        String::from_utf8(d.take(n)?.to_vec()).map_err(|_| "a text is not UTF-8".to_string())
    }
}

impl<A: Bin, B: Bin> Bin for (A, B) {
    fn put(&self, out: &mut Vec<u8>) {
        self.0.put(out);
        self.1.put(out);
    }
    fn get(d: &mut Dec<'_>) -> Result<Self, String> {
        Ok((A::get(d)?, B::get(d)?))
    }
}

/// Encodes an `h × w` array of `k` floats per element in row-major order.
fn put_plane<T>(a: &Array2<T>, out: &mut Vec<u8>, floats: impl Fn(&T) -> [f32; 2], k: usize) {
    let (h, w) = a.dim();
    h.put(out);
    w.put(out);
    out.reserve(h * w * k * 4);
    for v in a.iter() {
        for f in &floats(v)[..k] {
            out.extend_from_slice(&f.to_le_bytes());
        }
    }
}

/// Decodes what [`put_plane`] wrote.
fn get_plane<T>(d: &mut Dec<'_>, k: usize, make: impl Fn(&[f32]) -> T) -> Result<Array2<T>, String> {
    let (h, w) = (usize::get(d)?, usize::get(d)?);
    let bytes = h
        .checked_mul(w)
        .and_then(|n| n.checked_mul(4 * k))
        .filter(|&b| b <= d.left())
        .ok_or_else(|| format!("an array of {h} × {w} exceeds the {} byte(s) left", d.left()))?;
    let raw = d.take(bytes)?;
    let mut floats = [0.0f32; 2];
    let data: Vec<T> = raw
        .chunks_exact(4 * k)
        .map(|c| {
            for (f, b) in floats.iter_mut().zip(c.chunks_exact(4)) {
                *f = f32::from_le_bytes(b.try_into().expect("4 bytes"));
            }
            make(&floats[..k])
        })
        .collect();
    Ok(Array2::from_shape_vec((h, w), data).expect("h × w elements"))
}

impl Bin for Array2<Complex> {
    fn put(&self, out: &mut Vec<u8>) {
        put_plane(self, out, |z| [z.re, z.im], 2);
    }
    fn get(d: &mut Dec<'_>) -> Result<Self, String> {
        get_plane(d, 2, |f| Complex::new(f[0], f[1]))
    }
}

impl Bin for Array2<f32> {
    fn put(&self, out: &mut Vec<u8>) {
        put_plane(self, out, |&x| [x, 0.0], 1);
    }
    fn get(d: &mut Dec<'_>) -> Result<Self, String> {
        get_plane(d, 1, |f| f[0])
    }
}

impl Bin for DMatrix<f64> {
    fn put(&self, out: &mut Vec<u8>) {
        self.nrows().put(out);
        self.ncols().put(out);
        for v in self.iter() {
            v.put(out);
        }
    }
    fn get(d: &mut Dec<'_>) -> Result<Self, String> {
        let (r, c) = (usize::get(d)?, usize::get(d)?);
        let n = r
            .checked_mul(c)
            .filter(|n| n.checked_mul(8).is_some_and(|b| b <= d.left()))
            .ok_or_else(|| format!("a {r} × {c} matrix exceeds the {} byte(s) left", d.left()))?;
        let data = (0..n).map(|_| f64::get(d)).collect::<Result<Vec<_>, _>>()?;
        // Column-major, as nalgebra iterates.
        Ok(DMatrix::from_vec(r, c, data))
    }
}

impl Bin for DVector<f64> {
    fn put(&self, out: &mut Vec<u8>) {
        self.as_slice().to_vec().put(out);
    }
    fn get(d: &mut Dec<'_>) -> Result<Self, String> {
        Ok(DVector::from_vec(Vec::<f64>::get(d)?))
    }
}

/// [`Bin`] for a struct, field by field in the order named (every field must be named).
macro_rules! bin_struct {
    ($t:ident { $($f:ident),* $(,)? }) => {
        impl $crate::core::bin::Bin for $t {
            fn put(&self, out: &mut Vec<u8>) {
                $( $crate::core::bin::Bin::put(&self.$f, out); )*
            }
            fn get(d: &mut $crate::core::bin::Dec<'_>) -> Result<Self, String> {
                Ok($t { $( $f: $crate::core::bin::Bin::get(d)?, )* })
            }
        }
    };
}
pub(crate) use bin_struct;

bin_struct!(BBox {
    left,
    top,
    width,
    height
});
bin_struct!(RegionFlow { image, camera });
bin_struct!(Measurement { centroid, flow });
bin_struct!(Detection {
    frame,
    centroid,
    bbox,
    area,
    score,
    flow
});
bin_struct!(TrackState {
    frame,
    bbox,
    position,
    velocity,
    matched,
    measurement
});
bin_struct!(Track { id, states });

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<T: Bin + PartialEq + std::fmt::Debug>(v: &T) {
        let mut out = Vec::new();
        v.put(&mut out);
        let mut d = Dec::new(&out);
        assert_eq!(&T::get(&mut d).unwrap(), v);
        assert_eq!(d.left(), 0);
        // Every shorter prefix is refused, never a panic.
        for n in 0..out.len() {
            assert!(T::get(&mut Dec::new(&out[..n])).is_err(), "prefix of {n} bytes");
        }
    }

    #[test]
    fn values_read_back_bit_for_bit_and_torn_bytes_are_refused() {
        // Floats by their bits: NaN, −0 and infinities too.
        let mut out = Vec::new();
        (f64::NAN, -0.0f64).put(&mut out);
        vec![Some(f32::NEG_INFINITY), None].put(&mut out);
        let mut d = Dec::new(&out);
        let (a, b) = <(f64, f64)>::get(&mut d).unwrap();
        assert_eq!((a.to_bits(), b.to_bits()), (f64::NAN.to_bits(), (-0.0f64).to_bits()));
        assert_eq!(
            Vec::<Option<f32>>::get(&mut d).unwrap(),
            vec![Some(f32::NEG_INFINITY), None]
        );
        round_trip(&(7u64, true));
        round_trip(&Array2::from_shape_fn((3, 2), |(r, c)| {
            Complex::new(r as f32 + 0.1, -(c as f32) / 3.0)
        }));
        round_trip(&Array2::from_shape_fn((2, 5), |(r, c)| (r * c) as f32 * 1e-7));
        round_trip(&DMatrix::from_fn(2, 3, |r, c| (r + 10 * c) as f64 / 7.0));
        round_trip(&String::from("flow ✓"));
        // A length beyond the bytes left is refused before any allocation.
        let mut out = Vec::new();
        u64::MAX.put(&mut out);
        assert!(Vec::<u8>::get(&mut Dec::new(&out)).is_err());
    }
}
