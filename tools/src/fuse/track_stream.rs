//! The filtered track written while the run goes on: once no re-run can take its rows back
//! ([`Store::settle`]), they go to a thread of their own that writes them a row group at a time.
//! So the settled track is not held (14.8 MB for t2's 11 minutes, 112 bytes a sample), and its
//! writing runs beside the forward pass instead of beside the smoother's. The rows not yet
//! settled (a long stretch without an anchoring update) wait in a [`Spill`] as before.

use anyhow::Context;
use nlos_core::fusion::TrackRow;
use nlos_core::store::Store;
use nlos_io::parts::write_streamed;
use nlos_io::provenance::Provenance;
use nlos_io::spill::Spill;
use nlos_io::{IoError, Table};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::thread::JoinHandle;

use super::tables::TrackPart;

/// Batches of settled rows waiting for the writer at most.
const WAITING: usize = 4;

/// What the run hands the writer.
enum Batch {
    /// the next settled rows
    Rows(Vec<TrackRow>),
    /// the track's length: every row has been handed over
    End(usize),
}

/// A store of the filtered track's rows that writes the settled ones.
pub struct TrackStream {
    /// the rows, those from `front` on not yet handed over
    held: Spill<TrackRow>,
    front: usize,
    /// to the writer, until it stops
    tx: Option<SyncSender<Batch>>,
    writer: Option<JoinHandle<nlos_io::Result<()>>>,
    /// why rows could not be handed over (read back from the temporary file)
    error: Option<String>,
}

/// Where and how the track is written.
pub struct TrackFile {
    /// the temporary file written
    pub tmp: PathBuf,
    /// the output it becomes (what errors name)
    pub target: PathBuf,
    pub prov: Provenance,
    /// every how many samples a row is written
    pub every: usize,
    /// the rows the run will make (its IMU samples): what a row group holds at most is
    /// allocated only for as many as will come
    pub rows: usize,
    /// rows of the file in a row group (`nlos_io::table::ROW_GROUP`, as every file's)
    pub group: usize,
}

impl TrackStream {
    /// A stream writing `file` on a thread of its own; the rows not yet settled take about
    /// `mem_bytes` of memory, the older ones wait in a temporary file in `spill_dir`.
    pub fn start(file: TrackFile, spill_dir: &Path, mem_bytes: usize) -> anyhow::Result<Self> {
        let (tx, rx) = sync_channel(WAITING);
        let writer = std::thread::Builder::new()
            .name("fuse-track".into())
            .spawn(move || write(rx, &file))
            .context("cannot start the track's writer")?;
        Ok(Self {
            held: Spill::new(spill_dir, mem_bytes),
            front: 0,
            tx: Some(tx),
            writer: Some(writer),
            error: None,
        })
    }

    /// Why the rows waited in memory after all (the temporary file could not be written).
    pub fn warning(&self) -> Option<&str> {
        self.held.warning()
    }

    /// The most rows that waited in the temporary file at once.
    pub fn most_spilled(&self) -> usize {
        self.held.most_spilled()
    }

    /// Hand over the rows before `n`.
    fn hand_over_before(&mut self, n: usize) {
        if n <= self.front || self.error.is_some() {
            return;
        }
        let rows = match self.held.read_range(self.front..n) {
            Ok(rows) => rows,
            Err(e) => {
                // the writer is stopped so that no file is made: `finish` says why
                self.error = Some(e);
                self.tx = None;
                return;
            }
        };
        self.held.forget_before(n);
        self.front = n;
        let stopped = self
            .tx
            .as_ref()
            .is_some_and(|tx| tx.send(Batch::Rows(rows)).is_err());
        if stopped {
            // the writer failed: `finish` says why
            self.tx = None;
        }
    }

    /// Hand over the rest and wait for the file: complete once this returns `Ok`.
    pub fn finish(&mut self, target: &Path) -> nlos_io::Result<()> {
        let n = self.len();
        self.hand_over_before(n);
        if let Some(tx) = self.tx.take() {
            // a writer that stopped has its error to give
            let _ = tx.send(Batch::End(n));
        }
        let writer = self.writer.take().expect("TrackStream::finish once");
        let written = writer
            .join()
            .unwrap_or_else(|e| std::panic::resume_unwind(e));
        match &self.error {
            Some(e) => Err(IoError::content(target, format!("the filtered track: {e}"))),
            None => written,
        }
    }
}

