//! Reading what `milps/cycles.parquet` says about its extraction (docs/milps.md).

use nlos_core::campaign::{Milps, PositiveHalf};
use nlos_core::milps::{self, Method};
use nlos_io::Table;

use crate::milps_extract::options::Extraction;
use std::sync::Arc;

/// The cycles table's metadata key naming its extraction (`derotate`, `trend` or `plain`).
pub const METHOD_KEY: &str = "nlos.milps_method";

/// The cluster differencing a cycles table was extracted with: its `nlos.milps_method`
/// metadata (written by `milps-extract`); a table without it (written elsewhere) is taken as
/// `plain` where every slope column is 0, else as trend-removed.
pub fn extraction_method(ct: &Table) -> Method {
    use clap::ValueEnum;
    let named = ct.metadata.iter().find(|(k, _)| k == METHOD_KEY);
    match named.and_then(|(_, v)| Extraction::from_str(v, false).ok()) {
        Some(e) => e.method(),
        None => {
            let zero = |c: &str| ct.f64s(c).is_ok_and(|v| v.iter().all(|&x| x == 0.0));
            match ["slope_x", "slope_y", "slope_z"].iter().all(|c| zero(c)) {
                true => Method::Plain,
                false => Method::Trend,
            }
        }
    }
}

/// One cycle's extraction weights over its slot, (τ from the flip, weight): `milps::slot_weights`.
pub type Slot = Arc<[(f64, f64)]>;

/// The extraction's weights per cycle row, from the cycles' sample counts n_pos/n_neg (`None`
/// without those columns), the method from [`extraction_method`];
/// `dt` is the stream's sample step, s. Rows with the same counts share one weight vector,
/// its sum taken in `nodes` Gauss points per part ([`milps::compress_slot`]; 0: every sample).
pub fn slot_weights_per_row(ct: &Table, dt: f64, m: &Milps, nodes: usize) -> Option<Vec<Slot>> {
    let (a, b) = (ct.i64s("n_pos").ok()?, ct.i64s("n_neg").ok()?);
    let counts = a
        .iter()
        .zip(&b)
        .map(|(&a, &b)| (a.max(0) as usize, b.max(0) as usize));
    Some(slot_weights_for(ct, counts, dt, m, nodes))
}

/// The weights for the given (n_pos, n_neg) per row, the method from [`extraction_method`], in
/// `nodes` Gauss points per part (0: every sample).
pub fn slot_weights_for(
    ct: &Table,
    counts: impl IntoIterator<Item = (usize, usize)>,
    dt: f64,
    m: &Milps,
    nodes: usize,
) -> Vec<Slot> {
    let method = extraction_method(ct);
    let positive_first = matches!(m.positive_half, PositiveHalf::First);
    let mut cache: std::collections::HashMap<(usize, usize), Slot> = Default::default();
    counts
        .into_iter()
        .map(|(a, b)| {
            cache
                .entry((a, b))
                .or_insert_with(|| {
                    let w = milps::slot_weights(method, a, b, m.half_period_s, dt, positive_first);
                    milps::compress_slot(&w, nodes).into()
                })
                .clone()
        })
        .collect()
}
