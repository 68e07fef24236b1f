//! MCAP storage (`rosbag2_storage_mcap`): the summary section gives the
//! channels, statistics and chunk index; messages are read chunk by chunk
//! in log-time order through the mcap crate's sans-IO indexed reader. A file
//! without chunk index (a valid MCAP written without summary) is streamed in
//! file order instead.

use super::{BagError, BagMessage, Channel, FileSummary, Interner, MessageFilter};
use mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader, IndexedReaderOptions};
use mcap::sans_io::linear_reader::LinearReaderOptions;
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

const SUPPORTED_CHUNK_COMPRESSION: [&str; 3] = ["", "zstd", "lz4"];

/// The longest record (a message, a schema, a chunk) the streaming reader
/// accepts: a corrupt length field is refused as corrupt instead of being
/// allocated (the mcap crate's linear reader otherwise reserves whatever
/// the file claims: 8 EB aborted the process; found by fuzzing,
/// `fuzz/seeds/bag_mcap/crash-fcfe7f92...`). A ROS message above 256 MiB
/// is far beyond anything the node records (a raw 1920x1208 frame is 7 MB).
const MAX_RECORD_BYTES: usize = 256 << 20;

/// Walks the top-level records of a file to be streamed and, in every
/// uncompressed chunk, the records inside it: one that runs past its chunk
/// is a corrupt-file error here, because the mcap crate's linear reader
/// (0.26.0, `linear_reader.rs:745`) subtracts its length from the chunk's
/// remaining size unchecked (an overflow panic with overflow checks, a
/// reader running past the chunk without; found by fuzzing,
/// `fuzz/seeds/bag_mcap/crash-86c16e89...`). Anything else malformed is
/// left to the mcap crate to report.
fn check_uncompressed_chunks(path: &Path, file: &mut File, size: u64) -> Result<(), BagError> {
    const CHUNK: u8 = 0x06;
    const FOOTER: u8 = 0x02;
    let mut r = BufReader::new(&mut *file);
    let mut at = mcap::MAGIC.len() as u64;
    let io = |e: std::io::Error| BagError::io(path, e);
    let u64_at = |r: &mut BufReader<&mut File>| -> Option<u64> {
        let mut b = [0u8; 8];
        r.read_exact(&mut b).ok().map(|_| u64::from_le_bytes(b))
    };
    loop {
        r.seek(SeekFrom::Start(at)).map_err(io)?;
        let mut op = [0u8; 1];
        if r.read_exact(&mut op).is_err() {
            return Ok(());
        }
        let Some(len) = u64_at(&mut r) else {
            return Ok(());
        };
        let Some(end) = at.checked_add(9).and_then(|a| a.checked_add(len)) else {
            return Ok(());
        };
        // a chunk that claims to run past the file is still walked: the
        // linear reader streams its records all the same
        if op[0] == FOOTER || (end > size && op[0] != CHUNK) {
            return Ok(());
        }
        if op[0] == CHUNK {
            // message_start_time, message_end_time, uncompressed_size, crc
            let mut head = [0u8; 28];
            let mut clen = [0u8; 4];
            if r.read_exact(&mut head).is_err() || r.read_exact(&mut clen).is_err() {
                return Ok(());
            }
            let clen = u32::from_le_bytes(clen) as u64;
            r.seek_relative(clen as i64).map_err(io)?;
            let Some(records_len) = u64_at(&mut r) else {
                return Ok(());
            };
            if clen == 0 {
                let mut rem = records_len;
                while rem > 0 {
                    let mut inner_op = [0u8; 1];
                    let inner_len = if rem >= 9 && r.read_exact(&mut inner_op).is_ok() {
                        u64_at(&mut r)
                    } else {
                        None
                    };
                    match inner_len.and_then(|l| l.checked_add(9)) {
                        Some(n) if n <= rem => {
                            rem -= n;
                            r.seek_relative((n - 9).min(i64::MAX as u64) as i64)
                                .map_err(io)?;
                        }
                        _ => {
                            return Err(BagError::corrupt(
                                path,
                                format!("a record in the chunk at offset {at} runs past the chunk"),
                            ))
                        }
                    }
                }
            }
        }
        at = end;
    }
}

