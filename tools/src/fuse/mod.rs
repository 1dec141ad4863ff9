//! `fuse`: tracks from the IMU (dead reckoning, seed ch. 5) and, on top of it, the Kalman
//! fusion of UWB, MILPS, baselines and the barometric height.

mod baro;
mod filter;
mod imu;
pub mod method;
mod plan;
mod plots;
mod signals;
mod start;
mod start_cache;
mod tables;

pub use start::parse_start;

use anyhow::{bail, Context};
use nlos_core::dr::{self, BaroInput, Start};
use nlos_core::fusion::{FilterKind, FuseConfig};
use nlos_io::config::{load_campaign, load_toml};
use std::path::{Path, PathBuf};

use crate::{progress, provenance};
use method::{Method, MethodKind, Obs};
use plan::Plan;

/// The default of `--memory`, MB.
pub const MEMORY_MB: usize = 32;

/// The IMU and its processed signals (apart from [`Ctx`]: parts of them are freed once no
/// step needs them).
#[derive(Clone, Copy)]
pub(crate) struct Data<'a> {
    imu: &'a imu::Imu,
    sig: &'a dr::Signals,
}

/// One run of `fuse`, as the command line gives it.
pub struct Request {
    /// campaign folder
    pub campaign: PathBuf,
    /// what to run
    pub method: Method,
    /// the filter (overrides the config's filter.kind)
    pub filter: Option<FilterKind>,
    /// also the RTS smoother
    pub smooth: bool,
    /// MB of the filtered track and as many of smoother nodes held in memory (the older ones
    /// wait in temporary files; default [`MEMORY_MB`])
    pub memory: Option<usize>,
    /// MILPS without the heading (3.7)–(3.9)
    pub milps_free: bool,
    /// MILPS cycles (default <campaign>/milps/cycles.parquet)
    pub cycles: Option<PathBuf>,
    /// baselines (default <campaign>/baselines/baselines.parquet)
    pub baselines: Option<PathBuf>,
    /// diagnostics table (default beside the track)
    pub diag: Option<PathBuf>,
    /// fuse the barometric height
    pub baro: bool,
    /// parameters (TOML)
    pub config: Option<PathBuf>,
    /// output track (default <campaign>/fuse/<run>.parquet)
    pub out: Option<PathBuf>,
    /// the mobile IMU (default <campaign>/synced/imu_mobile.parquet)
    pub imu: Option<PathBuf>,
    /// the reference IMU (default <campaign>/synced/imu_ref.parquet)
    pub reference: Option<PathBuf>,
    /// the start pose
    pub start: Option<Start>,
    /// the extracted signals table
    pub signals: Option<PathBuf>,
    /// plots of the extracted signals
    pub plot: Option<PathBuf>,
    /// every n-th sample of the track
    pub every: usize,
    /// no progress bar and no log line
    pub quiet: bool,
}

impl Request {
    /// The combinations of flags that mean nothing, refused before anything is read.
    pub fn check(&self) -> anyhow::Result<()> {
        let (m, filter) = (&self.method.name, self.method.is_filter());
        if self.milps_free && !self.method.fuses(Obs::Milps) {
            bail!("--milps-free changes the MILPS observations, but --method {m} fuses none");
        }
        if self.method.kind != MethodKind::Dr && (self.signals.is_some() || self.plot.is_some()) {
            bail!("--signals and --plot need --method dr");
        }
        if let Some(p) = &self.plot {
            nlos_plot::check_type(p)?;
        }
        for p in [&self.out, &self.signals, &self.diag].into_iter().flatten() {
            nlos_io::table::Format::of(p)?;
        }
        let kalman_only = self.smooth
            || self.filter.is_some()
            || self.milps_free
            || self.diag.is_some()
            || self.memory.is_some();
        if !filter && kalman_only {
            bail!("--smooth, --filter, --milps-free, --diag and --memory belong to the Kalman methods (uwb, milps, …), not to --method {m}");
        }
        if self.baro && self.method.kind == MethodKind::Strapdown {
            bail!("--baro: the barometer is fused by the dr method, not by strapdown");
        }
        if self.every == 0 {
            bail!("--every must be at least 1");
        }
        Ok(())
    }

    /// Bytes of the filtered track (and as many of smoother nodes) held in memory.
    fn memory_bytes(&self) -> usize {
        self.memory.unwrap_or(MEMORY_MB) << 20
    }

    /// The parameters: --config (or the seed's defaults) with --filter and --milps-free applied.
    fn config(&self) -> anyhow::Result<FuseConfig> {
        let mut cfg: FuseConfig = match &self.config {
            Some(p) => load_toml(p)?,
            None => FuseConfig::default(),
        };
        if let Some(f) = self.filter {
            cfg.filter.kind = f;
        }
        if self.milps_free {
            cfg.obs.milps_orientation_free = true;
        }
        let file = self.config.as_ref().map(|p| p.display().to_string());
        cfg.validate()
            .map_err(|e| anyhow::anyhow!("{}: {e}", file.unwrap_or_default()))?;
        Ok(cfg)
    }
}

