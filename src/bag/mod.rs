//! rosbag2 reader: MCAP (chunks uncompressed, zstd or lz4) and sqlite3
//! `.db3`, with `metadata.yaml`, split bags and time-ordered iteration.
//!
//! This is an adapter (file I/O); the replay feeds what it yields into the
//! core. Files are read chunk by chunk (MCAP, through its summary and chunk
//! index) or page by page (sqlite3, through the `timestamp` index), so a
//! multi-gigabyte recording never sits in memory.
//!
//! ```no_run
//! use e2e_steer::bag::{self, BagReader, MessageFilter};
//! use e2e_steer::msgs::CompressedImage;
//! # fn main() -> Result<(), bag::BagError> {
//! let reader = BagReader::open("drive_2026_12_01")?;
//! let filter = MessageFilter::all().with_topics(["/camera/image_raw/compressed"]);
//! for msg in reader.messages(&filter) {
//!     let msg = msg?;
//!     let image: CompressedImage = bag::decode(&msg)?;
//!     println!("{} {} bytes", msg.log_time_ns, image.data.len());
//! }
//! # Ok(()) }
//! ```

mod decode;
mod error;
mod mcap_file;
mod merge;
mod metadata;
mod sqlite_file;

pub use decode::{decode, to_can_frame};
pub use error::BagError;
pub use merge::Messages;

use mcap_file::McapFile;
use metadata::BagInfo;
use sqlite_file::SqliteFile;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// One recorded message: topic, ROS 2 type, log (receive) time and the
/// serialized payload (CDR with its 4-byte encapsulation header).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BagMessage {
    pub topic: Arc<str>,
    /// `pkg/msg/Name`, e.g. `sensor_msgs/msg/CompressedImage`.
    pub ros_type: Arc<str>,
    /// The time rosbag2 recorded the message, in nanoseconds since the epoch.
    pub log_time_ns: u64,
    pub data: Vec<u8>,
}

/// A topic of the bag as `ros2 bag info` lists it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicInfo {
    pub name: String,
    pub ros_type: String,
    pub serialization_format: String,
    pub message_count: u64,
}

/// The storage plugin of a bag.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StorageId {
    Mcap,
    Sqlite3,
}

impl StorageId {
    /// rosbag2's `storage_identifier`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Mcap => "mcap",
            Self::Sqlite3 => "sqlite3",
        }
    }
}

/// Which messages [`BagReader::messages`] yields: a topic set (all topics if
/// `None`) and a log-time window `[start_ns, end_ns)`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MessageFilter {
    pub topics: Option<BTreeSet<String>>,
    pub start_ns: Option<u64>,
    pub end_ns: Option<u64>,
}

impl MessageFilter {
    /// Every message of the bag.
    pub fn all() -> Self {
        Self::default()
    }

    /// Only these topics (topics the bag does not have yield nothing).
    pub fn with_topics<I, S>(mut self, topics: I) -> Self
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        self.topics = Some(topics.into_iter().map(Into::into).collect());
        self
    }

    /// Only log times in `[start_ns, end_ns)`.
    pub fn with_window(mut self, start_ns: u64, end_ns: u64) -> Self {
        self.start_ns = Some(start_ns);
        self.end_ns = Some(end_ns);
        self
    }

    pub(crate) fn wants_topic(&self, topic: &str) -> bool {
        self.topics.as_ref().is_none_or(|t| t.contains(topic))
    }

    pub(crate) fn bounds(&self) -> (u64, u64) {
        (self.start_ns.unwrap_or(0), self.end_ns.unwrap_or(u64::MAX))
    }
}

/// What a storage file knows about one of its topics (channel / topic row).
#[derive(Clone, Debug)]
pub(crate) struct Channel {
    pub topic: Arc<str>,
    pub ros_type: Arc<str>,
    pub serialization_format: String,
}

/// Summary of one storage file.
#[derive(Clone, Debug, Default)]
pub(crate) struct FileSummary {
    /// First and last log time, `None` for a file without messages.
    pub time_range_ns: Option<(u64, u64)>,
    /// Message count per topic.
    pub counts: BTreeMap<Arc<str>, u64>,
    /// Topic name -> channel, over the file's channels.
    pub channels: BTreeMap<Arc<str>, Channel>,
}