/// The streaming (file-order) reader with the record length limit.
fn linear_reader(file: File) -> mcap::io::MessageReader<BufReader<File>> {
    mcap::io::MessageReader::new_with_options(
        BufReader::with_capacity(1 << 20, file),
        LinearReaderOptions::default().with_record_length_limit(MAX_RECORD_BYTES),
    )
}

/// An opened MCAP file.
pub(crate) struct McapFile {
    path: PathBuf,
    /// The summary when the file has a chunk index, else `None` (streamed).
    index: Option<Arc<mcap::Summary>>,
    /// Channel id -> channel.
    channels: Arc<HashMap<u16, Channel>>,
    pub summary: FileSummary,
}

impl McapFile {
    pub fn open(path: &Path, names: &mut Interner) -> Result<Self, BagError> {
        let mut file = File::open(path).map_err(|e| BagError::io(path, e))?;
        let size = file.metadata().map_err(|e| BagError::io(path, e))?.len();
        let mut magic = [0u8; 8];
        if file.read_exact(&mut magic).is_err() || magic != mcap::MAGIC {
            return Err(BagError::corrupt(
                path,
                "not an MCAP file (bad start magic)",
            ));
        }
        let summary = read_summary(path, &mut file, size)?;
        let indexed = summary
            .as_ref()
            .is_some_and(|s| !s.chunk_indexes.is_empty());
        if let Some(s) = &summary {
            if let Some(ci) = s
                .chunk_indexes
                .iter()
                .find(|c| !SUPPORTED_CHUNK_COMPRESSION.contains(&c.compression.as_str()))
            {
                return Err(BagError::UnknownCompression {
                    file: path.into(),
                    compression: ci.compression.clone(),
                });
            }
        }
        if let Some(s) = &summary {
            // the indexed reader allocates a chunk's sizes as the index claims
            // them (26 TB aborted the process; found by fuzzing,
            // `fuzz/seeds/bag_mcap/crash-3eae4721...`)
            let limit = MAX_RECORD_BYTES as u64;
            if let Some(ci) = s.chunk_indexes.iter().find(|c| {
                c.uncompressed_size > limit || c.compressed_size > limit || c.chunk_length > limit
            }) {
                return Err(BagError::corrupt(
                    path,
                    format!(
                        "chunk at offset {} claims {} bytes ({} compressed; limit {limit})",
                        ci.chunk_start_offset, ci.uncompressed_size, ci.compressed_size
                    ),
                ));
            }
        }
        let has_stats = summary.as_ref().is_some_and(|s| s.stats.is_some());
        let mut channels = HashMap::new();
        let mut out = FileSummary::default();
        if let (true, Some(s)) = (indexed && has_stats, &summary) {
            for (id, ch) in &s.channels {
                channels.insert(*id, channel(ch, names));
            }
            if let Some(stats) = &s.stats {
                if stats.message_count > 0 {
                    // an inverted range made `duration_ns` overflow (found
                    // by fuzzing, `fuzz/seeds/bag_mcap/crash-1ea05f31...`)
                    if stats.message_start_time > stats.message_end_time {
                        return Err(BagError::corrupt(
                            path,
                            format!(
                                "statistics: first message at {} ns is after the last at {} ns",
                                stats.message_start_time, stats.message_end_time
                            ),
                        ));
                    }
                    out.time_range_ns = Some((stats.message_start_time, stats.message_end_time));
                }
                for (id, count) in &stats.channel_message_counts {
                    if let Some(ch) = channels.get(id) {
                        let n = out.counts.entry(ch.topic.clone()).or_insert(0);
                        *n = n.saturating_add(*count);
                    }
                }
            }
        } else {
            // No statistics or no index: one streaming pass for channels,
            // counts and time range.
            check_uncompressed_chunks(path, &mut file, size)?;
            file.seek(SeekFrom::Start(0))
                .map_err(|e| BagError::io(path, e))?;
            let reader = linear_reader(file);
            let mut seen: HashMap<u16, Channel> = HashMap::new();
            for msg in reader {
                let msg = msg.map_err(|e| BagError::mcap(path, e))?;
                let ch = seen
                    .entry(msg.channel.id)
                    .or_insert_with(|| channel(&msg.channel, names));
                *out.counts.entry(ch.topic.clone()).or_insert(0) += 1;
                let t = msg.log_time;
                out.time_range_ns = Some(
                    out.time_range_ns
                        .map_or((t, t), |(a, b)| (a.min(t), b.max(t))),
                );
            }
            if let Some(s) = &summary {
                for (id, ch) in &s.channels {
                    seen.entry(*id).or_insert_with(|| channel(ch, names));
                }
            }
            channels = seen;
        }
        for ch in channels.values() {
            out.channels
                .entry(ch.topic.clone())
                .or_insert_with(|| ch.clone());
        }
        Ok(Self {
            path: path.into(),
            index: if indexed { summary.map(Arc::new) } else { None },
            channels: Arc::new(channels),
            summary: out,
        })
    }