/// What a finished run leaves for the binary: the staged outputs and the log line.
pub struct Finished {
    /// the outputs, staged; `commit()` moves them into place
    pub outs: nlos_io::outputs::Outputs,
    /// the one-line summary (printed unless quiet)
    pub log: String,
}

/// What the steps of one run share.
#[derive(Clone, Copy)]
pub(crate) struct Ctx<'a> {
    req: &'a Request,
    cfg: &'a FuseConfig,
    campaign: &'a nlos_io::config::Campaign,
    imu_path: &'a Path,
    bridged: usize,
    geo: &'a nlos_core::fusion::Geometry,
    /// where the start search is kept for the campaign's other runs (beside the track)
    search_dir: &'a Path,
}

/// Run one request: read, compute, write the staged outputs (the caller commits them).
pub fn run(req: &Request) -> anyhow::Result<Finished> {
    let cfg = req.config()?;
    let dir = req.campaign.as_path();
    let campaign_file = dir.join("campaign.toml");
    let campaign =
        load_campaign(&campaign_file).with_context(|| format!("campaign {}", dir.display()))?;
    let imu_path = req
        .imu
        .clone()
        .unwrap_or_else(|| dir.join("synced/imu_mobile.parquet"));
    let run_name = plan::run_name(&req.method, &cfg, req.baro);
    let plan = plan::plan_outputs(req, &campaign_file, &imu_path, &run_name)?;
    let searches = start::searches(req, &campaign);
    let baro_ref = match req.baro && req.method.kind != MethodKind::Strapdown {
        true => Some(baro::BaroRef::load(req, &campaign)?),
        false => None,
    };
    let input = read_input(req, &cfg, &imu_path, &plan, searches, baro_ref.as_ref())?;
    let (imu, bridged) = match &input {
        Input::Streamed(s) => (&s.imu, s.bridged),
        Input::Whole { imu, bridged } => (imu, *bridged),
    };
    let mut geo = crate::events::geometry(&campaign);
    let loaded = match req.method.is_filter() {
        true => filter::method_events(req, &cfg, &campaign, imu, &mut geo)?,
        false => start::search_events(req, &cfg, &campaign, imu, &mut geo)?,
    };
    let search_dir = plan.out.parent().map(Path::to_path_buf).unwrap_or_default();
    let ctx = Ctx {
        req,
        cfg: &cfg,
        campaign: &campaign,
        imu_path: &imu_path,
        bridged,
        geo: &geo,
        search_dir: &search_dir,
    };
    let log = match input {
        Input::Streamed(s) => run_kalman(&ctx, &plan, s, loaded, baro_ref.as_ref())?,
        Input::Whole { imu, .. } => {
            let motion_start = searches.then(|| start::motion_start(&imu));
            run_dead_reckoning(&ctx, &plan, imu, &loaded, baro_ref.as_ref(), motion_start)?
        }
    };
    Ok(Finished {
        outs: plan.outs,
        log,
    })
}

/// The mobile IMU as a method reads it (one per run: the size of the variants does not matter).
#[allow(clippy::large_enum_variant)]
enum Input {
    /// the Kalman methods: a row group at a time into a store of signal rows
    Streamed(signals::Streamed),
    /// dead reckoning and strapdown: whole
    Whole { imu: imu::Imu, bridged: usize },
}

/// Read the mobile IMU as the method reads it (with its barometric heights for a Kalman method).
fn read_input(
    req: &Request,
    cfg: &FuseConfig,
    imu_path: &Path,
    plan: &Plan,
    searches: bool,
    baro_ref: Option<&baro::BaroRef>,
) -> anyhow::Result<Input> {
    if !req.method.is_filter() {
        let (imu, bridged) = imu::read_imu(imu_path, &cfg.dr, req.baro)?;
        return Ok(Input::Whole { imu, bridged });
    }
    let spill_dir = plan.out_tmp.parent().unwrap_or(Path::new("."));
    let (b, interval) = (&cfg.dr.baro, cfg.obs.baro_interval_s);
    let feed = baro_ref.map(|r| baro::BaroFeed::new(r, b, interval));
    let mem = req.memory_bytes();
    let s = signals::read_and_process(imu_path, &cfg.dr, feed, searches, spill_dir, mem)?;
    Ok(Input::Streamed(s))
}

