//! e2e-steer: an on-vehicle, real-time drive-by-wire node that steers a
//! Lexus RX 450h (PACMod 3) with an end-to-end PilotNet model.
//!
//! The crate is a *pure core* with *thin adapters* around it:
//!
//! | core (no I/O, time is an input) | adapters (I/O) |
//! |---|---|
//! | [`camera`] payload decoding, [`preprocess`] crop/resize/normalise | [`ros`] ROS 2 node on `ros2-client` |
//! | [`model`] output decoders (the runtime wraps tract-onnx) | [`can`] SocketCAN and an in-process bus |
//! | [`control`] smoothing and safety gate | [`bag`] rosbag2 reader (MCAP, sqlite3) |
//! | [`pacmod`] codec, scheduler, engagement, interventions, simulator | [`replay`] offline replay and reports |
//! | [`speed`] expert trajectory lookup and longitudinal control | `src/cli`: the `e2e-steer` command (binary) |
//! | [`metrics`] whiteness, errors, histograms | [`live`] the live node: threads, ROS 2, CAN |
//! | [`node`] the node core every adapter drives | |
//!
//! Units are SI and carried in names (`_rad`, `_rad_s`, `_m_s`, `_ns`);
//! steering follows ROS REP 103: positive = left (counter-clockwise).

pub mod bag;
pub mod camera;
pub mod can;
pub mod config;
pub mod control;
pub mod live;
pub mod metrics;
pub mod model;
pub mod msgs;
pub mod node;
pub mod pacmod;
pub mod preprocess;
pub mod replay;
pub mod ros;
pub mod speed;
pub mod synth;
