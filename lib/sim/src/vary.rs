//! Varied campaigns: what real campaigns vary, drawn from documented ranges (issue "recorded
//! campaigns, part 2"; docs/generalize.md). `simulate --vary SEED` applies [`vary`] to the
//! configuration before simulating and writes what it drew into the campaign's `[vary]` table.

use nlos_core::campaign::{CampaignConfig, Downhill, VaryRecord};
use nlos_core::rng::Rng;

/// The ranges the draws come from (uniform unless noted).
pub mod ranges {
    /// start acceleration (`motion.max_accel_mps2`), m/s²
    pub const START_ACCEL_MPS2: [f64; 2] = [0.3, 1.5];
    /// stop deceleration (`motion.brake_mps2`), m/s²
    pub const STOP_DECEL_MPS2: [f64; 2] = [0.3, 1.5];
    /// rest before the start (`motion.rest_before_s`), s
    pub const REST_BEFORE_S: [f64; 2] = [2.0, 30.0];
    /// cruise speed (`motion.speed_mps`), m/s
    pub const CRUISE_MPS: [f64; 2] = [0.3, 0.8];
    /// corner and U-turn radii (`motion.corner_radius_m`, `uturn_radius_m`), m
    pub const TURN_RADIUS_M: [f64; 2] = [0.3, 1.0];
    /// factor on the vibration's rms (`vibration.acc_rms_mps2`, `gyr_rms_dps`), log-uniform
    pub const VIBRATION_FACTOR: [f64; 2] = [0.5, 2.0];
    /// the vibration's resonance (`vibration.resonance_hz`), Hz
    pub const RESONANCE_HZ: [f64; 2] = [10.0, 40.0];
    /// the magnetometer's hard-iron offset per axis (`imu.mag_offset_mgs`), ± mGs
    pub const HARD_IRON_MGS: f64 = 30.0;
    /// screen readings before and after the run (`camera.screen_before_s`, `screen_after_s`)
    pub const SCREEN_READINGS: [usize; 2] = [2, 3];
    /// frames per screen reading (`camera.screen_frames`): a single frame or a burst
    pub const SCREEN_FRAMES: [usize; 2] = [1, 15];
    /// where in its slot a tag is read (`uwb.read_phase`), fraction of the slot
    pub const READ_PHASE: [f64; 2] = [0.0, 1.0];
    /// gross UWB readings (`uwb.gross_error_rate`)
    pub const GROSS_RATE: [f64; 2] = [0.01, 0.08];
    /// the share of campaigns whose platform is driven down the ramps (`motion.downhill`)
    /// instead of rolling
    pub const DRIVEN_DOWNHILL_SHARE: f64 = 0.5;
    /// how far before an uphill ramp the driver slows to its speed (`motion.ramp_lookahead_m`), m
    pub const RAMP_LOOKAHEAD_M: [f64; 2] = [0.0, 1.0];
    /// placement on the start point (`motion.start_offset_m`), ± m per axis
    pub const START_OFFSET_M: f64 = 0.1;
    /// heading at the start off the path's (`motion.start_yaw_deg`), ± degrees
    pub const START_YAW_DEG: f64 = 10.0;
}

