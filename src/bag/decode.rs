//! Typed decoding of recorded messages, and recorded CAN frames to the
//! core's [`CanFrame`].

use super::{BagError, BagMessage};
use crate::can::CanFrame;
use crate::msgs::{cdr, CanFrameMsg, RosType};
use serde::de::DeserializeOwned;

/// Decodes `msg` as `T` after checking that the recorded type is `T`'s
/// (`sensor_msgs/msg/CompressedImage` for [`crate::msgs::CompressedImage`]).
pub fn decode<T: DeserializeOwned + RosType>(msg: &BagMessage) -> Result<T, BagError> {
    let expected = T::ros_type_name();
    if *msg.ros_type != *expected {
        return Err(BagError::TypeMismatch {
            topic: msg.topic.to_string(),
            expected,
            got: msg.ros_type.to_string(),
        });
    }
    cdr::decode(&msg.data).map_err(|source| BagError::Cdr {
        topic: msg.topic.to_string(),
        log_time_ns: msg.log_time_ns,
        source,
    })
}

/// The data frame a recorded `can_msgs/Frame` carries; `None` for remote
/// (RTR) and error frames, which carry no PACMod report. Payload bytes at
/// and after `dlc` are zeroed.
pub fn to_can_frame(msg: &CanFrameMsg) -> Result<Option<CanFrame>, BagError> {
    if msg.dlc > 8 {
        return Err(BagError::BadCanFrame {
            id: msg.id,
            dlc: msg.dlc,
        });
    }
    if msg.is_rtr || msg.is_error {
        return Ok(None);
    }
    let len = usize::from(msg.dlc);
    let mut data = [0u8; 8];
    data[..len].copy_from_slice(&msg.data[..len]);
    Ok(Some(CanFrame {
        id: msg.id,
        extended: msg.is_extended,
        len: msg.dlc,
        data,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Float64, Header, Time};
    use std::sync::Arc;

    fn bag_msg(ros_type: &str, data: Vec<u8>) -> BagMessage {
        BagMessage {
            topic: Arc::from("/t"),
            ros_type: Arc::from(ros_type),
            log_time_ns: 7,
            data,
        }
    }

    #[test]
    fn decode_checks_the_recorded_type() {
        let data = cdr::encode(&Float64 { data: 2.5 }).unwrap();
        let ok: Float64 = decode(&bag_msg("std_msgs/msg/Float64", data.clone())).unwrap();
        assert_eq!(ok.data, 2.5);
        let err = decode::<Float64>(&bag_msg("std_msgs/msg/Float32", data)).unwrap_err();
        assert!(
            matches!(err, BagError::TypeMismatch { ref got, .. } if got == "std_msgs/msg/Float32"),
            "{err}"
        );
        let err =
            decode::<Float64>(&bag_msg("std_msgs/msg/Float64", vec![0, 1, 0, 0, 1])).unwrap_err();
        assert!(matches!(err, BagError::Cdr { log_time_ns: 7, .. }), "{err}");
    }

    #[test]
    fn can_frames_keep_data_frames_only() {
        let mut m = CanFrameMsg {
            header: Header {
                stamp: Time { sec: 1, nanosec: 0 },
                frame_id: String::new(),
            },
            id: 0x22C,
            dlc: 3,
            data: [1, 2, 3, 4, 5, 6, 7, 8],
            ..Default::default()
        };
        let f = to_can_frame(&m).unwrap().unwrap();
        assert_eq!(
            (f.id, f.extended, f.payload()),
            (0x22C, false, &[1u8, 2, 3][..])
        );
        assert_eq!(f.data, [1, 2, 3, 0, 0, 0, 0, 0]);
        m.is_rtr = true;
        assert_eq!(to_can_frame(&m).unwrap(), None);
        m.is_rtr = false;
        m.dlc = 9;
        assert!(matches!(
            to_can_frame(&m),
            Err(BagError::BadCanFrame { dlc: 9, .. })
        ));
    }
}
