//! `milps-extract`: coil fields per switching cycle from a magnetometer stream (seed 3.2.2,
//! 3.10), the schedule checked against (or detected from) the reference IMU, and κ per coil.

pub mod options;
mod plot;
mod reference;
mod stream;
mod tables;

use anyhow::{bail, Context};
use nlos_core::campaign::PositiveHalf;
use nlos_core::milps::{extract, Cycle, Schedule, Skipped};
use nlos_io::outputs::Outputs;
use std::path::PathBuf;

use crate::provenance;
use options::{ClockMap, Extraction, GyroNoise, HardIron, ScheduleSource};
use reference::{KappaRow, RefInputs};
use stream::MagStream;

/// One run, as the command line gives it.
pub struct Request {
    /// the magnetometer stream
    pub imu: PathBuf,
    /// its clock onto the reference clock
    pub clock: ClockMap,
    /// the campaign file
    pub campaign: PathBuf,
    /// the cycles table
    pub out: PathBuf,
    /// the static reference IMU's stream
    pub reference: Option<PathBuf>,
    /// its clock onto the reference clock
    pub ref_clock: ClockMap,
    /// the extraction
    pub method: Extraction,
    /// the hard-iron offset
    pub hard_iron: HardIron,
    /// the gyro's white noise
    pub gyro_noise: GyroNoise,
    /// the schedule's source
    pub schedule: ScheduleSource,
    /// where κ goes (default kappa.csv beside --out)
    pub kappa_out: Option<PathBuf>,
    /// the plot and its window
    pub plot: Option<PathBuf>,
    /// the plot's window, s
    pub window: [f64; 2],
    /// the extraction's settings
    pub settings: Settings,
}

/// How the clusters are formed.
#[derive(Debug, Clone, Copy)]
pub struct Settings {
    /// samples this close to a switching instant are left out, s
    pub guard: f64,
    /// fewest samples per half-slot cluster
    pub min_samples: usize,
    /// the variance's block length, s (0: the samples' scatter)
    pub var_block: f64,
}

/// The staged outputs and the log lines (printed once they are in place).
pub struct Finished {
    /// commit() moves them into place
    pub outs: Outputs,
    /// what the run saw
    pub log: Vec<String>,
}

impl Request {
    /// The settings that mean nothing, refused before anything is read.
    pub fn check(&self) -> anyhow::Result<()> {
        let s = &self.settings;
        if !(s.var_block >= 0.0 && s.var_block.is_finite()) {
            bail!("--var-block {} must be zero or positive", s.var_block);
        }
        if !(s.guard >= 0.0 && s.guard.is_finite()) {
            bail!("--guard {} must be zero or positive", s.guard);
        }
        if s.min_samples < 2 {
            bail!("--min-samples {}: must be at least 2", s.min_samples);
        }
        if let Some(p) = &self.plot {
            nlos_plot::check_type(p)?;
        }
        Ok(())
    }
}

/// The staged paths of a run.
struct Staged {
    outs: Outputs,
    out: PathBuf,
    kappa: Option<PathBuf>,
    plot: Option<PathBuf>,
}

fn declare(req: &Request) -> anyhow::Result<Staged> {
    let mut outs = Outputs::new("milps-extract");
    outs.input(&req.imu)?.input(&req.campaign)?;
    if let Some(r) = &req.reference {
        outs.input(r)?;
    }
    let out = outs.file(&req.out)?;
    let kappa_path = req
        .kappa_out
        .clone()
        .unwrap_or_else(|| req.out.with_file_name("kappa.csv"));
    nlos_io::table::Format::of(&req.out)?;
    nlos_io::table::Format::of(&kappa_path)?;
    let kappa = req
        .reference
        .as_ref()
        .map(|_| outs.file(&kappa_path))
        .transpose()?;
    let plot = req.plot.as_ref().map(|p| outs.file(p)).transpose()?;
    Ok(Staged {
        outs,
        out,
        kappa,
        plot,
    })
}

/// Extract the cycles of the (derotated) stream; with a gyro noise, the derotation's share of
/// each cycle's variance is added.
fn extract_cycles(
    s: &MagStream,
    sched: &Schedule,
    req: &Request,
    sigma: Option<[f64; 3]>,
) -> (Vec<Cycle>, Vec<Skipped>) {
    let (m, set) = ([&s.mag[0][..], &s.mag[1][..], &s.mag[2][..]], &req.settings);
    let method = req.method.method();
    let (mut cycles, skipped) = extract(
        &s.t,
        m,
        sched,
        set.guard,
        set.min_samples,
        method,
        set.var_block,
    );
    if let Some(sg) = sigma {
        nlos_core::milps::add_derotation_noise(&mut cycles, &s.t, m, sched, method, sg);
    }
    (cycles, skipped)
}

