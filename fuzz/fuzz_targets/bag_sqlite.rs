//! libFuzzer target `bag_sqlite`: see `harness::bag_sqlite` (fuzz/harness.rs).
#![no_main]

#[path = "../harness.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::bag_sqlite(data));
