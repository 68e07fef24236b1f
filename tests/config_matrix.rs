//! Issue 17, item 2, the config row: every key of the parameters file
//! (the complete file `e2e-steer params defaults` prints) given a value of
//! the wrong type, every section given an unknown key, and every numeric
//! key given -1 and 1e12: each rejection must name the key (its dotted
//! path) and the file must not load. `Params::from_file` is what `run`,
//! `replay` and `params check` call before anything else starts (that
//! `run` then exits without starting DDS is checked over DDS in
//! `node_e2e.rs`, with a missing token file); `params check` is run on a
//! sample here to show the CLI says the same. Prints a summary, including
//! the numeric keys that accept both -1 and 1e12 (not asserted: some are
//! legitimately unbounded or signed, e.g. `io.cpu_dma_latency_us: -1`).

use serde_yaml_ng::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn defaults() -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_e2e-steer"))
        .args(["params", "defaults"])
        .output()
        .expect("run e2e-steer params defaults");
    assert!(out.status.success(), "params defaults failed");
    let mut doc: Value =
        serde_yaml_ng::from_slice(&out.stdout).expect("params defaults prints YAML");
    // the defaults leave the model unnamed; name one so that the rest
    // validates (the file is not opened by Params::from_file)
    let p = &mut doc["e2e_steer"]["ros__parameters"];
    p["model"]["path"] = Value::String(
        repo()
            .join("models/contract/ebm.onnx")
            .display()
            .to_string(),
    );
    p["model"]["output"] = Value::String("steering".into());
    doc
}

/// (dotted key, value) of every leaf under `ros__parameters`.
fn leaves(v: &Value, prefix: &str, out: &mut Vec<(String, Value)>) {
    match v {
        Value::Mapping(m) => {
            for (k, child) in m {
                let k = k.as_str().expect("string keys");
                let key = if prefix.is_empty() {
                    k.to_string()
                } else {
                    format!("{prefix}.{k}")
                };
                leaves(child, &key, out);
            }
        }
        _ => out.push((prefix.to_string(), v.clone())),
    }
}

fn set(doc: &mut Value, key: &str, value: Value) {
    let mut v = &mut doc["e2e_steer"]["ros__parameters"];
    for k in key.split('.') {
        v = &mut v[k];
    }
    *v = value;
}

fn load(dir: &Path, name: &str, doc: &Value) -> Result<(), String> {
    let path = dir.join(format!("{name}.yaml"));
    std::fs::write(&path, serde_yaml_ng::to_string(doc).expect("YAML")).expect("write");
    e2e_steer::config::Params::from_file(&path)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

#[test]
fn every_invalid_key_or_value_is_refused_naming_the_key() {
    let dir = tempfile::tempdir().expect("tempdir");
    let base = defaults();
    load(dir.path(), "base", &base).expect("the defaults (with a model) load");
    let mut keys = Vec::new();
    leaves(&base["e2e_steer"]["ros__parameters"], "", &mut keys);
    assert!(keys.len() > 80, "only {} keys", keys.len());

    let mut failures = Vec::new();
    let mut tried = 0;
    let mut named = 0;
    // 1. a value of the wrong type
    for (i, (key, v)) in keys.iter().enumerate() {
        let wrong = match v {
            Value::Number(_) | Value::Bool(_) => Value::String("not-a-value".into()),
            _ => Value::Sequence(vec![Value::Number(1.into())]),
        };
        let mut doc = base.clone();
        set(&mut doc, key, wrong);
        tried += 1;
        match load(dir.path(), &format!("type{i}"), &doc) {
            Ok(()) => failures.push(format!("{key}: a wrong-type value loaded")),
            Err(e) if !e.contains(key.as_str()) => failures.push(format!(
                "{key}: wrong type, the error does not name it: {e}"
            )),
            Err(_) => named += 1,
        }
    }
    // 2. an unknown key in each section (and at the top)
    let sections: Vec<String> = {
        let mut s: Vec<String> = keys
            .iter()
            .filter_map(|(k, _)| k.rsplit_once('.').map(|(p, _)| p.to_string()))
            .collect();
        s.sort();
        s.dedup();
        s.push(String::new());
        s
    };
    for (i, section) in sections.iter().enumerate() {
        let key = if section.is_empty() {
            "no_such_key".to_string()
        } else {
            format!("{section}.no_such_key")
        };
        let mut doc = base.clone();
        set(&mut doc, &key, Value::Number(1.into()));
        tried += 1;
        match load(dir.path(), &format!("unknown{i}"), &doc) {
            Ok(()) => failures.push(format!("{key}: an unknown key loaded")),
            Err(e) if !e.contains("no_such_key") => failures.push(format!(
                "{key}: unknown key, the error does not name it: {e}"
            )),
            Err(_) => named += 1,
        }
    }
    // 3. out-of-range numbers: if refused, the error names the key
    let mut unbounded = Vec::new();
    let mut huge_ok = Vec::new();
    let mut refused_range = 0;
    for (i, (key, v)) in keys.iter().enumerate() {
        if !matches!(v, Value::Number(_)) {
            continue;
        }
        let mut accepted = 0;
        for (j, bad) in [Value::Number((-1).into()), Value::Number(1e12.into())]
            .into_iter()
            .enumerate()
        {
            let mut doc = base.clone();
            set(&mut doc, key, bad);
            tried += 1;
            match load(dir.path(), &format!("range{i}_{j}"), &doc) {
                Ok(()) => {
                    accepted += 1;
                    if j == 1 {
                        huge_ok.push(key.clone());
                    }
                }
                Err(e) if !e.contains(key.as_str()) => failures.push(format!(
                    "{key}: out of range, the error does not name it: {e}"
                )),
                Err(_) => {
                    refused_range += 1;
                    named += 1;
                }
            }
        }
        if accepted == 2 {
            unbounded.push(key.clone());
        }
    }
    // the CLI says the same (a sample)
    let mut doc = base.clone();
    set(
        &mut doc,
        "control.gate.max_angle_rad",
        Value::String("x".into()),
    );
    let bad = dir.path().join("cli.yaml");
    std::fs::write(&bad, serde_yaml_ng::to_string(&doc).expect("YAML")).expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_e2e-steer"))
        .args(["params", "check"])
        .arg(&bad)
        .output()
        .expect("params check");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "params check accepted {doc:?}");
    assert!(err.contains("control.gate.max_angle_rad"), "{err}");

    println!(
        "config matrix: {} keys, {} sections, {tried} invalid files: {named} refused naming the key, \
         {} failures; out of range: {refused_range} refused, {} numeric keys accept both -1 and 1e12: {}; \
         1e12 accepted by: {}",
        keys.len(),
        sections.len(),
        failures.len(),
        unbounded.len(),
        unbounded.join(", "),
        huge_ok.join(", ")
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
