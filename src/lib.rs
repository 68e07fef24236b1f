//! e2e-steer: an on-vehicle, real-time drive-by-wire node that steers a
//! Lexus RX 450h (PACMod 3) with an end-to-end PilotNet model.
//!
//! A *pure core* with *thin adapters* around it. The core is its own crate,
//! `e2e-steer-core` (`crates/e2e-steer-core`): no I/O, no clock, no threads,
//! and a manifest without tokio, socketcan, ros2-client, rustdds, rusqlite,
//! plotters or indicatif. This crate holds the adapters and re-exports the
//! core's modules under their usual names (`e2e_steer::pacmod`, ...):
//!
//! | core (`e2e-steer-core`) | adapters (this crate) |
//! |---|---|
//! | [`camera`] payload decoding, [`preprocess`] crop/resize/normalise | [`ros`] ROS 2 node on `ros2-client` |
//! | [`model`] runtime and output decoders | [`can`] SocketCAN, an in-process bus, the `drive` loop |
//! | [`control`] smoothing and safety gate | [`bag`] rosbag2 reader (MCAP, sqlite3) |
//! | [`pacmod`] codec, scheduler, engagement, interventions, simulator | [`replay`] offline replay and reports |
//! | [`speed`] expert trajectory lookup and longitudinal control | [`live`] the live node: threads, ROS 2, CAN |
//! | [`metrics`] whiteness, errors, histograms | [`workers`] threads the core asks for |
//! | [`node`] the node core every adapter drives | `src/cli`: the `e2e-steer` command (binary) |
//! | [`config`], [`msgs`], [`synth`] | [`hil`] the hardware-in-the-loop harness |
//! | [`sim`] the HIL world: tracks, vehicle, camera, driver, scoring | |
//!
//! Units are SI and carried in names (`_rad`, `_rad_s`, `_m_s`, `_ns`);
//! steering follows ROS REP 103: positive = left (counter-clockwise).

pub use e2e_steer_core::{
    camera, config, control, metrics, model, msgs, node, pacmod, preprocess, sim, speed, synth,
    time,
};

pub mod bag;
pub mod can;
pub mod dataset;
pub mod hil;
pub mod live;
pub mod replay;
pub mod ros;
pub mod workers;
