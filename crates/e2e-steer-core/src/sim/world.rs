//! The HIL world: the simulated Lexus on a track, its PACMod, the safety
//! driver (or the VISTA protocol), the fault schedule, and what a run
//! records. Sans-IO: [`HilWorld`] is a CAN [`Endpoint`] — the node's
//! commands in, the PACMod's reports out — whose outputs are the camera
//! captures, poses and engage requests the harness delivers to the node.
//! The in-process harness drives it on a simulated clock, the real-time
//! harness on SocketCAN with the wall clock; the world is the same.
//!
//! Physics between events, in steps of at most [`STEP_NS`]: the PACMod's
//! actuator and the longitudinal plant ([`PacmodSim::advance_to`]), then
//! the kinematic bicycle with the resulting wheel angle and speed, then
//! the projection onto the leg's expert line (offset, heading error) and,
//! with the VISTA protocol, the crash check: a crash is the first step at
//! which |offset| exceeds the threshold; the car is then put back on the
//! line `skip_s` of expert driving further on.

use super::driver::{DriverParams, DriverView, SafetyDriver};
use super::line::wrap_pi;
use super::oracle::pure_pursuit_wheel;
use super::record::{LegInfo, ReportSample, RunEvent, RunRecord, WorldSample};
use super::track::Track;
use super::vehicle::{Bicycle, Pose};
use crate::can::{CanFrame, Endpoint, TimedFrame};
use crate::pacmod::sim::LongitudinalPlant as _;
use crate::pacmod::{Codec, Message, PacmodSim, SimFault, SimParams};
use crate::speed::{LongitudinalPlant, PlantParams};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Longest physics step, ns.
pub const STEP_NS: u64 = 1_000_000;
/// The driver / operator looks and acts every 10 ms.
const DRIVER_PERIOD_NS: u64 = 10_000_000;

fn s_ns(s: f64) -> u64 {
    (s.max(0.0) * 1e9).round() as u64
}

/// The longitudinal plant with the human's foot: while the PACMod drives
/// neither pedal (the node's speed control is not engaged), the human
/// holds `human_target_m_s` with a proportional pedal.
#[derive(Clone, Debug)]
pub struct HumanPlant {
    pub inner: LongitudinalPlant,
    pub human_target_m_s: f64,
}

impl crate::pacmod::sim::LongitudinalPlant for HumanPlant {
    fn step(&mut self, accel: Option<f64>, brake: Option<f64>, dt_s: f64) {
        match (accel, brake) {
            (None, None) => {
                let e = self.human_target_m_s - self.inner.speed_m_s();
                let (a, b) = if e >= 0.0 {
                    ((0.3 * e + 0.1).min(1.0), 0.0)
                } else {
                    (0.0, (-0.25 * e).min(1.0))
                };
                self.inner.step(a, b, dt_s);
            }
            (a, b) => self.inner.step(a.unwrap_or(0.0), b.unwrap_or(0.0), dt_s),
        }
    }

    fn speed_m_s(&self) -> f64 {
        self.inner.speed_m_s()
    }
}

/// How a run is scored and who watches the car.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    /// The on-car protocol: a safety driver takes over and re-engages.
    #[default]
    Driver,
    /// VISTA: no driver; a crash restarts the car further on.
    Vista,
}

/// The VISTA protocol's constants (closed-loop-evaluation facts).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VistaParams {
    /// Crash: |offset| from the expert line over this, m (half of a 4 m road).
    pub crash_offset_m: f64,
    /// Restart this much expert driving time further on, s.
    pub skip_s: f64,
    /// Should the node disengage, the operator re-engages after this, s.
    pub reengage_delay_s: f64,
}

impl Default for VistaParams {
    fn default() -> Self {
        Self {
            crash_offset_m: 2.0,
            skip_s: 2.0,
            reengage_delay_s: 1.0,
        }
    }
}

