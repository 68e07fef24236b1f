//! The HIL camera's cost per frame and render mode: the renderer, the
//! camera's JPEG encode, and (for `--fast` throughput) what one frame of
//! the scenario road costs before the node sees it. One thread, frames along
//! the bundled road (`scenarios/gravel-model.yaml`'s generator: seed 11, 600
//! m, gravel, two side roads), on the expert line, spread evenly over its length.
//! Run: `cargo bench --bench hil_camera` (env HIL_CAMERA_FRAMES, default 120;
//! HIL_CAMERA_MODES, a comma list, default every mode; HIL_CAMERA_THRASH_MB,
//! memory touched between frames; HIL_CAMERA_POSES_CSV, a run's
//! `frames.csv`: the poses of the frames its node took instead).
//! Prints one JSON object per line and mode: thread-CPU ms per frame, mean
//! and p50, for the render and the encode, and the mean JPEG size.

use std::time::Instant;

use e2e_steer_core::sim::{
    generate, CameraParams, Direction, GeneratorOptions, Pose, RenderMode, RoadStyle, SimCamera,
};

/// Thread CPU time, ns: what the stage costs, insensitive to other
/// processes sharing the cores.
fn cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn p50(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The first `n` frames a run's node took (status `used`) from its
/// `frames.csv`: leg, place on the expert line, pose.
fn poses_csv(path: &str, n: usize) -> anyhow::Result<Vec<(usize, f64, Pose)>> {
    let text = std::fs::read_to_string(path)?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| {
        head.iter()
            .position(|h| *h == name)
            .ok_or_else(|| anyhow::anyhow!("{path}: no column {name}"))
    };
    let (leg, s, x, y, yaw, status) = (
        col("leg")?,
        col("s_m")?,
        col("x_m")?,
        col("y_m")?,
        col("yaw_rad")?,
        col("status")?,
    );
    let mut out = Vec::new();
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        if f.get(status) != Some(&"used") {
            continue;
        }
        let num = |i: usize| -> anyhow::Result<f64> { Ok(f.get(i).unwrap_or(&"").parse()?) };
        let pose = Pose {
            x_m: num(x)?,
            y_m: num(y)?,
            yaw_rad: num(yaw)?,
        };
        out.push((
            f.get(leg).unwrap_or(&"0").parse::<usize>()?.min(1),
            num(s)?,
            pose,
        ));
        if out.len() == n {
            break;
        }
    }
    Ok(out)
}

fn mode_name(m: RenderMode) -> &'static str {
    match m {
        RenderMode::Full => "full",
        RenderMode::Half => "half",
        RenderMode::Crop => "crop",
        RenderMode::CropLow => "crop_low",
    }
}

fn main() -> anyhow::Result<()> {
    let frames: usize = std::env::var("HIL_CAMERA_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(120)
        .max(1);
    let modes: Vec<RenderMode> = [
        RenderMode::Full,
        RenderMode::Half,
        RenderMode::Crop,
        RenderMode::CropLow,
    ]
    .into_iter()
    .filter(|m| match std::env::var("HIL_CAMERA_MODES") {
        Ok(list) => list.split(',').any(|n| n.trim() == mode_name(*m)),
        Err(_) => true,
    })
    .collect();
    let road = generate(&GeneratorOptions {
        seed: 11,
        length_m: 600.0,
        style: RoadStyle::Gravel,
        lane_width_m: 4.0,
        side_roads: 2,
        ..Default::default()
    })?;
    let tracks = [
        road.track(Direction::Forward)?,
        road.track(Direction::Reverse)?,
    ];
    let track = &tracks[0];
    let s0 = track.start_s_m();
    let step_m = track.driven_length_m() / frames as f64;
    // the frames: spread over the road on the expert line, or the poses of
    // the frames a run's node took (its frames.csv, HIL_CAMERA_POSES_CSV)
    let mut shots: Vec<(usize, f64, Pose)> = (0..frames)
        .map(|i| {
            let s = s0 + step_m * i as f64;
            let p = track.expert().at(s);
            let pose = Pose {
                x_m: p.x_m,
                y_m: p.y_m,
                yaw_rad: p.heading_rad,
            };
            (0, s, pose)
        })
        .collect();
    if let Ok(path) = std::env::var("HIL_CAMERA_POSES_CSV") {
        shots = poses_csv(&path, frames)?;
    }
    // between frames, touch this much memory (as the node's decode and
    // model do in `--fast`): the renderer's textures start cold
    let thrash_mb: usize = std::env::var("HIL_CAMERA_THRASH_MB")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    let mut thrash = vec![0u8; thrash_mb << 20];
    for mode in modes {
        let params = CameraParams {
            render: mode,
            ..CameraParams::default()
        };
        let mut cam = SimCamera::new(&params)?;
        let (mut render_ms, mut encode_ms) = (Vec::new(), Vec::new());
        let mut jpeg_bytes = 0usize;
        let wall0 = Instant::now();
        for (i, (leg, s, pose)) in shots.iter().enumerate() {
            let track = &tracks[*leg];
            for (j, b) in thrash.iter_mut().enumerate().step_by(64) {
                *b = b.wrapping_add(j as u8);
            }
            let c0 = cpu_ns();
            cam.render(track, pose, *s, i as u64);
            let c1 = cpu_ns();
            jpeg_bytes += cam.encode_last()?.len();
            let c2 = cpu_ns();
            render_ms.push((c1 - c0) as f64 * 1e-6);
            encode_ms.push((c2 - c1) as f64 * 1e-6);
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        println!(
            "{}",
            serde_json::json!({
                "bench": "hil_camera", "render": mode_name(mode), "frames": shots.len(),
                "size": format!("{}x{}", params.width_px, params.height_px),
                "render_mean_ms": mean(&render_ms), "render_p50_ms": p50(&mut render_ms),
                "encode_mean_ms": mean(&encode_ms), "encode_p50_ms": p50(&mut encode_ms),
                "jpeg_mean_kb": jpeg_bytes as f64 / frames as f64 / 1024.0,
                "wall_s": wall0.elapsed().as_secs_f64(),
            })
        );
    }
    Ok(())
}
