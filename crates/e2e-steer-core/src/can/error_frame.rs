//! Linux SocketCAN error frames (`<linux/can/error.h>`) decoded into plain
//! data, and the bus errors the adapters report.
//!
//! An error frame has `CAN_ERR_FLAG` set in its id; the remaining id bits
//! say which error classes it carries and the 8 data bytes carry details.
//! Pure code: the SocketCAN adapter hands it the raw id and payload.

use std::fmt;

/// `CAN_ERR_FLAG` in the raw `can_id`.
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// The error-class bits of an error frame's id.
pub const CAN_ERR_MASK: u32 = 0x1FFF_FFFF;

/// Error classes (`CAN_ERR_*` in the id of an error frame).
pub mod class {
    pub const TX_TIMEOUT: u32 = 0x001;
    pub const LOST_ARBITRATION: u32 = 0x002;
    pub const CONTROLLER: u32 = 0x004;
    pub const PROTOCOL: u32 = 0x008;
    pub const TRANSCEIVER: u32 = 0x010;
    pub const NO_ACK: u32 = 0x020;
    pub const BUS_OFF: u32 = 0x040;
    pub const BUS_ERROR: u32 = 0x080;
    pub const RESTARTED: u32 = 0x100;
    pub const COUNTERS: u32 = 0x200;
    /// Every class this module knows.
    pub const ALL: u32 = 0x3FF;
}

/// Controller status bits (data byte 1 with [`class::CONTROLLER`]).
pub mod ctrl {
    pub const RX_OVERFLOW: u8 = 0x01;
    pub const TX_OVERFLOW: u8 = 0x02;
    pub const RX_WARNING: u8 = 0x04;
    pub const TX_WARNING: u8 = 0x08;
    pub const RX_PASSIVE: u8 = 0x10;
    pub const TX_PASSIVE: u8 = 0x20;
    pub const ACTIVE: u8 = 0x40;
}

/// The fault-confinement state an error frame implies, worst first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum ControllerState {
    BusOff,
    ErrorPassive,
    ErrorWarning,
    ErrorActive,
}

/// A decoded error frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ErrorFrame {
    /// Error classes (`class::*` bits).
    pub classes: u32,
    /// The raw 8 detail bytes.
    pub data: [u8; 8],
}

impl ErrorFrame {
    /// Decodes an error frame from its raw `can_id` (with or without
    /// `CAN_ERR_FLAG`) and payload (zero-padded to 8 bytes).
    pub fn from_raw(can_id: u32, payload: &[u8]) -> Self {
        let mut data = [0u8; 8];
        let n = payload.len().min(8);
        data[..n].copy_from_slice(&payload[..n]);
        Self {
            classes: can_id & CAN_ERR_MASK,
            data,
        }
    }

    fn has(&self, c: u32) -> bool {
        self.classes & c != 0
    }

    pub fn is_bus_off(&self) -> bool {
        self.has(class::BUS_OFF)
    }

    pub fn is_restarted(&self) -> bool {
        self.has(class::RESTARTED)
    }

    pub fn is_no_ack(&self) -> bool {
        self.has(class::NO_ACK)
    }

    pub fn is_tx_timeout(&self) -> bool {
        self.has(class::TX_TIMEOUT)
    }

    /// Bit position where arbitration was lost, if this frame reports it.
    pub fn lost_arbitration_bit(&self) -> Option<u8> {
        self.has(class::LOST_ARBITRATION).then_some(self.data[0])
    }

    /// Controller status bits (`ctrl::*`), if reported.
    pub fn controller(&self) -> Option<u8> {
        self.has(class::CONTROLLER).then_some(self.data[1])
    }

    /// Protocol violation (type byte, location byte), if reported.
    pub fn protocol(&self) -> Option<(u8, u8)> {
        self.has(class::PROTOCOL)
            .then_some((self.data[2], self.data[3]))
    }

    /// Transceiver status byte, if reported.
    pub fn transceiver(&self) -> Option<u8> {
        self.has(class::TRANSCEIVER).then_some(self.data[4])
    }

    /// (tx error counter, rx error counter), if reported.
    pub fn counters(&self) -> Option<(u8, u8)> {
        self.has(class::COUNTERS)
            .then_some((self.data[6], self.data[7]))
    }

    /// The controller state this frame implies, if it implies one.
    pub fn state(&self) -> Option<ControllerState> {
        if self.is_bus_off() {
            return Some(ControllerState::BusOff);
        }
        let c = self.controller()?;
        if c & (ctrl::RX_PASSIVE | ctrl::TX_PASSIVE) != 0 {
            Some(ControllerState::ErrorPassive)
        } else if c & (ctrl::RX_WARNING | ctrl::TX_WARNING) != 0 {
            Some(ControllerState::ErrorWarning)
        } else if c & ctrl::ACTIVE != 0 {
            Some(ControllerState::ErrorActive)
        } else {
            None
        }
    }
}

