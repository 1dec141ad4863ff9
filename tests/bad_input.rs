//! Bad input for all seven tools: each case runs one tool on a copy of a small route-3 campaign
//! (every product made once), spoiled in one way, and asserts the exit code, a single stderr line
//! that names the file (and the row and column of a bad cell), and that no file of the copy
//! changed and none was added or removed (docs/files.md, "What the tools refuse").

use crate::util::*;
use nlos_io::{Column, Table};
use std::collections::BTreeMap;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The campaign every case starts from, with every product of the chain.
struct Fixture {
    _dir: tempfile::TempDir,
    camp: PathBuf,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let cfg = dir.path().join("bad.toml");
        let t3 = std::fs::read_to_string(config("campaigns/t3.toml")).unwrap();
        let tf = config("testfield.toml");
        let text = t3
            .replace("name = \"t3\"", "name = \"bad\"\nlaps = 1")
            .replace("../testfield.toml", tf.to_str().unwrap());
        std::fs::write(&cfg, text).unwrap();
        let camp = dir.path().join("bad");
        let c = camp.to_str().unwrap();
        run_ok(
            "simulate",
            &["--config", cfg.to_str().unwrap(), "--out", c, "-q"],
        );
        run_ok("sync", &[c, "-q"]);
        milps_extract(&camp);
        run_ok("fuse", &[c, "--method", "dr", "-q"]);
        run_ok("fuse", &[c, "--method", "uwb", "-q"]);
        run_ok("baseline-lsq", &[c, "-q"]);
        run_ok("evaluate", &[c, "-q", "--plots", "png"]);
        Fixture { _dir: dir, camp }
    })
}

/// Every file below `root` with what identifies its content: inode, length, modification time.
fn snapshot(root: &Path) -> BTreeMap<PathBuf, (u64, u64, i64, i64)> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let m = std::fs::symlink_metadata(&p).unwrap();
            if m.is_dir() {
                stack.push(p.clone());
            }
            let key = p.strip_prefix(root).unwrap().to_path_buf();
            // a folder is its listing (its time changes with any look at a temporary entry)
            let id = match m.is_dir() {
                true => (0, 0, 0, 0),
                false => (m.ino(), m.len(), m.mtime(), m.mtime_nsec()),
            };
            out.insert(key, id);
        }
    }
    out
}

/// A copy of the fixture in a fresh folder: its files hard-linked (a tool that wrote into one
/// would change the inode's time; one that replaced it, the entry's inode).
fn copy_fixture(root: &Path) -> PathBuf {
    let src = &fixture().camp;
    let dst = root.join("c");
    let mut stack = vec![src.clone()];
    while let Some(d) = stack.pop() {
        let rel = d.strip_prefix(src).unwrap();
        std::fs::create_dir_all(dst.join(rel)).unwrap();
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                std::fs::hard_link(&p, dst.join(p.strip_prefix(src).unwrap())).unwrap();
            }
        }
    }
    dst
}

/// Replace a file of the copy (never write through its hard link).
fn replace(p: &Path, text: &str) {
    let _ = std::fs::remove_file(p);
    std::fs::write(p, text).unwrap();
}

/// Set one f64 cell of a table column.
fn set_f64(p: &Path, col: &str, row: usize, v: f64) {
    edit_table(p, |t| {
        let i = t.names.iter().position(|n| n == col).unwrap();
        match &mut t.columns[i] {
            Column::F64(c) => c[row] = v,
            other => panic!("{col}: {other:?}"),
        }
    });
}

/// Replace `key = …` in the `[table]` section of a TOML file (top level for an empty table).
fn set_toml(p: &Path, table: &str, key: &str, value: &str) {
    let text = std::fs::read_to_string(p).unwrap();
    let mut out = Vec::new();
    let mut section = String::new();
    let mut done = false;
    for line in text.lines() {
        let l = line.trim();
        if l.starts_with('[') {
            if !done && section == table {
                out.push(format!("{key} = {value}"));
                done = true;
            }
            section = l.trim_matches(|c| c == '[' || c == ']').to_string();
        }
        if !done && section == table && l.starts_with(&format!("{key} =")) {
            out.push(format!("{key} = {value}"));
            done = true;
            continue;
        }
        out.push(line.to_string());
    }
    if !done {
        out.push(format!("[{table}]\n{key} = {value}"));
    }
    replace(p, &(out.join("\n") + "\n"));
}

/// Edit one line of a CSV file: `row` counts data rows from 0; `f` gets the line's cells.
fn edit_csv_row(p: &Path, row: usize, f: impl FnOnce(&mut Vec<String>)) {
    let text = std::fs::read_to_string(p).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut cells: Vec<String> = lines[row + 1].split(',').map(String::from).collect();
    f(&mut cells);
    lines[row + 1] = cells.join(",");
    replace(p, &(lines.join("\n") + "\n"));
}

/// The index of a CSV column.
fn csv_col(p: &Path, name: &str) -> usize {
    let text = std::fs::read_to_string(p).unwrap();
    text.lines()
        .next()
        .unwrap()
        .split(',')
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("{}: no column {name}", p.display()))
}

/// The first data row of a CSV file whose `col` is `value`.
fn csv_row_where(p: &Path, col: &str, value: &str) -> usize {
    let k = csv_col(p, col);
    let text = std::fs::read_to_string(p).unwrap();
    text.lines()
        .skip(1)
        .position(|l| l.split(',').nth(k) == Some(value))
        .unwrap_or_else(|| panic!("{}: no row with {col} = {value}", p.display()))
}

