//! # nlos-io: files in, files out
//!
//! The only crate of the toolkit that touches files. Tools exchange tables as Parquet or CSV (the
//! extension decides, CONTRACT.md) and read their parameters from TOML.
//!
//! - [`table`]: an in-memory [`table::Table`] of typed columns, read from and written to `.parquet`
//!   (through polars) or `.csv` (through the `csv` crate). Typed accessors check every cell and name
//!   the file, row and column of the first bad one (empty cell, NaN, text in a number column).
//! - [`atomic`]: outputs are complete or absent: files are written under a temporary name in the
//!   same folder and renamed; output folders are built aside and moved into place.
//! - [`outputs`]: a run's outputs as one transaction: checked against the inputs and the
//!   campaign folder before anything is computed, staged, and moved into place together; an
//!   existing output is replaced only if the same tool wrote it (a marker).
//! - [`provenance`]: the key-value metadata every Parquet output carries (tool, version, creation
//!   time, inputs). `SOURCE_DATE_EPOCH` fixes the creation time for byte-reproducible outputs.
//! - [`spill`]: a store of fixed-size records kept in memory up to a bound and in an unnamed
//!   temporary file beyond it (the smoother's nodes of a long run).
//! - [`config`]: TOML loading with one-line errors that name the file, the line and the key; the
//!   campaign configuration with its test field resolved.
//!
//! **Architecture invariant:** polars stays inside this crate; no other crate of the workspace names
//! it, so the math core builds and tests without it.
#![deny(missing_docs)]

pub mod atomic;
pub mod columns;
pub mod config;
pub mod guard;
mod mapped;
pub mod outputs;
mod parquet_pages;
pub mod parts;
pub mod provenance;
pub mod row_groups;
pub mod spill;
pub mod table;

pub use table::{Column, Table};

/// An I/O error that names the file (and where known the row and column).
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    /// The file could not be opened, read or written.
    #[error("{path}: {cause}")]
    Os {
        /// the file
        path: String,
        /// the cause (in the message, not as the error's source: a message chain (`{:#}`)
        /// would print it twice)
        cause: std::io::Error,
    },
    /// The file's content is wrong.
    #[error("{path}: {message}")]
    Content {
        /// the file
        path: String,
        /// what is wrong, with row and column where known
        message: String,
    },
}

impl IoError {
    /// A content error.
    pub fn content(path: impl AsRef<std::path::Path>, message: impl Into<String>) -> Self {
        IoError::Content {
            path: path.as_ref().display().to_string(),
            message: message.into(),
        }
    }
    /// An OS error.
    pub fn os(path: impl AsRef<std::path::Path>, source: std::io::Error) -> Self {
        IoError::Os {
            path: path.as_ref().display().to_string(),
            cause: source,
        }
    }
}

/// Result alias.
pub type Result<T> = std::result::Result<T, IoError>;
