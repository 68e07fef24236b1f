//! CDR with the 4-byte encapsulation header, as rosbag2 stores messages and
//! DDS puts them on the wire (`00 01 00 00` = plain CDR, little endian).

use byteorder::{BigEndian, LittleEndian};
use serde::{de::DeserializeOwned, Serialize};

/// Why a CDR payload could not be decoded or encoded.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    #[error("CDR payload of {len} bytes is shorter than the 4-byte encapsulation header")]
    TooShort { len: usize },
    #[error("unsupported CDR encapsulation {0:02x} {1:02x} (only plain CDR / XCDR1, LE or BE)")]
    UnsupportedEncapsulation(u8, u8),
    #[error("CDR decode of {type_name}: {source}")]
    Decode {
        type_name: &'static str,
        source: cdr_encoding::Error,
    },
    #[error("CDR encode of {type_name}: {source}")]
    Encode {
        type_name: &'static str,
        source: cdr_encoding::Error,
    },
}

/// Byte order named by the encapsulation header.
enum Endian {
    Little,
    Big,
}

fn endian(payload: &[u8]) -> Result<Endian, CdrError> {
    if payload.len() < 4 {
        return Err(CdrError::TooShort { len: payload.len() });
    }
    match (payload[0], payload[1]) {
        (0x00, 0x01) => Ok(Endian::Little),
        (0x00, 0x00) => Ok(Endian::Big),
        (a, b) => Err(CdrError::UnsupportedEncapsulation(a, b)),
    }
}

/// Decodes one message from a CDR payload with encapsulation header.
pub fn decode<T: DeserializeOwned>(payload: &[u8]) -> Result<T, CdrError> {
    let body = &payload[4.min(payload.len())..];
    let res = match endian(payload)? {
        Endian::Little => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        Endian::Big => cdr_encoding::from_bytes::<T, BigEndian>(body),
    };
    res.map(|(v, _)| v).map_err(|source| CdrError::Decode {
        type_name: std::any::type_name::<T>(),
        source,
    })
}

/// Encodes one message as little-endian plain CDR with encapsulation header.
pub fn encode<T: Serialize>(msg: &T) -> Result<Vec<u8>, CdrError> {
    let body = cdr_encoding::to_vec::<T, LittleEndian>(msg).map_err(|source| CdrError::Encode {
        type_name: std::any::type_name::<T>(),
        source,
    })?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
    out.extend_from_slice(&body);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{CompressedImage, Header, Time};

    #[test]
    fn round_trip_and_known_layout() {
        let m = CompressedImage {
            header: Header {
                stamp: Time { sec: 1, nanosec: 2 },
                frame_id: "cam".into(),
            },
            format: "jpeg".into(),
            data: vec![0xff, 0xd8],
        };
        let bytes = encode(&m).unwrap();
        // header, sec=1, nanosec=2, string "cam\0" (len 4), "jpeg\0" (len 5), 2 bytes
        assert_eq!(&bytes[..12], &[0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0]);
        assert_eq!(&bytes[12..20], &[4, 0, 0, 0, b'c', b'a', b'm', 0]);
        let back: CompressedImage = decode(&bytes).unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn rejects_short_and_unknown_encapsulation() {
        assert!(matches!(
            decode::<Time>(&[0, 1]),
            Err(CdrError::TooShort { .. })
        ));
        assert!(matches!(
            decode::<Time>(&[0, 7, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]),
            Err(CdrError::UnsupportedEncapsulation(0, 7))
        ));
    }
}
