//! What the clock fits read of an IMU stream, a row group at a time: the motion's starts and
//! stops (from the rest detector's running sums) and the magnetometer's switching edges. Memory
//! holds the times and the sums, or one row group and a few windows, never the stream's columns.

use nlos_core::milps::{EdgeStream, ThresholdStream};
use nlos_core::sync::{motion_events_of_sums, RestSums};
use nlos_io::columns::row_count;
use std::path::Path;

use crate::{for_each_row_batch, Increasing};

/// The windows of the edge detector, samples.
const EDGE_WINDOW: usize = 20;
/// The shortest time between two edges, s.
const EDGE_SEPARATION: f64 = 0.2;

/// The columns named, as the readers take them.
fn names(cols: &[&str]) -> Vec<String> {
    cols.iter().map(|c| c.to_string()).collect()
}

/// A stream's starts and stops of motion, s (sensor clock).
pub struct Motion {
    /// the starts
    pub starts: Vec<f64>,
    /// the stops
    pub stops: Vec<f64>,
}

/// The starts and stops of motion of the stream at `path`, whose times must increase strictly
/// ([`nlos_core::sync::motion_events`] with the default detector). Its running sums and times
/// are the largest memory `sync` holds (five numbers a sample).
pub fn motion_events(path: &Path) -> anyhow::Result<Motion> {
    let n = row_count(path)?.unwrap_or(0);
    let mut t = Vec::with_capacity(n);
    let mut sums = RestSums::with_capacity(n);
    let mut order = Increasing::default();
    let cols = names(&["t", "acc_x", "gyr_x", "gyr_y", "gyr_z"]);
    for_each_row_batch(path, &cols, |row0, c| {
        order.batch(path, row0, &c[0])?;
        t.extend_from_slice(&c[0]);
        sums.push_batch(&c[1], [&c[2], &c[3], &c[4]]);
        Ok(())
    })?;
    let dt0 = nlos_core::dr::median_dt(&t);
    let (starts, stops) = motion_events_of_sums(&t, &sums, dt0, &Default::default());
    Ok(Motion { starts, stops })
}

/// The switching edges of the stream at `path` (sensor clock) and its first time: the threshold
/// from the median step of mag_z in a first pass, the edges in a second
/// ([`nlos_core::milps::detect_edges`] with 20-sample windows, edges 0.2 s apart).
pub fn mag_edges(path: &Path) -> anyhow::Result<MagEdges> {
    let mut thr = ThresholdStream::default();
    for_each_row_batch(path, &names(&["mag_z"]), |_, c| {
        thr.push(&c[0]);
        Ok(())
    })?;
    let mut edges = EdgeStream::new(EDGE_WINDOW, thr.finish(EDGE_WINDOW), EDGE_SEPARATION);
    let mut first_t = None;
    let mut order = Increasing::default();
    let cols = names(&["t", "mag_x", "mag_y", "mag_z"]);
    for_each_row_batch(path, &cols, |row0, c| {
        order.batch(path, row0, &c[0])?;
        first_t = first_t.or(c[0].first().copied());
        edges.push(&c[0], [&c[1], &c[2], &c[3]]);
        Ok(())
    })?;
    Ok(MagEdges {
        edges: edges.finish(),
        first_t,
    })
}

/// A stream's switching edges.
pub struct MagEdges {
    /// the edges, s (sensor clock)
    pub edges: Vec<f64>,
    /// the stream's first time, s (none for an empty stream)
    pub first_t: Option<f64>,
}
