//! `fuse`: tracks from the IMU (dead reckoning, seed ch. 5) and, on top of it, the Kalman
//! fusion of UWB, MILPS, baselines and the barometric height.

mod baro;
mod dead_reckoning;
mod filter;
mod imu;
mod kept;
mod kept_baro;
mod kept_folder;
mod kept_signals;
pub mod method;
mod phase;
mod plan;
mod plots;
mod signals;
mod start;
mod start_cache;
mod tables;
mod track_stream;

pub use phase::Phase;
pub use start::parse_start;

use anyhow::{bail, Context};
use nlos_core::dr::{self, Start};
use nlos_core::fusion::{FilterKind, FuseConfig};
use nlos_io::config::{load_campaign, load_toml};
use std::path::{Path, PathBuf};

use kept_baro::KeptBaro;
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
    /// take the steps' times ([`Finished::timings`])
    pub timings: bool,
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
        let kalman_only =
            self.smooth || self.filter.is_some() || self.milps_free || self.diag.is_some();
        if !filter && kalman_only {
            bail!("--smooth, --filter, --milps-free and --diag belong to the Kalman methods (uwb, milps, …), not to --method {m}");
        }
        let whole = self.method.kind == MethodKind::Strapdown
            || self.signals.is_some()
            || self.plot.is_some();
        if self.memory.is_some() && whole {
            bail!("--memory bounds the stores of the Kalman methods and of dr; strapdown, --signals and --plot hold the whole recording");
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
    /// the steps' times, when asked for (the caller marks the commit)
    pub timings: crate::timings::Timings<Phase>,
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
    let mut timings = crate::timings::Timings::new(req.timings);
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
    timings.mark(Phase::Setup);
    let input = read_input(req, &cfg, &imu_path, &plan, searches, baro_ref.as_ref())?;
    timings.mark(Phase::Reading);
    let (imu, bridged) = match &input {
        Input::Streamed(s) => (&s.imu, s.bridged),
        Input::Whole { imu, bridged } => (imu, *bridged),
    };
    let mut geo = crate::events::geometry(&campaign);
    let loaded = match req.method.is_filter() {
        true => filter::method_events(req, &cfg, &campaign, imu, &mut geo)?,
        false => start::search_events(req, &cfg, &campaign, imu, &mut geo)?,
    };
    timings.mark(Phase::Events);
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
        Input::Streamed(s) if req.method.is_filter() => {
            run_kalman(&ctx, &plan, s, loaded, baro_ref.as_ref(), &mut timings)?
        }
        Input::Streamed(s) => {
            dead_reckoning::streamed(&ctx, &plan, s, &loaded.events, baro_ref.as_ref())?
        }
        Input::Whole { imu, .. } => {
            let motion_start = searches.then(|| start::motion_start(&imu));
            let baro = baro_ref.as_ref();
            dead_reckoning::whole(&ctx, &plan, imu, &loaded, baro, motion_start)?
        }
    };
    if !req.method.is_filter() {
        timings.mark(Phase::DeadReckoning);
    }
    Ok(Finished {
        outs: plan.outs,
        log,
        timings,
    })
}

/// The mobile IMU as a method reads it (one per run: the size of the variants does not matter).
#[allow(clippy::large_enum_variant)]
enum Input {
    /// the Kalman methods and dead reckoning: a row group at a time into a store of signal rows
    Streamed(signals::Streamed),
    /// strapdown, and dead reckoning whose signals are written or plotted: whole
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
    // strapdown reads the raw columns, and the signals written or plotted are whole
    let strapdown = req.method.kind == MethodKind::Strapdown;
    let filter = req.method.is_filter();
    if strapdown || (!filter && (plan.signals.is_some() || plan.plots.is_some())) {
        let (imu, bridged) = imu::read_imu(imu_path, &cfg.dr, req.baro)?;
        return Ok(Input::Whole { imu, bridged });
    }
    let spill_dir = plan.out_tmp.parent().unwrap_or(Path::new("."));
    // the filter fuses a height every obs.baro_interval_s, the dead reckoning every dr.baro.interval_s
    let b = &cfg.dr.baro;
    let interval = if filter {
        cfg.obs.baro_interval_s
    } else {
        b.interval_s
    };
    // the signals and heights are kept beside the track for the campaign's other runs, as the
    // start search is: heights a run with the same inputs kept are read, not made again
    let kept = plan.out.parent();
    let kept_baro = baro_ref
        .zip(kept)
        .and_then(|(r, dir)| KeptBaro::of(dir, &r.key(imu_path, b, interval)));
    let heights = kept_baro.as_ref().and_then(KeptBaro::read);
    let feed = match heights {
        Some(_) => None,
        None => baro_ref
            .map(|r| baro::BaroFeed::new(r, b, interval))
            .transpose()?,
    };
    let mem = req.memory_bytes();
    let mut s = signals::read_and_process(imu_path, &cfg.dr, feed, searches, spill_dir, mem, kept)?;
    match (heights, &kept_baro, &s.baro_events) {
        (Some(h), _, _) => s.baro_events = Some(h),
        (None, Some(k), Some(made)) => k.keep(made),
        _ => {}
    }
    Ok(Input::Streamed(s))
}

/// A Kalman method over the stored signal rows; returns the log line.
fn run_kalman(
    ctx: &Ctx,
    plan: &Plan,
    s: signals::Streamed,
    loaded: crate::events::Loaded,
    baro_ref: Option<&baro::BaroRef>,
    timings: &mut crate::timings::Timings<Phase>,
) -> anyhow::Result<String> {
    let start::Started {
        imu,
        mut rows,
        start,
        from: start_from,
        baro_events,
    } = start::start_streamed(ctx, s, &loaded.events)?;
    timings.mark(Phase::StartPose);
    let prepared = filter::prepare(ctx, loaded, baro_events.zip(baro_ref))?;
    let run = filter::FilterRun {
        req: ctx.req,
        cfg: ctx.cfg,
        geo: ctx.geo,
        t: &imu.t,
        dt: imu.dt0,
        start: &start,
        plan,
    };
    let done = filter::run_filter(&run, &mut rows, prepared)?;
    // the tables need neither the IMU nor its signals: freed before they are built
    drop((imu, rows));
    timings.mark(Phase::Filter);
    let log = filter::write_filtered(&done, &start_from, ctx.bridged, plan)?;
    timings.mark(Phase::Writing);
    Ok(log)
}
