//! `e2e-steer synth`: synthetic camera frames from the procedural road
//! renderer (`crate::synth`).
//!
//! - `synth demo --out DIR [--seconds 6]`: renders the demo drive as 30 Hz
//!   JPEG frames plus `bag.json`, the recording as a spec of
//!   `tools/write_bag.py` (per frame the stamp and file; per 10 ms the pose
//!   and the recorded PACMod CAN frames), which writes it as a rosbag2 MCAP
//!   (`scripts/make-demo.sh`).
//! - `synth frame --out FILE.{png,jpg} [--curvature K] ...`: one frame.
//! - `synth drive --out DIR --seed N ...`: a training recording on a HIL
//!   track (`synth_drive.rs`).

use super::bag_spec::{push_tick, MessageSpec, TopicSpec};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use e2e_steer::replay::engine::{DEFAULT_CAMERA_TOPIC, DEFAULT_CAN_TOPIC, DEFAULT_POSE_TOPIC};
use e2e_steer::synth::drive::{recorded_reports, DemoDrive};
use e2e_steer::synth::{CameraModel, Renderer, RoadScene, Style};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Subcommand, Debug)]
pub enum SynthCommand {
    /// Render the demo drive (frames + bag.json, a tools/write_bag.py spec) into a folder.
    Demo(DemoArgs),
    /// Render one frame to a PNG or JPEG file.
    Frame(FrameArgs),
    /// A training recording: the expert on a seeded HIL track, with
    /// recovery cameras (frames + bag.json per direction).
    Drive(Box<super::synth_drive::DriveArgs>),
}

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Output folder (created; existing frames are overwritten).
    #[arg(long)]
    out: PathBuf,
    /// Length of the drive in seconds.
    #[arg(long, default_value_t = 4.0)]
    seconds: f64,
    /// Camera frame rate, Hz.
    #[arg(long, default_value_t = 30)]
    fps: u32,
    /// JPEG quality (1..100), 4:2:0 chroma subsampling.
    #[arg(long, default_value_t = 80)]
    quality: i32,
    /// Stamp of the first frame, ns (default: 2023-11-14T22:13:20Z).
    #[arg(long, default_value_t = 1_700_000_000_000_000_000)]
    start_ns: u64,
    /// Texture seed of the world.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Sensor noise, 8-bit levels (std dev).
    #[arg(long, default_value_t = 0.3)]
    sensor_noise: f32,
    /// Render every pixel instead of half size upscaled 2x.
    #[arg(long)]
    full_res: bool,
}

#[derive(Args, Debug)]
pub struct FrameArgs {
    /// Output file: .png (lossless) or .jpg (quality 90, 4:2:0).
    #[arg(long)]
    out: PathBuf,
    /// Road curvature at the car, 1/m (positive = left).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    curvature: f64,
    /// Car left of the lane centre, m.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    offset: f64,
    /// Car heading minus road heading, rad (positive = left).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    heading: f64,
    /// Local solar time, hours.
    #[arg(long, default_value_t = 13.0)]
    time_of_day: f32,
    /// Tree shadows 0..1.
    #[arg(long, default_value_t = 0.0)]
    shadows: f32,
    /// Sensor noise, 8-bit levels (std dev).
    #[arg(long, default_value_t = 0.8)]
    sensor_noise: f32,
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Render every pixel instead of half size upscaled 2x.
    #[arg(long)]
    full_res: bool,
}

fn renderer(cam: CameraModel, style: Style, full_res: bool) -> Renderer {
    if full_res {
        Renderer::new(cam, style)
    } else {
        Renderer::half_res(cam, style)
    }
}

pub fn run(cmd: SynthCommand) -> Result<()> {
    match cmd {
        SynthCommand::Demo(a) => demo(&a),
        SynthCommand::Frame(a) => frame(&a),
        SynthCommand::Drive(a) => super::synth_drive::run(&a),
    }
}

/// JPEG (4:2:0, Huffman-optimised) of one RGB8 frame.
fn encode_jpeg(rgb: &[u8], cam: &CameraModel, quality: i32) -> Result<Vec<u8>> {
    let image = turbojpeg::Image {
        pixels: rgb,
        width: cam.width_px,
        pitch: cam.width_px * 3,
        height: cam.height_px,
        format: turbojpeg::PixelFormat::RGB,
    };
    let mut c = turbojpeg::Compressor::new().context("turbojpeg compressor")?;
    c.set_quality(quality).context("JPEG quality")?;
    c.set_subsamp(turbojpeg::Subsamp::Sub2x2)
        .context("JPEG subsampling")?;
    c.set_optimize(true).context("JPEG optimise")?;
    c.compress_to_vec(image).context("JPEG encode")
}

fn write_image(path: &Path, rgb: &[u8], cam: &CameraModel) -> Result<()> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    match ext {
        "png" => image::save_buffer(
            path,
            rgb,
            cam.width_px as u32,
            cam.height_px as u32,
            image::ExtendedColorType::Rgb8,
        )
        .with_context(|| format!("writing {}", path.display())),
        "jpg" | "jpeg" => std::fs::write(path, encode_jpeg(rgb, cam, 90)?)
            .with_context(|| format!("writing {}", path.display())),
        other => bail!(
            "output {}: unknown extension {other:?} (expected png or jpg)",
            path.display()
        ),
    }
}

