//! libFuzzer target `bag_metadata`: see `harness::bag_metadata` (fuzz/harness.rs).
#![no_main]

#[path = "../harness.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::bag_metadata(data));
