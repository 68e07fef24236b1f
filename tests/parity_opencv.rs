//! Pre-processing parity against OpenCV (`tools/cv2_preprocess.py`:
//! cv2.imdecode, BGR->RGB, crop, cv2.resize INTER_LINEAR, /255).
//! Needs E2E_STEER_PYTHON. Prints the largest differences found.

mod common;

use common::*;
use e2e_steer::camera::JpegDecoderKind;
use e2e_steer::preprocess::{PreprocessParams, Preprocessor};
use rand::{Rng, SeedableRng};

/// Our output vs OpenCV's for random raw RGB images; with the reference crop
/// and with other crops and sizes (non-integer scales both ways).
#[test]
fn random_raw_images_match_opencv() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let cases: Vec<(usize, usize, PreprocessParams)> = vec![
        (1920, 1208, PreprocessParams::default()),
        (1920, 1208, PreprocessParams::default()),
        (
            1920,
            1208,
            PreprocessParams {
                crop_top: 570,
                crop_bottom: 914,
                ..PreprocessParams::default()
            },
        ),
        (
            640,
            480,
            PreprocessParams {
                frame_width: 640,
                frame_height: 480,
                crop_top: 101,
                crop_bottom: 397,
                crop_left: 33,
                crop_right: 611,
                ..PreprocessParams::default()
            },
        ),
        (
            200,
            50,
            PreprocessParams {
                frame_width: 200,
                frame_height: 50,
                crop_top: 3,
                crop_bottom: 47,
                crop_left: 0,
                crop_right: 200,
                ..PreprocessParams::default()
            },
        ),
        // a crop of the model's own size (the HIL harness's small camera):
        // OpenCV copies, and so must we, exactly
        (
            384,
            242,
            PreprocessParams {
                frame_width: 384,
                frame_height: 242,
                crop_top: 104,
                crop_bottom: 172,
                crop_left: 60,
                crop_right: 324,
                ..PreprocessParams::default()
            },
        ),
    ];
    let mut worst = 0f32;
    for (n, (w, h, params)) in cases.into_iter().enumerate() {
        let rgb: Vec<u8> = (0..w * h * 3).map(|_| rng.random()).collect();
        let raw = dir.path().join(format!("img{n}.rgb"));
        std::fs::write(&raw, &rgb).unwrap();
        let out = dir.path().join(format!("ref{n}.f32"));
        let spec = format!("raw:{w}x{h}:{}", raw.display());
        let (t, b, l, r) = (
            params.crop_top.to_string(),
            params.crop_bottom.to_string(),
            params.crop_left.to_string(),
            params.crop_right.to_string(),
        );
        run_tool(
            "cv2_preprocess.py",
            &[
                "--crop-top",
                &t,
                "--crop-bottom",
                &b,
                "--crop-left",
                &l,
                "--crop-right",
                &r,
                "--out",
                out.to_str().unwrap(),
                &spec,
            ],
        );
        let reference = read_f32(&out);
        let mut pre = Preprocessor::new(&params).unwrap();
        let ours = pre.process_raw(w, h, w * 3, "rgb8", &rgb).unwrap().to_vec();
        let (d, i) = max_abs_diff(&ours, &reference);
        let mismatches = ours.iter().zip(&reference).filter(|(a, b)| a != b).count();
        eprintln!(
            "opencv parity, random {w}x{h} crop {t}..{b} x {l}..{r}: max |diff| = {:.6} ({} /255) at {i}, {mismatches} of {} elements differ",
            d,
            (d * 255.0).round(),
            ours.len()
        );
        worst = worst.max(d);
        assert!(d <= 1.0 / 255.0 + 1e-7, "case {n}: max diff {d} at {i}");
        let same_size = (
            params.crop_right - params.crop_left,
            params.crop_bottom - params.crop_top,
        ) == (params.output_width, params.output_height);
        if same_size {
            assert_eq!(mismatches, 0, "case {n}: a same-size crop is a copy");
        }
        // bgr8 input gives the same tensor.
        let bgr: Vec<u8> = rgb
            .chunks_exact(3)
            .flat_map(|p| [p[2], p[1], p[0]])
            .collect();
        let ours_bgr = pre.process_raw(w, h, w * 3, "bgr8", &bgr).unwrap();
        assert_eq!(ours, ours_bgr);
    }
    eprintln!("opencv parity, random raw images: largest |diff| {worst:.6}");
}

