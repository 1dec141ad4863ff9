//! Order statistics without a sorted copy: the value of a given rank among n values that a
//! function computes on demand (a median Δt of a 10-hour stream without 56 MB of differences).

/// Bits of the key a digit pass looks at.
const DIGIT: u32 = 16;

/// The key whose unsigned order is [`f64::total_cmp`]'s: negative values with every bit
/// flipped, the others with the sign bit set.
fn key(x: f64) -> u64 {
    let b = x.to_bits();
    if b >> 63 == 1 {
        !b
    } else {
        b | (1 << 63)
    }
}

/// The value of a [`key`].
fn value(k: u64) -> f64 {
    f64::from_bits(if k >> 63 == 1 { k & !(1 << 63) } else { !k })
}

/// The value at index `rank` of `value(0..n)` sorted by [`f64::total_cmp`] (the same bits as
/// sorting a copy and indexing it): a radix selection, four passes over the values, 16 bits of
/// the key each, with one histogram of 65 536 counts. `None` when `rank ≥ n`.
pub fn select_rank(n: usize, value_at: impl Fn(usize) -> f64, rank: usize) -> Option<f64> {
    if rank >= n {
        return None;
    }
    let mut counts = vec![0usize; 1 << DIGIT];
    let (mut prefix, mut rank) = (0u64, rank);
    for pass in 0..(64 / DIGIT) {
        let shift = 64 - DIGIT * (pass + 1);
        // the keys whose higher digits are the prefix found so far
        let high = if pass == 0 {
            0
        } else {
            u64::MAX << (shift + DIGIT)
        };
        counts.iter_mut().for_each(|c| *c = 0);
        for i in 0..n {
            let k = key(value_at(i));
            if k & high == prefix {
                counts[((k >> shift) & ((1 << DIGIT) - 1)) as usize] += 1;
            }
        }
        let mut digit = 0;
        while rank >= counts[digit] {
            rank -= counts[digit];
            digit += 1;
        }
        prefix |= (digit as u64) << shift;
    }
    Some(value(prefix))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn sorted_at(v: &[f64], rank: usize) -> f64 {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        s[rank]
    }

    #[test]
    fn every_rank_is_the_sorted_copys_value_bit_for_bit() {
        let mut rng = Rng::new(9);
        let mut v: Vec<f64> = (0..2000).map(|_| rng.normal() * 1e3).collect();
        // ties, both zeros, infinities, tiny and huge magnitudes
        v.extend([
            0.0,
            -0.0,
            0.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e-300,
            -1e300,
            5.0,
            5.0,
        ]);
        for rank in (0..v.len()).step_by(7).chain([0, v.len() / 2, v.len() - 1]) {
            let got = select_rank(v.len(), |i| v[i], rank).unwrap();
            assert_eq!(got.to_bits(), sorted_at(&v, rank).to_bits(), "rank {rank}");
        }
        assert_eq!(select_rank(v.len(), |i| v[i], v.len()), None);
    }

    #[test]
    fn the_keys_order_is_total_cmps() {
        let xs = [
            f64::NEG_INFINITY,
            -2.5,
            -1e-310,
            -0.0,
            0.0,
            1e-310,
            3.0,
            f64::INFINITY,
        ];
        for w in xs.windows(2) {
            assert!(key(w[0]) < key(w[1]), "{} < {}", w[0], w[1]);
            assert_eq!(value(key(w[0])).to_bits(), w[0].to_bits());
        }
    }
}
