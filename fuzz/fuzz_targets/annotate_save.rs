#![no_main]

#[path = "../../crates/shimmer-cli/tests/fuzz_checks/mod.rs"]
#[allow(dead_code)]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    checks::annotate_save(data);
});
