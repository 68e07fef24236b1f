//! The node's PACMod controller and the simulated PACMod exchange frames
//! over a real SocketCAN interface (vcan0) for more than 5 s: engage, hold,
//! driver torque -> intervention recorded (durable log) and ENABLE=0 on the
//! wire within one command cycle, then an explicit re-engage through the
//! two-frame clear-override sequence. A third socket sniffs the wire.
//!
//! Needs vcan: ignored outside the VM; `scripts/vm-tests.sh` runs it.

use e2e_steer::can::clock::{Clock, MonotonicClock};
use e2e_steer::can::driver::{drive, DriveIo};
use e2e_steer::can::error_frame::class;
use e2e_steer::can::socketcan::iface_is_up;
use e2e_steer::can::{BusEvent, CanBus, SocketCanBus, SocketCanConfig, TimedFrame};
use e2e_steer::live::InterventionLog;
use e2e_steer::pacmod::endpoints::{ControllerInput, SimInput};
use e2e_steer::pacmod::{
    Codec, DbcVersion, DisengageRequest, EngagementState, InterventionRecord, Message,
    PacmodController, PacmodEvent, PacmodParams, PacmodSim, SimParams, TransitionCause,
};
use std::time::Duration;
use tokio::sync::{mpsc, oneshot};

const CYCLE_NS: u64 = 33_000_000;

fn require_vcan0() {
    assert!(
        std::env::var_os("E2E_STEER_IN_VCAN_VM").is_some(),
        "this test needs vcan0: run it through scripts/vm-tests.sh"
    );
    assert!(iface_is_up("vcan0"), "vcan0 is missing or down in the VM");
}

fn open() -> SocketCanBus {
    SocketCanBus::open(SocketCanConfig::new("vcan0")).unwrap_or_else(|e| panic!("{e}"))
}

async fn stop_on(rx: oneshot::Receiver<()>) {
    let _ = rx.await;
}

