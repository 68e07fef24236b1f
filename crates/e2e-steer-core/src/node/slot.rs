//! The single camera slot: the camera side writes only the newest frame,
//! the inference side takes it. A frame that is overwritten before it was
//! taken is counted as dropped ("not newest"); nothing ever queues.
//!
//! Buffers are swapped, not allocated: the taker hands its previous buffer
//! back, so in steady state no frame allocates.

use crate::time::{MonoTime, RosTime};
/// The payload kind, parsed once on arrival so the slot holds no strings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PayloadKind {
    /// `sensor_msgs/CompressedImage`; `format` as the camera sent it,
    /// reduced to the codec (`jpeg` or `png`).
    Compressed { codec: CompressedCodec },
    /// `sensor_msgs/Image`.
    Raw {
        width: u32,
        height: u32,
        step: u32,
        encoding: RawEncoding,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CompressedCodec {
    Jpeg,
    Png,
}

impl CompressedCodec {
    /// Parses ROS `format` strings: `jpeg`, `png`, `bgr8; jpeg compressed bgr8`, ...
    pub fn parse(format: &str) -> Option<Self> {
        let f = format.to_ascii_lowercase();
        if f.contains("jpeg") || f.contains("jpg") {
            Some(Self::Jpeg)
        } else if f.contains("png") {
            Some(Self::Png)
        } else {
            None
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Jpeg => "jpeg",
            Self::Png => "png",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RawEncoding {
    Rgb8,
    Bgr8,
    Rgba8,
    Bgra8,
}

impl RawEncoding {
    pub fn parse(encoding: &str) -> Option<Self> {
        match encoding {
            "rgb8" => Some(Self::Rgb8),
            "bgr8" => Some(Self::Bgr8),
            "rgba8" => Some(Self::Rgba8),
            "bgra8" => Some(Self::Bgra8),
            _ => None,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Rgb8 => "rgb8",
            Self::Bgr8 => "bgr8",
            Self::Rgba8 => "rgba8",
            Self::Bgra8 => "bgra8",
        }
    }
}

/// A camera `header.frame_id`, stored inline (no allocation per frame):
/// up to [`FrameId::CAPACITY`] bytes, longer ids are cut at a character
/// boundary.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct FrameId {
    len: u8,
    bytes: [u8; FrameId::CAPACITY],
}

impl FrameId {
    pub const CAPACITY: usize = 64;

    pub fn new(id: &str) -> Self {
        let mut end = id.len().min(Self::CAPACITY);
        while !id.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0; Self::CAPACITY];
        bytes[..end].copy_from_slice(&id.as_bytes()[..end]);
        Self {
            len: end as u8,
            bytes,
        }
    }

    pub fn as_str(&self) -> &str {
        std::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or_default()
    }
}

impl Default for FrameId {
    fn default() -> Self {
        Self::new("")
    }
}

impl std::fmt::Debug for FrameId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.as_str().fmt(f)
    }
}

impl serde::Serialize for FrameId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// How far ahead of its receive time a header stamp may be and still count
/// as age 0 (clock offset between the camera's computer and the node's).
pub const MAX_STAMP_AHEAD_NS: u64 = 100_000_000;

/// A frame's age on arrival, for [`FrameSlot::put`]: the receive time (ROS
/// clock) minus the header stamp. A stamp up to [`MAX_STAMP_AHEAD_NS`] in
/// the future is age 0; one further ahead says nothing trustworthy about
/// when the frame was taken, so it counts as infinitely old: its exposure
/// time becomes the clock's origin and the frame is dropped as stale (once
/// the node's clock is past `node.max_frame_age_ms`, i.e. always on a
/// running computer). Issue 17 fault matrix: frames stamped 5 s ahead were
/// steered on as fresh.
pub fn arrival_age_ns(stamp: RosTime, recv: RosTime) -> u64 {
    if stamp.ns() > recv.ns().saturating_add(MAX_STAMP_AHEAD_NS) {
        u64::MAX
    } else {
        stamp.age_at(recv)
    }
}

