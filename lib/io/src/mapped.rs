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

/// Most bytes of a file read through one mapping before it is replaced by a fresh one: a few of a
/// column's slices (docs/benchmarks.md, "allan": larger windows read little faster). The pages a
/// mapping has read stay in the process's resident memory until it is unmapped, so a long file
/// read through one mapping would hold all of it.
pub(crate) const MAP_WINDOW: u64 = 32 << 20;

/// A file's mapping for reading a column of it in order, replaced after every [`MAP_WINDOW`]
/// bytes read.
pub(crate) struct MapWindow {
    path: std::path::PathBuf,
    map: Mapped,
    /// bytes read through `map`
    read: u64,
    /// the bytes one mapping serves
    limit: u64,
}

impl MapWindow {
    /// Map `path`.
    pub(crate) fn open(path: &Path) -> Result<Self> {
        Self::with_limit(path, MAP_WINDOW)
    }

    /// Map `path`, renewing the mapping after `limit` bytes.
    fn with_limit(path: &Path, limit: u64) -> Result<Self> {
        Ok(MapWindow {
            path: path.to_path_buf(),
            map: Mapped::open(path)?,
            read: 0,
            limit,
        })
    }

    /// The mapping to read `bytes` more through: the current one, or a fresh one when those bytes
    /// would take it past the window (the old one is unmapped once its readers are done).
    pub(crate) fn next(&mut self, bytes: u64) -> Result<Mapped> {
        if self.read > 0 && self.read + bytes > self.limit {
            self.map = Mapped::open(&self.path)?;
            self.read = 0;
        }
        self.read += bytes;
        Ok(self.map.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::columns::{decode_slice, parquet_metadata, slice_bytes, slices};
    use crate::provenance::Provenance;
    use crate::{Column, Table};

    #[test]
    fn slices_read_through_renewed_mappings_are_the_file() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.parquet");
        // 600 000 rows: three row groups as written (262 144 rows each at most)
        let a: Vec<f64> = (0..600_000).map(|i| (i as f64 * 0.37).sin()).collect();
        let prov = Provenance::now("t", "0", vec![]);
        Table::new()
            .with("a", Column::F64(a.clone()))
            .write(&p, &prov)
            .unwrap();
        let meta = parquet_metadata(&p).unwrap();
        let sls = slices(&meta, usize::MAX);
        assert_eq!(sls.len(), 3);
        // a window that holds one group's chunk: every slice after the first gets a fresh mapping
        let one = slice_bytes(&meta, "a", sls[0]);
        assert!(one > 100_000, "a group's column chunk is counted: {one}");
        let mut w = MapWindow::with_limit(&p, one + 1).unwrap();
        let (mut got, mut maps) = (Vec::new(), Vec::<Mapped>::new());
        for sl in sls {
            let bytes = slice_bytes(&meta, "a", sl);
            let map = w.next(bytes).unwrap();
            let ca = decode_slice(&p, map.reader(), &meta, "a", sl).unwrap();
            got.extend(ca.into_no_null_iter());
            maps.push(map);
        }
        assert_eq!(got, a);
        assert!(!Arc::ptr_eq(&maps[0].0, &maps[1].0) && !Arc::ptr_eq(&maps[1].0, &maps[2].0));
        // a window of the whole file keeps the one mapping
        let mut w = MapWindow::with_limit(&p, 64 << 20).unwrap();
        let first = w.next(1).unwrap();
        assert!(Arc::ptr_eq(&first.0, &w.next(1 << 20).unwrap().0));
    }
}