/// A fault the schedule injects.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FaultKind {
    /// No camera frames for `duration_s`.
    CameraStall { duration_s: f64 },
    /// The next `count` frames carry corrupt JPEG data.
    CorruptFrames { count: u32 },
    /// The CAN bus loses every frame, both ways, for `duration_s`.
    CanLoss { duration_s: f64 },
    /// A PACMod fault for `duration_s`.
    PacmodFault { fault: SimFault, duration_s: f64 },
    /// Driver torque `raw` for `duration_s` (on top of the driver model's).
    DriverTorque { raw: f64, duration_s: f64 },
    /// The wall clock of the computer the node and the camera driver share
    /// steps by `step_s` (an NTP or PTP step, an operator's `date -s`): the
    /// world says so ([`WorldOutput::WallClockStep`]) and the harness steps
    /// it, the real one in real time, the simulated one in `--fast`. The
    /// node runs on the monotonic clock; the camera's stamps step with it.
    WallClockStep { step_s: f64 },
}

impl FaultKind {
    /// How long the fault lasts (none: it is one event).
    pub fn duration_s(&self) -> Option<f64> {
        match *self {
            Self::CameraStall { duration_s }
            | Self::CanLoss { duration_s }
            | Self::PacmodFault { duration_s, .. }
            | Self::DriverTorque { duration_s, .. } => Some(duration_s),
            Self::CorruptFrames { .. } | Self::WallClockStep { .. } => None,
        }
    }
}

/// A fault at a time (s after the start of the run).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaultEvent {
    pub at_s: f64,
    /// From `at_s` on, wait until the PACMod has reported steering enabled
    /// for this long without a break, and start the fault then (its
    /// duration runs from there): a fault that must find the node engaged,
    /// however long its start took. It never starts if that never holds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub after_engaged_s: Option<f64>,
    #[serde(flatten)]
    pub kind: FaultKind,
}

/// Everything about the world of a run besides its tracks.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldParams {
    pub protocol: Protocol,
    pub driver: DriverParams,
    pub vista: VistaParams,
    pub pacmod: SimParams,
    pub plant: PlantParams,
    pub camera_period_ns: u64,
    pub camera_forward_m: f64,
    pub pose_period_ns: u64,
    /// The fraction of the expert's speed the human holds (and starts at).
    pub speed_fraction: f64,
    /// The operator's first engage, s after the start of each leg.
    pub first_engage_s: f64,
    pub faults: Vec<FaultEvent>,
}

impl Default for WorldParams {
    fn default() -> Self {
        Self {
            protocol: Protocol::Driver,
            driver: DriverParams::default(),
            vista: VistaParams::default(),
            pacmod: SimParams::default(),
            plant: PlantParams::default(),
            camera_period_ns: 33_333_333,
            camera_forward_m: 1.9,
            pose_period_ns: 20_000_000,
            speed_fraction: 0.8,
            first_engage_s: 1.0,
            faults: Vec::new(),
        }
    }
}

/// A frame the camera captured: render it from `pose` (and deliver it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Capture {
    pub frame: u64,
    pub t_ns: u64,
    pub leg: usize,
    pub pose: Pose,
    pub s_m: f64,
    pub speed_m_s: f64,
    /// The schedule corrupts this frame's data.
    pub corrupt: bool,
}

/// What the world asks the harness to deliver to the node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WorldOutput {
    Capture(Capture),
    /// `/current_pose` at `t_ns`.
    Pose {
        t_ns: u64,
        pose: Pose,
    },
    /// The operator's engage (`true`) / disengage request.
    Engage(bool),
    /// The shared wall clock steps by `step_ns` now (`faults:
    /// wall_clock_step`).
    WallClockStep {
        step_ns: i64,
    },
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Pending {
    Start(usize),
    End(usize),
}

/// The world (see the module documentation).
pub struct HilWorld {
    p: WorldParams,
    legs: Vec<Track>,
    leg: usize,
    car: Bicycle,
    sim: PacmodSim<HumanPlant>,
    codec: Codec,
    driver: SafetyDriver,
    t_ns: u64,
    leg_start_ns: u64,
    s_m: f64,
    offset_m: f64,
    heading_err_rad: f64,
    next_capture_ns: u64,
    next_pose_ns: u64,
    next_driver_ns: u64,
    frame: u64,
    faults: Vec<(u64, usize, bool)>,
    next_fault: usize,
    /// Faults waiting for the node to be engaged: (earliest start, index,
    /// engaged time needed).
    waiting: Vec<(u64, usize, u64)>,
    enabled_since: Option<u64>,
    camera_stall_until: u64,
    corrupt_left: u32,
    can_loss_until: u64,
    scripted_torque: (f64, u64),
    driver_torque: f64,
    outputs: VecDeque<WorldOutput>,
    record: RunRecord,
    was_enabled: bool,
    above_crash: bool,
    operator_engage_at: Option<u64>,
    finished: bool,
    can_dropped: u64,
}