#[tokio::test]
#[ignore = "needs vcan: scripts/vm-tests.sh runs it in a qemu VM"]
async fn node_and_simulated_pacmod_over_vcan0() {
    require_vcan0();
    let clock = MonotonicClock;
    let t0 = clock.now_ns();
    let at = |ms: u64| t0 + ms * 1_000_000;

    // the wire, as a third party sees it
    let mut sniffer = open();
    let (sniff_stop, sniff_stop_rx) = oneshot::channel::<()>();
    let sniff = tokio::spawn(async move {
        let mut frames: Vec<TimedFrame> = Vec::with_capacity(8192);
        let stop = stop_on(sniff_stop_rx);
        tokio::pin!(stop);
        loop {
            tokio::select! {
                _ = &mut stop => break,
                ev = sniffer.recv() => match ev {
                    Some(BusEvent::Frame(f)) => frames.push(f),
                    Some(other) => panic!("sniffer got {other:?}"),
                    None => break,
                },
            }
        }
        (frames, sniffer.stats())
    });

    // simulated PACMod; overrides latch as soon as the driver pushes hard
    let sim_params = SimParams {
        override_delay_ms: 0,
        ..SimParams::default()
    };
    let mut sim = PacmodSim::new(sim_params, clock.now_ns());
    let mut sim_bus = open();
    let (sim_in, sim_in_rx) = mpsc::channel(16);
    let (sim_stop, sim_stop_rx) = oneshot::channel::<()>();
    let sim_task = tokio::spawn(async move {
        let io = DriveIo {
            inputs: Some(sim_in_rx),
            outputs: None,
        };
        let r = drive(
            &mut sim_bus,
            &mut sim,
            &MonotonicClock,
            io,
            stop_on(sim_stop_rx),
        )
        .await;
        (r, sim)
    });

    // the node's controller; its events go to a writer thread that appends
    // interventions durably (fsync) off the control loop
    let params = PacmodParams::default();
    assert_eq!(params.command_period_ms * 1_000_000, CYCLE_NS);
    let mut ctl = PacmodController::new(params, clock.now_ns());
    let mut node_bus = open();
    let (node_in, node_in_rx) = mpsc::channel(64);
    let (ev_tx, mut ev_rx) = mpsc::channel::<PacmodEvent>(256);
    let dir = tempfile::tempdir().unwrap();
    let log_path = dir.path().join("interventions.jsonl");
    let log_path2 = log_path.clone();
    let writer = std::thread::spawn(move || {
        let mut log = InterventionLog::open(&log_path2).unwrap();
        let mut events = Vec::new();
        while let Some(ev) = ev_rx.blocking_recv() {
            if let PacmodEvent::Intervention(rec) = &ev {
                log.append(rec).unwrap();
            }
            events.push(ev);
        }
        (events, log.appended())
    });
    let (node_stop, node_stop_rx) = oneshot::channel::<()>();
    let node_task = tokio::spawn(async move {
        let io = DriveIo {
            inputs: Some(node_in_rx),
            outputs: Some(ev_tx),
        };
        let r = drive(
            &mut node_bus,
            &mut ctl,
            &MonotonicClock,
            io,
            stop_on(node_stop_rx),
        )
        .await;
        (r, ctl)
    });

    // the model: a 20 Hz setpoint stream, a slow sine
    let sp_in = node_in.clone();
    let setpoints = tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_millis(50));
        for i in 0..120u32 {
            tick.tick().await;
            let angle_rad = 0.3 * (f64::from(i) * 0.1).sin();
            if sp_in
                .send(ControllerInput::Steering { angle_rad })
                .await
                .is_err()
            {
                break;
            }
        }
    });

    let sleep_until = |t_ns: u64| tokio::time::sleep_until(clock.instant_at(t_ns));
    sleep_until(at(300)).await;
    node_in.send(ControllerInput::Engage).await.unwrap();
    sleep_until(at(2000)).await;
    let torque_at = clock.now_ns();
    sim_in
        .send(SimInput::DriverTorque {
            raw: 5.0,
            duration_ns: 400_000_000,
        })
        .await
        .unwrap();
    sleep_until(at(3600)).await;
    let reengage_at = clock.now_ns();
    node_in.send(ControllerInput::Engage).await.unwrap();
    sleep_until(at(5600)).await;

    let _ = node_stop.send(());
    let _ = sim_stop.send(());
    let (node_report, ctl) = node_task.await.unwrap();
    let (sim_report, sim) = sim_task.await.unwrap();
    setpoints.abort();
    tokio::time::sleep(Duration::from_millis(20)).await;
    let _ = sniff_stop.send(());
    let (wire, sniff_stats) = sniff.await.unwrap();
    drop(node_in);
    let (events, appended) = writer.join().unwrap();

    println!("node drive: {node_report:?}");
    println!("sim drive:  {sim_report:?}");
    println!("sniffer:    {sniff_stats:?}");
    println!("controller: {:?}", ctl.counters());
    println!("sim:        {:?}", sim.counters());
    for e in &events {
        println!("event: {e:?}");
    }
    assert_eq!(node_report.send_errors, 0);
    assert_eq!(sim_report.send_errors, 0);
    assert_eq!(sniff_stats.rx_dropped, 0);

    // ---- decode the wire
    let codec = Codec::new(DbcVersion::V3_4);
    let mut cmds = Vec::new(); // (t, SteeringCmd)
    let mut steer_rpts = Vec::new(); // (t, SteeringRpt)
    for f in &wire {
        match codec.decode(&f.frame) {
            Ok(Message::SteeringCmd(c)) => cmds.push((f.t_ns, c)),
            Ok(Message::SteeringRpt(r)) => steer_rpts.push((f.t_ns, r)),
            Ok(_) => {}
            Err(e) => panic!("undecodable frame on the wire {:?}: {e}", f.frame),
        }
    }
    let span_ns = wire.last().unwrap().t_ns - wire.first().unwrap().t_ns;
    println!(
        "wire: {} frames over {:.2} s, {} STEERING_CMD",
        wire.len(),
        span_ns as f64 * 1e-9,
        cmds.len()
    );
    assert!(
        span_ns >= 5_000_000_000,
        "exchange lasted only {span_ns} ns"
    );

    // ---- events in order
    let transitions: Vec<(u64, EngagementState, EngagementState, TransitionCause)> = events
        .iter()
        .filter_map(|e| match *e {
            PacmodEvent::Transition {
                t_ns,
                from,
                to,
                cause,
            } => Some((t_ns, from, to, cause)),
            _ => None,
        })
        .collect();
    let interventions: Vec<InterventionRecord> = events
        .iter()
        .filter_map(|e| match e {
            PacmodEvent::Intervention(r) => Some(*r),
            _ => None,
        })
        .collect();
    let engaged: Vec<u64> = transitions
        .iter()
        .filter(|t| t.2 == EngagementState::Engaged)
        .map(|t| t.0)
        .collect();
    assert_eq!(
        engaged.len(),
        2,
        "expected two engagements: {transitions:?}"
    );
    assert!(engaged[0] < torque_at && engaged[1] > reengage_at);
    assert!(engaged[0] < at(300) + 500_000_000, "first engage too slow");
    assert!(!interventions.is_empty(), "no intervention recorded");
    let int = interventions[0];
    assert!(
        int.t_ns >= torque_at && int.t_ns < torque_at + 200_000_000,
        "intervention at {} (torque at {torque_at})",
        int.t_ns
    );
    assert!(int.engaged_for_ns > 1_000_000_000);
    assert!(
        transitions
            .iter()
            .any(|t| t.2 == EngagementState::Overridden
                && matches!(t.3, TransitionCause::Intervention(_))),
        "no Overridden transition: {transitions:?}"
    );
    // never re-engaged on its own between the intervention and the request
    assert!(
        !transitions
            .iter()
            .any(|t| t.0 > int.t_ns && t.0 < reengage_at && t.2.is_armed()),
        "re-armed without a request: {transitions:?}"
    );

    // ---- durable log
    assert_eq!(appended as usize, interventions.len());
    let text = std::fs::read_to_string(&log_path).unwrap();
    assert_eq!(text.lines().count(), interventions.len());
    let first: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    assert_eq!(first["t_ns"].as_u64(), Some(int.t_ns));
    assert!(first.get("cause").is_some() && first.get("raw_torque").is_some());

    // ---- hold: ENABLE=1 on every command, re-sent every cycle
    let hold: Vec<_> = cmds
        .iter()
        .filter(|(t, _)| *t > engaged[0] + CYCLE_NS && *t < torque_at)
        .collect();
    assert!(
        hold.len() > 40,
        "only {} commands while holding",
        hold.len()
    );
    assert!(
        hold.iter()
            .all(|(_, c)| c.flags.enable && !c.flags.clear_override),
        "ENABLE not held"
    );
    let gaps: Vec<u64> = hold.windows(2).map(|w| w[1].0 - w[0].0).collect();
    let mean = gaps.iter().sum::<u64>() as f64 / gaps.len() as f64;
    let max = *gaps.iter().max().unwrap();
    println!(
        "hold: {} STEERING_CMD, period mean {:.2} ms, max {:.2} ms",
        hold.len(),
        mean * 1e-6,
        max as f64 * 1e-6
    );
    assert!((30e6..37e6).contains(&mean), "command period {mean} ns");
    assert!(
        max < 100_000_000,
        "a {max} ns gap would trip the PACMod watchdog"
    );

    // ---- intervention: ENABLE=0 on the wire within one command cycle
    let after: Vec<_> = cmds
        .iter()
        .filter(|(t, _)| *t > int.t_ns && *t < reengage_at)
        .collect();
    let (t_first, c_first) = after[0];
    let latency_ns = t_first - int.t_ns;
    println!(
        "intervention ({:?}) -> first ENABLE=0 STEERING_CMD on the wire: {:.2} ms",
        int.cause,
        latency_ns as f64 * 1e-6
    );
    assert!(
        !c_first.flags.enable,
        "first command after the intervention still enables"
    );
    assert!(
        latency_ns <= CYCLE_NS,
        "ENABLE=0 after {latency_ns} ns (> one cycle)"
    );
    assert!(
        after.iter().all(|(_, c)| !c.flags.enable),
        "ENABLE=1 sent while overridden"
    );
    // the simulated PACMod latched the override
    assert!(sim.counters().overrides_latched >= 1);
    assert!(steer_rpts
        .iter()
        .any(|(t, r)| *t > torque_at && *t < reengage_at && r.status.override_active));

    // ---- re-engage: CLEAR_OVERRIDE=1/ENABLE=0, then CLEAR_OVERRIDE=0/ENABLE=1
    let re: Vec<_> = cmds.iter().filter(|(t, _)| *t > reengage_at).collect();
    let i_clear = re
        .iter()
        .position(|(_, c)| c.flags.clear_override)
        .expect("no CLEAR_OVERRIDE frame after the re-engage request");
    assert!(
        !re[i_clear].1.flags.enable,
        "CLEAR_OVERRIDE frame must not enable"
    );
    let (_, next) = re[i_clear + 1];
    assert!(
        next.flags.enable && !next.flags.clear_override,
        "second frame of the sequence: {next:?}"
    );
    assert!(re[..i_clear].iter().all(|(_, c)| !c.flags.enable));
    assert!(
        steer_rpts
            .last()
            .is_some_and(|(_, r)| r.status.enabled && !r.status.override_active),
        "simulated PACMod not enabled at the end"
    );
    assert_eq!(sim.counters().enable_edges, 2);
    assert_eq!(ctl.state(), EngagementState::Engaged);
}

