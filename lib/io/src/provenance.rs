//! Provenance metadata of outputs (after nyx: every file says what made it).

use std::time::{SystemTime, UNIX_EPOCH};

/// What made an output file.
#[derive(Debug, Clone, PartialEq)]
pub struct Provenance {
    /// tool name, e.g. `simulate`
    pub tool: String,
    /// tool version
    pub version: String,
    /// creation time, RFC 3339 UTC
    pub created: String,
    /// input files (and parameters) it was made from
    pub inputs: Vec<String>,
    /// further key-value pairs (e.g. `nlos.method` of a `fuse` track)
    pub extra: Vec<(String, String)>,
}

impl Provenance {
    /// Provenance stamped now (or at `SOURCE_DATE_EPOCH` when set).
    pub fn now(tool: &str, version: &str, inputs: Vec<String>) -> Self {
        let secs = std::env::var("SOURCE_DATE_EPOCH")
            .ok()
            .and_then(|s| s.trim().parse::<i64>().ok())
            .unwrap_or_else(|| {
                SystemTime::now()
                    .duration_since(UNIX_EPOCH)
                    .map(|d| d.as_secs() as i64)
                    .unwrap_or(0)
            });
        Self {
            tool: tool.into(),
            version: version.into(),
            created: rfc3339(secs),
            inputs,
            extra: Vec::new(),
        }
    }

    /// Add a key-value pair.
    pub fn with(mut self, key: &str, value: &str) -> Self {
        self.extra.push((key.into(), value.into()));
        self
    }

    /// As key-value pairs (`nlos.tool`, `nlos.version`, `nlos.created`, `nlos.inputs`).
    pub fn pairs(&self) -> Vec<(String, String)> {
        vec![
            ("nlos.tool".into(), self.tool.clone()),
            ("nlos.version".into(), self.version.clone()),
            ("nlos.created".into(), self.created.clone()),
            ("nlos.inputs".into(), self.inputs.join("\n")),
        ]
        .into_iter()
        .chain(self.extra.iter().cloned())
        .collect()
    }
}

/// Seconds since the epoch as `YYYY-MM-DDTHH:MM:SSZ` (proleptic Gregorian, H. Hinnant's civil date).
pub fn rfc3339(secs: i64) -> String {
    let days = secs.div_euclid(86_400);
    let sod = secs.rem_euclid(86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        sod / 3600,
        sod % 3600 / 60,
        sod % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_dates() {
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00Z");
        assert_eq!(rfc3339(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(rfc3339(1_796_601_600 + 3661), "2026-12-07T01:01:01Z");
    }
}
