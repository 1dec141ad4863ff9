//! Where a run keeps what it must look at again after its forward pass (the smoother's nodes):
//! a [`Store`] is an append-only list with truncation (a re-run after a lost lock takes back its
//! last entries) and `pop` from the end (the RTS pass runs back to front). A `Vec` is the store
//! in memory; `nlos_io::spill` keeps the older entries in a temporary file, so that a ten-hour
//! run does not hold its 700 000 nodes in memory. This crate never touches files: it only names
//! what a store must do, and how an entry is written as numbers ([`Record`]).

use crate::kalman::RtsNode;
use nalgebra::{Const, SMatrix, SVector};

/// An append-only list that may be cut back, and is read back to front.
pub trait Store<T> {
    /// Append an entry.
    fn push(&mut self, x: T);
    /// The number of entries.
    fn len(&self) -> usize;
    /// True when it holds no entry.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Keep the first `n` entries.
    fn truncate(&mut self, n: usize);
    /// Take the last entry; `None` when empty (or when it cannot be read back: the store then
    /// says why, see `nlos_io::spill::Spill::error`).
    fn pop(&mut self) -> Option<T>;
    /// The entries before `n` are final: no `truncate` cuts into them any more, so a store may
    /// hand them on (the `fuse` tool writes the filtered track as its rows settle). Nothing by
    /// default.
    fn settle(&mut self, _n: usize) {}
}

impl<T> Store<T> for Vec<T> {
    fn push(&mut self, x: T) {
        Vec::push(self, x);
    }
    fn len(&self) -> usize {
        Vec::len(self)
    }
    fn truncate(&mut self, n: usize) {
        Vec::truncate(self, n);
    }
    fn pop(&mut self) -> Option<T> {
        Vec::pop(self)
    }
}

/// A store that keeps nothing but the count of what it was given: for a run whose entries
/// nobody reads (the start search's candidates keep no track), so that they cost no memory.
/// `pop` gives nothing back.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Discard {
    len: usize,
}

impl<T> Store<T> for Discard {
    fn push(&mut self, _: T) {
        self.len += 1;
    }
    fn len(&self) -> usize {
        self.len
    }
    fn truncate(&mut self, n: usize) {
        self.len = self.len.min(n);
    }
    fn pop(&mut self) -> Option<T> {
        None
    }
}

/// An entry written as a fixed number of f64 (bit for bit: it reads back equal).
pub trait Record: Sized {
    /// The number of f64 of one entry.
    const LEN: usize;
    /// Write the entry into `out` (`LEN` numbers).
    fn write(&self, out: &mut [f64]);
    /// The entry written in `v` (`LEN` numbers).
    fn read(v: &[f64]) -> Self;
}

/// The fusion's smoother node: 10-state means, covariances and the transition.
pub type Node10 = RtsNode<Const<10>>;

/// The 55 entries on and above the diagonal of a 10 × 10 matrix, column by column.
const UPPER: usize = 55;

/// A covariance's upper triangle into `out` (its lower half is its mirror).
fn write_upper(m: &SMatrix<f64, 10, 10>, out: &mut [f64]) {
    let mut at = 0;
    for c in 0..10 {
        out[at..at + c + 1].copy_from_slice(&m.column(c).as_slice()[..c + 1]);
        at += c + 1;
    }
}

/// The symmetric matrix of [`write_upper`]'s numbers.
fn read_upper(v: &[f64]) -> SMatrix<f64, 10, 10> {
    let mut m = SMatrix::<f64, 10, 10>::zeros();
    let mut at = 0;
    for c in 0..10 {
        for r in 0..=c {
            m[(r, c)] = v[at + r];
            m[(c, r)] = v[at + r];
        }
        at += c + 1;
    }
    m
}

/// A node as 230 numbers: the covariances by their upper triangles (the filter keeps them
/// exactly symmetric: the updates symmetrise, `f_q_ft` and the re-lay mirror), so a node reads
/// back to the bit; 28 % less than whole matrices in a temporary file (`nlos_io::spill`).
impl Record for Node10 {
    const LEN: usize = 10 + UPPER + 10 + UPPER + 100;
    fn write(&self, out: &mut [f64]) {
        let (pf, xp, pp, f) = (10, 10 + UPPER, 20 + UPPER, 20 + 2 * UPPER);
        out[..10].copy_from_slice(self.xf.as_slice());
        write_upper(&self.pf, &mut out[pf..xp]);
        out[xp..pp].copy_from_slice(self.xp.as_slice());
        write_upper(&self.pp, &mut out[pp..f]);
        out[f..].copy_from_slice(self.f.as_slice());
    }
    fn read(v: &[f64]) -> Self {
        let (pf, xp, pp, f) = (10, 10 + UPPER, 20 + UPPER, 20 + 2 * UPPER);
        Node10 {
            xf: SVector::<f64, 10>::from_column_slice(&v[..10]),
            pf: read_upper(&v[pf..xp]),
            xp: SVector::<f64, 10>::from_column_slice(&v[xp..pp]),
            pp: read_upper(&v[pp..f]),
            f: SMatrix::<f64, 10, 10>::from_column_slice(&v[f..f + 100]),
        }
    }
}

