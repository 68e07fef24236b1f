//! The real-time harness's CAN endpoint: the core's [`HilWorld`] (the
//! simulated Lexus and its PACMod) on a real bus, plus the bookkeeping of
//! what the harness observes of the node: every frame the node put on the
//! bus (the world's receive side), and the node's `SteeringCommand` and
//! `Intervention` messages as inputs. After the run, [`RtWorld::finish`]
//! turns that into the same [`RunRecord`] the `--fast` run produces, so
//! both are scored by the same `sim::score`.

use super::frames::{FrameStatus, HilFrame};
use crate::can::{CanFrame, Endpoint, TimedFrame};
use crate::msgs::Intervention;
use crate::pacmod::{Codec, MessageKind};
use crate::sim::record::{CommandSample, LatencySample, RunEvent, RunRecord};
use crate::sim::world::{HilWorld, WorldOutput};
use std::collections::HashMap;

/// Something the harness heard from the node over DDS (harness clock, ns).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Observed {
    /// `/e2e_steer/steering_cmd`.
    Command {
        recv_ns: u64,
        /// The frame's capture time (the image stamp, back on the harness clock).
        capture_ns: u64,
        /// When the node latched it (capture + the message's `frame_age_s`).
        latch_ns: u64,
        setpoint_rad: f64,
        model_rad: f64,
        engaged: bool,
    },
    /// `/e2e_steer/interventions`.
    Intervention {
        recv_ns: u64,
        /// The message's stamp (when the node saw the override), harness clock.
        t_ns: u64,
        cause: u8,
    },
}

/// The coarse cause name of an `Intervention.cause` (as
/// [`super::coarse_cause`] names the in-process ones).
pub fn cause_name(cause: u8) -> &'static str {
    match cause {
        Intervention::CAUSE_STEERING => "steering",
        Intervention::CAUSE_BRAKE => "brake",
        Intervention::CAUSE_ACCEL => "accel",
        Intervention::CAUSE_SYSTEM => "system",
        _ => "unknown",
    }
}

/// The world plus what was observed of the node.
pub struct RtWorld {
    world: HilWorld,
    steering_cmd_id: u32,
    /// Every frame received from the bus (the node's), at its arrival.
    node_frames: Vec<(u64, CanFrame)>,
    observed: Vec<Observed>,
}

impl RtWorld {
    pub fn new(world: HilWorld, codec: &Codec) -> Self {
        Self {
            world,
            steering_cmd_id: codec.id(MessageKind::SteeringCmd),
            node_frames: Vec::new(),
            observed: Vec::new(),
        }
    }

    pub fn world(&self) -> &HilWorld {
        &self.world
    }

    /// The STEERING_CMD frames among the node's, so far.
    pub fn steering_cmds(&self) -> usize {
        self.node_frames
            .iter()
            .filter(|(_, f)| f.id == self.steering_cmd_id && !f.extended)
            .count()
    }

    pub fn observed(&self) -> &[Observed] {
        &self.observed
    }

    /// Ends the run at `end_ns`: the record with the node's commands
    /// (each tied to its frame by the capture stamp), the latency of each
    /// (its capture to the first STEERING_CMD on the bus at or after its
    /// latch, as `--fast` measures it), and the node's interventions; the
    /// frames' statuses (used, or no command); and the node's frames.
    pub fn finish(
        self,
        end_ns: u64,
        mut frames: Vec<HilFrame>,
    ) -> (RunRecord, Vec<HilFrame>, Vec<(u64, CanFrame)>) {
        let mut record = self.world.into_record(end_ns);
        let by_capture: HashMap<u64, usize> = frames
            .iter()
            .enumerate()
            .map(|(i, f)| (f.capture_ns, i))
            .collect();
        let cmd_times: Vec<u64> = self
            .node_frames
            .iter()
            .filter(|(_, f)| f.id == self.steering_cmd_id && !f.extended)
            .map(|(t, _)| *t)
            .collect();
        let mut commands = Vec::new();
        for o in &self.observed {
            match *o {
                Observed::Command {
                    capture_ns,
                    latch_ns,
                    setpoint_rad,
                    model_rad,
                    engaged,
                    ..
                } => {
                    let idx = by_capture.get(&capture_ns).copied();
                    if let Some(i) = idx {
                        let f = &mut frames[i];
                        f.status = FrameStatus::Used;
                        f.tick_ns = Some(latch_ns);
                        f.model_rad = Some(model_rad);
                        f.setpoint_rad = Some(setpoint_rad);
                        f.engaged = Some(engaged);
                    }
                    commands.push(CommandSample {
                        t_ns: latch_ns,
                        capture_ns,
                        frame: idx.map(|i| frames[i].frame),
                        setpoint_rad,
                        model_rad,
                        engaged,
                    });
                }
                Observed::Intervention { t_ns, cause, .. } => {
                    let name = cause_name(cause);
                    record.events.push(RunEvent::Intervention {
                        t_ns,
                        cause: name.to_string(),
                        coarse: name.to_string(),
                    });
                }
            }
        }
        commands.sort_by_key(|c| c.t_ns);
        let mut next = 0usize;
        for c in &commands {
            let i = cmd_times[next..].partition_point(|&t| t < c.t_ns) + next;
            if let Some(&bus_ns) = cmd_times.get(i) {
                record.latency.push(LatencySample {
                    capture_ns: c.capture_ns,
                    bus_ns,
                });
                next = i + 1;
            }
        }
        record.commands = commands;
        record.events.sort_by_key(RunEvent::t_ns);
        for f in &mut frames {
            if f.status == FrameStatus::Pending {
                f.status = FrameStatus::NoCommand;
            }
        }
        (record, frames, self.node_frames)
    }
}

