//! e2e-steer-core: the pure core of e2e-steer, the on-vehicle drive-by-wire
//! node that steers a Lexus RX 450h (PACMod 3) with an end-to-end PilotNet.
//!
//! Nothing here does I/O or reads a clock: time comes in as `now_ns`
//! arguments, bytes come in as slices, and the core starts no thread. The
//! adapters around it (ROS 2, SocketCAN, rosbag2 files, the wall clock, the
//! filesystem, threads) are the `e2e-steer` crate; the live node, replay
//! and the HIL harness drive these same objects. The crate's manifest keeps
//! the async runtime, sockets, DDS, databases, plotting and terminal crates
//! out, so the boundary is the compiler's, not a convention.
//!
//! | module | what |
//! |---|---|
//! | [`camera`], [`preprocess`] | payload decoding; the reference crop / resize / normalise |
//! | [`model`] | tract-onnx runtime, graph rewrites and the formulations' decoders |
//! | [`control`] | calibration, smoothing, the safety gate |
//! | [`pacmod`] | PACMod 3 codec, scheduler, engagement, interventions, simulator, endpoints |
//! | [`can`] | the CAN frame, bus events and the sans-IO [`can::Endpoint`] trait |
//! | [`speed`] | expert trajectory, direction-aware lookup, longitudinal control |
//! | [`metrics`] | whiteness, errors, latency histograms |
//! | [`msgs`] | ROS 2 message structs (CDR) |
//! | [`node`] | the node core every adapter drives |
//! | [`config`], [`param`] | the parameters file and its sections; the one parameter error and bounded numbers |
//! | [`sim`] | the HIL world: tracks, vehicle, camera, safety driver, protocols, scoring |
//! | [`synth`] | procedural road renderer for synthetic camera frames |
//! | [`time`] | the two clocks as types: ROS header stamps and the node's clock |
//!
//! Units are SI and carried in names (`_rad`, `_rad_s`, `_m_s`, `_ns`);
//! steering follows ROS REP 103: positive = left (counter-clockwise).

pub mod camera;
pub mod can;
pub mod config;
pub mod control;
#[cfg(feature = "fault-injection")]
pub mod fault_injection;
pub mod metrics;
pub mod model;
pub mod msgs;
pub mod node;
pub mod pacmod;
pub mod param;
pub mod preprocess;
pub mod sim;
pub mod speed;
pub mod synth;
pub mod time;

/// The repository's root (the test fixtures in `tests/data`, `models/`).
#[cfg(test)]
pub(crate) fn repo_root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}