/// One bad input: the tool, its arguments (`{c}` is the campaign copy, `{d}` the folder
/// holding it), how the copy is spoiled first, and what the error line must contain.
struct Case {
    name: String,
    tool: &'static str,
    args: Vec<String>,
    setup: Box<dyn Fn(&Path)>,
    expect: Vec<String>,
}

fn case(name: &str, tool: &'static str, args: &str, expect: &[&str]) -> Case {
    Case {
        name: name.into(),
        tool,
        args: args.split_whitespace().map(String::from).collect(),
        setup: Box::new(|_| {}),
        expect: expect.iter().map(|s| s.to_string()).collect(),
    }
}

impl Case {
    fn with(mut self, f: impl Fn(&Path) + 'static) -> Self {
        self.setup = Box::new(f);
        self
    }
}

/// Run every case; collect the failures and report them together.
fn check(cases: Vec<Case>) -> usize {
    let mut failures = Vec::new();
    let n = cases.len();
    for c in cases {
        let d = tempfile::tempdir().unwrap();
        let camp = copy_fixture(d.path());
        (c.setup)(&camp);
        let before = snapshot(d.path());
        let sub = |s: &str| {
            s.replace("{c}", camp.to_str().unwrap())
                .replace("{d}", d.path().to_str().unwrap())
        };
        let args: Vec<String> = c.args.iter().map(|a| sub(a)).collect();
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = run(c.tool, &refs);
        let err = String::from_utf8_lossy(&o.stderr).trim().to_string();
        let mut why = Vec::new();
        match o.status.code() {
            Some(1) | Some(2) => {}
            other => why.push(format!("exit {other:?}")),
        }
        if err.lines().count() != 1 {
            why.push(format!("{} stderr lines", err.lines().count()));
        }
        if !err.starts_with(&format!("{}: error: ", c.tool)) {
            why.push("no `tool: error:` prefix".into());
        }
        if err.chars().count() > 400 {
            why.push(format!("{} characters", err.chars().count()));
        }
        for e in &c.expect {
            if !err.contains(&sub(e)) {
                why.push(format!("does not name `{}`", sub(e)));
            }
        }
        let after = snapshot(d.path());
        if before != after {
            let changed: Vec<String> = before
                .keys()
                .chain(after.keys())
                .filter(|k| before.get(*k) != after.get(*k))
                .map(|k| k.display().to_string())
                .collect();
            why.push(format!("files changed: {}", changed.join(", ")));
        }
        if !why.is_empty() {
            failures.push(format!(
                "{} ({} {:?}): {}; stderr: {err}",
                c.name,
                c.tool,
                c.args,
                why.join("; ")
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {n} cases failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
    n
}

const FUSE_OUT: &str = "{c}/fuse/dr.parquet";

/// Output paths that point at inputs, the campaign, or another tool's files.
fn output_cases() -> Vec<Case> {
    let sy = "{c}/synced";
    vec![
        case("evaluate --out campaign", "evaluate", "{c} --out {c} -q", &["campaign folder"]),
        case("evaluate --out .", "evaluate", "{c} --out {c}/. -q", &["campaign folder"]),
        case("evaluate --out parent", "evaluate", "{c} --out {d} -q", &["contains"]),
        case("evaluate --out raw", "evaluate", "{c} --out {c}/raw -q", &["input"]),
        case("evaluate --out fuse", "evaluate", "{c} --out {c}/fuse -q", &["input"]),
        case("evaluate --out synced", "evaluate", "{c} --out {c}/synced -q", &["input"]),
        case("evaluate --tum raw", "evaluate", "{c} --tum {c}/raw -q", &["input"]),
        case("evaluate --summary input", "evaluate", "{c} --summary {c}/synced/uwb.csv -q", &["input"]),
        case("evaluate --summary foreign", "evaluate", "{c} --summary {d}/notes.csv -q", &["not written by evaluate"])
            .with(|c| replace(&c.parent().unwrap().join("notes.csv"), "a,b\n1,2\n")),
        case("evaluate --track is out", "evaluate", "{c} --track {c}/fuse/dr.parquet --out {c}/fuse/dr.parquet -q", &["input"]),
        case("sync --out campaign", "sync", "{c} --out {c} -q", &["campaign folder"]),
        case("sync --out raw", "sync", "{c} --out {c}/raw -q", &["input"]),
        case("sync --out parent", "sync", "{c} --out {d} -q", &["contains"]),
        case("sync --out eval", "sync", "{c} --out {c}/eval -q", &["output of evaluate"]),
        case("sync --out foreign folder", "sync", "{c} --out {d}/mine -q", &["not written by sync"])
            .with(|c| {
                let m = c.parent().unwrap().join("mine");
                std::fs::create_dir_all(&m).unwrap();
                replace(&m.join("thesis.txt"), "mine");
            }),
        case("sync --out a file", "sync", "{c} --out {c}/campaign.toml -q", &["input"]),
        case("fuse --out imu", "fuse", &format!("{{c}} --method dr --out {sy}/imu_mobile.parquet -q"), &["imu_mobile.parquet"]),
        case("fuse --out uwb", "fuse", "{c} --method uwb --out {c}/synced/uwb.csv -q", &["input"]),
        case("fuse --diag imu", "fuse", &format!("{{c}} --method uwb --diag {sy}/imu_mobile.parquet -q"), &["input"]),
        case("fuse --signals campaign.toml", "fuse", "{c} --method dr --signals {c}/campaign.toml -q", &["campaign.toml"]),
        case("fuse --out cycles", "fuse", "{c} --method dr --out {c}/milps/cycles.parquet -q", &["input"]),
        case("fuse --out another tool's", "fuse", "{c} --method dr --out {c}/baselines/x.parquet -q", &["input"]),
        case("fuse --out foreign", "fuse", "{c} --method dr --out {d}/mine.parquet -q", &["not written by fuse"])
            .with(|c| replace(&c.parent().unwrap().join("mine.parquet"), "not a table")),
        case("fuse --out twice", "fuse", "{c} --method uwb --out {d}/u.parquet --diag {d}/u.parquet -q", &["twice"]),
        case("fuse --out folder", "fuse", "{c} --method dr --out {c}/fuse -q", &["{c}/fuse"]),
        case("milps-extract --out imu", "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --out {c}/synced/imu_mobile.parquet",
            &["input"]),
        case("milps-extract --out campaign.toml", "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --out {c}/campaign.csv --kappa-out {c}/campaign.toml --ref {c}/synced/imu_ref.parquet",
            &["campaign.toml"]),
        case("milps-extract --out ref", "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --ref {c}/synced/imu_ref.parquet --out {c}/synced/imu_ref.parquet",
            &["input"]),
        case("milps-extract --out another tool's", "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --out {c}/fuse/dr.parquet",
            &["output of fuse"]),
        case("allan --out input", "allan", "{c}/synced/imu_ref.parquet --columns mag_x --out {c}/synced/imu_ref.parquet", &["input"]),
        case("allan --plot input", "allan", "{c}/synced/imu_ref.parquet --columns mag_x --out {d}/a.csv --plot {c}/eval/floorplan.png", &["output folder of evaluate"]),
        case("allan --plot folder", "allan", "{c}/synced/imu_ref.parquet --columns mag_x --out {d}/a.csv --plot {d}/p.png", &["not a file"])
            .with(|c| std::fs::create_dir_all(c.parent().unwrap().join("p.png")).unwrap()),
        case("allan --coeffs = --out", "allan", "{c}/synced/imu_ref.parquet --columns mag_x --out {d}/a.csv --coeffs {d}/a.csv", &["twice"]),
        case("baseline-lsq --out uwb", "baseline-lsq", "{c} --out {c}/synced/uwb.csv -q", &["input"]),
        case("baseline-lsq --out track", "baseline-lsq", &format!("{{c}} --track {FUSE_OUT} --out {FUSE_OUT} -q"), &["input"]),
        case("baseline-lsq --out campaign", "baseline-lsq", "{c} --out {c} -q", &["campaign folder"]),
        case("simulate --out existing", "simulate", "--config {c}/campaign.toml --out {c} -q", &["exists"]),
        case("simulate --force onto foreign", "simulate", "--config {c}/campaign.toml --out {d}/mine --force -q", &["not written by simulate"])
            .with(|c| {
                let m = c.parent().unwrap().join("mine");
                std::fs::create_dir_all(&m).unwrap();
                replace(&m.join("thesis.txt"), "mine");
            }),
        case("simulate --out config", "simulate", "--config {c}/campaign.toml --out {c}/campaign.toml --force -q", &["input"]),
    ]
}

/// Flags checked before anything is written (each used to leave a first output behind).
fn flag_cases() -> Vec<Case> {
    vec![
        case("fuse --signals txt", "fuse", "{c} --method dr --signals {d}/sig.txt -q", &["sig.txt"]),
        case("fuse --plot jpg", "fuse", "{c} --method dr --plot {d}/p.jpg -q", &["p.jpg"]),
        case("fuse --signals with uwb", "fuse", "{c} --method uwb --signals {d}/s.csv -q", &["--signals"]),
        case("fuse --method uwb+uwb", "fuse", "{c} --method uwb+uwb -q", &["uwb+uwb"]),
        case("fuse --method typo", "fuse", "{c} --method uwbb -q", &["uwbb"]),
        case("fuse --milps-free with uwb", "fuse", "{c} --method uwb --milps-free -q", &["--milps-free"]),
        case("fuse --smooth with dr", "fuse", "{c} --method dr --smooth -q", &["--smooth"]),
        case("fuse --diag with dr", "fuse", "{c} --method dr --diag {d}/x.csv -q", &["--diag"]),
        case("fuse --every 0", "fuse", "{c} --method dr --every 0 -q", &["--every"]),
        case("fuse --filter typo", "fuse", "{c} --method uwb --filter kf -q", &["--filter"]),
        case("fuse --start short", "fuse", "{c} --method dr --start 1,2 -q", &["--start"]),
        case("fuse --start nan", "fuse", "{c} --method dr --start 1,2,nan,0 -q", &["--start"]),
        case("fuse --out txt", "fuse", "{c} --method dr --out {d}/t.txt -q", &["t.txt"]),
        case("milps-extract --kappa-out txt", "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --ref {c}/synced/imu_ref.parquet --campaign {c}/campaign.toml --out {d}/cy.parquet --kappa-out {d}/k.txt",
            &["k.txt"]),
        case("milps-extract --plot jpg", "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --out {d}/cy.parquet --plot {d}/p.jpg",
            &["p.jpg"]),
        case("milps-extract --window reversed", "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --out {d}/cy.parquet --plot {d}/p.png --window 36,30",
            &["--window"]),
        case("milps-extract --window text", "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --out {d}/cy.parquet --window a,b",
            &["--window"]),
        case("milps-extract --method typo", "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --out {d}/cy.parquet --method trnd",
            &["--method"]),
        case("milps-extract --guard -1", "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --out {d}/cy.parquet --guard -1",
            &["--guard"]),
        case("milps-extract --min-samples 0", "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --out {d}/cy.parquet --min-samples 0",
            &["--min-samples"]),
        case("milps-extract --hard-iron text", "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --out {d}/cy.parquet --hard-iron 1,2",
            &["--hard-iron"]),
        case("milps-extract --clock text", "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --out {d}/cy.parquet --clock 1",
            &["--clock"]),
        case("milps-extract --schedule detect without ref", "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --out {d}/cy.parquet --schedule detect",
            &["--ref"]),
        case("evaluate --plots jpg", "evaluate", "{c} --tum {d}/tum --plots jpg -q", &["--plots"]),
        case("evaluate --summary txt", "evaluate", "{c} --summary {d}/s.txt -q", &["s.txt"]),
        case("evaluate --method count", "evaluate", "{c} --track {c}/fuse/dr.parquet --method a --method b -q", &["--method"]),
        case("allan --plot jpg", "allan", "{c}/synced/imu_ref.parquet --columns mag_x --out {d}/a.csv --plot {d}/p.jpg", &["p.jpg"]),
        case("allan --kind typo", "allan", "{c}/synced/imu_ref.parquet --columns mag_x --out {d}/a.csv --kind adv", &["--kind"]),
        case("allan --conf 1", "allan", "{c}/synced/imu_ref.parquet --columns mag_x --out {d}/a.csv --conf 1", &["--conf"]),
        case("allan --rate -1", "allan", "{c}/synced/imu_ref.parquet --columns mag_x --out {d}/a.csv --rate -1", &["--rate"]),
        case("allan --taus typo", "allan", "{c}/synced/imu_ref.parquet --columns mag_x --out {d}/a.csv --taus octav", &["--taus"]),
        case("allan --window reversed", "allan", "{c}/synced/imu_ref.parquet --columns mag_x --out {d}/a.csv --window 5,1", &["--window"]),
        case("allan unknown column", "allan", "{c}/synced/imu_ref.parquet --columns mag_q --out {d}/a.csv", &["imu_ref.parquet", "mag_q"]),
        case("allan --out txt", "allan", "{c}/synced/imu_ref.parquet --columns mag_x --out {d}/a.txt", &["a.txt"]),
        case("sync --k -1", "sync", "{c} --k -1 -q", &["--k"]),
        case("sync --k nan", "sync", "{c} --k nan -q", &["--k"]),
        case("baseline-lsq --max-iter 0", "baseline-lsq", "{c} --max-iter 0 -q", &["--max-iter"]),
        case("baseline-lsq --alpha 2", "baseline-lsq", "{c} --alpha 2 -q", &["--alpha"]),
        case("baseline-lsq --constraints typo", "baseline-lsq", "{c} --constraints side -q", &["--constraints"]),
        case("baseline-lsq --epoch-slots 2", "baseline-lsq", "{c} --epoch-slots 2 -q", &["--epoch-slots"]),
        case("baseline-lsq --sigma-aoa-deg 0", "baseline-lsq", "{c} --sigma-aoa-deg 0 -q", &["--sigma-aoa-deg"]),
        case("baseline-lsq --sigma-tdoa-m nan", "baseline-lsq", "{c} --sigma-tdoa-m nan -q", &["--sigma-tdoa-m"]),
        case("simulate missing config", "simulate", "--config {d}/none.toml --out {d}/x -q", &["none.toml"]),
        case("unknown flag", "fuse", "{c} --methd dr", &["--methd"]),
        case("--memory with strapdown", "fuse", "{c} --method strapdown --memory 8", &["--memory bounds the stores"]),
        case("--memory with --signals", "fuse", "{c} --method dr --signals {d}/s.csv --memory 8", &["--memory bounds the stores"]),
        case("no campaign", "fuse", "--method dr", &["not provided: <CAMPAIGN>"]),
    ]
}

/// campaign.toml spoiled, for every tool that reads it.
fn campaign_cases() -> Vec<Case> {
    let spoil: Vec<(&str, &str, &str, &str)> = vec![
        ("coil_order = []", "milps", "coil_order", "[]"),
        ("half_period_s = 0", "milps", "half_period_s", "0.0"),
        ("half_period_s < 0", "milps", "half_period_s", "-0.5"),
        ("camera.fps = 0", "camera", "fps", "0.0"),
        ("uwb.slot_s < 0", "uwb", "slot_s", "-0.027"),
        ("unknown coil", "milps", "coil_order", "[\"s1\", \"zz\"]"),
        ("unknown key", "milps", "half_period", "0.5"),
        ("fps = -1e308", "camera", "fps", "-1e308"),
    ];
    let keys = [
        "coil_order",
        "half_period_s",
        "half_period_s",
        "camera.fps",
        "uwb.slot_s",
        "zz",
        "half_period",
        "-1e308",
    ];
    let tools: Vec<(&'static str, &str)> = vec![
        ("sync", "{c} -q"),
        (
            "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --out {d}/cy.parquet",
        ),
        ("fuse", "{c} --method dr -q"),
        ("evaluate", "{c} -q"),
        ("baseline-lsq", "{c} -q"),
        ("simulate", "--config {c}/campaign.toml --out {d}/sim -q"),
    ];
    let mut out = Vec::new();
    for (tool, args) in &tools {
        for (k, (name, table, key, value)) in spoil.iter().enumerate() {
            let (table, key, value) = (table.to_string(), key.to_string(), value.to_string());
            out.push(
                case(
                    &format!("{tool}: {name}"),
                    tool,
                    args,
                    &["campaign.toml", keys[k]],
                )
                .with(move |c| set_toml(&c.join("campaign.toml"), &table, &key, &value)),
            );
        }
        out.push(
            case(
                &format!("{tool}: no campaign.toml"),
                tool,
                args,
                &["campaign.toml"],
            )
            .with(|c| std::fs::remove_file(c.join("campaign.toml")).unwrap()),
        );
        out.push(
            case(
                &format!("{tool}: empty campaign.toml"),
                tool,
                args,
                &["campaign.toml"],
            )
            .with(|c| replace(&c.join("campaign.toml"), "")),
        );
    }
    out
}

/// Readings checked as they are read: UWB rows and camera events.
fn reading_cases() -> Vec<Case> {
    let uwb_cell = |name: &str,
                    tool: &'static str,
                    args: &str,
                    synced: bool,
                    col: &'static str,
                    v: &'static str,
                    expect: &[&str]| {
        let file = if synced {
            "synced/uwb.csv"
        } else {
            "raw/uwb.csv"
        };
        let mut e: Vec<&str> = vec![
            if synced {
                "synced/uwb.csv"
            } else {
                "raw/uwb.csv"
            },
            "row 3",
            col,
        ];
        e.extend_from_slice(expect);
        case(name, tool, args, &e).with(move |c| {
            let p = c.join(file);
            let k = csv_col(&p, col);
            edit_csv_row(&p, 2, |cells| cells[k] = v.to_string());
        })
    };
    let mut out = Vec::new();
    for (tool, args, synced) in [
        ("sync", "{c} -q", false),
        ("fuse", "{c} --method uwb -q", true),
        ("baseline-lsq", "{c} -q", true),
        ("evaluate", "{c} -q", true),
    ] {
        out.push(uwb_cell(
            &format!("{tool}: azimuth 100"),
            tool,
            args,
            synced,
            "azimuth",
            "100",
            &["100"],
        ));
        out.push(uwb_cell(
            &format!("{tool}: azimuth 2π"),
            tool,
            args,
            synced,
            "azimuth",
            "6.283185307179586",
            &["6.28319"],
        ));
        out.push(uwb_cell(
            &format!("{tool}: elevation 2"),
            tool,
            args,
            synced,
            "elevation",
            "2",
            &[],
        ));
        out.push(uwb_cell(
            &format!("{tool}: unknown sensor"),
            tool,
            args,
            synced,
            "sensor",
            "u99",
            &["u99"],
        ));
        out.push(uwb_cell(
            &format!("{tool}: unknown tag"),
            tool,
            args,
            synced,
            "tag",
            "t9",
            &["t9"],
        ));
        out.push(uwb_cell(
            &format!("{tool}: azimuth nan"),
            tool,
            args,
            synced,
            "azimuth",
            "NaN",
            &[],
        ));
        out.push(uwb_cell(
            &format!("{tool}: slot text"),
            tool,
            args,
            synced,
            "slot",
            "x",
            &[],
        ));
        let file = if synced {
            "synced/uwb.csv"
        } else {
            "raw/uwb.csv"
        };
        out.push(
            case(
                &format!("{tool}: tdoa_ref is the own sensor"),
                tool,
                args,
                &[file, "tdoa_ref", "own sensor"],
            )
            .with(move |c| {
                let p = c.join(file);
                let (ks, kr, kt) = (
                    csv_col(&p, "sensor"),
                    csv_col(&p, "tdoa_ref"),
                    csv_col(&p, "tdoa"),
                );
                let text = std::fs::read_to_string(&p).unwrap();
                let row = text
                    .lines()
                    .skip(1)
                    .position(|l| l.split(',').nth(kt).is_some_and(|v| !v.is_empty()))
                    .unwrap();
                edit_csv_row(&p, row, |cells| cells[kr] = cells[ks].clone());
            }),
        );
        out.push(
            case(
                &format!("{tool}: a short row"),
                tool,
                args,
                &[file, "fields"],
            )
            .with(move |c| {
                let p = c.join(file);
                edit_csv_row(&p, 4, |cells| {
                    cells.pop();
                });
            }),
        );
        out.push(
            case(&format!("{tool}: empty uwb.csv"), tool, args, &[file])
                .with(move |c| replace(&c.join(file), "")),
        );
    }
    for (tool, args, file) in [
        ("sync", "{c} -q", "raw/camera_events.csv"),
        ("evaluate", "{c} -q", "synced/camera_events.csv"),
    ] {
        out.push(
            case(
                &format!("{tool}: event kind typo"),
                tool,
                args,
                &[file, "column `kind`", "uwb_scren"],
            )
            .with(move |c| {
                let p = c.join(file);
                let row = csv_row_where(&p, "kind", "uwb_screen");
                let k = csv_col(&p, "kind");
                edit_csv_row(&p, row, |cells| cells[k] = "uwb_scren".into());
            }),
        );
        out.push(
            case(
                &format!("{tool}: motion_stop first"),
                tool,
                args,
                &[file, "motion_stop"],
            )
            .with(move |c| {
                let p = c.join(file);
                let k = csv_col(&p, "kind");
                let start = csv_row_where(&p, "kind", "motion_start");
                let stop = csv_row_where(&p, "kind", "motion_stop");
                edit_csv_row(&p, start, |cells| cells[k] = "motion_stop".into());
                edit_csv_row(&p, stop, |cells| cells[k] = "motion_start".into());
            }),
        );
        out.push(
            case(
                &format!("{tool}: events out of order"),
                tool,
                args,
                &[file, "column `t`"],
            )
            .with(move |c| {
                let p = c.join(file);
                let k = csv_col(&p, "t");
                edit_csv_row(&p, 3, |cells| cells[k] = "-5".into());
            }),
        );
        out.push(
            case(&format!("{tool}: no camera events"), tool, args, &[file])
                .with(move |c| replace(&c.join(file), "")),
        );
        out.push(
            case(&format!("{tool}: header only"), tool, args, &[file])
                .with(move |c| replace(&c.join(file), "frame,t,kind,value\n")),
        );
    }
    out.push(
        case(
            "evaluate: every control point unknown",
            "evaluate",
            "{c} -q",
            &["camera_events.csv", "none of the"],
        )
        .with(|c| {
            let p = c.join("synced/camera_events.csv");
            let (kk, kv) = (csv_col(&p, "kind"), csv_col(&p, "value"));
            let text = std::fs::read_to_string(&p).unwrap();
            let lines: Vec<String> = text
                .lines()
                .map(|l| {
                    let mut cells: Vec<String> = l.split(',').map(String::from).collect();
                    if cells[kk] == "control_point" {
                        cells[kv] = "nowhere".into();
                    }
                    cells.join(",")
                })
                .collect();
            replace(&p, &(lines.join("\n") + "\n"));
        }),
    );
    out
}

/// Streams: missing, empty, NaN, unsorted, duplicated, gaps, text in a number column.
fn stream_cases() -> Vec<Case> {
    let mut out = Vec::new();
    let imu_tools: Vec<(&'static str, &str, &str)> = vec![
        ("fuse", "{c} --method dr -q", "synced/imu_mobile.parquet"),
        (
            "milps-extract",
            "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --out {d}/cy.parquet",
            "synced/imu_mobile.parquet",
        ),
        ("sync", "{c} -q", "raw/imu_mobile.parquet"),
        (
            "allan",
            "{c}/synced/imu_mobile.parquet --columns gyr_x --out {d}/a.csv",
            "synced/imu_mobile.parquet",
        ),
    ];
    for (tool, args, file) in imu_tools {
        out.push(
            case(&format!("{tool}: no IMU"), tool, args, &[file])
                .with(move |c| std::fs::remove_file(c.join(file)).unwrap()),
        );
        out.push(
            case(&format!("{tool}: empty IMU file"), tool, args, &[file])
                .with(move |c| replace(&c.join(file), "")),
        );
        out.push(
            case(&format!("{tool}: IMU not Parquet"), tool, args, &[file])
                .with(move |c| replace(&c.join(file), "t,acc_x\n1,2\n")),
        );
        out.push(
            case(
                &format!("{tool}: IMU t unsorted"),
                tool,
                args,
                &[file, "row 11", "column `t`"],
            )
            .with(move |c| set_f64(&c.join(file), "t", 10, -1e6)),
        );
        out.push(
            case(
                &format!("{tool}: IMU t duplicated"),
                tool,
                args,
                &[file, "row 11", "column `t`"],
            )
            .with(move |c| {
                let p = c.join(file);
                let t = Table::read(&p).unwrap().f64s("t").unwrap();
                set_f64(&p, "t", 10, t[9]);
            }),
        );
        out.push(
            case(
                &format!("{tool}: IMU t NaN"),
                tool,
                args,
                &[file, "row 6", "`t`"],
            )
            .with(move |c| set_f64(&c.join(file), "t", 5, f64::NAN)),
        );
        let col = if tool == "allan" { "gyr_x" } else { "acc_x" };
        if tool != "milps-extract" {
            out.push(
                case(
                    &format!("{tool}: IMU {col} NaN"),
                    tool,
                    args,
                    &[file, "row 8", col],
                )
                .with(move |c| set_f64(&c.join(file), col, 7, f64::NAN)),
            );
        }
        out.push(
            case(&format!("{tool}: IMU no column"), tool, args, &[file]).with(move |c| {
                edit_table(&c.join(file), |t| {
                    let i = t.names.iter().position(|n| n == "t").unwrap();
                    t.names[i] = "time".into();
                })
            }),
        );
    }
    out.push(
        case(
            "fuse: a gap in the IMU",
            "fuse",
            "{c} --method dr -q",
            &["imu_mobile.parquet", "gap"],
        )
        .with(|c| {
            edit_table(&c.join("synced/imu_mobile.parquet"), |t| {
                let i = t.names.iter().position(|n| n == "t").unwrap();
                if let Column::F64(v) = &mut t.columns[i] {
                    for x in v.iter_mut().skip(500) {
                        *x += 30.0;
                    }
                }
            })
        }),
    );
    out.push(
        case(
            "fuse: saturated gyro",
            "fuse",
            "{c} --method dr -q",
            &["imu_mobile.parquet", "gyr_z", "saturated"],
        )
        .with(|c| set_f64(&c.join("synced/imu_mobile.parquet"), "gyr_z", 100, 50.0)),
    );
    out.push(
        case(
            "fuse --baro: no reference IMU",
            "fuse",
            "{c} --method dr --baro -q",
            &["imu_ref.parquet"],
        )
        .with(|c| std::fs::remove_file(c.join("synced/imu_ref.parquet")).unwrap()),
    );
    out.push(
        case(
            "fuse --method milps: no cycles",
            "fuse",
            "{c} --method milps -q",
            &["cycles.parquet"],
        )
        .with(|c| std::fs::remove_file(c.join("milps/cycles.parquet")).unwrap()),
    );
    out.push(
        case(
            "fuse --method uwb: no uwb.csv",
            "fuse",
            "{c} --method uwb -q",
            &["uwb.csv"],
        )
        .with(|c| std::fs::remove_file(c.join("synced/uwb.csv")).unwrap()),
    );
    out.push(
        case(
            "fuse: cycles with a NaN",
            "fuse",
            "{c} --method milps -q",
            &["cycles.parquet", "row 3", "bx"],
        )
        .with(|c| set_f64(&c.join("milps/cycles.parquet"), "bx", 2, f64::NAN)),
    );
    out.push(
        case(
            "fuse: cycles unknown coil",
            "fuse",
            "{c} --method milps -q",
            &["cycles.parquet", "row 1", "coil"],
        )
        .with(|c| {
            edit_table(&c.join("milps/cycles.parquet"), |t| {
                let i = t.names.iter().position(|n| n == "coil").unwrap();
                if let Column::Str(v) = &mut t.columns[i] {
                    v[0] = "zz".into()
                }
            })
        }),
    );
    out.push(
        case(
            "fuse: baselines without accepted",
            "fuse",
            "{c} --method uwb+baseline -q",
            &["baselines.parquet", "accepted"],
        )
        .with(|c| {
            edit_table(&c.join("baselines/baselines.parquet"), |t| {
                let i = t.names.iter().position(|n| n == "accepted").unwrap();
                t.names.remove(i);
                t.columns.remove(i);
            })
        }),
    );
    out.push(
        case(
            "fuse: --config unknown key",
            "fuse",
            "{c} --method dr --config {d}/f.toml -q",
            &["f.toml", "line 2"],
        )
        .with(|c| replace(&c.parent().unwrap().join("f.toml"), "[dr]\nwindw = 5\n")),
    );
    out.push(
        case(
            "fuse: --config negative",
            "fuse",
            "{c} --method dr --config {d}/f.toml -q",
            &["f.toml"],
        )
        .with(|c| {
            replace(
                &c.parent().unwrap().join("f.toml"),
                "[dr]\nmax_gap_s = -1.0\n",
            )
        }),
    );
    out.push(case("milps-extract: ref t unsorted", "milps-extract",
        "--imu {c}/synced/imu_mobile.parquet --ref {c}/synced/imu_ref.parquet --campaign {c}/campaign.toml --out {d}/cy.parquet",
        &["imu_ref.parquet", "row 4", "`t`"]).with(|c| set_f64(&c.join("synced/imu_ref.parquet"), "t", 3, -1e6)));
    out.push(case("milps-extract: no samples in any slot", "milps-extract",
        "--imu {c}/synced/imu_mobile.parquet --campaign {c}/campaign.toml --out {d}/cy.parquet --min-samples 100000",
        &["imu_mobile.parquet", "no switching cycle"]));
    out.push(
        case(
            "sync: ref IMU unsorted",
            "sync",
            "{c} -q",
            &["imu_ref.parquet", "row 4", "`t`"],
        )
        .with(|c| set_f64(&c.join("raw/imu_ref.parquet"), "t", 3, -1e6)),
    );
    out.push(
        case(
            "sync: no screen readings",
            "sync",
            "{c} -q",
            &["camera_events.csv", "uwb_screen"],
        )
        .with(|c| {
            let p = c.join("raw/camera_events.csv");
            let k = csv_col(&p, "kind");
            let text = std::fs::read_to_string(&p).unwrap();
            let lines: Vec<&str> = text
                .lines()
                .filter(|l| l.split(',').nth(k) != Some("uwb_screen"))
                .collect();
            replace(&p, &(lines.join("\n") + "\n"));
        }),
    );
    out.push(
        case(
            "sync: no motion events",
            "sync",
            "{c} -q",
            &["camera_events.csv", "motion"],
        )
        .with(|c| {
            let p = c.join("raw/camera_events.csv");
            let k = csv_col(&p, "kind");
            let text = std::fs::read_to_string(&p).unwrap();
            let lines: Vec<&str> = text
                .lines()
                .filter(|l| !l.split(',').nth(k).is_some_and(|v| v.starts_with("motion")))
                .collect();
            replace(&p, &(lines.join("\n") + "\n"));
        }),
    );
    out.push(
        case(
            "evaluate: track NaN time",
            "evaluate",
            "{c} -q",
            &["dr.parquet", "row 3", "`t`"],
        )
        .with(|c| set_f64(&c.join("fuse/dr.parquet"), "t", 2, f64::NAN)),
    );
    out.push(
        case(
            "evaluate: track without x",
            "evaluate",
            "{c} -q",
            &["dr.parquet", "`x`"],
        )
        .with(|c| {
            edit_table(&c.join("fuse/dr.parquet"), |t| {
                let i = t.names.iter().position(|n| n == "x").unwrap();
                t.names[i] = "xx".into();
            })
        }),
    );
    out.push(
        case(
            "evaluate: no tracks",
            "evaluate",
            "{c} -q",
            &["fuse", "no tracks"],
        )
        .with(|c| {
            // every track and diagnostics file (the kept start search stays: it is no track)
            for e in std::fs::read_dir(c.join("fuse")).unwrap() {
                let p = e.unwrap().path();
                if p.is_file() {
                    std::fs::remove_file(p).unwrap();
                }
            }
        }),
    );
    out.push(
        case(
            "evaluate: truth unsorted",
            "evaluate",
            "{c} -q",
            &["trajectory.parquet", "row 5", "`t`"],
        )
        .with(|c| set_f64(&c.join("truth/trajectory.parquet"), "t", 4, -1e6)),
    );
    out.push(
        case(
            "baseline-lsq: track unsorted",
            "baseline-lsq",
            &format!("{{c}} --track {FUSE_OUT} -q"),
            &["dr.parquet", "row 3", "`t`"],
        )
        .with(|c| set_f64(&c.join("fuse/dr.parquet"), "t", 2, -1e6)),
    );
    out.push(
        case(
            "baseline-lsq: three tags",
            "baseline-lsq",
            "{c} -q",
            &["campaign.toml", "four"],
        )
        .with(|c| {
            let p = c.join("campaign.toml");
            let text = std::fs::read_to_string(&p).unwrap();
            let last = text.rfind("[[platform.tags]]").unwrap();
            let end = text[last..]
                .find("\n\n")
                .map(|k| last + k + 1)
                .unwrap_or(text.len());
            replace(&p, &(text[..last].to_string() + &text[end..]));
        }),
    );
    out.push(
        case(
            "allan: 1e308",
            "allan",
            "{d}/s.csv --columns x --rate 100 --out {d}/a.csv",
            &["s.csv", "row 5", "`x`", "1e308"],
        )
        .with(|c| {
            let mut s = String::from("x\n");
            for i in 0..1000 {
                s.push_str(if i == 4 { "1e308\n" } else { "0.5\n" });
            }
            replace(&c.parent().unwrap().join("s.csv"), &s);
        }),
    );
    out.push(
        case(
            "allan: text cell",
            "allan",
            "{d}/s.csv --columns x --rate 100 --out {d}/a.csv",
            &["s.csv", "row 3", "`x`"],
        )
        .with(|c| replace(&c.parent().unwrap().join("s.csv"), "x\n1\n2\nabc\n4\n")),
    );
    out.push(
        case(
            "allan: jitter",
            "allan",
            "{d}/s.csv --columns x --out {d}/a.csv",
            &["s.csv", "column `t`"],
        )
        .with(|c| {
            replace(
                &c.parent().unwrap().join("s.csv"),
                "t,x\n0,1\n0.01,2\n0.02,3\n0.05,4\n0.06,5\n",
            )
        }),
    );
    out.push(
        case(
            "allan: too few samples",
            "allan",
            "{d}/s.csv --columns x --rate 10 --out {d}/a.csv",
            &["s.csv", "too few"],
        )
        .with(|c| replace(&c.parent().unwrap().join("s.csv"), "x\n1\n")),
    );
    out.push(
        case(
            "allan: gz not gz",
            "allan",
            "{d}/s.csv.gz --columns x --rate 10 --out {d}/a.csv",
            &["s.csv.gz"],
        )
        .with(|c| replace(&c.parent().unwrap().join("s.csv.gz"), "x\n1\n2\n")),
    );
    out
}

#[test]
fn bad_outputs_are_refused_and_nothing_changes() {
    assert!(check(output_cases()) >= 35);
}

#[test]
fn bad_flags_are_refused_before_anything_is_written() {
    assert!(check(flag_cases()) >= 40);
}

#[test]
fn a_spoiled_campaign_toml_is_refused_by_every_tool() {
    assert!(check(campaign_cases()) >= 60);
}

#[test]
fn bad_readings_are_refused_with_row_and_column() {
    assert!(check(reading_cases()) >= 40);
}

#[test]
fn bad_streams_are_refused_with_row_and_column() {
    assert!(check(stream_cases()) >= 40);
}

/// `sync --skip-bad-rows` leaves the bad UWB rows out, counts them in one warning and lists them
/// in synced/report.md; the other rows are kept.
#[test]
fn sync_skips_bad_rows_when_asked_and_says_which() {
    let d = tempfile::tempdir().unwrap();
    let camp = copy_fixture(d.path());
    let p = camp.join("raw/uwb.csv");
    let ka = csv_col(&p, "azimuth");
    let ks = csv_col(&p, "sensor");
    edit_csv_row(&p, 2, |c| c[ka] = "100".into());
    edit_csv_row(&p, 7, |c| c[ks] = "u99".into());
    let n_raw = Table::read(&p).unwrap().nrows();
    let out = d.path().join("s");
    let o = run_ok(
        "sync",
        &[
            camp.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--skip-bad-rows",
            "-q",
        ],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("2 rows left out (rows 3, 8)"), "{err}");
    assert_eq!(
        Table::read(&out.join("uwb.csv")).unwrap().nrows(),
        n_raw - 2
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("row 3, column `azimuth`") && report.contains("row 8, column `sensor`"),
        "{report}"
    );
}

/// The whole suite is at least the 150 cases the issue asks for.
#[test]
fn the_suite_has_150_cases() {
    let n = output_cases().len()
        + flag_cases().len()
        + campaign_cases().len()
        + reading_cases().len()
        + stream_cases().len();
    assert!(n >= 150, "{n} cases");
}
