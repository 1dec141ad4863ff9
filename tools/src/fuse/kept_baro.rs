//! The barometric heights one run keeps for a campaign's other runs. A run whose mobile IMU
//! times, pressure and temperature, reference pressure (by their bits) and height settings are
//! those of a kept file reads its heights instead of running the LMS filter (5.6)–(5.12) over
//! every sample again; they are the same to the bit. Kept under `.baro/<build>-<fingerprint>.bin`
//! ([`KeptFolder`]) once a run has made them.
//!
//! The file: [`MAGIC`], the height count, then each height's time and value, all 64-bit
//! little-endian words. A file of another length is no cache.

use nlos_core::fusion::Event;
use nlos_core::rng::Fnv1a;
use nlos_io::row_groups::{Cells, RowGroups};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::imu::BARO_COLUMNS;
use super::kept_folder::KeptFolder;

/// The file's first eight bytes (its format's version).
const MAGIC: &[u8; 8] = b"nlosbar1";
/// The header's bytes: the magic and the height count.
const HEAD: usize = MAGIC.len() + 8;

/// Where one run's barometric heights are kept.
pub struct KeptBaro {
    folder: KeptFolder,
    path: PathBuf,
}

/// What the heights are made of: the two files and everything else they depend on.
pub struct BaroKey<'a> {
    /// the mobile IMU
    pub imu: &'a Path,
    /// the reference IMU
    pub reference: &'a Path,
    /// the settings (the LMS filter's, the interval, the reference height, the campaign's
    /// temperature), by their `Debug` form: f64 print exactly
    pub settings: String,
}

impl KeptBaro {
    /// The file for `key`'s heights under `dir`; `None` where a file cannot be read whole (the
    /// run reads it and says why) or the binary cannot be identified.
    pub fn of(dir: &Path, key: &BaroKey) -> Option<Self> {
        let mut h = Fnv1a::new();
        // the times and the pressure, and the temperature where the IMU logs it
        let have = nlos_io::columns::column_names(key.imu).ok()?;
        let logged = |c: &str| have.iter().any(|h| h == c);
        if !logged(BARO_COLUMNS[0]) {
            return None;
        }
        let mut mobile = vec!["t"];
        mobile.extend(BARO_COLUMNS.into_iter().filter(|c| logged(c)));
        hash_columns(&mut h, key.imu, &mobile)?;
        hash_columns(&mut h, key.reference, &["t", "pressure"])?;
        let _ = write!(h, "{MAGIC:?}|{mobile:?}|{}", key.settings);
        let folder = KeptFolder::of(dir, ".baro")?;
        let path = folder.file(h.0, "bin");
        Some(Self { folder, path })
    }

    /// The kept heights, when a whole file is kept.
    pub fn read(&self) -> Option<Vec<Event>> {
        let bytes = std::fs::read(&self.path).ok()?;
        let (head, body) = bytes.split_at_checked(HEAD)?;
        let (magic, count) = head.split_at(MAGIC.len());
        let n = u64::from_le_bytes(count.try_into().ok()?) as usize;
        if magic != MAGIC || body.len() != n.checked_mul(16)? {
            return None;
        }
        let word = |b: &[u8]| f64::from_le_bytes(b.try_into().expect("eight bytes"));
        let height = |b: &[u8]| Event::Baro {
            t: word(&b[..8]),
            z: word(&b[8..]),
        };
        Some(body.chunks_exact(16).map(height).collect())
    }

    /// Keep `events` (the heights; other builds' files removed); nothing where the file cannot
    /// be written whole.
    pub fn keep(&self, events: &[Event]) {
        self.folder.forget_other_builds(&[".bin"]);
        let Some(mut out) = self.folder.begin(&self.path) else {
            return;
        };
        let mut bytes = MAGIC.to_vec();
        bytes.extend((events.len() as u64).to_le_bytes());
        for e in events {
            let Event::Baro { t, z } = e else {
                return;
            };
            bytes.extend(t.to_le_bytes());
            bytes.extend(z.to_le_bytes());
        }
        if out.write(&bytes).is_ok() {
            out.commit();
        }
    }
}