/// What is known about a frame besides its bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameMeta {
    /// Arrival order, from 0.
    pub seq: u64,
    /// The header stamp as the camera sent it (ROS clock), for publishing.
    pub stamp_ns: RosTime,
    /// When the node received it, on the node's clock.
    pub recv_ns: MonoTime,
    /// The header stamp mapped onto the node's clock (`recv_ns` minus the
    /// stamp's age at arrival, never later than `recv_ns`): age is measured
    /// from here, so a frame that arrived already old is stale.
    pub exposure_ns: MonoTime,
    pub kind: PayloadKind,
    /// The camera's `header.frame_id` (what the steering command carries).
    pub frame_id: FrameId,
}

/// A frame taken out of the slot. Reuse one `Frame` for every take.
#[derive(Debug, Default)]
pub struct Frame {
    pub meta: Option<FrameMeta>,
    pub data: Vec<u8>,
}

/// Counters of the slot.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SlotStats {
    pub received: u64,
    /// Overwritten before inference took them.
    pub not_newest: u64,
    pub taken: u64,
}

/// The slot itself. Wrap it in a `Mutex` to share it between the camera
/// callback and the inference loop; both hold the lock only for a copy or
/// a swap.
#[derive(Debug, Default)]
pub struct FrameSlot {
    pending: Option<FrameMeta>,
    buf: Vec<u8>,
    stats: SlotStats,
    next_seq: u64,
    last_recv_ns: Option<MonoTime>,
}

impl FrameSlot {
    /// A slot whose buffer already holds `capacity` bytes (a camera frame).
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            buf: Vec::with_capacity(capacity),
            ..Self::default()
        }
    }

    /// Stores the newest frame, replacing any frame not yet taken.
    /// `stamp_age_ns` is how old the header stamp was on arrival (receive
    /// wall time minus stamp; 0 when the stamp is in the future).
    pub fn put(
        &mut self,
        stamp_ns: RosTime,
        recv_ns: MonoTime,
        stamp_age_ns: u64,
        kind: PayloadKind,
        frame_id: FrameId,
        data: &[u8],
    ) -> u64 {
        if self.pending.is_some() {
            self.stats.not_newest += 1;
        }
        self.buf.clear();
        self.buf.extend_from_slice(data);
        let seq = self.next_seq;
        self.next_seq += 1;
        let exposure_ns = recv_ns.minus_ns(stamp_age_ns);
        self.pending = Some(FrameMeta {
            seq,
            stamp_ns,
            recv_ns,
            exposure_ns,
            kind,
            frame_id,
        });
        self.stats.received += 1;
        self.last_recv_ns = Some(recv_ns);
        seq
    }

    /// Moves the newest frame into `out` (swapping buffers); `false` when
    /// no new frame arrived since the last take.
    pub fn take_into(&mut self, out: &mut Frame) -> bool {
        match self.pending.take() {
            Some(meta) => {
                std::mem::swap(&mut self.buf, &mut out.data);
                out.meta = Some(meta);
                self.stats.taken += 1;
                true
            }
            None => false,
        }
    }

    /// As [`Self::take_into`], but only a frame received at or after
    /// `since_ns` (see [`super::FrameRateGate`]); an older one stays until
    /// the next frame replaces it.
    pub fn take_received_since(&mut self, since_ns: MonoTime, out: &mut Frame) -> bool {
        match self.pending {
            Some(meta) if meta.recv_ns >= since_ns => self.take_into(out),
            _ => false,
        }
    }

    pub fn stats(&self) -> SlotStats {
        self.stats
    }

    /// When the last frame arrived (for the camera watchdog).
    pub fn last_recv_ns(&self) -> Option<MonoTime> {
        self.last_recv_ns
    }
}

#[cfg(test)]
mod arrival_age_tests {
    use super::*;

