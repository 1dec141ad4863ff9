//! Where the processing thread takes the mobile IMU from: its columns as the first reading
//! decoded them, when they fit the memory bound, or the file read a second time (a recording
//! longer than the bound). Either way the row groups are the same, so are the signals.

use nlos_core::dr::ImuSlices;
use nlos_core::rng::Fnv1a;
use std::path::PathBuf;

use super::imu::read_batches;

/// Bytes a row of the processing's columns takes (t, three accelerations, three rates).
const ROW_BYTES: usize = 7 * 8;

/// One row group's columns, owned.
pub struct Batch {
    t: Vec<f64>,
    acc: [Vec<f64>; 3],
    gyr: [Vec<f64>; 3],
}

impl Batch {
    fn of(imu: &ImuSlices) -> Self {
        Self {
            t: imu.t.to_vec(),
            acc: imu.acc.map(<[f64]>::to_vec),
            gyr: imu.gyr.map(<[f64]>::to_vec),
        }
    }

    fn slices(&self) -> ImuSlices<'_> {
        ImuSlices {
            t: &self.t,
            acc: [&self.acc[0], &self.acc[1], &self.acc[2]],
            gyr: [&self.gyr[0], &self.gyr[1], &self.gyr[2]],
        }
    }
}

/// The row groups of the first reading, kept while they add up to at most `limit` bytes; past
/// it, none (the processing reads the file again).
pub struct Keeper {
    batches: Vec<Batch>,
    /// the bytes of the row groups seen, up to the first past the bound
    bytes: usize,
    limit: usize,
}

impl Keeper {
    /// Keep at most `limit` bytes of columns.
    pub fn new(limit: usize) -> Self {
        Self {
            batches: Vec::new(),
            bytes: 0,
            limit,
        }
    }

    /// Whether the row groups seen are more than the bound (none is kept then).
    fn over(&self) -> bool {
        self.bytes > self.limit
    }

    /// The next row group of the first reading.
    pub fn batch(&mut self, imu: &ImuSlices) {
        if self.over() {
            return;
        }
        self.bytes += imu.t.len() * ROW_BYTES;
        match self.over() {
            true => self.batches = Vec::new(),
            false => self.batches.push(Batch::of(imu)),
        }
    }

    /// Where the processing takes the row groups from, the file at `path` once more when they
    /// were not all kept.
    pub fn source(self, path: PathBuf) -> Source {
        match self.over() {
            true => Source::File(path),
            false => Source::Kept(self.batches),
        }
    }
}

/// The mobile IMU's row groups for the processing.
pub enum Source {
    /// read again from the file
    File(PathBuf),
    /// as the first reading decoded them
    Kept(Vec<Batch>),
}

impl Source {
    /// Hash the kept row groups' columns by their bits into `h` and return their rows; `None`
    /// for a file read again (nothing hashed).
    pub fn fingerprint(&self, h: &mut Fnv1a) -> Option<usize> {
        let Source::Kept(batches) = self else {
            return None;
        };
        for b in batches {
            h.f64s(&b.t);
            b.acc.iter().chain(&b.gyr).for_each(|c| h.f64s(c));
        }
        Some(batches.iter().map(|b| b.t.len()).sum())
    }

    /// Every row group in order (a kept one freed once `each` has seen it); `each`'s error
    /// stops the reading and is the one returned.
    pub fn for_each(
        self,
        mut each: impl FnMut(&ImuSlices) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        match self {
            Source::File(path) => read_batches(&path, false, |b| each(&b.imu)),
            Source::Kept(batches) => batches.into_iter().try_for_each(|b| each(&b.slices())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn group(t0: f64, n: usize) -> [Vec<f64>; 7] {
        std::array::from_fn(|c| (0..n).map(|i| t0 + (c * 1000 + i) as f64).collect())
    }

    fn slices(g: &[Vec<f64>; 7]) -> ImuSlices<'_> {
        ImuSlices {
            t: &g[0],
            acc: [&g[1], &g[2], &g[3]],
            gyr: [&g[4], &g[5], &g[6]],
        }
    }

    #[test]
    fn row_groups_within_the_bound_come_back_as_they_went_in() {
        let groups = [group(0.0, 5), group(10.0, 3)];
        let mut k = Keeper::new(8 * ROW_BYTES);
        groups.iter().for_each(|g| k.batch(&slices(g)));
        let mut seen = Vec::new();
        k.source(PathBuf::from("imu.parquet"))
            .for_each(|b| {
                seen.push((
                    b.t.to_vec(),
                    b.acc.map(<[f64]>::to_vec),
                    b.gyr.map(<[f64]>::to_vec),
                ));
                Ok(())
            })
            .unwrap();
        assert_eq!(seen.len(), 2);
        for ((t, acc, gyr), g) in seen.iter().zip(&groups) {
            assert_eq!(t, &g[0]);
            assert_eq!(acc, &[g[1].clone(), g[2].clone(), g[3].clone()]);
            assert_eq!(gyr, &[g[4].clone(), g[5].clone(), g[6].clone()]);
        }
    }

    #[test]
    fn past_the_bound_none_are_kept_and_the_file_is_read_again() {
        let mut k = Keeper::new(8 * ROW_BYTES - 1);
        k.batch(&slices(&group(0.0, 5)));
        k.batch(&slices(&group(10.0, 3)));
        assert!(k.batches.is_empty());
        let e = k
            .source(PathBuf::from("/no/such/imu.parquet"))
            .for_each(|_| Ok(()))
            .unwrap_err();
        assert!(e.to_string().contains("/no/such/imu.parquet"), "{e}");
    }
}
