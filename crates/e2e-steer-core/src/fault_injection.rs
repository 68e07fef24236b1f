//! Deliberately wrong upstream code, for the tests that show that the
//! transmit check (`pacmod::tx_check`) catches it
//! (`tests/tx_check_upstream.rs`). Compiled only with the
//! `fault-injection` feature, never into the node.

/// One bug planted in the code upstream of the transmit check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UpstreamFault {
    /// The safety gate without its clamp.
    GateNoClamp,
    /// The gate without its clamp and the controller without its own.
    NoPositionClamp,
    /// The controller's slew limiter removed: the setpoint goes out as is.
    NoSlew,
    /// ENABLE=1 while disengaged.
    EnableWhileDisengaged,
    /// The clear-override handshake skipped (ENABLE=1 at once).
    SkipHandshake,
    /// Override bits, interventions and the PACMod's disabled report
    /// ignored while engaged.
    IgnoreOverride,
    /// IGNORE_OVERRIDES set on enabled frames.
    IgnoreOverridesBit,
    /// SHIFT_CMD sent in place of STEERING_CMD.
    ForeignId,
    /// The brake command carries the accelerator's ratio.
    BothPedals,
    /// ROTATION_RATE sent doubled.
    FastRotationRate,
}
