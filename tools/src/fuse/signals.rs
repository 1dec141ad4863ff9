//! The Kalman methods' processed signals: made a chunk at a time ([`dr::SignalStream`]), kept
//! as one row per sample in a store that holds `--memory` MB and the rest in a temporary file,
//! and read back a stretch at a time by the filter. Only the first samples the start heading's
//! search reads are kept whole.

use anyhow::bail;
use nlos_core::dr::{self, DrConfig, ImuSlices, SignalRow, SignalRows, SignalStream, Signals};
use nlos_core::store::{Record, Store};
use nlos_io::spill::Spill;
use std::path::Path;

use super::imu::Imu;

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

/// Process the IMU with `cfg` a chunk at a time into a store in `dir` holding `mem_bytes` (the
/// first `head` samples also whole).
pub fn process(imu: &Imu, cfg: &DrConfig, head: usize, dir: &Path, mem_bytes: usize) -> Processed {
    let m = imu.t.len();
    let mut stream = SignalStream::new(cfg, dr::median_dt(&imu.t));
    let mut store = Spill::new(dir, mem_bytes);
    let mut first = Signals::default();
    let mut keep = |s: Signals, store: &mut Spill<SignalRow>| {
        for k in 0..s.dt.len() {
            store.push(s.row(k));
        }
        if first.dt.len() < head {
            first.append(s);
        }
    };
    for a in (0..m).step_by(CHUNK) {
        let b = (a + CHUNK).min(m);
        stream.push(&ImuSlices {
            t: &imu.t[a..b],
            acc: [0, 1, 2].map(|i| &imu.acc[i][a..b]),
            gyr: [0, 1, 2].map(|i| &imu.gyr[i][a..b]),
        });
        keep(stream.take(), &mut store);
    }
    stream.finish();
    keep(stream.take(), &mut store);
    Processed {
        rows: SpilledRows {
            store,
            buf: Vec::new(),
            from: 0,
            error: None,
        },
        head: first,
    }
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
