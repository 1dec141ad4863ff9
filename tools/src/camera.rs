//! The camera's events (`raw/camera_events.csv`): their kinds, checked as they are read.

use anyhow::bail;
use std::path::Path;

/// What a camera frame shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// the UWB system's screen with its slot number (`value`)
    UwbScreen,
    /// the platform starts to move
    MotionStart,
    /// the platform stops
    MotionStop,
    /// the crossing lever passes a control point (`value`: its id)
    ControlPoint,
}

impl EventKind {
    /// Every kind with its name in the file.
    pub const ALL: [(EventKind, &'static str); 4] = [
        (EventKind::UwbScreen, "uwb_screen"),
        (EventKind::MotionStart, "motion_start"),
        (EventKind::MotionStop, "motion_stop"),
        (EventKind::ControlPoint, "control_point"),
    ];

    /// The kind of a name in the file.
    pub fn parse(name: &str) -> Option<EventKind> {
        Self::ALL.iter().find(|(_, n)| *n == name).map(|(k, _)| *k)
    }
}

/// The kinds of every row, refusing an unknown kind and a stop of motion that no start precedes
/// (row numbers 1-based over the data rows, as the other readers give them).
pub fn check_events(path: &Path, kinds: &[String]) -> anyhow::Result<Vec<EventKind>> {
    let mut out = Vec::with_capacity(kinds.len());
    let mut moving = false;
    for (i, name) in kinds.iter().enumerate() {
        let Some(k) = EventKind::parse(name) else {
            let known: Vec<&str> = EventKind::ALL.iter().map(|(_, n)| *n).collect();
            bail!(
                "{}: row {} (line {}), column `kind`: unknown event kind `{}` (expected {})",
                path.display(),
                i + 1,
                i + 2,
                crate::clip(name, 24),
                known.join(", ")
            );
        };
        match k {
            EventKind::MotionStart => moving = true,
            EventKind::MotionStop if !moving => bail!(
                "{}: row {} (line {}), column `kind`: motion_stop without a motion_start before it",
                path.display(),
                i + 1,
                i + 2
            ),
            EventKind::MotionStop => moving = false,
            _ => {}
        }
        out.push(k);
    }
    Ok(out)
}

/// Camera events must be in time order (the frames are).
pub fn check_order(path: &Path, t: &[f64]) -> anyhow::Result<()> {
    if let Some(i) = (1..t.len()).find(|&i| t[i] < t[i - 1]) {
        bail!(
            "{}: row {} (line {}), column `t`: {} is before {} (events must be in frame order)",
            path.display(),
            i + 1,
            i + 2,
            crate::num(t[i]),
            crate::num(t[i - 1])
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_kinds_and_early_stops_are_refused() {
        let p = Path::new("c.csv");
        let k = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let ok = check_events(
            p,
            &k(&["uwb_screen", "motion_start", "control_point", "motion_stop"]),
        );
        assert_eq!(ok.unwrap()[2], EventKind::ControlPoint);
        let e = check_events(p, &k(&["uwb_screen", "uwb_scren"]))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("c.csv: row 2 (line 3), column `kind`: unknown event kind `uwb_scren`"),
            "{e}"
        );
        let e = check_events(p, &k(&["motion_stop", "motion_start"]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("row 1") && e.contains("without a motion_start"),
            "{e}"
        );
    }
}
