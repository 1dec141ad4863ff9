//! Kalibr's IMU noise file (imu.yaml) from the coefficients `allan` estimates: the continuous-time
//! white-noise densities are N, the bias random walks K, both in SI units, each the largest over
//! the sensor's axes.

use super::Channel;
use nlos_core::allan::Coefficient;

/// Standard gravity, m/s² (a signal in g is converted with it)
const G: f64 = 9.80665;

/// The factor from a channel's unit to Kalibr's SI unit (m/s² or rad/s).
fn si_factor(c: &Channel, sensor: Sensor) -> anyhow::Result<f64> {
    let u = c.unit.trim();
    let f = match (sensor, u) {
        (Sensor::Accelerometer, "m/s^2" | "m/s²" | "m/s2") => 1.0,
        (Sensor::Accelerometer, "g") => G,
        (Sensor::Gyroscope, "rad/s") => 1.0,
        (Sensor::Gyroscope, "deg/s" | "°/s") => std::f64::consts::PI / 180.0,
        _ => anyhow::bail!(
            "--kalibr: column `{}` is in `{u}`; Kalibr's {} figures need {} (give --unit, e.g. acc=g,gyr=deg/s)",
            c.name,
            sensor.key(),
            sensor.units()
        ),
    };
    Ok(f)
}

/// Kalibr's two sensors, and the column prefix each is read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Sensor {
    Accelerometer,
    Gyroscope,
}

impl Sensor {
    fn key(self) -> &'static str {
        match self {
            Sensor::Accelerometer => "accelerometer",
            Sensor::Gyroscope => "gyroscope",
        }
    }
    fn prefix(self) -> &'static str {
        match self {
            Sensor::Accelerometer => "acc",
            Sensor::Gyroscope => "gyr",
        }
    }
    fn units(self) -> &'static str {
        match self {
            Sensor::Accelerometer => "m/s^2 or g",
            Sensor::Gyroscope => "rad/s or deg/s",
        }
    }
    /// the SI units of the density and of the random walk
    fn si(self) -> (&'static str, &'static str) {
        match self {
            Sensor::Accelerometer => ("m/s^2/sqrt(Hz)", "m/s^3/sqrt(Hz)"),
            Sensor::Gyroscope => ("rad/s/sqrt(Hz)", "rad/s^2/sqrt(Hz)"),
        }
    }
}

/// A float YAML 1.1 loaders read as a number (PyYAML wants a dot and a signed exponent).
pub fn yaml_float(x: f64) -> String {
    let s = format!("{x:.6e}");
    match s.split_once('e') {
        Some((m, e)) if !e.starts_with('-') => format!("{m}e+{e}"),
        _ => s,
    }
}

/// One of Kalibr's figures: the largest over the axes, with each axis' value and τ range.
struct Figure {
    value: f64,
    lines: Vec<String>,
}

fn figure(
    chans: &[(&Channel, f64)],
    pick: fn(&Channel) -> &Coefficient,
    what: &str,
) -> anyhow::Result<Figure> {
    let mut value: f64 = f64::NEG_INFINITY;
    let mut lines = Vec::new();
    for (c, f) in chans {
        let co = pick(c);
        match co.value {
            Some(v) => {
                value = value.max(v * f);
                lines.push(format!(
                    "#   {}: {} ({what} slope over τ {} … {} s)",
                    c.name,
                    yaml_float(v * f),
                    co.range.0,
                    co.range.1
                ));
            }
            None => lines.push(format!(
                "#   {}: not identifiable (no {what} slope)",
                c.name
            )),
        }
    }
    if !value.is_finite() {
        let names: Vec<&str> = chans.iter().map(|(c, _)| c.name.as_str()).collect();
        anyhow::bail!(
            "--kalibr: the {what} slope is not identifiable on any of {} (a longer rest shows it); no file written",
            names.join(", ")
        );
    }
    Ok(Figure { value, lines })
}

/// The text of imu.yaml, or why it cannot be written (a sensor without channels, a unit that is
/// not converted, a coefficient no axis shows).
pub fn kalibr_yaml(
    channels: &[Channel],
    rate: f64,
    rostopic: &str,
    source: &str,
) -> anyhow::Result<String> {
    let mut body = Vec::new();
    let mut notes = Vec::new();
    for sensor in [Sensor::Accelerometer, Sensor::Gyroscope] {
        let chans: Vec<(&Channel, f64)> = channels
            .iter()
            .filter(|c| c.name.starts_with(sensor.prefix()))
            .map(|c| si_factor(c, sensor).map(|f| (c, f)))
            .collect::<anyhow::Result<_>>()?;
        if chans.is_empty() {
            anyhow::bail!(
                "--kalibr needs the {} channels ({}_x, …) among --columns",
                sensor.key(),
                sensor.prefix()
            );
        }
        let (du, ru) = sensor.si();
        let n = figure(&chans, |c| &c.coeffs.random_walk, "−½")?;
        let k = figure(&chans, |c| &c.coeffs.rate_random_walk, "+½")?;
        notes.push(format!(
            "# {} noise density N, {du}, per axis:",
            sensor.key()
        ));
        notes.extend(n.lines);
        notes.push(format!("# {} random walk K, {ru}, per axis:", sensor.key()));
        notes.extend(k.lines);
        body.push(format!(
            "{}_noise_density: {}   # {du}, continuous time (N, read at τ = 1 s)",
            sensor.key(),
            yaml_float(n.value)
        ));
        body.push(format!(
            "{}_random_walk: {}   # {ru} (K, read at τ = 3 s)",
            sensor.key(),
            yaml_float(k.value)
        ));
    }
    let mut text = vec![
        format!("# Kalibr IMU noise model from `allan` on {source}."),
        "# Each figure is the largest over the sensor's axes.".to_string(),
    ];
    text.extend(notes);
    text.extend(body);
    text.push(format!("rostopic: {rostopic:?}"));
    text.push(format!(
        "update_rate: {}   # Hz (Kalibr discretises the densities with it)",
        yaml_float(rate)
    ));
    Ok(text.join("\n") + "\n")
}

#[cfg(test)]
mod tests {
    use super::yaml_float;

    #[test]
    fn yaml_floats_carry_a_dot_and_a_signed_exponent() {
        assert_eq!(yaml_float(100.0), "1.000000e+2");
        assert_eq!(yaml_float(7.578709e-4), "7.578709e-4");
        assert_eq!(yaml_float(1.5), "1.500000e+0");
        for x in [100.0, 7.578709e-4, 1.5, 3.3e12] {
            assert!((yaml_float(x).parse::<f64>().unwrap() / x - 1.0).abs() < 1e-6);
        }
    }
}