/// Shares one `Arc<str>` per distinct topic / type name across files.
#[derive(Default)]
pub(crate) struct Interner(HashMap<String, Arc<str>>);

impl Interner {
    pub fn get(&mut self, s: &str) -> Arc<str> {
        if let Some(a) = self.0.get(s) {
            return a.clone();
        }
        let a: Arc<str> = Arc::from(s);
        self.0.insert(s.to_owned(), a.clone());
        a
    }
}

pub(crate) enum StorageFile {
    Mcap(McapFile),
    Sqlite(SqliteFile),
}

impl StorageFile {
    fn summary(&self) -> &FileSummary {
        match self {
            Self::Mcap(f) => &f.summary,
            Self::Sqlite(f) => &f.summary,
        }
    }
}

/// An open rosbag2 recording (a bag directory or a single storage file).
pub struct BagReader {
    path: PathBuf,
    storage: StorageId,
    files: Vec<StorageFile>,
    topics: Vec<TopicInfo>,
    time_range_ns: Option<(u64, u64)>,
    custom_data: BTreeMap<String, String>,
}

impl BagReader {
    /// Opens a bag directory (with `metadata.yaml`) or a single `.mcap` /
    /// `.db3` file, reading the summaries but no messages.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, BagError> {
        let path = path.as_ref();
        if !path.exists() {
            return Err(BagError::NotFound { path: path.into() });
        }
        let mut names = Interner::default();
        if path.is_dir() {
            let meta_path = path.join("metadata.yaml");
            if !meta_path.is_file() {
                return Err(BagError::MissingMetadata { dir: path.into() });
            }
            let info = BagInfo::read(&meta_path)?;
            let storage = match info.storage_identifier.as_str() {
                "mcap" => StorageId::Mcap,
                "sqlite3" => StorageId::Sqlite3,
                other => {
                    return Err(BagError::UnsupportedStorage {
                        path: meta_path,
                        storage_id: other.into(),
                    })
                }
            };
            if let Some((mode, format)) = info.bag_compression() {
                return Err(BagError::UnsupportedBagCompression {
                    path: meta_path,
                    mode,
                    format,
                });
            }
            let paths = info.file_paths(path);
            if paths.is_empty() {
                return Err(BagError::Metadata {
                    path: meta_path,
                    detail: "relative_file_paths is empty".into(),
                });
            }
            let mut files = Vec::with_capacity(paths.len());
            for file in paths {
                if !file.is_file() {
                    return Err(BagError::MissingFile {
                        metadata: meta_path,
                        file,
                    });
                }
                files.push(open_file(&file, storage, &mut names)?);
            }
            let topics = info
                .topics_with_message_count
                .iter()
                .map(|t| TopicInfo {
                    name: t.topic_metadata.name.clone(),
                    ros_type: t.topic_metadata.ros_type.clone(),
                    serialization_format: t.topic_metadata.serialization_format.clone(),
                    message_count: t.message_count,
                })
                .collect();
            let mut bag = Self::new(path, storage, files, Some(topics));
            bag.custom_data = info.custom_data.unwrap_or_default();
            Ok(bag)
        } else {
            let storage = sniff_storage(path)?;
            let file = open_file(path, storage, &mut names)?;
            Ok(Self::new(path, storage, vec![file], None))
        }
    }

    fn new(
        path: &Path,
        storage: StorageId,
        files: Vec<StorageFile>,
        topics: Option<Vec<TopicInfo>>,
    ) -> Self {
        let time_range_ns = files
            .iter()
            .filter_map(|f| f.summary().time_range_ns)
            .reduce(|(a0, a1), (b0, b1)| (a0.min(b0), a1.max(b1)));
        let topics = topics.unwrap_or_else(|| topics_from_files(&files));
        Self {
            path: path.into(),
            storage,
            files,
            topics,
            time_range_ns,
            custom_data: BTreeMap::new(),
        }
    }

    /// `metadata.yaml`'s `custom_data` (empty for a single storage file).
    pub fn custom_data(&self) -> &BTreeMap<String, String> {
        &self.custom_data
    }

    /// The path the bag was opened from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn storage(&self) -> StorageId {
        self.storage
    }

    /// Number of storage files (more than one for a split bag).
    pub fn file_count(&self) -> usize {
        self.files.len()
    }

    /// Topics with type, serialization format and message count (from
    /// `metadata.yaml` when the bag has one, else from the storage file).
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.topics.iter().find(|t| t.name == name)
    }

    /// Total message count over all topics.
    pub fn message_count(&self) -> u64 {
        // saturating: a corrupt file's statistics may claim any count (an
        // overflow found by fuzzing, `fuzz/seeds/bag_mcap/crash-bc361bf7...`)
        self.topics
            .iter()
            .fold(0u64, |n, t| n.saturating_add(t.message_count))
    }

    /// Log time of the first message (0 for an empty bag).
    pub fn start_time_ns(&self) -> u64 {
        self.time_range_ns.map_or(0, |r| r.0)
    }

    /// Log time of the last message (0 for an empty bag).
    pub fn end_time_ns(&self) -> u64 {
        self.time_range_ns.map_or(0, |r| r.1)
    }

    /// Last minus first log time, as `ros2 bag info` reports it.
    pub fn duration_ns(&self) -> u64 {
        self.time_range_ns.map_or(0, |(a, b)| b.saturating_sub(a))
    }

    /// The messages that pass `filter`, in log-time order over all files
    /// (ties in file order). Errors come as items; the iterator ends after
    /// the first. A selected topic whose serialization format is not `cdr`
    /// is an error.
    pub fn messages(&self, filter: &MessageFilter) -> Messages<'_> {
        for file in &self.files {
            for ch in file.summary().channels.values() {
                if filter.wants_topic(&ch.topic) && ch.serialization_format != "cdr" {
                    return Messages::failed(BagError::UnsupportedSerialization {
                        topic: ch.topic.to_string(),
                        format: ch.serialization_format.clone(),
                    });
                }
            }
        }
        Messages::new(&self.files, filter.clone())
    }
}

