//! `Params`: the node's parameters file, in the ROS 2 params format
//! `e2e_steer: { ros__parameters: { preprocess: {...}, model: {...} } }`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::IoParams;
use crate::control::ControlParams;
use crate::model::ModelParams;
use crate::node::{ControlCoreParams, NodeParams};
use crate::pacmod::PacmodParams;
use crate::param::{ParamError, Within};
use crate::preprocess::PreprocessParams;
use crate::speed::SpeedParams;

/// Node name under which the parameters live in the file.
pub const NODE_NAME: &str = "e2e_steer";

/// All parameters of the node. Every section has defaults; unknown keys are
/// errors (a typo must not silently fall back to a default).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    pub preprocess: PreprocessParams,
    pub model: ModelParams,
    /// Inference rate, frame staleness, watchdogs.
    pub node: NodeParams,
    /// Calibration, smoothing and the safety gate.
    pub control: ControlParams,
    /// PACMod 3: DBC version, limits, timeouts, intervention detection.
    pub pacmod: PacmodParams,
    /// 80 % of the expert's speed: trajectory, lookup, target, controller.
    pub speed: SpeedParams,
    /// The live node's topics, CAN interface and optional outputs.
    pub io: IoParams,
}

/// Why a parameters file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Parse { path: PathBuf, reason: String },
    #[error("{path}: {source}")]
    Invalid {
        path: PathBuf,
        #[source]
        source: ParamError,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NodeSection {
    #[serde(rename = "ros__parameters")]
    ros_parameters: Params,
}

impl Params {
    /// Reads and validates a ROS 2 parameters file. Relative `model.path`
    /// values resolve against the file's folder.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_owned(),
            source,
        })?;
        let mut params = Self::from_yaml_str(&text).map_err(|reason| ConfigError::Parse {
            path: path.to_owned(),
            reason,
        })?;
        if params.model.path.is_relative() && !params.model.path.as_os_str().is_empty() {
            let base = path.parent().unwrap_or(Path::new("."));
            params.model.path = base.join(&params.model.path);
        }
        if let Some(t) = params.speed.trajectory_file.as_mut() {
            if Path::new(t.as_str()).is_relative() && !t.is_empty() {
                let base = path.parent().unwrap_or(Path::new("."));
                *t = base.join(t.as_str()).to_string_lossy().into_owned();
            }
        }
        params.validate().map_err(|source| ConfigError::Invalid {
            path: path.to_owned(),
            source,
        })?;
        Ok(params)
    }

    /// Parses the YAML text (no validation, no path resolution). A value
    /// that cannot be read names its key (`speed.lookup.max_match_distance_m:
    /// must be finite and > 0, got 0 ...`).
    pub fn from_yaml_str(text: &str) -> Result<Self, String> {
        let de = serde_yaml_ng::Deserializer::from_str(text);
        let mut nodes: BTreeMap<String, NodeSection> = serde_path_to_error::deserialize(de)
            .map_err(|e| {
                let path = e.path().to_string();
                let key = path
                    .split_once(".ros__parameters.")
                    .map_or(path.as_str(), |(_, k)| k)
                    .to_owned();
                let inner = e.into_inner().to_string();
                // serde_yaml_ng names the enclosing mapping itself; the key
                // said here is more precise.
                let parent = path.rsplit_once('.').map_or("", |(p, _)| p);
                let reason = inner
                    .strip_prefix(parent)
                    .and_then(|r| r.strip_prefix(": "))
                    .unwrap_or(&inner);
                match key.as_str() {
                    "" | "." => inner.clone(),
                    _ => format!("parameter `{key}`: {reason}"),
                }
            })?;
        // ROS 2 also accepts the wildcard `/**` for every node.
        let section = nodes
            .remove(NODE_NAME)
            .or_else(|| nodes.remove("/**"))
            .ok_or_else(|| format!("no `{NODE_NAME}: {{ ros__parameters: ... }}` section"))?;
        Ok(section.ros_parameters)
    }

    /// Checks every section and the consistency between them.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.preprocess.validate().within("preprocess")?;
        self.model.validate().within("model")?;
        self.node.validate().within("node")?;
        self.control.validate().within("control")?;
        self.pacmod.validate().within("pacmod")?;
        self.speed.validate().within("speed")?;
        self.io.validate().within("io")?;
        if self.speed.enabled
            && self
                .speed
                .trajectory_file
                .as_deref()
                .is_none_or(str::is_empty)
        {
            return Err(ParamError::new(
                "speed.trajectory_file",
                "speed control is enabled but no expert trajectory file is given",
            ));
        }
        let (p, m) = (&self.preprocess, &self.model);
        if (p.output_width, p.output_height) != (m.input_width, m.input_height) {
            return Err(ParamError::new(
                "model.input_width",
                format!(
                    "model input {}x{} differs from preprocess output {}x{}",
                    m.input_width, m.input_height, p.output_width, p.output_height
                ),
            ));
        }
        Ok(())
    }
}

