//! A folder of results one run keeps beside the track for a campaign's other runs
//! (`.start-search/`, `.signals/`, `.baro/`). Each file is named `<build>-<fingerprint>.<ext>`: the `fuse`
//! binary's identity (a rebuilt binary computes afresh, and removes what other builds kept) and
//! the fingerprint of everything the result depends on. The folder carries fuse's output marker,
//! so that `simulate --force` and the other tools replace it with the campaign instead of
//! refusing a user's files.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// One kind of kept result under a campaign's `fuse/` folder.
pub struct KeptFolder {
    /// the folder
    pub dir: PathBuf,
    /// the binary's identity (size and build time), the file names' first part
    pub build: String,
}

impl KeptFolder {
    /// The folder `name` under `parent`; `None` when the binary cannot be identified.
    pub fn of(parent: &Path, name: &str) -> Option<Self> {
        let exe = std::fs::metadata(std::env::current_exe().ok()?).ok()?;
        let built = exe
            .modified()
            .ok()?
            .duration_since(std::time::UNIX_EPOCH)
            .ok()?;
        let build = format!("{:x}", exe.len().rotate_left(32) ^ built.as_nanos() as u64);
        Some(Self {
            dir: parent.join(name),
            build,
        })
    }

    /// The file of the result with `fingerprint`.
    pub fn file(&self, fingerprint: u64, ext: &str) -> PathBuf {
        self.dir
            .join(format!("{}-{fingerprint:016x}.{ext}", self.build))
    }

    /// Make the folder, with fuse's output marker; false when it cannot be.
    pub fn prepare(&self) -> bool {
        std::fs::create_dir_all(&self.dir).is_ok()
            && nlos_io::outputs::mark_kept_folder(&self.dir, "fuse").is_ok()
    }

    /// Remove the files ending in one of `exts` that other builds of `fuse` kept (they would
    /// never be read again).
    pub fn forget_other_builds(&self, exts: &[&str]) {
        let Ok(entries) = std::fs::read_dir(&self.dir) else {
            return;
        };
        let mine = format!("{}-", self.build);
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let kept = exts.iter().any(|x| name.ends_with(x));
            if kept && !name.starts_with(&mine) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }

    /// Begin writing `path` (in this folder) through a temporary sibling that
    /// [`Keeping::commit`] renames onto it, so that a run beside this one reads all of it or
    /// nothing; `None` where the folder or the file cannot be written (nothing is kept).
    pub fn begin(&self, path: &Path) -> Option<Keeping> {
        if !self.prepare() {
            return None;
        }
        let tmp = path.with_extension(format!("tmp{}", std::process::id()));
        let file = std::fs::File::create(&tmp).ok()?;
        Some(Keeping {
            out: Some(BufWriter::new(file)),
            tmp,
            path: path.to_path_buf(),
        })
    }
}

/// A kept file being written; dropped without [`Keeping::commit`] it leaves nothing behind.
pub struct Keeping {
    out: Option<BufWriter<std::fs::File>>,
    tmp: PathBuf,
    path: PathBuf,
}

impl Keeping {
    /// Write `bytes` on.
    pub fn write(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        match &mut self.out {
            Some(w) => w.write_all(bytes),
            None => Err(std::io::Error::other("already committed")),
        }
    }

    /// Put the file in its place (nothing where it cannot be written whole).
    pub fn commit(mut self) {
        let flushed = self.out.take().map(|w| w.into_inner().map(drop));
        if matches!(flushed, Some(Ok(()))) && std::fs::rename(&self.tmp, &self.path).is_ok() {
            return;
        }
        let _ = std::fs::remove_file(&self.tmp);
    }
}

impl Drop for Keeping {
    fn drop(&mut self) {
        if self.out.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}
