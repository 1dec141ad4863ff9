//! One output table from its streams: each sorted by stamp with duplicates dropped, joined on the
//! first stream's stamps, the gaps found; and the one-line report of what was left out.

use super::recording::{Logged, Messages};
use super::ros2::seconds;
use super::topics::Stream;
use nlos_io::{Column, Table};
use std::collections::BTreeMap;

/// What happened to one stream.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamReport {
    /// its topic
    pub topic: String,
    /// messages read
    pub messages: usize,
    /// messages with a stamp seen before on the topic, dropped (the first logged is kept)
    pub duplicates: usize,
    /// … of which with other values than the kept one
    pub conflicting: usize,
    /// row stamps it has no message for (rows left out), for the streams joined on
    pub missing: usize,
    /// its stamps the first stream has no message at (messages not used)
    pub unused: usize,
}

/// A table and what making it left out.
#[derive(Debug, Clone)]
pub struct Assembled {
    /// t and the contract's columns
    pub table: Table,
    /// per stream, in the table's order
    pub streams: Vec<StreamReport>,
    /// rows written
    pub rows: usize,
    /// the median step between rows, s
    pub median_dt: f64,
    /// steps longer than 1.5 median steps, and the longest (s, at t)
    pub gaps: usize,
    /// the longest step and where it starts, s
    pub longest_gap: (f64, f64),
}

/// The samples of one topic by stamp, the first logged of each stamp kept.
fn dedupe(list: &[Logged], rep: &mut StreamReport) -> BTreeMap<i64, Vec<f64>> {
    let mut sorted: Vec<&Logged> = list.iter().collect();
    sorted.sort_by_key(|l| (l.stamp_ns, l.order));
    let mut out: BTreeMap<i64, Vec<f64>> = BTreeMap::new();
    for l in sorted {
        match out.get(&l.stamp_ns) {
            Some(kept) => {
                rep.duplicates += 1;
                if kept != &l.values {
                    rep.conflicting += 1;
                }
            }
            None => {
                out.insert(l.stamp_ns, l.values.clone());
            }
        }
    }
    out
}

/// Join `streams` (the first gives the rows) from `msgs` into the table of their columns.
pub fn assemble(what: &str, streams: &[Stream], msgs: &Messages) -> anyhow::Result<Assembled> {
    let mut reports = Vec::new();
    let mut by_stamp = Vec::new();
    for s in streams {
        let mut rep = StreamReport {
            topic: s.topic.clone(),
            messages: 0,
            duplicates: 0,
            conflicting: 0,
            missing: 0,
            unused: 0,
        };
        let list = msgs.get(&s.topic).map(Vec::as_slice).unwrap_or(&[]);
        rep.messages = list.len();
        if list.is_empty() {
            anyhow::bail!("{what}: topic `{}` has no messages", s.topic);
        }
        by_stamp.push(dedupe(list, &mut rep));
        reports.push(rep);
    }
    let keys: Vec<i64> = by_stamp[0]
        .keys()
        .copied()
        .filter(|k| by_stamp[1..].iter().all(|m| m.contains_key(k)))
        .collect();
    for (i, m) in by_stamp.iter().enumerate().skip(1) {
        reports[i].missing = by_stamp[0].keys().filter(|k| !m.contains_key(k)).count();
        reports[i].unused = m.keys().filter(|k| !by_stamp[0].contains_key(k)).count();
    }
    if keys.is_empty() {
        anyhow::bail!(
            "{what}: no stamp has a message on every topic ({}): nothing to write",
            streams
                .iter()
                .map(|s| s.topic.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let t: Vec<f64> = keys.iter().map(|&k| seconds(k)).collect();
    let mut table = Table::new().with("t", Column::F64(t.clone()));
    for (s, m) in streams.iter().zip(&by_stamp) {
        for (c, name) in s.kind.columns().iter().enumerate() {
            let col: Vec<f64> = keys.iter().map(|k| m[k][c]).collect();
            table.push(name, Column::F64(col));
        }
    }
    let (median_dt, gaps, longest_gap) = gaps_of(&t);
    Ok(Assembled {
        table,
        streams: reports,
        rows: keys.len(),
        median_dt,
        gaps,
        longest_gap,
    })
}

/// The median step, how many steps exceed 1.5 of it, and the longest step with its start.
fn gaps_of(t: &[f64]) -> (f64, usize, (f64, f64)) {
    let mut d: Vec<(f64, f64)> = t.windows(2).map(|w| (w[1] - w[0], w[0])).collect();
    if d.is_empty() {
        return (f64::NAN, 0, (0.0, t[0]));
    }
    let longest = d
        .iter()
        .copied()
        .fold((0.0, t[0]), |a, b| if b.0 > a.0 { b } else { a });
    d.sort_by(|a, b| a.0.total_cmp(&b.0));
    let median = d[d.len() / 2].0;
    let gaps = d.iter().filter(|x| x.0 > 1.5 * median).count();
    (median, gaps, longest)
}

impl Assembled {
    /// One line: rows, span and rate, and whatever was left out or found.
    pub fn summary(&self, name: &str) -> String {
        let t = self.table.f64s("t").unwrap_or_default();
        let mut parts = vec![format!(
            "{name}: {} rows, t {:.3} … {:.3} s ({:.1} Hz)",
            self.rows,
            t.first().copied().unwrap_or(f64::NAN),
            t.last().copied().unwrap_or(f64::NAN),
            1.0 / self.median_dt
        )];
        for s in &self.streams {
            if s.duplicates > 0 {
                parts.push(format!(
                    "{}: {} duplicate stamp(s) dropped, {} with other values (the first logged kept)",
                    s.topic, s.duplicates, s.conflicting
                ));
            }
            if s.missing > 0 {
                parts.push(format!(
                    "{} stamp(s) without a `{}` message left out",
                    s.missing, s.topic
                ));
            }
            if s.unused > 0 {
                parts.push(format!(
                    "{} `{}` message(s) at stamps without a `{}` message not used",
                    s.unused, s.topic, self.streams[0].topic
                ));
            }
        }
        if self.gaps > 0 {
            parts.push(format!(
                "{} gap(s) longer than 1.5 steps, the longest {:.3} s at t = {:.3} s",
                self.gaps, self.longest_gap.0, self.longest_gap.1
            ));
        }
        parts.join("; ")
    }
}
