//! Complete-or-absent files: write under a temporary name beside the target, then rename
//! (a run's outputs together: [`crate::outputs`]).

use crate::{IoError, Result};
use std::fs;
use std::path::{Path, PathBuf};

fn temp_sibling(target: &Path, tag: &str) -> PathBuf {
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let parent = target
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    parent.join(format!(".{name}.{tag}-{}", std::process::id()))
}

/// Write a file atomically: `write(tmp_path)` fills a temporary sibling, which is then renamed onto
/// `target`. On error the temporary file is removed and `target` is left as it was.
pub fn write_atomic(target: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    if let Some(parent) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
        if !parent.is_dir() {
            // pipelines write into campaign sub-folders (milps/, eval/, …): create them
            fs::create_dir_all(parent).map_err(|e| IoError::os(parent, e))?;
        }
    }
    let tmp = temp_sibling(target, "tmp");
    let r = write(&tmp).and_then(|_| fs::rename(&tmp, target).map_err(|e| IoError::os(target, e)));
    if r.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_nothing() {
        let d = tempfile::tempdir().unwrap();
        let target = d.path().join("a.csv");
        let r = write_atomic(&target, |tmp| {
            fs::write(tmp, "half").unwrap();
            Err(IoError::content(tmp, "boom"))
        });
        assert!(r.is_err());
        assert_eq!(fs::read_dir(d.path()).unwrap().count(), 0);
        write_atomic(&target, |tmp| {
            fs::write(tmp, "x").map_err(|e| IoError::os(tmp, e))
        })
        .unwrap();
        assert_eq!(fs::read_to_string(&target).unwrap(), "x");
    }
}
