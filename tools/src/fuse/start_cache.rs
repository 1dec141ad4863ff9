//! One start-heading search shared by a campaign's runs. The search's result is kept beside the
//! track, under `.start-search/<build>-<fingerprint>.txt` ([`KeptFolder`]): the fingerprint of
//! everything the search reads. A run whose search has the same key reads the result instead of
//! running the 30-odd filters again; the result is the same to the bit (f64 kept as their bits).
//! Runs started together (make -j) search once: the first takes the key's lock file
//! (`<key>.lock`), the others wait for it and read its result. A cache that cannot be read,
//! locked or written is no cache: the search runs, nothing else changes.

use nlos_core::start::SearchConfig;
use nlos_core::start::{fingerprint, search_heading, Candidate, HeadingProblem, HeadingSearch};
use std::path::{Path, PathBuf};

use super::kept_folder::KeptFolder;

/// The search of `hp`, from the cache under `dir` when it holds it, else run (and kept there).
pub fn search(dir: &Path, hp: &HeadingProblem, sc: &SearchConfig) -> Option<HeadingSearch> {
    kept_or_run(key_path(dir, hp, sc).as_ref(), || search_heading(hp, sc))
}

/// The search kept under `key`, else `run`'s (kept there): one run per key at a time searches,
/// a run beside it waits on the lock and then reads what the first kept.
fn kept_or_run(
    key: Option<&KeyPath>,
    run: impl FnOnce() -> Option<HeadingSearch>,
) -> Option<HeadingSearch> {
    if let Some(h) = key.and_then(|k| read(&k.path)) {
        return Some(h);
    }
    let _lock = key.and_then(lock);
    if let Some(h) = key.and_then(|k| read(&k.path)) {
        return Some(h);
    }
    let h = run()?;
    if let Some(k) = key {
        k.folder.forget_other_builds(&[".txt", ".lock"]);
        write(k, &h);
    }
    Some(h)
}

/// The key's lock file, held (released when dropped); `None` where the folder cannot be made
/// or the file system cannot lock.
fn lock(k: &KeyPath) -> Option<std::fs::File> {
    if !k.folder.prepare() {
        return None;
    }
    let f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(k.path.with_extension("lock"))
        .ok()?;
    f.lock().ok()?;
    Some(f)
}

/// Where a search is kept: `.start-search/<build>-<fingerprint>.txt` under `dir`.
struct KeyPath {
    /// the folder of kept searches
    folder: KeptFolder,
    /// the whole file
    path: PathBuf,
}

/// The key of `hp`'s search; `None` when the binary cannot be identified.
fn key_path(dir: &Path, hp: &HeadingProblem, sc: &SearchConfig) -> Option<KeyPath> {
    let folder = KeptFolder::of(dir, ".start-search")?;
    let path = folder.file(fingerprint(hp, sc), "txt");
    Some(KeyPath { folder, path })
}

/// The kept search: `yaw cost runner_up t0 t1 runner_up_bound` and one `yaw cost readings
/// complete` line per candidate, each f64 as its 16 hex digits, each flag 0 or 1.
fn text(h: &HeadingSearch) -> String {
    let b = |x: f64| format!("{:016x}", x.to_bits());
    let mut s = format!(
        "{} {} {} {} {} {}\n",
        b(h.yaw),
        b(h.cost),
        b(h.runner_up),
        b(h.window.0),
        b(h.window.1),
        u8::from(h.runner_up_bound)
    );
    for c in &h.candidates {
        let whole = u8::from(c.complete);
        s += &format!("{} {} {} {whole}\n", b(c.yaw), b(c.cost), c.readings);
    }
    s
}

/// A flag written as 0 or 1.
fn flag(w: &str) -> Option<bool> {
    match w {
        "0" => Some(false),
        "1" => Some(true),
        _ => None,
    }
}

