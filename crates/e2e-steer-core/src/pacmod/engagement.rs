//! Engagement states, transition causes and the controller's events.
//!
//! disengaged -> engaging -> engaged -> overridden / faulted -> disengaged.
//! Every transition is a [`PacmodEvent::Transition`] with its cause.

use super::intervention::{InterventionCause, InterventionRecord};
use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EngagementState {
    /// ENABLE=0, position command = measured angle.
    Disengaged,
    /// Clear-override sequence sent / being sent, waiting for ENABLED.
    Engaging,
    /// ENABLE=1, position command slews to the setpoint.
    Engaged,
    /// The driver took over; ENABLE=0 until their hands are off the wheel.
    Overridden,
    /// A fault or missing reports; ENABLE=0 until reports are clean again.
    Faulted,
}

impl EngagementState {
    /// Whether commands carry (or are about to carry) ENABLE=1.
    pub const fn is_armed(self) -> bool {
        matches!(self, EngagementState::Engaging | EngagementState::Engaged)
    }
}

/// Why the caller asks to disengage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DisengageRequest {
    Operator,
    Shutdown,
    SafetyGate,
    SpeedControl,
    /// The node's camera watchdog: no frame for the configured time.
    CameraTimeout,
    /// The model failed or produced a non-finite angle.
    InferenceError,
    /// No fresh steering estimate for the configured time.
    InferenceStall,
    /// The independent transmit check refused a frame.
    TxCheck,
    /// The CAN bus lost or refused the node's frames (bus-off, interface
    /// down, transmit queue full).
    CanBus,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ReportSource {
    Global,
    Steering,
    Accel,
    Brake,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TransitionCause {
    EngageRequested,
    /// The reports show the system enabled.
    ReportsEnabled,
    EngageTimeout,
    Requested(DisengageRequest),
    Intervention(InterventionCause),
    /// Override bit set without a rising edge the detector saw.
    OverrideActive(ReportSource),
    Fault(ReportSource),
    ReportTimeout(ReportSource),
    SetpointStale,
    /// Engaged, but the PACMod reports itself disabled.
    PacmodDisabled(ReportSource),
    OverrideReleased,
    FaultCleared,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EngageRejected {
    NotDisengaged(EngagementState),
    ReportsMissing(ReportSource),
    FaultActive(ReportSource),
    NoFreshSetpoint,
    DriverActive,
    /// The wheel is beyond the angle the node may command (the safety
    /// gate's clamp): the driver brings it back first.
    WheelOutOfRange,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PacmodEvent {
    Transition {
        t_ns: u64,
        from: EngagementState,
        to: EngagementState,
        cause: TransitionCause,
    },
    Intervention(InterventionRecord),
    EngageRejected {
        t_ns: u64,
        cause: EngageRejected,
    },
}

/// A fixed-capacity FIFO of events; when full, the oldest is dropped (and
/// counted) so the hot path never allocates.
#[derive(Clone, Debug)]
pub struct EventQueue {
    buf: [Option<PacmodEvent>; Self::CAPACITY],
    head: usize,
    len: usize,
    dropped: u64,
}

impl Default for EventQueue {
    fn default() -> Self {
        Self {
            buf: [None; Self::CAPACITY],
            head: 0,
            len: 0,
            dropped: 0,
        }
    }
}

impl EventQueue {
    pub const CAPACITY: usize = 64;

    pub fn push(&mut self, ev: PacmodEvent) {
        if self.len == Self::CAPACITY {
            self.head = (self.head + 1) % Self::CAPACITY;
            self.len -= 1;
            self.dropped += 1;
        }
        self.buf[(self.head + self.len) % Self::CAPACITY] = Some(ev);
        self.len += 1;
    }

    pub fn pop(&mut self) -> Option<PacmodEvent> {
        if self.len == 0 {
            return None;
        }
        let ev = self.buf[self.head].take();
        self.head = (self.head + 1) % Self::CAPACITY;
        self.len -= 1;
        ev
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn queue_drops_oldest_when_full() {
        let mut q = EventQueue::default();
        assert!(q.is_empty());
        assert_eq!(q.pop(), None);
        for i in 0..(EventQueue::CAPACITY as u64 + 3) {
            q.push(PacmodEvent::EngageRejected {
                t_ns: i,
                cause: EngageRejected::NoFreshSetpoint,
            });
        }
        assert_eq!(q.dropped(), 3);
        assert_eq!(q.len(), EventQueue::CAPACITY);
        assert!(!q.is_empty());
        assert!(matches!(
            q.pop(),
            Some(PacmodEvent::EngageRejected { t_ns: 3, .. })
        ));
        for t in 4..(EventQueue::CAPACITY as u64 + 3) {
            assert!(matches!(
                q.pop(),
                Some(PacmodEvent::EngageRejected { t_ns, .. }) if t_ns == t
            ));
        }
        assert!(q.is_empty());
        assert_eq!(q.pop(), None);
    }
}
