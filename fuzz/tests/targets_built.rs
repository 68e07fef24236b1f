//! Every fuzz target of `fuzz/Cargo.toml` is built as a binary beside this
//! test (cargo builds a package's binaries for its integration tests).
//!
//! This test also serves the build: `scripts/fuzz.sh --ci` builds the fuzz
//! package together with `e2e-steer` and `e2e-steer-core` and with this
//! test target, which makes cargo resolve the dependencies' features with
//! the dev-dependencies, exactly as `cargo test` does, so the copy of the
//! `cargo test` build it starts from stays fresh (built for the fuzz
//! package alone, `regex-syntax` and `regex-automata` get other features
//! and half the tree is compiled again). It references nothing of the
//! instrumented libraries, so it links without libFuzzer.

#[test]
fn every_target_binary_exists() {
    let bins = [
        env!("CARGO_BIN_EXE_cdr_msgs"),
        env!("CARGO_BIN_EXE_camera_encoded"),
        env!("CARGO_BIN_EXE_camera_raw"),
        env!("CARGO_BIN_EXE_candump"),
        env!("CARGO_BIN_EXE_pacmod"),
        env!("CARGO_BIN_EXE_bag_mcap"),
        env!("CARGO_BIN_EXE_bag_sqlite"),
        env!("CARGO_BIN_EXE_bag_metadata"),
        env!("CARGO_BIN_EXE_params_yaml"),
        env!("CARGO_BIN_EXE_trajectory_csv"),
    ];
    for b in bins {
        assert!(std::path::Path::new(b).is_file(), "{b} was not built");
    }
}