/// Our JPEG/PNG paths vs cv2.imdecode + the reference pre-processing on the
/// sample frames. The full-resolution paths must be within 1/255.
#[test]
fn sample_frames_match_opencv() {
    let dir = tempfile::tempdir().unwrap();
    for frame in sample_frames() {
        let out = dir.path().join("ref.f32");
        run_tool(
            "cv2_preprocess.py",
            &["--out", out.to_str().unwrap(), frame.to_str().unwrap()],
        );
        let reference = read_f32(&out);
        let bytes = std::fs::read(&frame).unwrap();
        let is_png = frame.extension().is_some_and(|x| x == "png");
        let kinds: &[JpegDecoderKind] = if is_png {
            &[JpegDecoderKind::TurbojpegCrop]
        } else {
            &JpegDecoderKind::ALL
        };
        for &kind in kinds {
            let params = PreprocessParams {
                jpeg_decoder: kind,
                ..PreprocessParams::default()
            };
            let mut pre = Preprocessor::new(&params).unwrap();
            let ours = pre.process_encoded(&bytes).unwrap().to_vec();
            let (d, i) = max_abs_diff(&ours, &reference);
            let mean = ours
                .iter()
                .zip(&reference)
                .map(|(a, b)| (a - b).abs())
                .sum::<f32>()
                / ours.len() as f32;
            let name = if is_png { "png" } else { kind.name() };
            eprintln!(
                "opencv parity, {} via {name}: max |diff| = {:.6} ({} /255) at {i}, mean {:.6} ({:.3} /255)",
                frame.file_name().unwrap().to_string_lossy(),
                d,
                (d * 255.0).round(),
                mean,
                mean * 255.0
            );
            let exact_path = is_png
                || matches!(
                    kind,
                    JpegDecoderKind::Turbojpeg | JpegDecoderKind::TurbojpegCrop
                );
            if exact_path {
                assert!(
                    d <= 1.0 / 255.0 + 1e-7,
                    "{}: {name}: max diff {d}",
                    frame.display()
                );
            }
        }
    }
}

/// JPEGs with restart markers written by OpenCV (`tools/cv2_encode_jpeg.py`,
/// cv2.IMWRITE_JPEG_RST_INTERVAL): the crop decoder takes only the band of
/// rows around the crop, on one or two threads, and still gives OpenCV's
/// tensor for the same file, and exactly the tensor of a full decode.
#[test]
fn opencv_jpegs_with_restart_markers_match_opencv() {
    let dir = tempfile::tempdir().unwrap();
    let png = root().join("tests/data/frames/straight.png");
    // One marker per MCU row, per half row, and every 7 MCUs (a row
    // boundary only every 7 MCU rows).
    for (interval, first_row) in [(120, 496), (60, 496), (7, 448)] {
        let jpeg = dir.path().join(format!("rst{interval}.jpg"));
        let rst = interval.to_string();
        run_tool(
            "cv2_encode_jpeg.py",
            &[
                png.to_str().unwrap(),
                jpeg.to_str().unwrap(),
                "--restart-interval",
                &rst,
            ],
        );
        let out = dir.path().join("ref.f32");
        run_tool(
            "cv2_preprocess.py",
            &["--out", out.to_str().unwrap(), jpeg.to_str().unwrap()],
        );
        let reference = read_f32(&out);
        let bytes = std::fs::read(&jpeg).unwrap();
        let mut full = Preprocessor::new(&PreprocessParams {
            jpeg_decoder: JpegDecoderKind::Turbojpeg,
            ..PreprocessParams::default()
        })
        .unwrap();
        let full = full.process_encoded(&bytes).unwrap().to_vec();
        for jpeg_threads in [1, 2] {
            let mut pre = Preprocessor::new(&PreprocessParams {
                jpeg_threads,
                ..PreprocessParams::default()
            })
            .unwrap();
            let ours = pre.process_encoded(&bytes).unwrap().to_vec();
            let band = pre.last_restart_band().expect("decoded by restart band");
            assert_eq!(band.first_row, first_row, "interval {interval}");
            let (d, i) = max_abs_diff(&ours, &reference);
            let differ = ours.iter().zip(&reference).filter(|(a, b)| a != b).count();
            eprintln!(
                "opencv parity, restart interval {interval} MCUs, {jpeg_threads} thread(s), rows {}..{}: max |diff| = {d:.6} at {i}, {differ} elements differ",
                band.first_row,
                band.first_row + band.rows
            );
            assert!(d <= 1.0 / 255.0 + 1e-7, "interval {interval}: max diff {d}");
            assert!(
                ours == full,
                "interval {interval}: band decode != full decode"
            );
        }
    }
}
