//! The PACMod cores as [`Endpoint`]s, so that [`super::driver::drive`] runs
//! them on any bus: the node's [`PacmodController`] and the simulated
//! [`PacmodSim`].

use super::bus::BusEvent;
use super::driver::Endpoint;
use super::frame::{CanFrame, TimedFrame};
use crate::pacmod::{
    DisengageRequest, LongitudinalPlant, PacmodController, PacmodEvent, PacmodSim, SimFault,
};

/// Inputs to the node's controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ControllerInput {
    /// The model's steering-wheel angle setpoint.
    Steering {
        angle_rad: f64,
    },
    /// Accelerator and brake pedal ratios.
    Longitudinal {
        accel_pedal: f64,
        brake_pedal: f64,
    },
    /// Vehicle position (map frame) for intervention records.
    Position {
        x_m: f64,
        y_m: f64,
    },
    /// The operator's explicit engage request.
    Engage,
    Disengage(DisengageRequest),
}

impl Endpoint for PacmodController {
    type Input = ControllerInput;
    type Output = PacmodEvent;

    fn handle_frame(&mut self, frame: &TimedFrame, now_ns: u64) {
        PacmodController::handle_frame(self, &frame.frame, now_ns);
    }

    fn handle_bus_event(&mut self, event: &BusEvent, _now_ns: u64) {
        // Interface loss shows up in the controller as missing reports (it
        // disengages on its report timeout); here it is only logged.
        match event {
            BusEvent::InterfaceDown { cause, .. } => tracing::warn!(?cause, "PACMod bus down"),
            BusEvent::InterfaceUp { attempts, .. } => tracing::info!(attempts, "PACMod bus up"),
            BusEvent::Error { error, .. } => tracing::warn!(%error, "PACMod bus error"),
            BusEvent::Frame(_) => {}
        }
    }

    fn handle_input(&mut self, input: ControllerInput, now_ns: u64) {
        match input {
            ControllerInput::Steering { angle_rad } => {
                self.set_steering_setpoint(angle_rad, now_ns)
            }
            ControllerInput::Longitudinal {
                accel_pedal,
                brake_pedal,
            } => self.set_longitudinal(accel_pedal, brake_pedal, now_ns),
            ControllerInput::Position { x_m, y_m } => self.set_position_m(x_m, y_m),
            ControllerInput::Engage => self.request_engage(now_ns),
            ControllerInput::Disengage(why) => self.request_disengage(why, now_ns),
        }
    }

    fn handle_timeout(&mut self, _now_ns: u64) {
        // timeouts are evaluated inside poll_transmit, which the driver
        // calls right after this
    }

    fn poll_transmit(&mut self, now_ns: u64) -> Option<CanFrame> {
        PacmodController::poll_transmit(self, now_ns)
    }

    fn poll_output(&mut self) -> Option<PacmodEvent> {
        self.poll_event()
    }

    fn next_deadline(&self) -> Option<u64> {
        Some(self.next_deadline_ns())
    }
}

/// Inputs to the simulated PACMod (test / HIL scripts).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SimInput {
    /// The driver applies `raw` torque for `duration_ns`.
    DriverTorque {
        raw: f64,
        duration_ns: u64,
    },
    InjectFault(SimFault),
    ClearFault(SimFault),
    /// Put the wheel at an angle (as if turned by hand).
    SetWheel {
        angle_rad: f64,
    },
}

impl<P: LongitudinalPlant> Endpoint for PacmodSim<P> {
    type Input = SimInput;
    type Output = ();

    fn handle_frame(&mut self, frame: &TimedFrame, now_ns: u64) {
        PacmodSim::handle_frame(self, &frame.frame, now_ns);
    }

    fn handle_input(&mut self, input: SimInput, now_ns: u64) {
        match input {
            SimInput::DriverTorque { raw, duration_ns } => {
                self.apply_driver_torque(raw, duration_ns, now_ns)
            }
            SimInput::InjectFault(f) => self.inject_fault(f, now_ns),
            SimInput::ClearFault(f) => self.clear_fault(f, now_ns),
            SimInput::SetWheel { angle_rad } => self.set_wheel_angle_rad(angle_rad),
        }
    }

    fn handle_timeout(&mut self, _now_ns: u64) {}

    fn poll_transmit(&mut self, now_ns: u64) -> Option<CanFrame> {
        PacmodSim::poll_transmit(self, now_ns)
    }

    fn next_deadline(&self) -> Option<u64> {
        Some(self.next_deadline_ns())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::clock::{Clock, MonotonicClock};
    use crate::can::driver::{drive, DriveIo};
    use crate::can::inproc::InProcHub;
    use crate::pacmod::{EngagementState, PacmodParams, SimParams};
    use std::time::Duration;
    use tokio::sync::mpsc;

    /// Controller and simulator over the in-process bus: engage works and
    /// the sim sees enabled commands (the VM test does the full scenario
    /// over vcan0).
    #[tokio::test]
    async fn controller_engages_the_simulator_in_process() {
        let clock = MonotonicClock;
        let hub = InProcHub::new(clock);
        let mut node_bus = hub.endpoint(256);
        let mut sim_bus = hub.endpoint(256);
        let now = clock.now_ns();
        let mut ctl = PacmodController::new(PacmodParams::default(), now);
        let mut sim = PacmodSim::new(SimParams::default(), now);
        let (in_tx, in_rx) = mpsc::channel(16);
        let (ev_tx, mut ev_rx) = mpsc::channel(64);
        let script = async move {
            for i in 0..20 {
                in_tx
                    .send(ControllerInput::Steering { angle_rad: 0.1 })
                    .await
                    .unwrap();
                if i == 3 {
                    in_tx.send(ControllerInput::Engage).await.unwrap();
                }
                tokio::time::sleep(Duration::from_millis(30)).await;
            }
        };
        let (_, rn, rs) = tokio::join!(
            script,
            drive(
                &mut node_bus,
                &mut ctl,
                &clock,
                DriveIo {
                    inputs: Some(in_rx),
                    outputs: Some(ev_tx)
                },
                tokio::time::sleep(Duration::from_millis(600))
            ),
            drive(
                &mut sim_bus,
                &mut sim,
                &clock,
                DriveIo::default(),
                tokio::time::sleep(Duration::from_millis(600))
            ),
        );
        assert!(rn.frames_out > 10 && rs.frames_out > 10, "{rn:?} {rs:?}");
        assert_eq!(ctl.state(), EngagementState::Engaged, "events: {:?}", {
            let mut v = vec![];
            while let Ok(e) = ev_rx.try_recv() {
                v.push(e);
            }
            v
        });
        assert!(sim.steering_enabled());
        assert_eq!(sim.counters().enable_edges, 1);
        let mut engaged = false;
        while let Ok(e) = ev_rx.try_recv() {
            if let PacmodEvent::Transition {
                to: EngagementState::Engaged,
                ..
            } = e
            {
                engaged = true;
            }
        }
        assert!(engaged);
    }
}
