//! tract against onnxruntime on the same graph files, one thread each,
//! measured side by side in one run: inference p50 of both runtimes in
//! interleaved blocks, their ratio, and with `--profile` the time per node
//! (tract: each node of the optimised plan as the node builds it, timed
//! around its eval; onnxruntime: its own profiler, `tools/ort_bench.py`).
//!
//! Run: `E2E_STEER_PYTHON=.venv/bin/python cargo bench --bench model_profile
//! [-- [--profile] [--denormal-as-zero] [--tract-only] [--no-rewrites]
//! [--before-after] [FILE.onnx ...]]`. `--no-rewrites` loads without the
//! node's load-time rewrites (tract's optimiser alone: the "before" of
//! `docs/performance.md`); `--before-after` times both plans in the same
//! interleaved blocks. Without files: every
//! `models/contract/*.onnx`, plus the six reference exports when
//! `E2E_STEER_REFERENCE_MODELS` names the folder that holds them
//! (`models/README.md`). `PROFILE_ITERS` (default 200) runs per block,
//! `PROFILE_BLOCKS` (default 3) blocks per runtime. The input is the
//! pre-processed `tests/data/frames/left_curve.jpg`. Prints one JSON object
//! per line; times in ms (per node: us).

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use e2e_steer::model::{
    clear_upper_state, onnx_model_for_path, optimise, typed_model_for_path, ModelParams,
};
use e2e_steer::preprocess::{PreprocessParams, Preprocessor};
use tract_onnx::prelude::*;

const REFERENCE: [&str; 6] = [
    "mae-s2.onnx",
    "classifier-512.onnx",
    "mdn-5-s1.onnx",
    "ebm-512-s1.onnx",
    "ebm-normal-1-s1.onnx",
    "ebm-spatial-0-s2.onnx",
];

