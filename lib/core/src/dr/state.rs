//! The state the dead reckoning carries, and the operations the modifications apply to it (speed set, level attitude, ZUPT, the barometric height).

use super::config::DrConfig;

use crate::motion::{self, Cov, State};
use crate::rotation::{quat_from_euler, rot_matrix};
use nalgebra::{SMatrix, Vector3, Vector4};

/// Initial state: position, velocity, orientation.
#[derive(Debug, Clone, Copy)]
pub struct Start {
    /// position, m
    pub pos: Vector3<f64>,
    /// velocity, m/s
    pub vel: Vector3<f64>,
    /// orientation
    pub q: Vector4<f64>,
}

impl Start {
    /// At rest at `pos`, level, heading `yaw` (rad).
    pub fn at_rest(pos: Vector3<f64>, yaw: f64) -> Self {
        Self {
            pos,
            vel: Vector3::zeros(),
            q: quat_from_euler(0.0, 0.0, yaw),
        }
    }
}

/// Barometric input: mobile and reference pressure (on the mobile sample times), temperature,
/// and the reference sensor's height.
#[derive(Debug, Clone, Copy)]
pub struct BaroInput<'a> {
    /// mobile pressure, mbar
    pub p_mobile: &'a [f64],
    /// reference pressure on the same times, mbar
    pub p_ref: &'a [f64],
    /// temperature, °C
    pub temp_c: &'a [f64],
    /// height of the reference sensor in the local frame, m
    pub z_ref: f64,
}

/// Per-sample flags of the modifications.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Flags {
    /// ZUPT applied
    pub zupt: bool,
    /// centripetal speed applied
    pub curve: bool,
    /// slope physics applied
    pub slope: bool,
    /// the speed was set by a model (curve, slope, or the straight-line speed restored)
    pub speed_set: bool,
}

/// The dead-reckoned track with its covariance.
#[derive(Debug, Clone, Default)]
pub struct DrTrack {
    /// time, s
    pub t: Vec<f64>,
    /// state per sample (5.21), quaternion normalised
    pub x: Vec<State>,
    /// σ of x, y, z per sample, m
    pub sd: Vec<[f64; 3]>,
    /// flags per sample
    pub flags: Vec<Flags>,
    /// barometric height per sample (NaN without barometer), m
    pub z_baro: Vec<f64>,
    /// covariance at the end
    pub cov_end: Cov,
}

/// The initial covariance of Table 7.5.
pub fn initial_cov(cfg: &DrConfig) -> Cov {
    let mut c = Cov::zeros();
    for i in 0..3 {
        c[(i, i)] = cfg.sigma_pos_m.powi(2);
        c[(3 + i, 3 + i)] = cfg.sigma_vel_mps.powi(2);
    }
    for i in 6..10 {
        c[(i, i)] = cfg.sigma_quat.powi(2);
    }
    c
}

/// Scale the velocity of `x` to `speed`, along the body x-axis (`along_body`: a wheeled platform
/// moves where it points) or keeping the velocity's direction (the seed; the body x-axis if the
/// velocity is zero).
pub(super) fn set_speed(x: &mut State, along_body: bool, speed: f64) {
    let v = motion::vel(x);
    let n = v.norm();
    let dir = if n > 1e-9 && !along_body {
        v / n
    } else {
        rot_matrix(&motion::quat(x)).column(0).into_owned()
    };
    let nv = dir * speed.max(0.0);
    x.fixed_rows_mut::<3>(3).copy_from(&nv);
}

/// The heading on the floor of the body x-axis r = R(q)·e_x (what the level re-lay and its
/// Jacobian both read, found once a step).
struct FloorHeading {
    r: Vector3<f64>,
    yaw: f64,
    cos: f64,
    sin: f64,
}

impl FloorHeading {
    fn of(x: &State) -> Self {
        let r = crate::rotation::baseline_direction(&motion::quat(x));
        let yaw = r[1].atan2(r[0]);
        Self {
            r,
            yaw,
            cos: yaw.cos(),
            sin: yaw.sin(),
        }
    }
}

/// [`level_state_at`] at the state's own floor heading (for the tests).
#[cfg(test)]
pub(super) fn level_state(x: &mut State) {
    level_state_at(x, &FloorHeading::of(x));
}

/// Keep yaw, zero roll and pitch of the state's quaternion; the velocity is laid horizontal
/// along the new heading with its speed.
fn level_state_at(x: &mut State, h: &FloorHeading) {
    let qn = quat_from_euler(0.0, 0.0, h.yaw);
    x.fixed_rows_mut::<4>(6).copy_from(&qn);
    let v = motion::vel(x);
    let speed = v.norm();
    let fwd = v.dot(&h.r).signum();
    let nv = Vector3::new(h.cos, h.sin, 0.0) * speed * if fwd < 0.0 { -1.0 } else { 1.0 };
    x.fixed_rows_mut::<3>(3).copy_from(&nv);
}

/// The level re-lay of the state ([`level_state_at`] at its own floor heading); its covariance
/// follows at the span's end ([`level_state_cov`], [`super::span`]).
pub(super) fn relay_state(x: &mut State) {
    let h = FloorHeading::of(x);
    level_state_at(x, &h);
}

/// [`level_state_cov_at`] at the state's own floor heading: the re-lay's covariance for the
/// state before it.
pub(super) fn level_state_cov(x: &State, q: &mut Cov) -> SMatrix<f64, 3, 10> {
    level_state_cov_at(x, q, &FloorHeading::of(x))
}

