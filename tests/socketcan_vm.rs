//! SocketCAN adapter tests on real Linux vcan interfaces. They need AF_CAN,
//! which the development and CI kernels lack, so they are ignored by
//! default; `scripts/vm-tests.sh` runs them inside a qemu VM (with vcan0
//! and vcan1) with `--include-ignored` and `E2E_STEER_IN_VCAN_VM=1`. Inside
//! the VM a missing vcan0 is a failure, never a skip.

use e2e_steer::can::clock::monotonic_ns;
use e2e_steer::can::error_frame::class;
use e2e_steer::can::socketcan::iface_is_up;
use e2e_steer::can::{
    BusEvent, CanBus, CanBusError, CanFrame, DownCause, SendError, SocketCanBus, SocketCanConfig,
    SocketCanError,
};
use std::process::Command;
use std::time::Duration;

fn require(iface: &str) {
    assert!(
        std::env::var_os("E2E_STEER_IN_VCAN_VM").is_some(),
        "this test needs vcan interfaces: run it through scripts/vm-tests.sh"
    );
    assert!(
        iface_is_up(iface),
        "{iface} is missing or down in the VM (VCANVM_IFACES?)"
    );
}

/// `ip` from the PATH (iproute2), else the VM runner's busybox.
fn ip(args: &[&str]) {
    let st = match Command::new("ip").args(args).status() {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Command::new("/.vcanvm/busybox")
            .arg("ip")
            .args(args)
            .status(),
        r => r,
    };
    let st = st.unwrap_or_else(|e| panic!("ip {args:?}: {e}"));
    assert!(st.success(), "ip {args:?} failed: {st}");
}

#[track_caller]
fn next_event(
    bus: &mut SocketCanBus,
    within: Duration,
) -> impl std::future::Future<Output = BusEvent> + '_ {
    let at = std::panic::Location::caller();
    async move {
        match tokio::time::timeout(within, bus.recv()).await {
            Ok(Some(ev)) => ev,
            Ok(None) => panic!("bus closed (waiting at {at})"),
            Err(_) => panic!(
                "no event within {within:?} (waiting at {at}); stats {:?}",
                bus.stats()
            ),
        }
    }
}

#[track_caller]
fn next_frame(
    bus: &mut SocketCanBus,
    within: Duration,
) -> impl std::future::Future<Output = (u64, CanFrame)> + '_ {
    let at = std::panic::Location::caller();
    async move {
        match tokio::time::timeout(within, bus.recv()).await {
            Ok(Some(BusEvent::Frame(f))) => (f.t_ns, f.frame),
            Ok(other) => panic!("expected a frame at {at}, got {other:?}"),
            Err(_) => panic!(
                "no frame within {within:?} (waiting at {at}); stats {:?}",
                bus.stats()
            ),
        }
    }
}

fn open(iface: &str) -> SocketCanBus {
    SocketCanBus::open(SocketCanConfig::new(iface)).unwrap_or_else(|e| panic!("open {iface}: {e}"))
}

#[tokio::test]
#[ignore = "needs vcan: scripts/vm-tests.sh runs it in a qemu VM"]
async fn round_trip_in_order_with_kernel_timestamps() {
    require("vcan0");
    let a = open("vcan0");
    let mut b = open("vcan0");
    let mut sent = Vec::new();
    for i in 0..200u32 {
        let f = match i % 3 {
            0 => CanFrame::new(0x12C, [i as u8, 1, 2, 3, 4, 5, 6, 7]),
            1 => CanFrame::from_slice(0x010, &[(i >> 8) as u8, i as u8]).unwrap(),
            _ => CanFrame {
                id: 0x1ABC_DE00 | (i & 0xFF),
                extended: true,
                len: 4,
                data: [9, 8, 7, 6, 0, 0, 0, 0],
            },
        };
        sent.push(f);
    }
    let before = monotonic_ns();
    let mut got = Vec::new();
    let mut last_t = 0;
    for chunk in sent.chunks(20) {
        for f in chunk {
            a.send(*f).unwrap();
        }
        for _ in chunk {
            let (t, f) = next_frame(&mut b, Duration::from_secs(2)).await;
            assert!(t >= last_t, "timestamps go back: {t} < {last_t}");
            last_t = t;
            got.push(f);
        }
    }
    let after = monotonic_ns();
    assert_eq!(got, sent);
    assert!(
        last_t >= before && last_t <= after,
        "receive time {last_t} outside [{before}, {after}]"
    );
    let sa = a.stats();
    let sb = b.stats();
    assert_eq!(sa.tx_frames, 200);
    assert_eq!(sb.rx_frames, 200);
    assert_eq!(sb.rx_no_kernel_ts, 0, "kernel timestamps missing");
    // the sender does not hear itself
    assert!(
        tokio::time::timeout(Duration::from_millis(50), open_and_drain_self(a))
            .await
            .is_err()
    );
}