fn open_file(
    path: &Path,
    storage: StorageId,
    names: &mut Interner,
) -> Result<StorageFile, BagError> {
    Ok(match storage {
        StorageId::Mcap => StorageFile::Mcap(McapFile::open(path, names)?),
        StorageId::Sqlite3 => StorageFile::Sqlite(SqliteFile::open(path, names)?),
    })
}

/// The storage of a single file, from its extension or its first bytes.
fn sniff_storage(path: &Path) -> Result<StorageId, BagError> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    match ext {
        "mcap" => return Ok(StorageId::Mcap),
        "db3" => return Ok(StorageId::Sqlite3),
        _ => {}
    }
    let mut head = [0u8; 16];
    let n = {
        use std::io::Read;
        let mut f = std::fs::File::open(path).map_err(|e| BagError::io(path, e))?;
        f.read(&mut head).map_err(|e| BagError::io(path, e))?
    };
    if head[..n].starts_with(mcap::MAGIC) {
        Ok(StorageId::Mcap)
    } else if head[..n].starts_with(b"SQLite format 3\0") {
        Ok(StorageId::Sqlite3)
    } else {
        Err(BagError::UnsupportedStorage {
            path: path.into(),
            storage_id: if ext.is_empty() {
                "unknown (no extension)".into()
            } else {
                ext.into()
            },
        })
    }
}

fn topics_from_files(files: &[StorageFile]) -> Vec<TopicInfo> {
    let mut out: BTreeMap<Arc<str>, TopicInfo> = BTreeMap::new();
    for f in files {
        let s = f.summary();
        for (name, ch) in &s.channels {
            let t = out.entry(name.clone()).or_insert_with(|| TopicInfo {
                name: name.to_string(),
                ros_type: ch.ros_type.to_string(),
                serialization_format: ch.serialization_format.clone(),
                message_count: 0,
            });
            t.message_count = t
                .message_count
                .saturating_add(s.counts.get(name).copied().unwrap_or(0));
        }
    }
    out.into_values().collect()
}
