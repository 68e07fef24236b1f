//! `e2e-steer synth drive`: a training recording of the expert driving a
//! seeded procedural HIL track (`crate::sim`), one recording per direction.
//!
//! Per direction it writes `OUT/<name>/frames/<camera>/NNNNNN.jpg` and
//! `OUT/<name>/bag.json`, a spec of `tools/write_bag.py` (the project's one
//! rosbag2 writer, the PyPI `rosbags` package), which turns it into the
//! rosbag2 recording: the front camera and the recovery cameras
//! (`sensor_msgs/CompressedImage`), their labels (`std_msgs/Float64`), the
//! pose, and the PACMod reports of a human drive every 10 ms (STEERING_RPT
//! with the expert's wheel, VEHICLE_SPEED_RPT). The recording describes
//! itself in `custom_data` (`e2e_steer.dataset`: track, style, direction,
//! split, cameras), which `e2e-steer dataset export` reads.

use super::bag_spec::{push_tick, MessageSpec, TopicSpec};
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use e2e_steer::dataset::{CameraStream, RecordingInfo, INFO_KEY};
use e2e_steer::replay::engine::{DEFAULT_CAMERA_TOPIC, DEFAULT_CAN_TOPIC, DEFAULT_POSE_TOPIC};
use e2e_steer::sim::camera::{CameraParams, RenderMode, SimCamera};
use e2e_steer::sim::generator::{generate, GeneratorOptions};
use e2e_steer::sim::track::{Direction, RoadStyle, Track};
use e2e_steer::synth::drive::reports;
use e2e_steer::synth::noise::hash64;
use e2e_steer::synth::training::{ExpertDrive, ExpertParams, RecoveryCamera};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum StyleArg {
    Gravel,
    Asphalt,
}