fn env_usize(key: &str, default: usize) -> usize {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

struct Ort {
    child: std::process::Child,
    out: BufReader<std::process::ChildStdout>,
}

#[derive(serde::Deserialize)]
struct OrtReply {
    wall_us: Vec<f64>,
    ops: Vec<(String, String, f64)>,
}

impl Ort {
    fn start(root: &Path) -> Self {
        let python = std::env::var_os("E2E_STEER_PYTHON")
            .filter(|p| !p.is_empty())
            .expect("E2E_STEER_PYTHON: the venv python with onnxruntime (scripts/setup-venv.sh)");
        let mut child = Command::new(python)
            .arg(root.join("tools/ort_bench.py"))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("tools/ort_bench.py");
        let out = BufReader::new(child.stdout.take().expect("stdout"));
        Self { child, out }
    }

    fn run(
        &mut self,
        model: &Path,
        input: &Path,
        iters: usize,
        profile: bool,
        daz: bool,
    ) -> OrtReply {
        let req = serde_json::json!({
            "model": model, "input": input, "iters": iters,
            "profile": profile, "denormal_as_zero": daz,
        });
        let stdin = self.child.stdin.as_mut().expect("stdin");
        writeln!(stdin, "{req}").expect("request");
        stdin.flush().expect("flush");
        let mut line = String::new();
        self.out.read_line(&mut line).expect("reply");
        serde_json::from_str(&line).unwrap_or_else(|e| panic!("ort_bench.py: {e}: {line}"))
    }
}

/// The optimised plan as the node builds it, and whether it is optimised.
/// `rewrites: false`: without the load-time rewrites (tract's optimiser
/// alone, as the node loaded models before them).
fn plan(path: &Path, rewrites: bool) -> (Arc<TypedRunnableModel>, bool) {
    let (typed, optimised) = if rewrites {
        let params = ModelParams {
            path: path.to_owned(),
            ..ModelParams::default()
        };
        typed_model_for_path(&params).expect("model")
    } else {
        let shape = [1, 3, 68, 264];
        let typed = onnx_model_for_path(path, &shape, false)
            .and_then(|m| m.with_input_fact(0, f32::fact(shape).into()))
            .and_then(|m| m.into_typed())
            .expect("model");
        optimise(typed, true, path)
    };
    (typed.into_runnable().expect("plan"), optimised)
}

/// Wall times of `iters` runs, in us. Each run is followed, inside the
/// timing, by the `vzeroupper` the node does after each inference
/// (`model::clear_upper_state`), unless `PROFILE_DIRTY_UPPER=1`.
fn time_tract(state: &mut TypedSimpleState, x: &Tensor, iters: usize) -> Vec<f64> {
    let clear = std::env::var("PROFILE_DIRTY_UPPER").map_or(true, |v| v != "1");
    let mut run = || {
        state.run(tvec![x.clone().into_tvalue()]).expect("run");
        if clear {
            clear_upper_state();
        }
    };
    for _ in 0..10 {
        run();
    }
    (0..iters)
        .map(|_| {
            let t = Instant::now();
            run();
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect()
}

/// Median time per node over `iters` runs, in plan order: (name, op and
/// tract's description of it, e.g. the matmul kernel, us).
fn profile_tract(
    state: &mut TypedSimpleState,
    x: &Tensor,
    iters: usize,
) -> Vec<(String, String, f64)> {
    let mut per: BTreeMap<usize, (String, String, Vec<f64>)> = BTreeMap::new();
    let mut order: Vec<usize> = Vec::new();
    for i in 0..iters + 10 {
        state
            .run_plan_with_eval(
                tvec![x.clone().into_tvalue()],
                |ctx, op_state, node, input| {
                    let t = Instant::now();
                    let r = tract_onnx::tract_core::plan::eval(ctx, op_state, node, input);
                    let us = t.elapsed().as_secs_f64() * 1e6;
                    if i >= 10 {
                        let e = per.entry(node.id).or_insert_with(|| {
                            order.push(node.id);
                            let info = node.op().info().unwrap_or_default().join("; ");
                            let op = format!("{} {info}", node.op().name());
                            (node.name.clone(), op.trim().to_string(), Vec::new())
                        });
                        e.2.push(us);
                    }
                    r
                },
            )
            .expect("run");
    }
    order
        .into_iter()
        .filter_map(|id| per.remove(&id))
        .map(|(n, op, mut t)| (n, op, median(&mut t)))
        .collect()
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let profile = args.iter().any(|a| a == "--profile");
    let daz = args.iter().any(|a| a == "--denormal-as-zero");
    let with_ort = !args.iter().any(|a| a == "--tract-only");
    let rewrites = !args.iter().any(|a| a == "--no-rewrites");
    let before_after = args.iter().any(|a| a == "--before-after");
    let mut files: Vec<PathBuf> = args
        .iter()
        .filter(|a| !a.starts_with("--"))
        .map(PathBuf::from)
        .collect();
    if files.is_empty() {
        let mut bundled: Vec<PathBuf> = std::fs::read_dir(root.join("models/contract"))
            .expect("models")
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "onnx"))
            .collect();
        bundled.sort();
        files = bundled;
        if let Some(dir) = std::env::var_os("E2E_STEER_REFERENCE_MODELS") {
            files.extend(REFERENCE.iter().map(|f| Path::new(&dir).join(f)));
        }
    }
    let iters = env_usize("PROFILE_ITERS", 200);
    let blocks = env_usize("PROFILE_BLOCKS", 3);

    let jpeg = std::fs::read(root.join("tests/data/frames/left_curve.jpg")).expect("frame");
    let mut pre = Preprocessor::new(&PreprocessParams::default()).expect("preprocessor");
    let values = pre.process_jpeg(&jpeg).expect("decode").to_vec();
    let x = Tensor::from_shape(&[1, 3, 68, 264], &values).expect("tensor");
    let dir = tempfile::tempdir().expect("tempdir");
    let input = dir.path().join("x.f32");
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(&input, bytes).expect("input file");

    let mut ort = with_ort.then(|| Ort::start(&root));
    for file in &files {
        let name = file
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .to_string();
        // The plans to time: without and with the rewrites, or one of them.
        let variants: Vec<bool> = if before_after {
            vec![false, true]
        } else {
            vec![rewrites]
        };
        let mut runs: Vec<(bool, bool, f64, TypedSimpleState, Vec<f64>)> = variants
            .iter()
            .map(|&rw| {
                let t = Instant::now();
                let (plan, optimised) = plan(file, rw);
                let load_ms = t.elapsed().as_secs_f64() * 1e3;
                let state = TypedSimpleState::new(&plan).expect("state");
                (rw, optimised, load_ms, state, Vec::new())
            })
            .collect();
        let mut ort_us = Vec::new();
        for _ in 0..blocks {
            for (_, _, _, state, us) in runs.iter_mut() {
                us.extend(time_tract(state, &x, iters));
            }
            if let Some(ort) = ort.as_mut() {
                ort_us.extend(ort.run(file, &input, iters, false, daz).wall_us);
            }
        }
        let o = if with_ort {
            median(&mut ort_us) / 1e3
        } else {
            f64::NAN
        };
        for (rw, optimised, load_ms, _, us) in runs.iter_mut() {
            let t = median(us) / 1e3;
            println!(
                "{}",
                serde_json::json!({
                    "bench": "tract_vs_onnxruntime", "model": name, "optimised": optimised,
                    "load_time_rewrites": rw, "load_ms": load_ms,
                    "runs_each": us.len(), "blocks": blocks,
                    "ort_denormal_as_zero": daz,
                    "tract_p50_ms": t, "ort_p50_ms": o, "ratio_tract_over_ort": t / o,
                })
            );
        }
        if !profile {
            continue;
        }
        for (rw, _, _, state, _) in runs.iter_mut() {
            let nodes = profile_tract(state, &x, iters);
            let total: f64 = nodes.iter().map(|n| n.2).sum();
            for (n, op, us) in nodes.iter().filter(|n| n.2 >= 1.0) {
                println!(
                    "{}",
                    serde_json::json!({"bench": "tract_node", "model": name,
                        "load_time_rewrites": rw, "node": n, "op": op, "us": us})
                );
            }
            println!(
                "{}",
                serde_json::json!({"bench": "tract_nodes_total", "model": name,
                    "load_time_rewrites": rw, "us": total})
            );
        }
        let Some(ort) = ort.as_mut() else {
            continue;
        };
        let reply = ort.run(file, &input, iters, true, daz);
        let total: f64 = reply.ops.iter().map(|o| o.2).sum();
        for (n, op, us) in reply.ops.iter().filter(|o| o.2 >= 1.0) {
            println!(
                "{}",
                serde_json::json!({"bench": "ort_node", "model": name, "node": n, "op": op, "us": us})
            );
        }
        println!(
            "{}",
            serde_json::json!({"bench": "ort_nodes_total", "model": name, "us": total})
        );
    }
}