/// `ip` from the PATH (iproute2), else the VM runner's busybox.
fn ip(args: &[&str]) {
    let st = match std::process::Command::new("ip").args(args).status() {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            std::process::Command::new("/.vcanvm/busybox")
                .arg("ip")
                .args(args)
                .status()
        }
        r => r,
    };
    let st = st.unwrap_or_else(|e| panic!("ip {args:?}: {e}"));
    assert!(st.success(), "ip {args:?} failed: {st}");
}

/// What the node core on vcan0 is put through.
#[derive(Clone, Copy, Debug, PartialEq)]
enum VcanFault {
    /// `ip link set vcan0 down` for 500 ms, then up.
    LinkDown,
    /// A bus-off error frame on vcan0 (written by another raw socket, as a
    /// controller's driver would report it), then a restarted one 500 ms
    /// later; the bus itself keeps working (vcan has no controller).
    BusOff,
    /// The VM's wall clock (CLOCK_REALTIME, as `date -s` sets it) stepped
    /// an hour forward, then 500 ms later an hour back: the core, the
    /// adapter and their timers run on the monotonic clock, so nothing
    /// may change (no disengage, no gap in the commands).
    ClockStep,
}

/// Steps CLOCK_REALTIME by `by_s` seconds (root, in the VM).
fn step_wall_clock(by_s: i64) {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime / clock_settime with a valid timespec.
    unsafe {
        assert_eq!(libc::clock_gettime(libc::CLOCK_REALTIME, &mut ts), 0);
        ts.tv_sec += by_s;
        assert_eq!(
            libc::clock_settime(libc::CLOCK_REALTIME, &ts),
            0,
            "clock_settime: {}",
            std::io::Error::last_os_error()
        );
    }
}

