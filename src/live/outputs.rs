//! The output thread: turns the control core's outputs into ROS 2 messages,
//! appends interventions durably (fsync) to the intervention log, logs
//! engagement transitions, and pings the systemd watchdog whenever the
//! control loop delivers its 1 Hz diagnostics (so a stalled control loop
//! stops the pings and systemd restarts the node). Disk and DDS waits happen
//! here, never on the control loop.

use super::InterventionLog;
use crate::can::clock::monotonic_ns;
use crate::msgs::{
    DiagnosticArray, DiagnosticStatus, Header, Intervention, KeyValue, SteeringCommand, Time,
};
use crate::node::{Diagnostics, NodeOutput};
use crate::pacmod::{InterventionCause, InterventionRecord, PacmodEvent};
use crate::ros::systemd::SdNotifier;
use crate::ros::{wall_clock_ns, RosPublisher};
use crate::time::RosTime;
use std::sync::Arc;
use tokio::sync::mpsc;

/// Publishers and sinks of the output thread.
pub struct OutputSinks {
    pub steering: RosPublisher<SteeringCommand>,
    pub interventions: RosPublisher<Intervention>,
    pub diagnostics: RosPublisher<DiagnosticArray>,
    pub log: InterventionLog,
    pub notifier: SdNotifier,
    /// Told when the wall clock steps back and the node is to stop
    /// (`io.exit_on_wall_clock_step_back`); `None`: keep running.
    pub stop_on_step_back: Option<Arc<tokio::sync::Notify>>,
}

/// Counters returned when the output thread ends.
#[derive(Clone, Copy, Debug, Default)]
pub struct OutputReport {
    pub commands: u64,
    pub interventions: u64,
    pub diagnostics: u64,
    pub log_errors: u64,
    /// Steps of the wall clock back by more than [`WALL_STEP_BACK_NS`].
    pub wall_clock_steps_back: u64,
}

/// How far back the wall clock must step, against the monotonic one, to be
/// reported.
pub const WALL_STEP_BACK_NS: u64 = 1_000_000_000;

/// Watches the wall clock against the monotonic one (sampled at 1 Hz, with
/// the diagnostics). The node runs on the monotonic clock, but the DDS
/// library does not: RustDDS 0.15 keys a BEST_EFFORT reader's samples by
/// their reception time on the wall clock and reads only those after the
/// latest it has read, so after a step back every best-effort subscription
/// (the camera, the pose) receives nothing until the wall clock is past
/// where it was (docs/reliability.md, 2c). The node then disengages on its
/// camera timeout and refuses to engage; only a new process (a new DDS
/// participant) recovers sooner, so by default the node stops then
/// (`io.exit_on_wall_clock_step_back`) and systemd restarts it.
#[derive(Clone, Copy, Debug, Default)]
pub struct WallClockWatch {
    /// wall - monotonic at the last sample.
    last_offset_ns: Option<u64>,
}

impl WallClockWatch {
    /// The offset (wall - monotonic) now; how far it stepped back since the
    /// last sample, if more than [`WALL_STEP_BACK_NS`].
    pub fn sample(&mut self, offset_ns: u64) -> Option<u64> {
        let back = self
            .last_offset_ns
            .map(|last| last.saturating_sub(offset_ns))
            .filter(|&b| b > WALL_STEP_BACK_NS);
        self.last_offset_ns = Some(offset_ns);
        back
    }
}

/// Node clock (monotonic) -> ROS time (wall clock).
fn to_wall_ns(mono_ns: u64) -> u64 {
    let (wall, mono) = (wall_clock_ns(), monotonic_ns());
    wall.saturating_sub(mono.saturating_sub(mono_ns))
}

fn header(stamp_ns: u64, frame_id: &str) -> Header {
    Header {
        stamp: Time::from_ns(stamp_ns),
        frame_id: frame_id.to_string(),
    }
}

fn cause_code(c: InterventionCause) -> u8 {
    match c {
        InterventionCause::SteeringOverride
        | InterventionCause::UserInteraction
        | InterventionCause::Torque => Intervention::CAUSE_STEERING,
        InterventionCause::BrakeOverride => Intervention::CAUSE_BRAKE,
        InterventionCause::AccelOverride => Intervention::CAUSE_ACCEL,
        InterventionCause::SystemOverride => Intervention::CAUSE_SYSTEM,
    }
}

