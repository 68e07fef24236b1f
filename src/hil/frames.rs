//! One record per camera frame of a HIL run, and `frames.csv`.

use crate::sim::world::Capture;
use crate::sim::Pose;
use std::io::Write;

/// What became of a camera frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameStatus {
    /// In the slot, not taken yet.
    Pending,
    /// Taken and steered on.
    Used,
    /// Overwritten in the slot before the inference loop took it.
    NotNewest,
    /// Taken, but older than `node.max_frame_age_ms`.
    Stale,
    DecodeError,
    InferenceError,
    /// Sent, but no command of the node names it (real time: the reason
    /// is not observable per frame; see the diagnostics counters).
    NoCommand,
    /// Still in the slot when the run ended.
    EndOfRun,
    /// Real time: captured, but the harness's renderer was still busy with
    /// an earlier frame and a newer one replaced it (never published).
    NotSent,
}

impl FrameStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            FrameStatus::Pending => "pending",
            FrameStatus::Used => "used",
            FrameStatus::NotNewest => "not_newest",
            FrameStatus::Stale => "stale",
            FrameStatus::DecodeError => "decode_error",
            FrameStatus::InferenceError => "inference_error",
            FrameStatus::NoCommand => "no_command",
            FrameStatus::EndOfRun => "end_of_run",
            FrameStatus::NotSent => "not_sent",
        }
    }
}

/// One camera frame.
#[derive(Clone, Debug, PartialEq)]
pub struct HilFrame {
    /// The world's capture number.
    pub frame: u64,
    pub leg: usize,
    pub capture_ns: u64,
    pub recv_ns: u64,
    pub pose: Pose,
    pub s_m: f64,
    pub speed_m_s: f64,
    pub corrupt: bool,
    pub status: FrameStatus,
    pub tick_ns: Option<u64>,
    pub model_rad: Option<f64>,
    pub setpoint_rad: Option<f64>,
    pub engaged: Option<bool>,
}

impl HilFrame {
    pub fn new(c: &Capture, recv_ns: u64) -> Self {
        Self {
            frame: c.frame,
            leg: c.leg,
            capture_ns: c.t_ns,
            recv_ns,
            pose: c.pose,
            s_m: c.s_m,
            speed_m_s: c.speed_m_s,
            corrupt: c.corrupt,
            status: FrameStatus::Pending,
            tick_ns: None,
            model_rad: None,
            setpoint_rad: None,
            engaged: None,
        }
    }
}

fn f6(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6}")
    } else {
        String::new()
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or_else(String::new, f6)
}

/// `frames.csv`: per camera frame, with the world's truth at its capture
/// (offset, heading error, expert steering) joined from the run record.
pub fn write_frames_csv<W: Write>(
    frames: &[HilFrame],
    rec: &crate::sim::RunRecord,
    t0_ns: u64,
    out: W,
) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(out);
    writeln!(
        w,
        "frame,leg,direction,t_s,s_m,x_m,y_m,yaw_rad,speed_m_s,offset_m,heading_err_rad,autonomous,\
         wheel_rad,expert_steer_rad,status,taken_after_ms,model_rad,setpoint_rad,engaged,corrupt"
    )?;
    let secs = |t: u64| t.saturating_sub(t0_ns) as f64 * 1e-9;
    let samples = &rec.samples;
    for f in frames {
        let i = samples.partition_point(|x| x.frame < f.frame);
        let smp = samples.get(i).filter(|x| x.frame == f.frame);
        let dir = rec.legs.get(f.leg).map_or("", |l| l.direction.as_str());
        let latency = f
            .tick_ns
            .map(|t| t.saturating_sub(f.capture_ns) as f64 * 1e-6);
        writeln!(
            w,
            "{},{},{},{:.6},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            f.frame,
            f.leg,
            dir,
            secs(f.capture_ns),
            f6(f.s_m),
            f6(f.pose.x_m),
            f6(f.pose.y_m),
            f6(f.pose.yaw_rad),
            f6(f.speed_m_s),
            opt(smp.map(|x| x.offset_m)),
            opt(smp.map(|x| x.heading_err_rad)),
            smp.map_or("", |x| if x.autonomous { "1" } else { "0" }),
            opt(smp.map(|x| x.wheel_rad)),
            opt(smp.map(|x| x.expert_steer_rad)),
            f.status.as_str(),
            opt(latency),
            opt(f.model_rad),
            opt(f.setpoint_rad),
            f.engaged.map_or("", |e| if e { "1" } else { "0" }),
            if f.corrupt { "1" } else { "0" },
        )?;
    }
    w.flush()
}
