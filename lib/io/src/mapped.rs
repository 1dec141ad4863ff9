//! A Parquet file mapped into memory once for all the slices read from it. Handed a `File`,
//! polars maps the whole file for that one reader and unmaps it when the reader is done (in
//! 32 MiB pieces, on a thread of its own), so a column read slice by slice was mapped and
//! unmapped once per slice. Handed the mapped bytes (a cursor over them), it decodes them where
//! they lie; the bytes, and so every value read, are the same.

use crate::{IoError, Result};
use polars::polars_utils::mmap::MMapSemaphore;
use polars::prelude as pl;
use polars::prelude::SerReader;
use std::io::Cursor;
use std::path::Path;
use std::sync::Arc;

/// The file's bytes, mapped read-only; clones share the one mapping, unmapped with the last.
#[derive(Clone)]
pub(crate) struct Mapped(Arc<MMapSemaphore>);

impl AsRef<[u8]> for Mapped {
    fn as_ref(&self) -> &[u8] {
        self.0.as_ref().as_ref()
    }
}

impl Mapped {
    /// Map `path` (polars' own mapping, which also marks the file as read while mapped).
    pub(crate) fn open(path: &Path) -> Result<Self> {
        let file = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
        let map = MMapSemaphore::new_from_file(&file)
            .map_err(|e| IoError::content(path, format!("cannot map the file: {e}")))?;
        Ok(Mapped(Arc::new(map)))
    }

    /// A reader over the mapped bytes.
    pub(crate) fn reader(&self) -> pl::ParquetReader<Cursor<Mapped>> {
        pl::ParquetReader::new(Cursor::new(self.clone()))
    }
}

/// Most bytes of a file read through one mapping before it is replaced by a fresh one: the pages
/// a mapping has read stay in the process's resident memory until it is unmapped, so a long file
/// read through a single mapping would hold all of it.
pub(crate) const MAP_WINDOW: u64 = 32 << 20;

/// A file's mapping for reading it in order, replaced after every [`MAP_WINDOW`] bytes read.
pub(crate) struct MapWindow {
    path: std::path::PathBuf,
    map: Mapped,
    /// bytes read through `map`
    read: u64,
}

impl MapWindow {
    /// Map `path`.
    pub(crate) fn open(path: &Path) -> Result<Self> {
        Ok(MapWindow {
            path: path.to_path_buf(),
            map: Mapped::open(path)?,
            read: 0,
        })
    }

    /// The mapping to read `bytes` more through: the current one, or a fresh one when those bytes
    /// would take it past the window (the old one is unmapped once its readers are done).
    pub(crate) fn next(&mut self, bytes: u64) -> Result<Mapped> {
        if self.read > 0 && self.read + bytes > MAP_WINDOW {
            self.map = Mapped::open(&self.path)?;
            self.read = 0;
        }
        self.read += bytes;
        Ok(self.map.clone())
    }
}
