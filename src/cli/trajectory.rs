//! `e2e-steer trajectory`: build and check expert trajectory files.
//!
//! `trajectory extract BAG -o FILE` reads poses (`geometry_msgs/PoseStamped`)
//! and the speed, either PACMod VEHICLE_SPEED_RPT from recorded CAN frames
//! (`can_msgs/Frame`) or a `std_msgs/Float64` speed topic, from a rosbag2
//! recording (MCAP or sqlite3) and writes the CSV documented in
//! `docs/trajectory.md`, speed interpolated in time at each pose.
//! `trajectory check FILE` loads and validates a trajectory and prints a summary.

use anyhow::{bail, Context};
use clap::{Args, Subcommand, ValueEnum};
use std::path::PathBuf;

use e2e_steer::bag::{self, BagReader, MessageFilter};
use e2e_steer::msgs::{CanFrameMsg, Float64, PoseStamped};
use e2e_steer::pacmod::{Codec, DbcVersion, Message};
use e2e_steer::speed::extract::{build_trajectory, ExtractOptions, PoseSample, ScalarSample};
use e2e_steer::speed::Trajectory;

#[derive(Subcommand, Debug)]
pub enum TrajectoryCommand {
    /// Build a trajectory CSV from a rosbag2 recording.
    Extract(ExtractArgs),
    /// Load and validate a trajectory CSV; print a summary as JSON.
    Check {
        /// The trajectory CSV.
        file: PathBuf,
        /// Fewest points required.
        #[arg(long, default_value_t = e2e_steer::speed::trajectory::MIN_POINTS)]
        min_points: usize,
    },
}

/// Which time a message counts at.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum TimeSource {
    /// The message's header stamp (falls back to the log time if zero).
    Stamp,
    /// The time rosbag2 logged the message.
    Log,
}

#[derive(Args, Debug)]
pub struct ExtractArgs {
    /// The rosbag2 recording (directory with metadata.yaml, or one .mcap / .db3 file).
    bag: PathBuf,
    /// Output CSV file.
    #[arg(short, long)]
    out: PathBuf,
    /// Pose topic (geometry_msgs/msg/PoseStamped, map frame).
    #[arg(long, default_value = "/current_pose")]
    pose_topic: String,
    /// Recorded PACMod CAN frames (can_msgs/msg/Frame) carrying VEHICLE_SPEED_RPT.
    #[arg(long, default_value = "/pacmod/can_rx")]
    can_topic: String,
    /// Take the speed from this std_msgs/msg/Float64 topic (m/s) instead of CAN.
    #[arg(long)]
    speed_topic: Option<String>,
    /// PACMod DBC version of the recorded frames.
    #[arg(long, default_value = "3.4")]
    dbc: String,
    /// Time base of the interpolation.
    #[arg(long, value_enum, default_value = "stamp")]
    time: TimeSource,
    /// Largest gap between two speed samples to interpolate across (s).
    #[arg(long, default_value_t = 0.5)]
    max_gap_s: f64,
    /// Drop poses closer than this to the last kept one (m); 0 keeps all.
    #[arg(long, default_value_t = 0.0)]
    min_spacing_m: f64,
    /// Fewest points the trajectory must have.
    #[arg(long, default_value_t = e2e_steer::speed::trajectory::MIN_POINTS)]
    min_points: usize,
}

pub fn run(cmd: TrajectoryCommand) -> anyhow::Result<()> {
    match cmd {
        TrajectoryCommand::Extract(args) => extract(args),
        TrajectoryCommand::Check { file, min_points } => {
            let traj = Trajectory::from_csv_path(&file, min_points)?;
            println!("{}", summary(&traj, &file));
            Ok(())
        }
    }
}

fn summary(traj: &Trajectory, file: &std::path::Path) -> serde_json::Value {
    let pts = traj.points();
    let length_m: f64 = pts
        .windows(2)
        .map(|w| (w[1].x_m - w[0].x_m).hypot(w[1].y_m - w[0].y_m))
        .sum();
    let max_speed = pts.iter().map(|p| p.speed_m_s).fold(0.0, f64::max);
    let duration_s = match (
        pts.first().and_then(|p| p.t_ns),
        pts.last().and_then(|p| p.t_ns),
    ) {
        (Some(a), Some(b)) => Some(b.saturating_sub(a) as f64 * 1e-9),
        _ => None,
    };
    serde_json::json!({
        "file": file.display().to_string(),
        "points": pts.len(),
        "length_m": (length_m * 10.0).round() / 10.0,
        "max_speed_m_s": max_speed,
        "duration_s": duration_s,
        "has_steering": pts.iter().all(|p| p.steering_angle_rad.is_some()),
    })
}

