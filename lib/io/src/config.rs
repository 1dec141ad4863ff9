//! TOML configuration files: one-line errors that name the file, the line and the key.

use crate::{IoError, Result};
use nlos_core::campaign::CampaignConfig;
use nlos_core::testfield::TestField;
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// Line and column (1-based) of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rsplit('\n')
        .next()
        .map(|l| l.chars().count())
        .unwrap_or(0)
        + 1;
    (line, col)
}

/// Parse TOML text into `T`; errors read `<name>: line L, column C: <message>`.
pub fn parse_toml<T: DeserializeOwned>(text: &str, name: &str) -> Result<T> {
    toml::from_str(text).map_err(|e| {
        let mut msg = e.message().trim().replace('\n', " ");
        // serde lists every field it expected: keep the first few
        if let Some(k) = msg.find(", expected one of") {
            let list: Vec<&str> = msg[k + 17..].split(", ").take(4).collect();
            msg = format!(
                "{}, expected one of {}, …",
                &msg[..k],
                list.join(", ").trim()
            );
        }
        match e.span() {
            Some(sp) => {
                let (l, c) = line_col(text, sp.start);
                IoError::Content {
                    path: name.into(),
                    message: format!("line {l}, column {c}: {msg}"),
                }
            }
            None => IoError::Content {
                path: name.into(),
                message: msg,
            },
        }
    })
}

/// Load a TOML file into `T`.
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| IoError::os(path, e))?;
    parse_toml(&text, &path.display().to_string())
}

/// A campaign configuration with its test field resolved (inline, or `testfield_file` relative to
/// the campaign file).
#[derive(Debug, Clone)]
pub struct Campaign {
    /// the configuration as written (test field reference unresolved)
    pub config: CampaignConfig,
    /// the test field
    pub testfield: TestField,
    /// where the test field came from
    pub testfield_source: PathBuf,
}

/// Load a campaign configuration and its test field, and validate both.
pub fn load_campaign(path: &Path) -> Result<Campaign> {
    let config: CampaignConfig = load_toml(path)?;
    let (testfield, src) = match (&config.testfield, &config.testfield_file) {
        (Some(tf), None) => (tf.clone(), path.to_path_buf()),
        (None, Some(f)) => {
            let base = path.parent().unwrap_or(Path::new("."));
            let p = base.join(f);
            if !p.exists() {
                return Err(IoError::content(
                    path,
                    format!("testfield_file: no such file {}", p.display()),
                ));
            }
            (load_toml::<TestField>(&p)?, p)
        }
        (Some(_), Some(_)) => {
            return Err(IoError::content(
                path,
                "give either testfield_file or [testfield], not both",
            ))
        }
        (None, None) => {
            return Err(IoError::content(
                path,
                "missing key `testfield_file` (or an inline [testfield] table)",
            ))
        }
    };
    config
        .validate(&testfield)
        .map_err(|e| IoError::content(path, e.to_string()))?;
    Ok(Campaign {
        config,
        testfield,
        testfield_source: src,
    })
}

impl Campaign {
    /// The configuration as it is written into a campaign folder: test field inline, `seed` as used.
    pub fn resolved(&self, seed: u64) -> CampaignConfig {
        let mut c = self.config.clone();
        c.testfield_file = None;
        c.testfield = Some(self.testfield.clone());
        c.seed = seed;
        c
    }
}

/// Serialise a configuration to TOML.
pub fn to_toml<T: serde::Serialize>(v: &T, name: &str) -> Result<String> {
    toml::to_string(v).map_err(|e| IoError::content(name, e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_key_names_line_and_key() {
        #[derive(serde::Deserialize, Debug)]
        #[serde(deny_unknown_fields)]
        #[allow(dead_code)]
        struct A {
            x: f64,
        }
        let e = parse_toml::<A>("x = 1.0\nfoo = 2\n", "a.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("a.toml: line 2") && e.contains("foo") && !e.contains('\n'),
            "{e}"
        );
    }
}