/// Issue 17, item 2, the CAN rows over real SocketCAN: the node core
/// (`ControlCore`, with its camera and estimate inputs fed at 30 / 12 Hz)
/// and the simulated PACMod on vcan0, engaged; then the fault. Measured:
/// detection (the core's disengage) from the fault on the wire, the first
/// STEERING_CMD on the wire after the fault ends and its ENABLE (must be
/// 0), no ENABLE=1 until the explicit re-engage, and the node engaged and
/// steering after it (after a link loss the adapter reopened the socket by
/// itself). Prints the table row.
#[tokio::test]
#[ignore = "needs vcan: scripts/vm-tests.sh runs it in a qemu VM"]
async fn node_core_survives_the_can_interface_going_down_and_up() {
    node_core_on_vcan0(VcanFault::LinkDown).await;
}

#[tokio::test]
#[ignore = "needs vcan: scripts/vm-tests.sh runs it in a qemu VM"]
async fn node_core_disengages_at_once_on_a_bus_off_error_frame() {
    node_core_on_vcan0(VcanFault::BusOff).await;
}

#[tokio::test]
#[ignore = "needs vcan: scripts/vm-tests.sh runs it in a qemu VM"]
async fn node_core_does_not_notice_the_wall_clock_stepping() {
    node_core_on_vcan0(VcanFault::ClockStep).await;
}