fn intervention_msg(r: &InterventionRecord) -> Intervention {
    Intervention {
        header: header(to_wall_ns(r.t_ns), "map"),
        cause: cause_code(r.cause),
        raw_torque: r.raw_torque,
        commanded_angle_rad: r.commanded_angle_rad,
        measured_angle_rad: r.measured_angle_rad,
        speed_m_s: r.speed_m_s.unwrap_or(f64::NAN),
        x_m: r.position_x_m.unwrap_or(f64::NAN),
        y_m: r.position_y_m.unwrap_or(f64::NAN),
    }
}

fn kv(key: &str, value: impl ToString) -> KeyValue {
    KeyValue {
        key: key.to_string(),
        value: value.to_string(),
    }
}

/// `/diagnostics` from one snapshot (level WARN while not engaged and
/// ERROR after watchdog trips or CAN errors in the snapshot).
pub fn diagnostics_msg(d: &Diagnostics) -> DiagnosticArray {
    let level = if d.can_send_errors > 0
        || d.can_bus_errors > 0
        || d.watchdog_trips > 0
        || d.tx_violations > 0
    {
        2
    } else if d.state != crate::pacmod::EngagementState::Engaged {
        1
    } else {
        0
    };
    let p = &d.perception;
    let f = |v: f64| format!("{v:.3}");
    let values = vec![
        kv("engagement_state", format!("{:?}", d.state).to_lowercase()),
        kv("camera_rate_hz", f(d.camera_rate_hz)),
        kv("frames_received", p.frames_received),
        kv("dropped_not_newest", p.dropped_not_newest),
        kv("dropped_stale", p.dropped_stale),
        kv("decode_errors", p.decode_errors),
        kv("inference_errors", p.inference_errors),
        kv("estimates", p.estimates),
        kv("inference_latency_p50_ms", f(d.inference.p50_us / 1e3)),
        kv("inference_latency_p99_ms", f(d.inference.p99_us / 1e3)),
        kv("preprocess_latency_p50_ms", f(d.preprocess.p50_us / 1e3)),
        kv("preprocess_latency_p99_ms", f(d.preprocess.p99_us / 1e3)),
        kv("end_to_end_latency_p50_ms", f(d.end_to_end.p50_us / 1e3)),
        kv("end_to_end_latency_p99_ms", f(d.end_to_end.p99_us / 1e3)),
        kv("end_to_end_latency_max_ms", f(d.end_to_end.max_us / 1e3)),
        // the same over the last `recent_window_s` (60 s): the totals
        // above count from the start and hide drift and recent trouble
        kv("latency_window_s", f(d.recent_window_s)),
        kv(
            "inference_latency_p50_ms_60s",
            f(d.inference_recent.p50_us / 1e3),
        ),
        kv(
            "inference_latency_p99_ms_60s",
            f(d.inference_recent.p99_us / 1e3),
        ),
        kv(
            "preprocess_latency_p50_ms_60s",
            f(d.preprocess_recent.p50_us / 1e3),
        ),
        kv(
            "preprocess_latency_p99_ms_60s",
            f(d.preprocess_recent.p99_us / 1e3),
        ),
        kv(
            "end_to_end_latency_p50_ms_60s",
            f(d.end_to_end_recent.p50_us / 1e3),
        ),
        kv(
            "end_to_end_latency_p99_ms_60s",
            f(d.end_to_end_recent.p99_us / 1e3),
        ),
        kv(
            "end_to_end_latency_max_ms_60s",
            f(d.end_to_end_recent.max_us / 1e3),
        ),
        kv("interventions", d.interventions),
        kv("watchdog_trips", d.watchdog_trips),
        kv("can_send_errors", d.can_send_errors),
        kv("can_bus_errors", d.can_bus_errors),
        kv("can_rx_frames", d.can_rx_frames),
        kv("can_tx_frames", d.can_tx_frames),
        kv("setpoints_limited", d.setpoints_limited),
        kv("tx_violations", d.tx_violations),
        kv("engage_refused", d.engage_refused),
        kv(
            "command_whiteness_deg_s",
            d.command_whiteness_deg_s.map_or("nan".to_string(), f),
        ),
    ];
    DiagnosticArray {
        header: header(to_wall_ns(d.t_ns), ""),
        status: vec![DiagnosticStatus {
            level,
            name: "e2e_steer: node".to_string(),
            message: format!("{:?}", d.state).to_lowercase(),
            hardware_id: "pacmod3".to_string(),
            values,
        }],
    }
}

