//! sqlite3 storage (`rosbag2_storage_default_plugins`, `.db3`): tables
//! `topics(id, name, type, serialization_format, ...)` and
//! `messages(id, topic_id, timestamp, data)` in every rosbag2 version; newer
//! ones add `schema`, `metadata` and `message_definitions`, which the reader
//! does not need. Messages are read in pages ordered by `(timestamp, id)`
//! through the `timestamp_idx` index (keyset pagination), or by `id` (file
//! order) for a database without that index.

use super::{BagError, BagMessage, Channel, FileSummary, Interner, MessageFilter};
use rusqlite::{params_from_iter, Connection, OpenFlags};
use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Rows fetched per query.
const PAGE_ROWS: i64 = 32;

/// An opened `.db3` file.
pub(crate) struct SqliteFile {
    path: PathBuf,
    conn: Connection,
    /// topic id -> channel.
    topics: HashMap<i64, Channel>,
    time_indexed: bool,
    pub summary: FileSummary,
}

fn to_sql_time(ns: u64) -> i64 {
    i64::try_from(ns).unwrap_or(i64::MAX)
}

impl SqliteFile {
    pub fn open(path: &Path, names: &mut Interner) -> Result<Self, BagError> {
        let err = |e| BagError::sqlite(path, e);
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(err)?;
        let has_table = |name: &str| -> Result<bool, BagError> {
            conn.query_row(
                "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = ?1",
                [name],
                |r| r.get::<_, i64>(0),
            )
            .map(|n| n > 0)
            .map_err(err)
        };
        for table in ["topics", "messages"] {
            if !has_table(table)? {
                return Err(BagError::corrupt(
                    path,
                    format!("not a rosbag2 database: no `{table}` table"),
                ));
            }
        }
        let mut topics = HashMap::new();
        {
            let mut stmt = conn
                .prepare("SELECT id, name, type, serialization_format FROM topics")
                .map_err(err)?;
            let rows = stmt
                .query_map([], |r| {
                    Ok((
                        r.get::<_, i64>(0)?,
                        r.get::<_, String>(1)?,
                        r.get::<_, String>(2)?,
                        r.get::<_, String>(3)?,
                    ))
                })
                .map_err(err)?;
            for row in rows {
                let (id, name, ros_type, format) = row.map_err(err)?;
                topics.insert(
                    id,
                    Channel {
                        topic: names.get(&name),
                        ros_type: names.get(&ros_type),
                        serialization_format: format,
                    },
                );
            }
        }
        let time_indexed = has_timestamp_index(&conn).map_err(err)?;
        let mut summary = FileSummary::default();
        let range: (Option<i64>, Option<i64>) = conn
            .query_row(
                "SELECT min(timestamp), max(timestamp) FROM messages",
                [],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .map_err(err)?;
        if let (Some(a), Some(b)) = range {
            summary.time_range_ns = Some((a.max(0) as u64, b.max(0) as u64));
        }
        {
            let mut stmt = conn
                .prepare("SELECT topic_id, count(*) FROM messages GROUP BY topic_id")
                .map_err(err)?;
            let rows = stmt
                .query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, i64>(1)?)))
                .map_err(err)?;
            for row in rows {
                let (id, n) = row.map_err(err)?;
                let Some(ch) = topics.get(&id) else {
                    return Err(BagError::corrupt(
                        path,
                        format!("{n} messages reference unknown topic id {id}"),
                    ));
                };
                *summary.counts.entry(ch.topic.clone()).or_insert(0) += n.max(0) as u64;
            }
        }
        for ch in topics.values() {
            summary
                .channels
                .entry(ch.topic.clone())
                .or_insert_with(|| ch.clone());
        }
        Ok(Self {
            path: path.into(),
            conn,
            topics,
            time_indexed,
            summary,
        })
    }

    pub fn messages(&self, filter: &MessageFilter) -> Result<SqliteIter<'_>, BagError> {
        let (start, end) = filter.bounds();
        let topic_ids: Option<Vec<i64>> = filter.topics.as_ref().map(|_| {
            let mut ids: Vec<i64> = self
                .topics
                .iter()
                .filter(|(_, ch)| filter.wants_topic(&ch.topic))
                .map(|(id, _)| *id)
                .collect();
            ids.sort_unstable();
            ids
        });
        let topic_clause = match &topic_ids {
            None => String::new(),
            Some(ids) => {
                let list: Vec<String> = ids.iter().map(i64::to_string).collect();
                format!(" AND topic_id IN ({})", list.join(","))
            }
        };
        let sql = if self.time_indexed {
            format!(
                "SELECT id, topic_id, timestamp, data FROM messages \
                 WHERE timestamp >= ?1 AND timestamp < ?2 AND (timestamp > ?3 OR (timestamp = ?3 AND id > ?4)){topic_clause} \
                 ORDER BY timestamp, id LIMIT ?5"
            )
        } else {
            format!(
                "SELECT id, topic_id, timestamp, data FROM messages \
                 WHERE timestamp >= ?1 AND timestamp < ?2 AND ?3 = ?3 AND id > ?4{topic_clause} \
                 ORDER BY id LIMIT ?5"
            )
        };
        let empty = topic_ids.as_ref().is_some_and(Vec::is_empty) || start >= end;
        Ok(SqliteIter {
            file: self,
            sql,
            start: to_sql_time(start),
            end: to_sql_time(end),
            last: (i64::MIN, i64::MIN),
            time_indexed: self.time_indexed,
            page: VecDeque::new(),
            exhausted: empty,
            done: false,
        })
    }
}