impl HilWorld {
    /// A world that drives `legs` in order (each from its start), from `now_ns`.
    pub fn new(p: WorldParams, legs: Vec<(Track, usize)>, now_ns: u64) -> Self {
        let mut faults: Vec<(u64, usize, bool)> = Vec::new();
        let mut waiting = Vec::new();
        for (i, f) in p.faults.iter().enumerate() {
            let at = now_ns + s_ns(f.at_s);
            if let Some(hold) = f.after_engaged_s {
                waiting.push((at, i, s_ns(hold)));
                continue;
            }
            faults.push((at, i, true));
            if let Some(d) = f.kind.duration_s() {
                faults.push((at + s_ns(d), i, false));
            }
        }
        faults.sort();
        let leg_info = legs
            .iter()
            .map(|(t, lap)| LegInfo {
                direction: t.direction,
                lap: *lap,
                start_s_m: t.start_s_m(),
                end_s_m: t.end_s_m(),
                side_roads: t.side_roads().to_vec(),
            })
            .collect();
        let tracks: Vec<Track> = legs.into_iter().map(|(t, _)| t).collect();
        let plant = HumanPlant {
            inner: LongitudinalPlant::new(p.plant, 0.0),
            human_target_m_s: 0.0,
        };
        let sim = PacmodSim::with_plant(p.pacmod.clone(), plant, now_ns);
        let codec = Codec::new(p.pacmod.dbc_version);
        let driver = SafetyDriver::new(p.driver);
        let mut w = Self {
            legs: tracks,
            leg: 0,
            car: Bicycle::new(Pose {
                x_m: 0.0,
                y_m: 0.0,
                yaw_rad: 0.0,
            }),
            sim,
            codec,
            driver,
            t_ns: now_ns,
            leg_start_ns: now_ns,
            s_m: 0.0,
            offset_m: 0.0,
            heading_err_rad: 0.0,
            next_capture_ns: now_ns,
            next_pose_ns: now_ns,
            next_driver_ns: now_ns,
            frame: 0,
            faults,
            next_fault: 0,
            waiting,
            enabled_since: None,
            camera_stall_until: 0,
            corrupt_left: 0,
            can_loss_until: 0,
            scripted_torque: (0.0, 0),
            driver_torque: 0.0,
            outputs: VecDeque::new(),
            record: RunRecord {
                legs: leg_info,
                start_ns: now_ns,
                end_ns: now_ns,
                ..RunRecord::default()
            },
            was_enabled: false,
            above_crash: false,
            operator_engage_at: None,
            finished: false,
            can_dropped: 0,
            p,
        };
        if w.legs.is_empty() {
            w.finished = true;
        } else {
            w.start_leg(0, now_ns);
        }
        w
    }

    pub fn params(&self) -> &WorldParams {
        &self.p
    }
    /// The track of the leg being driven.
    pub fn track(&self) -> &Track {
        &self.legs[self.leg.min(self.legs.len().saturating_sub(1))]
    }
    pub fn tracks(&self) -> &[Track] {
        &self.legs
    }
    pub fn leg(&self) -> usize {
        self.leg
    }
    pub fn pose(&self) -> Pose {
        self.car.pose
    }
    pub fn s_m(&self) -> f64 {
        self.s_m
    }
    pub fn offset_m(&self) -> f64 {
        self.offset_m
    }
    pub fn speed_m_s(&self) -> f64 {
        self.sim.plant().speed_m_s()
    }
    pub fn pacmod(&self) -> &PacmodSim<HumanPlant> {
        &self.sim
    }
    /// Every leg driven to its end.
    pub fn finished(&self) -> bool {
        self.finished
    }
    /// Frames dropped by a CAN-loss fault.
    pub fn can_dropped(&self) -> u64 {
        self.can_dropped
    }
    pub fn record(&self) -> &RunRecord {
        &self.record
    }
    /// The record, for the harness to add what it observed of the node.
    pub fn record_mut(&mut self) -> &mut RunRecord {
        &mut self.record
    }
    /// Ends the run at `now_ns` and hands the record over.
    pub fn into_record(mut self, now_ns: u64) -> RunRecord {
        self.record.end_ns = now_ns.max(self.t_ns);
        self.record
    }

