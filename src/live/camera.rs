//! Camera, pose and engage callbacks: they run on the subscription threads,
//! only copy into the single slot or forward a small input, and never block.

use crate::can::clock::monotonic_ns;
use crate::msgs::{CompressedImage, Header, Image};
use crate::node::{CompressedCodec, ControlInput, FrameId, FrameSlot, PayloadKind, RawEncoding};
use crate::ros::RxInfo;
use crate::time::{MonoTime, RosTime};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use tokio::sync::mpsc;

/// The slot shared by the camera callback and the inference thread, with a
/// condition variable to wake the inference thread on a new frame.
#[derive(Default)]
pub struct SharedSlot {
    pub slot: Mutex<FrameSlot>,
    pub fresh: Condvar,
}

/// Counted rejections of camera messages the slot never saw, and the size
/// limit (`node.max_camera_message_mib`).
#[derive(Debug)]
pub struct CameraRejects {
    pub bad_format: AtomicU64,
    pub oversize: AtomicU64,
    pub inputs_dropped: AtomicU64,
    pub max_bytes: usize,
}

impl CameraRejects {
    pub fn with_limit(max_bytes: usize) -> Self {
        Self {
            bad_format: AtomicU64::new(0),
            oversize: AtomicU64::new(0),
            inputs_dropped: AtomicU64::new(0),
            max_bytes,
        }
    }
}

impl Default for CameraRejects {
    fn default() -> Self {
        Self::with_limit(crate::node::NodeParams::default().max_camera_message_bytes())
    }
}

fn stamp_age_ns(stamp: RosTime, info: &RxInfo) -> u64 {
    crate::node::arrival_age_ns(stamp, RosTime::from_ns(info.recv_unix_ns))
}

/// Puts the frame into the slot, tells the control loop (`FrameSeen`), and
/// only then wakes the inference thread. In that order: the woken inference
/// thread may take this thread's CPU (the scheduler tends to run a woken
/// thread where its waker ran), and the control loop should hear of the
/// frame at once, not after the decode; it clears the bus for the setpoint
/// (the node bench saw `FrameSeen` 1.8-4.3 ms late the other way round).
fn store(
    shared: &SharedSlot,
    header: &Header,
    info: &RxInfo,
    kind: PayloadKind,
    data: &[u8],
    tx: &mpsc::Sender<ControlInput>,
    rejects: &CameraRejects,
) {
    if data.len() > rejects.max_bytes {
        // before the copy: the slot's buffers keep the size of the largest
        // frame they held
        let n = rejects.oversize.fetch_add(1, Ordering::Relaxed);
        if n % 100 == 0 {
            tracing::warn!(
                bytes = data.len(),
                limit = rejects.max_bytes,
                rejected = n + 1,
                "camera message rejected: larger than node.max_camera_message_mib"
            );
        }
        return;
    }
    let recv_ns = MonoTime::from_ns(monotonic_ns());
    let stamp_ns = header.stamp.to_ros();
    let frame_id = FrameId::new(&header.frame_id);
    if let Ok(mut slot) = shared.slot.lock() {
        slot.put(
            stamp_ns,
            recv_ns,
            stamp_age_ns(stamp_ns, info),
            kind,
            frame_id,
            data,
        );
    }
    forward(tx, ControlInput::FrameSeen { recv_ns }, rejects);
    shared.fresh.notify_one();
}

fn forward(tx: &mpsc::Sender<ControlInput>, input: ControlInput, rejects: &CameraRejects) {
    if tx.try_send(input).is_err() {
        rejects.inputs_dropped.fetch_add(1, Ordering::Relaxed);
    }
}

fn reject(rejects: &CameraRejects, what: &str) {
    let n = rejects.bad_format.fetch_add(1, Ordering::Relaxed);
    if n % 100 == 0 {
        tracing::warn!(rejected = n + 1, "camera message rejected: {what}");
    }
}

/// The `sensor_msgs/CompressedImage` callback.
pub fn on_compressed(
    shared: Arc<SharedSlot>,
    tx: mpsc::Sender<ControlInput>,
    rejects: Arc<CameraRejects>,
) -> impl FnMut(CompressedImage, RxInfo) + Send + 'static {
    move |msg, info| {
        let Some(codec) = CompressedCodec::parse(&msg.format) else {
            reject(
                &rejects,
                &format!("unsupported CompressedImage format {:?}", msg.format),
            );
            return;
        };
        store(
            &shared,
            &msg.header,
            &info,
            PayloadKind::Compressed { codec },
            &msg.data,
            &tx,
            &rejects,
        );
    }
}

/// The `sensor_msgs/Image` callback.
pub fn on_raw(
    shared: Arc<SharedSlot>,
    tx: mpsc::Sender<ControlInput>,
    rejects: Arc<CameraRejects>,
) -> impl FnMut(Image, RxInfo) + Send + 'static {
    move |msg, info| {
        let Some(encoding) = RawEncoding::parse(&msg.encoding) else {
            reject(
                &rejects,
                &format!("unsupported Image encoding {:?}", msg.encoding),
            );
            return;
        };
        let kind = PayloadKind::Raw {
            width: msg.width,
            height: msg.height,
            step: msg.step,
            encoding,
        };
        store(&shared, &msg.header, &info, kind, &msg.data, &tx, &rejects);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(bytes: usize) -> CompressedImage {
        CompressedImage {
            format: "jpeg".into(),
            data: vec![0xAB; bytes],
            ..CompressedImage::default()
        }
    }

    fn info() -> RxInfo {
        RxInfo {
            recv_unix_ns: 1_765_000_000_000_000_000,
            source_unix_ns: None,
            sequence: 1,
            publisher: [0; 24],
        }
    }

    /// A message over `node.max_camera_message_mib` is counted and never
    /// reaches the slot (nor the control loop); one at the limit does.
    #[test]
    fn camera_messages_over_the_size_limit_are_rejected_before_the_copy() {
        let shared = Arc::new(SharedSlot::default());
        let rejects = Arc::new(CameraRejects::with_limit(1000));
        let (tx, mut rx) = mpsc::channel(8);
        let mut cb = on_compressed(Arc::clone(&shared), tx, Arc::clone(&rejects));
        cb(msg(1001), info());
        assert_eq!(rejects.oversize.load(Ordering::Relaxed), 1);
        assert_eq!(shared.slot.lock().map(|s| s.stats().received).ok(), Some(0));
        assert!(
            rx.try_recv().is_err(),
            "no FrameSeen for a rejected message"
        );
        cb(msg(1000), info());
        assert_eq!(rejects.oversize.load(Ordering::Relaxed), 1);
        assert_eq!(shared.slot.lock().map(|s| s.stats().received).ok(), Some(1));
        assert!(matches!(rx.try_recv(), Ok(ControlInput::FrameSeen { .. })));
        assert_eq!(rejects.bad_format.load(Ordering::Relaxed), 0);
    }

    #[test]
    fn the_default_limit_is_the_parameter_default_and_fits_a_raw_frame() {
        let d = CameraRejects::default().max_bytes;
        assert_eq!(d, 16 * 1024 * 1024);
        // a raw 1920x1208 bgra8 frame of the car's camera fits
        assert!(d > 1920 * 1208 * 4);
    }
}
