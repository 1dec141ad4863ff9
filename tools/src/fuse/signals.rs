//! The Kalman methods' processed signals: the IMU read a row group at a time, processed a chunk
//! at a time ([`dr::SignalStream`]), kept
//! as one row per sample in a store that holds `--memory` MB and the rest in a temporary file,
//! and read back a stretch at a time by the filter. Only the first samples the start heading's
//! search reads are kept whole.

use anyhow::bail;
use nlos_core::dr::{self, DrConfig, ImuSlices, SignalRow, SignalRows, SignalStream, Signals};
use nlos_core::store::{Record, Store};
use nlos_core::sync::RestSums;
use nlos_io::spill::Spill;
use std::path::Path;

use super::baro::BaroFeed;
use super::imu::{read_batches, scan_imu, Imu};

/// Samples pushed into the stream at a time.
const CHUNK: usize = 1 << 16;
/// Rows read back from the store at a time.
const READ: usize = 4096;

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

/// Read the mobile IMU at `path` twice, a row group at a time: first its times (with
/// `searches` the rest detector's running sums, for the motion's start), then every
/// column into the processing with `cfg`, whose rows go to a store in `dir` holding
/// `mem_bytes` (the start search's window also whole), and the pressures into `baro`.
pub fn read_and_process(
    path: &Path,
    cfg: &DrConfig,
    mut baro: Option<BaroFeed>,
    searches: bool,
    dir: &Path,
    mem_bytes: usize,
) -> anyhow::Result<Streamed> {
    super::imu::require(path)?;
    // the rest detector's running sums, not the columns, for the motion's start
    let rows = match searches {
        true => nlos_io::columns::row_count(path)?.unwrap_or(0),
        false => 0,
    };
    let mut sums = RestSums::with_capacity(rows);
    let first = scan_imu(path, cfg, false, |b| {
        if searches {
            sums.push_batch(b.imu.acc[0], b.imu.gyr);
        }
        Ok(())
    })?;
    let dt0 = dr::median_dt(&first.t);
    let motion_start = searches.then(|| super::start::motion_start_of(&first.t, &sums, dt0));
    drop(sums);
    let head = motion_start.map_or(0, |s| {
        nlos_core::start::window_samples(&first.t, s, &Default::default())
    });
    let mut stream = SignalStream::new(cfg, dt0);
    let mut store = Spill::new(dir, mem_bytes);
    let mut whole = Signals::default();
    let mut keep = |s: Signals, store: &mut Spill<SignalRow>| {
        for k in 0..s.dt.len() {
            store.push(s.row(k));
        }
        if whole.dt.len() < head {
            whole.append(s);
        }
    };
    // read again, already checked
    read_batches(path, baro.is_some(), |batch| {
        if let Some(f) = &mut baro {
            f.batch(batch.imu.t, batch.pressure, batch.temperature, path)?;
        }
        let b = &batch.imu;
        for a in (0..b.t.len()).step_by(CHUNK) {
            let e = (a + CHUNK).min(b.t.len());
            stream.push(&ImuSlices {
                t: &b.t[a..e],
                acc: b.acc.map(|c| &c[a..e]),
                gyr: b.gyr.map(|c| &c[a..e]),
            });
            keep(stream.take(), &mut store);
        }
        Ok(())
    })?;
    stream.finish();
    keep(stream.take(), &mut store);
    let imu = Imu {
        t: first.t,
        acc: Default::default(),
        gyr: Default::default(),
        pressure: None,
        temperature: None,
    };
    let processed = Processed {
        rows: SpilledRows {
            store,
            buf: Vec::new(),
            from: 0,
            error: None,
        },
        head: whole,
    };
    Ok(Streamed {
        imu,
        bridged: first.bridged,
        processed,
        motion_start,
        baro_events: baro.map(BaroFeed::finish),
    })
}

/// Signal rows in a [`Spill`], read forwards a stretch at a time (and again from a checkpoint).
pub struct SpilledRows {
    store: Spill<SignalRow>,
    /// rows `from..from + buf.len()`
    buf: Vec<SignalRow>,
    from: usize,
    /// why rows could not be read back
    error: Option<String>,
}

impl SpilledRows {
    /// A row that could not be read back, or the store's warning: the run's outputs must not be
    /// written (error) or should say so (warning).
    pub fn check(&self) -> anyhow::Result<Option<&str>> {
        if let Some(e) = &self.error {
            bail!("the processed signals: {e}");
        }
        Ok(self.store.warning())
    }

    /// Rows moved to the file at most at once.
    pub fn most_spilled(&self) -> usize {
        self.store.most_spilled()
    }
}

impl SignalRows for SpilledRows {
    fn len(&self) -> usize {
        self.store.len()
    }

    fn row(&mut self, k: usize) -> SignalRow {
        if !(self.from..self.from + self.buf.len()).contains(&k) {
            let end = (k + READ).min(self.store.len());
            match self.store.read_range(k..end) {
                Ok(rows) => (self.buf, self.from) = (rows, k),
                Err(e) => {
                    // the run goes on with NaN; its outputs are refused by `check`
                    self.error.get_or_insert(e);
                    return SignalRow::read(&[f64::NAN; SignalRow::LEN]);
                }
            }
        }
        self.buf[k - self.from]
    }
}