    fn place(&mut self, s_m: f64) {
        let track = &self.legs[self.leg];
        let p = track.expert().at(s_m);
        self.car.pose = Pose {
            x_m: p.x_m,
            y_m: p.y_m,
            yaw_rad: wrap_pi(p.heading_rad),
        };
        self.sim.set_wheel_angle_rad(track.expert_steer_rad(s_m));
        self.s_m = s_m;
        self.offset_m = 0.0;
        self.heading_err_rad = 0.0;
        self.above_crash = false;
    }

    fn start_leg(&mut self, leg: usize, now_ns: u64) {
        self.leg = leg;
        self.leg_start_ns = now_ns;
        let start = self.legs[leg].start_s_m();
        self.place(start);
        let v = self.p.speed_fraction * self.legs[leg].expert_speed_m_s(start);
        *self.sim.plant_mut() = HumanPlant {
            inner: LongitudinalPlant::new(self.p.plant, v),
            human_target_m_s: v,
        };
        let first = now_ns + s_ns(self.p.first_engage_s);
        self.driver = SafetyDriver::with_first_engage(self.p.driver, first);
        self.operator_engage_at = Some(first);
        let t = &self.legs[leg];
        self.record.events.push(RunEvent::LegStart {
            t_ns: now_ns,
            leg,
            direction: t.direction,
            lap: self.record.legs.get(leg).map_or(0, |l| l.lap),
            s_m: start,
        });
    }

    /// Integrates the world up to `now_ns`.
    fn advance(&mut self, now_ns: u64) {
        while self.t_ns < now_ns && !self.finished {
            let t = (self.t_ns + STEP_NS).min(now_ns);
            let h_s = (t - self.t_ns) as f64 * 1e-9;
            self.sim.advance_to(t);
            let wheel = self.sim.wheel_angle_rad();
            let v = self.sim.plant().speed_m_s();
            self.car.step(wheel, v, h_s);
            self.t_ns = t;
            self.project();
            self.sync_enabled(t);
            if let Some(pending) = self.check_leg(t) {
                self.handle_pending(pending, t);
                continue;
            }
            if self.p.protocol == Protocol::Vista {
                self.check_crash(t);
            }
        }
        self.sim.advance_to(now_ns.max(self.t_ns));
    }

    fn project(&mut self) {
        let track = &self.legs[self.leg];
        let pose = self.car.pose;
        let pr = track
            .expert()
            .project(pose.x_m, pose.y_m, Some((self.s_m, 8.0)));
        self.s_m = pr.s_m;
        self.offset_m = pr.offset_m;
        self.heading_err_rad = wrap_pi(pose.yaw_rad - pr.heading_rad);
        let v = self.p.speed_fraction * track.expert_speed_m_s(pr.s_m);
        self.sim.plant_mut().human_target_m_s = v;
    }

    fn check_leg(&self, _t: u64) -> Option<Pending> {
        let track = &self.legs[self.leg];
        if self.s_m >= track.end_s_m() {
            if self.leg + 1 < self.legs.len() {
                Some(Pending::Start(self.leg + 1))
            } else {
                Some(Pending::End(self.leg))
            }
        } else {
            None
        }
    }

    fn handle_pending(&mut self, p: Pending, t: u64) {
        self.record.events.push(RunEvent::LegEnd {
            t_ns: t,
            leg: self.leg,
            s_m: self.s_m,
        });
        // the operator takes the car out of autonomy at the end of a leg
        self.outputs.push_back(WorldOutput::Engage(false));
        self.record.events.push(RunEvent::EngageRequest {
            t_ns: t,
            engage: false,
        });
        match p {
            Pending::Start(leg) => self.start_leg(leg, t),
            Pending::End(_) => self.finished = true,
        }
    }

