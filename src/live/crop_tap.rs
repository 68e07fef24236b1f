//! `/e2e_steer/cropped_image` (with `io.publish_cropped_image`, off by
//! default): the model's input, crop and resize done, as `sensor_msgs/Image`
//! rgb8 for debugging.
//!
//! The inference thread converts the tensor into one of two recycled
//! buffers and hands it over without waiting ([`CropTap::offer`]); a thread
//! of its own publishes it ([`run_publisher`]), so DDS never blocks
//! inference. When both buffers are in flight the frame is skipped and
//! counted. The inference thread allocates nothing; the publisher thread
//! copies each message once (ros2-client's `publish` takes it by value).

use crate::time::RosTime;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, Sender, SyncSender, TrySendError};
use std::sync::Arc;

use crate::msgs::{Header, Image, Time};
use crate::ros::RosPublisher;

/// `header.frame_id` of the published images.
pub const FRAME_ID: &str = "e2e_steer_crop";

/// The inference thread's end.
pub struct CropTap {
    width: usize,
    height: usize,
    full: SyncSender<Image>,
    empty: Receiver<Image>,
    skipped: Arc<AtomicU64>,
}

/// The publisher thread's end.
pub struct CropSink {
    full: Receiver<Image>,
    empty: Sender<Image>,
    /// Frames skipped because both buffers were in flight.
    pub skipped: Arc<AtomicU64>,
}

/// A tap and sink for `width x height` images with two buffers.
pub fn channel(width: usize, height: usize) -> (CropTap, CropSink) {
    let (full_tx, full_rx) = mpsc::sync_channel(2);
    let (empty_tx, empty_rx) = mpsc::channel();
    for _ in 0..2 {
        let _ = empty_tx.send(Image {
            header: Header {
                stamp: Time::default(),
                frame_id: FRAME_ID.into(),
            },
            height: height as u32,
            width: width as u32,
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step: (width * 3) as u32,
            data: vec![0; width * height * 3],
        });
    }
    let skipped = Arc::new(AtomicU64::new(0));
    (
        CropTap {
            width,
            height,
            full: full_tx,
            empty: empty_rx,
            skipped: Arc::clone(&skipped),
        },
        CropSink {
            full: full_rx,
            empty: empty_tx,
            skipped,
        },
    )
}

/// Planar `[3][h][w]` values `u8 / 255` -> interleaved rgb8 (exact: the
/// tensor holds `v as f32 / 255.0`, and `(v / 255) * 255` rounds back to `v`).
pub fn tensor_to_rgb8(tensor: &[f32], width: usize, height: usize, out: &mut [u8]) -> bool {
    let plane = width * height;
    if tensor.len() != 3 * plane || out.len() != 3 * plane {
        return false;
    }
    for (i, px) in out.chunks_exact_mut(3).enumerate() {
        for (c, v) in px.iter_mut().enumerate() {
            *v = (tensor[c * plane + i] * 255.0).round().clamp(0.0, 255.0) as u8;
        }
    }
    true
}

impl CropTap {
    /// Hands the tensor of the frame stamped `stamp_ns` (header stamp, ROS
    /// clock) to the publisher; `false` if it was skipped.
    pub fn offer(&self, tensor: &[f32], stamp_ns: RosTime) -> bool {
        let Ok(mut img) = self.empty.try_recv() else {
            self.skipped.fetch_add(1, Ordering::Relaxed);
            return false;
        };
        if !tensor_to_rgb8(tensor, self.width, self.height, &mut img.data) {
            self.skipped.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        img.header.stamp = Time::from_ros(stamp_ns);
        match self.full.try_send(img) {
            Ok(()) => true,
            // Cannot be full with two buffers; gone = shutting down.
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.skipped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }
}

/// Publishes until the tap is dropped (the inference thread ended).
pub fn run_publisher(sink: CropSink, publisher: RosPublisher<Image>) {
    while let Ok(img) = sink.full.recv() {
        let _ = publisher.publish(img.clone());
        let _ = sink.empty.send(img);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_u8_survives_the_tensor_round_trip() {
        let (w, h) = (16, 16);
        let plane = w * h;
        // Each channel plane holds all 256 values, in a different order.
        let tensor: Vec<f32> = (0..3 * plane)
            .map(|i| ((i * 7 + i / plane * 13) % 256) as u8 as f32 / 255.0)
            .collect();
        let mut out = vec![0u8; 3 * plane];
        assert!(tensor_to_rgb8(&tensor, w, h, &mut out));
        for i in 0..plane {
            for c in 0..3 {
                let want = ((c * plane + i) * 7 + c * 13) % 256;
                assert_eq!(out[i * 3 + c] as usize, want, "pixel {i} channel {c}");
            }
        }
        assert!(!tensor_to_rgb8(&tensor[1..], w, h, &mut out));
    }

    #[test]
    fn offers_recycle_two_buffers_and_skip_when_both_are_out() {
        let (tap, sink) = channel(4, 2);
        let t = vec![0.5f32; 24];
        assert!(tap.offer(&t, RosTime::from_ns(1)));
        assert!(tap.offer(&t, RosTime::from_ns(2)));
        assert!(
            !tap.offer(&t, RosTime::from_ns(3)),
            "both buffers in flight"
        );
        assert_eq!(sink.skipped.load(Ordering::Relaxed), 1);
        let a = sink.full.recv().unwrap();
        assert_eq!(
            (a.header.stamp, a.width, a.height, a.step),
            (Time::from_ns(1), 4, 2, 12)
        );
        assert_eq!(a.encoding, "rgb8");
        assert!(a.data.iter().all(|&v| v == 128));
        sink.empty.send(a).unwrap();
        assert!(
            tap.offer(&t, RosTime::from_ns(4)),
            "a returned buffer is used again"
        );
        assert!(
            !tap.offer(&[0.0; 3], RosTime::from_ns(5)),
            "wrong tensor size is skipped"
        );
    }
}