/// Whether `messages` has an index whose first column is `timestamp`.
fn has_timestamp_index(conn: &Connection) -> rusqlite::Result<bool> {
    let mut stmt = conn.prepare("SELECT name FROM pragma_index_list('messages')")?;
    let names: Vec<String> = stmt
        .query_map([], |r| r.get(0))?
        .collect::<Result<_, _>>()?;
    for name in names {
        let first: Option<String> = conn
            .query_row(
                "SELECT name FROM pragma_index_info(?1) WHERE seqno = 0",
                [&name],
                |r| r.get(0),
            )
            .ok();
        if first.as_deref() == Some("timestamp") {
            return Ok(true);
        }
    }
    Ok(false)
}

/// Messages of one `.db3` file that pass the filter, fetched page by page.
pub(crate) struct SqliteIter<'a> {
    file: &'a SqliteFile,
    sql: String,
    start: i64,
    end: i64,
    /// `(timestamp, id)` of the last row fetched.
    last: (i64, i64),
    time_indexed: bool,
    page: VecDeque<BagMessage>,
    exhausted: bool,
    done: bool,
}

impl SqliteIter<'_> {
    fn fetch(&mut self) -> Result<(), BagError> {
        let f = self.file;
        let err = |e| BagError::sqlite(&f.path, e);
        let mut stmt = f.conn.prepare_cached(&self.sql).map_err(err)?;
        // The lower bound moves with the last row, so every page is an index
        // range search starting where the previous page ended.
        let lower = if self.time_indexed {
            self.start.max(self.last.0)
        } else {
            self.start
        };
        let params = [lower, self.end, self.last.0, self.last.1, PAGE_ROWS];
        let mut rows = stmt.query(params_from_iter(params)).map_err(err)?;
        let mut n = 0;
        while let Some(row) = rows.next().map_err(err)? {
            n += 1;
            let id: i64 = row.get(0).map_err(err)?;
            let topic_id: i64 = row.get(1).map_err(err)?;
            let t: i64 = row.get(2).map_err(err)?;
            let data: Vec<u8> = row.get(3).map_err(err)?;
            self.last = (t, id);
            let Some(ch) = f.topics.get(&topic_id) else {
                return Err(BagError::corrupt(
                    &f.path,
                    format!("message {id} references unknown topic id {topic_id}"),
                ));
            };
            self.page.push_back(BagMessage {
                topic: Arc::clone(&ch.topic),
                ros_type: Arc::clone(&ch.ros_type),
                log_time_ns: t.max(0) as u64,
                data,
            });
        }
        if n < PAGE_ROWS {
            self.exhausted = true;
        }
        Ok(())
    }
}

impl Iterator for SqliteIter<'_> {
    type Item = Result<BagMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        if self.page.is_empty() && !self.exhausted {
            if let Err(e) = self.fetch() {
                self.done = true;
                return Some(Err(e));
            }
        }
        let m = self.page.pop_front();
        if m.is_none() {
            self.done = true;
        }
        m.map(Ok)
    }
}