    fn check_crash(&mut self, t: u64) {
        let lim = self.p.vista.crash_offset_m;
        let over = self.offset_m.abs() > lim;
        if over && !self.above_crash {
            let from = self.s_m;
            self.record.events.push(RunEvent::Crash {
                t_ns: t,
                leg: self.leg,
                s_m: from,
                offset_m: self.offset_m,
            });
            // skip_s of expert driving from the place of the crash
            let track = &self.legs[self.leg];
            let mut s = from;
            let dt = 0.01;
            let n = (self.p.vista.skip_s / dt).round() as usize;
            for _ in 0..n {
                s += track.expert_speed_m_s(s).max(0.5) * dt;
            }
            let to = s.min(track.end_s_m());
            self.place(to);
            self.record.events.push(RunEvent::Restart {
                t_ns: t,
                leg: self.leg,
                from_s_m: from,
                to_s_m: to,
            });
        } else {
            self.above_crash = over;
        }
    }

    fn sync_enabled(&mut self, t: u64) {
        let en = self.sim.steering_enabled();
        if en != self.was_enabled {
            self.record.events.push(RunEvent::SteeringEnabled {
                t_ns: t,
                leg: self.leg,
                s_m: self.s_m,
                enabled: en,
            });
            self.was_enabled = en;
            self.enabled_since = en.then_some(t);
        }
    }

    /// When the first waiting fault may start: its time, once the node has
    /// been engaged long enough (none while it is not engaged).
    fn waiting_start(&self) -> Option<(usize, u64)> {
        let since = self.enabled_since?;
        self.waiting
            .iter()
            .enumerate()
            .map(|(k, &(at, _, hold))| (k, at.max(since.saturating_add(hold))))
            .min_by_key(|&(_, t)| t)
    }

    /// Starts the waiting faults whose conditions hold at `now`, and
    /// schedules their ends.
    fn start_waiting(&mut self, now: u64) {
        while let Some((k, t)) = self.waiting_start() {
            if t > now {
                break;
            }
            let (_, i, _) = self.waiting.remove(k);
            self.apply_fault(i, true, now);
            let end = self.p.faults.get(i).and_then(|f| f.kind.duration_s());
            if let Some(d) = end {
                let at = now + s_ns(d);
                let rest = &self.faults[self.next_fault..];
                let pos = self.next_fault + rest.partition_point(|e| *e <= (at, i, false));
                self.faults.insert(pos, (at, i, false));
            }
        }
    }

    /// Everything due at or before `now` (the world is at `now`).
    fn due(&mut self, now: u64) {
        while self.next_fault < self.faults.len() && self.faults[self.next_fault].0 <= now {
            let (_, i, start) = self.faults[self.next_fault];
            self.next_fault += 1;
            self.apply_fault(i, start, now);
        }
        self.start_waiting(now);
        if self.finished {
            return;
        }
        if now >= self.next_driver_ns {
            self.next_driver_ns = now + DRIVER_PERIOD_NS;
            self.driver_tick(now);
        }
        if now >= self.next_pose_ns {
            self.next_pose_ns += self.p.pose_period_ns.max(1);
            if self.next_pose_ns <= now {
                self.next_pose_ns = now + self.p.pose_period_ns.max(1);
            }
            self.outputs.push_back(WorldOutput::Pose {
                t_ns: now,
                pose: self.car.pose,
            });
        }
        if now >= self.next_capture_ns {
            self.next_capture_ns += self.p.camera_period_ns.max(1);
            if self.next_capture_ns <= now {
                self.next_capture_ns = now + self.p.camera_period_ns.max(1);
            }
            self.capture(now);
        }
    }