impl Drop for TrackStream {
    /// A stream dropped unfinished (the run failed) waits for its writer to remove its file.
    fn drop(&mut self) {
        self.tx = None;
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
    }
}

impl Store<TrackRow> for TrackStream {
    fn push(&mut self, x: TrackRow) {
        self.held.push(x);
    }
    fn len(&self) -> usize {
        self.held.len()
    }
    fn truncate(&mut self, n: usize) {
        assert!(n >= self.front, "TrackStream::truncate into rows settled");
        self.held.truncate(n);
    }
    /// The last row not yet handed over (the written ones are not given back).
    fn pop(&mut self) -> Option<TrackRow> {
        match self.held.len() > self.front {
            true => self.held.pop(),
            false => None,
        }
    }
    fn settle(&mut self, n: usize) {
        self.hand_over_before(n.min(self.len()));
    }
}

/// The writer's side: the batches as row groups of `file.group` rows, into the file.
fn write(rx: Receiver<Batch>, file: &TrackFile) -> nlos_io::Result<()> {
    let mut groups = Groups {
        rx,
        file,
        next: 0,
        part: None,
        pending: Vec::new().into_iter(),
        made: 0,
        done: false,
    };
    write_streamed(&file.tmp, &file.prov, std::iter::from_fn(|| groups.next()))
}

/// The rows of a group that starts at row `i`: a whole group, or the written rows still to come.
fn capacity(file: &TrackFile, i: usize) -> usize {
    let every = file.every.max(1);
    let to_come = file.rows.div_ceil(every).saturating_sub(i.div_ceil(every));
    file.group.min(to_come).max(1)
}

/// Row groups made from the batches as they come.
struct Groups<'f> {
    rx: Receiver<Batch>,
    file: &'f TrackFile,
    /// the index of the next row handed over
    next: usize,
    /// the group being filled
    part: Option<TrackPart>,
    /// the rows of the last batch not yet in a group
    pending: std::vec::IntoIter<TrackRow>,
    /// groups made
    made: usize,
    done: bool,
}

