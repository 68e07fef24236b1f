//! Shared helpers for the reference-check tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The Python with the reference tools (onnxruntime, OpenCV). Fails the test
/// (never skips) when `E2E_STEER_PYTHON` is not set.
pub fn python() -> PathBuf {
    match std::env::var_os("E2E_STEER_PYTHON") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => panic!(
            "E2E_STEER_PYTHON is not set: this reference test needs the Python venv \
             (scripts/setup-venv.sh, then E2E_STEER_PYTHON=.venv/bin/python)"
        ),
    }
}

/// Runs `python tools/<script> args...` and returns stdout; panics with stderr on failure.
pub fn run_tool(script: &str, args: &[&str]) -> String {
    let out = Command::new(python())
        .arg(root().join("tools").join(script))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {script}: {e}"));
    assert!(
        out.status.success(),
        "{script} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf8")
}

pub fn write_f32(path: &Path, values: &[f32]) {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes).expect("write f32");
}

pub fn read_f32(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).expect("read f32");
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

pub fn sample_frames() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("tests/data/frames"))
        .expect("tests/data/frames")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "jpg" || x == "png"))
        .collect();
    v.sort();
    assert!(!v.is_empty(), "no sample frames");
    v
}

/// Largest |a - b| and its index.
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> (f32, usize) {
    assert_eq!(a.len(), b.len(), "length");
    let mut best = (0f32, 0usize);
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        let d = (x - y).abs();
        if d > best.0 || d.is_nan() {
            best = (d, i);
        }
    }
    best
}
