//! The hardware-in-the-loop harness (`e2e-steer hil`): the node steers a
//! simulated Lexus on a track (the world of [`crate::sim`]) and is scored
//! as the paper does. Two ways to run one scenario, scored the same way:
//!
//! - [`fast`]: in process, on a simulated clock, deterministic: the world
//!   and the node core (slot, inference loop with the real model, control
//!   core) joined by simulated transport delays;
//! - [`realtime`]: the node under test is an unmodified
//!   `e2e-steer run --can IFACE` process; the harness publishes the camera
//!   and the poses over DDS, plays the PACMod on SocketCAN ([`rt_world`]:
//!   the same world as a CAN endpoint), and scores what it observes.
//!
//! [`setup`] reads a scenario, [`outputs`] writes metrics.json, frames.csv,
//! can_tx.log, outputs.mcap ([`mcap`]), the plots ([`plots`]) and the
//! summary table; [`compare`] runs several models on one scenario;
//! [`wall`] maps the camera's wall-clock stamps across clock steps.

pub mod compare;
pub mod fast;
pub mod frames;
pub mod mcap;
pub mod outputs;
pub mod plots;
pub mod realtime;
pub mod rt_world;
pub mod run;
pub mod setup;
pub mod wall;

use crate::pacmod::InterventionCause;

/// The coarse cause the node publishes on `/e2e_steer/interventions`
/// (`Intervention.cause`): what both run modes can compare.
pub fn coarse_cause(c: InterventionCause) -> &'static str {
    match c {
        InterventionCause::SteeringOverride
        | InterventionCause::UserInteraction
        | InterventionCause::Torque => "steering",
        InterventionCause::BrakeOverride => "brake",
        InterventionCause::AccelOverride => "accel",
        InterventionCause::SystemOverride => "system",
    }
}
