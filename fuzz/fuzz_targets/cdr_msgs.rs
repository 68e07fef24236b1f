//! libFuzzer target `cdr_msgs`: see `harness::cdr_msgs` (fuzz/harness.rs).
#![no_main]

#[path = "../harness.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::cdr_msgs(data));
