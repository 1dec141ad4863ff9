//! Reading an MCAP file: every message of the wanted topics, checked against its type, decoded.

use super::ros2::{decode, MsgKind, Sample};
use super::topics::Stream;
use std::collections::BTreeMap;
use std::path::Path;

/// Which time a sample is filed under.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StampSource {
    /// the message's header stamp (the sensor's clock: the contract's raw time)
    Header,
    /// the time the recorder logged it (the recording computer's clock)
    Log,
}

/// One decoded message and when it was logged.
#[derive(Debug, Clone, PartialEq)]
pub struct Logged {
    /// the time it is filed under, ns (header stamp or log time)
    pub stamp_ns: i64,
    /// the values in the contract's units
    pub values: Vec<f64>,
    /// its position in the file among its topic's messages (the first logged wins a tie)
    pub order: usize,
}

/// The messages of each wanted topic, in file order.
pub type Messages = BTreeMap<String, Vec<Logged>>;

/// Read `path` and decode every message on the topics of `streams`. A topic missing, of another
/// type or encoding, or without messages, and a message that does not decode, are errors.
pub fn read(path: &Path, streams: &[Stream], source: StampSource) -> anyhow::Result<Messages> {
    let bytes =
        std::fs::read(path).map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", path.display()))?;
    let want: BTreeMap<&str, MsgKind> =
        streams.iter().map(|s| (s.topic.as_str(), s.kind)).collect();
    let mut out: Messages = BTreeMap::new();
    let mut seen: BTreeMap<String, String> = BTreeMap::new();
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| not_mcap(path, e))?;
    for (i, m) in stream.enumerate() {
        let m = m.map_err(|e| not_mcap(path, e))?;
        let ch = &m.channel;
        let type_name = ch.schema.as_ref().map_or("", |s| s.name.as_str());
        seen.entry(ch.topic.clone())
            .or_insert_with(|| type_name.to_string());
        let Some(&kind) = want.get(ch.topic.as_str()) else {
            continue;
        };
        if type_name != kind.type_name() || ch.message_encoding != "cdr" {
            anyhow::bail!(
                "{}: topic `{}` carries {} ({} encoded), not {} (cdr)",
                path.display(),
                ch.topic,
                if type_name.is_empty() {
                    "no schema"
                } else {
                    type_name
                },
                ch.message_encoding,
                kind.type_name()
            );
        }
        let sample: Sample = decode(kind, &m.data).map_err(|e| {
            anyhow::anyhow!(
                "{}: message {} (topic `{}`, log time {} ns): {e}",
                path.display(),
                i + 1,
                ch.topic,
                m.log_time
            )
        })?;
        let list = out.entry(ch.topic.clone()).or_default();
        let stamp_ns = match source {
            StampSource::Header => sample.stamp_ns,
            StampSource::Log => m.log_time as i64,
        };
        list.push(Logged {
            stamp_ns,
            values: sample.values,
            order: list.len(),
        });
    }
    for s in streams {
        if !seen.contains_key(&s.topic) {
            let listed: Vec<String> = seen.iter().map(|(t, ty)| format!("{t} ({ty})")).collect();
            anyhow::bail!(
                "{}: no topic `{}` (the file has {})",
                path.display(),
                s.topic,
                if listed.is_empty() {
                    "no messages".to_string()
                } else {
                    listed.join(", ")
                }
            );
        }
    }
    Ok(out)
}

fn not_mcap(path: &Path, e: mcap::McapError) -> anyhow::Error {
    anyhow::anyhow!("{}: not a readable MCAP file: {e}", path.display())
}
