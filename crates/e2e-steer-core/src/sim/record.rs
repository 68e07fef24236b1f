//! What a HIL run records, whichever way it ran (in process on a simulated
//! clock, or in real time against a node process): the world's truth at
//! every camera capture, the PACMod's steering reports as sent, the node's
//! commands and interventions as observed, and the run's events. Scoring
//! ([`super::score`]) reads only this. Times are on the harness's clock, ns.

use super::driver::TakeoverReason;
use super::track::Direction;
use serde::Serialize;

/// The world at one camera capture (30 Hz).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct WorldSample {
    pub t_ns: u64,
    /// Camera frame sequence number (0..), the frame captured now.
    pub frame: u64,
    /// Index of the leg (direction x lap) being driven.
    pub leg: usize,
    /// Arc length on the leg's expert line, m.
    pub s_m: f64,
    /// Lateral offset from the expert line (left +), m.
    pub offset_m: f64,
    pub heading_err_rad: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    pub speed_m_s: f64,
    /// Steering-wheel angle (the actuator's), rad.
    pub wheel_rad: f64,
    /// PACMod steering enabled.
    pub autonomous: bool,
    /// The expert at this place: steering-wheel angle (rad), speed (m/s).
    pub expert_steer_rad: f64,
    pub expert_speed_m_s: f64,
    /// Distance driven since the run began, m.
    pub odometer_m: f64,
}

/// One STEERING_RPT the simulated PACMod sent.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ReportSample {
    pub t_ns: u64,
    /// OUTPUT_VALUE: the measured steering-wheel angle, rad.
    pub wheel_rad: f64,
    pub enabled: bool,
}

/// One steering command of the node (one per accepted estimate).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CommandSample {
    /// When the node latched it.
    pub t_ns: u64,
    /// Capture time of the frame it was computed from (harness clock).
    pub capture_ns: u64,
    /// The frame (capture sequence number), when known.
    pub frame: Option<u64>,
    /// The gated setpoint (what the node commands), rad.
    pub setpoint_rad: f64,
    /// The model's raw output, rad.
    pub model_rad: f64,
    /// The node was engaged when it latched it.
    pub engaged: bool,
}

/// The first STEERING_CMD on the bus after a frame's command, for latency.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LatencySample {
    pub capture_ns: u64,
    /// When STEERING_CMD with the new setpoint was on the bus.
    pub bus_ns: u64,
}

/// Things that happen once.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum RunEvent {
    LegStart {
        t_ns: u64,
        leg: usize,
        direction: Direction,
        lap: usize,
        s_m: f64,
    },
    LegEnd {
        t_ns: u64,
        leg: usize,
        s_m: f64,
    },
    /// The safety driver grabbed the wheel.
    Takeover {
        t_ns: u64,
        leg: usize,
        s_m: f64,
        offset_m: f64,
        reason: TakeoverReason,
    },
    /// The operator asked the node to engage (`true`) or disengage.
    EngageRequest {
        t_ns: u64,
        engage: bool,
    },
    /// PACMod steering went from enabled to disabled (the reference's
    /// intervention edge) or back.
    SteeringEnabled {
        t_ns: u64,
        leg: usize,
        s_m: f64,
        enabled: bool,
    },
    /// The node reported an intervention (its own detection).
    Intervention {
        t_ns: u64,
        /// `steering_override`, `torque`, ... (in real time: the topic's
        /// coarse cause `steering` / `brake` / `accel` / `system`).
        cause: String,
        /// The coarse cause (`steering`, `brake`, `accel`, `system`).
        coarse: String,
    },
    /// The node disengaged by itself (watchdog, perception failure, ...).
    NodeDisengage {
        t_ns: u64,
        cause: String,
    },
    /// VISTA: |offset| first exceeded the crash threshold.
    Crash {
        t_ns: u64,
        leg: usize,
        s_m: f64,
        offset_m: f64,
    },
    /// VISTA: the car was put back on the line further on.
    Restart {
        t_ns: u64,
        leg: usize,
        from_s_m: f64,
        to_s_m: f64,
    },
    /// A scheduled fault started or ended.
    Fault {
        t_ns: u64,
        what: String,
        active: bool,
    },
}

impl RunEvent {
    pub fn t_ns(&self) -> u64 {
        match self {
            RunEvent::LegStart { t_ns, .. }
            | RunEvent::LegEnd { t_ns, .. }
            | RunEvent::Takeover { t_ns, .. }
            | RunEvent::EngageRequest { t_ns, .. }
            | RunEvent::SteeringEnabled { t_ns, .. }
            | RunEvent::Intervention { t_ns, .. }
            | RunEvent::NodeDisengage { t_ns, .. }
            | RunEvent::Crash { t_ns, .. }
            | RunEvent::Restart { t_ns, .. }
            | RunEvent::Fault { t_ns, .. } => *t_ns,
        }
    }
}

/// Why camera frames produced no command, as far as the run can tell.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct DropCounts {
    pub frames_sent: u64,
    pub not_newest: u64,
    pub stale: u64,
    pub decode_error: u64,
    pub inference_error: u64,
    /// Frames the harness withheld (camera stall) or corrupted (faults).
    pub stalled: u64,
    pub corrupted: u64,
}

/// A leg: one direction, one lap.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LegInfo {
    pub direction: Direction,
    pub lap: usize,
    pub start_s_m: f64,
    pub end_s_m: f64,
    pub side_roads: Vec<super::track::SideRoad>,
}

/// Everything a run recorded.
#[derive(Clone, Debug, Default, Serialize)]
pub struct RunRecord {
    pub legs: Vec<LegInfo>,
    pub samples: Vec<WorldSample>,
    pub reports: Vec<ReportSample>,
    pub commands: Vec<CommandSample>,
    pub latency: Vec<LatencySample>,
    pub events: Vec<RunEvent>,
    pub drops: DropCounts,
    /// Harness clock at the start and end of the run.
    pub start_ns: u64,
    pub end_ns: u64,
}

impl RunRecord {
    /// The leg a time belongs to (from the leg starts).
    pub fn leg_at(&self, t_ns: u64) -> Option<usize> {
        let mut leg = None;
        for e in &self.events {
            if let RunEvent::LegStart {
                t_ns: t, leg: l, ..
            } = e
            {
                if *t <= t_ns {
                    leg = Some(*l);
                }
            }
        }
        leg
    }
}
