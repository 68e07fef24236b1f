//! `outputs.mcap` of a HIL run (profile "ros2", ros2msg schemas, CDR,
//! zstd; Foxglove Studio and rosbags open it). Topics:
//!
//! - `/current_pose` (`geometry_msgs/msg/PoseStamped`, map frame) at the
//!   scenario's `outputs.mcap_pose_hz`;
//! - `/e2e_steer/steering_cmd` (`e2e_steer_msgs/msg/SteeringCommand`), every
//!   command of the node;
//! - `/interfacea/link2/image/compressed` (`sensor_msgs/msg/CompressedImage`,
//!   JPEG) at `outputs.mcap_camera_hz`;
//! - `/hil/lateral_offset` (`std_msgs/msg/Float64`, m, left +) at 30 Hz;
//! - `/e2e_steer/can_tx` (`can_msgs/msg/Frame`), every frame the node sent.
//!
//! Log times are the run's clock mapped to ROS time; messages are written
//! in log-time order, so the file is deterministic for a `--fast` run.

use super::outputs::RunOutput;
use crate::msgs::{
    cdr, CanFrameMsg, CompressedImage, Float64, Header, Point, Pose, PoseStamped, Quaternion,
    SteeringCommand, Time,
};
use crate::replay::mcap_out::{can_frame_schema, steering_command_schema};
use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

const SEP: &str =
    "================================================================================\n";
const HEADER_DEPS: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
const TIME_DEPS: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";

fn pose_schema() -> String {
    format!(
        "std_msgs/Header header\ngeometry_msgs/Pose pose\n{SEP}{HEADER_DEPS}{SEP}{TIME_DEPS}{SEP}\
         MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n\
         {SEP}MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n\
         {SEP}MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
    )
}

fn image_schema() -> String {
    format!(
        "std_msgs/Header header\nstring format\nuint8[] data\n{SEP}{HEADER_DEPS}{SEP}{TIME_DEPS}"
    )
}

pub const POSE_TOPIC: &str = "/current_pose";
pub const CMD_TOPIC: &str = "/e2e_steer/steering_cmd";
pub const CAMERA_TOPIC: &str = "/interfacea/link2/image/compressed";
pub const OFFSET_TOPIC: &str = "/hil/lateral_offset";
pub const CAN_TOPIC: &str = "/e2e_steer/can_tx";

/// Writes `outputs.mcap` of `o` to `path`, poses at `pose_hz`.
pub fn write_mcap(path: &Path, o: &RunOutput<'_>, pose_hz: f64) -> Result<()> {
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .library(concat!("e2e-steer-", env!("CARGO_PKG_VERSION")))
        .compression(Some(mcap::Compression::Zstd))
        .create(BufWriter::new(f))
        .context("MCAP header")?;
    let meta = BTreeMap::new();
    let mut channel = |topic: &str, ty: &str, schema: String| -> Result<u16> {
        let s = w
            .add_schema(ty, "ros2msg", schema.as_bytes())
            .context("MCAP schema")?;
        w.add_channel(s, topic, "cdr", &meta)
            .context("MCAP channel")
    };
    let ch_pose = channel(POSE_TOPIC, "geometry_msgs/msg/PoseStamped", pose_schema())?;
    let ch_cmd = channel(
        CMD_TOPIC,
        "e2e_steer_msgs/msg/SteeringCommand",
        steering_command_schema(),
    )?;
    let ch_cam = channel(
        CAMERA_TOPIC,
        "sensor_msgs/msg/CompressedImage",
        image_schema(),
    )?;
    let ch_off = channel(
        OFFSET_TOPIC,
        "std_msgs/msg/Float64",
        "float64 data\n".into(),
    )?;
    let ch_can = channel(CAN_TOPIC, "can_msgs/msg/Frame", can_frame_schema())?;
    let ros = |t: u64| t + o.ros_offset_ns;
    let header = |t: u64, id: &str| Header {
        stamp: Time::from_ns(ros(t)),
        frame_id: id.to_string(),
    };
    // (log time, channel, order) -> CDR
    let mut msgs: BTreeMap<(u64, u16, u64), Vec<u8>> = BTreeMap::new();
    let mut n = 0u64;
    let mut put = |t: u64, ch: u16, data: Vec<u8>| {
        msgs.insert((ros(t), ch, n), data);
        n += 1;
    };
    let mut next_pose = 0u64;
    let pose_period = (1e9 / pose_hz.clamp(0.1, 1000.0)).round() as u64;
    for s in &o.record.samples {
        if s.t_ns >= next_pose {
            next_pose = s.t_ns + pose_period;
            let msg = PoseStamped {
                header: header(s.t_ns, "map"),
                pose: Pose {
                    position: Point {
                        x: s.x_m,
                        y: s.y_m,
                        z: 0.0,
                    },
                    orientation: Quaternion::from_yaw_rad(s.yaw_rad),
                },
            };
            put(s.t_ns, ch_pose, cdr::encode(&msg)?);
        }
        put(s.t_ns, ch_off, cdr::encode(&Float64 { data: s.offset_m })?);
    }
    for (i, c) in o.record.commands.iter().enumerate() {
        let msg = SteeringCommand {
            header: header(c.capture_ns, super::fast::CAMERA_FRAME_ID),
            commanded_angle_rad: c.setpoint_rad,
            model_angle_rad: c.model_rad,
            engaged: c.engaged,
            limited: false,
            frame_age_s: c.t_ns.saturating_sub(c.capture_ns) as f64 * 1e-9,
            sequence: i as u64,
        };
        put(c.t_ns, ch_cmd, cdr::encode(&msg)?);
    }
    for (t, _frame, jpeg) in o.camera {
        let msg = CompressedImage {
            header: header(*t, super::fast::CAMERA_FRAME_ID),
            format: "jpeg".into(),
            data: jpeg.clone(),
        };
        put(*t, ch_cam, cdr::encode(&msg)?);
    }
    for (t, f) in o.can_tx {
        let msg = CanFrameMsg {
            header: header(*t, "pacmod"),
            id: f.id,
            is_rtr: false,
            is_extended: f.extended,
            is_error: false,
            dlc: f.len,
            data: f.data,
        };
        put(*t, ch_can, cdr::encode(&msg)?);
    }
    let mut seq: BTreeMap<u16, u32> = BTreeMap::new();
    for ((t, ch, _), data) in msgs {
        let s = seq.entry(ch).or_insert(0);
        let h = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: *s,
            log_time: t,
            publish_time: t,
        };
        *s = s.wrapping_add(1);
        w.write_to_known_channel(&h, &data)
            .context("MCAP message")?;
    }
    w.finish().context("MCAP finish")?;
    Ok(())
}
