//! libFuzzer target `params_yaml`: see `harness::params_yaml` (fuzz/harness.rs).
#![no_main]

#[path = "../harness.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::params_yaml(data));
