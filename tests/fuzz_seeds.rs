//! Every seed and every kept crash input of the fuzz targets
//! (`fuzz/seeds/<target>/`) through the target's own function
//! (`fuzz/harness.rs`), without libFuzzer: a crash the fuzzer found and
//! that was fixed stays fixed in the normal test suite, and the seeds stay
//! inputs the code accepts without a panic. The fuzzing itself is
//! `scripts/fuzz.sh` (docs/reliability.md, section 4).

#[path = "../fuzz/harness.rs"]
mod harness;

use std::path::PathBuf;

fn seeds_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds")
}

#[test]
fn every_target_has_a_binary_and_seeds() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let mut bins: Vec<String> = std::fs::read_dir(root.join("fuzz_targets"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "rs"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    bins.sort();
    let mut names: Vec<String> = harness::TARGETS
        .iter()
        .map(|(n, _)| n.to_string())
        .collect();
    names.sort();
    assert_eq!(
        bins, names,
        "fuzz/fuzz_targets/*.rs against harness::TARGETS"
    );
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).unwrap();
    for name in &names {
        assert!(
            manifest.contains(&format!("name = \"{name}\"")),
            "fuzz/Cargo.toml has no [[bin]] {name}"
        );
        let n = std::fs::read_dir(seeds_dir().join(name)).map_or(0, |d| d.count());
        assert!(n > 0, "fuzz/seeds/{name} has no seed");
    }
}

#[test]
fn every_seed_and_kept_crash_input_runs_clean() {
    for (name, run) in harness::TARGETS {
        let mut files: Vec<PathBuf> = std::fs::read_dir(seeds_dir().join(name))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        files.sort();
        for file in &files {
            let data = std::fs::read(file).unwrap();
            let res = std::panic::catch_unwind(|| run(&data));
            assert!(res.is_ok(), "{name}: {} panicked", file.display());
        }
        println!("{name}: {} inputs", files.len());
    }
}
