//! rosbag2 `metadata.yaml` (versions 1 to 9): the fields the reader needs.

use super::BagError;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Deserialize)]
struct MetadataFile {
    rosbag2_bagfile_information: BagInfo,
}

/// The parts of `rosbag2_bagfile_information` the reader uses.
#[derive(Debug, Deserialize)]
pub(crate) struct BagInfo {
    #[serde(default)]
    pub version: u32,
    #[serde(default)]
    pub storage_identifier: String,
    #[serde(default)]
    pub relative_file_paths: Vec<String>,
    #[serde(default)]
    pub topics_with_message_count: Vec<TopicWithCount>,
    #[serde(default)]
    pub compression_format: Option<String>,
    #[serde(default)]
    pub compression_mode: Option<String>,
    /// `custom_data` (metadata version 6 and later): free key -> value
    /// strings the recorder was given.
    #[serde(default)]
    pub custom_data: Option<std::collections::BTreeMap<String, String>>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct TopicWithCount {
    pub topic_metadata: TopicMetadata,
    #[serde(default)]
    pub message_count: u64,
}

#[derive(Debug, Deserialize)]
pub(crate) struct TopicMetadata {
    pub name: String,
    #[serde(rename = "type")]
    pub ros_type: String,
    #[serde(default)]
    pub serialization_format: String,
}

impl BagInfo {
    /// Reads and parses `path` (a `metadata.yaml`).
    pub fn read(path: &Path) -> Result<Self, BagError> {
        let text = std::fs::read_to_string(path).map_err(|e| BagError::io(path, e))?;
        Self::parse(&text).map_err(|detail| BagError::Metadata {
            path: path.into(),
            detail,
        })
    }

    fn parse(text: &str) -> Result<Self, String> {
        let file: MetadataFile = serde_yaml_ng::from_str(text).map_err(|e| e.to_string())?;
        Ok(file.rosbag2_bagfile_information)
    }

    /// The storage files, resolved against the bag directory. Bags before
    /// metadata version 4 stored paths relative to the bag's parent
    /// directory (as `bag/bag_0.db3`); rosbag2 resolves those the same way.
    pub fn file_paths(&self, dir: &Path) -> Vec<PathBuf> {
        self.relative_file_paths
            .iter()
            .map(|rel| {
                let in_dir = dir.join(rel);
                if self.version < 4 && !in_dir.exists() {
                    if let Some(parent) = dir.parent() {
                        let legacy = parent.join(rel);
                        if legacy.exists() {
                            return legacy;
                        }
                    }
                }
                in_dir
            })
            .collect()
    }

    /// `(mode, format)` of rosbag2's own file or message compression, if any.
    pub fn bag_compression(&self) -> Option<(String, String)> {
        let mode = self.compression_mode.clone().unwrap_or_default();
        let format = self.compression_format.clone().unwrap_or_default();
        if mode.is_empty() || mode.eq_ignore_ascii_case("none") {
            None
        } else {
            Some((mode, format))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HUMBLE_SPLIT: &str = r#"
rosbag2_bagfile_information:
  version: 5
  storage_identifier: sqlite3
  duration:
    nanoseconds: 2000
  starting_time:
    nanoseconds_since_epoch: 1000
  message_count: 3
  topics_with_message_count:
    - topic_metadata:
        name: /camera/image_raw/compressed
        type: sensor_msgs/msg/CompressedImage
        serialization_format: cdr
        offered_qos_profiles: "- history: 3\n  depth: 0\n"
      message_count: 3
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - drive_0.db3
    - drive_1.db3
  files:
    - path: drive_0.db3
      starting_time:
        nanoseconds_since_epoch: 1000
      duration:
        nanoseconds: 1000
      message_count: 2
"#;

    #[test]
    fn parses_a_humble_split_bag() {
        let info = BagInfo::parse(HUMBLE_SPLIT).unwrap();
        assert_eq!(info.version, 5);
        assert_eq!(info.storage_identifier, "sqlite3");
        assert_eq!(info.relative_file_paths, ["drive_0.db3", "drive_1.db3"]);
        let t = &info.topics_with_message_count[0];
        assert_eq!(t.topic_metadata.ros_type, "sensor_msgs/msg/CompressedImage");
        assert_eq!(t.message_count, 3);
        assert!(info.bag_compression().is_none());
        let paths = info.file_paths(Path::new("/bags/drive"));
        assert_eq!(paths[1], Path::new("/bags/drive/drive_1.db3"));
    }

    #[test]
    fn reports_file_compression_and_bad_yaml() {
        let text = HUMBLE_SPLIT
            .replace("compression_format: \"\"", "compression_format: zstd")
            .replace("compression_mode: \"\"", "compression_mode: FILE");
        let info = BagInfo::parse(&text).unwrap();
        assert_eq!(info.bag_compression(), Some(("FILE".into(), "zstd".into())));
        assert!(BagInfo::parse("rosbag2_bagfile_information: [1, 2]").is_err());
        assert!(BagInfo::parse("something_else: {}").is_err());
    }
}