    #[test]
    fn stamps_far_in_the_future_are_infinitely_old() {
        let recv = RosTime::from_ns(10_000_000_000);
        let at = |d: i64| RosTime::from_ns((10_000_000_000i64 + d) as u64);
        assert_eq!(arrival_age_ns(at(-30_000_000), recv), 30_000_000);
        assert_eq!(arrival_age_ns(at(0), recv), 0);
        assert_eq!(arrival_age_ns(at(MAX_STAMP_AHEAD_NS as i64), recv), 0);
        assert_eq!(
            arrival_age_ns(at(MAX_STAMP_AHEAD_NS as i64 + 1), recv),
            u64::MAX
        );
        assert_eq!(arrival_age_ns(at(5_000_000_000), recv), u64::MAX);
        // and such a frame is older than any maximum age once in the slot
        let mut slot = FrameSlot::default();
        slot.put(
            at(5_000_000_000),
            MonoTime::from_ns(1_000),
            arrival_age_ns(at(5_000_000_000), recv),
            PayloadKind::Compressed {
                codec: CompressedCodec::Jpeg,
            },
            FrameId::new("cam"),
            b"x",
        );
        let mut f = Frame::default();
        assert!(slot.take_into(&mut f));
        let meta = f.meta.expect("meta");
        assert_eq!(MonoTime::from_ns(1_000).since(meta.exposure_ns), 1_000);
        assert_eq!(meta.exposure_ns, MonoTime::from_ns(0));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const JPEG: PayloadKind = PayloadKind::Compressed {
        codec: CompressedCodec::Jpeg,
    };

    #[test]
    fn frame_ids_are_kept_inline_and_cut_at_a_character_boundary() {
        assert_eq!(
            FrameId::new("interfacea_link2").as_str(),
            "interfacea_link2"
        );
        assert_eq!(FrameId::default().as_str(), "");
        let long = "é".repeat(40); // 80 bytes, 2 per character
        let cut = FrameId::new(&long);
        assert_eq!(cut.as_str(), "é".repeat(32));
        assert_eq!(format!("{cut:?}"), format!("{:?}", "é".repeat(32)));
    }

    #[test]
    fn only_the_newest_frame_is_taken_and_overwrites_are_counted() {
        let mut slot = FrameSlot::default();
        let mut f = Frame::default();
        assert!(!slot.take_into(&mut f));
        let (ros, mono) = (RosTime::from_ns, MonoTime::from_ns);
        slot.put(ros(1), mono(10), 0, JPEG, FrameId::new("cam"), &[1]);
        slot.put(ros(2), mono(20), 0, JPEG, FrameId::default(), &[2, 2]);
        let id = FrameId::new("interfacea_link2");
        slot.put(ros(3), mono(30), 5, JPEG, id, &[3, 3, 3]);
        assert!(slot.take_into(&mut f));
        assert_eq!(f.data, vec![3, 3, 3]);
        assert_eq!(f.meta.unwrap().stamp_ns, ros(3));
        assert_eq!(f.meta.unwrap().seq, 2);
        assert_eq!(f.meta.unwrap().exposure_ns, mono(25));
        assert_eq!(f.meta.unwrap().frame_id.as_str(), "interfacea_link2");
        assert!(!slot.take_into(&mut f), "a frame is taken once");
        assert_eq!(
            slot.stats(),
            SlotStats {
                received: 3,
                not_newest: 2,
                taken: 1
            }
        );
    }

    #[test]
    fn steady_state_reuses_buffers() {
        let mut slot = FrameSlot::with_capacity(1024);
        let mut f = Frame {
            meta: None,
            data: Vec::with_capacity(1024),
        };
        let payload = [7u8; 1000];
        let mut ptrs = std::collections::HashSet::new();
        for i in 0..10 {
            let (stamp, recv) = (RosTime::from_ns(i), MonoTime::from_ns(i));
            slot.put(stamp, recv, 0, JPEG, FrameId::default(), &payload);
            assert!(slot.take_into(&mut f));
            ptrs.insert(f.data.as_ptr() as usize);
        }
        assert_eq!(ptrs.len(), 2, "two buffers ping-pong, no new allocation");
    }

    #[test]
    fn format_strings_are_parsed() {
        assert_eq!(CompressedCodec::parse("jpeg"), Some(CompressedCodec::Jpeg));
        assert_eq!(
            CompressedCodec::parse("bgr8; jpeg compressed bgr8"),
            Some(CompressedCodec::Jpeg)
        );
        assert_eq!(CompressedCodec::parse("png"), Some(CompressedCodec::Png));
        assert_eq!(CompressedCodec::parse("h264"), None);
        assert_eq!(RawEncoding::parse("bgra8"), Some(RawEncoding::Bgra8));
        assert_eq!(RawEncoding::parse("mono8"), None);
    }
}
