//! libFuzzer target `camera_raw`: see `harness::camera_raw` (fuzz/harness.rs).
#![no_main]

#[path = "../harness.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::camera_raw(data));
