//! The perception half of the node core: newest frame -> staleness check ->
//! pre-processing -> model -> [`Estimate`]. Pure computation on buffers
//! allocated once; time comes from the caller (`now_ns` and a stage clock
//! that the live node reads from the monotonic clock and replay holds at
//! the simulated tick).

use super::control::{Estimate, PerceptionCounters, PerceptionFailure};
use super::slot::{Frame, PayloadKind};
use crate::model::{ModelError, Prediction, SteeringModel};
use crate::preprocess::Preprocessor;
use crate::time::{MonoTime, RosTime};

/// What one step did with the frame it was given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PerceptionStep {
    /// The frame was older than the maximum age: dropped, never steered on.
    Stale {
        stamp_ns: RosTime,
        age_ns: u64,
    },
    /// Decoding or inference failed (the error is kept for logging).
    Failed {
        stamp_ns: RosTime,
        failure: PerceptionFailure,
    },
    Estimate(Estimate),
}

/// Pre-processor and model with the node's staleness rule and counters.
pub struct Perception {
    pre: Preprocessor,
    model: SteeringModel,
    max_frame_age_ns: u64,
    counters: PerceptionCounters,
    last_error: Option<String>,
    /// Logging of decode and inference failures, each on its own.
    failure_log: [FailureLog; 2],
}

/// When to log the failures of one kind: the first one at once, with its
/// frame stamp; later ones at most once a second, with the stamp of the
/// frame logged and how many were not logged since.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FailureLog {
    /// Stamp of the first failing frame.
    pub first_stamp: Option<RosTime>,
    pub count: u64,
    last_log_ns: Option<u64>,
    suppressed: u64,
}

impl FailureLog {
    /// A failure at `now_ns` of the frame stamped `stamp`: `Some(n)` if it
    /// should be logged now, `n` being the failures left unlogged since
    /// the last line.
    pub fn note(&mut self, stamp: RosTime, now_ns: u64) -> Option<u64> {
        self.count += 1;
        if self.first_stamp.is_none() {
            self.first_stamp = Some(stamp);
        }
        let due = self
            .last_log_ns
            .is_none_or(|t| now_ns.saturating_sub(t) >= 1_000_000_000);
        if due {
            self.last_log_ns = Some(now_ns);
            Some(std::mem::take(&mut self.suppressed))
        } else {
            self.suppressed += 1;
            None
        }
    }
}

fn failure_index(f: PerceptionFailure) -> usize {
    match f {
        PerceptionFailure::Decode => 0,
        PerceptionFailure::Inference => 1,
    }
}

impl Perception {
    pub fn new(pre: Preprocessor, model: SteeringModel, max_frame_age_ns: u64) -> Self {
        Self {
            pre,
            model,
            max_frame_age_ns,
            counters: PerceptionCounters::default(),
            last_error: None,
            failure_log: [FailureLog::default(); 2],
        }
    }

    pub fn model(&self) -> &SteeringModel {
        &self.model
    }
    pub fn preprocessor(&self) -> &Preprocessor {
        &self.pre
    }

    /// Counters; `frames_received` and `dropped_not_newest` come from the
    /// slot, which the caller owns, so it passes them in.
    pub fn counters(&self, frames_received: u64, dropped_not_newest: u64) -> PerceptionCounters {
        PerceptionCounters {
            frames_received,
            dropped_not_newest,
            ..self.counters
        }
    }

    /// The last decode or inference error, for diagnostics.
    pub fn last_error(&self) -> Option<&str> {
        self.last_error.as_deref()
    }

    /// The failures of one kind so far (count, first frame stamp).
    pub fn failures(&self, kind: PerceptionFailure) -> FailureLog {
        self.failure_log[failure_index(kind)]
    }