    pub fn messages(&self, filter: &MessageFilter) -> Result<McapIter, BagError> {
        let file = File::open(&self.path).map_err(|e| BagError::io(&self.path, e))?;
        let (start, end) = filter.bounds();
        let inner = match &self.index {
            Some(summary) => {
                let mut opts = IndexedReaderOptions::new().starting_at(start);
                if end < u64::MAX {
                    opts = opts.ending_before(end.max(start));
                }
                if let Some(topics) = &filter.topics {
                    opts = opts.include_topics(topics.iter().cloned());
                }
                let reader = IndexedReader::new_with_options(summary, opts)
                    .map_err(|e| BagError::mcap(&self.path, e))?;
                Inner::Indexed {
                    file,
                    reader,
                    buf: Vec::new(),
                }
            }
            None => Inner::Linear(linear_reader(file)),
        };
        Ok(McapIter {
            path: self.path.clone(),
            channels: self.channels.clone(),
            filter: filter.clone(),
            inner,
            done: false,
        })
    }
}

fn channel(ch: &mcap::Channel<'_>, names: &mut Interner) -> Channel {
    Channel {
        topic: names.get(&ch.topic),
        ros_type: names.get(ch.schema.as_ref().map_or("", |s| s.name.as_str())),
        serialization_format: ch.message_encoding.clone(),
    }
}

