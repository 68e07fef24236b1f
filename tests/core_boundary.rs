//! The dependency rule, held by the build (docs/architecture.md): the core
//! crate does no I/O, so nothing that does I/O for it may be in its
//! dependency tree, not even indirectly. This asks cargo itself.

use std::process::Command;

/// Crates the core must never depend on, directly or not.
const FORBIDDEN: [&str; 7] = [
    "tokio",
    "socketcan",
    "ros2-client",
    "rustdds",
    "rusqlite",
    "plotters",
    "indicatif",
];

fn tree(package: &str) -> Vec<String> {
    let out = Command::new(env!("CARGO"))
        .args([
            "tree",
            "--offline",
            "--locked",
            "-p",
            package,
            "-e",
            "normal",
            "--prefix",
            "none",
            "--format",
            "{p}",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
        .collect()
}

#[test]
fn the_core_crate_depends_on_no_io_crate() {
    let core = tree("e2e-steer-core");
    assert!(core.iter().any(|c| c == "tract-onnx"), "{core:?}");
    let leaks: Vec<&str> = FORBIDDEN
        .into_iter()
        .filter(|f| core.iter().any(|c| c == f))
        .collect();
    assert!(leaks.is_empty(), "the core depends on {leaks:?}");
}

/// The check can fail: the adapter crate has every one of them.
#[test]
fn the_adapter_crate_has_them() {
    let main = tree("e2e-steer");
    for f in FORBIDDEN {
        assert!(main.iter().any(|c| c == f), "{f} not in the adapter's tree");
    }
}
