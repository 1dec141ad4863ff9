//! The simulated campaign as the files of CONTRACT.md.

use nlos_io::outputs::OutputDir;
use nlos_io::parts::{write_in_parts, write_two_in_parts, TwoRanges};
use nlos_io::provenance::Provenance;
use nlos_io::{Column, Table};
use nlos_sim::imu::{MobileImu, ReferenceImu};
use nlos_sim::sensors::{Campaign, ImuStream, Truth, TruthSample};

/// Columns of `raw/imu_mobile` (CONTRACT.md).
pub const IMU_MOBILE_COLUMNS: [&str; 12] = [
    "t",
    "acc_x",
    "acc_y",
    "acc_z",
    "gyr_x",
    "gyr_y",
    "gyr_z",
    "mag_x",
    "mag_y",
    "mag_z",
    "pressure",
    "temperature",
];
/// Columns of `raw/imu_ref` (CONTRACT.md).
pub const IMU_REF_COLUMNS: [&str; 6] = ["t", "mag_x", "mag_y", "mag_z", "pressure", "temperature"];

/// A stream's table; the stream's columns are moved into it, not copied (a 10-hour stream is
/// 0.7 GB).
fn imu_table(s: ImuStream, with_inertial: bool) -> Table {
    let ImuStream {
        t: time,
        acc,
        gyr,
        mag,
        pressure,
        temperature,
    } = s;
    let mut t = Table::new().with("t", Column::F64(time));
    if with_inertial {
        for (a, v) in ["x", "y", "z"].iter().zip(acc) {
            t.push(&format!("acc_{a}"), Column::F64(v));
        }
        for (a, v) in ["x", "y", "z"].iter().zip(gyr) {
            t.push(&format!("gyr_{a}"), Column::F64(v));
        }
    }
    for (a, v) in ["x", "y", "z"].iter().zip(mag) {
        t.push(&format!("mag_{a}"), Column::F64(v));
    }
    t.push("pressure", Column::F64(pressure));
    t.push("temperature", Column::F64(temperature));
    t
}

/// The streams a simulated campaign's large tables are made from, a part (a row group) at a
/// time as they are written.
pub struct SimStreams<'a> {
    /// the mobile IMU
    pub mobile: MobileImu<'a>,
    /// the reference IMU
    pub reference: ReferenceImu<'a>,
    /// the truth trajectory
    pub truth: Truth<'a>,
}

/// Write every table of a simulated campaign into an output folder being assembled: the IMU
/// streams and the truth a row group at a time as they are generated (memory holds one part of
/// each), then the campaign's small tables. `progress` gets the fraction written.
pub fn write_campaign_tables(
    out: &OutputDir,
    c: &Campaign,
    s: &mut SimStreams,
    prov: &Provenance,
    progress: &mut dyn FnMut(f64),
) -> nlos_io::Result<()> {
    let total = (s.mobile.len() + s.reference.len() + s.truth.len()).max(1) as f64;
    let mut done = 0usize;
    let mut count = |n: usize| {
        done += n;
        progress(done as f64 / total);
    };
    let (mobile, reference, truth) = (&mut s.mobile, &mut s.reference, &s.truth);
    // the mobile IMU and the truth read the same motion: made together, they share its steps
    let paths = [
        out.path("raw/imu_mobile.parquet")?,
        out.path("truth/trajectory.parquet")?,
    ];
    write_two_in_parts(
        [&paths[0], &paths[1]],
        [mobile.len(), truth.len()],
        prov,
        |r| {
            let (m, tr) = mobile_and_truth(mobile, truth, r.clone());
            count(r.iter().flatten().map(|r| r.len()).sum());
            Ok([
                r[0].as_ref().map(|_| imu_table(m, true)),
                r[1].as_ref().map(|_| trajectory_table(&tr)),
            ])
        },
    )?;
    write_in_parts(
        &out.path("raw/imu_ref.parquet")?,
        prov,
        reference.len(),
        |r| {
            count(r.len());
            Ok(imu_table(reference.next_part(r.len()), false))
        },
    )?;
    for (rel, t) in small_tables(c) {
        t.write(&out.path(rel)?, prov)?;
    }
    Ok(())
}

