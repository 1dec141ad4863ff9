//! A column of a stream: the values from a global sample index on, older ones dropped.

use std::collections::VecDeque;

/// The samples `base..end()` of one per-sample column.
#[derive(Debug, Clone, Default)]
pub(super) struct Col<T = f64> {
    base: usize,
    v: VecDeque<T>,
}

impl<T: Copy> Col<T> {
    /// One past the last sample held.
    pub fn end(&self) -> usize {
        self.base + self.v.len()
    }

    /// Append sample `end()`.
    pub fn push(&mut self, x: T) {
        self.v.push_back(x);
    }

    /// Sample `k` (must be held).
    pub fn get(&self, k: usize) -> T {
        self.v[k - self.base]
    }

    /// A mutable sample `k` (must be held).
    pub fn get_mut(&mut self, k: usize) -> &mut T {
        &mut self.v[k - self.base]
    }

    /// Samples `a..b` in order (all held).
    pub fn range(&self, a: usize, b: usize) -> impl Iterator<Item = T> + '_ {
        self.v.range(a - self.base..b - self.base).copied()
    }

    /// Forget the samples before `k`.
    pub fn drop_before(&mut self, k: usize) {
        let n = k.saturating_sub(self.base).min(self.v.len());
        self.v.drain(..n);
        self.base += n;
    }

    /// Samples `a..b` moved out into a vector, the ones before `b` dropped.
    pub fn take_until(&mut self, b: usize) -> Vec<T> {
        let n = b.saturating_sub(self.base).min(self.v.len());
        self.base += n;
        self.v.drain(..n).collect()
    }
}

impl<T: Copy> Extend<T> for Col<T> {
    fn extend<I: IntoIterator<Item = T>>(&mut self, it: I) {
        self.v.extend(it);
    }
}
