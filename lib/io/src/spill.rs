//! A [`Store`] that keeps its newest entries in memory and moves the older ones, a chunk at a
//! time, to an unnamed temporary file (the system removes it when it is closed, also after a
//! crash): a ten-hour `fuse --smooth` keeps its 700 000 smoother nodes (1.8 GB) on disk instead
//! of in memory. Entries read back bit for bit ([`Record`]), so the results do not depend on
//! where they were kept.
//!
//! A file that cannot be made or written is no spill: the entries stay in memory and
//! [`Spill::warning`] says why. A spilled chunk that cannot be read back ends `pop` early and
//! [`Spill::error`] says why: the caller must not use what it got.
//!
//! A reader that only goes forwards says which entries it will not read again
//! ([`Spill::forget_before`]): they leave memory without being written, and the file is written
//! over from its start once it holds none that are still wanted.

use nlos_core::store::{Record, Store};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Records moved to or from the file at a time (the buffer the bytes pass through).
const BATCH: usize = 1024;

/// Entries in memory up to a bound, the older ones in a temporary file.
pub struct Spill<T: Record> {
    /// where the temporary file is made
    dir: PathBuf,
    /// the newest entries
    mem: Vec<T>,
    /// the index of the first entry in memory; the file holds entries `file_base..front`
    front: usize,
    /// the entry at the file's start (the ones before it were let go)
    file_base: usize,
    /// the entries before this one are not read again
    gone: usize,
    file: Option<File>,
    /// entries moved to (or read back from) the file at a time
    chunk: usize,
    /// the most entries the file held at once
    most_spilled: usize,
    /// why the entries stay in memory
    warning: Option<String>,
    /// why entries were lost
    error: Option<String>,
}

impl<T: Record> Spill<T> {
    /// A store that holds about `mem_bytes` of entries in memory (at least two) and makes its
    /// file in `dir` when it needs one.
    pub fn new(dir: &Path, mem_bytes: usize) -> Self {
        // an entry in memory is the value, which may be larger than its record on disk
        let chunk = (mem_bytes / 2 / std::mem::size_of::<T>().max(1)).max(1);
        Self {
            dir: dir.to_path_buf(),
            mem: Vec::new(),
            front: 0,
            file_base: 0,
            gone: 0,
            file: None,
            chunk,
            most_spilled: 0,
            warning: None,
            error: None,
        }
    }

    fn record_bytes() -> usize {
        T::LEN * 8
    }

    /// Why the entries were kept in memory after all (the file could not be made or written).
    pub fn warning(&self) -> Option<&str> {
        self.warning.as_deref()
    }

    /// Why entries could not be read back (what `pop` gave is then incomplete).
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// How many entries are in the file now.
    pub fn spilled(&self) -> usize {
        self.front - self.file_base
    }

    /// The entries before `n` will not be read again (nor popped, nor truncated into): those
    /// in memory go without being written once they are half of it, and the file starts
    /// again from its beginning when it holds none of the others.
    pub fn forget_before(&mut self, n: usize) {
        self.gone = self.gone.max(n.min(self.len()));
        let unwanted = self.gone.saturating_sub(self.front);
        if unwanted >= BATCH.min(self.chunk) && 2 * unwanted >= self.mem.len() {
            self.mem.drain(..unwanted);
            self.front += unwanted;
            self.file_base = self.front;
        }
    }

    /// The most entries the file held at once.
    pub fn most_spilled(&self) -> usize {
        self.most_spilled
    }

    /// Move the oldest chunk of the entries in memory to the file.
    fn spill(&mut self) -> std::io::Result<()> {
        let file = match &mut self.file {
            Some(f) => f,
            None => self.file.insert(tempfile::tempfile_in(&self.dir)?),
        };
        // the entries let go are not written; the file holds only those when they reach it
        let skip = self.gone.saturating_sub(self.front).min(self.chunk);
        if skip > 0 {
            self.file_base = self.front + skip;
        }
        file.seek(SeekFrom::Start(
            ((self.front + skip - self.file_base) * Self::record_bytes()) as u64,
        ))?;
        // a batch of records at a time: the chunk is never copied whole
        let mut nums = vec![0.0; T::LEN];
        let mut bytes = Vec::with_capacity(BATCH * Self::record_bytes());
        for batch in self.mem[skip..self.chunk].chunks(BATCH) {
            bytes.clear();
            for x in batch {
                x.write(&mut nums);
                bytes.extend(nums.iter().flat_map(|v| v.to_le_bytes()));
            }
            file.write_all(&bytes)?;
        }
        self.mem.drain(..self.chunk);
        self.front += self.chunk;
        self.most_spilled = self.most_spilled.max(self.spilled());
        Ok(())
    }

