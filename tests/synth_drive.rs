//! `e2e-steer synth drive` -> `tools/write_bag.py` (the PyPI `rosbags`
//! package) -> `e2e-steer dataset export` -> `tools/train/e2e_dataset.py
//! check`: the synthetic training recordings take the path a user's own
//! drives take, and what they hold is what the training needs:
//! - both directions of a road, each describing itself (track, style,
//!   direction, split, three camera streams);
//! - the recovery cameras' labels steer back towards the line: displaced
//!   left, the label is right of the expert's wheel at the same instant;
//! - the same arguments give the same recording, byte for byte.

mod bag_common;

use bag_common::{python, root};
use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

fn run(cmd: &mut Command) -> String {
    let res = cmd.output().unwrap();
    assert!(
        res.status.success(),
        "{cmd:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&res.stdout),
        String::from_utf8_lossy(&res.stderr)
    );
    String::from_utf8_lossy(&res.stdout).into_owned()
}

fn synth_drive(out: &Path, direction: &str) {
    run(Command::new(env!("CARGO_BIN_EXE_e2e-steer")).args([
        "synth",
        "drive",
        "--out",
        out.to_str().unwrap(),
        "--seed",
        "5",
        "--length-m",
        "60",
        "--rate-hz",
        "5",
        "--side-roads",
        "0",
        "--split",
        "train",
        "--direction",
        direction,
    ]));
}

#[test]
fn synthetic_drives_become_a_training_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let frames = tmp.path().join("frames");
    synth_drive(&frames, "both");
    let names = ["gravel-0005-forward", "gravel-0005-reverse"];
    let mut bags = Vec::new();
    for n in names {
        let bag = tmp.path().join("bags").join(n);
        std::fs::create_dir_all(bag.parent().unwrap()).unwrap();
        run(Command::new(python())
            .arg(root().join("tools/write_bag.py"))
            .arg(frames.join(n).join("bag.json"))
            .arg(&bag));
        bags.push(bag);
    }

    // determinism: the forward drive again, into another folder
    let again = tmp.path().join("again");
    synth_drive(&again, "forward");
    let a = std::fs::read(frames.join(names[0]).join("bag.json")).unwrap();
    let b = std::fs::read(again.join(names[0]).join("bag.json")).unwrap();
    assert!(a == b, "bag.json differs between two runs");
    for cam in ["front", "left", "right"] {
        let f = format!("frames/{cam}/000010.jpg");
        let x = std::fs::read(frames.join(names[0]).join(&f)).unwrap();
        let y = std::fs::read(again.join(names[0]).join(&f)).unwrap();
        assert!(x == y, "{f} differs between two runs");
    }

    let ds = tmp.path().join("ds");
    let mut export = Command::new(env!("CARGO_BIN_EXE_e2e-steer"));
    export
        .args(["dataset", "export"])
        .args(&bags)
        .arg("--out")
        .arg(&ds);
    run(&mut export);
    run(Command::new(python())
        .arg(root().join("tools/train/e2e_dataset.py"))
        .arg("check")
        .arg(&ds));

    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(ds.join("meta.json")).unwrap()).unwrap();
    let recs = meta["recordings"].as_array().unwrap();
    assert_eq!(recs.len(), 2, "{meta}");
    for (r, dir) in recs.iter().zip(["forward", "reverse"]) {
        assert_eq!(r["track_id"], "gravel-0005", "{r}");
        assert_eq!(r["style"], "gravel");
        assert_eq!(r["direction"], dir);
        assert_eq!(r["split"], "train");
        assert_eq!(r["cameras"], 3);
    }

    // per recording and stamp: the front label and the recovery labels
    let mut rd = csv::Reader::from_path(ds.join("index.csv")).unwrap();
    let h = rd.headers().unwrap().clone();
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let (c_rec, c_stamp, c_steer, c_off) = (
        col("recording"),
        col("stamp_ns"),
        col("steering_rad"),
        col("recovery_offset_m"),
    );
    let mut front: HashMap<(String, u64), f64> = HashMap::new();
    let mut shifted: Vec<(String, u64, f64, f64)> = Vec::new();
    for r in rd.records() {
        let r = r.unwrap();
        let key = (r[c_rec].to_string(), r[c_stamp].parse::<u64>().unwrap());
        let steer: f64 = r[c_steer].parse().unwrap();
        match r[c_off].parse::<f64>() {
            Ok(off) if off != 0.0 => shifted.push((key.0, key.1, off, steer)),
            _ => {
                front.insert(key, steer);
            }
        }
    }
    assert!(front.len() > 40, "{} front samples", front.len());
    let (mut left, mut right) = (Vec::new(), Vec::new());
    for (rec, stamp, off, steer) in &shifted {
        let Some(f) = front.get(&(rec.clone(), *stamp)) else {
            continue;
        };
        if *off > 0.0 {
            left.push(steer - f);
        } else {
            right.push(steer - f);
        }
    }
    assert!(left.len() > 40 && right.len() > 40);
    // displaced left (and turned left): steer right of the expert, always
    assert!(left.iter().all(|d| *d < -0.05), "{left:?}");
    assert!(right.iter().all(|d| *d > 0.05), "{right:?}");
}

#[test]
fn bad_arguments_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    for (args, needle) in [
        (vec!["--rate-hz", "0"], "--rate-hz"),
        (vec!["--recovery-offset-m", "5"], "--recovery-offset-m"),
        (vec!["--length-m", "5"], "road"),
    ] {
        let res = Command::new(env!("CARGO_BIN_EXE_e2e-steer"))
            .args(["synth", "drive", "--out"])
            .arg(tmp.path())
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&res.stderr);
        assert!(!res.status.success(), "{args:?} succeeded");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}
