//! One row of summary.csv per track: the MQA (7.2) at the crossings, the APE and the NEES.

use nlos_core::eval::mqa;
use nlos_io::{Column, Table};

use super::crossings::{deviation, Crossing, PointCheck, PointRow};
use super::pass::Scored;

/// One track's accuracy figures (a row of summary.csv).
pub struct Summary {
    /// the campaign's name
    pub campaign: String,
    /// the track's run name (file stem)
    pub run: String,
    /// the track's method
    pub method: String,
    /// crossings counted
    pub n_points: usize,
    /// crossings not counted
    pub n_skipped: usize,
    /// MQA xy (m)
    pub xy: Option<f64>,
    /// MQA z (m)
    pub z: Option<f64>,
    /// MQA yaw (°)
    pub yaw_deg: Option<f64>,
    /// APE RMS against the truth (m)
    pub ape_rms: Option<f64>,
    /// APE max against the truth (m)
    pub ape_max: Option<f64>,
    /// mean NEES xy against the truth
    pub nees_xy: Option<f64>,
    /// mean NEES z against the truth
    pub nees_z: Option<f64>,
    /// rows of the track holding NaN
    pub nan_rows: usize,
}

/// What the campaign needs to score a track.
pub struct Scoring<'a> {
    /// the campaign's name
    pub campaign: &'a str,
    /// the crossings
    pub crossings: &'a [Crossing],
    /// the point check of each crossing, in the same order
    pub checks: &'a [PointCheck<'a>],
}

/// Score one track from its pass (with its poses at the crossings): its row of summary.csv and
/// its rows of deviations.csv.
pub fn score_track(
    s: &Scoring,
    scored: &Scored,
    run: &str,
    method: &str,
) -> (Summary, Vec<PointRow>) {
    let mut points = Vec::new();
    for ((c, chk), pose) in s.crossings.iter().zip(s.checks).zip(&scored.poses) {
        let (status, dev) = deviation(pose.as_ref(), chk);
        points.push(PointRow {
            run: run.to_string(),
            method: method.to_string(),
            visit: c.visit,
            point: c.point.clone(),
            t: c.t,
            status,
            dev,
        });
    }
    let devs: Vec<_> = points.iter().filter_map(|p| p.dev).collect();
    let (xy, z, yaw) = mqa(&devs);
    let (ap, nz) = (scored.ape, scored.nees);
    let summary = Summary {
        campaign: s.campaign.to_string(),
        run: run.to_string(),
        method: method.to_string(),
        n_points: devs.len(),
        n_skipped: points.len() - devs.len(),
        xy,
        z,
        yaw_deg: yaw.map(|y| y.to_degrees()),
        ape_rms: ap.and_then(|a| a.n.gt(&0).then_some(a.rms)),
        ape_max: ap.and_then(|a| a.n.gt(&0).then_some(a.max)),
        nees_xy: nz.map(|v| v.0),
        nees_z: nz.map(|v| v.1),
        nan_rows: scored.nan_rows,
    };
    (summary, points)
}

/// The runs whose xy MQA exceeds 20 times the median of all runs (and 5 m): drawn with the others
/// they would leave nothing else visible.
pub fn off_scale(rows: &[Summary]) -> std::collections::HashSet<String> {
    let mut xy: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.xy)
        .filter(|v| v.is_finite())
        .collect();
    if xy.len() < 2 {
        return Default::default();
    }
    xy.sort_by(|a, b| a.total_cmp(b));
    let limit = (20.0 * xy[xy.len() / 2]).max(5.0);
    rows.iter()
        .filter(|r| r.xy.is_some_and(|v| v > limit))
        .map(|r| r.run.clone())
        .collect()
}

/// summary.csv of these rows.
pub fn summary_table(rows: &[Summary]) -> Table {
    let text = |f: &dyn Fn(&Summary) -> String| Column::Str(rows.iter().map(f).collect());
    let count =
        |f: &dyn Fn(&Summary) -> usize| Column::I64(rows.iter().map(|r| f(r) as i64).collect());
    let opt = |f: &dyn Fn(&Summary) -> Option<f64>| Column::OptF64(rows.iter().map(f).collect());
    Table::new()
        .with("campaign", text(&|r| r.campaign.clone()))
        .with("run", text(&|r| r.run.clone()))
        .with("method", text(&|r| r.method.clone()))
        .with("n_points", count(&|r| r.n_points))
        .with("mqa_xy_m", opt(&|r| r.xy))
        .with("mqa_z_m", opt(&|r| r.z))
        .with("mqa_yaw_deg", opt(&|r| r.yaw_deg))
        .with("n_skipped", count(&|r| r.n_skipped))
        .with("ape_rms_m", opt(&|r| r.ape_rms))
        .with("ape_max_m", opt(&|r| r.ape_max))
        .with("nan_rows", count(&|r| r.nan_rows))
        .with("nees_xy", opt(&|r| r.nees_xy))
        .with("nees_z", opt(&|r| r.nees_z))
}

/// A figure with `digits` decimals, or a dash when there is none.
pub fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "—".into())
}

/// The log line of one summary row.
pub fn log_line(s: &Summary) -> String {
    format!(
        "evaluate: {} {} ({}): {} points, MQA xy {} m, z {} m, yaw {} deg, {} skipped",
        s.campaign,
        s.run,
        s.method,
        s.n_points,
        fmt_opt(s.xy, 3),
        fmt_opt(s.z, 3),
        fmt_opt(s.yaw_deg, 2),
        s.n_skipped
    )
}
