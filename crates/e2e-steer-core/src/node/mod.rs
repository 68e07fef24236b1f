//! The node core: what the live node, replay and the HIL harness all run.
//!
//! - [`slot`]: the single newest-frame camera slot;
//! - [`watchdog`]: camera silence and inference stall;
//! - [`engage`]: who may engage (token, rate limit);
//! - [`control`]: the control half (estimates -> PACMod commands), a sans-IO CAN endpoint;
//! - [`perception`]: the perception half (newest frame -> staleness -> model -> estimate);
//! - [`inference`]: one iteration of the inference loop (take at the rate -> perception -> control input);
//! - [`params`]: the `node:` parameters;
//! - [`rate`]: which frames the inference loop takes at its rate;
//! - [`forecast`]: when the setpoint of a taken frame will arrive.

pub mod control;
pub mod engage;
pub mod forecast;
pub mod inference;
pub mod params;
pub mod perception;
pub mod rate;
pub mod slot;
pub mod watchdog;

pub use control::{
    CanBusFault, ControlCore, ControlCoreParams, ControlInput, Diagnostics, Estimate,
    NodeDisengageCause, NodeOutput, PerceptionCounters, PerceptionFailure, SteeringCommandOut,
};
pub use engage::{EngageAuth, EngageGate, EngageParams, EngageRefused, EngageVia};
pub use forecast::SetpointForecast;
pub use inference::InferenceLoop;
pub use params::NodeParams;
pub use perception::{Perception, PerceptionStep};
pub use rate::FrameRateGate;
pub use slot::{
    arrival_age_ns, CompressedCodec, Frame, FrameId, FrameMeta, FrameSlot, PayloadKind,
    RawEncoding, SlotStats,
};
pub use watchdog::{Watchdog, WatchdogTrip};
