//! The scenario file of `e2e-steer hil` (YAML, documented in docs/hil.md):
//! the track, the directions and laps, the protocol, the safety driver,
//! the node's parameters file, the model (the file's, or the oracle), the
//! camera, the latency model, the transport delays, the fault schedule and
//! the scoring constants. Parsing is pure; paths are resolved by the
//! adapter against the scenario file's folder.

use super::camera::CameraParams;
use super::driver::DriverParams;
use super::generator::GeneratorOptions;
use super::oracle::OracleParams;
use super::score::ScoreParams;
use super::track::{Direction, RoadStyle};
use super::world::{FaultEvent, FaultKind, Protocol, VistaParams};
use serde::{Deserialize, Serialize};

/// The track: a generated road (`generator:`) or an expert trajectory
/// CSV (`csv:`), exactly one of them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackSource {
    /// A seeded procedural road.
    pub generator: Option<GeneratorOptions>,
    /// A recorded drive (`e2e-steer trajectory extract`).
    pub csv: Option<CsvTrack>,
}

/// A track from a trajectory CSV.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CsvTrack {
    /// The CSV, relative to the scenario file.
    pub path: String,
    pub style: RoadStyle,
    pub lane_width_m: f64,
    /// Smoothing of the recorded path (GNSS noise), m.
    pub smooth_m: f64,
}

impl Default for CsvTrack {
    fn default() -> Self {
        Self {
            path: String::new(),
            style: RoadStyle::Gravel,
            lane_width_m: 4.0,
            smooth_m: 2.0,
        }
    }
}

/// What steers: the model of the node's parameters file (the ONNX
/// network; the default), or with `oracle:` steering from the true
/// geometry instead of the network (in-process runs only): pure pursuit,
/// gain, white noise.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelChoice {
    pub oracle: Option<OracleParams>,
}

/// How long perception takes on the simulated clock.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
pub enum LatencyModel {
    /// Fixed stage times (deterministic): decode + pre-processing, inference.
    Fixed {
        preprocess_ms: f64,
        inference_ms: f64,
    },
    /// The measured wall time of each stage on this machine (not
    /// deterministic: the outputs then differ from run to run).
    Measured,
}

impl Default for LatencyModel {
    fn default() -> Self {
        // about the node bench's figures for the 1920x1208 crop decode and PilotNet
        Self::Fixed {
            preprocess_ms: 4.0,
            inference_ms: 2.0,
        }
    }
}

/// Delays between the world and the node in the in-process run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Transport {
    /// Capture -> the frame in the node's slot (camera driver, DDS), ms.
    pub camera_ms: f64,
    /// Pose publication -> the node, ms.
    pub pose_ms: f64,
    /// A CAN frame on the wire (8 bytes at 500 kbit/s ~ 0.25 ms), us.
    pub can_us: f64,
}

impl Default for Transport {
    fn default() -> Self {
        Self {
            camera_ms: 5.0,
            pose_ms: 2.0,
            can_us: 250.0,
        }
    }
}

/// What the run writes besides the metrics.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputOptions {
    /// Camera frames in outputs.mcap, Hz (0: none).
    pub mcap_camera_hz: f64,
    /// Poses in outputs.mcap, Hz.
    pub mcap_pose_hz: f64,
    pub plots: bool,
}

impl Default for OutputOptions {
    fn default() -> Self {
        Self {
            mcap_camera_hz: 1.0,
            mcap_pose_hz: 10.0,
            plots: true,
        }
    }
}

/// A scenario (see the module documentation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    #[serde(default)]
    pub name: String,
    pub track: TrackSource,
    #[serde(default = "both_directions")]
    pub directions: Vec<Direction>,
    #[serde(default = "one")]
    pub laps: usize,
    #[serde(default = "speed_fraction")]
    pub speed_fraction: f64,
    #[serde(default)]
    pub protocol: Protocol,
    #[serde(default)]
    pub driver: DriverParams,
    #[serde(default)]
    pub vista: VistaParams,
    /// The node's parameters file, relative to the scenario file.
    pub node_params: String,
    #[serde(default)]
    pub model: ModelChoice,
    #[serde(default)]
    pub camera: CameraParams,
    #[serde(default)]
    pub latency: LatencyModel,
    #[serde(default)]
    pub transport: Transport,
    /// Poses to the node, Hz.
    #[serde(default = "pose_rate")]
    pub pose_rate_hz: f64,
    /// The operator's first engage, s after the start of each leg.
    #[serde(default = "first_engage")]
    pub first_engage_s: f64,
    #[serde(default)]
    pub faults: Vec<FaultEvent>,
    #[serde(default)]
    pub scoring: ScoreParams,
    #[serde(default)]
    pub outputs: OutputOptions,
    /// Stop a run that takes longer than this on its clock, s (0: 3 x the
    /// expected duration).
    #[serde(default)]
    pub max_duration_s: f64,
}

fn both_directions() -> Vec<Direction> {
    vec![Direction::Forward, Direction::Reverse]
}
fn one() -> usize {
    1
}
fn speed_fraction() -> f64 {
    0.8
}
fn pose_rate() -> f64 {
    50.0
}
fn first_engage() -> f64 {
    1.0
}