impl fmt::Display for ErrorFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts: Vec<String> = Vec::new();
        if self.is_tx_timeout() {
            parts.push("tx-timeout".into());
        }
        if let Some(bit) = self.lost_arbitration_bit() {
            parts.push(format!("lost-arbitration(bit {bit})"));
        }
        if let Some(c) = self.controller() {
            let names = [
                (ctrl::RX_OVERFLOW, "rx-overflow"),
                (ctrl::TX_OVERFLOW, "tx-overflow"),
                (ctrl::RX_WARNING, "rx-warning"),
                (ctrl::TX_WARNING, "tx-warning"),
                (ctrl::RX_PASSIVE, "rx-passive"),
                (ctrl::TX_PASSIVE, "tx-passive"),
                (ctrl::ACTIVE, "back-to-active"),
            ];
            let set: Vec<&str> = names
                .iter()
                .filter(|(b, _)| c & b != 0)
                .map(|(_, n)| *n)
                .collect();
            parts.push(format!(
                "controller({})",
                if set.is_empty() {
                    "unspecified".into()
                } else {
                    set.join(",")
                }
            ));
        }
        if let Some((t, l)) = self.protocol() {
            parts.push(format!("protocol(type {t:#04x}, location {l:#04x})"));
        }
        if let Some(t) = self.transceiver() {
            parts.push(format!("transceiver({t:#04x})"));
        }
        if self.is_no_ack() {
            parts.push("no-ack".into());
        }
        if self.is_bus_off() {
            parts.push("bus-off".into());
        }
        if self.has(class::BUS_ERROR) {
            parts.push("bus-error".into());
        }
        if self.is_restarted() {
            parts.push("restarted".into());
        }
        if let Some((tx, rx)) = self.counters() {
            parts.push(format!("counters(tx {tx}, rx {rx})"));
        }
        let unknown = self.classes & !class::ALL;
        if unknown != 0 {
            parts.push(format!("unknown-classes({unknown:#x})"));
        }
        if parts.is_empty() {
            parts.push("no error class".into());
        }
        write!(f, "{}", parts.join(" "))
    }
}

/// An error a bus reports as an event.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CanBusError {
    /// The controller sent an error frame (bus-off, error-passive, lost
    /// arbitration, protocol violation, ...).
    #[error("CAN error frame: {0}")]
    ErrorFrame(ErrorFrame),
    /// The OS refused a frame we tried to send (e.g. ENOBUFS=105 when the
    /// controller cannot get frames onto the bus).
    #[error("CAN transmit of {id:#x} failed (errno {errno})")]
    TxFailed { id: u32, errno: i32 },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bus_off_with_flag_decodes() {
        let e = ErrorFrame::from_raw(CAN_ERR_FLAG | class::BUS_OFF, &[0; 8]);
        assert!(e.is_bus_off());
        assert_eq!(e.state(), Some(ControllerState::BusOff));
        assert_eq!(e.to_string(), "bus-off");
    }

    #[test]
    fn controller_passive_warning_active() {
        let p = ErrorFrame::from_raw(class::CONTROLLER, &[0, ctrl::TX_PASSIVE, 0, 0, 0, 0, 0, 0]);
        assert_eq!(p.state(), Some(ControllerState::ErrorPassive));
        let w = ErrorFrame::from_raw(class::CONTROLLER, &[0, ctrl::RX_WARNING]);
        assert_eq!(w.state(), Some(ControllerState::ErrorWarning));
        let a = ErrorFrame::from_raw(class::CONTROLLER, &[0, ctrl::ACTIVE]);
        assert_eq!(a.state(), Some(ControllerState::ErrorActive));
        // controller byte ignored when the class bit is absent
        let n = ErrorFrame::from_raw(class::NO_ACK, &[0, ctrl::TX_PASSIVE]);
        assert_eq!(n.controller(), None);
        assert_eq!(n.state(), None);
        assert!(n.is_no_ack());
    }

    #[test]
    fn lost_arbitration_counters_and_display() {
        let e = ErrorFrame::from_raw(
            CAN_ERR_FLAG | class::LOST_ARBITRATION | class::COUNTERS | class::PROTOCOL,
            &[7, 0, 0x08, 0x0A, 0, 0, 96, 130],
        );
        assert_eq!(e.lost_arbitration_bit(), Some(7));
        assert_eq!(e.counters(), Some((96, 130)));
        assert_eq!(e.protocol(), Some((0x08, 0x0A)));
        assert_eq!(
            e.to_string(),
            "lost-arbitration(bit 7) protocol(type 0x08, location 0x0a) counters(tx 96, rx 130)"
        );
    }

    #[test]
    fn short_payload_is_padded_and_unknown_classes_shown() {
        let e = ErrorFrame::from_raw(0x1000, &[1]);
        assert_eq!(e.data, [1, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!(e.to_string(), "unknown-classes(0x1000)");
    }
}
