//! The async loop that runs a sans-IO CAN endpoint (the node's PACMod
//! controller, the simulated PACMod) on any [`CanBus`].
//!
//! The endpoint never sees a socket or a clock: the driver feeds it
//! received frames, bus events, user inputs and the time, asks it for the
//! frames it wants sent (`poll_transmit`) and its outputs (`poll_output`),
//! and sleeps until its `next_deadline` (on a timerfd when the clock is
//! `CLOCK_MONOTONIC`: tokio's sleep rounds up to the next millisecond).
//! Node, HIL harness and simulator share this one loop.

use super::bus::CanBus;
use super::clock::Clock;
use super::timer::FineTimer;
use super::{BusEvent, Endpoint};
use std::future::Future;
use tokio::sync::mpsc;

/// Why [`drive`] returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DriveEnd {
    /// The stop future completed.
    Stopped,
    /// The bus closed for good.
    BusClosed,
    /// The endpoint said it has nothing left to do ([`Endpoint::is_finished`]).
    Finished,
}

/// Counters of one [`drive`] run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DriveReport {
    pub end: DriveEnd,
    pub frames_in: u64,
    pub frames_out: u64,
    pub bus_events: u64,
    pub send_errors: u64,
    pub inputs: u64,
    pub outputs: u64,
    /// Outputs dropped because the output channel was full or closed.
    pub outputs_dropped: u64,
    /// Endpoint deadlines handled, and how late the loop woke for them
    /// (now - deadline): the wake-up latency that shows as gaps between
    /// periodic frames (a frame due 33 ms after the last one and sent 8 ms
    /// late is a 41 ms gap).
    pub deadlines: u64,
    pub deadline_late_max_ns: u64,
    pub deadlines_late_over_5ms: u64,
}

/// Channels between the application and a driven endpoint (both optional).
pub struct DriveIo<I, O> {
    pub inputs: Option<mpsc::Receiver<I>>,
    pub outputs: Option<mpsc::Sender<O>>,
}

impl<I, O> Default for DriveIo<I, O> {
    fn default() -> Self {
        Self {
            inputs: None,
            outputs: None,
        }
    }
}

/// Runs `ep` on `bus` until `stop` completes or the bus closes. With a
/// `CLOCK_MONOTONIC` clock ([`Clock::is_monotonic`]) the runtime must have
/// IO enabled (deadlines are waited for on a timerfd).
pub async fn drive<B, E, C, S>(
    bus: &mut B,
    ep: &mut E,
    clock: &C,
    mut io: DriveIo<E::Input, E::Output>,
    stop: S,
) -> DriveReport
where
    B: CanBus,
    E: Endpoint,
    C: Clock,
    S: Future<Output = ()>,
{
    let mut r = DriveReport {
        end: DriveEnd::Stopped,
        frames_in: 0,
        frames_out: 0,
        bus_events: 0,
        send_errors: 0,
        inputs: 0,
        outputs: 0,
        outputs_dropped: 0,
        deadlines: 0,
        deadline_late_max_ns: 0,
        deadlines_late_over_5ms: 0,
    };
    tokio::pin!(stop);
    let mut inputs_open = io.inputs.is_some();
    let mut fine = if clock.is_monotonic() {
        FineTimer::new().ok()
    } else {
        None
    };
    loop {
        let now = clock.now_ns();
        if let Some(d) = ep.next_deadline().filter(|&d| d <= now) {
            let late = now - d;
            r.deadlines += 1;
            r.deadline_late_max_ns = r.deadline_late_max_ns.max(late);
            if late > 5_000_000 {
                r.deadlines_late_over_5ms += 1;
            }
            ep.handle_timeout(now);
        }
        flush(bus, ep, now, &mut io.outputs, &mut r);
        if ep.is_finished() {
            r.end = DriveEnd::Finished;
            return r;
        }
        let deadline = ep.next_deadline();
        tokio::select! {
            biased;
            _ = &mut stop => {
                r.end = DriveEnd::Stopped;
                return r;
            }
            ev = bus.recv() => {
                let now = clock.now_ns();
                match ev {
                    None => {
                        r.end = DriveEnd::BusClosed;
                        return r;
                    }
                    Some(BusEvent::Frame(f)) => {
                        r.frames_in += 1;
                        ep.handle_frame(&f, now);
                    }
                    Some(other) => {
                        r.bus_events += 1;
                        ep.handle_bus_event(&other, now);
                    }
                }
            }
            input = recv_opt(&mut io.inputs), if inputs_open => match input {
                Some(i) => {
                    r.inputs += 1;
                    ep.handle_input(i, clock.now_ns());
                }
                None => inputs_open = false,
            },
            _ = sleep_opt(deadline, clock, &mut fine) => {}
        }
    }
}