#[derive(Clone, Copy, Debug, PartialEq, ValueEnum)]
pub enum DirectionArg {
    Forward,
    Reverse,
    Both,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum RenderArg {
    Full,
    Half,
    Crop,
}

#[derive(Args, Debug)]
pub struct DriveArgs {
    /// Output folder: one `<name>/` (frames + bag.json) per direction.
    #[arg(long)]
    out: PathBuf,
    /// Seed of the road; the expert's wander and the look (time of day,
    /// shadows, texture, sensor noise) follow from it.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Road length, m.
    #[arg(long, default_value_t = 800.0)]
    length_m: f64,
    #[arg(long, value_enum, default_value_t = StyleArg::Gravel)]
    style: StyleArg,
    /// Side roads the expert does not take.
    #[arg(long, default_value_t = 0)]
    side_roads: usize,
    #[arg(long, value_enum, default_value_t = DirectionArg::Both)]
    direction: DirectionArg,
    /// Camera frame rate, Hz.
    #[arg(long, default_value_t = 10.0)]
    rate_hz: f64,
    /// What is rendered: `crop` (only the node's crop, grey outside: the
    /// model sees the same pixels as with `full`), `half`, `full`.
    #[arg(long, value_enum, default_value_t = RenderArg::Crop)]
    render: RenderArg,
    /// JPEG quality, 4:2:0 (the car's camera: 90).
    #[arg(long, default_value_t = 90)]
    quality: i32,
    /// Recovery cameras: the car displaced this far left and right (m;
    /// 0: none) ...
    #[arg(long, default_value_t = 0.8)]
    recovery_offset_m: f64,
    /// ... and turned this much further the same way, degrees.
    #[arg(long, default_value_t = 3.0, allow_hyphen_values = true)]
    recovery_heading_deg: f64,
    /// The recordings' split in their self-description (train, val or test).
    #[arg(long)]
    split: Option<String>,
    /// Stamp of the first frame, ns (default: 2023-11-14T22:13:20Z).
    #[arg(long, default_value_t = 1_700_000_000_000_000_000)]
    start_ns: u64,
}

#[derive(Serialize)]
struct Spec {
    description: String,
    storage: &'static str,
    compression: &'static str,
    order: &'static str,
    custom_data: BTreeMap<&'static str, String>,
    topics: Vec<TopicSpec>,
    messages: Vec<MessageSpec>,
}

/// A camera of the recording: name, topic, label topic, displacement.
struct Cam {
    name: String,
    topic: String,
    label_topic: Option<String>,
    recovery: Option<RecoveryCamera>,
}

fn cameras(a: &DriveArgs) -> Vec<Cam> {
    let mut v = vec![Cam {
        name: "front".into(),
        topic: DEFAULT_CAMERA_TOPIC.into(),
        label_topic: None,
        recovery: None,
    }];
    if a.recovery_offset_m != 0.0 {
        for (name, sign) in [("left", 1.0), ("right", -1.0)] {
            let base = format!("/synth/recovery_{name}");
            v.push(Cam {
                name: name.into(),
                topic: format!("{base}/image/compressed"),
                label_topic: Some(format!("{base}/steering_wheel_rad")),
                recovery: Some(RecoveryCamera {
                    name: name.into(),
                    offset_m: sign * a.recovery_offset_m.abs(),
                    heading_rad: sign * a.recovery_heading_deg.to_radians(),
                }),
            });
        }
    }
    v
}

/// A number in [lo, hi) from the seed and a salt.
fn pick(seed: u64, salt: u64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * ((hash64(seed ^ salt) >> 11) as f64 / (1u64 << 53) as f64)
}

pub fn run(a: &DriveArgs) -> Result<()> {
    if !(a.rate_hz.is_finite() && (1.0..=30.0).contains(&a.rate_hz)) {
        bail!("--rate-hz {} out of range 1..30", a.rate_hz);
    }
    if !(a.recovery_offset_m.is_finite() && a.recovery_offset_m.abs() <= 2.0) {
        bail!(
            "--recovery-offset-m {} out of range -2..2",
            a.recovery_offset_m
        );
    }
    if !(a.recovery_heading_deg.is_finite() && a.recovery_heading_deg.abs() <= 20.0) {
        bail!(
            "--recovery-heading-deg {} out of range -20..20",
            a.recovery_heading_deg
        );
    }
    let style = match a.style {
        StyleArg::Gravel => RoadStyle::Gravel,
        StyleArg::Asphalt => RoadStyle::Asphalt,
    };
    let road = generate(&GeneratorOptions {
        seed: a.seed,
        length_m: a.length_m,
        style,
        side_roads: a.side_roads,
        ..GeneratorOptions::default()
    })
    .with_context(|| format!("generating road {}", a.seed))?;
    let dirs: &[Direction] = match a.direction {
        DirectionArg::Forward => &[Direction::Forward],
        DirectionArg::Reverse => &[Direction::Reverse],
        DirectionArg::Both => &[Direction::Forward, Direction::Reverse],
    };
    let camera = CameraParams {
        rate_hz: a.rate_hz,
        jpeg_quality: a.quality,
        render: match a.render {
            RenderArg::Full => RenderMode::Full,
            RenderArg::Half => RenderMode::Half,
            RenderArg::Crop => RenderMode::Crop,
        },
        texture_seed: a.seed,
        time_of_day_h: pick(a.seed, 1, 8.0, 18.0) as f32,
        shadows: pick(a.seed, 2, 0.0, 0.7) as f32,
        sensor_noise: pick(a.seed, 3, 0.3, 1.5) as f32,
        ..CameraParams::default()
    };
    for &dir in dirs {
        let track = road
            .track(dir)
            .with_context(|| format!("road {} {}", a.seed, dir.as_str()))?;
        let expert = ExpertParams {
            seed: a.seed.wrapping_mul(2).wrapping_add(dir as u64),
            ..ExpertParams::default()
        };
        write_recording(a, &track, dir, &camera, expert)?;
    }
    Ok(())
}

fn style_name(s: StyleArg) -> &'static str {
    match s {
        StyleArg::Gravel => "gravel",
        StyleArg::Asphalt => "asphalt",
    }
}

