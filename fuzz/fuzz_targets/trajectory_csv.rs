//! libFuzzer target `trajectory_csv`: see `harness::trajectory_csv` (fuzz/harness.rs).
#![no_main]

#[path = "../harness.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::trajectory_csv(data));
