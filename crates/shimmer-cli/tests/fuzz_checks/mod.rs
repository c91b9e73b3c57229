//! What the fuzz targets of the command's parsers check on every input (`fuzz/fuzz_targets/`
//! includes this file), shared with the corpus test (`tests/fuzz_corpus.rs`), so that a
//! crashing input kept in the corpus is replayed by exactly the code that found it.
//!
//! Each check takes any bytes; it panics only when shimmer misbehaves: a parser panicked, an
//! error is not one line (naming the file where there is one), or a result breaks an
//! invariant stated below. It returns whether the input parsed.

use std::path::Path;

use shimmer::decompose::plan;
use shimmer::pipeline::{Pipeline, PipelineConfig};
use shimmer_cli::annotate::model::{parse_save, Annotations};
use shimmer_cli::common::one_line;
use shimmer_cli::eval::manifest::parse_manifest;

/// The pipeline's TOML configuration (`shimmer detect --config`, read with `toml` as the
/// command reads it): validated as `detect` validates it, its decomposition planned as a run
/// plans it (for two small clip shapes), and printed back (`--print-config`) as TOML that
/// reads as the same configuration.
pub fn config(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else {
        return false;
    };
    let cfg: PipelineConfig = match toml::from_str(text) {
        Ok(c) => c,
        Err(e) => {
            assert!(!e.to_string().trim_end().is_empty());
            return false;
        }
    };
    if Pipeline::new(cfg.clone()).is_err() {
        return false;
    }
    for shape in [(6, 16, 16), (3, 12, 20)] {
        if let Some(kind) = cfg.decompose.kind_for(shape) {
            let _ = plan(&kind, shape);
        }
    }
    let printed = toml::to_string_pretty(&cfg).expect("a valid configuration prints");
    let again: PipelineConfig = toml::from_str(&printed).expect("the printed configuration reads back");
    // Compared as printed text: NaN ≠ NaN, but prints as `nan` both times.
    assert_eq!(toml::to_string_pretty(&again).unwrap(), printed);
    true
}

/// The `shimmer eval` manifest: cases, or a one-line bad-input error naming the manifest.
pub fn manifest(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else {
        return false;
    };
    match parse_manifest(Path::new("fuzz/m.toml"), text) {
        Ok(cases) => {
            assert!(!cases.is_empty());
            true
        }
        Err(e) => {
            let msg = one_line(&e);
            assert!(msg.contains("m.toml"), "{msg}");
            assert_eq!(shimmer_cli::common::exit_code(&e), 2, "bad input: {msg}");
            false
        }
    }
}

/// Frames of the sequence the annotation bodies are checked against.
const FRAMES: usize = 40;

/// The annotation server's save body: annotations whose ground-truth rows lie in the
/// sequence with finite, positive boxes, and that travel to JSON and back unchanged; or a
/// one-line reason (the 400 answer).
pub fn annotate_save(data: &[u8]) -> bool {
    match parse_save(data, FRAMES) {
        Ok(ann) => {
            for r in ann.gt_rows(FRAMES) {
                let b = r.bbox;
                assert!(r.frame < FRAMES, "{r:?}");
                assert!(
                    [b.left, b.top, b.width, b.height].iter().all(|v| v.is_finite()),
                    "{r:?}"
                );
                // Sizes are > 0 but may round to 0 at 1/1000 px in the file.
                assert!(b.width >= 0.0 && b.height >= 0.0, "{r:?}");
            }
            let back = Annotations::from_docs(ann.to_docs(), FRAMES).expect("its own docs validate");
            assert_eq!(back, ann);
            true
        }
        Err(e) => {
            // One line, and no control character at all: the page shows it as it is.
            assert!(!e.0.chars().any(char::is_control) && !e.0.is_empty(), "{:?}", e.0);
            false
        }
    }
}
