//! The PACMod cores as [`Endpoint`]s, so that any driver loop (the
//! adapters' `drive`, replay, the HIL harness) runs them on any bus: the
//! node's [`PacmodController`] and the simulated [`PacmodSim`].

use crate::can::{BusEvent, CanFrame, Endpoint, TimedFrame};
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
        let _ = PacmodController::handle_frame(self, &frame.frame, now_ns);
    }

    fn handle_bus_event(&mut self, event: &BusEvent, _now_ns: u64) {
        // The bare controller (the CLI's endpoint): interface loss shows up
        // as missing reports (it disengages on its report timeout); here it
        // is only logged. The node's `ControlCore` disengages on it at once.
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
