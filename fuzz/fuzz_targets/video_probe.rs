#![no_main]

#[path = "../../crates/shimmer/tests/fuzz_checks/mod.rs"]
#[allow(dead_code)]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::video_probe(data);
});
