//! How different are the reduced-DCT-scale JPEG paths from the exact path?
//! Pixels (tensor elements, in 1/255) and model angles (rad) over the sample
//! frames and every model. Prints the figures; asserts the exact crop path is
//! bit-identical to the full decode. No Python needed.

mod common;

use common::*;
use e2e_steer::camera::JpegDecoderKind;
use e2e_steer::config::Params;
use e2e_steer::model::SteeringModel;
use e2e_steer::preprocess::{PreprocessParams, Preprocessor};

#[test]
fn reduced_scale_jpeg_differences_in_pixels_and_angles() {
    let frames: Vec<Vec<u8>> = sample_frames()
        .into_iter()
        .filter(|p| p.extension().is_some_and(|x| x == "jpg"))
        .map(|p| std::fs::read(p).unwrap())
        .collect();
    let tensors = |kind| {
        let mut pre = Preprocessor::new(&PreprocessParams {
            jpeg_decoder: kind,
            ..PreprocessParams::default()
        })
        .unwrap();
        frames
            .iter()
            .map(|f| pre.process_jpeg(f).unwrap().to_vec())
            .collect::<Vec<_>>()
    };
    let exact = tensors(JpegDecoderKind::Turbojpeg);
    assert_eq!(
        exact,
        tensors(JpegDecoderKind::TurbojpegCrop),
        "crop decode must equal full decode"
    );
    let mut configs: Vec<_> = std::fs::read_dir(root().join("launch-configs"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("infer-"))
        })
        .collect();
    configs.sort();
    for kind in [
        JpegDecoderKind::TurbojpegCropHalf,
        JpegDecoderKind::TurbojpegCropQuarter,
        JpegDecoderKind::Zune,
    ] {
        let other = tensors(kind);
        let (mut max, mut sum, mut n) = (0f32, 0f64, 0usize);
        for (a, b) in exact.iter().zip(&other) {
            max = max.max(max_abs_diff(a, b).0);
            sum += a
                .iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs() as f64)
                .sum::<f64>();
            n += a.len();
        }
        eprintln!(
            "{}: vs exact, pixels max |diff| {:.0}/255, mean {:.3}/255",
            kind.name(),
            max * 255.0,
            sum / n as f64 * 255.0
        );
        assert!(
            max < 0.5,
            "{}: implausible pixel difference {max}",
            kind.name()
        );
        for cfg in &configs {
            let params = Params::from_file(cfg).unwrap();
            let mut model = SteeringModel::load(&params.model).unwrap();
            let (mut amax, mut asum) = (0f32, 0f32);
            for (a, b) in exact.iter().zip(&other) {
                let pa = model.infer(a).unwrap().angle_rad;
                let pb = model.infer(b).unwrap().angle_rad;
                amax = amax.max((pa - pb).abs());
                asum += (pa - pb).abs();
            }
            eprintln!(
                "{}: {}: angle |diff| max {amax:.4} rad ({:.2} deg), mean {:.4} rad over {} frames",
                kind.name(),
                cfg.file_stem().unwrap().to_string_lossy(),
                amax.to_degrees(),
                asum / exact.len() as f32,
                exact.len()
            );
        }
    }
}