fn read(path: &Path) -> Option<HeadingSearch> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut lines = text.lines();
    let f = |w: &str| u64::from_str_radix(w, 16).ok().map(f64::from_bits);
    let head: Vec<&str> = lines.next()?.split(' ').collect();
    let [y, c, r, t0, t1, bound] = head[..] else {
        return None;
    };
    let [yaw, cost, runner_up, t0, t1] = [f(y)?, f(c)?, f(r)?, f(t0)?, f(t1)?];
    let candidates = lines
        .map(|l| {
            let w: Vec<&str> = l.split(' ').collect();
            match w[..] {
                [y, c, n, whole] => Some(Candidate {
                    yaw: f(y)?,
                    cost: f(c)?,
                    readings: n.parse().ok()?,
                    complete: flag(whole)?,
                }),
                _ => None,
            }
        })
        .collect::<Option<Vec<_>>>()?;
    Some(HeadingSearch {
        yaw,
        cost,
        runner_up,
        runner_up_bound: flag(bound)?,
        window: (t0, t1),
        candidates,
    })
}

/// Keep the search (written whole, then renamed: a run beside it reads all of it or nothing).
fn write(k: &KeyPath, h: &HeadingSearch) {
    if let Some(mut w) = k.folder.begin(&k.path) {
        if w.write(text(h).as_bytes()).is_ok() {
            w.commit();
        }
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
            runner_up_bound: true,
            window: (12.005, 72.005),
            candidates: vec![
                Candidate {
                    yaw: 0.1,
                    cost: 7.25,
                    readings: 41,
                    complete: false,
                },
                Candidate {
                    yaw: -0.0,
                    cost: 1e-300,
                    readings: 0,
                    complete: true,
                },
            ],
        };
        let d = tempfile::tempdir().unwrap();
        let folder = KeptFolder {
            dir: d.path().join(".start-search"),
            build: "b0".into(),
        };
        let k = KeyPath {
            path: folder.dir.join("k.txt"),
            folder,
        };
        let p = k.path.clone();
        write(&k, &h);
        let r = read(&p).unwrap();
        assert_eq!(r.yaw.to_bits(), h.yaw.to_bits());
        assert_eq!(r.cost.to_bits(), h.cost.to_bits());
        assert_eq!(r.runner_up, h.runner_up);
        assert_eq!(r.runner_up_bound, h.runner_up_bound);
        assert_eq!(r.window, h.window);
        assert_eq!(r.candidates, h.candidates);
        assert_eq!(r.candidates[1].yaw.to_bits(), (-0.0f64).to_bits());
        // a spoilt file is no cache
        std::fs::write(&p, "zz\n").unwrap();
        assert!(read(&p).is_none());
    }

    #[test]
    fn runs_started_together_search_once_and_read_the_same_result() {
        let d = tempfile::tempdir().unwrap();
        let dir = d.path().join(".start-search");
        let key = KeyPath {
            path: dir.join("b0-f0.txt"),
            folder: KeptFolder {
                dir,
                build: "b0".into(),
            },
        };
        let searches = std::sync::atomic::AtomicUsize::new(0);
        let run = || {
            searches.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            // long enough that the other threads arrive while this one searches
            std::thread::sleep(std::time::Duration::from_millis(200));
            Some(HeadingSearch {
                yaw: 0.25,
                cost: 3.0,
                runner_up: 9.0,
                runner_up_bound: false,
                window: (1.0, 61.0),
                candidates: Vec::new(),
            })
        };
        let yaws: Vec<f64> = std::thread::scope(|s| {
            let hs: Vec<_> = (0..4)
                .map(|_| s.spawn(|| kept_or_run(Some(&key), run).unwrap().yaw))
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert_eq!(yaws, vec![0.25; 4]);
        assert_eq!(searches.load(std::sync::atomic::Ordering::SeqCst), 1);
        // another build's search and lock file are removed when this build keeps one
        let other = [
            key.folder.dir.join("b9-f0.txt"),
            key.folder.dir.join("b9-f0.lock"),
        ];
        for p in &other {
            std::fs::write(p, "").unwrap();
        }
        let key2 = KeyPath {
            path: key.folder.dir.join("b0-f1.txt"),
            ..key
        };
        assert!(kept_or_run(Some(&key2), run).is_some());
        assert!(other.iter().all(|p| !p.exists()));
        assert!(key2.path.exists() && key2.path.with_extension("lock").exists());
    }
}
