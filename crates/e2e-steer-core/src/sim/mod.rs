//! The hardware-in-the-loop world (pure: no I/O, no clock; time is an
//! argument everywhere). The harness (`e2e-steer hil`, `src/hil`) drives
//! it in process on a simulated clock or in real time against a node
//! process; training-data generators can use the pieces on their own
//! (a seeded track, a camera frame for any pose on it).
//!
//! - [`line`]: uniformly sampled curves, lookup and projection;
//! - [`track`]: the road and its two directions (expert line, speed,
//!   steering, side roads); from a generator or an expert trajectory CSV;
//! - [`generator`]: the seeded procedural road generator;
//! - [`vehicle`]: the kinematic bicycle (wheelbase 2.79 m, ratio 14.7);
//! - [`camera`]: the camera view of a track from a pose, rendered and JPEG-encoded;
//! - [`driver`]: the safety driver and operator;
//! - [`oracle`]: steering from the true geometry (pure pursuit);
//! - [`world`]: all of it as the PACMod side of the CAN bus, with the
//!   protocols (driver, VISTA) and the fault schedule;
//! - [`record`], [`score`]: what a run records and how it is scored;
//! - [`scenario`]: the scenario file.

pub mod camera;
pub mod driver;
pub mod generator;
pub mod line;
pub mod oracle;
pub mod record;
pub mod scenario;
pub mod score;
pub mod track;
pub mod vehicle;
pub mod world;

pub use camera::{
    road_view, CameraParams, CameraPayload, CropRect, NodeCrop, RenderMode, SimCamera,
};
pub use driver::{DriverParams, SafetyDriver};
pub use generator::{generate, GeneratorOptions};
pub use line::Line;
pub use oracle::{Oracle, OracleParams};
pub use record::RunRecord;
pub use scenario::{LatencyModel, ModelChoice, Scenario, TrackSource, Transport};
pub use score::{score, Metrics, ScoreParams, Scores};
pub use track::{Direction, Road, RoadStyle, Track};
pub use vehicle::{Bicycle, Pose};
pub use world::{FaultEvent, FaultKind, HilWorld, Protocol, VistaParams, WorldOutput, WorldParams};
