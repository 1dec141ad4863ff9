//! The Kalman methods' processed signals: the IMU read a row group at a time, processed a chunk
//! at a time ([`dr::SignalStream`]) on a thread of its own while the filter runs, kept as one
//! row per sample in a store that holds `--memory` MB and the rest in a temporary file, and read
//! back a stretch at a time by the filter. Only the first samples the start heading's search
//! reads are kept whole.

use anyhow::bail;
use nlos_core::dr::{DrConfig, ImuSlices, SignalRow, SignalRows, SignalStream, Signals};
use nlos_core::store::{Record, Store};
use nlos_core::sync::RestSums;
use nlos_io::spill::Spill;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::thread::JoinHandle;

use super::baro::BaroFeed;
use super::imu::{scan_imu, Imu};
use super::kept::{Keeper, Source};
use super::kept_signals::Kept;

/// Samples pushed into the stream at a time: the run waits for the start search's window, which
/// the stream hands over about 900 samples after they are pushed, and small chunks keep the
/// stream's own buffers small (the rows are the same whatever the chunks).
const CHUNK: usize = 1 << 13;
/// Rows handed over from the processing thread at a time.
const PIECE: usize = 8192;
/// Pieces that may wait to be taken (about 1.4 MB each).
const WAITING: usize = 4;
/// Rows read back from the store at a time.
const READ: usize = 4096;
/// The log's note when the processing read the IMU's file again.
pub const READ_TWICE: &str = "the IMU's file read twice (its columns are more than --memory)";

/// The processed signals, as the filter and the start search read them.
pub struct Processed {
    /// every sample's row
    pub rows: SpilledRows,
    /// the first samples' signals, whole (at least the start search's window)
    pub head: Signals,
}

/// The IMU read for a Kalman method: the times whole, the signals in a store, the motion's
/// start where the heading is searched, the barometric heights where asked for.
pub struct Streamed {
    /// the times (no other column)
    pub imu: Imu,
    /// intervals longer than 1.5 median intervals
    pub bridged: usize,
    /// the processed signals
    pub processed: Processed,
    /// the first start of motion, when `searches`
    pub motion_start: Option<f64>,
    /// the barometric heights kept as events (with a feed)
    pub baro_events: Option<Vec<nlos_core::fusion::Event>>,
}

/// Read the mobile IMU at `path` a row group at a time: first its times (with `searches` the
/// rest detector's running sums, for the motion's start) and the pressures into `baro`, then
/// every column into the processing with `cfg` on a thread of its own ([`Feed`]), whose rows go
/// to a store in `dir` holding `mem_bytes` as the run reads them. The processing takes the
/// columns the first reading decoded when they fit in `mem_bytes`, else it reads the file again.
/// With `kept`, the campaign's `fuse/` folder, the signals of columns that fit are read from
/// there when a run kept them, and kept there when not ([`Kept`]). Returns once the start
/// search's window is processed (it is kept whole).
pub fn read_and_process(
    path: &Path,
    cfg: &DrConfig,
    mut baro: Option<BaroFeed>,
    searches: bool,
    dir: &Path,
    mem_bytes: usize,
    kept: Option<&Path>,
) -> anyhow::Result<Streamed> {
    super::imu::require(path)?;
    // the rest detector's running sums, not the columns, for the motion's start
    let rows = match searches {
        true => nlos_io::columns::row_count(path)?.unwrap_or(0),
        false => 0,
    };
    let mut sums = RestSums::with_capacity(rows);
    // the columns the processing reads, kept when they fit the bound: no second reading
    let mut keeper = Keeper::new(mem_bytes);
    let first = scan_imu(path, cfg, baro.is_some(), |b| {
        keeper.batch(&b.imu);
        if searches {
            sums.push_batch(b.imu.acc[0], b.imu.gyr);
        }
        if let Some(f) = &mut baro {
            f.batch(b.imu.t, b.pressure, b.temperature, path)?;
        }
        Ok(())
    })?;
    let dt0 = first.dt0;
    let motion_start = searches.then(|| super::start::motion_start_of(&first.t, &sums, dt0));
    drop(sums);
    let head = motion_start.map_or(0, |s| {
        nlos_core::start::window_samples(&first.t, s, &Default::default())
    });
    let source = keeper.source(path.to_path_buf());
    let read_twice = matches!(source, Source::File(_));
    let job = Job {
        source,
        cfg: cfg.clone(),
        dt0,
        head,
        kept: kept.map(Path::to_path_buf),
    };
    let feed = Feed::start(job)?;
    let mut rows = SpilledRows {
        store: Spill::new(dir, mem_bytes),
        n: first.t.len(),
        feed: Some(feed),
        buf: Vec::new(),
        from: 0,
        error: None,
        read_twice,
    };
    let whole = rows.take_head()?;
    let imu = Imu {
        t: first.t,
        dt0,
        acc: Default::default(),
        gyr: Default::default(),
        pressure: None,
        temperature: None,
    };
    Ok(Streamed {
        imu,
        bridged: first.bridged,
        processed: Processed { rows, head: whole },
        motion_start,
        baro_events: baro.map(BaroFeed::finish),
    })
}

