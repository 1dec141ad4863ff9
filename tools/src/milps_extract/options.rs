//! The options of `milps-extract` as types: the extraction method, the schedule's source, the
//! hard-iron offset, the gyro noise, a clock map and the plot window (clap value parsers).

use nlos_core::milps::Method;

/// `--method`: how a cycle's field is taken from its two clusters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Extraction {
    /// each slot's samples rotated into the body frame at its flip, then the seed's trend removal
    Derotate,
    /// the seed's trend removal
    Trend,
    /// raw cluster means
    Plain,
}

impl Extraction {
    /// The core's cluster differencing.
    pub fn method(self) -> Method {
        match self {
            Extraction::Derotate | Extraction::Trend => Method::Trend,
            Extraction::Plain => Method::Plain,
        }
    }
    /// Whether the samples are derotated with the stream's gyro first.
    pub fn derotates(self) -> bool {
        self == Extraction::Derotate
    }
    /// The name written into the cycles' metadata (`nlos.milps_method`).
    pub fn name(self) -> &'static str {
        match self {
            Extraction::Derotate => "derotate",
            Extraction::Trend => "trend",
            Extraction::Plain => "plain",
        }
    }
}

/// `--schedule`: the campaign's switching schedule or the one the reference IMU's flips show.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ScheduleSource {
    /// campaign.toml's [milps]
    Config,
    /// from the reference IMU's flips, identified by the modelled coil fields at its point
    Detect,
}

/// `--hard-iron`: the magnetometer's offset subtracted before the derotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HardIron {
    /// none subtracted
    None,
    /// x and y from a sphere fit to the stream's own samples
    Auto,
    /// given, mGs
    Fixed([f64; 3]),
}

impl std::fmt::Display for HardIron {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            HardIron::None => write!(f, "none"),
            HardIron::Auto => write!(f, "auto"),
            HardIron::Fixed([x, y, z]) => write!(f, "{x},{y},{z}"),
        }
    }
}

/// `--gyro-noise`: the gyro's white rate noise per sample, whose integration into the derotation
/// adds to each cycle's variance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GyroNoise {
    /// estimated from the stream's own rates
    Auto,
    /// left out
    None,
    /// given, rad/s per axis
    Fixed([f64; 3]),
}

/// A raw stream's clock onto the reference clock: t_ref = offset + (1 + drift·1e-6)·t.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClockMap {
    /// s
    pub offset_s: f64,
    /// ppm
    pub drift_ppm: f64,
}

impl ClockMap {
    /// t on the reference clock.
    pub fn apply(&self, t: f64) -> f64 {
        self.offset_s + (1.0 + self.drift_ppm * 1e-6) * t
    }
}

/// A comma-separated list of finite numbers, `None` if one does not parse.
fn numbers(s: &str) -> Option<Vec<f64>> {
    s.split(',')
        .map(|x| x.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect()
}

/// `--hard-iron none|auto|X,Y,Z`.
pub fn parse_hard_iron(s: &str) -> Result<HardIron, String> {
    match s {
        "none" => Ok(HardIron::None),
        "auto" => Ok(HardIron::Auto),
        _ => match numbers(s) {
            Some(v) if v.len() == 3 => Ok(HardIron::Fixed([v[0], v[1], v[2]])),
            _ => Err(format!(
                "--hard-iron {s}: expected none, auto or X,Y,Z in mGs"
            )),
        },
    }
}

/// `--gyro-noise auto|none|X|X,Y,Z` in °/s.
pub fn parse_gyro_noise(s: &str) -> Result<GyroNoise, String> {
    let bad =
        || format!("--gyro-noise {s}: expected auto, none, X or X,Y,Z in °/s (zero or positive)");
    match s {
        "auto" => Ok(GyroNoise::Auto),
        "none" => Ok(GyroNoise::None),
        _ => {
            let v = numbers(s)
                .filter(|v| v.iter().all(|x| *x >= 0.0))
                .ok_or_else(bad)?;
            let r: Vec<f64> = v.iter().map(|x| x.to_radians()).collect();
            match r.len() {
                1 => Ok(GyroNoise::Fixed([r[0]; 3])),
                3 => Ok(GyroNoise::Fixed([r[0], r[1], r[2]])),
                _ => Err(bad()),
            }
        }
    }
}

/// `--clock` / `--ref-clock OFFSET_S,DRIFT_PPM`.
pub fn parse_clock(s: &str) -> Result<ClockMap, String> {
    match numbers(s) {
        Some(v) if v.len() == 2 => Ok(ClockMap {
            offset_s: v[0],
            drift_ppm: v[1],
        }),
        _ => Err(format!("{s}: expected OFFSET_S,DRIFT_PPM")),
    }
}

/// `--window T0,T1` with T1 > T0.
pub fn parse_window(s: &str) -> Result<[f64; 2], String> {
    match numbers(s) {
        Some(w) if w.len() == 2 && w[1] > w[0] => Ok([w[0], w[1]]),
        _ => Err(format!("--window {s}: expected T0,T1 with T1 > T0")),
    }
}