    /// Entries `r`, in order, without taking them out (a track written forwards).
    pub fn read_range(&mut self, r: std::ops::Range<usize>) -> Result<Vec<T>, String>
    where
        T: Clone,
    {
        let mut out = Vec::new();
        self.read_range_into(r, &mut out)?;
        Ok(out)
    }

    /// [`Spill::read_range`] into `out` (emptied first): a reader that keeps its buffer reuses
    /// its memory.
    pub fn read_range_into(
        &mut self,
        r: std::ops::Range<usize>,
        out: &mut Vec<T>,
    ) -> Result<(), String>
    where
        T: Clone,
    {
        out.clear();
        // (the file's first entry is never past `gone`: it moves only to entries let go)
        if r.start < self.gone && !r.is_empty() {
            return Err(format!(
                "entry {} was let go (entries before {} are not kept)",
                r.start, self.gone
            ));
        }
        let disk_end = r.end.min(self.front);
        if r.start < disk_end {
            self.read_file(r.start..disk_end, out)
                .map_err(|e| self.read_error(e))?;
        }
        if r.end > self.front {
            let from = r.start.max(self.front) - self.front;
            out.extend_from_slice(&self.mem[from..r.end - self.front]);
        }
        Ok(())
    }

    /// Entries `r` where they lie, when all of them are in memory (none let go).
    pub fn in_memory(&self, r: std::ops::Range<usize>) -> Option<&[T]> {
        let ok = r.start >= self.front.max(self.gone) && r.start <= r.end && r.end <= self.len();
        ok.then(|| &self.mem[r.start - self.front..r.end - self.front])
    }

    fn read_error(&self, e: std::io::Error) -> String {
        format!(
            "cannot read back the temporary file in {}: {e}",
            self.dir.display()
        )
    }

    /// The file's records `r`, appended to `out`.
    fn read_file(&mut self, r: std::ops::Range<usize>, out: &mut Vec<T>) -> std::io::Result<()> {
        let file = self.file.as_mut().ok_or(std::io::ErrorKind::NotFound)?;
        let offset = (r.start - self.file_base) * Self::record_bytes();
        file.seek(SeekFrom::Start(offset as u64))?;
        out.reserve(r.len());
        let mut nums = vec![0.0; T::LEN];
        let mut bytes = vec![0u8; BATCH.min(r.len()) * Self::record_bytes()];
        let mut left = r.len();
        while left > 0 {
            let n = BATCH.min(left);
            let buf = &mut bytes[..n * Self::record_bytes()];
            file.read_exact(buf)?;
            for rec in buf.chunks_exact(Self::record_bytes()) {
                for (v, b) in nums.iter_mut().zip(rec.chunks_exact(8)) {
                    *v = f64::from_le_bytes(b.try_into().expect("8 bytes"));
                }
                out.push(T::read(&nums));
            }
            left -= n;
        }
        Ok(())
    }

    /// Read the file's last chunk back into memory (which is empty), into the memory's pages
    /// (a fresh buffer per chunk would touch fresh pages at every load).
    fn load(&mut self) -> std::io::Result<()> {
        let from = self.front - self.chunk.min(self.spilled());
        let mut mem = std::mem::take(&mut self.mem);
        mem.clear();
        self.read_file(from..self.front, &mut mem)?;
        self.mem = mem;
        self.front = from;
        Ok(())
    }
}

impl<T: Record> Store<T> for Spill<T> {
    fn push(&mut self, x: T) {
        if self.mem.len() == self.mem.capacity() {
            // the bound at once (pages are taken as they are written), not a doubling past it
            let bound = 2 * self.chunk;
            let more = match self.mem.len() < bound {
                true => bound - self.mem.len(),
                false => self.mem.len(),
            };
            self.mem.reserve_exact(more);
        }
        self.mem.push(x);
        if self.warning.is_none() && self.mem.len() >= 2 * self.chunk {
            if let Err(e) = self.spill() {
                self.warning = Some(format!(
                    "cannot write a temporary file in {}: {e}; kept in memory",
                    self.dir.display()
                ));
            }
        }
    }

    fn len(&self) -> usize {
        self.front + self.mem.len()
    }

    fn truncate(&mut self, n: usize) {
        assert!(n >= self.gone, "Spill::truncate into entries let go");
        if n >= self.front {
            self.mem.truncate(n - self.front);
        } else {
            // the file's records past `n` are written over by the next spill
            self.front = n;
            self.mem.clear();
        }
    }

