//! An MCAP of the node's outputs in a replay, for Foxglove Studio next to
//! the original recording (and for any rosbag2 reader: profile "ros2",
//! ros2msg schemas, CDR messages, zstd chunks):
//!
//! - `/e2e_steer/steering_cmd`: `e2e_steer_msgs/msg/SteeringCommand`, one per
//!   inference that reached the control path.
//! - `/e2e_steer/can_tx`: `can_msgs/msg/Frame`, every CAN frame the node
//!   would have sent to PACMod.
//!
//! Log times are the replay's simulated clock (the recording's clock), so
//! the file is deterministic for a recording.

use crate::can::CanFrame;
use crate::msgs::{cdr, CanFrameMsg, Header, Time};
use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

/// Topic of the steering commands.
pub const STEERING_CMD_TOPIC: &str = "/e2e_steer/steering_cmd";
/// Topic of the CAN frames sent.
pub const CAN_TX_TOPIC: &str = "/e2e_steer/can_tx";

/// The node's `e2e_steer_msgs/SteeringCommand` (the ROS adapter's type).
pub use crate::msgs::SteeringCommand;

const SEP: &str =
    "================================================================================\n";
const HEADER_DEPS: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
const TIME_DEPS: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";

/// ros2msg schema text of `e2e_steer_msgs/msg/SteeringCommand` (with its dependencies).
pub fn steering_command_schema() -> String {
    format!(
        "std_msgs/Header header\nfloat64 commanded_angle_rad\nfloat64 model_angle_rad\nbool engaged\nbool limited\nfloat64 frame_age_s\nuint64 sequence\n{SEP}{HEADER_DEPS}{SEP}{TIME_DEPS}"
    )
}

/// ros2msg schema text of `can_msgs/msg/Frame` (with its dependencies).
pub fn can_frame_schema() -> String {
    format!(
        "std_msgs/Header header\nuint32 id\nbool is_rtr\nbool is_extended\nbool is_error\nuint8 dlc\nuint8[8] data\n{SEP}{HEADER_DEPS}{SEP}{TIME_DEPS}"
    )
}

/// Failure to write the output MCAP.
#[derive(Debug, thiserror::Error)]
pub enum McapOutError {
    #[error("creating {path}: {source}")]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("MCAP write ({what}): {source}")]
    Mcap {
        what: &'static str,
        source: mcap::McapError,
    },
    #[error("CDR encode for {topic}: {source}")]
    Cdr {
        topic: &'static str,
        source: cdr::CdrError,
    },
}

fn mcap_err(what: &'static str) -> impl Fn(mcap::McapError) -> McapOutError {
    move |source| McapOutError::Mcap { what, source }
}

/// Writer of the node's outputs.
pub struct McapOut<W: Write + Seek> {
    w: mcap::Writer<W>,
    cmd_channel: u16,
    can_channel: u16,
    cmd_seq: u32,
    can_seq: u32,
    can_frame_id: String,
}

impl McapOut<BufWriter<std::fs::File>> {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path) -> Result<Self, McapOutError> {
        let f = std::fs::File::create(path).map_err(|source| McapOutError::Create {
            path: path.to_path_buf(),
            source,
        })?;
        Self::new(BufWriter::new(f))
    }
}