fn frame(a: &FrameArgs) -> Result<()> {
    let cam = CameraModel::sekonix();
    let mut r = renderer(
        cam,
        Style {
            seed: a.seed,
            time_of_day_h: a.time_of_day,
            shadows: a.shadows,
            sensor_noise: a.sensor_noise,
        },
        a.full_res,
    );
    let scene = RoadScene {
        curvature_1_m: a.curvature,
        offset_m: a.offset,
        heading_err_rad: a.heading,
        ..RoadScene::default()
    };
    let mut rgb = vec![0u8; r.frame_len()];
    let t0 = Instant::now();
    r.render(&scene, &mut rgb);
    let dt = t0.elapsed();
    write_image(&a.out, &rgb, &cam)?;
    println!(
        "{} rendered in {:.1} ms",
        a.out.display(),
        dt.as_secs_f64() * 1e3
    );
    Ok(())
}

/// `bag.json`: the demo recording as a spec of `tools/write_bag.py` (a
/// rosbag2 MCAP with zstd chunks, on the replay's default topics).
#[derive(Serialize)]
struct BagSpec {
    description: String,
    storage: &'static str,
    compression: &'static str,
    /// Messages are listed per kind; the writer sorts them by log time (stable).
    order: &'static str,
    topics: [TopicSpec; 3],
    messages: Vec<MessageSpec>,
}

fn demo(a: &DemoArgs) -> Result<()> {
    if !(a.seconds > 0.0 && a.seconds <= 600.0) {
        bail!("--seconds {} out of range (0, 600]", a.seconds);
    }
    if a.fps == 0 || a.fps > 120 {
        bail!("--fps {} out of range 1..=120", a.fps);
    }
    let frames_dir = a.out.join("frames");
    std::fs::create_dir_all(&frames_dir)
        .with_context(|| format!("creating {}", frames_dir.display()))?;
    let drive = DemoDrive::new(a.start_ns, a.seconds * 12.0);
    let cam = CameraModel::sekonix();
    let style = Style {
        seed: a.seed,
        time_of_day_h: 15.5,
        shadows: 0.0,
        sensor_noise: a.sensor_noise,
    };
    let mut r = renderer(cam, style, a.full_res);
    let mut rgb = vec![0u8; r.frame_len()];
    let duration_ns = (a.seconds * 1e9).round() as u64;
    let n_frames = (duration_ns * u64::from(a.fps)).div_ceil(1_000_000_000);
    let mut messages = Vec::new();
    let (mut render_s, mut encode_s, mut bytes) = (0.0, 0.0, 0usize);
    for i in 0..n_frames {
        let stamp_ns = a.start_ns + i * 1_000_000_000 / u64::from(a.fps);
        let st = drive.state_at(stamp_ns);
        let scene = drive.scene_at(&st, i);
        let t0 = Instant::now();
        r.render(&scene, &mut rgb);
        let t1 = Instant::now();
        let jpeg = encode_jpeg(&rgb, &cam, a.quality)?;
        render_s += (t1 - t0).as_secs_f64();
        encode_s += t1.elapsed().as_secs_f64();
        bytes += jpeg.len();
        let file = format!("frames/{i:06}.jpg");
        std::fs::write(a.out.join(&file), &jpeg)
            .with_context(|| format!("writing {}", a.out.join(&file).display()))?;
        messages.push(MessageSpec::jpeg(DEFAULT_CAMERA_TOPIC, stamp_ns, file));
    }
    // poses and the recorded PACMod reports every 10 ms
    for k in 0..=duration_ns / 10_000_000 {
        let st = drive.state_at(a.start_ns + k * 10_000_000);
        let pose = (st.x_m, st.y_m, st.yaw_rad);
        push_tick(&mut messages, st.t_ns, pose, recorded_reports(&st));
    }
    let spec = BagSpec {
        description: format!(
            "e2e-steer synthetic demo drive (procedural renderer, not a camera recording): \
             {}x{} JPEG q{} at {} Hz from {} ns",
            cam.width_px, cam.height_px, a.quality, a.fps, a.start_ns
        ),
        storage: "mcap",
        compression: "zstd",
        order: "log_time",
        topics: [
            TopicSpec::new(DEFAULT_CAMERA_TOPIC, "sensor_msgs/msg/CompressedImage"),
            TopicSpec::new(DEFAULT_POSE_TOPIC, "geometry_msgs/msg/PoseStamped"),
            TopicSpec::new(DEFAULT_CAN_TOPIC, "can_msgs/msg/Frame"),
        ],
        messages,
    };
    let path = a.out.join("bag.json");
    let json = serde_json::to_string_pretty(&spec).context("serialising bag.json")?;
    std::fs::write(&path, json).with_context(|| format!("writing {}", path.display()))?;
    let n = n_frames.max(1) as f64;
    println!(
        "{n_frames} frames -> {}: render {:.1} ms/frame, JPEG q{} {:.1} ms/frame, {:.0} kB/frame ({:.2} MB)",
        a.out.display(),
        render_s / n * 1e3,
        a.quality,
        encode_s / n * 1e3,
        bytes as f64 / n / 1e3,
        bytes as f64 / 1e6
    );
    Ok(())
}