/// Run one request: read, extract, write the staged outputs (the caller commits them).
pub fn run(req: &Request) -> anyhow::Result<Finished> {
    let mut log: Vec<String> = Vec::new();
    let campaign = nlos_io::config::load_campaign(&req.campaign)?;
    let (cfg, tf) = (&campaign.config, &campaign.testfield);
    let staged = declare(req)?;
    let m = &cfg.milps;
    let sched = Schedule {
        n_coils: m.coil_order.len(),
        first_slot_start: m.first_slot_start_s,
        half_period: m.half_period_s,
        positive_first: m.positive_half == PositiveHalf::First,
    };
    let coils: Vec<_> = m
        .coil_order
        .iter()
        .map(|id| {
            tf.coils.iter().find(|c| &c.id == id).with_context(|| {
                format!(
                    "{}: milps.coil_order names unknown coil `{id}`",
                    req.campaign.display()
                )
            })
        })
        .collect::<anyhow::Result<_>>()?;
    let detect = req.schedule == ScheduleSource::Detect;
    if detect && req.reference.is_none() {
        bail!("--schedule detect needs the reference IMU (--ref)");
    }
    let (sched, kappa_rows) = match &req.reference {
        Some(rp) => {
            let stream = stream::read_mag(rp, req.ref_clock)?;
            let r = RefInputs {
                stream: &stream,
                path: rp,
                campaign: &req.campaign,
                tf,
                coils: &coils,
                first_slot_start: m.first_slot_start_s,
            };
            let sched = reference::schedule(&r, sched, detect, &req.settings, &mut log)?;
            let rows = reference::kappas(&r, &sched, &req.settings, &mut log)?;
            (sched, rows)
        }
        None => (sched, Vec::new()),
    };
    let prep = stream::Prepare {
        derotate: req.method.derotates().then_some(&sched),
        hard_iron: req.hard_iron,
        gyro_noise: req.gyro_noise,
    };
    // the derotation is read with the stream; the time below is the extraction's
    let stream::Prepared { stream: s, sigma } =
        stream::read_prepared(&req.imu, req.clock, &prep, &mut log)?;
    let t_extract = std::time::Instant::now();
    let (cycles, skipped) = extract_cycles(&s, &sched, req, sigma);
    let extract_ms = t_extract.elapsed().as_secs_f64() * 1e3;
    if cycles.is_empty() {
        let eg = skipped
            .first()
            .map(|s| format!(", e.g. {}", s.reason))
            .unwrap_or_default();
        bail!(
            "{}: no switching cycle could be extracted ({} slots skipped{eg})",
            req.imu.display(),
            skipped.len()
        );
    }
    for sk in &skipped {
        log.push(format!(
            "milps-extract: slot {} (flip at {:.3} s) skipped: {}",
            sk.slot, sk.t, sk.reason
        ));
    }
    let kappa_of = |ci: usize| {
        let estimated = kappa_rows
            .iter()
            .find(|r| r.coil == coils[ci].id)
            .map(|r| r.kappa);
        estimated.unwrap_or_else(|| coils[ci].kappa())
    };
    let mut outs = staged.outs;
    let prov = provenance(
        "milps-extract",
        vec![
            req.imu.display().to_string(),
            req.campaign.display().to_string(),
            format!("method={} guard={}", req.method.name(), req.settings.guard),
        ],
    );
    let cycles_prov = prov
        .clone()
        .with(crate::cycles::METHOD_KEY, req.method.name());
    tables::cycles_table(&cycles, &m.coil_order, kappa_of).write(&staged.out, &cycles_prov)?;
    write_kappa(&mut outs, staged.kappa.as_ref(), &kappa_rows, &prov)?;
    let span = s.t[s.t.len() - 1] - s.t[0];
    log.push(format!(
        "milps-extract: {} cycles written to {}, {} slots skipped; extracting {} samples ({span:.0} s) took {extract_ms:.1} ms",
        cycles.len(),
        req.out.display(),
        skipped.len(),
        s.t.len(),
    ));
    if let Some(pp) = &staged.plot {
        let spec = plot::PlotSpec {
            window: req.window,
            sched: &sched,
            guard: req.settings.guard,
            method: req.method.name(),
        };
        plot::plot(pp, &s, &cycles, &spec)?;
    }
    Ok(Finished { outs, log })
}

/// kappa.csv, or no file when no coil's κ could be estimated.
fn write_kappa(
    outs: &mut Outputs,
    path: Option<&PathBuf>,
    rows: &[KappaRow],
    prov: &nlos_io::provenance::Provenance,
) -> anyhow::Result<()> {
    match path {
        Some(kp) if rows.is_empty() => outs.discard(kp),
        Some(kp) => tables::kappa_table(rows).write(kp, prov)?,
        None => {}
    }
    Ok(())
}