async fn node_core_on_vcan0(fault: VcanFault) {
    use e2e_steer::node::{
        CanBusFault, ControlCore, ControlCoreParams, ControlInput, Estimate, FrameId,
        NodeDisengageCause, NodeOutput,
    };
    use e2e_steer::time::{MonoTime, RosTime};
    require_vcan0();
    let clock = MonotonicClock;
    let t0 = clock.now_ns();
    let at = |ms: u64| t0 + ms * 1_000_000;

    // the wire; this socket goes down with the link too and reopens
    let mut sniffer = open();
    let (sniff_stop, sniff_stop_rx) = oneshot::channel::<()>();
    let sniff = tokio::spawn(async move {
        let mut frames: Vec<TimedFrame> = Vec::with_capacity(8192);
        let mut events = Vec::new();
        let stop = stop_on(sniff_stop_rx);
        tokio::pin!(stop);
        loop {
            tokio::select! {
                _ = &mut stop => break,
                ev = sniffer.recv() => match ev {
                    Some(BusEvent::Frame(f)) => frames.push(f),
                    Some(other) => events.push(other),
                    None => break,
                },
            }
        }
        (frames, events)
    });
    let mut sim = PacmodSim::new(SimParams::default(), clock.now_ns());
    let mut sim_bus = open();
    let (sim_stop, sim_stop_rx) = oneshot::channel::<()>();
    let sim_task = tokio::spawn(async move {
        let io = DriveIo::<SimInput, _> {
            inputs: None,
            outputs: None,
        };
        drive(
            &mut sim_bus,
            &mut sim,
            &MonotonicClock,
            io,
            stop_on(sim_stop_rx),
        )
        .await
    });
    let mut core = ControlCore::new(&ControlCoreParams::default(), None, clock.now_ns());
    let mut node_bus = open();
    let (node_in, node_in_rx) = mpsc::channel::<ControlInput>(256);
    let (out_tx, mut out_rx) = mpsc::channel::<NodeOutput>(1024);
    let (node_stop, node_stop_rx) = oneshot::channel::<()>();
    let node_task = tokio::spawn(async move {
        let io = DriveIo {
            inputs: Some(node_in_rx),
            outputs: Some(out_tx),
        };
        let r = drive(
            &mut node_bus,
            &mut core,
            &MonotonicClock,
            io,
            stop_on(node_stop_rx),
        )
        .await;
        (r, core)
    });
    let outputs = tokio::spawn(async move {
        let mut v = Vec::new();
        while let Some(o) = out_rx.recv().await {
            v.push((MonotonicClock.now_ns(), o));
        }
        v
    });
    // the camera (30 Hz) and the model (every 3rd frame, about 12 Hz)
    let cam_in = node_in.clone();
    let camera = tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_millis(33));
        for i in 0..200u64 {
            tick.tick().await;
            let now = MonotonicClock.now_ns();
            let seen = ControlInput::FrameSeen {
                recv_ns: MonoTime::from_ns(now),
            };
            if cam_in.send(seen).await.is_err() {
                break;
            }
            if i % 3 == 0 {
                let e = Estimate {
                    frame_seq: i,
                    frame_stamp_ns: RosTime::from_ns(now),
                    frame_recv_ns: MonoTime::from_ns(now),
                    preprocessed_ns: MonoTime::from_ns(now),
                    inferred_ns: MonoTime::from_ns(now),
                    model_angle_rad: 0.2,
                    frame_id: FrameId::new("interfacea_link2"),
                };
                if cam_in.send(ControlInput::Estimate(e)).await.is_err() {
                    break;
                }
            }
        }
    });
    let sleep_until = |t_ns: u64| tokio::time::sleep_until(clock.instant_at(t_ns));
    sleep_until(at(500)).await;
    node_in.send(ControlInput::Engage(true)).await.unwrap();
    sleep_until(at(2000)).await;
    // `ip` off the runtime's thread: a blocking call here would freeze the
    // node's tasks (its watchdogs would then trip on the test's stall)
    let error_frame = |classes: u32| {
        use socketcan::{CanErrorFrame, Socket};
        let raw = socketcan::CanSocket::open("vcan0").expect("raw socket on vcan0");
        let f = CanErrorFrame::new_error(classes, &[0; 8]).expect("error frame");
        raw.write_frame(&f).expect("write the error frame");
    };
    let down_ns = clock.now_ns();
    tokio::task::spawn_blocking(move || match fault {
        VcanFault::LinkDown => ip(&["link", "set", "vcan0", "down"]),
        VcanFault::BusOff => error_frame(class::BUS_OFF),
        VcanFault::ClockStep => step_wall_clock(3600),
    })
    .await
    .unwrap();
    let down_done_ns = clock.now_ns();
    sleep_until(at(2500)).await;
    tokio::task::spawn_blocking(move || match fault {
        VcanFault::LinkDown => ip(&["link", "set", "vcan0", "up"]),
        VcanFault::BusOff => error_frame(class::RESTARTED),
        VcanFault::ClockStep => step_wall_clock(-3600),
    })
    .await
    .unwrap();
    let up_ns = clock.now_ns();
    sleep_until(at(4000)).await;
    let reengage_ns = clock.now_ns();
    node_in.send(ControlInput::Engage(true)).await.unwrap();
    sleep_until(at(5500)).await;

    let _ = node_stop.send(());
    let _ = sim_stop.send(());
    let (node_report, core) = node_task.await.unwrap();
    let sim_report = sim_task.await.unwrap();
    camera.abort();
    tokio::time::sleep(Duration::from_millis(20)).await;
    let _ = sniff_stop.send(());
    let (wire, sniff_events) = sniff.await.unwrap();
    drop(node_in);
    let outputs = outputs.await.unwrap();
    println!("node drive: {node_report:?}");
    println!("sim drive:  {sim_report:?}");
    println!("sniffer events: {sniff_events:?}");
    println!(
        "{fault:?}: injecting took {:.1} ms",
        (down_done_ns - down_ns) as f64 * 1e-6
    );
    assert!(core.tx_check().checked() > 0);
    assert_eq!(core.tx_check().violations(), 0);

    let codec = Codec::new(DbcVersion::V3_4);
    let cmds: Vec<(u64, bool)> = wire
        .iter()
        .filter_map(|f| match codec.decode(&f.frame) {
            Ok(Message::SteeringCmd(c)) => Some((f.t_ns, c.flags.enable)),
            _ => None,
        })
        .collect();
    assert!(
        cmds.iter().any(|c| c.1 && c.0 < down_ns),
        "engaged before the link went down"
    );
    if fault == VcanFault::ClockStep {
        // nothing may change: engaged throughout, the command period kept
        let disengages: Vec<_> = outputs
            .iter()
            .filter(|(_, o)| {
                matches!(
                    o,
                    NodeOutput::Disengaged { .. }
                        | NodeOutput::Pacmod(PacmodEvent::Transition {
                            from: EngagementState::Engaged,
                            ..
                        })
                )
            })
            .filter(|(t, _)| *t < reengage_ns)
            .collect();
        let window: Vec<&(u64, bool)> = cmds
            .iter()
            .filter(|c| c.0 >= at(1500) && c.0 <= at(3500))
            .collect();
        let max_gap_ms = window
            .windows(2)
            .map(|w| (w[1].0 - w[0].0) as f64 * 1e-6)
            .fold(0.0, f64::max);
        let all_enabled = window.iter().all(|c| c.1);
        println!(
            "| clock: the VM's wall clock stepped 1 h forward, 500 ms later 1 h back (clock_settime, VM) | - | - | `none` ({} disengages) | {} (STEERING_CMD max gap {max_gap_ms:.1} ms from 0.5 s before to 1 s after, ENABLE=1 throughout: {all_enabled}) |",
            disengages.len(),
            if disengages.is_empty() && all_enabled && max_gap_ms < 100.0 && window.len() > 40 { "pass" } else { "FAIL" }
        );
        assert!(disengages.is_empty(), "disengaged: {disengages:?}");
        assert!(window.len() > 40, "{} commands in 2 s", window.len());
        assert!(all_enabled, "ENABLE=0 around the clock step");
        // the emulated VM's own scheduling gaps stay well under 100 ms; a
        // timer on the wall clock would sleep an hour (or fire at once)
        assert!(
            max_gap_ms < 100.0,
            "a {max_gap_ms:.1} ms gap around the clock step"
        );
        return;
    }
    let detect = outputs.iter().find_map(|(t, o)| match o {
        NodeOutput::Pacmod(PacmodEvent::Transition {
            t_ns,
            from: EngagementState::Engaged,
            cause,
            ..
        }) if *t_ns >= down_ns && *t < reengage_ns => Some((*t_ns, *cause)),
        _ => None,
    });
    let (detect_ns, cause) = detect.expect("the core disengaged after the fault");
    // the fault's instant: when the sniffer's socket saw the link go down
    // (the `ip` command itself takes ~150 ms in the VM) or the error frame
    let link_down_ns = sniff_events
        .iter()
        .find_map(|e| match e {
            BusEvent::InterfaceDown { t_ns, .. } if fault == VcanFault::LinkDown => Some(*t_ns),
            BusEvent::Error { t_ns, .. } if fault == VcanFault::BusOff => Some(*t_ns),
            _ => None,
        })
        .unwrap_or(down_ns);
    let expected = match fault {
        VcanFault::LinkDown => CanBusFault::InterfaceDown,
        VcanFault::BusOff => CanBusFault::BusOff,
        VcanFault::ClockStep => unreachable!("checked above"),
    };
    let node_cause = outputs.iter().find_map(|(_, o)| match o {
        NodeOutput::Disengaged { t_ns, cause } if *t_ns >= down_ns => Some(*cause),
        _ => None,
    });
    assert_eq!(
        node_cause,
        Some(NodeDisengageCause::CanBus(expected)),
        "the node's own cause"
    );
    let first_after_up = cmds
        .iter()
        .find(|c| c.0 >= up_ns)
        .copied()
        .expect("STEERING_CMD on the wire after the link came back");
    let enable1_before_reengage = cmds
        .iter()
        .filter(|c| c.0 > detect_ns && c.0 < reengage_ns && c.1)
        .count();
    let engaged_after = cmds
        .iter()
        .filter(|c| c.0 > reengage_ns + 500_000_000 && c.1)
        .count();
    let row = match fault {
        VcanFault::LinkDown => "CAN: vcan0 down 500 ms, then up (ip link, VM)",
        VcanFault::BusOff => "CAN: a bus-off error frame on vcan0, restarted 500 ms later (VM)",
        VcanFault::ClockStep => unreachable!("checked above"),
    };
    println!(
        "| {row} | {:.1} | first frame {:.1} ms after the end: ENABLE={} | `{cause:?}` / `{node_cause:?}` | {} |",
        detect_ns.saturating_sub(link_down_ns) as f64 * 1e-6,
        (first_after_up.0 - up_ns) as f64 * 1e-6,
        u8::from(first_after_up.1),
        if !first_after_up.1 && enable1_before_reengage == 0 && engaged_after > 10 {
            "pass"
        } else {
            "FAIL"
        }
    );
    assert!(
        matches!(cause, TransitionCause::Requested(DisengageRequest::CanBus)),
        "cause {cause:?}"
    );
    assert!(
        !first_after_up.1,
        "ENABLE=1 first on the wire after the link came back"
    );
    assert_eq!(
        enable1_before_reengage, 0,
        "ENABLE=1 before the explicit re-engage"
    );
    assert!(
        engaged_after > 10,
        "{engaged_after} ENABLE=1 frames after the re-engage"
    );
    assert!(node_report.bus_events > 0, "the node saw no bus event");
}
