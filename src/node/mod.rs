//! The node core: what the live node, replay and the HIL harness all run.
//!
//! - [`slot`]: the single newest-frame camera slot;
//! - [`watchdog`]: camera silence and inference stall;
//! - [`params`]: the `node:` parameters.

pub mod params;
pub mod slot;
pub mod watchdog;

pub use params::NodeParams;
pub use slot::{CompressedCodec, Frame, FrameMeta, FrameSlot, PayloadKind, RawEncoding, SlotStats};
pub use watchdog::{Watchdog, WatchdogTrip};
