//! Holding a fraction of the recorded expert's speed (issue 5).
//!
//! As in the paper's on-policy tests, the node drives at `scale` (0.8) times
//! the speed a human expert drove at the same place and in the same
//! direction. Everything here is pure (no I/O, time is an input):
//!
//! - [`trajectory`]: the expert trajectory file (CSV) and its validation;
//! - [`lookup`]: direction-aware nearest-neighbour lookup (k-d tree over
//!   `[x, y, x + L cos(yaw), y + L sin(yaw)]`);
//! - [`offroute`]: what happens off the route (hold, ramp down, disengage);
//! - [`target`]: `clip(scale x expert, min, max)` with acceleration and jerk limits;
//! - [`controller`]: PI + feed-forward + anti-windup to accelerator / brake pedal ratios;
//! - [`params`]: the `speed:` section of the parameters file;
//! - [`plant`]: a longitudinal vehicle model for the simulated PACMod and tests;
//! - [`extract`]: building a trajectory from recorded poses and speeds;
//! - [`core`]: all of the above behind `on_pose` / `on_speed_report` / `tick`.

pub mod controller;
pub mod core;
pub mod extract;
pub mod lookup;
pub mod offroute;
pub mod params;
pub mod plant;
pub mod target;
pub mod trajectory;

pub use self::core::{SpeedCore, SpeedCoreError, SpeedDisengageCause, SpeedOutput};
pub use controller::{ControllerParams, LongitudinalController, PedalCommand};
pub use lookup::{DirectionalLookup, LookupMatch};
pub use offroute::{LostReason, OffRoute, RoutePhase};
pub use params::SpeedParams;
pub use plant::{LongitudinalPlant, PlantParams};
pub use target::{ShapedTarget, TargetLimits, TargetShaper};
pub use trajectory::{Trajectory, TrajectoryError, TrajectoryPoint};
