//! Renderer behaviour: deterministic, and the lane markings move the way
//! the geometry says (REP 103: positive = left).

use super::*;

fn cam() -> CameraModel {
    CameraModel::with_size(960, 604)
}

fn render(scene: &RoadScene, style: Style) -> Vec<u8> {
    let mut r = Renderer::new(cam(), style);
    let mut out = vec![0u8; r.frame_len()];
    assert!(r.render(scene, &mut out));
    out
}

/// Mean column of lane-marking pixels (bright, grey) in the model crop's
/// columns (300..1620 at full size), rows `rows` (full-size rows).
fn marking_centroid_rows(img: &[u8], rows: (f64, f64)) -> f64 {
    let c = cam();
    let (w, sx, sy) = (
        c.width_px,
        c.width_px as f64 / 1920.0,
        c.height_px as f64 / 1208.0,
    );
    let (r0, r1) = ((rows.0 * sy) as usize, (rows.1 * sy) as usize);
    let (c0, c1) = ((300.0 * sx) as usize, (1620.0 * sx) as usize);
    let (mut sum, mut n) = (0.0, 0usize);
    for v in r0..r1 {
        for u in c0..c1 {
            let p = &img[(v * w + u) * 3..(v * w + u) * 3 + 3];
            let (r, g, b) = (p[0] as i32, p[1] as i32, p[2] as i32);
            if r > 170 && g > 170 && b > 160 && (r - b).abs() < 30 {
                sum += u as f64;
                n += 1;
            }
        }
    }
    assert!(n > 50, "too few marking pixels: {n}");
    sum / n as f64
}

/// Whole crop below the horizon: rows 560..864.
fn marking_centroid(img: &[u8]) -> f64 {
    marking_centroid_rows(img, (560.0, 864.0))
}

/// The far part of the crop (rows 560..680), where curvature shows most.
fn far_centroid(img: &[u8]) -> f64 {
    marking_centroid_rows(img, (560.0, 680.0))
}

fn style() -> Style {
    Style {
        sensor_noise: 0.0,
        ..Style::default()
    }
}

#[test]
fn deterministic_for_a_seed() {
    let scene = RoadScene {
        curvature_1_m: 0.01,
        frame_seed: 3,
        ..Default::default()
    };
    let s = Style::default();
    let a = render(&scene, s);
    assert_eq!(a, render(&scene, s));
    let b = render(&scene, Style { seed: 2, ..s });
    assert_ne!(a, b);
    // sensor noise changes with the frame seed, nothing else does
    let c = render(
        &RoadScene {
            frame_seed: 4,
            ..scene.clone()
        },
        s,
    );
    let differing = a.iter().zip(&c).filter(|(x, y)| x != y).count();
    assert!(differing > a.len() / 4, "{differing}");
    assert!(a
        .iter()
        .zip(&c)
        .all(|(x, y)| (*x as i32 - *y as i32).abs() <= 4));
}

#[test]
fn markings_follow_curvature() {
    let straight = far_centroid(&render(&RoadScene::default(), style()));
    let left = far_centroid(&render(
        &RoadScene {
            curvature_1_m: 1.0 / 80.0,
            ..Default::default()
        },
        style(),
    ));
    let right = far_centroid(&render(
        &RoadScene {
            curvature_1_m: -1.0 / 80.0,
            ..Default::default()
        },
        style(),
    ));
    assert!(left < straight - 10.0, "left {left} straight {straight}");
    assert!(right > straight + 10.0, "right {right} straight {straight}");
}

#[test]
fn markings_follow_offset_and_heading() {
    let straight = marking_centroid(&render(&RoadScene::default(), style()));
    // car left of its lane centre: the road appears shifted right
    let off = marking_centroid(&render(
        &RoadScene {
            offset_m: 0.5,
            ..Default::default()
        },
        style(),
    ));
    assert!(off > straight + 5.0, "offset {off} straight {straight}");
    // car turned left of the road: the road runs off to the right
    let head = marking_centroid(&render(
        &RoadScene {
            heading_err_rad: 0.05,
            ..Default::default()
        },
        style(),
    ));
    assert!(head > straight + 5.0, "heading {head} straight {straight}");
}

#[test]
fn dashes_move_with_the_odometer() {
    let a = render(&RoadScene::default(), style());
    let b = render(
        &RoadScene {
            odometer_m: 6.0, // half a dash period
            ..Default::default()
        },
        style(),
    );
    assert_ne!(a, b);
}

#[test]
fn wrong_buffer_size_is_refused() {
    let mut r = Renderer::new(cam(), style());
    let mut out = vec![0u8; 10];
    assert!(!r.render(&RoadScene::default(), &mut out));
    assert!(out.iter().all(|&b| b == 0));
}
