//! Time-ordered iteration over the files of a (split) bag: a k-way merge by
//! log time that opens a file only when its first message is due, so a bag
//! of many files keeps at most the overlapping ones open.

use super::mcap_file::McapIter;
use super::sqlite_file::SqliteIter;
use super::{BagError, BagMessage, MessageFilter, StorageFile};
use std::collections::VecDeque;

enum FileIter<'a> {
    Mcap(Box<McapIter>),
    Sqlite(SqliteIter<'a>),
}

impl Iterator for FileIter<'_> {
    type Item = Result<BagMessage, BagError>;
    fn next(&mut self) -> Option<Self::Item> {
        match self {
            Self::Mcap(it) => it.next(),
            Self::Sqlite(it) => it.next(),
        }
    }
}

struct Active<'a> {
    file_index: usize,
    iter: FileIter<'a>,
    head: BagMessage,
}

/// Iterator over a bag's messages in log-time order (see
/// [`super::BagReader::messages`]).
pub struct Messages<'a> {
    /// Files not opened yet: (first log time in the window, file index, file).
    pending: VecDeque<(u64, usize, &'a StorageFile)>,
    active: Vec<Active<'a>>,
    filter: MessageFilter,
    error: Option<BagError>,
    done: bool,
}

impl<'a> Messages<'a> {
    pub(crate) fn new(files: &'a [StorageFile], filter: MessageFilter) -> Self {
        let (start, end) = filter.bounds();
        let mut pending: Vec<_> = files
            .iter()
            .enumerate()
            .filter_map(|(i, f)| {
                let s = f.summary();
                let (first, last) = s.time_range_ns?;
                let wanted = s.channels.keys().any(|t| filter.wants_topic(t));
                (wanted && first < end && last >= start).then_some((first.max(start), i, f))
            })
            .collect();
        pending.sort_by_key(|&(t, i, _)| (t, i));
        Self {
            pending: pending.into(),
            active: Vec::new(),
            filter,
            error: None,
            done: false,
        }
    }

    pub(crate) fn failed(err: BagError) -> Self {
        Self {
            pending: VecDeque::new(),
            active: Vec::new(),
            filter: MessageFilter::all(),
            error: Some(err),
            done: false,
        }
    }

    fn open(&self, file: &'a StorageFile) -> Result<FileIter<'a>, BagError> {
        Ok(match file {
            StorageFile::Mcap(f) => FileIter::Mcap(Box::new(f.messages(&self.filter)?)),
            StorageFile::Sqlite(f) => FileIter::Sqlite(f.messages(&self.filter)?),
        })
    }

    /// Opens every pending file whose first message is due before the
    /// earliest message already waiting.
    fn activate(&mut self) -> Result<(), BagError> {
        loop {
            let min_head = self.active.iter().map(|a| a.head.log_time_ns).min();
            let Some(&(first, file_index, file)) = self.pending.front() else {
                return Ok(());
            };
            if min_head.is_some_and(|m| first > m) {
                return Ok(());
            }
            self.pending.pop_front();
            let mut iter = self.open(file)?;
            match iter.next() {
                Some(Ok(head)) => self.active.push(Active {
                    file_index,
                    iter,
                    head,
                }),
                Some(Err(e)) => return Err(e),
                None => {}
            }
        }
    }
}

impl Iterator for Messages<'_> {
    type Item = Result<BagMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        if let Some(e) = self.error.take() {
            self.done = true;
            return Some(Err(e));
        }
        if let Err(e) = self.activate() {
            self.done = true;
            return Some(Err(e));
        }
        let Some(k) = (0..self.active.len())
            .min_by_key(|&k| (self.active[k].head.log_time_ns, self.active[k].file_index))
        else {
            self.done = true;
            return None;
        };
        let next = self.active[k].iter.next();
        let msg = match next {
            Some(Ok(m)) => std::mem::replace(&mut self.active[k].head, m),
            None => self.active.swap_remove(k).head,
            Some(Err(e)) => {
                self.error = Some(e);
                self.active.swap_remove(k).head
            }
        };
        Some(Ok(msg))
    }
}