/// What the processing thread hands over, in order.
enum Piece {
    /// the next rows
    Rows(Vec<SignalRow>),
    /// the first samples' signals whole (at least the start search's window), once processed
    Head(Box<Signals>),
}

/// The IMU processed on a thread of its own (from the first reading's columns, or the file read
/// again: [`Source`]) while the run reads the rows it has handed over (a few pieces wait at most).
struct Feed {
    rx: Receiver<Piece>,
    thread: Option<JoinHandle<anyhow::Result<()>>>,
}

/// What the processing thread is given.
struct Job {
    /// the IMU's row groups
    source: Source,
    cfg: DrConfig,
    /// the sampling interval (the median)
    dt0: f64,
    /// the first samples whose signals are handed over whole too
    head: usize,
    /// the folder the signals are kept in (for the campaign's other runs), if any
    kept: Option<PathBuf>,
}

impl Feed {
    fn start(job: Job) -> anyhow::Result<Self> {
        let (tx, rx) = sync_channel(WAITING);
        let thread = std::thread::Builder::new()
            .name("fuse-signals".into())
            .spawn(move || process(job, &tx))
            .map_err(|e| anyhow::anyhow!("cannot start the IMU's processing: {e}"))?;
        Ok(Feed {
            rx,
            thread: Some(thread),
        })
    }

    /// The thread's own error once it has ended (it hands over nothing more).
    fn ended(&mut self) -> anyhow::Error {
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(Err(e))) => e,
            Some(Err(_)) => anyhow::anyhow!("the IMU's processing failed"),
            _ => anyhow::anyhow!("the IMU's processing ended early"),
        }
    }

    /// Wait for the thread's end: its error, if it had one.
    fn join(mut self) -> anyhow::Result<()> {
        drop(self.rx);
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(r)) => r,
            Some(Err(_)) => bail!("the IMU's processing failed"),
            None => Ok(()),
        }
    }
}

/// The processing thread: every column into the stream (or the kept signals read back), its
/// rows handed over in pieces and the first `head` samples' signals whole (once they are, or at
/// the end). When the run stops reading (it failed elsewhere), the thread stops too, with an
/// error nobody reads.
fn process(job: Job, tx: &SyncSender<Piece>) -> anyhow::Result<()> {
    let Job {
        source,
        cfg,
        dt0,
        head,
        kept,
    } = job;
    let mut hand = HandOver {
        tx,
        head,
        whole: Some(Signals::default()),
    };
    let kept = kept.and_then(|d| Kept::of(&d, &source, &cfg, dt0));
    if let Some(k) = &kept {
        if k.read(|s| hand.take(s))? {
            return hand.finish();
        }
    }
    let mut keeping = kept.as_ref().and_then(Kept::begin);
    let mut stream = SignalStream::new(&cfg, dt0);
    let mut take = |stream: &mut SignalStream| -> anyhow::Result<()> {
        let s = stream.take();
        if keeping.as_mut().is_some_and(|w| !w.push(&s)) {
            keeping = None;
        }
        hand.take(s)
    };
    // already checked by the first reading
    source.for_each(|b| {
        for a in (0..b.t.len()).step_by(CHUNK) {
            let e = (a + CHUNK).min(b.t.len());
            stream.push(&ImuSlices {
                t: &b.t[a..e],
                acc: b.acc.map(|c| &c[a..e]),
                gyr: b.gyr.map(|c| &c[a..e]),
            });
            take(&mut stream)?;
        }
        Ok(())
    })?;
    stream.finish();
    take(&mut stream)?;
    if let Some(w) = keeping {
        w.finish();
    }
    hand.finish()
}

/// The processing's rows on their way to the run: in pieces, and the first `head` samples'
/// signals whole.
struct HandOver<'t> {
    tx: &'t SyncSender<Piece>,
    head: usize,
    /// the first samples' signals, until they are handed over
    whole: Option<Signals>,
}