impl<W: Write + Seek> McapOut<W> {
    pub fn new(sink: W) -> Result<Self, McapOutError> {
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("e2e-steer-", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .create(sink)
            .map_err(mcap_err("header"))?;
        let cmd_schema = w
            .add_schema(
                "e2e_steer_msgs/msg/SteeringCommand",
                "ros2msg",
                steering_command_schema().as_bytes(),
            )
            .map_err(mcap_err("schema"))?;
        let can_schema = w
            .add_schema(
                "can_msgs/msg/Frame",
                "ros2msg",
                can_frame_schema().as_bytes(),
            )
            .map_err(mcap_err("schema"))?;
        let meta = BTreeMap::new();
        let cmd_channel = w
            .add_channel(cmd_schema, STEERING_CMD_TOPIC, "cdr", &meta)
            .map_err(mcap_err("channel"))?;
        let can_channel = w
            .add_channel(can_schema, CAN_TX_TOPIC, "cdr", &meta)
            .map_err(mcap_err("channel"))?;
        Ok(Self {
            w,
            cmd_channel,
            can_channel,
            cmd_seq: 0,
            can_seq: 0,
            can_frame_id: "pacmod".into(),
        })
    }

    /// Writes one steering command logged at `log_time_ns` (simulated clock).
    pub fn write_command(
        &mut self,
        log_time_ns: u64,
        cmd: &SteeringCommand,
    ) -> Result<(), McapOutError> {
        let data = cdr::encode(cmd).map_err(|source| McapOutError::Cdr {
            topic: STEERING_CMD_TOPIC,
            source,
        })?;
        let header = mcap::records::MessageHeader {
            channel_id: self.cmd_channel,
            sequence: self.cmd_seq,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        self.cmd_seq = self.cmd_seq.wrapping_add(1);
        self.w
            .write_to_known_channel(&header, &data)
            .map_err(mcap_err("steering command"))
    }

    /// Writes one CAN frame the node sent at `t_ns` (header stamp = log time).
    pub fn write_can_tx(&mut self, t_ns: u64, frame: &CanFrame) -> Result<(), McapOutError> {
        let msg = CanFrameMsg {
            header: Header {
                stamp: Time::from_ns(t_ns),
                frame_id: self.can_frame_id.clone(),
            },
            id: frame.id,
            is_rtr: false,
            is_extended: frame.extended,
            is_error: false,
            dlc: frame.len,
            data: frame.data,
        };
        let data = cdr::encode(&msg).map_err(|source| McapOutError::Cdr {
            topic: CAN_TX_TOPIC,
            source,
        })?;
        let header = mcap::records::MessageHeader {
            channel_id: self.can_channel,
            sequence: self.can_seq,
            log_time: t_ns,
            publish_time: t_ns,
        };
        self.can_seq = self.can_seq.wrapping_add(1);
        self.w
            .write_to_known_channel(&header, &data)
            .map_err(mcap_err("CAN frame"))
    }

    /// Writes the summary and index; the file is complete after this.
    pub fn finish(mut self) -> Result<(), McapOutError> {
        self.w.finish().map_err(mcap_err("finish"))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::report::tests::run_python;

    fn write_sample(path: &Path) {
        let mut out = McapOut::create(path).unwrap();
        for i in 0..5u64 {
            let t = 1_700_000_000_000_000_000 + i * 83_333_333;
            let cmd = SteeringCommand {
                header: Header {
                    stamp: Time::from_ns(t - 20_000_000),
                    frame_id: "interfacea_link2".into(),
                },
                commanded_angle_rad: 0.1 * i as f64,
                model_angle_rad: -0.25 * i as f64,
                engaged: i % 2 == 0,
                limited: i == 3,
                frame_age_s: 0.02,
                sequence: i,
            };
            out.write_command(t, &cmd).unwrap();
            let frame = CanFrame::new(0x12C, [1, 2, 3, 4, 5, 6, 7, i as u8]);
            out.write_can_tx(t + 1_000, &frame).unwrap();
        }
        out.finish().unwrap();
    }

    #[test]
    fn reads_back_with_the_mcap_crate() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.mcap");
        write_sample(&path);
        let bytes = std::fs::read(&path).unwrap();
        let mut n = (0, 0);
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            match m.channel.topic.as_str() {
                STEERING_CMD_TOPIC => {
                    let c: SteeringCommand = cdr::decode(&m.data).unwrap();
                    assert_eq!(c.sequence, n.0);
                    n.0 += 1;
                }
                CAN_TX_TOPIC => {
                    let f: CanFrameMsg = cdr::decode(&m.data).unwrap();
                    assert_eq!(f.data[7] as u64, n.1);
                    n.1 += 1;
                }
                t => panic!("unexpected topic {t}"),
            }
        }
        assert_eq!(n, (5, 5));
    }

    #[test]
    fn reads_back_with_rosbags() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.mcap");
        write_sample(&path);
        // rosbags reads a bare .mcap; types come from the file's ros2msg schemas
        let script = r#"
import sys, json
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg
ts = get_typestore(Stores.EMPTY)
out = []
with Reader(sys.argv[1]) as r:
    for c in r.connections:
        ts.register(get_types_from_msg(c.msgdef.data, c.msgtype))
    for c, t, raw in r.messages():
        m = ts.deserialize_cdr(raw, c.msgtype)
        if c.topic == "/e2e_steer/steering_cmd":
            out.append([c.topic, c.msgtype, t, m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id,
                        m.commanded_angle_rad, m.model_angle_rad, m.engaged, m.limited, m.frame_age_s, m.sequence])
        else:
            out.append([c.topic, c.msgtype, t, m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id,
                        m.id, m.is_extended, m.dlc, [int(x) for x in m.data]])
print(json.dumps(out))
"#;
        let out = run_python(script, &[path.to_str().unwrap()]);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let rows = v.as_array().unwrap();
        assert_eq!(rows.len(), 10);
        let cmds: Vec<_> = rows.iter().filter(|r| r[0] == STEERING_CMD_TOPIC).collect();
        let cans: Vec<_> = rows.iter().filter(|r| r[0] == CAN_TX_TOPIC).collect();
        assert_eq!((cmds.len(), cans.len()), (5, 5));
        for (i, c) in cmds.iter().enumerate() {
            let t = 1_700_000_000_000_000_000u64 + i as u64 * 83_333_333;
            assert_eq!(c[1], "e2e_steer_msgs/msg/SteeringCommand");
            assert_eq!(c[2].as_u64().unwrap(), t);
            let stamp = Time::from_ns(t - 20_000_000);
            assert_eq!(c[3].as_i64().unwrap(), i64::from(stamp.sec));
            assert_eq!(c[4].as_u64().unwrap(), u64::from(stamp.nanosec));
            assert_eq!(c[5], "interfacea_link2");
            assert_eq!(c[6].as_f64().unwrap(), 0.1 * i as f64);
            assert_eq!(c[7].as_f64().unwrap(), -0.25 * i as f64);
            assert_eq!(c[8].as_bool().unwrap(), i % 2 == 0);
            assert_eq!(c[9].as_bool().unwrap(), i == 3);
            assert_eq!(c[10].as_f64().unwrap(), 0.02);
            assert_eq!(c[11].as_u64().unwrap(), i as u64);
        }
        for (i, f) in cans.iter().enumerate() {
            assert_eq!(f[1], "can_msgs/msg/Frame");
            assert_eq!(f[5], "pacmod");
            assert_eq!(f[6].as_u64().unwrap(), 0x12C);
            assert!(!f[7].as_bool().unwrap());
            assert_eq!(f[8].as_u64().unwrap(), 8);
            assert_eq!(f[9], serde_json::json!([1, 2, 3, 4, 5, 6, 7, i]));
        }
    }
}
