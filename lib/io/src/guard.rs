//! Polars may panic on a corrupt Parquet file (an `unwrap` deep in its decoder); every call into
//! it goes through [`no_panic`], which turns such a panic into the file's one-line error and keeps
//! the panic's message off stderr.

use crate::{IoError, Result};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Once;

/// Calls into the decoder in progress (on any thread): while there are any, a panic is silent.
static DECODING: AtomicUsize = AtomicUsize::new(0);

fn install_hook() {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if DECODING.load(Ordering::SeqCst) == 0 {
                previous(info);
            }
        }));
    });
}

/// Run `f`, a read of `path` through polars; a panic inside it becomes an error naming the file.
pub fn no_panic<T>(path: &Path, f: impl FnOnce() -> Result<T>) -> Result<T> {
    install_hook();
    DECODING.fetch_add(1, Ordering::SeqCst);
    let r = catch_unwind(AssertUnwindSafe(f));
    DECODING.fetch_sub(1, Ordering::SeqCst);
    r.unwrap_or_else(|p| {
        let what = p
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "the decoder failed".into());
        let what: String = what
            .lines()
            .next()
            .unwrap_or("")
            .chars()
            .take(120)
            .collect();
        Err(IoError::content(
            path,
            format!("not a readable Parquet file (corrupt: {what})"),
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_becomes_the_files_error() {
        let e = no_panic::<()>(Path::new("x.parquet"), || panic!("OutOfSpec")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "x.parquet: not a readable Parquet file (corrupt: OutOfSpec)"
        );
        assert_eq!(no_panic(Path::new("x"), || Ok(3)).unwrap(), 3);
    }
}