/// The covariance of [`level_state_at`]'s velocity: the new velocity ±|v|·(cos ψ, sin ψ, 0) is a
/// function of the speed and of the heading ψ = atan2(r₂, r₁) of r = R(q)·e_x, so Q ← J Q Jᵀ with J
/// the identity but for the velocity rows: ∂v_new/∂v = ±d·vᵀ/|v| (d = (cos ψ, sin ψ, 0)) and
/// ∂v_new/∂q = ±|v|·d⊥·∂ψ/∂q, d⊥ = (−sin ψ, cos ψ, 0), ∂ψ/∂q = (r₁·∂r₂/∂q − r₂·∂r₁/∂q)/(r₁² + r₂²)
/// with ∂r/∂q of [`motion::d_rot_times`] (checked against central differences of the re-lay).
/// The velocity's direction then carries the heading's variance and its correlations: what an
/// update learns about where the platform went reaches the heading. Roll and pitch are left as
/// they are in Q. J differs from I only in its velocity rows A = J[3..6, :], which are returned:
/// J·M of any M replaces M's rows 3..6 by A·M ([`apply_velocity_rows`]).
fn level_state_cov_at(x: &State, q: &mut Cov, h: &FloorHeading) -> SMatrix<f64, 3, 10> {
    let a = velocity_rows(x, h);
    // J Q Jᵀ: rows 3..6 become A Q, then columns 3..6 become (J Q) Aᵀ, over A's columns 3..10
    // (its position columns are zero: 420 products, not 2000)
    apply_velocity_rows(&a, q);
    let qat = q.fixed_columns::<7>(3) * a.fixed_columns::<7>(3).transpose();
    q.fixed_columns_mut::<3>(3).copy_from(&qat);
    mirror_velocity_rows(q);
    a
}

/// Make the velocity rows and columns of `q` exactly symmetric after J Q Jᵀ: the rows' A·Q
/// mirrored into the columns, the velocity block the mean of its two halves (the products sum
/// in different orders, so the halves differ in their last bits).
fn mirror_velocity_rows(q: &mut Cov) {
    for i in 3..6 {
        for j in 0..10 {
            match j {
                3..6 if j > i => {
                    let m = 0.5 * (q[(i, j)] + q[(j, i)]);
                    q[(i, j)] = m;
                    q[(j, i)] = m;
                }
                3..6 => {}
                _ => q[(j, i)] = q[(i, j)],
            }
        }
    }
}

/// M ← J·M for the J of [`level_state_cov_at`], given its velocity rows `a` (zero in columns 0..3).
pub(super) fn apply_velocity_rows<const C: usize>(
    a: &SMatrix<f64, 3, 10>,
    m: &mut SMatrix<f64, 10, C>,
) {
    debug_assert!(a.fixed_columns::<3>(0).iter().all(|v| *v == 0.0));
    let am = a.fixed_columns::<7>(3) * m.fixed_rows::<7>(3);
    m.fixed_rows_mut::<3>(3).copy_from(&am);
}

/// The Jacobian J of [`level_state_at`] (10 × 10, for the tests; the filter uses its velocity
/// rows, [`velocity_rows`]).
#[cfg(test)]
pub(super) fn level_state_jacobian(x: &State) -> Cov {
    let mut j = Cov::identity();
    j.fixed_rows_mut::<3>(3)
        .copy_from(&velocity_rows(x, &FloorHeading::of(x)));
    j
}

/// Rows 3..6 of the re-lay's Jacobian: the identity's where the speed or the heading's
/// horizontal part is zero.
fn velocity_rows(x: &State, h: &FloorHeading) -> SMatrix<f64, 3, 10> {
    let r = h.r;
    let v = motion::vel(x);
    let speed = v.norm();
    let sign = if v.dot(&r) < 0.0 { -1.0 } else { 1.0 };
    let h2 = r[0] * r[0] + r[1] * r[1];
    let mut a = SMatrix::<f64, 3, 10>::zeros();
    if speed <= 0.0 || h2 <= 0.0 {
        a.fixed_columns_mut::<3>(3).fill_with_identity();
        return a;
    }
    let d = Vector3::new(h.cos, h.sin, 0.0);
    let dp = Vector3::new(-h.sin, h.cos, 0.0);
    let dr = motion::d_rot_times(&motion::quat(x), &Vector3::x());
    let dyaw = (dr.row(1) * r[0] - dr.row(0) * r[1]) / h2;
    let jv = d * v.transpose() * (sign / speed);
    let jq = dp * dyaw * (sign * speed);
    a.fixed_columns_mut::<3>(3).copy_from(&jv);
    a.fixed_columns_mut::<4>(6).copy_from(&jq);
    a
}

/// The covariance of a zeroed velocity (ZUPT): a small σ and no correlations.
pub(super) fn zero_velocity_cov(q: &mut Cov, sigma: f64) {
    for i in 3..6 {
        for j in 0..10 {
            q[(i, j)] = 0.0;
            q[(j, i)] = 0.0;
        }
        q[(i, i)] = sigma * sigma;
    }
}

/// Eq. (5.50): the inverse-variance weighted mean of the integrated z and the barometric height
/// replaces x(3), as in the seed: nothing but z changes. Its variance becomes 1/(ω_baro + ω_z) and
/// its correlations with the other states shrink by the same factor.
pub(super) fn fuse_height(x: &mut State, q: &mut Cov, z_baro: f64, sigma: f64) {
    let vz = q[(2, 2)];
    let wb = 1.0 / (sigma * sigma);
    let wz = 1.0 / vz;
    x[2] = (z_baro * wb + x[2] * wz) / (wb + wz);
    let f = (1.0 / (wb + wz)) / vz;
    for j in 0..10 {
        if j != 2 {
            q[(2, j)] *= f;
            q[(j, 2)] *= f;
        }
    }
    q[(2, 2)] = 1.0 / (wb + wz);
}