impl Params {
    /// The sections the node core's control half needs.
    pub fn control_core(&self) -> ControlCoreParams {
        ControlCoreParams {
            node: self.node,
            control: self.control.clone(),
            pacmod: self.pacmod.clone(),
            engage: self.io.engage_params(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Formulation;

    #[test]
    fn ros2_params_file_parses_with_defaults_and_resolves_paths() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("p.yaml");
        std::fs::write(
            &file,
            "e2e_steer:\n  ros__parameters:\n    model:\n      path: ../models/contract/ebm.onnx\n      formulation: steering\n    preprocess:\n      jpeg_decoder: turbojpeg\n",
        )
        .unwrap();
        let p = Params::from_file(&file).unwrap();
        assert_eq!(p.model.formulation, Formulation::Steering);
        assert_eq!(p.model.path, dir.path().join("../models/contract/ebm.onnx"));
        assert_eq!(p.preprocess.crop_top, 520);
        assert_eq!(p.model.grid_n, 512);
    }

    #[test]
    fn unknown_keys_and_bad_values_name_file_and_key() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("bad.yaml");
        std::fs::write(
            &file,
            "e2e_steer:\n  ros__parameters:\n    model:\n      path: m.onnx\n      gird_n: 3\n",
        )
        .unwrap();
        let err = Params::from_file(&file).unwrap_err().to_string();
        assert!(err.contains("bad.yaml") && err.contains("gird_n"), "{err}");
        std::fs::write(
            &file,
            "e2e_steer:\n  ros__parameters:\n    model:\n      path: m.onnx\n      grid_n: 1\n",
        )
        .unwrap();
        let err = Params::from_file(&file).unwrap_err().to_string();
        assert!(
            err.contains("bad.yaml") && err.contains("model.grid_n"),
            "{err}"
        );
        std::fs::write(
            &file,
            "e2e_steer:\n  ros__parameters:\n    speed:\n      lookup:\n        max_match_distance_m: -2\n",
        )
        .unwrap();
        let err = Params::from_file(&file).unwrap_err().to_string();
        assert!(
            err.contains(
                "parameter `speed.lookup.max_match_distance_m`: must be finite and > 0, got -2"
            ),
            "{err}"
        );
        std::fs::write(
            &file,
            "e2e_steer:\n  ros__parameters:\n    model:\n      path: m.onnx\n    control:\n      gate:\n        max_angle_rad: 20.0\n",
        )
        .unwrap();
        let err = Params::from_file(&file).unwrap_err().to_string();
        assert!(
            err.contains("parameter `control.gate.max_angle_rad`"),
            "{err}"
        );
        std::fs::write(&file, "other_node:\n  ros__parameters: {}\n").unwrap();
        assert!(Params::from_file(&file)
            .unwrap_err()
            .to_string()
            .contains("e2e_steer"));
        let err = Params::from_file(&dir.path().join("missing.yaml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("missing.yaml"), "{err}");
    }

    #[test]
    fn sizes_must_agree_between_sections() {
        let mut p = Params::default();
        p.model.path = "m.onnx".into();
        p.validate().unwrap();
        p.model.input_width = 200;
        assert_eq!(p.validate().unwrap_err().key, "model.input_width");
    }
}