    fn pop(&mut self) -> Option<T> {
        if self.mem.is_empty() && self.spilled() > 0 && self.error.is_none() {
            if let Err(e) = self.load() {
                self.error = Some(self.read_error(e));
            }
        }
        self.mem.pop()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A record of three numbers.
    #[derive(Debug, Clone, Copy, PartialEq)]
    struct R([f64; 3]);

    impl Record for R {
        const LEN: usize = 3;
        fn write(&self, out: &mut [f64]) {
            out.copy_from_slice(&self.0);
        }
        fn read(v: &[f64]) -> Self {
            R([v[0], v[1], v[2]])
        }
    }

    fn r(i: usize) -> R {
        R([i as f64, (i as f64).sqrt(), -1.0 / (i as f64 + 0.5)])
    }

    /// Push `xs`, checking after each that memory holds room for at most `cap` entries.
    fn push_within<T: Record>(s: &mut Spill<T>, xs: impl Iterator<Item = T>, cap: usize) {
        for (i, x) in xs.enumerate() {
            Store::push(s, x);
            assert!(
                s.mem.capacity() <= cap,
                "capacity {} at {i}",
                s.mem.capacity()
            );
        }
    }

    #[test]
    fn the_memory_never_holds_more_than_its_bound() {
        let d = tempfile::tempdir().unwrap();
        // chunks of 3 records: at most 6 in memory, a bound no doubling meets
        let mut s: Spill<R> = Spill::new(d.path(), 6 * 24);
        push_within(&mut s, (0..100).map(r), 6);
        assert_eq!(s.spilled() + s.mem.len(), 100);
        let back: Vec<R> = std::iter::from_fn(|| Store::pop(&mut s)).collect();
        assert_eq!(back.len(), 100);
        assert!(back.iter().rev().enumerate().all(|(i, x)| *x == r(i)));
    }

    /// A value larger in memory than on disk: three numbers and what follows from them.
    #[derive(Debug, Clone, Copy, PartialEq)]
    struct Wide([f64; 3], [f64; 3]);

    impl Record for Wide {
        const LEN: usize = 3;
        fn write(&self, out: &mut [f64]) {
            out.copy_from_slice(&self.0);
        }
        fn read(v: &[f64]) -> Self {
            Wide([v[0], v[1], v[2]], [-v[0], -v[1], -v[2]])
        }
    }

    #[test]
    fn the_memory_bound_counts_the_values_not_their_records() {
        let d = tempfile::tempdir().unwrap();
        // six values of 48 bytes (their records are 24): chunks of 3, at most 6 in memory
        let mut s: Spill<Wide> = Spill::new(d.path(), 6 * 48);
        let wide = |i| {
            let v = r(i).0;
            Wide(v, v.map(|x| -x))
        };
        push_within(&mut s, (0..50).map(wide), 6);
        assert_eq!(s.spilled() + s.mem.len(), 50);
        let back: Vec<Wide> = std::iter::from_fn(|| Store::pop(&mut s)).collect();
        assert!(back.iter().rev().enumerate().all(|(i, x)| x.0 == r(i).0));
    }

    #[test]
    fn a_spilled_store_pushes_truncates_and_pops_as_a_vec() {
        let d = tempfile::tempdir().unwrap();
        // 4 records in memory at most: chunks of 2
        let mut s: Spill<R> = Spill::new(d.path(), 4 * 24);
        let mut v: Vec<R> = Vec::new();
        let steps: [(usize, usize); 5] = [(0, 37), (30, 45), (3, 20), (20, 21), (21, 60)];
        let mut next = 0;
        for (keep, upto) in steps {
            Store::truncate(&mut s, keep);
            v.truncate(keep);
            while Store::len(&s) < upto {
                Store::push(&mut s, r(next));
                v.push(r(next));
                next += 1;
            }
            assert_eq!(Store::len(&s), v.len());
        }
        assert!(s.spilled() > 0, "the test must reach the file");
        assert!(s.most_spilled() >= s.spilled());
        // read forwards across the file's end and memory, without taking anything out
        let n = v.len();
        for r in [0..n, 0..1, 5..17, n - 3..n, 7..7] {
            assert_eq!(s.read_range(r.clone()).unwrap(), v[r.clone()], "{r:?}");
        }
        assert_eq!(Store::len(&s), n);
        let mut got = Vec::new();
        while let Some(x) = Store::pop(&mut s) {
            got.push(x);
        }
        v.reverse();
        assert_eq!(got, v);
        assert!(s.error().is_none() && s.warning().is_none());
        // nothing is left in the folder: the file had no name
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0);
    }

