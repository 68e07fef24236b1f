//! In-process harness: a PacmodController and a PacmodSim exchanging frames
//! over a zero-latency "bus" with simulated time.

#![allow(dead_code)]

use e2e_steer_core::can::CanFrame;
use e2e_steer_core::pacmod::*;

pub const MS: u64 = 1_000_000;
pub const TICK_NS: u64 = 250_000;

/// One command frame the controller sent.
#[derive(Clone, Copy, Debug)]
pub struct Sent {
    pub t_ns: u64,
    pub msg: Message,
    /// Controller state right after building it.
    pub state: EngagementState,
}

impl Sent {
    pub fn flags(&self) -> CommandFlags {
        match self.msg {
            Message::SteeringCmd(c) => c.flags,
            Message::AccelCmd(c) | Message::BrakeCmd(c) => c.flags,
            Message::ShiftCmd(c) => c.flags,
            Message::TurnCmd(c) => c.flags,
            _ => CommandFlags::default(),
        }
    }

    pub fn steering(&self) -> Option<SteeringCmd> {
        match self.msg {
            Message::SteeringCmd(c) => Some(c),
            _ => None,
        }
    }
}

pub struct Loop {
    pub ctl: PacmodController,
    pub sim: PacmodSim,
    pub codec: Codec,
    pub t_ns: u64,
    pub sent: Vec<Sent>,
    pub events: Vec<PacmodEvent>,
    /// Reports delivered to the controller: (t, frame).
    pub reports: Vec<(u64, CanFrame)>,
}

impl Loop {
    pub fn new(params: PacmodParams, sim: SimParams) -> Self {
        params.validate().unwrap();
        let codec = Codec::new(params.dbc_version);
        Self {
            ctl: PacmodController::new(params, 0),
            sim: PacmodSim::new(sim, 0),
            codec,
            t_ns: 0,
            sent: Vec::new(),
            events: Vec::new(),
            reports: Vec::new(),
        }
    }

    /// Delivers everything due at the current time, both ways.
    pub fn exchange(&mut self) {
        let now = self.t_ns;
        while let Some(f) = self.sim.poll_transmit(now) {
            self.ctl.handle_frame(&f, now);
            self.reports.push((now, f));
        }
        while let Some(f) = self.ctl.poll_transmit(now) {
            let msg = self.codec.decode(&f).expect("controller frames decode");
            self.sent.push(Sent {
                t_ns: now,
                msg,
                state: self.ctl.state(),
            });
            self.sim.handle_frame(&f, now);
        }
        while let Some(e) = self.ctl.poll_event() {
            self.events.push(e);
        }
    }

    /// Runs until `until_ns`, calling `each(self)` every tick before the exchange.
    pub fn run_until(&mut self, until_ns: u64, mut each: impl FnMut(&mut Self)) {
        while self.t_ns < until_ns {
            self.t_ns += TICK_NS;
            each(self);
            self.exchange();
        }
    }

    pub fn interventions(&self) -> Vec<InterventionRecord> {
        self.events
            .iter()
            .filter_map(|e| match e {
                PacmodEvent::Intervention(r) => Some(*r),
                _ => None,
            })
            .collect()
    }

    pub fn transitions(&self) -> Vec<(u64, EngagementState, EngagementState, TransitionCause)> {
        self.events
            .iter()
            .filter_map(|e| match *e {
                PacmodEvent::Transition {
                    t_ns,
                    from,
                    to,
                    cause,
                } => Some((t_ns, from, to, cause)),
                _ => None,
            })
            .collect()
    }

    pub fn steering_sent(&self) -> Vec<(u64, SteeringCmd, EngagementState)> {
        self.sent
            .iter()
            .filter_map(|s| s.steering().map(|c| (s.t_ns, c, s.state)))
            .collect()
    }
}

/// A model setpoint refreshed at ~12 Hz.
pub fn model_at_12hz(l: &mut Loop, angle_rad: impl Fn(u64) -> f64) {
    if l.t_ns % (83 * MS) < TICK_NS {
        let a = angle_rad(l.t_ns);
        l.ctl.set_steering_setpoint(a, l.t_ns);
    }
}
