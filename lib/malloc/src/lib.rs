//! glibc's allocator, set once at a tool's start for how the tools work: buffers of a few
//! hundred kilobytes to a few megabytes (a row group's columns, a writer's pages, a store's
//! chunk) made on one thread and freed on another, again and again. Left alone, glibc maps each
//! buffer over its threshold (128 KiB at the start) on its own and unmaps it when freed, and
//! keeps one heap per thread: every new buffer is fresh pages, each a page fault the kernel
//! zeroes. Here the threshold starts where glibc's own rule lets it rise to (32 MiB, the heap
//! keeping twice that free before it trims), and all threads share one heap, so that what one
//! thread frees the next buffer reuses (docs/benchmarks.md, "The allocator").
//!
//! A user who sets glibc's malloc tunables (`GLIBC_TUNABLES=glibc.malloc.…`) keeps them; on other
//! systems nothing is done. Results never depend on it: where memory comes from changes no bit.

/// Buffers up to this size come from the heap (glibc's ceiling for its dynamic threshold).
pub const MMAP_THRESHOLD: i32 = 32 << 20;
/// Free memory the heap keeps at its top before returning it (twice the threshold, as glibc's
/// dynamic rule sets it).
pub const TRIM_THRESHOLD: i32 = 64 << 20;

/// How the allocator was left.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tuning {
    /// the thresholds and the one heap are set
    Set,
    /// the user's `GLIBC_TUNABLES` name malloc settings: left as they are
    UserTunables,
    /// glibc refused a setting (the ones before it stay)
    Refused,
    /// not glibc: nothing to set
    Unsupported,
}

/// Whether a `GLIBC_TUNABLES` value sets any of malloc's tunables.
pub fn names_malloc(tunables: &str) -> bool {
    tunables
        .split(':')
        .any(|t| t.trim_start().starts_with("glibc.malloc."))
}

/// Set glibc's allocator for the tools (see the module doc); call it first in `main`, before any
/// thread starts.
pub fn tune() -> Tuning {
    if std::env::var("GLIBC_TUNABLES").is_ok_and(|t| names_malloc(&t)) {
        return Tuning::UserTunables;
    }
    set()
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn set() -> Tuning {
    let settings = [
        (libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD),
        (libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD),
        (libc::M_ARENA_MAX, 1),
    ];
    for (param, value) in settings {
        // SAFETY: mallopt only sets the allocator's parameters, which glibc allows at any time
        // from any thread; it returns 0 for a value it does not take.
        #[allow(unsafe_code)]
        let ok = unsafe { libc::mallopt(param, value) };
        if ok != 1 {
            return Tuning::Refused;
        }
    }
    Tuning::Set
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn set() -> Tuning {
    Tuning::Unsupported
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_users_malloc_tunables_are_recognised() {
        assert!(names_malloc("glibc.malloc.arena_max=2"));
        assert!(names_malloc(
            "glibc.cpu.hwcaps=-AVX:glibc.malloc.trim_threshold=1"
        ));
        assert!(!names_malloc("glibc.cpu.hwcaps=-AVX"));
        assert!(!names_malloc(""));
    }

    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[test]
    fn glibc_takes_every_setting() {
        // (a test binary's GLIBC_TUNABLES would skip it: set() itself is what is checked)
        assert_eq!(set(), Tuning::Set);
    }
}
