//! Criterion benches of the frame path: JPEG 1920x1208 -> tensor for each
//! decoder option, inference per model file, and JPEG -> angle per model.
//! Run: `cargo bench --bench frame_path` (single-threaded: tract runs on the
//! calling thread). p50/p99 latencies: `cargo bench --bench latency`.

mod common;

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion};
use e2e_steer::camera::JpegDecoderKind;
use e2e_steer::config::Params;
use e2e_steer::model::SteeringModel;
use e2e_steer::preprocess::{PreprocessParams, Preprocessor};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn frame() -> Vec<u8> {
    std::fs::read(root().join("tests/data/frames/left_curve.jpg")).expect("sample frame")
}

fn configs() -> Vec<(String, Params)> {
    common::infer_configs(&root())
        .into_iter()
        .map(|(name, f)| (name, Params::from_file(&f).expect("params")))
        .collect()
}

fn jpeg_to_tensor(c: &mut Criterion) {
    let jpeg = frame();
    let mut g = c.benchmark_group("jpeg_to_tensor");
    for kind in JpegDecoderKind::ALL {
        let params = PreprocessParams {
            jpeg_decoder: kind,
            ..PreprocessParams::default()
        };
        let mut pre = Preprocessor::new(&params).expect("preprocessor");
        g.bench_function(kind.name(), |b| {
            b.iter(|| black_box(pre.process_jpeg(black_box(&jpeg)).map(|t| t[0]).ok()))
        });
    }
    g.finish();
}

fn inference(c: &mut Criterion) {
    let jpeg = frame();
    let mut g = c.benchmark_group("inference");
    for (name, params) in configs() {
        let mut pre = e2e_steer::workers::preprocessor(&params.preprocess).expect("preprocessor");
        let tensor = pre.process_jpeg(&jpeg).expect("frame").to_vec();
        let mut model = SteeringModel::load(&params.model).expect("model");
        g.bench_function(&name, |b| {
            b.iter(|| black_box(model.infer(black_box(&tensor)).map(|p| p.angle_rad).ok()))
        });
    }
    g.finish();
}

fn end_to_end(c: &mut Criterion) {
    let jpeg = frame();
    let mut g = c.benchmark_group("jpeg_to_angle");
    for (name, params) in configs() {
        let mut pre = e2e_steer::workers::preprocessor(&params.preprocess).expect("preprocessor");
        let mut model = SteeringModel::load(&params.model).expect("model");
        g.bench_function(&name, |b| {
            b.iter(|| {
                let t = pre.process_jpeg(black_box(&jpeg)).expect("frame");
                black_box(model.infer(t).map(|p| p.angle_rad).ok())
            })
        });
    }
    g.finish();
}

criterion_group!(benches, jpeg_to_tensor, inference, end_to_end);
criterion_main!(benches);