impl Groups<'_> {
    /// The next group, `None` after the last; an error if the run stopped before its end.
    fn next(&mut self) -> Option<nlos_io::Result<Table>> {
        if self.done {
            return None;
        }
        let file = self.file;
        loop {
            for r in self.pending.by_ref() {
                let i = self.next;
                self.next += 1;
                if !i.is_multiple_of(file.every.max(1)) {
                    continue;
                }
                let part = self
                    .part
                    .get_or_insert_with(|| TrackPart::with_capacity(capacity(file, i), true));
                part.push(r.t, &r.x, &r.sd, false);
                if part.len() == file.group {
                    return Some(Ok(self.take_part()));
                }
            }
            match self.rx.recv() {
                Ok(Batch::Rows(rows)) => self.pending = rows.into_iter(),
                Ok(Batch::End(n)) => return self.end(n),
                Err(_) => return Some(Err(self.broken("the run stopped before its end"))),
            }
        }
    }

    /// The last group (an empty one for a track of no rows), once all `n` rows came.
    fn end(&mut self, n: usize) -> Option<nlos_io::Result<Table>> {
        self.done = true;
        if n != self.next {
            return Some(Err(
                self.broken(&format!("{} of its {n} rows were handed over", self.next))
            ));
        }
        match (self.part.is_some(), self.made) {
            (false, 0) => Some(Ok(TrackPart::with_capacity(0, true).into_table())),
            (false, _) => None,
            (true, _) => Some(Ok(self.take_part())),
        }
    }

    fn take_part(&mut self) -> Table {
        self.made += 1;
        self.part.take().expect("a part filled").into_table()
    }

    fn broken(&self, why: &str) -> IoError {
        IoError::content(&self.file.target, format!("the filtered track: {why}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nlos_core::motion::State;
    use nlos_io::table::Table as ReadTable;

    /// Row groups this small, so that the tests span several.
    const GROUP: usize = 1000;

    fn row(i: usize) -> TrackRow {
        TrackRow {
            t: i as f64 * 0.005,
            x: State::from_fn(|r, _| (i * 10 + r) as f64),
            sd: [i as f64; 3],
        }
    }

    fn file(dir: &std::path::Path, every: usize) -> TrackFile {
        TrackFile {
            tmp: dir.join("track.parquet"),
            target: dir.join("track.parquet"),
            prov: Provenance::now("t", "0", vec![]),
            every,
            rows: 3 * GROUP,
            group: GROUP,
        }
    }

    #[test]
    fn settled_rows_are_written_in_order_and_cut_back_rows_never() {
        let d = tempfile::tempdir().unwrap();
        let mut s = TrackStream::start(file(d.path(), 3), d.path(), 1 << 20).unwrap();
        let n = 2 * GROUP * 3 + 17;
        for i in 0..n {
            s.push(row(i));
            if i % 5000 == 4999 {
                // a re-run takes back the last ten rows and makes them again, shifted
                s.truncate(s.len() - 10);
                for j in i - 9..=i {
                    s.push(row(j));
                }
                s.settle(i - 20);
            }
        }
        s.settle(n + 5);
        s.finish(d.path()).unwrap();
        let t = ReadTable::read(&d.path().join("track.parquet")).unwrap();
        let got = t.f64s("t").unwrap();
        let want: Vec<f64> = (0..n).step_by(3).map(|i| row(i).t).collect();
        assert_eq!(got, want);
        assert_eq!(t.f64s("vx").unwrap()[5], row(15).x[3]);
        assert_eq!(t.f64s("sd_z").unwrap()[7], 21.0);
    }

    #[test]
    #[should_panic(expected = "into rows settled")]
    fn a_truncation_into_settled_rows_is_a_bug() {
        let d = tempfile::tempdir().unwrap();
        let mut s = TrackStream::start(file(d.path(), 1), d.path(), 1 << 20).unwrap();
        (0..10).for_each(|i| s.push(row(i)));
        s.settle(6);
        s.truncate(5);
    }

    #[test]
    fn a_run_that_stops_leaves_no_file() {
        let d = tempfile::tempdir().unwrap();
        let mut s = TrackStream::start(file(d.path(), 1), d.path(), 1 << 20).unwrap();
        (0..GROUP + 10).for_each(|i| s.push(row(i)));
        s.settle(GROUP + 5);
        let writer = s.writer.take().unwrap();
        drop(s);
        let e = writer.join().unwrap().unwrap_err().to_string();
        assert!(e.contains("the run stopped before its end"), "{e}");
        assert!(!d.path().join("track.parquet").exists());
    }

    #[test]
    fn a_stream_dropped_unfinished_has_removed_its_file_when_the_drop_returns() {
        let d = tempfile::tempdir().unwrap();
        let mut s = TrackStream::start(file(d.path(), 1), d.path(), 1 << 20).unwrap();
        (0..3 * GROUP).for_each(|i| s.push(row(i)));
        s.settle(3 * GROUP);
        drop(s);
        let left: Vec<_> = std::fs::read_dir(d.path()).unwrap().collect();
        assert!(left.is_empty(), "{left:?}");
    }

    #[test]
    fn a_group_is_allocated_for_the_written_rows_still_to_come() {
        let d = tempfile::tempdir().unwrap();
        let mut f = file(d.path(), 1);
        f.rows = 2500;
        assert_eq!(capacity(&f, 0), GROUP);
        assert_eq!(capacity(&f, 2000), 500);
        // every third sample of 2500: rows 0, 3, …, 2499 (834), those from 2001 on 167
        f.every = 3;
        assert_eq!(capacity(&f, 0), 834);
        assert_eq!(capacity(&f, 2001), 167);
        // a run longer than its hint still gets room for one row at a time
        assert_eq!(capacity(&f, 9000), 1);
    }

    #[test]
    fn a_track_of_no_rows_is_an_empty_table() {
        let d = tempfile::tempdir().unwrap();
        let mut s = TrackStream::start(file(d.path(), 1), d.path(), 1 << 20).unwrap();
        s.finish(d.path()).unwrap();
        let t = ReadTable::read(&d.path().join("track.parquet")).unwrap();
        assert_eq!(t.nrows(), 0);
        assert!(t.has("q3"));
    }
}
