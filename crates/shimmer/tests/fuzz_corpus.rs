//! Every file of the fuzz corpora (`tests/fuzz_corpus/<target>/`: the seeds `fuzz/seeds.py`
//! writes, and the inputs the fuzzer found) through the checks the fuzz targets run
//! (`tests/fuzz_checks`): none may panic, the `ok-*` seeds must parse and the `bad-*` seeds
//! must not (any other name, as the fuzzer's `crash-*`, may do either). Runs on the stable
//! toolchain, without the fuzzer.

#[path = "fuzz_checks/mod.rs"]
mod checks;

use std::path::Path;

/// Runs `check` on every file of the target's corpus; returns how many files there were.
fn replay(target: &str, check: fn(&[u8]) -> bool) -> usize {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz_corpus")
        .join(target);
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let data = std::fs::read(&path).unwrap();
        let parsed = std::panic::catch_unwind(|| check(&data))
            .unwrap_or_else(|_| panic!("{target}: {name} panicked (see the message above)"));
        if name.starts_with("ok-") {
            assert!(parsed, "{target}: {name} is a valid seed but does not parse");
        }
        if name.starts_with("bad-") {
            assert!(!parsed, "{target}: {name} is malformed on purpose but parses");
        }
        n += 1;
    }
    n
}

#[test]
fn flo_corpus() {
    assert!(replay("flo", checks::flo) >= 9);
}

#[test]
fn mot_corpus() {
    assert!(replay("mot", checks::mot) >= 10);
}

#[test]
fn image_corpus() {
    assert!(replay("image", checks::image) >= 13);
}

#[test]
fn video_probe_corpus() {
    assert!(replay("video_probe", checks::video_probe) >= 11);
}