fn write_recording(
    a: &DriveArgs,
    track: &Track,
    dir: Direction,
    camera: &CameraParams,
    expert: ExpertParams,
) -> Result<()> {
    let track_id = format!("{}-{:04}", style_name(a.style), a.seed);
    let name = format!("{track_id}-{}", dir.as_str());
    let root = a.out.join(&name);
    let cams = cameras(a);
    for c in &cams {
        let d = root.join("frames").join(&c.name);
        std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
    }
    let mut sim_cam = SimCamera::new(camera).context("camera")?;
    let mut drive = ExpertDrive::new(track, expert)?;
    let period_ns = camera.period_ns();
    let mut messages = Vec::new();
    let (mut frames, mut bytes, mut render_s) = (0u64, 0usize, 0.0f64);
    let mut next_frame_ns = 0u64;
    let mut tick = *drive.tick();
    loop {
        let stamp_ns = a.start_ns + tick.t_ns;
        if tick.t_ns >= next_frame_ns {
            let i = next_frame_ns / period_ns;
            next_frame_ns += period_ns;
            for c in &cams {
                let (pose, label) = match &c.recovery {
                    Some(r) => {
                        let (p, l) = drive.recovery(r);
                        (p, Some(l))
                    }
                    None => (tick.pose, None),
                };
                let t0 = Instant::now();
                let jpeg = sim_cam
                    .capture_jpeg(track, &pose, tick.s_m, i)
                    .context("rendering a frame")?;
                render_s += t0.elapsed().as_secs_f64();
                bytes += jpeg.len();
                frames += 1;
                let file = format!("frames/{}/{i:06}.jpg", c.name);
                std::fs::write(root.join(&file), jpeg)
                    .with_context(|| format!("writing {}", root.join(&file).display()))?;
                messages.push(MessageSpec::jpeg(&c.topic, stamp_ns, file));
                if let (Some(t), Some(l)) = (&c.label_topic, label) {
                    messages.push(MessageSpec::Float64 {
                        topic: t.clone(),
                        log_ns: stamp_ns,
                        data: l,
                    });
                }
            }
        }
        let pose = (tick.pose.x_m, tick.pose.y_m, tick.pose.yaw_rad);
        push_tick(
            &mut messages,
            stamp_ns,
            pose,
            reports(tick.wheel_rad, tick.speed_m_s),
        );
        match drive.step() {
            Some(t) => tick = *t,
            None => break,
        }
    }
    let info = RecordingInfo {
        track_id: Some(track_id.clone()),
        style: Some(style_name(a.style).into()),
        direction: Some(dir.as_str().into()),
        split: a.split.clone(),
        cameras: cams
            .iter()
            .map(|c| CameraStream {
                topic: c.topic.clone(),
                label_topic: c.label_topic.clone(),
                offset_m: c.recovery.as_ref().map(|r| r.offset_m),
                heading_rad: c.recovery.as_ref().map(|r| r.heading_rad),
            })
            .collect(),
    };
    let mut topics = Vec::new();
    for c in &cams {
        topics.push(TopicSpec::new(&c.topic, "sensor_msgs/msg/CompressedImage"));
        if let Some(t) = &c.label_topic {
            topics.push(TopicSpec::new(t, "std_msgs/msg/Float64"));
        }
    }
    topics.push(TopicSpec::new(
        DEFAULT_POSE_TOPIC,
        "geometry_msgs/msg/PoseStamped",
    ));
    topics.push(TopicSpec::new(DEFAULT_CAN_TOPIC, "can_msgs/msg/Frame"));
    let spec = Spec {
        description: format!(
            "e2e-steer synthetic training drive (procedural HIL track, not a camera recording): \
             {track_id} {}, {} m, expert seed {}, {} Hz JPEG q{}",
            dir.as_str(),
            track.driven_length_m().round(),
            expert.seed,
            camera.rate_hz,
            camera.jpeg_quality
        ),
        storage: "mcap",
        compression: "zstd",
        order: "log_time",
        custom_data: BTreeMap::from([(
            INFO_KEY,
            serde_json::to_string(&info).context("serialising the recording info")?,
        )]),
        topics,
        messages,
    };
    let path = root.join("bag.json");
    let json = serde_json::to_string(&spec).context("serialising bag.json")?;
    std::fs::write(&path, json).with_context(|| format!("writing {}", path.display()))?;
    let n = frames.max(1) as f64;
    println!(
        "{name}: {:.0} m, {:.1} s, {frames} frames ({} cameras) -> {}: render+JPEG {:.1} ms/frame, {:.0} kB/frame",
        track.driven_length_m(),
        tick.t_ns as f64 * 1e-9,
        cams.len(),
        root.display(),
        render_s / n * 1e3,
        bytes as f64 / n / 1e3,
    );
    Ok(())
}
