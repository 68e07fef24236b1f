//! Errors of the rosbag2 reader: what went wrong, with which file or topic.

use std::path::PathBuf;

/// Why a bag could not be opened, read or decoded.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("bag not found: {path} does not exist")]
    NotFound { path: PathBuf },
    #[error("bag directory {dir} has no metadata.yaml (give a .mcap/.db3 file directly, or run `ros2 bag reindex`)")]
    MissingMetadata { dir: PathBuf },
    #[error("bag file {file} listed in {metadata} does not exist")]
    MissingFile { metadata: PathBuf, file: PathBuf },
    #[error("invalid rosbag2 metadata {path}: {detail}")]
    Metadata { path: PathBuf, detail: String },
    #[error("unsupported rosbag2 storage `{storage_id}` for {path} (supported: mcap, sqlite3)")]
    UnsupportedStorage { path: PathBuf, storage_id: String },
    #[error("topic {topic}: unsupported serialization format `{format}` (only `cdr`)")]
    UnsupportedSerialization { topic: String, format: String },
    #[error("{path}: rosbag2 {mode} compression `{format}` is not supported (decompress with `ros2 bag convert`, or record with MCAP chunk compression)")]
    UnsupportedBagCompression {
        path: PathBuf,
        mode: String,
        format: String,
    },
    #[error("{file}: unknown MCAP chunk compression `{compression}` (supported: none, zstd, lz4)")]
    UnknownCompression { file: PathBuf, compression: String },
    #[error("corrupt bag file {file}: {detail}")]
    Corrupt { file: PathBuf, detail: String },
    #[error("I/O error on {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("sqlite3 error on {file}: {source}")]
    Sqlite {
        file: PathBuf,
        source: rusqlite::Error,
    },
    #[error("topic {topic}: recorded type `{got}`, expected `{expected}`")]
    TypeMismatch {
        topic: String,
        expected: String,
        got: String,
    },
    #[error("topic {topic} at log time {log_time_ns} ns: {source}")]
    Cdr {
        topic: String,
        log_time_ns: u64,
        source: crate::msgs::cdr::CdrError,
    },
    #[error("can_msgs/Frame id {id:#x}: dlc {dlc} exceeds 8 (CAN FD is not supported)")]
    BadCanFrame { id: u32, dlc: u8 },
}

impl BagError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn corrupt(file: impl Into<PathBuf>, detail: impl Into<String>) -> Self {
        Self::Corrupt {
            file: file.into(),
            detail: detail.into(),
        }
    }

    /// Maps an MCAP library error to the reader's error for `file`.
    pub(crate) fn mcap(file: impl Into<PathBuf>, err: mcap::McapError) -> Self {
        let file = file.into();
        match err {
            mcap::McapError::UnsupportedCompression(compression) => {
                Self::UnknownCompression { file, compression }
            }
            mcap::McapError::Io(source) => Self::Io { path: file, source },
            other => Self::Corrupt {
                file,
                detail: other.to_string(),
            },
        }
    }

    /// Maps a sqlite error to the reader's error for `file` (a file that is
    /// not a database, or a damaged one, is `Corrupt`).
    pub(crate) fn sqlite(file: impl Into<PathBuf>, err: rusqlite::Error) -> Self {
        let file = file.into();
        if let rusqlite::Error::SqliteFailure(e, _) = &err {
            if matches!(
                e.code,
                rusqlite::ErrorCode::NotADatabase | rusqlite::ErrorCode::DatabaseCorrupt
            ) {
                return Self::Corrupt {
                    file,
                    detail: err.to_string(),
                };
            }
        }
        Self::Sqlite { file, source: err }
    }
}
