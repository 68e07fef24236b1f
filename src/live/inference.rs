//! The inference thread: it takes the newest frame from the slot as soon as
//! it arrives, at most at the configured rate ([`FrameRateGate`]), runs the
//! perception half and hands the result to the control loop. It never
//! queues frames.
//! With a [`CropTap`] it also hands the model's input to the
//! `/e2e_steer/cropped_image` publisher (never waiting for it).

use super::camera::SharedSlot;
use super::crop_tap::CropTap;
use crate::can::clock::monotonic_ns;
use crate::node::{
    CompressedCodec, ControlInput, Frame, FrameRateGate, NodeParams, PayloadKind, Perception,
    PerceptionStep,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::mpsc;

/// Starts [`run`] on the node's `e2e-inference` thread at the period of
/// `params` (the live node and the node bench wire it through here).
pub fn spawn(
    perception: Perception,
    shared: &Arc<SharedSlot>,
    tx: mpsc::Sender<ControlInput>,
    params: &NodeParams,
    stop: &Arc<AtomicBool>,
    crop: Option<CropTap>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    let (shared, stop) = (Arc::clone(shared), Arc::clone(stop));
    let period_ns = params.inference_period_ns();
    std::thread::Builder::new()
        .name("e2e-inference".into())
        .spawn(move || run(perception, shared, tx, period_ns, stop, crop))
}

/// Runs until `stop` is set.
pub fn run(
    mut perception: Perception,
    shared: Arc<SharedSlot>,
    tx: mpsc::Sender<ControlInput>,
    period_ns: u64,
    stop: Arc<AtomicBool>,
    crop: Option<CropTap>,
) {
    let mut frame = Frame::default();
    let mut gate = FrameRateGate::new(period_ns);
    let mut restart_bands = [false; 2];
    while !stop.load(Ordering::Relaxed) {
        // Take the newest frame if the gate admits it; else wait for the
        // next one (at most a period, to keep checking `stop`).
        let (taken, stats) = {
            let Ok(mut slot) = shared.slot.lock() else {
                return;
            };
            let since = gate.earliest_recv_ns();
            let mut taken = slot.take_received_since(since, &mut frame);
            if !taken {
                let timeout = Duration::from_nanos(period_ns);
                if let Ok((mut s, _)) = shared.fresh.wait_timeout(slot, timeout) {
                    taken = s.take_received_since(since, &mut frame);
                    slot = s;
                } else {
                    return;
                }
            }
            (taken, slot.stats())
        };
        if !taken {
            continue;
        }
        if let Some(meta) = frame.meta {
            gate.taken(meta.recv_ns);
        }
        let tick = monotonic_ns();
        let step = perception.step(&frame, tick, monotonic_ns, |_| {});
        let input = match step {
            Some(PerceptionStep::Estimate(e)) => {
                note_restart_bands(&perception, &frame, &mut restart_bands);
                if let Some(tap) = &crop {
                    tap.offer(perception.preprocessor().tensor(), e.frame_stamp_ns);
                }
                Some(ControlInput::Estimate(e))
            }
            Some(PerceptionStep::Failed { stamp_ns, failure }) => {
                Some(ControlInput::PerceptionFailed {
                    frame_stamp_ns: stamp_ns,
                    failure,
                })
            }
            Some(PerceptionStep::Stale { .. }) | None => None,
        };
        if let Some(i) = input {
            let _ = tx.try_send(i);
        }
        let counters = perception.counters(stats.received, stats.not_newest);
        let _ = tx.try_send(ControlInput::PerceptionCounters(counters));
    }
}

/// Logs whether the camera's JPEGs carry restart markers, which decide how
/// much of each frame is decoded: once for each answer (`logged`: without,
/// with).
fn note_restart_bands(perception: &Perception, frame: &Frame, logged: &mut [bool; 2]) {
    let jpeg = matches!(
        frame.meta.map(|m| m.kind),
        Some(PayloadKind::Compressed {
            codec: CompressedCodec::Jpeg
        })
    );
    if !jpeg {
        return;
    }
    let band = perception.preprocessor().last_restart_band();
    let done = &mut logged[usize::from(band.is_some())];
    if std::mem::replace(done, true) {
        return;
    }
    match band {
        Some(b) => tracing::info!(
            first_row = b.first_row,
            rows = b.rows,
            "camera JPEGs carry restart markers: decoding only rows {}..{}",
            b.first_row,
            b.first_row + b.rows
        ),
        None => tracing::info!(
            "camera JPEGs carry no restart markers: every row down to the crop's bottom is \
             entropy-decoded (restart markers from the camera driver save about 1.2 ms per \
             frame, docs/performance.md)"
        ),
    }
}