    fn capture(&mut self, now: u64) {
        let track = &self.legs[self.leg];
        let frame = self.frame;
        self.frame += 1;
        self.record.samples.push(WorldSample {
            t_ns: now,
            frame,
            leg: self.leg,
            s_m: self.s_m,
            offset_m: self.offset_m,
            heading_err_rad: self.heading_err_rad,
            x_m: self.car.pose.x_m,
            y_m: self.car.pose.y_m,
            yaw_rad: self.car.pose.yaw_rad,
            speed_m_s: self.sim.plant().speed_m_s(),
            wheel_rad: self.sim.wheel_angle_rad(),
            autonomous: self.sim.steering_enabled(),
            expert_steer_rad: track.expert_steer_rad(self.s_m),
            expert_speed_m_s: track.expert_speed_m_s(self.s_m),
            odometer_m: self.car.odometer_m,
        });
        if now < self.camera_stall_until {
            self.record.drops.stalled += 1;
            return;
        }
        let corrupt = self.corrupt_left > 0;
        if corrupt {
            self.corrupt_left -= 1;
            self.record.drops.corrupted += 1;
        }
        self.record.drops.frames_sent += 1;
        self.outputs.push_back(WorldOutput::Capture(Capture {
            frame,
            t_ns: now,
            leg: self.leg,
            pose: self.car.pose,
            s_m: self.s_m,
            speed_m_s: self.sim.plant().speed_m_s(),
            corrupt,
        }));
    }

    fn driver_tick(&mut self, now: u64) {
        let autonomous = self.sim.steering_enabled();
        match self.p.protocol {
            Protocol::Driver => {
                let track = &self.legs[self.leg];
                let v = self.sim.plant().speed_m_s();
                let d = self.p.driver;
                let ld = d.lookahead_min_m + d.lookahead_s * v;
                let (right, left) = track.road_edges_m();
                let view = DriverView {
                    autonomous,
                    offset_m: self.offset_m,
                    heading_err_rad: self.heading_err_rad,
                    speed_m_s: v,
                    wheel_rad: self.sim.wheel_angle_rad(),
                    wanted_wheel_rad: pure_pursuit_wheel(track, &self.car.pose, self.s_m, ld),
                    edge_m: if self.offset_m >= 0.0 { left } else { right },
                };
                let act = self.driver.step(&view, now);
                if let Some(reason) = act.takeover {
                    self.record.events.push(RunEvent::Takeover {
                        t_ns: now,
                        leg: self.leg,
                        s_m: self.s_m,
                        offset_m: self.offset_m,
                        reason,
                    });
                }
                if act.engage {
                    self.request_engage(now);
                }
                self.driver_torque = act.torque_raw;
            }
            Protocol::Vista => {
                // the operator: engages at the start and after any disengage
                match self.operator_engage_at {
                    Some(at) if now >= at && !autonomous => {
                        self.request_engage(now);
                        self.operator_engage_at = Some(now + s_ns(1.5));
                    }
                    Some(_) if autonomous => self.operator_engage_at = None,
                    None if !autonomous => {
                        self.operator_engage_at = Some(now + s_ns(self.p.vista.reengage_delay_s));
                    }
                    _ => {}
                }
                self.driver_torque = 0.0;
            }
        }
        self.apply_torque(now);
    }

    fn request_engage(&mut self, now: u64) {
        self.outputs.push_back(WorldOutput::Engage(true));
        self.record.events.push(RunEvent::EngageRequest {
            t_ns: now,
            engage: true,
        });
    }

    fn apply_torque(&mut self, now: u64) {
        let scripted = if now < self.scripted_torque.1 {
            self.scripted_torque.0
        } else {
            0.0
        };
        let raw = self.driver_torque + scripted;
        self.sim.apply_driver_torque(raw, 2 * DRIVER_PERIOD_NS, now);
    }