/// A Kalman method over the stored signal rows; returns the log line.
fn run_kalman(
    ctx: &Ctx,
    plan: &Plan,
    s: signals::Streamed,
    loaded: crate::events::Loaded,
    baro_ref: Option<&baro::BaroRef>,
) -> anyhow::Result<String> {
    let signals::Streamed {
        imu,
        mut processed,
        motion_start,
        baro_events,
        ..
    } = s;
    let data = Data {
        imu: &imu,
        sig: &processed.head,
    };
    let (start, start_from) = start::start_pose(ctx, data, &loaded.events, motion_start)?;
    let prepared = filter::prepare(ctx, loaded, baro_events.zip(baro_ref))?;
    processed.head = Default::default();
    let run = filter::FilterRun {
        req: ctx.req,
        cfg: ctx.cfg,
        geo: ctx.geo,
        t: &imu.t,
        start: &start,
        plan,
    };
    let mut done = filter::run_filter(&run, &mut processed.rows, prepared)?;
    // the tables need neither the IMU nor its signals: freed before they are built
    drop((imu, processed));
    filter::write_filtered(ctx.req, &mut done, &start_from, ctx.bridged, plan)
}

/// Dead reckoning or strapdown over the whole IMU; returns the log line.
fn run_dead_reckoning(
    ctx: &Ctx,
    plan: &Plan,
    mut imu: imu::Imu,
    loaded: &crate::events::Loaded,
    baro_ref: Option<&baro::BaroRef>,
    motion_start: Option<f64>,
) -> anyhow::Result<String> {
    let mut sig = dr::process(&imu.slices(), &ctx.cfg.dr);
    let data = Data {
        imu: &imu,
        sig: &sig,
    };
    let (start, start_from) = start::start_pose(ctx, data, &loaded.events, motion_start)?;
    // strapdown reads the raw IMU only; the dead reckoning the times, the barometer and the
    // prediction's signals, unless its signals are written or plotted
    if ctx.req.method.kind == MethodKind::Strapdown {
        sig = Default::default();
    } else if plan.signals.is_none() && plan.plots.is_none() {
        imu.drop_motion();
        sig.keep_predictor_inputs();
    }
    let mut inputs = vec![ctx.imu_path.display().to_string()];
    let baro = match baro_ref {
        Some(r) => {
            inputs.push(r.path.display().to_string());
            Some(baro::load_baro(r, &imu, ctx.imu_path)?)
        }
        None => None,
    };
    let data = Data {
        imu: &imu,
        sig: &sig,
    };
    let dr_start = DrStart {
        start: &start,
        from: &start_from,
    };
    run_dr(ctx, data, baro, inputs, &dr_start, plan)
}

/// The start pose and how it was found (for the log line).
struct DrStart<'a> {
    start: &'a Start,
    from: &'a str,
}

/// Dead reckoning (with `baro` the barometric height) or plain strapdown; returns the log line.
fn run_dr(
    ctx: &Ctx,
    data: Data,
    baro: Option<baro::BaroData>,
    inputs: Vec<String>,
    start: &DrStart,
    plan: &Plan,
) -> anyhow::Result<String> {
    let (req, imu) = (ctx.req, data.imu);
    let (start_from, start) = (start.from, start.start);
    let run_name = plan.run_name.as_str();
    let pb = progress(imu.t.len() as u64, run_name, req.quiet);
    let strapdown = req.method.kind == MethodKind::Strapdown;
    let track = if strapdown {
        dr::strapdown(&imu.slices(), start)
    } else {
        let baro = baro.as_ref().map(|d| BaroInput {
            p_mobile: d.p_mobile,
            p_ref: &d.p_ref,
            temp_c: &d.temp_c,
            z_ref: d.z_ref,
        });
        dr::run(data.sig, &imu.t, start, &ctx.cfg.dr, baro.as_ref(), |k| {
            pb.set_position(k as u64)
        })
    };
    pb.finish_and_clear();
    let prov = provenance("fuse", inputs).with("nlos.method", run_name);
    tables::write_track(track.t.len(), req.every, &plan.out_tmp, &prov, |idx| {
        Ok(tables::TrackPart::of_dr(&track, idx, !strapdown))
    })?;
    if let (false, Some(p)) = (strapdown, &plan.signals) {
        tables::signals_table(imu, data.sig, &track).write(p, &prov)?;
    }
    if let (false, Some(p)) = (strapdown, &plan.plots) {
        plots::plots(p, imu, data.sig, &track)?;
    }
    let count = |f: &dyn Fn(&dr::Flags) -> bool| track.flags.iter().filter(|x| f(x)).count();
    Ok(format!(
        "fuse: {run_name}: {} samples ({} gaps bridged), start from {start_from}; ZUPT {}, curve speed {}, slope speed {} samples; wrote {}",
        imu.t.len(),
        ctx.bridged,
        count(&|f| f.zupt),
        count(&|f| f.curve),
        count(&|f| f.slope),
        plan.out.display()
    ))
}