/// A node held as its record's numbers ([`Node10`]'s 230): a store of them keeps a node in
/// 1 840 bytes of memory instead of 2 560, so that 39 % more fit the memory bound before any
/// goes to the temporary file (an 11-minute run's 14 300 in the default 32 MB).
#[derive(Debug, Clone, Copy)]
pub struct PackedNode([f64; Node10::LEN]);

impl PackedNode {
    /// `n` as its numbers.
    pub fn pack(n: &Node10) -> Self {
        let mut v = [0.0; Node10::LEN];
        n.write(&mut v);
        Self(v)
    }

    /// The node, to the bit.
    pub fn unpack(&self) -> Node10 {
        Node10::read(&self.0)
    }
}

impl Record for PackedNode {
    const LEN: usize = Node10::LEN;
    fn write(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.0);
    }
    fn read(v: &[f64]) -> Self {
        Self(v.try_into().expect("a node's numbers"))
    }
}

/// A store of nodes that keeps them packed ([`PackedNode`]) in the store `S`.
pub struct PackedNodes<S>(pub S);

impl<S: Store<PackedNode>> Store<Node10> for PackedNodes<S> {
    fn push(&mut self, x: Node10) {
        self.0.push(PackedNode::pack(&x));
    }
    fn len(&self) -> usize {
        self.0.len()
    }
    fn truncate(&mut self, n: usize) {
        self.0.truncate(n);
    }
    fn pop(&mut self) -> Option<Node10> {
        self.0.pop().map(|p| p.unpack())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_discarding_store_counts_and_cuts_back_like_a_vec_but_keeps_nothing() {
        let (mut d, mut v) = (Discard::default(), Vec::new());
        for i in 0..5 {
            Store::push(&mut d, i);
            Store::push(&mut v, i);
        }
        Store::<i32>::truncate(&mut d, 3);
        Store::truncate(&mut v, 3);
        Store::<i32>::truncate(&mut d, 7);
        assert_eq!(Store::<i32>::len(&d), Store::len(&v));
        assert_eq!(Store::<i32>::pop(&mut d), None);
    }

    use super::*;

    #[test]
    fn a_node_reads_back_to_the_bit() {
        let val = |i: usize| (i as f64 * 0.37).sin() / 3.0;
        let m = |o: usize| SMatrix::<f64, 10, 10>::from_fn(|r, c| val(o + 10 * c + r));
        // covariances are symmetric, the transition is not
        let sym =
            |o: usize| SMatrix::<f64, 10, 10>::from_fn(|r, c| val(o + r.max(c) * 10 + r.min(c)));
        let n = Node10 {
            xf: SVector::<f64, 10>::from_fn(|r, _| val(r)),
            pf: sym(10),
            xp: SVector::<f64, 10>::from_fn(|r, _| -val(r + 3)),
            pp: sym(500),
            f: m(900),
        };
        assert_ne!(n.f, n.f.transpose());
        let mut v = vec![0.0; Node10::LEN];
        n.write(&mut v);
        let r = Node10::read(&v);
        assert_eq!((r.xf, r.pf, r.xp, r.pp, r.f), (n.xf, n.pf, n.xp, n.pp, n.f));
        // packed in a store, pushed, cut back and popped like a Vec of nodes
        let mut packed = PackedNodes(Vec::new());
        for k in 0..3 {
            let mut nk = n.clone();
            nk.xf[0] = k as f64;
            Store::push(&mut packed, nk);
        }
        Store::truncate(&mut packed, 2);
        assert_eq!(std::mem::size_of::<PackedNode>(), 1840);
        let last = Store::pop(&mut packed).expect("a node");
        assert_eq!(
            (last.xf[0], last.pf, last.pp, last.f),
            (1.0, n.pf, n.pp, n.f)
        );
        assert_eq!(Store::len(&packed), 1);
    }
}
