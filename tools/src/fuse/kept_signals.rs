//! The processed signals one run keeps for a campaign's other runs. A run whose IMU columns (by
//! their bits), processing configuration and sampling interval are those of a kept file reads its
//! rows instead of processing the IMU again; they are the same to the bit. Kept under
//! `.signals/<build>-<fingerprint>.bin` ([`KeptFolder`]) when the IMU's columns fit in --memory
//! (a longer recording is processed in every run), written as the processing hands them over.
//!
//! The file: [`MAGIC`], the sample count, then each sample's 27 numbers in
//! [`Signals::f64_columns`]'s order and its level flag (0 or 1), all 64-bit little-endian words.
//! A file of another length is no cache.

use anyhow::Context;
use nlos_core::dr::{DrConfig, Signals};
use nlos_core::rng::Fnv1a;
use std::io::Read;
use std::path::{Path, PathBuf};

use super::kept::Source;
use super::kept_folder::{Keeping, KeptFolder};

/// The file's first eight bytes (its format's version).
const MAGIC: &[u8; 8] = b"nlossig1";
/// The header's bytes: the magic and the sample count.
const HEAD: usize = MAGIC.len() + 8;
/// Numbers per sample: the 27 columns and the level flag.
const WORDS: usize = 28;
/// Samples read back at a time.
const BLOCK: usize = 4096;

/// Where one processing's signals are kept.
pub struct Kept {
    folder: KeptFolder,
    path: PathBuf,
    /// the recording's samples
    n: usize,
}

impl Kept {
    /// The file for `source`'s columns processed with `cfg` at the interval `dt0`, under `dir`;
    /// `None` for columns read from the file again, or a binary that cannot be identified.
    pub fn of(dir: &Path, source: &Source, cfg: &DrConfig, dt0: f64) -> Option<Self> {
        let mut h = Fnv1a::new();
        let n = source.fingerprint(&mut h)?;
        h.f64s(&[dt0]);
        // the configuration by its Debug form (f64 print exactly)
        let _ = std::fmt::Write::write_fmt(&mut h, format_args!("{MAGIC:?}|{cfg:?}"));
        let folder = KeptFolder::of(dir, ".signals")?;
        let path = folder.file(h.0, "bin");
        Some(Self { folder, path, n })
    }

    /// Hand the kept signals to `each`, [`BLOCK`] samples at a time; `Ok(false)` (nothing
    /// handed over) when no whole file is kept. A file that fails part way is an error naming it.
    pub fn read(
        &self,
        mut each: impl FnMut(Signals) -> anyhow::Result<()>,
    ) -> anyhow::Result<bool> {
        let Some(mut f) = self.open() else {
            return Ok(false);
        };
        let mut buf = vec![0u8; BLOCK * WORDS * 8];
        let mut left = self.n;
        while left > 0 {
            let m = left.min(BLOCK);
            let bytes = &mut buf[..m * WORDS * 8];
            f.read_exact(bytes)
                .with_context(|| format!("the kept signals {}", self.path.display()))?;
            each(block(bytes, m))?;
            left -= m;
        }
        Ok(true)
    }

    /// The file when it is whole: its magic, count and length those of this recording.
    fn open(&self) -> Option<std::io::BufReader<std::fs::File>> {
        let f = std::fs::File::open(&self.path).ok()?;
        let whole = (HEAD + self.n * WORDS * 8) as u64;
        if f.metadata().ok()?.len() != whole {
            return None;
        }
        let mut r = std::io::BufReader::new(f);
        let mut head = [0u8; HEAD];
        r.read_exact(&mut head).ok()?;
        let (magic, count) = head.split_at(MAGIC.len());
        let count = u64::from_le_bytes(count.try_into().ok()?);
        (magic == MAGIC && count == self.n as u64).then_some(r)
    }

    /// Begin keeping the signals as they are processed (other builds' files removed).
    pub fn begin(&self) -> Option<Writer> {
        self.folder.forget_other_builds(&[".bin"]);
        let mut out = self.folder.begin(&self.path)?;
        let mut head = MAGIC.to_vec();
        head.extend((self.n as u64).to_le_bytes());
        out.write(&head).ok()?;
        Some(Writer {
            out,
            n: self.n,
            written: 0,
        })
    }
}