    /// Processes one frame taken from the slot at `now`. `stage` gives the
    /// time after each stage (pre-processed, inferred). `on_prediction`
    /// sees the model's full prediction (distribution) before it is dropped.
    pub fn step(
        &mut self,
        frame: &Frame,
        now: MonoTime,
        mut stage: impl FnMut() -> MonoTime,
        on_prediction: impl FnOnce(&Prediction<'_>),
    ) -> Option<PerceptionStep> {
        let now_ns = now.ns();
        let meta = frame.meta?;
        let age_ns = now.since(meta.exposure_ns);
        if age_ns > self.max_frame_age_ns {
            self.counters.dropped_stale += 1;
            return Some(PerceptionStep::Stale {
                stamp_ns: meta.stamp_ns,
                age_ns,
            });
        }
        let data = &frame.data;
        let tensor = match meta.kind {
            PayloadKind::Compressed { codec } => self.pre.process_compressed(codec.as_str(), data),
            PayloadKind::Raw {
                width,
                height,
                step,
                encoding,
            } => self.pre.process_raw(
                width as usize,
                height as usize,
                step as usize,
                encoding.as_str(),
                data,
            ),
        };
        let tensor = match tensor {
            Ok(t) => t,
            Err(e) => {
                self.counters.decode_errors += 1;
                let msg = e.to_string();
                self.note_error(PerceptionFailure::Decode, msg, meta.stamp_ns, now_ns);
                return Some(PerceptionStep::Failed {
                    stamp_ns: meta.stamp_ns,
                    failure: PerceptionFailure::Decode,
                });
            }
        };
        let preprocessed_ns = stage();
        let angle = match self.model.infer(tensor) {
            Ok(p) => {
                on_prediction(&p);
                Ok(p.angle_rad)
            }
            Err(e) => Err(e),
        };
        let inferred_ns = stage();
        match angle {
            Ok(a) if a.is_finite() => {
                self.counters.estimates += 1;
                Some(PerceptionStep::Estimate(Estimate {
                    frame_seq: meta.seq,
                    frame_stamp_ns: meta.stamp_ns,
                    frame_recv_ns: meta.recv_ns,
                    preprocessed_ns,
                    inferred_ns,
                    model_angle_rad: f64::from(a),
                    frame_id: meta.frame_id,
                }))
            }
            other => {
                self.counters.inference_errors += 1;
                let msg = match other {
                    Err(e) => e.to_string(),
                    Ok(_) => ModelError::NonFinite {
                        output: "angle",
                        index: 0,
                    }
                    .to_string(),
                };
                self.note_error(PerceptionFailure::Inference, msg, meta.stamp_ns, now_ns);
                Some(PerceptionStep::Failed {
                    stamp_ns: meta.stamp_ns,
                    failure: PerceptionFailure::Inference,
                })
            }
        }
    }

    /// Keeps the error and logs it with the frame's stamp: the first
    /// failure of each kind at once, later ones at most once a second per
    /// kind (logging must not slow the hot path down when every frame
    /// fails, and a flood of decode errors must not hide the first
    /// inference error).
    fn note_error(&mut self, kind: PerceptionFailure, msg: String, stamp: RosTime, now_ns: u64) {
        let log = &mut self.failure_log[failure_index(kind)];
        if let Some(unlogged) = log.note(stamp, now_ns) {
            let first = log.count == 1;
            tracing::warn!(
                reason = ?kind,
                stamp_s = stamp.ns() as f64 * 1e-9,
                first,
                failures = log.count,
                unlogged,
                error = %msg,
                "perception failed"
            );
        }
        self.last_error = Some(msg);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 17, defect 6: each kind of failure is logged on its own, the
    /// first one at once with its frame stamp.
    #[test]
    fn each_failure_kind_logs_its_first_frame_at_once() {
        let mut decode = FailureLog::default();
        let mut inference = FailureLog::default();
        let s = RosTime::from_ns;
        assert_eq!(decode.note(s(100), 0), Some(0));
        assert_eq!(decode.note(s(200), 1_000), None);
        assert_eq!(decode.note(s(300), 2_000), None);
        // an inference failure in the same second is still logged
        assert_eq!(inference.note(s(400), 3_000), Some(0));
        // a second later, decode logs again and says what it skipped
        assert_eq!(decode.note(s(500), 1_000_000_000), Some(2));
        assert_eq!(decode.first_stamp, Some(s(100)));
        assert_eq!(decode.count, 4);
        assert_eq!(inference.first_stamp, Some(s(400)));
    }
}
