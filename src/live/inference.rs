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
    CompressedCodec, ControlInput, InferenceLoop, NodeParams, PayloadKind, Perception,
    PerceptionCounters, PerceptionStep,
};
use crate::time::MonoTime;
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
) -> std::io::Result<std::thread::JoinHandle<PerceptionCounters>> {
    let (shared, stop) = (Arc::clone(shared), Arc::clone(stop));
    let inference = InferenceLoop::new(perception, params.inference_period_ns());
    let period = Duration::from_nanos(params.inference_period_ns());
    std::thread::Builder::new()
        .name("e2e-inference".into())
        .spawn(move || run(inference, shared, tx, period, stop, crop))
}

/// Runs until `stop` is set: the core's [`InferenceLoop`], with the slot
/// behind the camera callback's mutex and the stages on the monotonic clock.
/// Returns the final counters (the run report's camera figures).
pub fn run(
    mut inference: InferenceLoop,
    shared: Arc<SharedSlot>,
    tx: mpsc::Sender<ControlInput>,
    period: Duration,
    stop: Arc<AtomicBool>,
    crop: Option<CropTap>,
) -> PerceptionCounters {
    let mut restart_bands = [false; 2];
    let mut last = PerceptionCounters::default();
    while !stop.load(Ordering::Relaxed) {
        // Take the newest frame if the gate admits it; else wait for the
        // next one (at most a period, to keep checking `stop`).
        let (taken, stats) = {
            let Ok(mut slot) = shared.slot.lock() else {
                return last;
            };
            let mut taken = inference.take(&mut slot);
            if !taken {
                if let Ok((mut s, _)) = shared.fresh.wait_timeout(slot, period) {
                    taken = inference.take(&mut s);
                    slot = s;
                } else {
                    return last;
                }
            }
            (taken, slot.stats())
        };
        last = inference.counters(stats);
        if !taken {
            continue;
        }
        let now = || MonoTime::from_ns(monotonic_ns());
        let step = inference.run(now(), now, |_| {});
        if let Some(PerceptionStep::Estimate(e)) = &step {
            note_restart_bands(&inference, &mut restart_bands);
            if let Some(tap) = &crop {
                tap.offer(
                    inference.perception().preprocessor().tensor(),
                    e.frame_stamp_ns,
                );
            }
        }
        if let Some(input) = step.as_ref().and_then(PerceptionStep::control_input) {
            let _ = tx.try_send(input);
        }
        last = inference.counters(stats);
        let _ = tx.try_send(ControlInput::PerceptionCounters(last));
    }
    if let Ok(slot) = shared.slot.lock() {
        last = inference.counters(slot.stats());
    }
    last
}

/// Logs whether the camera's JPEGs carry restart markers, which decide how
/// much of each frame is decoded: once for each answer (`logged`: without,
/// with).
fn note_restart_bands(inference: &InferenceLoop, logged: &mut [bool; 2]) {
    let jpeg = matches!(
        inference.frame().meta.map(|m| m.kind),
        Some(PayloadKind::Compressed {
            codec: CompressedCodec::Jpeg
        })
    );
    if !jpeg {
        return;
    }
    let band = inference.perception().preprocessor().last_restart_band();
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