impl HandOver<'_> {
    fn send(&self, p: Piece) -> anyhow::Result<()> {
        self.tx
            .send(p)
            .map_err(|_| anyhow::anyhow!("the run stopped reading the processed signals"))
    }

    /// The next samples' signals.
    fn take(&mut self, s: Signals) -> anyhow::Result<()> {
        for a in (0..s.dt.len()).step_by(PIECE) {
            let e = (a + PIECE).min(s.dt.len());
            self.send(Piece::Rows((a..e).map(|k| s.row(k)).collect()))?;
        }
        let Some(w) = &mut self.whole else {
            return Ok(());
        };
        // only the head's rows are kept (a hand-over may reach past it)
        let need = self.head.saturating_sub(w.dt.len());
        match s.dt.len() > need {
            true if need > 0 => w.append(s.prefix(need)),
            true => {}
            false => w.append(s),
        }
        if w.dt.len() >= self.head {
            return self.finish();
        }
        Ok(())
    }

    /// Hand over the first samples' signals (at the end: all there are), once.
    fn finish(&mut self) -> anyhow::Result<()> {
        match self.whole.take() {
            Some(w) => self.send(Piece::Head(Box::new(w))),
            None => Ok(()),
        }
    }
}

/// Signal rows in a [`Spill`], taken from the processing thread as the run reaches them and read
/// forwards a stretch at a time (and again from a checkpoint).
pub struct SpilledRows {
    store: Spill<SignalRow>,
    /// the recording's samples
    n: usize,
    /// the processing, until it has handed over every row
    feed: Option<Feed>,
    /// rows `from..from + buf.len()`
    buf: Vec<SignalRow>,
    from: usize,
    /// why rows could not be read back
    error: Option<String>,
    /// whether the processing read the IMU's file again (its columns were more than the bound)
    read_twice: bool,
}

impl SpilledRows {
    /// Take the next piece the processing hands over: its rows into the store, or the first
    /// samples' signals (returned). An error once it hands over nothing more.
    fn take_piece(&mut self) -> anyhow::Result<Option<Signals>> {
        let Some(feed) = self.feed.as_mut() else {
            bail!("{} of {} rows processed", self.store.len(), self.n);
        };
        match feed.rx.recv() {
            Ok(Piece::Rows(rows)) => rows.into_iter().for_each(|r| self.store.push(r)),
            Ok(Piece::Head(whole)) => return Ok(Some(*whole)),
            Err(_) => return Err(feed.ended()),
        }
        Ok(None)
    }

    /// Row `k`: where it lies while the store holds it in memory (no copy into `buf`), else
    /// read back from the file into `buf` with the rows after it.
    fn fetch(&mut self, k: usize) -> Result<SignalRow, String> {
        self.take_to(k + 1)?;
        if let Some(r) = self.store.in_memory(k..k + 1) {
            return Ok(r[0]);
        }
        let end = (k + READ).min(self.store.len());
        if let Err(e) = self.store.read_range_into(k..end, &mut self.buf) {
            // nothing half-read is served later
            self.buf.clear();
            return Err(e);
        }
        self.from = k;
        Ok(self.buf[0])
    }

    /// Take the rows handed over until the first samples' signals come.
    fn take_head(&mut self) -> anyhow::Result<Signals> {
        loop {
            if let Some(whole) = self.take_piece()? {
                return Ok(whole);
            }
        }
    }

