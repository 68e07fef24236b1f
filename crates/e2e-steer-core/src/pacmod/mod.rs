//! PACMod 3 drive-by-wire, pure core (sans-IO: no sockets, no clock, no
//! threads; time is `now_ns`):
//!
//! - [`messages`]: typed messages in SI units;
//! - [`codec`]: DBC-version-parameterised bit packing (checked against
//!   Python `cantools` in `tests/cantools_codec.rs`);
//! - [`scheduler`]: 30 Hz re-send of every command in use, frame spacing,
//!   position slew limit;
//! - [`engagement`]: states, transition causes, events;
//! - [`intervention`]: safety-driver takeover detection and its record;
//! - [`controller`]: [`PacmodController`], the one object the node drives;
//! - [`params`]: [`PacmodParams`], the `pacmod:` parameter section;
//! - [`sim`]: [`PacmodSim`], a simulated PACMod speaking the same frames;
//! - [`endpoints`]: the controller and the simulator as CAN [`Endpoint`]s
//!   (`crate::can::Endpoint`), so that any driver loop runs them;
//! - [`traffic`]: a survey of PACMod traffic against the DBC version;
//! - [`tx_check`]: the independent transmit check every frame the node
//!   sends passes through.
//!
//! The durable intervention log (file I/O) is an adapter, in the
//! `e2e-steer` crate.

pub mod codec;
pub mod controller;
pub mod endpoints;
pub mod engagement;
pub mod intervention;
pub mod messages;
pub mod params;
pub mod scheduler;
pub mod sim;
pub mod traffic;
pub mod tx_check;

pub use codec::{Codec, DbcVersion, DecodeError, EncodeStats, Sig};
pub use controller::{PacmodController, PacmodCounters};
pub use engagement::{
    DisengageRequest, EngageRejected, EngagementState, PacmodEvent, ReportSource, TransitionCause,
};
pub use intervention::{InterventionCause, InterventionRecord};
pub use messages::*;
pub use params::PacmodParams;
pub use sim::{LongitudinalPlant, PacmodSim, SimFault, SimParams, SimplePlant};
pub use tx_check::{TxCheck, TxCheckParams, TxViolation};