    fn apply_fault(&mut self, i: usize, start: bool, now: u64) {
        let Some(f) = self.p.faults.get(i).cloned() else {
            return;
        };
        let what = match &f.kind {
            FaultKind::CameraStall { .. } => "camera_stall".to_string(),
            FaultKind::CorruptFrames { count } => format!("corrupt_frames x{count}"),
            FaultKind::CanLoss { .. } => "can_loss".to_string(),
            FaultKind::PacmodFault { fault, .. } => format!("pacmod_fault {fault:?}"),
            FaultKind::DriverTorque { raw, .. } => format!("driver_torque {raw}"),
            FaultKind::WallClockStep { step_s } => format!("wall_clock_step {step_s:+} s"),
        };
        self.record.events.push(RunEvent::Fault {
            t_ns: now,
            what,
            active: start,
        });
        match f.kind {
            FaultKind::CameraStall { duration_s } if start => {
                self.camera_stall_until = now + s_ns(duration_s);
            }
            FaultKind::CorruptFrames { count } => self.corrupt_left += count,
            FaultKind::CanLoss { duration_s } if start => {
                self.can_loss_until = now + s_ns(duration_s);
            }
            FaultKind::PacmodFault { fault, .. } => {
                if start {
                    self.sim.inject_fault(fault, now);
                } else {
                    self.sim.clear_fault(fault, now);
                }
            }
            FaultKind::DriverTorque { raw, duration_s } if start => {
                self.scripted_torque = (raw, now + s_ns(duration_s));
                self.apply_torque(now);
            }
            FaultKind::DriverTorque { .. } => {
                self.scripted_torque = (0.0, 0);
                self.apply_torque(now);
            }
            FaultKind::WallClockStep { step_s } => {
                self.outputs.push_back(WorldOutput::WallClockStep {
                    step_ns: (step_s * 1e9).round() as i64,
                });
            }
            _ => {}
        }
        self.sync_enabled(now);
    }

    fn can_lost(&self, now: u64) -> bool {
        now < self.can_loss_until
    }
}

impl Endpoint for HilWorld {
    type Input = ();
    type Output = WorldOutput;

    fn handle_frame(&mut self, frame: &TimedFrame, now_ns: u64) {
        self.advance(now_ns);
        if self.can_lost(now_ns) {
            self.can_dropped += 1;
            return;
        }
        self.sim.handle_frame(&frame.frame, now_ns);
        self.sync_enabled(now_ns);
    }

    fn handle_timeout(&mut self, now_ns: u64) {
        self.advance(now_ns);
        self.due(now_ns);
    }

    fn poll_transmit(&mut self, now_ns: u64) -> Option<CanFrame> {
        self.advance(now_ns);
        loop {
            let f = self.sim.poll_transmit(now_ns)?;
            if self.can_lost(now_ns) {
                self.can_dropped += 1;
                continue;
            }
            if let Ok(Message::SteeringRpt(r)) = self.codec.decode(&f) {
                self.record.reports.push(ReportSample {
                    t_ns: now_ns,
                    wheel_rad: r.output_value_rad,
                    enabled: r.status.enabled,
                });
            }
            return Some(f);
        }
    }

    fn poll_output(&mut self) -> Option<WorldOutput> {
        self.outputs.pop_front()
    }

    fn next_deadline(&self) -> Option<u64> {
        if self.finished {
            return Some(self.sim.next_deadline_ns());
        }
        let mut t = self
            .sim
            .next_deadline_ns()
            .min(self.next_capture_ns)
            .min(self.next_pose_ns)
            .min(self.next_driver_ns);
        if let Some(f) = self.faults.get(self.next_fault) {
            t = t.min(f.0);
        }
        if let Some((_, w)) = self.waiting_start() {
            t = t.min(w);
        }
        Some(t.max(self.t_ns))
    }

