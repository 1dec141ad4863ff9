//! A Parquet file's row groups encoded here, then written by polars' `BatchedWriter`: the pages
//! polars makes, byte for byte, without its dictionary attempt on float columns. polars tries a
//! dictionary on every number column; for a float column it first estimates the distinct values
//! by hashing every value (4.5 % of `simulate`'s instructions and of a kept `fuse` run's,
//! docs/benchmarks.md), then fails to cast floats to a dictionary (polars-compute has no float
//! dictionary) and writes them plain. Here floats are plain at once; integer columns keep
//! polars' choice (its check on them is a min-max scan).

use crate::provenance::Provenance;
use crate::{IoError, Result};
use polars::prelude as pl;
use polars::prelude::{CompatLevel, PolarsError};
use polars_parquet::parquet::error::ParquetError;
use polars_parquet::write::{
    array_to_columns, get_dtype_encoding, Compressor, DynIter, DynStreamingIterator, Encoding,
    FallibleStreamingIterator, ParquetType, StatisticsOptions, Version, WriteOptions,
};
use std::fs::File;
use std::path::{Path, PathBuf};

/// The codec of every Parquet file written: Snappy, which every Parquet reader has, and which
/// writes and reads our float tables several times faster than zstd for about 15 % more bytes
/// (docs/benchmarks.md, "Parquet's codec").
pub(crate) const CODEC: pl::ParquetCompression = pl::ParquetCompression::Snappy;

/// A Parquet file being written a row group at a time.
pub(crate) struct ParquetFile {
    path: PathBuf,
    w: pl::BatchedWriter<File>,
    /// the columns in the schema's order
    columns: Vec<ColumnPages>,
    options: WriteOptions,
}

/// How one column's pages are made.
struct ColumnPages {
    /// its type in the file
    parquet: ParquetType,
    encodings: Vec<Encoding>,
}

impl ParquetFile {
    /// A file at `path` with the provenance and the schema of `first`, whose rows it writes.
    pub(crate) fn create(path: &Path, prov: &Provenance, first: &pl::DataFrame) -> Result<Self> {
        let bad = |e: PolarsError| parquet_error(path, e);
        let file = File::create(path).map_err(|e| IoError::os(path, e))?;
        let mut w = pl::ParquetWriter::new(file)
            .with_compression(CODEC)
            .with_key_value_metadata(Some(pl::KeyValueMetadata::from_static(prov.pairs())))
            .batched(first.schema())
            .map_err(bad)?;
        let types = w.parquet_schema().fields().to_vec();
        let columns = types
            .into_iter()
            .zip(first.schema().iter_values())
            .map(|(parquet, d)| ColumnPages {
                parquet,
                encodings: encodings(d),
            })
            .collect();
        let mut file = Self {
            path: path.to_path_buf(),
            w,
            columns,
            // ParquetWriter's own, with the codec above
            options: WriteOptions {
                statistics: StatisticsOptions::default(),
                compression: CODEC.into(),
                version: Version::V1,
                data_page_size: None,
            },
        };
        file.write(first)?;
        Ok(file)
    }

    /// The rows of `df` (its schema the first frame's), a row group per chunk.
    pub(crate) fn write(&mut self, df: &pl::DataFrame) -> Result<()> {
        let bad = |e: PolarsError| parquet_error(&self.path, e);
        for batch in df.iter_chunks(CompatLevel::newest(), false) {
            if batch.is_empty() {
                continue;
            }
            let mut pages = Vec::with_capacity(self.columns.len());
            for (array, c) in batch.columns().iter().zip(&self.columns) {
                let (t, enc) = (c.parquet.clone(), &c.encodings);
                let encoded = array_to_columns(array, t, self.options, enc).map_err(bad)?;
                pages.extend(encoded.into_iter().map(|p| Ok(compressed(p, self.options))));
            }
            self.w
                .write_row_groups(vec![DynIter::new(pages.into_iter())])
                .map_err(bad)?;
        }
        Ok(())
    }

    /// The footer: the file is complete.
    pub(crate) fn finish(self) -> Result<()> {
        self.w.finish().map_err(|e| parquet_error(&self.path, e))?;
        Ok(())
    }
}

/// A column's encodings: plain for floats, polars' choice for the rest.
fn encodings(dtype: &pl::DataType) -> Vec<Encoding> {
    match dtype {
        pl::DataType::Float64 | pl::DataType::Float32 => vec![Encoding::Plain],
        _ => get_dtype_encoding(&dtype.to_arrow(CompatLevel::newest())),
    }
}

/// A column's pages as they are compressed when the writer takes them (as polars does).
fn compressed(
    pages: DynIter<'static, std::result::Result<polars_parquet::write::Page, PolarsError>>,
    options: WriteOptions,
) -> DynStreamingIterator<'static, polars_parquet::write::CompressedPage, PolarsError> {
    let pages = pages.map(|r| r.map_err(|e| ParquetError::FeatureNotSupported(e.to_string())));
    DynStreamingIterator::new(
        Compressor::new_from_vec(pages, options.compression, vec![]).map_err(PolarsError::from),
    )
}

pub(crate) fn parquet_error(path: &Path, e: PolarsError) -> IoError {
    IoError::content(path, e.to_string())
}

#[cfg(test)]
mod tests {
    use crate::provenance::Provenance;
    use crate::table::{Column, Table};

    #[test]
    fn floats_are_plain_integers_keep_their_dictionary_and_both_read_back() {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("t.parquet");
        // three distinct values each: the integers get a dictionary, the floats stay plain as
        // polars' own attempt leaves them (it cannot make a float dictionary)
        let n = 300_000;
        let x: Vec<f64> = (0..n).map(|i| [0.5, -1.25, 3.0][i % 3]).collect();
        let k: Vec<i64> = (0..n).map(|i| [7, -2, 40][i % 3]).collect();
        let t = Table::new()
            .with("x", Column::F64(x.clone()))
            .with("k", Column::I64(k.clone()));
        t.write(&path, &Provenance::now("test", "0", vec![]))
            .unwrap();
        let meta =
            polars_parquet::read::read_metadata(&mut std::fs::File::open(&path).unwrap()).unwrap();
        // 300 000 rows: two row groups, each with the same encodings
        assert_eq!(meta.row_groups.len(), 2);
        for rg in &meta.row_groups {
            let [cx, ck] = rg.parquet_columns() else {
                panic!("two columns")
            };
            assert_eq!(cx.dictionary_page_offset(), None, "x plain");
            assert!(ck.dictionary_page_offset().is_some(), "k a dictionary");
        }
        let back = Table::read(&path).unwrap();
        assert_eq!(back.f64s("x").unwrap(), x);
        assert_eq!(back.i64s("k").unwrap(), k);
    }
}