fn read_summary(
    path: &Path,
    file: &mut File,
    size: u64,
) -> Result<Option<mcap::Summary>, BagError> {
    let mut reader =
        SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(size));
    while let Some(event) = reader.next_event() {
        let event = event.map_err(|e| match e {
            mcap::McapError::BadMagic
            | mcap::McapError::BadFooter
            | mcap::McapError::UnexpectedEof => BagError::corrupt(
                path,
                format!(
                    "no MCAP footer ({e}): the file is truncated or was not closed \
                         (interrupted recording?); `mcap recover` can rebuild it"
                ),
            ),
            other => BagError::mcap(path, other),
        })?;
        match event {
            SummaryReadEvent::ReadRequest(n) => {
                let got = file
                    .read(reader.insert(n))
                    .map_err(|e| BagError::io(path, e))?;
                reader.notify_read(got);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to).map_err(|e| BagError::io(path, e))?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

enum Inner {
    Indexed {
        file: File,
        reader: IndexedReader,
        buf: Vec<u8>,
    },
    Linear(mcap::io::MessageReader<BufReader<File>>),
}

/// Messages of one MCAP file that pass the filter.
pub(crate) struct McapIter {
    path: PathBuf,
    channels: Arc<HashMap<u16, Channel>>,
    filter: MessageFilter,
    inner: Inner,
    done: bool,
}

impl McapIter {
    fn next_inner(&mut self) -> Result<Option<BagMessage>, BagError> {
        match &mut self.inner {
            Inner::Indexed { file, reader, buf } => loop {
                let Some(event) = reader.next_event() else {
                    return Ok(None);
                };
                match event.map_err(|e| BagError::mcap(&self.path, e))? {
                    IndexedReadEvent::ReadChunkRequest { offset, length } => {
                        if length > MAX_RECORD_BYTES {
                            return Err(BagError::corrupt(
                                &self.path,
                                format!("chunk at offset {offset} claims {length} bytes (limit {MAX_RECORD_BYTES})"),
                            ));
                        }
                        buf.resize(length, 0);
                        file.seek(SeekFrom::Start(offset))
                            .and_then(|_| file.read_exact(buf))
                            .map_err(|e| match e.kind() {
                                std::io::ErrorKind::UnexpectedEof => BagError::corrupt(
                                    &self.path,
                                    format!("chunk at offset {offset} ({length} bytes) runs past the end of the file"),
                                ),
                                _ => BagError::io(&self.path, e),
                            })?;
                        reader
                            .insert_chunk_record_data(offset, buf)
                            .map_err(|e| BagError::mcap(&self.path, e))?;
                    }
                    IndexedReadEvent::Message { header, data } => {
                        let Some(ch) = self.channels.get(&header.channel_id) else {
                            return Err(BagError::corrupt(
                                &self.path,
                                format!("message references unknown channel {}", header.channel_id),
                            ));
                        };
                        // The indexed reader ignores a topic set that matches no
                        // channel; filter here as well.
                        if !self.filter.wants_topic(&ch.topic) {
                            continue;
                        }
                        return Ok(Some(BagMessage {
                            topic: ch.topic.clone(),
                            ros_type: ch.ros_type.clone(),
                            log_time_ns: header.log_time,
                            data: data.to_vec(),
                        }));
                    }
                }
            },
            Inner::Linear(reader) => {
                let (start, end) = self.filter.bounds();
                for msg in reader.by_ref() {
                    let msg = msg.map_err(|e| BagError::mcap(&self.path, e))?;
                    let t = msg.log_time;
                    if t < start || t >= end || !self.filter.wants_topic(&msg.channel.topic) {
                        continue;
                    }
                    let Some(ch) = self.channels.get(&msg.channel.id) else {
                        return Err(BagError::corrupt(
                            &self.path,
                            format!("message references unknown channel {}", msg.channel.id),
                        ));
                    };
                    return Ok(Some(BagMessage {
                        topic: ch.topic.clone(),
                        ros_type: ch.ros_type.clone(),
                        log_time_ns: t,
                        data: msg.data.into_owned(),
                    }));
                }
                Ok(None)
            }
        }
    }
}

impl Iterator for McapIter {
    type Item = Result<BagMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let r = self.next_inner().transpose();
        if !matches!(r, Some(Ok(_))) {
            self.done = true;
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `bytes` as `name` in a fresh temporary directory (kept alive by the
    /// returned guard).
    fn file_of(name: &str, bytes: &[u8]) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        (dir, path)
    }

    /// The error of opening `bytes` as an MCAP file.
    fn open_err(name: &str, bytes: &[u8], why: &str) -> BagError {
        let (_dir, path) = file_of(name, bytes);
        McapFile::open(&path, &mut Interner::default())
            .err()
            .unwrap_or_else(|| panic!("{why}"))
    }

    /// A valid MCAP frame (start magic, a footer without summary, end
    /// magic) around one Header record whose length field claims about
    /// 8 EB: opening it is a corrupt-file error, not an abort.
    #[test]
    fn a_record_length_past_the_limit_is_corrupt_not_an_allocation() {
        let mut bytes = mcap::MAGIC.to_vec();
        bytes.push(0x01); // Header record
        bytes.extend_from_slice(&0x6f6f_6f6f_6f6f_6f6f_u64.to_le_bytes());
        bytes.extend_from_slice(&[0u8; 32]);
        bytes.push(0x02); // Footer: no summary section
        bytes.extend_from_slice(&20u64.to_le_bytes());
        bytes.extend_from_slice(&[0u8; 20]);
        bytes.extend_from_slice(mcap::MAGIC);
        let err = open_err(
            "huge_record.mcap",
            &bytes,
            "a record length of 8 EB must be refused",
        );
        assert!(matches!(err, BagError::Corrupt { .. }), "{err}");
    }

    /// The fuzzer's input whose chunk index claims a 26 TB chunk: refused
    /// when the file is opened, before any message is read.
    #[test]
    fn a_chunk_index_past_the_limit_is_corrupt_not_an_allocation() {
        let bytes = include_bytes!(
            "../../fuzz/seeds/bag_mcap/crash-3eae4721b1f4feac7aefd4564857cfb1826eb58e"
        );
        let err = open_err("huge_chunk.mcap", bytes, "a 26 TB chunk must be refused");
        assert!(
            matches!(&err, BagError::Corrupt { detail, .. } if detail.contains("limit")),
            "{err}"
        );
    }

    /// The fuzzer's input whose statistics put the first message after the
    /// last: refused when opened (it made `duration_ns` overflow).
    #[test]
    fn inverted_statistics_are_corrupt() {
        let bytes = include_bytes!(
            "../../fuzz/seeds/bag_mcap/crash-1ea05f31b9a8645014e896e04251b741fa4ad8c7"
        );
        let err = open_err(
            "inverted.mcap",
            bytes,
            "inverted statistics must be refused",
        );
        assert!(
            matches!(&err, BagError::Corrupt { detail, .. } if detail.contains("after the last")),
            "{err}"
        );
    }

    /// The fuzzer's input with a record running past its uncompressed
    /// chunk: refused when opened (the mcap crate's reader overflowed).
    #[test]
    fn a_record_past_its_uncompressed_chunk_is_corrupt() {
        let bytes = include_bytes!(
            "../../fuzz/seeds/bag_mcap/crash-86c16e89dd188072e8e5fea8ea77005ed59cdb36"
        );
        let err = open_err(
            "past_chunk.mcap",
            bytes,
            "a record past its chunk must be refused",
        );
        assert!(
            matches!(&err, BagError::Corrupt { detail, .. } if detail.contains("runs past the chunk")),
            "{err}"
        );
    }

    /// The full fuzz build's input whose chunk claims to run past the end
    /// of the file while one of its records runs past the chunk: the
    /// pre-check walks that chunk too (it used to stop at it, and the mcap
    /// crate's linear reader then subtracted with overflow).
    #[test]
    fn a_record_past_its_chunk_is_corrupt_when_the_chunk_runs_past_the_file() {
        let bytes = include_bytes!(
            "../../fuzz/seeds/bag_mcap/crash-10daac0e55644866b2f1399f7f281926541d2a89"
        );
        let err = open_err(
            "chunk_past_file.mcap",
            bytes,
            "a record past its chunk must be refused",
        );
        assert!(
            matches!(&err, BagError::Corrupt { detail, .. } if detail.contains("runs past the chunk")),
            "{err}"
        );
    }

    /// The fuzzer's input whose statistics claim message counts that
    /// overflow when summed: the counts saturate instead of panicking.
    #[test]
    fn message_counts_past_u64_saturate() {
        let bytes = include_bytes!(
            "../../fuzz/seeds/bag_mcap/crash-bc361bf77e98852184b44da298bafa6025238a76"
        );
        let (_dir, path) = file_of("counts.mcap", bytes);
        let bag = crate::bag::BagReader::open(&path).expect("the file opens");
        assert_eq!(bag.message_count(), u64::MAX);
    }
}
