//! `import`: a ROS 2 recording (MCAP, CDR) into a campaign's raw IMU tables (docs/files.md,
//! "From a ROS 2 recording").

mod assemble;
mod recording;
mod ros2;
mod topics;

pub use recording::StampSource;
pub use ros2::{MsgKind, MGS_PER_TESLA, PA_PER_MBAR};
pub use topics::{MobileTopics, ReferenceTopics, TopicMap};

use crate::provenance;
use nlos_io::outputs::Outputs;
use std::path::PathBuf;

/// What to import, and where to.
#[derive(Debug, Clone)]
pub struct Request {
    /// the MCAP file
    pub input: PathBuf,
    /// the campaign folder (raw/ is written into it)
    pub campaign: PathBuf,
    /// which topic holds which stream
    pub topics: TopicMap,
    /// header stamps or log times
    pub stamp: StampSource,
    /// replace raw tables that exist
    pub force: bool,
}

/// What a run wrote: the outputs to commit and one line per table.
pub struct Done {
    /// the staged outputs
    pub outs: Outputs,
    /// the report lines
    pub log: Vec<String>,
}

/// Read the recording, assemble the tables, stage them.
pub fn run(req: &Request) -> anyhow::Result<Done> {
    let mobile = req.topics.mobile_streams()?;
    let reference = req.topics.reference_streams()?;
    let raw = req.campaign.join("raw");
    let mut targets = vec![("imu_mobile", raw.join("imu_mobile.parquet"), mobile.clone())];
    if let Some(r) = &reference {
        targets.push(("imu_ref", raw.join("imu_ref.parquet"), r.clone()));
    }
    let mut outs = Outputs::new("import");
    outs.input(&req.input)?;
    let mut staged = Vec::new();
    for (_, target, _) in &targets {
        if target.exists() && !req.force {
            anyhow::bail!(
                "{}: exists (a recording's raw stream is never replaced unasked); pass --force to replace it",
                target.display()
            );
        }
        staged.push(outs.file(target)?);
    }
    let all: Vec<topics::Stream> = targets.iter().flat_map(|t| t.2.clone()).collect();
    let msgs = recording::read(&req.input, &all, req.stamp)?;
    let inputs = vec![req.input.display().to_string()];
    let prov = provenance("import", inputs);
    let mut log = Vec::new();
    for ((name, _, streams), tmp) in targets.iter().zip(&staged) {
        let what = format!("{} ({name})", req.input.display());
        let a = assemble::assemble(&what, streams, &msgs)?;
        a.table.write(tmp, &prov)?;
        log.push(format!(
            "import: {}",
            a.summary(&format!("raw/{name}.parquet"))
        ));
    }
    Ok(Done { outs, log })
}
