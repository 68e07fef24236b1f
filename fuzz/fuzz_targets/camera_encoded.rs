//! libFuzzer target `camera_encoded`: see `harness::camera_encoded` (fuzz/harness.rs).
#![no_main]

#[path = "../harness.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::camera_encoded(data));
