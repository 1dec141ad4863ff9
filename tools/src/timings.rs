//! Where a run's time went (`--timings`): the wall time of each of its steps and, where the
//! system tells (Linux's /proc), the page faults each took and the run's peak memory. The page
//! faults matter: a first touch of fresh memory costs a fault, and on an 11-minute campaign they
//! are a third of `fuse`'s CPU time (docs/benchmarks.md).

use std::fmt::{Display, Write};
use std::time::Instant;

/// One step's share.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step<P> {
    /// the step
    pub phase: P,
    /// wall time, ms
    pub ms: f64,
    /// minor page faults of the whole process during the step (`None`: not known here)
    pub faults: Option<u64>,
}

/// The steps of one run, in order, each ended by [`Timings::mark`].
pub struct Timings<P> {
    /// `None` when not asked for: marks cost nothing then
    clock: Option<Clock>,
    steps: Vec<Step<P>>,
}

/// The run's start and the last mark.
struct Clock {
    start: Instant,
    last: Instant,
    faults_last: Option<u64>,
}

impl<P: Copy + Display> Timings<P> {
    /// Timings that are taken only when `enabled`.
    pub fn new(enabled: bool) -> Self {
        let now = Instant::now();
        Self {
            clock: enabled.then(|| Clock {
                start: now,
                last: now,
                faults_last: minor_faults(),
            }),
            steps: Vec::new(),
        }
    }

    /// The step `phase` ends now.
    pub fn mark(&mut self, phase: P) {
        let Some(c) = &mut self.clock else { return };
        let now = Instant::now();
        let faults = minor_faults();
        self.steps.push(Step {
            phase,
            ms: (now - c.last).as_secs_f64() * 1e3,
            faults: faults.zip(c.faults_last).map(|(a, b)| a.saturating_sub(b)),
        });
        (c.last, c.faults_last) = (now, faults);
    }

    /// The steps marked so far.
    pub fn steps(&self) -> &[Step<P>] {
        &self.steps
    }

    /// One line: `tool: timings: <phase> 12.3 ms (4 567 page faults), …; 290.1 ms in all, peak
    /// RSS 169 MB` (`None` when not asked for).
    pub fn line(&self, tool: &str) -> Option<String> {
        let c = self.clock.as_ref()?;
        let mut s = format!("{tool}: timings: ");
        for (i, st) in self.steps.iter().enumerate() {
            let sep = if i == 0 { "" } else { ", " };
            let _ = write!(s, "{sep}{} {:.1} ms", st.phase, st.ms);
            if let Some(f) = st.faults {
                let _ = write!(s, " ({f} page faults)");
            }
        }
        let all = (c.last - c.start).as_secs_f64() * 1e3;
        let _ = write!(s, "; {all:.1} ms in all");
        if let Some(mb) = peak_rss_mb() {
            let _ = write!(s, ", peak RSS {mb} MB");
        }
        Some(s)
    }
}

/// The process's minor page faults so far (field 10 of /proc/self/stat), where there is one.
fn minor_faults() -> Option<u64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // the fields after the command name, which is in parentheses and may hold spaces
    let rest = stat.rsplit_once(')')?.1;
    rest.split_whitespace().nth(7)?.parse().ok()
}

/// The process's peak resident memory (VmHWM of /proc/self/status), MB.
fn peak_rss_mb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Phase {
        Touch,
        Rest,
    }

    impl Display for Phase {
        fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str(match self {
                Phase::Touch => "touching",
                Phase::Rest => "resting",
            })
        }
    }

    #[test]
    fn each_step_gets_its_time_and_the_faults_of_the_memory_it_touched() {
        let mut t = Timings::new(true);
        // 64 MB of fresh pages: a fault per page (4 KB, or 2 MB where huge pages are on)
        let mut v = vec![0u8; 64 << 20];
        for i in (0..v.len()).step_by(4096) {
            v[i] = 1;
        }
        assert_eq!(
            v.iter().step_by(4096).map(|&b| b as usize).sum::<usize>(),
            16384
        );
        t.mark(Phase::Touch);
        std::thread::sleep(std::time::Duration::from_millis(20));
        t.mark(Phase::Rest);
        let s = t.steps();
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].phase, s[1].phase), (Phase::Touch, Phase::Rest));
        assert!(s[1].ms >= 20.0, "{:?}", s[1]);
        if let (Some(touch), Some(rest)) = (s[0].faults, s[1].faults) {
            assert!(touch >= 16 && rest < touch, "{touch} then {rest}");
        }
        let line = t.line("tool").unwrap();
        assert!(line.starts_with("tool: timings: touching "), "{line}");
        assert!(
            line.contains(", resting ") && line.contains(" ms in all"),
            "{line}"
        );
        drop(v);
    }

    #[test]
    fn timings_not_asked_for_mark_nothing_and_print_nothing() {
        let mut t = Timings::new(false);
        t.mark(Phase::Touch);
        assert!(t.steps().is_empty());
        assert_eq!(t.line("tool"), None);
    }
}