fn flush<B: CanBus, E: Endpoint>(
    bus: &B,
    ep: &mut E,
    now: u64,
    outputs: &mut Option<mpsc::Sender<E::Output>>,
    r: &mut DriveReport,
) {
    while let Some(f) = ep.poll_transmit(now) {
        match bus.send(f) {
            Ok(()) => r.frames_out += 1,
            Err(e) => {
                r.send_errors += 1;
                ep.handle_send_error(e, now);
            }
        }
    }
    while let Some(o) = ep.poll_output() {
        r.outputs += 1;
        match outputs {
            Some(tx) => {
                if tx.try_send(o).is_err() {
                    r.outputs_dropped += 1;
                }
            }
            None => r.outputs_dropped += 1,
        }
    }
}

async fn recv_opt<T>(rx: &mut Option<mpsc::Receiver<T>>) -> Option<T> {
    match rx {
        Some(rx) => rx.recv().await,
        None => std::future::pending().await,
    }
}

async fn sleep_opt<C: Clock>(deadline: Option<u64>, clock: &C, fine: &mut Option<FineTimer>) {
    let Some(d) = deadline else {
        return std::future::pending().await;
    };
    if let Some(t) = fine {
        if t.sleep_until(d, || clock.now_ns()).await.is_ok() {
            return;
        }
    }
    tokio::time::sleep_until(clock.instant_at(d)).await
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::clock::{Clock, MonotonicClock};
    use crate::can::inproc::InProcHub;
    use crate::can::{CanFrame, TimedFrame};
    use std::time::Duration;

    /// Sends a counter frame every 10 ms; echoes inputs as outputs; counts
    /// received frames.
    struct Ticker {
        period_ns: u64,
        next_ns: Option<u64>,
        due: bool,
        seq: u8,
        heard: Vec<TimedFrame>,
        out: Vec<u32>,
        events: u32,
    }

    impl Endpoint for Ticker {
        type Input = u32;
        type Output = u32;
        fn handle_frame(&mut self, frame: &TimedFrame, _now_ns: u64) {
            self.heard.push(*frame);
        }
        fn handle_bus_event(&mut self, _event: &BusEvent, _now_ns: u64) {
            self.events += 1;
        }
        fn handle_input(&mut self, input: u32, _now_ns: u64) {
            self.out.push(input * 2);
        }
        fn handle_timeout(&mut self, now_ns: u64) {
            match self.next_ns {
                None => self.next_ns = Some(now_ns + self.period_ns),
                Some(n) if now_ns >= n => {
                    self.due = true;
                    self.next_ns = Some(n + self.period_ns);
                }
                _ => {}
            }
        }
        fn poll_transmit(&mut self, _now_ns: u64) -> Option<CanFrame> {
            if !self.due {
                return None;
            }
            self.due = false;
            self.seq = self.seq.wrapping_add(1);
            Some(CanFrame::new(0x100, [self.seq; 8]))
        }
        fn poll_output(&mut self) -> Option<u32> {
            self.out.pop()
        }
        fn next_deadline(&self) -> Option<u64> {
            Some(self.next_ns.unwrap_or(0))
        }
    }

    fn ticker() -> Ticker {
        Ticker {
            period_ns: 10_000_000,
            next_ns: None,
            due: false,
            seq: 0,
            heard: vec![],
            out: vec![],
            events: 0,
        }
    }

    /// A deadline 20 ms in the past when the loop starts: handled at once,
    /// counted, and its lateness is at least those 20 ms.
    struct Overdue {
        deadline: Option<u64>,
    }

    impl Endpoint for Overdue {
        type Input = ();
        type Output = ();
        fn handle_frame(&mut self, _: &TimedFrame, _: u64) {}
        fn handle_timeout(&mut self, _: u64) {
            self.deadline = None;
        }
        fn poll_transmit(&mut self, _: u64) -> Option<CanFrame> {
            None
        }
        fn next_deadline(&self) -> Option<u64> {
            self.deadline
        }
        fn is_finished(&self) -> bool {
            self.deadline.is_none()
        }
    }

    #[tokio::test]
    async fn late_deadlines_are_counted_with_their_lateness() {
        let hub = InProcHub::new(MonotonicClock);
        let mut bus = hub.endpoint(4);
        let now = MonotonicClock.now_ns();
        let mut ep = Overdue {
            deadline: Some(now - 20_000_000),
        };
        let r = drive(
            &mut bus,
            &mut ep,
            &MonotonicClock,
            DriveIo::default(),
            std::future::pending(),
        )
        .await;
        assert_eq!(r.end, DriveEnd::Finished);
        assert_eq!(r.deadlines, 1);
        assert_eq!(r.deadlines_late_over_5ms, 1);
        assert!(r.deadline_late_max_ns >= 20_000_000, "{r:?}");
    }

    #[tokio::test]
    async fn two_endpoints_exchange_frames_on_schedule_and_io_flows() {
        let hub = InProcHub::new(MonotonicClock);
        let mut bus_a = hub.endpoint(64);
        let mut bus_b = hub.endpoint(64);
        let mut a = ticker();
        let mut b = ticker();
        let (in_tx, in_rx) = mpsc::channel(4);
        let (out_tx, mut out_rx) = mpsc::channel(4);
        in_tx.send(21).await.unwrap();
        let stop = tokio::time::sleep(Duration::from_millis(205));
        let stop_b = tokio::time::sleep(Duration::from_millis(205));
        let (ra, rb) = tokio::join!(
            drive(
                &mut bus_a,
                &mut a,
                &MonotonicClock,
                DriveIo {
                    inputs: Some(in_rx),
                    outputs: Some(out_tx)
                },
                stop
            ),
            drive(
                &mut bus_b,
                &mut b,
                &MonotonicClock,
                DriveIo::default(),
                stop_b
            ),
        );
        assert_eq!(ra.end, DriveEnd::Stopped);
        // 20 periods of 10 ms in 205 ms, allow scheduling slack
        assert!((17..=21).contains(&ra.frames_out), "{ra:?}");
        assert!((17..=21).contains(&rb.frames_out), "{rb:?}");
        assert_eq!(ra.frames_in, rb.frames_out);
        assert_eq!(b.heard.len() as u64, ra.frames_out);
        // frames arrive in order
        for (i, f) in b.heard.iter().enumerate() {
            assert_eq!(f.frame.data[0], (i + 1) as u8);
        }
        assert_eq!(ra.inputs, 1);
        assert_eq!(out_rx.recv().await, Some(42));
        assert_eq!(rb.outputs_dropped, 0);
    }

    #[tokio::test]
    async fn bus_events_reach_the_endpoint_and_send_errors_are_counted() {
        let hub = InProcHub::new(MonotonicClock);
        let mut bus_a = hub.endpoint(64);
        bus_a.inject_down(true);
        let mut a = ticker();
        let r = drive(
            &mut bus_a,
            &mut a,
            &MonotonicClock,
            DriveIo::default(),
            tokio::time::sleep(Duration::from_millis(55)),
        )
        .await;
        assert_eq!(a.events, 1);
        assert_eq!(r.bus_events, 1);
        assert!(r.send_errors >= 4, "{r:?}");
        assert_eq!(r.frames_out, 0);
    }
}