    /// Take the rows handed over until `n` are in the store.
    fn take_to(&mut self, n: usize) -> Result<(), String> {
        while self.store.len() < n {
            self.take_piece().map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    /// A row that could not be processed or read back, or the store's warning: the run's
    /// outputs must not be written (error) or should say so (warning).
    pub fn check(&mut self) -> anyhow::Result<Option<&str>> {
        if let Some(e) = &self.error {
            bail!("the processed signals: {e}");
        }
        if let Some(feed) = self.feed.take() {
            feed.join()
                .map_err(|e| anyhow::anyhow!("the processed signals: {e}"))?;
        }
        if self.store.len() != self.n {
            bail!(
                "the processed signals: {} rows for {} samples",
                self.store.len(),
                self.n
            );
        }
        Ok(self.store.warning())
    }

    /// Rows moved to the file at most at once.
    pub fn most_spilled(&self) -> usize {
        self.store.most_spilled()
    }

    /// Whether the processing read the IMU's file a second time.
    pub fn read_twice(&self) -> bool {
        self.read_twice
    }
}

impl SignalRows for SpilledRows {
    fn len(&self) -> usize {
        self.n
    }

    fn row(&mut self, k: usize) -> SignalRow {
        if (self.from..self.from + self.buf.len()).contains(&k) {
            return self.buf[k - self.from];
        }
        match self.fetch(k) {
            Ok(r) => r,
            Err(e) => {
                // the run goes on with NaN; its outputs are refused by `check`
                self.error.get_or_insert(e);
                SignalRow::read(&[f64::NAN; SignalRow::LEN])
            }
        }
    }

    fn forget_before(&mut self, k: usize) {
        self.store.forget_before(k);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nlos_io::provenance::Provenance;
    use nlos_io::table::{Column, Table};

    /// Five minutes at 200 Hz: 20 s at rest, then pulses forward and turns, with a little noise.
    fn imu_columns() -> [Vec<f64>; 7] {
        let n = 60_000;
        let mut seed = 12345u64;
        let mut noise = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.02
        };
        let mut c: [Vec<f64>; 7] = Default::default();
        for i in 0..n {
            let t = i as f64 * 0.005;
            let moving = t > 20.0;
            let pulse = |period: f64, len: f64| moving && (t % period) < len;
            let row = [
                t,
                if pulse(10.0, 1.0) { 0.8 } else { 0.0 } + noise(),
                noise(),
                9.81 + noise(),
                noise() * 0.1,
                noise() * 0.1,
                if pulse(15.0, 2.0) { 0.5 } else { 0.0 } + noise() * 0.1,
            ];
            for (col, v) in c.iter_mut().zip(row) {
                col.push(v);
            }
        }
        c
    }

    fn write_imu(path: &Path, c: &[Vec<f64>; 7]) {
        let names = ["t", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"];
        let table = (names.iter().zip(c)).fold(Table::new(), |t, (name, col)| {
            t.with(name, Column::F64(col.clone()))
        });
        table
            .write(path, &Provenance::now("test", "0", Vec::new()))
            .unwrap();
    }

    #[test]
    fn the_rows_handed_over_are_the_whole_recordings_processing() {
        // a store of 256 KiB: most rows wait in its temporary file, the IMU is read again
        let s = rows_handed_over_match(256 << 10);
        assert!(s.processed.rows.read_twice());
        assert!(s.processed.rows.most_spilled() > 0);
    }

    #[test]
    fn columns_kept_from_the_first_reading_give_the_same_rows() {
        // 4 MiB hold the recording's 3.4 MB of columns (not its 10 MB of rows): no second reading
        let s = rows_handed_over_match(4 << 20);
        assert!(!s.processed.rows.read_twice());
        assert!(s.processed.rows.most_spilled() > 0);
    }

    /// Check every row handed over (and the start search's head) against the whole recording's
    /// processing with a store of `mem` bytes.
    fn rows_handed_over_match(mem: usize) -> Streamed {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("imu.parquet");
        let c = imu_columns();
        write_imu(&path, &c);
        let cfg = DrConfig::default();
        let whole = nlos_core::dr::process(
            &ImuSlices {
                t: &c[0],
                acc: [&c[1], &c[2], &c[3]],
                gyr: [&c[4], &c[5], &c[6]],
            },
            &cfg,
        );
        let mut s = read_and_process(&path, &cfg, None, true, d.path(), mem, None).unwrap();
        let (n, rows, head) = (c[0].len(), &mut s.processed.rows, &s.processed.head);
        assert_eq!(rows.len(), n);
        let motion = s.motion_start.expect("the motion's start");
        assert!((19.0..22.0).contains(&motion), "{motion}");
        // the search's window whole: from the start to a minute after the motion's start
        assert!(
            head.dt.len() as f64 * 0.005 > motion + 60.0,
            "{}",
            head.dt.len()
        );
        for k in (0..head.dt.len()).step_by(97) {
            assert_eq!(head.row(k), whole.row(k), "head, sample {k}");
        }
        // forwards, then back to an earlier stretch (a re-run after a lost lock)
        for k in (0..n).chain(20_000..24_000) {
            assert_eq!(rows.row(k), whole.row(k), "sample {k}");
        }
        assert_eq!(rows.check().unwrap(), None);
        s
    }

    #[test]
    fn a_processing_that_ends_early_gives_nan_rows_and_refuses_the_run() {
        let d = tempfile::tempdir().unwrap();
        let row = SignalRow::read(&[0.25; SignalRow::LEN]);
        let (tx, rx) = sync_channel(WAITING);
        let thread = std::thread::spawn(move || {
            tx.send(Piece::Rows(vec![row; 10])).unwrap();
            bail!("imu.parquet: the disk went away")
        });
        let mut rows = SpilledRows {
            store: Spill::new(d.path(), 1 << 20),
            n: 20,
            feed: Some(Feed {
                rx,
                thread: Some(thread),
            }),
            buf: Vec::new(),
            from: 0,
            error: None,
            read_twice: false,
        };
        assert_eq!(rows.row(3), row);
        assert!(rows.row(15).dt.is_nan());
        let e = rows.check().unwrap_err().to_string();
        assert!(e.contains("the disk went away"), "{e}");
    }
}
