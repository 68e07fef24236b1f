//! Shared by the tests that start DDS (`ros_interop`, `node_e2e`): the
//! network-rule guard, the reference Python and the Cyclone DDS peer.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::Command;

/// Panics unless this process is in a network namespace whose only
/// interface is `lo` (the project's network rule for every DDS test).
pub fn require_loopback_only_netns(test: &str, script: &str) {
    let mut ifaces: Vec<String> = std::fs::read_dir("/sys/class/net")
        .expect("read /sys/class/net")
        .map(|e| {
            e.expect("dir entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    ifaces.sort();
    assert_eq!(
        ifaces,
        vec!["lo".to_string()],
        "{test} starts DDS and must run in a network namespace with only `lo` \
         (found {ifaces:?}); run it with {script}"
    );
}

/// The Python with cyclonedds (`E2E_STEER_PYTHON`); fails, never skips.
pub fn python() -> PathBuf {
    let p = std::env::var_os("E2E_STEER_PYTHON").expect(
        "E2E_STEER_PYTHON is not set: it must name a Python with cyclonedds (tools/requirements.txt), \
         e.g. E2E_STEER_PYTHON=.venv/bin/python",
    );
    let p = PathBuf::from(p);
    assert!(
        p.exists(),
        "E2E_STEER_PYTHON={} does not exist",
        p.display()
    );
    p
}

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `python tools/cyclone_peer.py ARGS...` with Cyclone confined to `lo`.
pub fn cyclone_peer<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Command {
    let mut cmd = Command::new(python());
    cmd.arg(repo().join("tools/cyclone_peer.py"))
        .args(args)
        .env(
            "CYCLONEDDS_URI",
            format!(
                "file://{}",
                repo().join("tools/cyclonedds-lo.xml").display()
            ),
        );
    cmd
}
