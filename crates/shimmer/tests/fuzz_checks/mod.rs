//! What the fuzz targets of the library's parsers check on every input (`fuzz/fuzz_targets/`
//! includes this file), shared with the corpus test (`tests/fuzz_corpus.rs`), so that a
//! crashing input kept in the corpus is replayed by exactly the code that found it.
//!
//! Each check takes any bytes; it panics only when shimmer misbehaves: a parser panicked, an
//! error is not one line naming the file, or a result breaks an invariant stated below. It
//! returns whether the input parsed.

use std::path::Path;

use shimmer::io::{flo, fuzzing, mot, read_image_bytes};

/// An error message fit to show a user: one line, naming the file.
fn assert_names(msg: &str, name: &str) {
    assert!(msg.contains(name), "the error does not name {name}: {msg}");
    assert!(!msg.contains('\n'), "the error is not one line: {msg:?}");
}

/// The `.flo` reader: a field of the header's size, whose bytes are exactly the file's.
pub fn flo(data: &[u8]) -> bool {
    match flo::parse_flo(Path::new("fuzz.flo"), data) {
        Ok(f) => {
            let (h, w) = f.dim();
            assert_eq!(data.len(), 12 + 8 * w * h, "{w}×{h}");
            true
        }
        Err(e) => {
            assert_names(&e.to_string(), "fuzz.flo");
            false
        }
    }
}

/// The MOTChallenge reader: what it reads is written back as text that reads the same.
pub fn mot(data: &[u8]) -> bool {
    // `read_mot` refuses non-UTF-8 bytes before parsing (a named error).
    let Ok(text) = std::str::from_utf8(data) else {
        return false;
    };
    let p = Path::new("fuzz.txt");
    match mot::parse_mot(p, text) {
        Ok(f) => {
            let again = mot::parse_mot(p, &mot::format_mot(&f)).expect("written rows read back");
            assert_eq!(again.rows, f.rows, "round trip");
            // The line ending is kept, where there is a line to end.
            assert!(f.rows.is_empty() || again.crlf == f.crlf);
            true
        }
        Err(e) => {
            assert_names(&e.to_string(), "fuzz.txt");
            false
        }
    }
}

/// Image decoding and header probing (PNG, TIFF, JPEG, GIF, guessed from the content): the
/// header's size is the decoded image's, as grey levels and as labels.
pub fn image(data: &[u8]) -> bool {
    let p = Path::new("fuzz.img");
    let dims = fuzzing::image_dimensions(p, data);
    let grey = read_image_bytes(p, data);
    let labels = fuzzing::image_labels(p, data);
    for e in [dims.as_ref().err(), grey.as_ref().err(), labels.as_ref().err()]
        .into_iter()
        .flatten()
    {
        assert_names(&e.to_string(), "fuzz.img");
    }
    if let (Ok((w, h)), Ok(g)) = (&dims, &grey) {
        assert_eq!(g.image.dim(), (*h, *w));
    }
    if let (Ok(g), Ok(l)) = (&grey, &labels) {
        assert_eq!(g.image.dim(), l.dim());
    }
    grey.is_ok()
}

/// ffprobe's JSON answer about a video (the only header parsing shimmer does itself; the
/// container is read by ffprobe): a frame size whose raw 16-bit frame can be allocated, at
/// least one frame, a finite frame rate ≥ 0 (0 when unknown).
pub fn video_probe(data: &[u8]) -> bool {
    match fuzzing::ffprobe_answer(Path::new("fuzz.mp4"), data) {
        Ok((w, h, frames, fps, bits)) => {
            assert!((1..=1 << 16).contains(&w) && (1..=1 << 16).contains(&h), "{w}×{h}");
            assert!(
                frames > 0 && fps.is_finite() && fps >= 0.0,
                "{frames} frames at {fps} fps"
            );
            assert!(bits == 8 || bits == 16, "{bits} bits");
            true
        }
        Err(e) => {
            assert_names(&e.to_string(), "fuzz.mp4");
            false
        }
    }
}