/// Hash the columns `names` of `path` by their bits, a row group at a time; `None` where they
/// cannot be read.
fn hash_columns(h: &mut Fnv1a, path: &Path, names: &[&str]) -> Option<()> {
    let cells = vec![Cells::NanAllowed; names.len()];
    let groups = RowGroups::open(path, names, &cells).ok()?;
    let _ = write!(h, "{}|", groups.rows());
    for b in groups {
        b.ok()?.columns.iter().for_each(|c| h.f64s(c));
    }
    Some(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn heights() -> Vec<Event> {
        (0..5)
            .map(|k| Event::Baro {
                t: k as f64 + 0.25,
                z: -1.0 / (k + 1) as f64,
            })
            .collect()
    }

    fn write_csv(path: &Path, header: &str, rows: &[[f64; 3]]) {
        let mut s = format!("{header}\n");
        for r in rows {
            s += &format!("{},{},{}\n", r[0], r[1], r[2]);
        }
        std::fs::write(path, s).unwrap();
    }

    /// A mobile and a reference IMU (CSV) in `d`, four samples each.
    fn files(d: &Path, p_mobile: f64) -> (PathBuf, PathBuf) {
        let imu = d.join("imu.csv");
        let reference = d.join("imu_ref.csv");
        let rows: Vec<[f64; 3]> = (0..4).map(|k| [k as f64, p_mobile, 20.0]).collect();
        write_csv(&imu, "t,pressure,temperature", &rows);
        let rows: Vec<[f64; 3]> = (0..4).map(|k| [k as f64, 1000.5, 0.0]).collect();
        write_csv(&reference, "t,pressure,other", &rows);
        (imu, reference)
    }

    fn key<'a>(imu: &'a Path, reference: &'a Path, settings: &str) -> BaroKey<'a> {
        BaroKey {
            imu,
            reference,
            settings: settings.into(),
        }
    }

    fn kept(dir: &Path, imu: &Path, reference: &Path, settings: &str) -> KeptBaro {
        KeptBaro::of(dir, &key(imu, reference, settings)).expect("the files read")
    }

    #[test]
    fn kept_heights_read_back_to_the_bit_for_the_same_inputs_only() {
        let d = tempfile::tempdir().unwrap();
        let (imu, reference) = files(d.path(), 1000.0);
        let k = kept(d.path(), &imu, &reference, "a");
        assert!(k.read().is_none(), "nothing kept yet");
        k.keep(&heights());
        assert_eq!(
            kept(d.path(), &imu, &reference, "a").read(),
            Some(heights())
        );
        // other settings, another mobile pressure: another file
        assert!(kept(d.path(), &imu, &reference, "b").read().is_none());
        files(d.path(), 1000.0 + 1e-9);
        assert!(kept(d.path(), &imu, &reference, "a").read().is_none());
        // a file cut short, or of another magic, is no cache
        files(d.path(), 1000.0);
        let bytes = std::fs::read(&k.path).unwrap();
        std::fs::write(&k.path, &bytes[..bytes.len() - 1]).unwrap();
        assert!(k.read().is_none());
        let mut other = bytes.clone();
        other[0] ^= 1;
        std::fs::write(&k.path, &other).unwrap();
        assert!(k.read().is_none());
        std::fs::write(&k.path, &bytes).unwrap();
        assert_eq!(k.read(), Some(heights()));
    }

    #[test]
    fn a_file_that_cannot_be_read_has_no_kept_heights() {
        let d = tempfile::tempdir().unwrap();
        let (imu, reference) = files(d.path(), 1000.0);
        let missing = d.path().join("no-such.csv");
        assert!(KeptBaro::of(d.path(), &key(&imu, &missing, "")).is_none());
        std::fs::write(&imu, "t,pressure\n0,x\n").unwrap();
        assert!(KeptBaro::of(d.path(), &key(&imu, &reference, "")).is_none());
    }
}