async fn open_and_drain_self(mut a: SocketCanBus) {
    let _ = a.recv().await;
}

#[tokio::test]
#[ignore = "needs vcan: scripts/vm-tests.sh runs it in a qemu VM"]
async fn kernel_timestamp_is_the_arrival_not_the_read_time() {
    require("vcan0");
    let a = open("vcan0");
    let mut b = open("vcan0");
    let sent_at = monotonic_ns();
    a.send(CanFrame::new(0x22C, [0; 8])).unwrap();
    // read 200 ms later: the stamp must stay near the send time
    tokio::time::sleep(Duration::from_millis(200)).await;
    let read_at = monotonic_ns();
    let (t, _) = next_frame(&mut b, Duration::from_secs(1)).await;
    assert!(
        t >= sent_at.saturating_sub(2_000_000),
        "stamp {t} before send {sent_at}"
    );
    assert!(
        t + 150_000_000 < read_at,
        "stamp {t} looks like the read time {read_at}"
    );
}

#[test]
#[ignore = "needs vcan: scripts/vm-tests.sh runs it in a qemu VM"]
fn send_queue_is_bounded_and_full_is_counted() {
    require("vcan0");
    // current-thread runtime: the socket task cannot drain while we fill
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut cfg = SocketCanConfig::new("vcan0");
        cfg.tx_queue = 16;
        let a = SocketCanBus::open(cfg).unwrap();
        let mut b = open("vcan0");
        let mut ok = 0;
        let mut full = 0;
        for i in 0..100u8 {
            match a.send(CanFrame::new(0x100, [i; 8])) {
                Ok(()) => ok += 1,
                Err(SendError::QueueFull {
                    capacity: 16,
                    id: 0x100,
                }) => full += 1,
                Err(e) => panic!("unexpected {e}"),
            }
        }
        assert_eq!((ok, full), (16, 84));
        assert_eq!(a.stats().tx_queue_full, 84);
        for i in 0..16u8 {
            let (_, f) = next_frame(&mut b, Duration::from_secs(1)).await;
            assert_eq!(f.data, [i; 8]);
        }
        assert!(tokio::time::timeout(Duration::from_millis(50), b.recv())
            .await
            .is_err());
        assert_eq!(a.stats().tx_frames, 16);
        // room again once drained
        a.send(CanFrame::new(0x100, [0xEE; 8])).unwrap();
        assert_eq!(
            next_frame(&mut b, Duration::from_secs(1)).await.1.data,
            [0xEE; 8]
        );
    });
}

#[tokio::test]
#[ignore = "needs vcan: scripts/vm-tests.sh runs it in a qemu VM"]
async fn error_frames_are_decoded_into_events() {
    require("vcan0");
    use socketcan::{CanErrorFrame, Socket};
    let mut b = open("vcan0");
    let raw = socketcan::CanSocket::open("vcan0").unwrap();
    let bus_off = CanErrorFrame::new_error(class::BUS_OFF, &[0; 8]).unwrap();
    raw.write_frame(&bus_off).unwrap();
    let passive = CanErrorFrame::new_error(
        class::CONTROLLER | class::COUNTERS,
        &[0, 0x20, 0, 0, 0, 0, 130, 5],
    )
    .unwrap();
    raw.write_frame(&passive).unwrap();
    match next_event(&mut b, Duration::from_secs(1)).await {
        BusEvent::Error {
            error: CanBusError::ErrorFrame(e),
            ..
        } => {
            assert!(e.is_bus_off(), "{e}");
        }
        other => panic!("expected bus-off, got {other:?}"),
    }
    match next_event(&mut b, Duration::from_secs(1)).await {
        BusEvent::Error {
            error: CanBusError::ErrorFrame(e),
            ..
        } => {
            assert_eq!(
                e.state(),
                Some(e2e_steer::can::error_frame::ControllerState::ErrorPassive)
            );
            assert_eq!(e.counters(), Some((130, 5)));
        }
        other => panic!("expected error-passive, got {other:?}"),
    }
    assert_eq!(b.stats().rx_error_frames, 2);
}