impl Endpoint for RtWorld {
    type Input = Observed;
    type Output = WorldOutput;

    fn handle_frame(&mut self, frame: &TimedFrame, now_ns: u64) {
        self.node_frames.push((now_ns, frame.frame));
        self.world.handle_frame(frame, now_ns);
    }

    fn handle_input(&mut self, input: Observed, _now_ns: u64) {
        self.observed.push(input);
    }

    fn handle_timeout(&mut self, now_ns: u64) {
        self.world.handle_timeout(now_ns);
    }

    fn poll_transmit(&mut self, now_ns: u64) -> Option<CanFrame> {
        self.world.poll_transmit(now_ns)
    }

    fn poll_output(&mut self) -> Option<WorldOutput> {
        self.world.poll_output()
    }

    fn next_deadline(&self) -> Option<u64> {
        self.world.next_deadline()
    }

    fn is_finished(&self) -> bool {
        self.world.is_finished()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::world::{Capture, WorldParams};
    use crate::sim::{generate, GeneratorOptions, Pose};

    fn frame(n: u64, t: u64) -> HilFrame {
        HilFrame::new(
            &Capture {
                frame: n,
                t_ns: t,
                leg: 0,
                pose: Pose {
                    x_m: 0.0,
                    y_m: 0.0,
                    yaw_rad: 0.0,
                },
                s_m: 0.0,
                speed_m_s: 5.0,
                corrupt: false,
            },
            t + 1_000_000,
        )
    }

    /// Commands are tied to their frames by the stamp, each one's latency
    /// runs to the first STEERING_CMD at or after its latch, interventions
    /// become events in time order.
    #[test]
    fn observations_become_the_fast_runs_record() {
        let road = generate(&GeneratorOptions {
            length_m: 200.0,
            side_roads: 0,
            ..GeneratorOptions::default()
        })
        .expect("road");
        let track = road.track(crate::sim::Direction::Forward).expect("track");
        let world = HilWorld::new(WorldParams::default(), vec![(track, 1)], 0);
        let codec = Codec::new(crate::pacmod::DbcVersion::default());
        let mut rt = RtWorld::new(world, &codec);
        let cmd = CanFrame::new(codec.id(MessageKind::SteeringCmd), [0; 8]);
        for t in [10, 40, 70, 100] {
            rt.handle_frame(
                &TimedFrame {
                    t_ns: t * 1_000_000,
                    frame: cmd,
                },
                t * 1_000_000,
            );
        }
        let ms = 1_000_000;
        rt.handle_input(
            Observed::Command {
                recv_ns: 60 * ms,
                capture_ns: 33 * ms,
                latch_ns: 45 * ms,
                setpoint_rad: 0.1,
                model_rad: 0.2,
                engaged: true,
            },
            60 * ms,
        );
        rt.handle_input(
            Observed::Intervention {
                recv_ns: 90 * ms,
                t_ns: 2 * ms,
                cause: Intervention::CAUSE_STEERING,
            },
            90 * ms,
        );
        let (rec, frames, node) = rt.finish(120 * ms, vec![frame(0, 0), frame(1, 33 * ms)]);
        assert_eq!(node.len(), 4);
        assert_eq!(rec.commands.len(), 1);
        assert_eq!(rec.commands[0].frame, Some(1));
        assert_eq!(rec.commands[0].t_ns, 45 * ms);
        assert_eq!(
            rec.latency,
            vec![LatencySample {
                capture_ns: 33 * ms,
                bus_ns: 70 * ms
            }]
        );
        assert_eq!(frames[0].status, FrameStatus::NoCommand);
        assert_eq!(frames[1].status, FrameStatus::Used);
        let times: Vec<u64> = rec.events.iter().map(RunEvent::t_ns).collect();
        let mut sorted = times.clone();
        sorted.sort_unstable();
        assert_eq!(times, sorted);
        assert!(rec.events.iter().any(|e| matches!(
            e,
            RunEvent::Intervention { coarse, .. } if coarse == "steering"
        )));
    }
}