fn pick_time(time: TimeSource, stamp_ns: u64, log_ns: u64) -> u64 {
    match time {
        TimeSource::Stamp if stamp_ns != 0 => stamp_ns,
        _ => log_ns,
    }
}

fn extract(args: ExtractArgs) -> anyhow::Result<()> {
    if !(args.max_gap_s > 0.0 && args.max_gap_s.is_finite()) {
        bail!("--max-gap-s must be > 0, got {}", args.max_gap_s);
    }
    let version: DbcVersion = args.dbc.parse()?;
    let codec = Codec::new(version);
    let reader = BagReader::open(&args.bag)
        .with_context(|| format!("opening bag {}", args.bag.display()))?;
    let speed_topic = args
        .speed_topic
        .clone()
        .unwrap_or_else(|| args.can_topic.clone());
    for topic in [&args.pose_topic, &speed_topic] {
        if reader.topic(topic).is_none() {
            let have: Vec<_> = reader
                .topics()
                .iter()
                .map(|t| format!("{} ({})", t.name, t.ros_type))
                .collect();
            bail!(
                "bag {} has no topic {topic}; it has: {}",
                args.bag.display(),
                have.join(", ")
            );
        }
    }
    let filter = MessageFilter::all().with_topics([args.pose_topic.clone(), speed_topic.clone()]);
    let mut poses = Vec::new();
    let mut speeds = Vec::new();
    let mut steering = Vec::new();
    let (mut invalid_speed, mut other_frames) = (0u64, 0u64);
    for msg in reader.messages(&filter) {
        let msg = msg.with_context(|| format!("reading bag {}", args.bag.display()))?;
        if *msg.topic == *args.pose_topic {
            let p: PoseStamped = bag::decode(&msg)?;
            poses.push(PoseSample {
                t_ns: pick_time(args.time, p.header.stamp.to_ns(), msg.log_time_ns),
                x_m: p.pose.position.x,
                y_m: p.pose.position.y,
                yaw_rad: p.pose.orientation.yaw_rad(),
            });
        } else if args.speed_topic.is_some() {
            let v: Float64 = bag::decode(&msg)?;
            speeds.push(ScalarSample {
                t_ns: msg.log_time_ns,
                value: v.data,
            });
        } else {
            let f: CanFrameMsg = bag::decode(&msg)?;
            let t_ns = pick_time(args.time, f.header.stamp.to_ns(), msg.log_time_ns);
            let Some(frame) = bag::to_can_frame(&f)? else {
                other_frames += 1;
                continue;
            };
            match codec.decode(&frame) {
                Ok(Message::VehicleSpeedRpt(r)) if r.valid => speeds.push(ScalarSample {
                    t_ns,
                    value: r.speed_m_s,
                }),
                Ok(Message::VehicleSpeedRpt(_)) => invalid_speed += 1,
                Ok(Message::SteeringRpt(r)) => steering.push(ScalarSample {
                    t_ns,
                    value: r.output_value_rad,
                }),
                _ => other_frames += 1,
            }
        }
    }
    if speeds.is_empty() {
        bail!(
            "no valid speed in {} on {speed_topic} ({invalid_speed} invalid VEHICLE_SPEED_RPT)",
            args.bag.display()
        );
    }
    let opts = ExtractOptions {
        max_gap_ns: (args.max_gap_s * 1e9) as u64,
        min_spacing_m: args.min_spacing_m,
        min_points: args.min_points,
    };
    let name = args.bag.display().to_string();
    let steering = (!steering.is_empty()).then_some(steering.as_slice());
    let (traj, stats) = build_trajectory(&poses, &speeds, steering, &opts, &name)?;
    let file = std::fs::File::create(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    traj.write_csv(std::io::BufWriter::new(file), &args.out)?;
    let mut report = summary(&traj, &args.out);
    report["bag"] = serde_json::json!(name);
    report["poses"] = serde_json::json!(stats.poses);
    report["speed_samples"] = serde_json::json!(stats.speed_samples);
    report["invalid_speed_reports"] = serde_json::json!(invalid_speed);
    report["other_frames"] = serde_json::json!(other_frames);
    report["dropped_no_speed"] = serde_json::json!(stats.dropped_no_speed);
    report["dropped_spacing"] = serde_json::json!(stats.dropped_spacing);
    report["dropped_time"] = serde_json::json!(stats.dropped_time);
    println!("{report}");
    Ok(())
}
