//! Middlebury `.flo` flow files (Baker et al., "A database and evaluation methodology for
//! optical flow", IJCV 2011).
//!
//! Layout, little-endian: the magic float 202021.25 (the bytes `PIEH`), width and height as
//! 32-bit integers, then `width × height` pairs `(u, v)` of 32-bit floats, row by row.
//! Components above 1e9 mean "unknown" ([`crate::core::UNKNOWN_FLOW_THRESHOLD`]); they are
//! read and written as they are.

use std::io::Write;
use std::path::Path;

use ndarray::Array2;

use super::{write_atomic, Error, Result};
use crate::core::Flow;

/// The magic number at the start of every `.flo` file.
pub const MAGIC: f32 = 202021.25;

/// Largest width or height accepted in a header, a guard against absurd values (the file
/// length is checked as well before anything is allocated).
const MAX_SIDE: u32 = 1 << 16;

/// Reads a `.flo` file. The header is checked against the file's length before the data is
/// read, so a corrupt header cannot cause a huge allocation.
pub fn read_flo(path: &Path) -> Result<Flow> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_flo(path, &bytes)
}

/// Reads only a `.flo` file's header: `(width, height)`, after the same checks as
/// [`read_flo`].
pub fn read_flo_dimensions(path: &Path) -> Result<(usize, usize)> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let len = f.metadata().map_err(|e| Error::io(path, e))?.len();
    let mut head = [0u8; 12];
    f.read_exact(&mut head)
        .map_err(|_| bad(path, format!("file is {len} bytes, shorter than the 12-byte header")))?;
    let (w, h) = header(path, &head, len)?;
    Ok((w, h))
}

fn bad(path: &Path, reason: String) -> Error {
    Error::Flo {
        path: path.to_path_buf(),
        reason,
    }
}

fn header(path: &Path, head: &[u8], len: u64) -> Result<(usize, usize)> {
    let magic = f32::from_le_bytes(head[0..4].try_into().unwrap());
    if magic != MAGIC {
        return Err(bad(path, format!("wrong magic number {magic} (expected {MAGIC})")));
    }
    let w = u32::from_le_bytes(head[4..8].try_into().unwrap());
    let h = u32::from_le_bytes(head[8..12].try_into().unwrap());
    if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
        return Err(bad(path, format!("absurd size {w}×{h} in header")));
    }
    let expected = 12 + 8 * u64::from(w) * u64::from(h);
    if len != expected {
        return Err(bad(
            path,
            format!("header says {w}×{h}, which needs {expected} bytes, but the file has {len} (truncated or corrupt)"),
        ));
    }
    Ok((w as usize, h as usize))
}

/// Parses the bytes of a `.flo` file (`path` is used in errors only), with the same checks as
/// [`read_flo`]: any byte string gives a flow field or an [`Error::Flo`].
pub fn parse_flo(path: &Path, bytes: &[u8]) -> Result<Flow> {
    if bytes.len() < 12 {
        return Err(bad(
            path,
            format!("file is {} bytes, shorter than the 12-byte header", bytes.len()),
        ));
    }
    let (w, h) = header(path, &bytes[..12], bytes.len() as u64)?;
    let mut u = Vec::with_capacity(w * h);
    let mut v = Vec::with_capacity(w * h);
    for px in bytes[12..].chunks_exact(8) {
        u.push(f32::from_le_bytes(px[0..4].try_into().unwrap()));
        v.push(f32::from_le_bytes(px[4..8].try_into().unwrap()));
    }
    Ok(Flow::new(
        Array2::from_shape_vec((h, w), u).expect("h × w values"),
        Array2::from_shape_vec((h, w), v).expect("h × w values"),
    ))
}

/// Writes a `.flo` file atomically.
pub fn write_flo(path: &Path, flow: &Flow) -> Result<()> {
    let (h, w) = flow.dim();
    write_atomic(path, |out: &mut dyn Write| {
        out.write_all(&MAGIC.to_le_bytes())?;
        out.write_all(&(w as u32).to_le_bytes())?;
        out.write_all(&(h as u32).to_le_bytes())?;
        let mut row = Vec::with_capacity(8 * w);
        for (ur, vr) in flow.u().rows().into_iter().zip(flow.v().rows()) {
            row.clear();
            for (&a, &b) in ur.iter().zip(vr.iter()) {
                row.extend_from_slice(&a.to_le_bytes());
                row.extend_from_slice(&b.to_le_bytes());
            }
            out.write_all(&row)?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::array;

    #[test]
    fn round_trip_is_exact() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.flo");
        let f = Flow::new(array![[1.5, -2.0, 1e10]], array![[0.25, 3.0, 1e10]]);
        write_flo(&p, &f).unwrap();
        assert_eq!(std::fs::metadata(&p).unwrap().len(), 12 + 8 * 3);
        assert_eq!(read_flo(&p).unwrap(), f);
        assert_eq!(read_flo_dimensions(&p).unwrap(), (3, 1));
    }

    fn write_raw(dir: &Path, name: &str, magic: f32, w: u32, h: u32, data_len: usize) -> std::path::PathBuf {
        let p = dir.join(name);
        let mut b = Vec::new();
        b.extend_from_slice(&magic.to_le_bytes());
        b.extend_from_slice(&w.to_le_bytes());
        b.extend_from_slice(&h.to_le_bytes());
        b.resize(12 + data_len, 0);
        std::fs::write(&p, b).unwrap();
        p
    }

    #[test]
    fn bad_files_are_named_errors() {
        let dir = tempfile::tempdir().unwrap();
        let cases = [
            (write_raw(dir.path(), "magic.flo", 1.0, 2, 2, 32), "wrong magic"),
            (write_raw(dir.path(), "short.flo", MAGIC, 2, 2, 31), "truncated"),
            (
                write_raw(dir.path(), "huge.flo", MAGIC, 4_000_000_000, 4_000_000_000, 8),
                "absurd size",
            ),
            (write_raw(dir.path(), "big.flo", MAGIC, 60_000, 60_000, 8), "truncated"),
        ];
        for (p, what) in cases {
            let err = read_flo(&p).unwrap_err().to_string();
            assert!(
                err.contains(what) && err.contains(p.file_name().unwrap().to_str().unwrap()),
                "{err}"
            );
        }
        let p = dir.path().join("tiny.flo");
        std::fs::write(&p, b"PIE").unwrap();
        assert!(read_flo(&p).unwrap_err().to_string().contains("shorter than"));
    }
}
