//! evaluate's figures: deviations per crossing, the tracks on the floor plan, the error over
//! time against the truth, and the readings' mean z².

use nlos_core::eval::Deviation;
use nlos_plot::{Bars, FloorPlan, TimeSeries};
use std::collections::HashSet;
use std::path::Path;

use super::readings::READINGS_CUT;
use super::Evaluated;

/// Writes one figure to a path (the extension decides the format).
pub type SaveFn = Box<dyn Fn(&Path) -> Result<(), nlos_plot::PlotError>>;

/// A named figure.
pub struct Figure {
    /// the file stem (floorplan, points_xy, …)
    pub name: &'static str,
    /// draws it
    pub save: SaveFn,
}

/// The runs left out of the plots and the note their titles carry.
pub struct OffScale {
    /// run names
    pub runs: HashSet<String>,
    /// " (off the scale, not drawn: …)" or empty
    pub note: String,
}

/// A run far off the others' scale (plain strapdown: kilometres) would flatten every other bar
/// and curve, so it is left out of the plots and named in their titles.
pub fn off_scale(ev: &Evaluated) -> OffScale {
    let runs = super::summary::off_scale(&ev.summaries);
    let note = if runs.is_empty() {
        String::new()
    } else {
        let names: Vec<String> = ev
            .summaries
            .iter()
            .filter(|s| runs.contains(&s.run))
            .map(|s| format!("{} {:.0} m", s.method, s.xy.unwrap_or(f64::NAN)))
            .collect();
        format!(" (off the scale, not drawn: {})", names.join(", "))
    };
    OffScale { runs, note }
}

/// Every figure of the campaign.
pub fn figures(ev: &Evaluated, off: &OffScale) -> Vec<Figure> {
    let mut figs = deviation_bars(ev, off);
    figs.insert(0, floor_plan(ev, off));
    figs.extend(error_over_time(ev, off));
    figs.extend(readings_bars(ev));
    figs
}

fn deviation_bars(ev: &Evaluated, off: &OffScale) -> Vec<Figure> {
    let per_method = |f: &dyn Fn(&Deviation) -> f64| -> Vec<(String, Vec<f64>)> {
        ev.summaries
            .iter()
            .filter(|s| !off.runs.contains(&s.run))
            .map(|s| {
                let v = ev
                    .points
                    .iter()
                    .filter(|p| p.run == s.run)
                    .map(|p| p.dev.map(|d| f(&d)).unwrap_or(f64::NAN))
                    .collect();
                (s.method.clone(), v)
            })
            .collect()
    };
    let visits: Vec<String> = ev.crossings.list.iter().map(|c| c.point.clone()).collect();
    let name = &ev.cfg.name;
    let bars_xy = Bars {
        title: format!("{name}: horizontal deviation per crossing{}", off.note),
        y_label: "|dxy| (m)".into(),
        categories: visits.clone(),
        series: per_method(&|d| d.dxy),
        ..Default::default()
    };
    let bars_z = Bars {
        title: format!("{name}: height deviation per crossing{}", off.note),
        y_label: "dz (m)".into(),
        categories: visits,
        series: per_method(&|d| d.d[2]),
        ..Default::default()
    };
    vec![
        Figure {
            name: "points_xy",
            save: Box::new(move |p: &Path| nlos_plot::save(p, (1300, 500), &bars_xy)),
        },
        Figure {
            name: "points_z",
            save: Box::new(move |p: &Path| nlos_plot::save(p, (1300, 500), &bars_z)),
        },
    ]
}

fn floor_plan(ev: &Evaluated, off: &OffScale) -> Figure {
    let tf = ev.tf;
    let mut fp = FloorPlan {
        title: format!("{}: tracks on the floor plan{}", ev.cfg.name, off.note),
        corridors: tf
            .floor_plan
            .corridors
            .iter()
            .map(|c| c.polygon.iter().map(|p| (p[0], p[1])).collect())
            .collect(),
        points: tf
            .control_points
            .iter()
            .map(|p| tf.point(&p.id, ev.two_d).unwrap())
            .map(|p| (p.id.clone(), p.x, p.y))
            .collect(),
        sensors: tf
            .uwb_sensors
            .iter()
            .map(|s| (s.id.clone(), s.x, s.y))
            .collect(),
        coils: tf.coils.iter().map(|c| (c.id.clone(), c.x, c.y)).collect(),
        tracks: Vec::new(),
    };
    if let Some(tr) = &ev.truth {
        fp.tracks
            .push(("truth".into(), usize::MAX, tr.floor_xy.clone()));
    }
    for (i, lt) in ev.tracks.iter().enumerate() {
        if off.runs.contains(&lt.run) {
            continue;
        }
        fp.tracks
            .push((lt.method.clone(), i, lt.plot.floor_xy.clone()));
    }
    Figure {
        name: "floorplan",
        save: Box::new(move |p: &Path| nlos_plot::save(p, (1500, 620), &fp)),
    }
}

fn error_over_time(ev: &Evaluated, off: &OffScale) -> Option<Figure> {
    ev.truth.as_ref()?;
    let series: Vec<(String, Vec<f64>, Vec<f64>)> = ev
        .tracks
        .iter()
        .filter(|lt| !off.runs.contains(&lt.run))
        .filter_map(|lt| {
            let err = lt.plot.error.as_ref()?;
            Some((lt.method.clone(), err.t.clone(), err.e.clone()))
        })
        .collect();
    let ts = TimeSeries {
        title: format!(
            "{}: horizontal error against the truth{}",
            ev.cfg.name, off.note
        ),
        x_label: "t (s, reference clock)".into(),
        y_label: "|error xy| (m)".into(),
        series,
        y_from_zero: true,
        colors: Vec::new(),
    };
    Some(Figure {
        name: "error_time",
        save: Box::new(move |p: &Path| nlos_plot::save(p, (1300, 450), &ts)),
    })
}

/// The mean z² per component with its band, and the expectation.
fn readings_bars(ev: &Evaluated) -> Option<Figure> {
    let rows = &ev.readings.as_ref()?.rows;
    let bars = Bars {
        title: format!(
            "{}: readings against the truth, mean z² within {READINGS_CUT}σ",
            ev.cfg.name
        ),
        y_label: "mean z² (residual / σ of fuse)²".into(),
        categories: rows
            .iter()
            .map(|r| format!("{} {}", r.stream, r.component))
            .collect(),
        series: vec![(
            "mean z²".into(),
            rows.iter().map(|r| r.stats.mean_z2).collect(),
        )],
        bands: rows.iter().map(|r| r.stats.band).collect(),
        reference: Some(("expected".into(), rows[0].stats.expected)),
    };
    Some(Figure {
        name: "readings",
        save: Box::new(move |p: &Path| nlos_plot::save(p, (1300, 450), &bars)),
    })
}
