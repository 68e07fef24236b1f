//! The core's CAN frame: classic CAN 2.0, at most 8 data bytes. Adapters
//! (SocketCAN, the in-process bus, candump files, recorded `can_msgs/Frame`)
//! convert to and from this type; the PACMod codec works on it alone.

/// One classic CAN frame (no FD, no remote frames).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct CanFrame {
    /// 11-bit standard or 29-bit extended identifier.
    pub id: u32,
    /// Whether `id` is a 29-bit extended identifier.
    pub extended: bool,
    /// Data length code, 0..=8.
    pub len: u8,
    /// Payload; bytes at and after `len` are zero.
    pub data: [u8; 8],
}

impl CanFrame {
    /// A standard-id frame with a full 8-byte payload.
    pub const fn new(id: u32, data: [u8; 8]) -> Self {
        Self {
            id,
            extended: false,
            len: 8,
            data,
        }
    }

    /// A standard-id frame from a payload of at most 8 bytes; `None` if longer.
    pub fn from_slice(id: u32, payload: &[u8]) -> Option<Self> {
        if payload.len() > 8 {
            return None;
        }
        let mut data = [0u8; 8];
        data[..payload.len()].copy_from_slice(payload);
        Some(Self {
            id,
            extended: false,
            len: payload.len() as u8,
            data,
        })
    }

    /// The valid part of the payload.
    pub fn payload(&self) -> &[u8] {
        &self.data[..usize::from(self.len.min(8))]
    }
}

/// A frame with the time it was received or sent, in nanoseconds on the
/// caller's clock (monotonic on the car, the recording's clock in replay).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TimedFrame {
    pub t_ns: u64,
    pub frame: CanFrame,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_slice_pads_and_rejects_long_payloads() {
        let f = CanFrame::from_slice(0x12C, &[1, 2, 3]).unwrap();
        assert_eq!(f.len, 3);
        assert_eq!(f.payload(), &[1, 2, 3]);
        assert_eq!(f.data, [1, 2, 3, 0, 0, 0, 0, 0]);
        assert!(CanFrame::from_slice(0x12C, &[0; 9]).is_none());
    }
}
