//! Writes rosbag2 recordings for the tests with `tools/write_bag.py` (the
//! PyPI `rosbags` package, an independent writer) from a spec built by the
//! test, and reads back its report of what it wrote. The spec format is in
//! the script's docstring. Needs `E2E_STEER_PYTHON` (a Python with the
//! venv's packages: scripts/setup-venv.sh).
#![allow(dead_code)]

use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The Python with `rosbags` (and numpy, OpenCV, cantools). Fails the test
/// (never skips) when `E2E_STEER_PYTHON` is not set.
pub fn python() -> PathBuf {
    match std::env::var_os("E2E_STEER_PYTHON") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => panic!(
            "E2E_STEER_PYTHON is not set: this test writes its bags with the PyPI `rosbags` package \
             (scripts/setup-venv.sh, then E2E_STEER_PYTHON=.venv/bin/python)"
        ),
    }
}

/// What `write_bag.py --report` says it wrote.
#[derive(Debug, Deserialize)]
pub struct Report {
    /// Every message in write order.
    pub messages: Vec<ReportMessage>,
    /// Per bag ("." when the spec has no `bags`).
    pub bags: BTreeMap<String, ReportBag>,
}

#[derive(Debug, Deserialize)]
pub struct ReportMessage {
    pub topic: String,
    #[serde(rename = "type")]
    pub ros_type: String,
    pub log_ns: u64,
    /// The serialized CDR bytes, hex.
    pub cdr: String,
}

#[derive(Debug, Deserialize)]
pub struct ReportBag {
    pub storage: String,
    /// The MCAP chunk compression ("" when none).
    pub compression: String,
    pub files: Vec<String>,
    /// Per file, the indices into `messages` written into it, in order.
    pub file_messages: Vec<Vec<usize>>,
}

/// Writes `spec` next to `out` (as `<out>.spec.json`, so file paths in it
/// are relative to `out`'s folder), runs `tools/write_bag.py SPEC OUT
/// --report`, and returns the report.
pub fn write_bag(spec: &serde_json::Value, out: &Path) -> Report {
    let name = out.file_name().and_then(|n| n.to_str()).expect("bag name");
    let spec_path = out.with_file_name(format!("{name}.spec.json"));
    let report_path = out.with_file_name(format!("{name}.report.json"));
    std::fs::write(&spec_path, spec.to_string()).expect("write the spec");
    let script = root().join("tools/write_bag.py");
    let res = Command::new(python())
        .arg(&script)
        .arg(&spec_path)
        .arg(out)
        .arg("--report")
        .arg(&report_path)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {:?} {script:?}: {e}", python()));
    assert!(
        res.status.success(),
        "write_bag.py {} failed ({}):\n{}",
        spec_path.display(),
        res.status,
        String::from_utf8_lossy(&res.stderr)
    );
    let text = std::fs::read_to_string(&report_path).expect("read the report");
    serde_json::from_str(&text).expect("parse the report")
}

/// A small deterministic generator (SplitMix64) for the test recordings.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `lo..hi` (integers; the tiny modulo bias does not matter here).
    pub fn range(&mut self, lo: u64, hi: u64) -> u64 {
        assert!(lo < hi);
        lo + self.next_u64() % (hi - lo)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next_u64() as u8).collect()
    }
}

/// Lower-case hex of `bytes`, as the spec's `hex` payloads take it.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The bytes of a hex string (the report's `cdr`).
pub fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex"))
        .collect()
}
