//! `io:` parameters of the live node: topics, CAN interface, optional outputs.

use crate::node::engage::{EngageAuth, EngageParams};
use crate::param::ParamError;
use serde::{Deserialize, Serialize};

/// How far DDS discovery reaches.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DdsDiscovery {
    /// This computer only, whatever the ROS environment says (`OFF` stays off).
    #[default]
    Localhost,
    /// As `ROS_AUTOMATIC_DISCOVERY_RANGE` / `ROS_LOCALHOST_ONLY` say.
    Environment,
}

/// Which camera message type the camera topic carries.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraType {
    /// `sensor_msgs/CompressedImage` (JPEG or PNG), as the reference car.
    #[default]
    Compressed,
    /// `sensor_msgs/Image` (rgb8, bgr8, rgba8, bgra8).
    Raw,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IoParams {
    pub camera_topic: String,
    pub camera_type: CameraType,
    /// `geometry_msgs/PoseStamped` in the map frame (speed lookup, records).
    pub pose_topic: String,
    /// `std_msgs/Bool`: true = engage request (only with `engage_auth:
    /// open`), false = disengage (always).
    pub engage_topic: String,
    /// Who may engage: `token` (a request on `engage_request_topic` with
    /// the token of `engage_token_file`) or `open` (any Bool true).
    pub engage_auth: EngageAuth,
    /// `e2e_steer_msgs/EngageRequest` (engage, token).
    pub engage_request_topic: String,
    /// The token, one line, read at start-up (`engage_auth: token`).
    pub engage_token_file: String,
    /// Engage requests closer together than this are refused.
    pub engage_min_interval_ms: u64,
    /// `localhost`: DDS discovery stays on this computer (nobody on the
    /// car's network reaches the node's topics); `environment`: the ROS
    /// variables decide (a camera on another computer).
    pub dds_discovery: DdsDiscovery,
    /// SocketCAN interface of the PACMod bus.
    pub can_interface: String,
    /// JSON-lines file every intervention is appended to (fsync'd).
    pub intervention_log: String,
    /// Publish received / sent CAN frames as `can_msgs/Frame` (for recordings).
    pub publish_can_frames: bool,
    pub can_rx_topic: String,
    pub can_tx_topic: String,
    /// Publish the model's input (crop and resize done) as rgb8
    /// `sensor_msgs/Image` on `cropped_image_topic`, for debugging.
    pub publish_cropped_image: bool,
    pub cropped_image_topic: String,
    /// Hold a PM QoS CPU latency request of this many µs while the node
    /// runs (`/dev/cpu_dma_latency`; 0: idle CPUs poll, never sleep); -1:
    /// leave the system's idle states alone.
    pub cpu_dma_latency_us: i64,
    /// `run` stops (disengaged, exit status 1) when the wall clock steps
    /// back by more than a second: the DDS library's best-effort
    /// subscriptions (the camera's) then receive nothing until the clock is
    /// past its old reading, and a new process recovers at once (systemd
    /// restarts it). `false`: keep running, blind, and log it.
    pub exit_on_wall_clock_step_back: bool,
}

impl Default for IoParams {
    fn default() -> Self {
        Self {
            camera_topic: "/interfacea/link2/image/compressed".into(),
            camera_type: CameraType::Compressed,
            pose_topic: "/current_pose".into(),
            engage_topic: "/e2e_steer/engage".into(),
            engage_auth: EngageAuth::Token,
            engage_request_topic: "/e2e_steer/engage_request".into(),
            engage_token_file: "/etc/e2e-steer/engage.token".into(),
            engage_min_interval_ms: 1000,
            dds_discovery: DdsDiscovery::Localhost,
            can_interface: "can0".into(),
            intervention_log: "interventions.jsonl".into(),
            publish_can_frames: false,
            can_rx_topic: "/pacmod/can_rx".into(),
            can_tx_topic: "/pacmod/can_tx".into(),
            publish_cropped_image: false,
            cropped_image_topic: "/e2e_steer/cropped_image".into(),
            cpu_dma_latency_us: -1,
            exit_on_wall_clock_step_back: true,
        }
    }
}

/// Above 1 ms a CPU latency request keeps nothing warm that matters here.
pub const MAX_CPU_DMA_LATENCY_US: i64 = 1000;

impl IoParams {
    /// The engage gate's parameters.
    pub fn engage_params(&self) -> EngageParams {
        EngageParams {
            auth: self.engage_auth,
            min_interval_ns: self.engage_min_interval_ms.saturating_mul(1_000_000),
        }
    }

    /// The CPU latency to request, if any.
    pub fn cpu_latency_request_us(&self) -> Option<u32> {
        u32::try_from(self.cpu_dma_latency_us).ok()
    }

    pub fn validate(&self) -> Result<(), ParamError> {
        for (key, topic) in [
            ("camera_topic", &self.camera_topic),
            ("pose_topic", &self.pose_topic),
            ("engage_topic", &self.engage_topic),
            ("engage_request_topic", &self.engage_request_topic),
            ("can_rx_topic", &self.can_rx_topic),
            ("can_tx_topic", &self.can_tx_topic),
            ("cropped_image_topic", &self.cropped_image_topic),
        ] {
            if !topic.starts_with('/') || topic.contains(char::is_whitespace) {
                return Err(ParamError::new(
                    key,
                    format!("must be an absolute ROS 2 topic name like /a/b, got {topic:?}"),
                ));
            }
        }
        if self.can_interface.is_empty() || self.can_interface.len() > 15 {
            return Err(ParamError::new(
                "can_interface",
                format!(
                    "must be a network interface name (1..15 chars), got {:?}",
                    self.can_interface
                ),
            ));
        }
        if !(-1..=MAX_CPU_DMA_LATENCY_US).contains(&self.cpu_dma_latency_us) {
            return Err(ParamError::new(
                "cpu_dma_latency_us",
                format!(
                    "must be -1 (off) or 0..={MAX_CPU_DMA_LATENCY_US} us, got {}",
                    self.cpu_dma_latency_us
                ),
            ));
        }
        if self.engage_min_interval_ms > 60_000 {
            return Err(ParamError::new(
                "engage_min_interval_ms",
                format!("must be 0..=60000 ms, got {}", self.engage_min_interval_ms),
            ));
        }
        if self.engage_auth == EngageAuth::Token && self.engage_token_file.is_empty() {
            return Err(ParamError::new(
                "engage_token_file",
                "must name the token file with engage_auth: token (or set engage_auth: open)",
            ));
        }
        if self.intervention_log.is_empty() {
            return Err(ParamError::new("intervention_log", "must be a file path"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cpu_latency_request_is_off_by_default_and_range_checked() {
        let mut p = IoParams::default();
        p.validate().unwrap();
        assert_eq!(p.cpu_latency_request_us(), None);
        for ok in [0, 10, MAX_CPU_DMA_LATENCY_US] {
            p.cpu_dma_latency_us = ok;
            p.validate().unwrap();
            assert_eq!(p.cpu_latency_request_us(), Some(ok as u32));
        }
        for bad in [-2, MAX_CPU_DMA_LATENCY_US + 1] {
            p.cpu_dma_latency_us = bad;
            let e = p.validate().unwrap_err();
            assert_eq!(e.key, "cpu_dma_latency_us");
            assert!(e.to_string().contains("-1 (off)"), "{e}");
        }
    }
}