    fn is_finished(&self) -> bool {
        self.finished
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::generator::{generate, GeneratorOptions};
    use crate::sim::track::Direction;

    #[test]
    fn a_car_left_alone_drifts_off_and_vista_restarts_it() {
        let road = generate(&GeneratorOptions {
            length_m: 400.0,
            ..Default::default()
        })
        .unwrap();
        let track = road.track(Direction::Forward).unwrap();
        let p = WorldParams {
            protocol: Protocol::Vista,
            ..WorldParams::default()
        };
        let mut w = HilWorld::new(p, vec![(track, 0)], 0);
        // no node: the PACMod never enables; the wheel stays where it was put
        w.sim.set_wheel_angle_rad(1.0);
        let mut t = 0;
        while !w.finished() && t < 200_000_000_000 {
            t = w.next_deadline().unwrap_or(t + STEP_NS).max(t + 1);
            w.handle_timeout(t);
            while w.poll_transmit(t).is_some() {}
            while w.poll_output().is_some() {}
        }
        let crashes: Vec<_> = w
            .record()
            .events
            .iter()
            .filter(|e| matches!(e, RunEvent::Crash { .. }))
            .collect();
        assert!(!crashes.is_empty());
        for e in &w.record().events {
            if let RunEvent::Crash { offset_m, .. } = e {
                assert!(offset_m.abs() > 2.0 && offset_m.abs() < 2.05, "{offset_m}");
            }
        }
    }

    /// Runs a world without a node for `until_ns`, collecting its outputs.
    fn drive_alone(w: &mut HilWorld, until_ns: u64) -> Vec<WorldOutput> {
        let mut outs = Vec::new();
        let mut t = 0;
        while !w.finished() {
            t = w.next_deadline().unwrap_or(t + STEP_NS).max(t + 1);
            if t >= until_ns {
                break;
            }
            w.handle_timeout(t);
            while w.poll_transmit(t).is_some() {}
            while let Some(o) = w.poll_output() {
                outs.push(o);
            }
        }
        outs
    }

    #[test]
    fn the_camera_poses_and_faults_keep_their_schedule_and_the_human_keeps_the_lane() {
        let road = generate(&GeneratorOptions {
            length_m: 400.0,
            ..Default::default()
        })
        .unwrap();
        let track = road.track(Direction::Reverse).unwrap();
        let p = WorldParams {
            faults: vec![
                FaultEvent {
                    at_s: 2.0,
                    after_engaged_s: None,
                    kind: FaultKind::CameraStall { duration_s: 1.0 },
                },
                FaultEvent {
                    at_s: 5.0,
                    after_engaged_s: None,
                    kind: FaultKind::CorruptFrames { count: 3 },
                },
            ],
            // the driver drives by hand all the while (no node to engage)
            first_engage_s: 100.0,
            ..WorldParams::default()
        };
        let mut w = HilWorld::new(p, vec![(track, 0)], 0);
        let outs = drive_alone(&mut w, 10_000_000_000);
        let caps: Vec<&Capture> = outs
            .iter()
            .filter_map(|o| match o {
                WorldOutput::Capture(c) => Some(c),
                _ => None,
            })
            .collect();
        let poses = outs
            .iter()
            .filter(|o| matches!(o, WorldOutput::Pose { .. }))
            .count();
        // 30 Hz for 10 s, less the 1 s stall; poses at 50 Hz
        let period = WorldParams::default().camera_period_ns;
        let n_in = |a: u64, b: u64| {
            (0..400u64)
                .filter(|k| (a..b).contains(&(k * period)))
                .count()
        };
        let rec = w.record();
        assert_eq!(rec.samples.len(), n_in(0, 10_000_000_000));
        assert_eq!(
            rec.drops.stalled as usize,
            n_in(2_000_000_000, 3_000_000_000)
        );
        assert_eq!(rec.drops.stalled, 30);
        assert_eq!(caps.len(), rec.samples.len() - 30);
        assert!((499..=501).contains(&poses), "{poses}");
        assert!(caps
            .iter()
            .all(|c| c.t_ns < 2_000_000_000 || c.t_ns >= 3_000_000_000));
        let corrupt: Vec<u64> = caps.iter().filter(|c| c.corrupt).map(|c| c.frame).collect();
        assert_eq!(corrupt.len(), 3);
        assert!(caps.windows(2).all(|p| p[1].frame > p[0].frame));
        // by hand: the human holds the line at the expert's speed share
        assert!(!outs.iter().any(|o| matches!(o, WorldOutput::Engage(true))));
        assert!(rec.samples.iter().all(|x| !x.autonomous));
        let worst = rec
            .samples
            .iter()
            .map(|x| x.offset_m.abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.5, "the human drifts {worst} m");
        let last = rec.samples.last().unwrap();
        assert!(
            (last.speed_m_s - 0.8 * last.expert_speed_m_s).abs() < 1.0,
            "{} m/s vs 0.8 x {}",
            last.speed_m_s,
            last.expert_speed_m_s
        );
    }
}
