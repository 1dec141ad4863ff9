//! The ROS 2 messages `import` reads, as their CDR layout (sensor_msgs, std_msgs/Header), and the
//! decoding of one MCAP message into a sample in the contract's units.

use serde::Deserialize;

/// builtin_interfaces/Time
#[derive(Debug, Deserialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}

/// std_msgs/Header
#[derive(Debug, Deserialize)]
struct Header {
    stamp: Time,
    #[allow(dead_code)]
    frame_id: String,
}

/// geometry_msgs/Vector3
#[derive(Debug, Deserialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

/// geometry_msgs/Quaternion
#[derive(Debug, Deserialize)]
#[allow(dead_code)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

/// sensor_msgs/msg/Imu
#[derive(Debug, Deserialize)]
#[allow(dead_code)]
struct Imu {
    header: Header,
    orientation: Quaternion,
    orientation_covariance: [f64; 9],
    angular_velocity: Vector3,
    angular_velocity_covariance: [f64; 9],
    linear_acceleration: Vector3,
    linear_acceleration_covariance: [f64; 9],
}

/// sensor_msgs/msg/MagneticField
#[derive(Debug, Deserialize)]
#[allow(dead_code)]
struct MagneticField {
    header: Header,
    magnetic_field: Vector3,
    magnetic_field_covariance: [f64; 9],
}

/// sensor_msgs/msg/FluidPressure and sensor_msgs/msg/Temperature (the same layout)
#[derive(Debug, Deserialize)]
#[allow(dead_code)]
struct Scalar {
    header: Header,
    value: f64,
    variance: f64,
}

/// The message types `import` maps, each with the contract's columns it fills.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum MsgKind {
    /// sensor_msgs/msg/Imu: acc_x … gyr_z (m/s², rad/s: the contract's units already)
    Imu,
    /// sensor_msgs/msg/MagneticField: mag_x … mag_z (tesla → mGs)
    MagneticField,
    /// sensor_msgs/msg/FluidPressure: pressure (Pa → mbar)
    FluidPressure,
    /// sensor_msgs/msg/Temperature: temperature (°C)
    Temperature,
}

/// mGs per tesla (1 G = 10⁻⁴ T)
pub const MGS_PER_TESLA: f64 = 1e7;
/// Pa per mbar
pub const PA_PER_MBAR: f64 = 100.0;

impl MsgKind {
    /// The ROS 2 type name the channel's schema must carry.
    pub fn type_name(self) -> &'static str {
        match self {
            MsgKind::Imu => "sensor_msgs/msg/Imu",
            MsgKind::MagneticField => "sensor_msgs/msg/MagneticField",
            MsgKind::FluidPressure => "sensor_msgs/msg/FluidPressure",
            MsgKind::Temperature => "sensor_msgs/msg/Temperature",
        }
    }

    /// The contract's columns this kind fills, in order.
    pub fn columns(self) -> &'static [&'static str] {
        match self {
            MsgKind::Imu => &["acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"],
            MsgKind::MagneticField => &["mag_x", "mag_y", "mag_z"],
            MsgKind::FluidPressure => &["pressure"],
            MsgKind::Temperature => &["temperature"],
        }
    }
}

/// One decoded message: its header stamp and its values in the contract's units.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// header.stamp, ns since the clock's epoch
    pub stamp_ns: i64,
    /// the values of [`MsgKind::columns`]
    pub values: Vec<f64>,
}

fn stamp(h: &Header) -> i64 {
    h.stamp.sec as i64 * 1_000_000_000 + h.stamp.nanosec as i64
}

/// The contract's `t` of a stamp: seconds + nanoseconds·10⁻⁹ (s).
pub fn seconds(stamp_ns: i64) -> f64 {
    stamp_ns.div_euclid(1_000_000_000) as f64 + stamp_ns.rem_euclid(1_000_000_000) as f64 * 1e-9
}

/// Decode a CDR payload (with its 4-byte encapsulation header) of `kind`.
pub fn decode(kind: MsgKind, data: &[u8]) -> Result<Sample, String> {
    let e = |err: cdr::Error| format!("not a CDR {}: {err}", kind.type_name());
    Ok(match kind {
        MsgKind::Imu => {
            let m: Imu = cdr::deserialize(data).map_err(e)?;
            let (a, w) = (&m.linear_acceleration, &m.angular_velocity);
            Sample {
                stamp_ns: stamp(&m.header),
                values: vec![a.x, a.y, a.z, w.x, w.y, w.z],
            }
        }
        MsgKind::MagneticField => {
            let m: MagneticField = cdr::deserialize(data).map_err(e)?;
            let b = &m.magnetic_field;
            Sample {
                stamp_ns: stamp(&m.header),
                values: vec![
                    b.x * MGS_PER_TESLA,
                    b.y * MGS_PER_TESLA,
                    b.z * MGS_PER_TESLA,
                ],
            }
        }
        MsgKind::FluidPressure => {
            let m: Scalar = cdr::deserialize(data).map_err(e)?;
            Sample {
                stamp_ns: stamp(&m.header),
                values: vec![m.value / PA_PER_MBAR],
            }
        }
        MsgKind::Temperature => {
            let m: Scalar = cdr::deserialize(data).map_err(e)?;
            Sample {
                stamp_ns: stamp(&m.header),
                values: vec![m.value],
            }
        }
    })
}