/// `m` samples' signals from their words.
fn block(bytes: &[u8], m: usize) -> Signals {
    let word = |k: usize, c: usize| {
        let at = (k * WORDS + c) * 8;
        f64::from_le_bytes(bytes[at..at + 8].try_into().expect("eight bytes"))
    };
    let mut s = Signals::default();
    for (c, col) in s.f64_columns_mut().into_iter().enumerate() {
        col.extend((0..m).map(|k| word(k, c)));
    }
    s.gravity.level = (0..m).map(|k| word(k, WORDS - 1) != 0.0).collect();
    s
}

/// The kept file as it is written; [`Writer::finish`] puts it in place once every sample is in.
pub struct Writer {
    out: Keeping,
    n: usize,
    written: usize,
}

impl Writer {
    /// Write the next samples' signals on; false (stop keeping) when they are not whole or the
    /// file cannot be written.
    pub fn push(&mut self, s: &Signals) -> bool {
        let m = s.dt.len();
        let cols = s.f64_columns();
        if cols.iter().any(|c| c.len() != m) || s.gravity.level.len() != m {
            return false;
        }
        let mut bytes = Vec::with_capacity(m * WORDS * 8);
        for k in 0..m {
            for c in &cols {
                bytes.extend(c[k].to_le_bytes());
            }
            let level = f64::from(u8::from(s.gravity.level[k]));
            bytes.extend(level.to_le_bytes());
        }
        self.written += m;
        self.out.write(&bytes).is_ok()
    }

    /// Put the file in place when it holds every sample (else nothing is kept).
    pub fn finish(self) {
        if self.written == self.n {
            self.out.commit();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `m` samples' signals, every number distinct, every fourth sample level.
    fn signals(from: usize, m: usize) -> Signals {
        let mut s = Signals::default();
        for (c, col) in s.f64_columns_mut().into_iter().enumerate() {
            col.extend((from..from + m).map(|k| k as f64 + c as f64 / 32.0));
        }
        s.gravity.level = (from..from + m).map(|k| k % 4 == 0).collect();
        s
    }

    fn kept(dir: &Path, n: usize) -> Kept {
        let folder = KeptFolder {
            dir: dir.join(".signals"),
            build: "b0".into(),
        };
        Kept {
            path: folder.file(7, "bin"),
            folder,
            n,
        }
    }

    fn read_back(k: &Kept) -> Option<Signals> {
        let mut all = Signals::default();
        k.read(|s| {
            all.append(s);
            Ok(())
        })
        .unwrap()
        .then_some(all)
    }

    #[test]
    fn kept_signals_read_back_to_the_bit_in_blocks() {
        let d = tempfile::tempdir().unwrap();
        let n = BLOCK + 123;
        let k = kept(d.path(), n);
        assert!(read_back(&k).is_none(), "nothing kept yet");
        let mut w = k.begin().unwrap();
        assert!(w.push(&signals(0, 1000)) && w.push(&signals(1000, n - 1000)));
        w.finish();
        let back = read_back(&k).unwrap();
        let want = signals(0, n);
        assert_eq!(back.f64_columns(), want.f64_columns());
        assert_eq!(back.gravity.level, want.gravity.level);
        // a file of another length, magic or count is no cache
        let bytes = std::fs::read(&k.path).unwrap();
        std::fs::write(&k.path, &bytes[..bytes.len() - 1]).unwrap();
        assert!(read_back(&k).is_none());
        let mut other = bytes.clone();
        other[0] ^= 1;
        std::fs::write(&k.path, &other).unwrap();
        assert!(read_back(&k).is_none());
        assert!(read_back(&kept(d.path(), n - 1)).is_none());
    }

    #[test]
    fn unwhole_signals_are_not_kept_and_other_builds_files_go() {
        let d = tempfile::tempdir().unwrap();
        let k = kept(d.path(), 10);
        std::fs::create_dir_all(&k.folder.dir).unwrap();
        let stale = k.folder.dir.join("b9-0000000000000007.bin");
        std::fs::write(&stale, "").unwrap();
        // fewer samples than the recording's: nothing in place, no temporary left
        let mut w = k.begin().unwrap();
        assert!(!stale.exists());
        assert!(w.push(&signals(0, 6)));
        w.finish();
        assert!(!k.path.exists());
        // a column shorter than the others stops the keeping
        let mut w = k.begin().unwrap();
        let mut s = signals(0, 10);
        s.acc_raw_var[1].pop();
        assert!(!w.push(&s));
        drop(w);
        let left: Vec<_> = std::fs::read_dir(&k.folder.dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| !n.starts_with('.'))
            .collect();
        assert!(left.is_empty(), "{left:?}");
    }
}