#[tokio::test]
#[ignore = "needs vcan: scripts/vm-tests.sh runs it in a qemu VM"]
async fn interface_down_up_and_deletion_are_survived() {
    require("vcan1");
    let mut cfg = SocketCanConfig::new("vcan1");
    cfg.backoff_initial = Duration::from_millis(5);
    cfg.backoff_max = Duration::from_millis(100);
    let mut a = SocketCanBus::open(cfg).unwrap();
    let mut peer = open("vcan1");
    a.send(CanFrame::new(0x10, [1; 8])).unwrap();
    assert_eq!(
        next_frame(&mut peer, Duration::from_secs(1)).await.1.data,
        [1; 8]
    );
    drop(peer);

    // administratively down, then up
    ip(&["link", "set", "vcan1", "down"]);
    match next_event(&mut a, Duration::from_secs(2)).await {
        BusEvent::InterfaceDown {
            cause: DownCause::Os { errno },
            ..
        } => assert_eq!(errno, libc::ENETDOWN),
        other => panic!("expected InterfaceDown, got {other:?}"),
    }
    // frames queued while down are dropped, not sent late
    for _ in 0..5 {
        a.send(CanFrame::new(0x10, [0xDD; 8])).unwrap();
    }
    tokio::time::sleep(Duration::from_millis(50)).await;
    ip(&["link", "set", "vcan1", "up"]);
    match next_event(&mut a, Duration::from_secs(3)).await {
        BusEvent::InterfaceUp { attempts, .. } => assert!(attempts >= 1),
        other => panic!("expected InterfaceUp, got {other:?}"),
    }
    let mut peer = open("vcan1");
    a.send(CanFrame::new(0x10, [2; 8])).unwrap();
    assert_eq!(
        next_frame(&mut peer, Duration::from_secs(1)).await.1.data,
        [2; 8],
        "stale frame sent after recovery?"
    );
    let s = a.stats();
    assert_eq!(s.tx_dropped_down, 5);
    assert_eq!(s.interface_down, 1);
    drop(peer);

    // deleted and re-created
    ip(&["link", "del", "vcan1"]);
    match next_event(&mut a, Duration::from_secs(2)).await {
        BusEvent::InterfaceDown {
            cause: DownCause::Os { errno },
            ..
        } => assert_eq!(errno, libc::ENODEV),
        other => panic!("expected InterfaceDown, got {other:?}"),
    }
    tokio::time::sleep(Duration::from_millis(150)).await;
    ip(&["link", "add", "dev", "vcan1", "type", "vcan"]);
    ip(&["link", "set", "vcan1", "up"]);
    match next_event(&mut a, Duration::from_secs(3)).await {
        BusEvent::InterfaceUp { attempts, .. } => assert!(attempts >= 2, "attempts {attempts}"),
        other => panic!("expected InterfaceUp, got {other:?}"),
    }
    let mut peer = open("vcan1");
    a.send(CanFrame::new(0x10, [3; 8])).unwrap();
    assert_eq!(
        next_frame(&mut peer, Duration::from_secs(1)).await.1.data,
        [3; 8]
    );
    // and the other direction works on the reopened socket
    peer.send(CanFrame::new(0x11, [4; 8])).unwrap();
    assert_eq!(
        next_frame(&mut a, Duration::from_secs(1)).await.1.data,
        [4; 8]
    );
    assert_eq!(a.stats().interface_down, 2);
}

#[tokio::test]
#[ignore = "needs vcan: scripts/vm-tests.sh runs it in a qemu VM"]
async fn opening_a_missing_or_down_interface_is_a_clear_error() {
    require("vcan0");
    match SocketCanBus::open(SocketCanConfig::new("nosuchcan0")) {
        Err(SocketCanError::Open { iface, .. }) => assert_eq!(iface, "nosuchcan0"),
        Err(e) => panic!("wrong error {e}"),
        Ok(_) => panic!("opened a missing interface"),
    }
    ip(&["link", "add", "dev", "vcandown", "type", "vcan"]);
    let r = SocketCanBus::open(SocketCanConfig::new("vcandown"));
    ip(&["link", "del", "vcandown"]);
    match r {
        Err(e @ SocketCanError::Down { .. }) => assert!(e.to_string().contains("vcandown")),
        Err(e) => panic!("wrong error {e}"),
        Ok(_) => panic!("opened a down interface"),
    }
}