/// Samples of the mobile IMU over `r[0]` and of the truth over `r[1]`, made in turns of a few
/// thousand each, so that both read the same stretch of the motion while it is kept.
fn mobile_and_truth(
    mobile: &mut MobileImu,
    truth: &Truth,
    r: TwoRanges,
) -> (ImuStream, Vec<TruthSample>) {
    const TURN: usize = 4096;
    let (ra, rb) = (r[0].clone().unwrap_or(0..0), r[1].clone().unwrap_or(0..0));
    let (mut m, mut tr) = (ImuStream::default(), Vec::with_capacity(rb.len()));
    let (mut ia, mut ib) = (ra.start, rb.start);
    while ia < ra.end || ib < rb.end {
        let na = TURN.min(ra.end - ia);
        if na > 0 {
            m.append(mobile.next_part(na));
            ia += na;
        }
        let nb = TURN.min(rb.end - ib);
        tr.extend(truth.part(ib..ib + nb));
        ib += nb;
    }
    (m, tr)
}

/// truth/trajectory.parquet: t, position, velocity, orientation.
fn trajectory_table(tr: &[nlos_sim::sensors::TruthSample]) -> Table {
    let mut traj = Table::new().with("t", Column::F64(tr.iter().map(|s| s.t).collect()));
    for (i, n) in ["x", "y", "z"].iter().enumerate() {
        traj.push(n, Column::F64(tr.iter().map(|s| s.pos[i]).collect()));
    }
    for (i, n) in ["vx", "vy", "vz"].iter().enumerate() {
        traj.push(n, Column::F64(tr.iter().map(|s| s.vel[i]).collect()));
    }
    for (i, n) in ["q0", "q1", "q2", "q3"].iter().enumerate() {
        traj.push(n, Column::F64(tr.iter().map(|s| s.q[i]).collect()));
    }
    traj
}

/// The campaign's small tables (readings, events, truth tables other than the trajectory), by
/// relative path.
fn small_tables(c: &Campaign) -> Vec<(&'static str, Table)> {
    let uwb = Table::new()
        .with("slot", Column::I64(c.uwb.iter().map(|r| r.slot).collect()))
        .with(
            "tag",
            Column::Str(c.uwb.iter().map(|r| r.tag.clone()).collect()),
        )
        .with(
            "sensor",
            Column::Str(c.uwb.iter().map(|r| r.sensor.clone()).collect()),
        )
        .with(
            "azimuth",
            Column::F64(c.uwb.iter().map(|r| r.azimuth).collect()),
        )
        .with(
            "elevation",
            Column::F64(c.uwb.iter().map(|r| r.elevation).collect()),
        )
        .with(
            "tdoa_ref",
            Column::OptStr(c.uwb.iter().map(|r| r.tdoa_ref.clone()).collect()),
        )
        .with(
            "tdoa",
            Column::OptF64(c.uwb.iter().map(|r| r.tdoa).collect()),
        );
    let cam = Table::new()
        .with(
            "frame",
            Column::I64(c.camera.iter().map(|e| e.frame).collect()),
        )
        .with("t", Column::F64(c.camera.iter().map(|e| e.t).collect()))
        .with(
            "kind",
            Column::Str(c.camera.iter().map(|e| e.kind.clone()).collect()),
        )
        .with(
            "value",
            Column::OptStr(
                c.camera
                    .iter()
                    .map(|e| {
                        if e.value.is_empty() {
                            None
                        } else {
                            Some(e.value.clone())
                        }
                    })
                    .collect(),
            ),
        );
    let clocks = Table::new()
        .with(
            "clock",
            Column::Str(c.clocks.iter().map(|(n, _)| n.clone()).collect()),
        )
        .with(
            "offset_s",
            Column::F64(c.clocks.iter().map(|(_, m)| m.offset_s).collect()),
        )
        .with(
            "drift_ppm",
            Column::F64(c.clocks.iter().map(|(_, m)| m.drift_ppm).collect()),
        );
    let mut milps = Table::new()
        .with("t", Column::F64(c.milps.iter().map(|m| m.t).collect()))
        .with(
            "coil",
            Column::Str(c.milps.iter().map(|m| m.coil.clone()).collect()),
        );
    for (i, n) in ["bx", "by", "bz"].iter().enumerate() {
        milps.push(n, Column::F64(c.milps.iter().map(|m| m.b[i]).collect()));
    }
    let crossings = Table::new()
        .with("t", Column::F64(c.crossings.iter().map(|x| x.t).collect()))
        .with(
            "point",
            Column::Str(c.crossings.iter().map(|x| x.point.clone()).collect()),
        )
        .with(
            "lap",
            Column::I64(c.crossings.iter().map(|x| x.lap as i64).collect()),
        )
        .with(
            "visit",
            Column::I64(c.crossings.iter().map(|x| x.visit as i64).collect()),
        );
    vec![
        ("raw/uwb.csv", uwb),
        ("raw/camera_events.csv", cam),
        ("truth/clocks.csv", clocks),
        ("truth/milps.parquet", milps),
        ("truth/crossings.csv", crossings),
    ]
}
