//! The UWB readings grouped into epochs, and one constrained adjustment per epoch (4.32)–(4.46).

use nalgebra::{Matrix3, Vector3};
use nlos_core::baseline::{adjust, single_point, Obs, Options, Solution, Status};
use nlos_core::eval::Track;
use nlos_core::obs::{Kind, Sensor};
use nlos_core::rotation::rot_matrix;
use std::collections::BTreeMap;

use crate::uwb::Reading;

/// One epoch's adjustment.
pub struct Epoch {
    /// the mean of the tags' slot times, s
    pub t: f64,
    /// the solution where the adjustment ran
    pub sol: Option<Solution>,
    /// how it ended
    pub status: Status,
}

/// What every epoch's adjustment shares.
pub struct EpochSetup<'a> {
    /// the UWB sensors
    pub sensors: &'a [Sensor],
    /// the four tags' lever arms (body frame)
    pub levers: &'a [Vector3<f64>],
    /// σ of AoA azimuth and elevation, rad
    pub sigma_aoa: f64,
    /// σ of TDoA, m
    pub sigma_tdoa: f64,
    /// the track for approximate values and the tags' motion between slots
    pub track: Option<&'a Track>,
    /// the IMU's height above the floor, m (tag heights in the 2D run)
    pub imu_height: f64,
    /// the adjustment's options
    pub opt: &'a Options,
}

/// Epochs of `spu` consecutive slots, anchored so that tag j's slot is base + j.
pub fn group(readings: &[Reading], spu: i64) -> Vec<Vec<&Reading>> {
    let anchor = readings
        .iter()
        .map(|r| r.slot - r.tag as i64)
        .min()
        .unwrap_or(0);
    let mut groups: BTreeMap<i64, Vec<&Reading>> = BTreeMap::new();
    for r in readings {
        groups
            .entry((r.slot - anchor).div_euclid(spu))
            .or_default()
            .push(r);
    }
    groups.into_values().collect()
}

impl EpochSetup<'_> {
    fn pose(&self, at: f64) -> Option<(Vector3<f64>, Matrix3<f64>)> {
        let (p, q) = self.track?.at(at).ok()?;
        q.map(|q| (p, rot_matrix(&(q / q.norm()))))
    }
    fn corner_at(&self, j: usize, at: f64) -> Option<Vector3<f64>> {
        self.pose(at).map(|(p, r)| p + r * self.levers[j])
    }

    /// The epoch's observations, each with the motion of its tag from its slot to the epoch time.
    fn observations(&self, rs: &[&Reading], t: f64) -> Vec<Obs> {
        let mut obs = Vec::new();
        for r in rs {
            let shift = match (self.corner_at(r.tag, r.t), self.corner_at(r.tag, t)) {
                (Some(a), Some(b)) => a - b,
                _ => Vector3::zeros(),
            };
            let o = |kind, value, sigma| Obs {
                tag: r.tag,
                kind,
                value,
                sigma,
                shift,
            };
            obs.push(o(Kind::Azimuth(r.sensor), r.az, self.sigma_aoa));
            obs.push(o(Kind::Elevation(r.sensor), r.el, self.sigma_aoa));
            if let Some((rf, v)) = r.tdoa {
                obs.push(o(Kind::Tdoa(r.sensor, rf), v, self.sigma_tdoa));
            }
        }
        obs
    }

    /// Approximate values: the track, else each tag's own AoA rays (heights held in 2D).
    fn approximate(&self, obs: &[Obs], t: f64) -> Option<[Vector3<f64>; 4]> {
        let c: Vec<Option<Vector3<f64>>> = match self.track {
            Some(_) => (0..4).map(|j| self.corner_at(j, t)).collect(),
            None => (0..4)
                .map(|j| {
                    single_point(obs, j, self.sensors).map(|mut p| {
                        if self.opt.two_d {
                            p[2] = self.imu_height + self.levers[j][2];
                        }
                        p
                    })
                })
                .collect(),
        };
        c.iter()
            .all(|c| c.is_some())
            .then(|| [0, 1, 2, 3].map(|j| c[j].unwrap()))
    }

    /// Adjust one epoch.
    pub fn epoch(&self, rs: &[&Reading]) -> Epoch {
        // the epoch time: the mean of the tags' slot times
        let mut times: Vec<(usize, f64)> = Vec::new();
        for r in rs {
            if !times.iter().any(|(j, _)| *j == r.tag) {
                times.push((r.tag, r.t));
            }
        }
        let t = times.iter().map(|x| x.1).sum::<f64>() / times.len() as f64;
        let obs = self.observations(rs, t);
        match self.approximate(&obs, t) {
            None => {
                let missing = (0..4).any(|j| !rs.iter().any(|r| r.tag == j));
                let status = if missing {
                    Status::MissingTag
                } else {
                    Status::TooFew
                };
                Epoch {
                    t,
                    sol: None,
                    status,
                }
            }
            Some(x0) => {
                let sol = adjust(&obs, self.sensors, &x0, self.opt);
                Epoch {
                    t,
                    status: sol.status,
                    sol: Some(sol),
                }
            }
        }
    }
}
