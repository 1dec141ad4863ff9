//! One start-heading search shared by a campaign's runs. The search's result is kept beside the
//! track, under `.start-search/<build>-<fingerprint>.txt`: the `fuse` binary itself (a rebuilt
//! binary searches again, and removes what other builds kept) and the fingerprint of everything
//! the search reads. A run whose search has the same key reads the result instead of running the
//! 30-odd filters again; the result is the same to the bit (f64 kept as their bits). The folder
//! carries fuse's output marker, so that `simulate --force` and the other tools replace it with
//! the campaign instead of refusing a user's files. A cache that cannot be read or written is no
//! cache: the search runs, nothing else changes.

use nlos_core::start::SearchConfig;
use nlos_core::start::{fingerprint, search_heading, Candidate, HeadingProblem, HeadingSearch};
use std::path::{Path, PathBuf};

/// The search of `hp`, from the cache under `dir` when it holds it, else run (and kept there).
pub fn search(dir: &Path, hp: &HeadingProblem, sc: &SearchConfig) -> Option<HeadingSearch> {
    let key = key_path(dir, hp, sc);
    if let Some(h) = key.as_ref().and_then(|k| read(&k.path)) {
        return Some(h);
    }
    let h = search_heading(hp, sc)?;
    if let Some(k) = &key {
        forget_other_builds(k);
        write(&k.path, &h);
    }
    Some(h)
}

/// Where a search is kept: `.start-search/<build>-<fingerprint>.txt` under `dir`.
struct KeyPath {
    /// the folder of kept searches
    dir: PathBuf,
    /// the binary's identity (size and build time), the file name's first part
    build: String,
    /// the whole file
    path: PathBuf,
}

/// The key of `hp`'s search; `None` when the binary cannot be identified.
fn key_path(dir: &Path, hp: &HeadingProblem, sc: &SearchConfig) -> Option<KeyPath> {
    let exe = std::fs::metadata(std::env::current_exe().ok()?).ok()?;
    let built = exe
        .modified()
        .ok()?
        .duration_since(std::time::UNIX_EPOCH)
        .ok()?;
    let build = format!("{:x}", exe.len().rotate_left(32) ^ built.as_nanos() as u64);
    let dir = dir.join(".start-search");
    let path = dir.join(format!("{build}-{:016x}.txt", fingerprint(hp, sc)));
    Some(KeyPath { dir, build, path })
}

/// Remove the searches kept by other builds of `fuse` (they would never be read again).
fn forget_other_builds(k: &KeyPath) {
    let Ok(entries) = std::fs::read_dir(&k.dir) else {
        return;
    };
    let mine = format!("{}-", k.build);
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.ends_with(".txt") && !name.starts_with(&mine) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// The kept search: `yaw cost runner_up t0 t1` and one `yaw cost readings` line per candidate,
/// each f64 as its 16 hex digits.
fn text(h: &HeadingSearch) -> String {
    let b = |x: f64| format!("{:016x}", x.to_bits());
    let mut s = format!(
        "{} {} {} {} {}\n",
        b(h.yaw),
        b(h.cost),
        b(h.runner_up),
        b(h.window.0),
        b(h.window.1)
    );
    for c in &h.candidates {
        s += &format!("{} {} {}\n", b(c.yaw), b(c.cost), c.readings);
    }
    s
}

fn read(path: &Path) -> Option<HeadingSearch> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut lines = text.lines();
    let f = |w: &str| u64::from_str_radix(w, 16).ok().map(f64::from_bits);
    let head: Vec<f64> = lines.next()?.split(' ').map(f).collect::<Option<_>>()?;
    let [yaw, cost, runner_up, t0, t1] = head[..] else {
        return None;
    };
    let candidates = lines
        .map(|l| {
            let w: Vec<&str> = l.split(' ').collect();
            match w[..] {
                [y, c, n] => Some(Candidate {
                    yaw: f(y)?,
                    cost: f(c)?,
                    readings: n.parse().ok()?,
                }),
                _ => None,
            }
        })
        .collect::<Option<Vec<_>>>()?;
    Some(HeadingSearch {
        yaw,
        cost,
        runner_up,
        window: (t0, t1),
        candidates,
    })
}

/// Keep the search (written whole, then renamed: a run beside it reads all of it or nothing).
fn write(path: &Path, h: &HeadingSearch) {
    let Some(dir) = path.parent() else { return };
    if std::fs::create_dir_all(dir).is_err()
        || nlos_io::outputs::mark_kept_folder(dir, "fuse").is_err()
    {
        return;
    }
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    if std::fs::write(&tmp, text(h)).is_ok() && std::fs::rename(&tmp, path).is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_kept_search_reads_back_to_the_bit() {
        let h = HeadingSearch {
            yaw: -2.345_678_901_234_567,
            cost: 1.0 / 3.0,
            runner_up: f64::INFINITY,
            window: (12.005, 72.005),
            candidates: vec![
                Candidate {
                    yaw: 0.1,
                    cost: 7.25,
                    readings: 41,
                },
                Candidate {
                    yaw: -0.0,
                    cost: 1e-300,
                    readings: 0,
                },
            ],
        };
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join(".start-search").join("k.txt");
        write(&p, &h);
        let r = read(&p).unwrap();
        assert_eq!(r.yaw.to_bits(), h.yaw.to_bits());
        assert_eq!(r.cost.to_bits(), h.cost.to_bits());
        assert_eq!(r.runner_up, h.runner_up);
        assert_eq!(r.window, h.window);
        assert_eq!(r.candidates, h.candidates);
        assert_eq!(r.candidates[1].yaw.to_bits(), (-0.0f64).to_bits());
        // a spoilt file is no cache
        std::fs::write(&p, "zz\n").unwrap();
        assert!(read(&p).is_none());
    }
}