/// Runs until the channel closes.
pub fn run(mut rx: mpsc::Receiver<NodeOutput>, mut sinks: OutputSinks) -> OutputReport {
    let mut r = OutputReport::default();
    let mut seq = 0u64;
    let mut wall = WallClockWatch::default();
    while let Some(out) = rx.blocking_recv() {
        match out {
            NodeOutput::SteeringCommand(c) => {
                seq += 1;
                let wall = RosTime::from_ns(wall_clock_ns());
                let age_s = c.stamp_ns.age_at(wall) as f64 * 1e-9;
                let msg = SteeringCommand {
                    header: header(c.stamp_ns.ns(), c.frame_id.as_str()),
                    commanded_angle_rad: c.setpoint_rad,
                    model_angle_rad: c.model_angle_rad,
                    engaged: c.engaged,
                    limited: c.limited,
                    frame_age_s: age_s,
                    sequence: seq,
                };
                if sinks.steering.publish(msg).is_ok() {
                    r.commands += 1;
                }
            }
            NodeOutput::Pacmod(PacmodEvent::Intervention(rec)) => {
                r.interventions += 1;
                if let Err(e) = sinks.log.append(&rec) {
                    r.log_errors += 1;
                    tracing::error!(error = %e, "cannot append to the intervention log");
                }
                let _ = sinks.interventions.publish(intervention_msg(&rec));
            }
            NodeOutput::Pacmod(PacmodEvent::Transition {
                from, to, cause, ..
            }) => {
                tracing::info!(?from, ?to, ?cause, "engagement transition");
                let _ = sinks.notifier.status(&format!("{to:?}"));
            }
            NodeOutput::Pacmod(PacmodEvent::EngageRejected { cause, .. }) => {
                tracing::warn!(?cause, "engage request rejected");
            }
            NodeOutput::EngageRefused { why, via, .. } => {
                tracing::warn!(?why, ?via, "engage request refused (node::engage)");
            }
            NodeOutput::Disengaged { cause, .. } => {
                tracing::warn!(?cause, "node disengaged");
            }
            NodeOutput::Diagnostics(d) => {
                r.diagnostics += 1;
                let _ = sinks.diagnostics.publish(diagnostics_msg(&d));
                let _ = sinks.notifier.watchdog();
                if let Some(back_ns) = wall.sample(wall_clock_ns().saturating_sub(monotonic_ns())) {
                    r.wall_clock_steps_back += 1;
                    let back_s = back_ns as f64 * 1e-9;
                    if let Some(n) = &sinks.stop_on_step_back {
                        n.notify_one();
                        tracing::error!(
                            back_s,
                            "the wall clock stepped back: the DDS library's best-effort \
                             subscriptions (camera, pose) receive nothing until it is past \
                             its previous reading (RustDDS 0.15); stopping for a restart \
                             (io.exit_on_wall_clock_step_back; docs/reliability.md)"
                        );
                    } else {
                        tracing::error!(
                            back_s,
                            "the wall clock stepped back: the DDS library's best-effort \
                             subscriptions (camera, pose) receive nothing until it is past \
                             its previous reading (RustDDS 0.15); the node disengages on its \
                             camera timeout; restart it to recover (docs/reliability.md)"
                        );
                    }
                }
            }
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn a_wall_clock_step_back_is_reported_once_and_forward_or_drift_is_not() {
        let mut w = WallClockWatch::default();
        let base = 1_700_000_000 * S;
        assert_eq!(w.sample(base), None, "the first sample");
        // drift and a step forward: nothing
        assert_eq!(w.sample(base + S / 1000), None);
        assert_eq!(w.sample(base + 3600 * S), None);
        // back by less than the threshold (an NTP slew, a small correction)
        assert_eq!(w.sample(base + 3600 * S - S / 2), None);
        // an hour back: reported once, by how much
        let back = w.sample(base - S / 2);
        assert_eq!(back, Some(3600 * S));
        assert_eq!(w.sample(base - S / 2 + S), None, "then on as before");
        // exactly the threshold is not a step
        assert_eq!(w.sample(base - S / 2), None);
    }
}
