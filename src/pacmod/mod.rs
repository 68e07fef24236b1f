//! PACMod 3 drive-by-wire, pure core (sans-IO: no sockets, no clock, no
//! threads; time is `now_ns`):
//!
//! - [`messages`]: typed messages in SI units;
//! - [`codec`]: DBC-version-parameterised bit packing (checked against
//!   Python `cantools` in `tests/cantools_codec.rs`).

pub mod codec;
pub mod messages;

pub use codec::{Codec, DbcVersion, DecodeError, EncodeStats};
pub use messages::*;