/// Draw every varied parameter from [`ranges`] with the stream `vary` of `seed` and set it in
/// `cfg`; returns the record of what was drawn (also stored in `cfg.vary`).
pub fn vary(cfg: &mut CampaignConfig, seed: u64) -> VaryRecord {
    use ranges::*;
    let mut rng = Rng::stream(seed, "vary");
    let mut rec = VaryRecord {
        seed,
        drawn: Default::default(),
    };
    let draw = |key: &str, r: [f64; 2], rng: &mut Rng, rec: &mut VaryRecord| {
        let v = rng.range(r[0], r[1]);
        rec.drawn.insert(key.to_string(), v);
        v
    };
    let m = &mut cfg.motion;
    m.max_accel_mps2 = draw(
        "motion.max_accel_mps2",
        START_ACCEL_MPS2,
        &mut rng,
        &mut rec,
    );
    m.brake_mps2 = draw("motion.brake_mps2", STOP_DECEL_MPS2, &mut rng, &mut rec);
    m.rest_before_s = draw("motion.rest_before_s", REST_BEFORE_S, &mut rng, &mut rec);
    m.speed_mps = draw("motion.speed_mps", CRUISE_MPS, &mut rng, &mut rec);
    m.corner_radius_m = draw("motion.corner_radius_m", TURN_RADIUS_M, &mut rng, &mut rec);
    m.uturn_radius_m = draw("motion.uturn_radius_m", TURN_RADIUS_M, &mut rng, &mut rec);
    let ln = [VIBRATION_FACTOR[0].ln(), VIBRATION_FACTOR[1].ln()];
    let f = draw("vibration.factor", ln, &mut rng, &mut rec).exp();
    rec.drawn.insert("vibration.factor".into(), f);
    let v = &mut cfg.vibration;
    v.acc_rms_mps2 = v.acc_rms_mps2.map(|a| a * f);
    v.gyr_rms_dps = v.gyr_rms_dps.map(|g| g * f);
    v.resonance_hz = draw("vibration.resonance_hz", RESONANCE_HZ, &mut rng, &mut rec);
    let hi = [-HARD_IRON_MGS, HARD_IRON_MGS];
    for (i, ax) in ["x", "y", "z"].iter().enumerate() {
        cfg.imu.mag_offset_mgs[i] =
            draw(&format!("imu.mag_offset_mgs.{ax}"), hi, &mut rng, &mut rec);
    }
    let pick = |x: f64, opts: [usize; 2]| if x < 0.5 { opts[0] } else { opts[1] };
    let before = pick(
        draw(
            "camera.screen_readings_before",
            [0.0, 1.0],
            &mut rng,
            &mut rec,
        ),
        SCREEN_READINGS,
    );
    let after = pick(
        draw(
            "camera.screen_readings_after",
            [0.0, 1.0],
            &mut rng,
            &mut rec,
        ),
        SCREEN_READINGS,
    );
    let c = &mut cfg.camera;
    c.screen_before_s = [1.0, 3.0, 5.0][..before].to_vec();
    c.screen_after_s = [3.0, 6.0, 9.0][..after].to_vec();
    c.screen_frames = pick(
        draw("camera.screen_frames", [0.0, 1.0], &mut rng, &mut rec),
        SCREEN_FRAMES,
    );
    // the discrete draws are recorded as what they chose
    rec.drawn
        .insert("camera.screen_readings_before".into(), before as f64);
    rec.drawn
        .insert("camera.screen_readings_after".into(), after as f64);
    rec.drawn
        .insert("camera.screen_frames".into(), c.screen_frames as f64);
    cfg.uwb.read_phase = draw("uwb.read_phase", READ_PHASE, &mut rng, &mut rec);
    cfg.uwb.gross_error_rate = draw("uwb.gross_error_rate", GROSS_RATE, &mut rng, &mut rec);
    let driven = draw("motion.downhill", [0.0, 1.0], &mut rng, &mut rec) < DRIVEN_DOWNHILL_SHARE;
    cfg.motion.downhill = if driven {
        Downhill::Driven
    } else {
        Downhill::Roll
    };
    // recorded as what it chose: 1 driven, 0 rolling
    rec.drawn
        .insert("motion.downhill".into(), if driven { 1.0 } else { 0.0 });
    cfg.motion.ramp_lookahead_m = draw(
        "motion.ramp_lookahead_m",
        RAMP_LOOKAHEAD_M,
        &mut rng,
        &mut rec,
    );
    // drawn last, so that the draws above stay those of the campaigns before the placement
    let o = [-START_OFFSET_M, START_OFFSET_M];
    cfg.motion.start_offset_m = [
        draw("motion.start_offset_m.east", o, &mut rng, &mut rec),
        draw("motion.start_offset_m.north", o, &mut rng, &mut rec),
    ];
    let y = [-START_YAW_DEG, START_YAW_DEG];
    cfg.motion.start_yaw_deg = draw("motion.start_yaw_deg", y, &mut rng, &mut rec);
    cfg.vary = Some(rec.clone());
    rec
}

#[cfg(test)]
mod tests {
    use super::*;
    use nlos_core::testfield::TestField;

    trait ForTests {
        fn default_for_tests() -> Self;
    }

    impl ForTests for CampaignConfig {
        /// t1's configuration with the test field inline.
        fn default_for_tests() -> Self {
            let mut c: CampaignConfig =
                toml::from_str(include_str!("../../../configs/campaigns/t1.toml")).unwrap();
            let tf: TestField =
                toml::from_str(include_str!("../../../configs/testfield.toml")).unwrap();
            c.testfield_file = None;
            c.testfield = Some(tf);
            c
        }
    }

    #[test]
    fn draws_stay_in_their_ranges_and_repeat_with_the_seed() {
        let mut driven = 0;
        for seed in 1..40 {
            let mut a = CampaignConfig::default_for_tests();
            let rec = vary(&mut a, seed);
            let m = &a.motion;
            assert!((0.3..=1.5).contains(&m.max_accel_mps2) && (0.3..=1.5).contains(&m.brake_mps2));
            assert!((2.0..=30.0).contains(&m.rest_before_s) && (0.3..=0.8).contains(&m.speed_mps));
            assert!(
                (0.3..=1.0).contains(&m.corner_radius_m)
                    && (10.0..=40.0).contains(&a.vibration.resonance_hz)
            );
            assert!(a.imu.mag_offset_mgs.iter().all(|v| v.abs() <= 30.0));
            assert!(
                [2, 3].contains(&a.camera.screen_before_s.len())
                    && [1, 15].contains(&a.camera.screen_frames)
            );
            assert!(
                (0.01..=0.08).contains(&a.uwb.gross_error_rate)
                    && (0.0..1.0).contains(&a.uwb.read_phase)
            );
            driven += usize::from(m.downhill == Downhill::Driven);
            assert!((0.0..=1.0).contains(&m.ramp_lookahead_m));
            assert!(m.start_offset_m.iter().all(|o| o.abs() <= 0.1));
            assert!(m.start_yaw_deg.abs() <= 10.0);
            let mut b = CampaignConfig::default_for_tests();
            assert_eq!(vary(&mut b, seed), rec);
            assert_eq!(a, b);
            assert!(a.validate(a.testfield.as_ref().unwrap()).is_ok());
        }
        // both ways down a ramp are drawn
        assert!((8..=31).contains(&driven), "{driven} of 39 driven");
        let (mut a, mut b) = (
            CampaignConfig::default_for_tests(),
            CampaignConfig::default_for_tests(),
        );
        assert_ne!(vary(&mut a, 1), vary(&mut b, 2));
    }
}
