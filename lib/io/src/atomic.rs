//! Complete-or-absent outputs: write under a temporary name beside the target, then rename.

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

/// An output folder assembled aside and moved into place by [`OutputDir::commit`]; dropped without
/// commit, it leaves nothing behind.
#[derive(Debug)]
pub struct OutputDir {
    target: PathBuf,
    tmp: PathBuf,
    committed: bool,
}

impl OutputDir {
    /// Start assembling `target`. Fails if `target` exists and `replace` is false.
    pub fn create(target: &Path, replace: bool) -> Result<Self> {
        if target.exists() && !replace {
            return Err(IoError::content(
                target,
                "output folder exists (pass --force to replace it)",
            ));
        }
        let parent = target
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        fs::create_dir_all(parent).map_err(|e| IoError::os(parent, e))?;
        let tmp = temp_sibling(target, "partial");
        if tmp.exists() {
            fs::remove_dir_all(&tmp).map_err(|e| IoError::os(&tmp, e))?;
        }
        fs::create_dir_all(&tmp).map_err(|e| IoError::os(&tmp, e))?;
        Ok(Self {
            target: target.to_path_buf(),
            tmp,
            committed: false,
        })
    }

    /// Path of a file inside the folder being assembled (sub-folders are created).
    pub fn path(&self, rel: &str) -> Result<PathBuf> {
        let p = self.tmp.join(rel);
        if let Some(d) = p.parent() {
            fs::create_dir_all(d).map_err(|e| IoError::os(d, e))?;
        }
        Ok(p)
    }

    /// The final location of a file inside the folder (for messages and provenance).
    pub fn final_path(&self, rel: &str) -> PathBuf {
        self.target.join(rel)
    }

    /// Move the folder into place (replacing an existing one).
    pub fn commit(mut self) -> Result<PathBuf> {
        if self.target.exists() {
            fs::remove_dir_all(&self.target).map_err(|e| IoError::os(&self.target, e))?;
        }
        fs::rename(&self.tmp, &self.target).map_err(|e| IoError::os(&self.target, e))?;
        self.committed = true;
        Ok(self.target.clone())
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_nothing_and_dropped_dir_vanishes() {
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

        let out = d.path().join("camp");
        {
            let o = OutputDir::create(&out, false).unwrap();
            fs::write(o.path("raw/x.csv").unwrap(), "1").unwrap();
        }
        assert!(!out.exists());
        assert_eq!(fs::read_dir(d.path()).unwrap().count(), 1);
        let o = OutputDir::create(&out, false).unwrap();
        fs::write(o.path("raw/x.csv").unwrap(), "1").unwrap();
        o.commit().unwrap();
        assert!(out.join("raw/x.csv").exists());
        assert!(OutputDir::create(&out, false).is_err());
    }
}
