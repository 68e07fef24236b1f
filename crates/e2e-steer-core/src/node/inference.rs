//! One iteration of the inference loop: take the newest frame if the rate
//! gate admits it -> [`Perception::step`] -> what the control half is told.
//! The live node runs it on its `e2e-inference` thread (taking under the
//! slot's lock, the step outside it); replay and the HIL harness run it on
//! their simulated clock. Only the clocks differ.

use super::control::{ControlInput, PerceptionCounters};
use super::perception::{Perception, PerceptionStep};
use super::rate::FrameRateGate;
use super::slot::{Frame, FrameSlot, SlotStats};
use crate::model::Prediction;
use crate::time::MonoTime;

/// The perception half with its rate gate and the buffer of the frame taken.
pub struct InferenceLoop {
    perception: Perception,
    gate: FrameRateGate,
    frame: Frame,
}

impl InferenceLoop {
    /// Takes at most one frame per `period_ns` (`node.inference_rate_hz`).
    pub fn new(perception: Perception, period_ns: u64) -> Self {
        Self {
            perception,
            gate: FrameRateGate::new(period_ns),
            frame: Frame::default(),
        }
    }

    /// Whether a frame received at `recv_ns` would be taken.
    pub fn admits(&self, recv_ns: MonoTime) -> bool {
        self.gate.admits(recv_ns)
    }

    /// Takes the newest frame from `slot` if the rate gate admits it (the
    /// live node calls it under the slot's lock). `false`: nothing taken.
    pub fn take(&mut self, slot: &mut FrameSlot) -> bool {
        if !slot.take_received_since(self.gate.earliest_recv_ns(), &mut self.frame) {
            return false;
        }
        if let Some(meta) = self.frame.meta {
            self.gate.taken(meta.recv_ns);
        }
        true
    }

    /// [`Perception::step`] on the frame taken last, at `now_ns`;
    /// `stage` gives the time after each stage and `on_prediction` sees
    /// the model's whole prediction (see there). `None` if no frame was
    /// ever taken.
    pub fn run(
        &mut self,
        now: MonoTime,
        stage: impl FnMut() -> MonoTime,
        on_prediction: impl FnOnce(&Prediction<'_>),
    ) -> Option<PerceptionStep> {
        self.perception.step(&self.frame, now, stage, on_prediction)
    }

    /// The frame taken last.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    pub fn perception(&self) -> &Perception {
        &self.perception
    }

    /// The perception half and the frame taken last, for a caller that
    /// times the step itself (replay's timing report).
    pub fn parts_mut(&mut self) -> (&mut Perception, &Frame) {
        (&mut self.perception, &self.frame)
    }

    /// The perception counters with the slot's own.
    pub fn counters(&self, slot: SlotStats) -> PerceptionCounters {
        self.perception.counters(slot.received, slot.not_newest)
    }
}

impl PerceptionStep {
    /// What the control half is told of this step: the estimate, or the
    /// failure; nothing for a stale frame (the stall watchdog sees to it).
    pub fn control_input(&self) -> Option<ControlInput> {
        match *self {
            PerceptionStep::Estimate(e) => Some(ControlInput::Estimate(e)),
            PerceptionStep::Failed { stamp_ns, failure } => Some(ControlInput::PerceptionFailed {
                frame_stamp_ns: stamp_ns,
                failure,
            }),
            PerceptionStep::Stale { .. } => None,
        }
    }
}