/// The PACMod endpoints of the core, driven by this loop.
#[cfg(test)]
mod pacmod_endpoints {
    use super::*;
    use crate::can::clock::{Clock, MonotonicClock};
    use crate::can::inproc::InProcHub;
    use crate::pacmod::endpoints::ControllerInput;
    use crate::pacmod::{
        EngagementState, PacmodController, PacmodEvent, PacmodParams, PacmodSim, SimParams,
    };
    use std::time::Duration;
    use tokio::sync::mpsc;

    /// Controller and simulator over the in-process bus: engage works and
    /// the sim sees enabled commands (the VM test does the full scenario
    /// over vcan0).
    #[tokio::test]
    async fn controller_engages_the_simulator_in_process() {
        let clock = MonotonicClock;
        let hub = InProcHub::new(clock);
        let mut node_bus = hub.endpoint(256);
        let mut sim_bus = hub.endpoint(256);
        let now = clock.now_ns();
        let mut ctl = PacmodController::new(PacmodParams::default(), now);
        let mut sim = PacmodSim::new(SimParams::default(), now);
        let (in_tx, in_rx) = mpsc::channel(16);
        let (ev_tx, mut ev_rx) = mpsc::channel(64);
        // 15 x 30 ms of inputs inside the loops' 600 ms; on a loaded machine
        // the sleeps run long and the loops may end first (a closed channel
        // ends the script, the assertions below still need the engage)
        let script = async move {
            for i in 0..15 {
                if in_tx
                    .send(ControllerInput::Steering { angle_rad: 0.1 })
                    .await
                    .is_err()
                {
                    break;
                }
                if i == 3 && in_tx.send(ControllerInput::Engage).await.is_err() {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(30)).await;
            }
        };
        let (_, rn, rs) = tokio::join!(
            script,
            drive(
                &mut node_bus,
                &mut ctl,
                &clock,
                DriveIo {
                    inputs: Some(in_rx),
                    outputs: Some(ev_tx)
                },
                tokio::time::sleep(Duration::from_millis(600))
            ),
            drive(
                &mut sim_bus,
                &mut sim,
                &clock,
                DriveIo::default(),
                tokio::time::sleep(Duration::from_millis(600))
            ),
        );
        assert!(rn.frames_out > 10 && rs.frames_out > 10, "{rn:?} {rs:?}");
        assert_eq!(ctl.state(), EngagementState::Engaged, "events: {:?}", {
            let mut v = vec![];
            while let Ok(e) = ev_rx.try_recv() {
                v.push(e);
            }
            v
        });
        assert!(sim.steering_enabled());
        assert_eq!(sim.counters().enable_edges, 1);
        let mut engaged = false;
        while let Ok(e) = ev_rx.try_recv() {
            if let PacmodEvent::Transition {
                to: EngagementState::Engaged,
                ..
            } = e
            {
                engaged = true;
            }
        }
        assert!(engaged);
    }
}
