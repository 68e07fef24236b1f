//! Shared helpers of the core crate's integration tests.

pub mod pacmod_loop;

/// proptest's configuration with `cases` and the regressions file
/// `regressions` (relative to this package's directory, e.g.
/// "tests/pacmod_props.proptest-regressions"): proptest's default finds it
/// through `file!()`, which is relative to the workspace, not to the
/// package's directory where the tests run, and so reads none.
#[allow(dead_code)] // not every test binary has property tests
pub fn proptest_config(cases: u32, regressions: &'static str) -> proptest::test_runner::Config {
    proptest::test_runner::Config {
        cases,
        failure_persistence: Some(Box::new(
            proptest::test_runner::FileFailurePersistence::Direct(regressions),
        )),
        ..Default::default()
    }
}