impl Scenario {
    /// Parses and checks a scenario (YAML text).
    pub fn from_yaml_str(text: &str) -> Result<Self, String> {
        let de = serde_yaml_ng::Deserializer::from_str(text);
        let s: Scenario = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            format!("`{path}`: {}", e.into_inner())
        })?;
        s.validate()?;
        Ok(s)
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.track.generator.is_some() == self.track.csv.is_some() {
            return Err("`track` needs exactly one of `generator:` and `csv:`".into());
        }
        if self.directions.is_empty() {
            return Err("`directions` is empty".into());
        }
        if !(1..=100).contains(&self.laps) {
            return Err(format!("`laps` {} must be within 1..100", self.laps));
        }
        if !(self.speed_fraction.is_finite()
            && self.speed_fraction > 0.0
            && self.speed_fraction <= 1.5)
        {
            return Err(format!(
                "`speed_fraction` {} must be within (0, 1.5]",
                self.speed_fraction
            ));
        }
        if !(self.pose_rate_hz.is_finite() && (1.0..=200.0).contains(&self.pose_rate_hz)) {
            return Err(format!(
                "`pose_rate_hz` {} must be within 1..200",
                self.pose_rate_hz
            ));
        }
        self.camera
            .validate()
            .map_err(|e| format!("`camera`: {e}"))?;
        if let LatencyModel::Fixed {
            preprocess_ms,
            inference_ms,
        } = self.latency
        {
            for v in [preprocess_ms, inference_ms] {
                if !(v.is_finite() && (0.0..=1000.0).contains(&v)) {
                    return Err(format!(
                        "`latency`: stage time {v} ms must be within 0..1000"
                    ));
                }
            }
        }
        for f in &self.faults {
            if !(f.at_s.is_finite() && f.at_s >= 0.0) {
                return Err(format!("`faults`: at_s {} must be >= 0", f.at_s));
            }
            if let Some(h) = f.after_engaged_s {
                if !(h.is_finite() && h >= 0.0) {
                    return Err(format!("`faults`: after_engaged_s {h} must be >= 0"));
                }
            }
            if let FaultKind::WallClockStep { step_s } = f.kind {
                if !(step_s.is_finite() && step_s != 0.0 && step_s.abs() <= 86_400.0) {
                    return Err(format!(
                        "`faults`: wall_clock_step step_s {step_s} must be non-zero, within +-86400"
                    ));
                }
            }
        }
        let d = &self.driver;
        if !(d.takeover_offset_m > 0.0 && d.reengage_delay_s >= 0.0 && d.reaction_s >= 0.0) {
            return Err(
                "`driver`: takeover_offset_m > 0, reengage_delay_s >= 0, reaction_s >= 0".into(),
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_minimal_scenario_has_defaults_and_typos_are_errors() {
        let s = Scenario::from_yaml_str(
            "track: {generator: {seed: 3, length_m: 300}}\nnode_params: hil.yaml\n",
        )
        .unwrap();
        assert_eq!(s.directions, vec![Direction::Forward, Direction::Reverse]);
        assert_eq!(s.protocol, Protocol::Driver);
        assert_eq!(s.driver.takeover_offset_m, 1.0);
        assert_eq!(s.driver.reengage_delay_s, 3.0);
        assert_eq!(s.speed_fraction, 0.8);
        let e = Scenario::from_yaml_str(
            "track: {generator: {seed: 3, lenght_m: 300}}\nnode_params: hil.yaml\n",
        )
        .unwrap_err();
        assert!(e.contains("lenght_m"), "{e}");
        let s = Scenario::from_yaml_str(
            "track: {csv: {path: e.csv, style: asphalt}}\nnode_params: p.yaml\nprotocol: vista\n\
             model: {oracle: {noise_rad: 0.02}}\nlatency: {mode: measured}\n\
             faults:\n  - {at_s: 5, kind: driver_torque, raw: 4.0, duration_s: 0.5}\n  - {at_s: 8, kind: pacmod_fault, fault: system_fault, duration_s: 1}\n",
        )
        .unwrap();
        assert_eq!(s.protocol, Protocol::Vista);
        assert!(s.model.oracle.is_some_and(|o| o.noise_rad == 0.02));
        assert!(s.track.csv.is_some());
        assert!(Scenario::from_yaml_str("track: {}\nnode_params: p.yaml\n").is_err());
        assert_eq!(s.faults.len(), 2);
        assert_eq!(s.faults[0].after_engaged_s, None);
        let yaml = |fault: &str| {
            Scenario::from_yaml_str(&format!(
                "track: {{generator: {{seed: 3}}}}\nnode_params: p.yaml\nfaults:\n  - {fault}\n"
            ))
        };
        let s =
            yaml("{at_s: 6, after_engaged_s: 3, kind: driver_torque, raw: 4.0, duration_s: 0.4}")
                .unwrap();
        assert_eq!(s.faults[0].after_engaged_s, Some(3.0));
        assert_eq!(s.faults[0].kind.duration_s(), Some(0.4));
        let e =
            yaml("{at_s: 6, after_engage_s: 3, kind: driver_torque, raw: 4.0, duration_s: 0.4}")
                .unwrap_err();
        assert!(e.contains("after_engage_s"), "{e}");
        let e =
            yaml("{at_s: 6, after_engaged_s: -1, kind: camera_stall, duration_s: 1}").unwrap_err();
        assert!(e.contains("after_engaged_s"), "{e}");
        let s = yaml("{at_s: 6, kind: wall_clock_step, step_s: -3600}").unwrap();
        assert_eq!(
            s.faults[0].kind,
            FaultKind::WallClockStep { step_s: -3600.0 }
        );
        assert_eq!(s.faults[0].kind.duration_s(), None);
        for bad in ["0", "90000", ".nan"] {
            let e = yaml(&format!(
                "{{at_s: 6, kind: wall_clock_step, step_s: {bad}}}"
            ))
            .unwrap_err();
            assert!(e.contains("step_s"), "{bad}: {e}");
        }
    }
}