    #[test]
    fn entries_let_go_are_not_written_and_the_file_starts_again() {
        let d = tempfile::tempdir().unwrap();
        // chunks of 1024 records (BATCH), 2048 in memory at most
        let mut s: Spill<R> = Spill::new(d.path(), 2048 * 24 * 2);
        let (n, lag) = (40_000, 3_000);
        let mut most_wanted = 0;
        for i in 0..n {
            Store::push(&mut s, r(i));
            if i % 500 == 0 && i >= lag {
                // a reader `lag` entries behind the writer reads its next stretch, then lets
                // the entries before it go
                let from = i - lag;
                assert_eq!(
                    s.read_range(from..from + 700).unwrap(),
                    (from..from + 700).map(r).collect::<Vec<_>>()
                );
                s.forget_before(from);
                most_wanted = most_wanted.max(Store::len(&s) - from);
            }
        }
        assert_eq!(Store::len(&s), n);
        // the file held the entries still wanted and at most a chunk before them, never all
        assert!(s.most_spilled() > 0, "the test must reach the file");
        assert!(
            s.most_spilled() <= most_wanted + 2048,
            "{} spilled at most",
            s.most_spilled()
        );
        let tail = n - lag - 500..n;
        assert_eq!(
            s.read_range(tail.clone()).unwrap(),
            tail.map(r).collect::<Vec<_>>()
        );
        let e = s.read_range(10..20).unwrap_err();
        assert!(e.contains("let go"), "{e}");
    }

    #[test]
    fn in_memory_entries_let_go_leave_without_a_file() {
        let d = tempfile::tempdir().unwrap();
        let mut s: Spill<R> = Spill::new(d.path(), 1 << 20);
        for i in 0..100_000 {
            Store::push(&mut s, r(i));
            if i % 4096 == 0 {
                s.forget_before(i);
            }
        }
        // never more than two forgetting intervals in memory, nothing in a file
        assert!(s.mem.len() <= 2 * 4096, "{}", s.mem.len());
        assert_eq!(s.most_spilled(), 0);
        assert_eq!(
            s.read_range(98_304..100_000).unwrap(),
            (98_304..100_000).map(r).collect::<Vec<_>>()
        );
    }

    #[test]
    fn entries_are_lent_in_place_only_where_all_of_them_are_in_memory() {
        let d = tempfile::tempdir().unwrap();
        // chunks of 3 records: the first ones go to the file
        let mut s: Spill<R> = Spill::new(d.path(), 6 * 24);
        (0..20).for_each(|i| Store::push(&mut s, r(i)));
        let front = s.len() - s.mem.len();
        assert!(front > 0);
        let held: Vec<R> = s.in_memory(front..20).unwrap().to_vec();
        assert_eq!(held, (front..20).map(r).collect::<Vec<_>>());
        assert_eq!(s.in_memory(20..20).map(|x| x.len()), Some(0));
        // one entry in the file, past the end, or let go: not lent
        assert!(s.in_memory(front - 1..20).is_none());
        assert!(s.in_memory(front..21).is_none());
        let mut t: Spill<R> = Spill::new(d.path(), 1 << 20);
        (0..10).for_each(|i| Store::push(&mut t, r(i)));
        t.forget_before(5);
        assert!(t.in_memory(4..10).is_none());
        assert_eq!(
            t.in_memory(5..10).unwrap(),
            &(5..10).map(r).collect::<Vec<_>>()[..]
        );
    }

    #[test]
    #[should_panic(expected = "let go")]
    fn a_truncation_into_entries_let_go_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let mut s: Spill<R> = Spill::new(d.path(), 1 << 20);
        (0..10).for_each(|i| Store::push(&mut s, r(i)));
        s.forget_before(5);
        Store::truncate(&mut s, 3);
    }

    #[test]
    fn a_folder_that_cannot_hold_the_file_keeps_the_entries_in_memory() {
        let d = tempfile::tempdir().unwrap();
        let mut s: Spill<R> = Spill::new(&d.path().join("missing"), 2 * 24);
        for i in 0..10 {
            Store::push(&mut s, r(i));
        }
        assert!(
            s.warning().unwrap().contains("missing"),
            "{:?}",
            s.warning()
        );
        assert_eq!(s.spilled(), 0);
        let got: Vec<R> = std::iter::from_fn(|| Store::pop(&mut s)).collect();
        assert_eq!(got, (0..10).rev().map(r).collect::<Vec<_>>());
    }
}
