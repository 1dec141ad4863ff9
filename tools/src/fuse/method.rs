//! What `fuse --method` and `--filter` name: dead reckoning, plain strapdown, or the Kalman
//! filter over a set of observations.

use nlos_core::fusion::FilterKind;

/// An observation stream the Kalman methods fuse.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Obs {
    /// UWB angle of arrival and TDoA (synced/uwb.csv)
    Uwb,
    /// MILPS cycles (milps/cycles.parquet)
    Milps,
    /// baseline adjustments (baselines/baselines.parquet)
    Baseline,
}

impl Obs {
    fn parse(s: &str) -> Option<Obs> {
        match s {
            "uwb" => Some(Obs::Uwb),
            "milps" => Some(Obs::Milps),
            "baseline" => Some(Obs::Baseline),
            _ => None,
        }
    }
}

/// The kind of a run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MethodKind {
    /// dead reckoning (seed ch. 5)
    Dr,
    /// plain integration of the raw signals
    Strapdown,
    /// the Kalman filter over these observations (not baselines alone)
    Filter(Vec<Obs>),
}

/// `--method` as given (its text names the run) and what it means.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Method {
    /// the text as given, e.g. `uwb+milps`
    pub name: String,
    /// what it runs
    pub kind: MethodKind,
}

impl Method {
    /// Whether the Kalman filter fuses `o`.
    pub fn fuses(&self, o: Obs) -> bool {
        matches!(&self.kind, MethodKind::Filter(v) if v.contains(&o))
    }
    /// Whether this is a Kalman method.
    pub fn is_filter(&self) -> bool {
        matches!(self.kind, MethodKind::Filter(_))
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Method, String> {
        let bad = || {
            format!(
                "--method {}: expected dr, strapdown, uwb, milps, uwb+baseline, uwb+milps, \
                 milps+baseline or uwb+milps+baseline",
                crate::clip(s, 40)
            )
        };
        let kind = match s {
            "dr" => MethodKind::Dr,
            "strapdown" => MethodKind::Strapdown,
            _ => {
                let parts: Option<Vec<Obs>> = s.split('+').map(Obs::parse).collect();
                let parts = parts.ok_or_else(bad)?;
                let repeated = (1..parts.len()).any(|i| parts[..i].contains(&parts[i]));
                if repeated || parts == [Obs::Baseline] {
                    return Err(bad());
                }
                MethodKind::Filter(parts)
            }
        };
        Ok(Method {
            name: s.to_string(),
            kind,
        })
    }
}

/// `--filter`: the filter of the Kalman methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FilterArg {
    /// iterated Kalman filter (6.2)–(6.9), the seed's default
    Ikf,
    /// one iteration of the IKF
    Ekf,
    /// adaptive, Q_ll scaled by the MILPS innovations (6.10)–(6.13)
    AkfLl,
    /// adaptive, Q_xx scaled
    AkfXx,
    /// unscented update (A.1)–(A.15)
    Ukf,
}

impl From<FilterArg> for FilterKind {
    fn from(f: FilterArg) -> FilterKind {
        match f {
            FilterArg::Ikf => FilterKind::Ikf,
            FilterArg::Ekf => FilterKind::Ekf,
            FilterArg::AkfLl => FilterKind::AkfLl,
            FilterArg::AkfXx => FilterKind::AkfXx,
            FilterArg::Ukf => FilterKind::Ukf,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn methods_parse_and_refuse() {
        let m: Method = "uwb+milps".parse().unwrap();
        assert!(m.fuses(Obs::Uwb) && m.fuses(Obs::Milps) && !m.fuses(Obs::Baseline));
        assert_eq!("dr".parse::<Method>().unwrap().kind, MethodKind::Dr);
        for bad in ["uwb+uwb", "baseline", "uwbb", "", "dr+uwb"] {
            assert!(bad.parse::<Method>().is_err(), "{bad}");
        }
    }
}
