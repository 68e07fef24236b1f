//! p50 / p99 latency of JPEG 1920x1208 -> angle, one thread, per model file
//! and per JPEG decoder (the targets: p50 <= 5 ms, p99 <= 8 ms).
//! Run: `cargo bench --bench latency` (env LATENCY_ITERS, default 300).
//! The crop decoder also runs on the frames rewritten losslessly with a
//! restart marker per MCU row, with `jpeg_threads` 1 and 2
//! (`turbojpeg_crop+rst`, `turbojpeg_crop+rst+2t`). With LATENCY_SLEEP_MS=N
//! every iteration first sleeps N ms, as the node's inference thread does
//! between camera frames (the idle penalty, docs/performance.md).
//! Prints one JSON object per line: wall-time p50/p99 and process-CPU-time
//! p50/p99 (`cpu_*`, insensitive to other processes on a shared machine).
//! With `E2E_STEER_REFERENCE_MODELS=DIR` the six reference exports
//! (`launch-configs/reference/*.yaml`) run too.

mod common;

use std::path::PathBuf;
use std::time::Instant;

use e2e_steer::camera::restart::with_restart_rows;
use e2e_steer::camera::JpegDecoderKind;
use e2e_steer::model::SteeringModel;
use e2e_steer::preprocess::{PreprocessParams, Preprocessor};

fn pct(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i]
}

/// Process CPU time in microseconds (all threads of the process): what a
/// stage costs, insensitive to other processes sharing the cores.
fn cpu_us() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 * 1e6 + ts.tv_nsec as f64 / 1e3
}

/// `us`: wall time, `cpu`: process CPU time, both microseconds.
fn summary(label: &str, what: &str, mut us: Vec<f64>, mut cpu: Vec<f64>) {
    us.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    println!(
        "{}",
        serde_json::json!({
            "bench": what, "name": label, "n": us.len(),
            "p50_ms": pct(&us, 0.5) / 1e3, "p99_ms": pct(&us, 0.99) / 1e3,
            "mean_ms": us.iter().sum::<f64>() / us.len() as f64 / 1e3,
            "cpu_p50_ms": pct(&cpu, 0.5) / 1e3, "cpu_p99_ms": pct(&cpu, 0.99) / 1e3,
        })
    );
}

fn main() {
    // `cargo bench` passes `--bench`; ignore arguments.
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let iters: usize = std::env::var("LATENCY_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(300);
    let sleep = std::time::Duration::from_millis(
        std::env::var("LATENCY_SLEEP_MS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(0),
    );
    let pause = || {
        if !sleep.is_zero() {
            std::thread::sleep(sleep);
        }
    };
    let frames: Vec<Vec<u8>> = ["left_curve", "right_curve", "shadows", "straight"]
        .iter()
        .map(|n| std::fs::read(root.join(format!("tests/data/frames/{n}.jpg"))).expect("frame"))
        .collect();
    let rst_frames: Vec<Vec<u8>> = frames
        .iter()
        .map(|f| with_restart_rows(f, 1).expect("restart markers"))
        .collect();

    let mut cases: Vec<(String, JpegDecoderKind, usize, &[Vec<u8>])> = JpegDecoderKind::ALL
        .iter()
        .map(|k| (k.name().to_string(), *k, 1, frames.as_slice()))
        .collect();
    for threads in [1, 2] {
        let suffix = if threads == 1 { "" } else { "+2t" };
        cases.push((
            format!("turbojpeg_crop+rst{suffix}"),
            JpegDecoderKind::TurbojpegCrop,
            threads,
            rst_frames.as_slice(),
        ));
    }
    for (label, kind, jpeg_threads, frames) in cases {
        let params = PreprocessParams {
            jpeg_decoder: kind,
            jpeg_threads,
            ..PreprocessParams::default()
        };
        let mut pre = Preprocessor::new(&params).expect("preprocessor");
        let (mut us, mut cpu) = (Vec::with_capacity(iters), Vec::with_capacity(iters));
        for i in 0..iters + 10 {
            pause();
            let (c, t) = (cpu_us(), Instant::now());
            pre.process_jpeg(&frames[i % frames.len()]).expect("decode");
            if i >= 10 {
                us.push(t.elapsed().as_secs_f64() * 1e6);
                cpu.push(cpu_us() - c);
            }
        }
        summary(&label, "jpeg_to_tensor", us, cpu);
    }

    let names = common::infer_configs(&root)
        .into_iter()
        .map(|(n, _)| n)
        .chain(common::reference_configs(&root));
    for name in names {
        let params = common::model_params(&root, &name);
        let mut pre = Preprocessor::new(&params.preprocess).expect("preprocessor");
        let mut model = SteeringModel::load(&params.model).expect("model");
        let (mut total, mut infer) = (Vec::with_capacity(iters), Vec::with_capacity(iters));
        let (mut cpu_total, mut cpu_infer) = (Vec::with_capacity(iters), Vec::with_capacity(iters));
        for i in 0..iters + 10 {
            pause();
            let (c0, t0) = (cpu_us(), Instant::now());
            let tensor = pre.process_jpeg(&frames[i % frames.len()]).expect("decode");
            let (c1, t1) = (cpu_us(), Instant::now());
            model.infer(tensor).expect("infer");
            let (c2, t2) = (cpu_us(), Instant::now());
            if i >= 10 {
                total.push((t2 - t0).as_secs_f64() * 1e6);
                infer.push((t2 - t1).as_secs_f64() * 1e6);
                cpu_total.push(c2 - c0);
                cpu_infer.push(c2 - c1);
            }
        }
        summary(&name, "inference", infer, cpu_infer);
        summary(&name, "jpeg_to_angle", total, cpu_total);
    }
}
