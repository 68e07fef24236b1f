//! The ROS 2 adapter: the node `e2e_steer` on `ros2-client` 0.12 (RustDDS).
//!
//! - [`env`]: `ROS_DOMAIN_ID`, `ROS_LOCALHOST_ONLY`,
//!   `ROS_AUTOMATIC_DISCOVERY_RANGE` -> a RustDDS participant.
//! - [`qos`]: the QoS profiles of the node's topics.
//! - [`node`]: [`RosNode`] (participant, context, node, spinner,
//!   subscription threads, orderly shutdown) and [`RosPublisher`].
//! - [`systemd`]: `sd_notify` READY / WATCHDOG / STATUS for `Type=notify`.
//!
//! Message types live in [`crate::msgs`].

pub mod env;
pub mod node;
pub mod qos;
pub mod systemd;

pub use env::{DiscoveryRange, RosEnv, RosEnvError};
pub use node::{
    wall_clock_ns, RosError, RosNode, RosPublisher, RxInfo, SubscriptionStats, NODE_NAME,
};
