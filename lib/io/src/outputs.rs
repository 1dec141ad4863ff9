//! A run's outputs as one transaction: declared and checked before anything is computed, written
//! under temporary names beside their targets, and moved into place together at the end.
//!
//! The rules every tool follows through [`Outputs`]:
//! - an output may not be, contain or lie inside one of the run's inputs, nor be or contain a
//!   protected folder (the campaign folder);
//! - an existing output file or folder is replaced only if this tool wrote it (a marker beside the
//!   file, `.NAME.nlos`, or inside the folder, `.nlos-output`); anything else needs a free path;
//! - nothing is moved into place until [`Outputs::commit`]; dropped without commit (an error, a
//!   panic), every staged file and folder is removed.

use crate::{IoError, Result};
use std::fs;
use std::path::{Component, Path, PathBuf};

/// The marker file inside an output folder, naming the tool that wrote it.
pub const DIR_MARKER: &str = ".nlos-output";

/// What a staged output is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    File,
    Dir,
}

/// One output: where it is being assembled and where it goes.
#[derive(Debug)]
struct Staged {
    tmp: PathBuf,
    target: PathBuf,
    kind: Kind,
}

/// A folder output being assembled aside (see [`Outputs::dir`]).
#[derive(Debug, Clone)]
pub struct OutputDir {
    target: PathBuf,
    tmp: PathBuf,
}

impl OutputDir {
    /// Path of a file inside the folder being assembled (sub-folders are created).
    pub fn path(&self, rel: &str) -> Result<PathBuf> {
        let p = self.tmp.join(rel);
        if let Some(d) = p.parent() {
            fs::create_dir_all(d).map_err(|e| IoError::os(d, e))?;
        }
        Ok(p)
    }

    /// The final location of a file inside the folder (for messages and provenance).
    pub fn final_path(&self, rel: &str) -> PathBuf {
        self.target.join(rel)
    }

    /// The folder's final location.
    pub fn target(&self) -> &Path {
        &self.target
    }
}

/// The outputs of one run of `tool` (see the module doc).
#[derive(Debug)]
pub struct Outputs {
    tool: String,
    inputs: Vec<PathBuf>,
    protected: Vec<PathBuf>,
    staged: Vec<Staged>,
    committed: bool,
}

/// `p` as an absolute path with `.` and `..` resolved and symbolic links of its existing part
/// followed, so that two spellings of one place compare equal.
pub fn resolve(p: &Path) -> Result<PathBuf> {
    let abs = std::path::absolute(p).map_err(|e| IoError::os(p, e))?;
    let mut lexical = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::ParentDir => {
                lexical.pop();
            }
            Component::CurDir => {}
            other => lexical.push(other),
        }
    }
    let mut existing = lexical.clone();
    let mut rest = Vec::new();
    while !existing.exists() {
        match existing.file_name() {
            Some(n) => rest.push(n.to_os_string()),
            None => break,
        }
        existing.pop();
    }
    let mut out = fs::canonicalize(&existing).unwrap_or(existing);
    for n in rest.iter().rev() {
        out.push(n);
    }
    Ok(out)
}

fn sibling(target: &Path, tag: &str, kind: Kind) -> PathBuf {
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    // beside the target, or in its nearest folder that exists (made only when the run commits)
    let mut parent = target.parent().unwrap_or(Path::new("."));
    while !parent.is_dir() {
        match parent.parent() {
            Some(p) => parent = p,
            None => break,
        }
    }
    // a file keeps its extension, so that writers that choose the format by it still can
    let ext = match (kind, target.extension()) {
        (Kind::File, Some(e)) => format!(".{}", e.to_string_lossy()),
        _ => String::new(),
    };
    parent.join(format!(".{name}.{tag}-{}{ext}", std::process::id()))
}

/// The marker beside an output file.
fn file_marker(target: &Path) -> PathBuf {
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    target.with_file_name(format!(".{name}.nlos"))
}

/// The files below `dir` that no marker vouches for: not listed in `dir`'s own marker, without a
/// marker beside them, outside every sub-folder with a marker of its own, and not markers
/// themselves. Replacing `dir` would delete them.
fn foreign_files(dir: &Path) -> Vec<PathBuf> {
    let listed: Vec<String> = fs::read_to_string(dir.join(DIR_MARKER))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| l.strip_prefix("file = "))
        .map(|v| v.trim().trim_matches('"').to_string())
        .collect();
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if p.is_dir() {
                if !p.join(DIR_MARKER).exists() {
                    stack.push(p);
                }
                continue;
            }
            let rel = p
                .strip_prefix(dir)
                .unwrap_or(&p)
                .to_string_lossy()
                .into_owned();
            let marker = name == DIR_MARKER || name.ends_with(".nlos");
            if !(marker || listed.contains(&rel) || file_marker(&p).exists()) {
                out.push(p.strip_prefix(dir).unwrap_or(&p).to_path_buf());
            }
        }
    }
    out.sort();
    out
}

/// A folder's marker: the tool and every file it holds (relative paths).
fn dir_marker_text(tool: &str, dir: &Path) -> String {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if let Ok(rel) = p.strip_prefix(dir) {
                files.push(rel.to_string_lossy().into_owned());
            }
        }
    }
    files.sort();
    let mut text = marker_text(tool, None);
    for f in files {
        text.push_str(&format!("file = \"{f}\"\n"));
    }
    text
}

/// Mark `dir` as a folder `tool` keeps for itself beside its staged outputs (fuse's kept start
/// searches): the other tools then count it as written by a tool, not as a user's, and replace
/// it with the folder that holds it.
pub fn mark_kept_folder(dir: &Path, tool: &str) -> Result<()> {
    let marker = dir.join(DIR_MARKER);
    if marker_tool(&marker).is_some_and(|(t, _)| t == tool) {
        return Ok(());
    }
    fs::write(&marker, marker_text(tool, None)).map_err(|e| IoError::os(&marker, e))
}

fn marker_text(tool: &str, bytes: Option<u64>) -> String {
    match bytes {
        Some(b) => format!("tool = \"{tool}\"\nbytes = {b}\n"),
        None => format!("tool = \"{tool}\"\n"),
    }
}

/// The tool named by a marker file, if it is one.
fn marker_tool(marker: &Path) -> Option<(String, Option<u64>)> {
    let text = fs::read_to_string(marker).ok()?;
    let mut tool = None;
    let mut bytes = None;
    for line in text.lines() {
        if let Some(v) = line.strip_prefix("tool = ") {
            tool = Some(v.trim().trim_matches('"').to_string());
        } else if let Some(v) = line.strip_prefix("bytes = ") {
            bytes = v.trim().parse().ok();
        }
    }
    tool.map(|t| (t, bytes))
}

impl Outputs {
    /// The outputs of a run of `tool`.
    pub fn new(tool: &str) -> Self {
        Self {
            tool: tool.to_string(),
            inputs: Vec::new(),
            protected: Vec::new(),
            staged: Vec::new(),
            committed: false,
        }
    }

    /// Declare an input (a file or a folder read as a whole); declare every input before the
    /// outputs.
    pub fn input(&mut self, p: &Path) -> Result<&mut Self> {
        self.inputs.push(resolve(p)?);
        Ok(self)
    }

    /// Declare a folder no output may be or contain (the campaign folder); outputs may lie inside.
    pub fn protect(&mut self, dir: &Path) -> Result<&mut Self> {
        self.protected.push(resolve(dir)?);
        Ok(self)
    }

    /// Check `target` against the inputs, the protected folders and the other outputs.
    fn check(&self, target: &Path, shown: &Path, kind: Kind) -> Result<()> {
        let refuse = |why: String| Err(IoError::content(shown, why));
        for d in &self.protected {
            if d.starts_with(target) {
                return refuse(
                    "is or contains the campaign folder; choose another output path".into(),
                );
            }
        }
        for i in &self.inputs {
            if target == i {
                return refuse("is an input of this run; choose another output path".into());
            }
            if i.starts_with(target) {
                return refuse(format!(
                    "contains an input of this run ({}); choose another output path",
                    i.display()
                ));
            }
            if i.is_dir() && target.starts_with(i) {
                return refuse(format!(
                    "lies inside an input folder of this run ({}); choose another output path",
                    i.display()
                ));
            }
        }
        for s in &self.staged {
            if s.target == target || s.target.starts_with(target) || target.starts_with(&s.target) {
                return refuse("is given twice as an output of this run".into());
            }
        }
        self.check_owner(target, shown, kind)
    }

    /// An existing target is replaced only if this tool wrote it.
    fn check_owner(&self, target: &Path, shown: &Path, kind: Kind) -> Result<()> {
        let meta = match fs::symlink_metadata(target) {
            Ok(m) => m,
            Err(_) => return Ok(()),
        };
        let free = "; remove it or choose a free path";
        match kind {
            Kind::Dir => {
                if !meta.is_dir() {
                    return Err(IoError::content(
                        shown,
                        format!("exists and is not a folder{free}"),
                    ));
                }
                let empty = fs::read_dir(target)
                    .map(|mut d| d.next().is_none())
                    .unwrap_or(false);
                match marker_tool(&target.join(DIR_MARKER)) {
                    _ if empty => Ok(()),
                    Some((t, _)) if t == self.tool => match foreign_files(target).as_slice() {
                        [] => Ok(()),
                        f => Err(IoError::content(
                            shown,
                            format!(
                                "holds files {} did not write ({}{}){free}",
                                self.tool,
                                f[0].display(),
                                if f.len() > 1 {
                                    format!(" and {} more", f.len() - 1)
                                } else {
                                    String::new()
                                }
                            ),
                        )),
                    },
                    Some((t, _)) => Err(IoError::content(
                        shown,
                        format!("is an output of {t}, not of {}{free}", self.tool),
                    )),
                    None => Err(IoError::content(
                        shown,
                        format!("exists and was not written by {}{free}", self.tool),
                    )),
                }
            }
            Kind::File => {
                if !meta.is_file() {
                    return Err(IoError::content(
                        shown,
                        format!("exists and is not a file{free}"),
                    ));
                }
                let in_folder_of = target
                    .parent()
                    .and_then(|d| marker_tool(&d.join(DIR_MARKER)))
                    .map(|m| m.0);
                match marker_tool(&file_marker(target)) {
                    Some((t, bytes)) if t == self.tool && bytes.is_none_or(|b| b == meta.len()) => {
                        Ok(())
                    }
                    Some((t, _)) if t != self.tool => Err(IoError::content(
                        shown,
                        format!("is an output of {t}, not of {}{free}", self.tool),
                    )),
                    None if in_folder_of.is_some() => Err(IoError::content(
                        shown,
                        format!(
                            "lies in an output folder of {}; {} does not replace its files{free}",
                            in_folder_of.unwrap_or_default(),
                            self.tool
                        ),
                    )),
                    _ => Err(IoError::content(
                        shown,
                        format!("exists and was not written by {}{free}", self.tool),
                    )),
                }
            }
        }
    }

    /// Declare an output file; returns the temporary path to write it to (same extension).
    pub fn file(&mut self, target: &Path) -> Result<PathBuf> {
        let resolved = resolve(target)?;
        self.check(&resolved, target, Kind::File)?;
        if let Some(parent) = resolved.parent() {
            if parent.exists() && !parent.is_dir() {
                return Err(IoError::content(target, "its folder is a file"));
            }
        }
        let tmp = sibling(&resolved, "tmp", Kind::File);
        self.staged.push(Staged {
            tmp: tmp.clone(),
            target: resolved,
            kind: Kind::File,
        });
        Ok(tmp)
    }

    /// Declare an output folder, assembled aside (its marker is written into it at commit).
    pub fn dir(&mut self, target: &Path) -> Result<OutputDir> {
        let resolved = resolve(target)?;
        self.check(&resolved, target, Kind::Dir)?;
        let tmp = sibling(&resolved, "partial", Kind::Dir);
        let parent = resolved.parent().unwrap_or(Path::new("."));
        if parent.exists() && !parent.is_dir() {
            return Err(IoError::content(target, "its folder is a file"));
        }
        // the folder is made when its first file is (nothing is touched before the run computes)
        self.staged.push(Staged {
            tmp: tmp.clone(),
            target: resolved.clone(),
            kind: Kind::Dir,
        });
        Ok(OutputDir {
            target: resolved,
            tmp,
        })
    }

    /// Give up a declared output that the run turned out not to have (its temporary file, if
    /// written, is removed).
    pub fn discard(&mut self, tmp: &Path) {
        if let Some(k) = self.staged.iter().position(|s| s.tmp == tmp) {
            let s = self.staged.remove(k);
            let _ = match s.kind {
                Kind::File => fs::remove_file(&s.tmp),
                Kind::Dir => fs::remove_dir_all(&s.tmp),
            };
        }
    }

    /// Take over the staged outputs of another run part (one campaign of several), to be moved
    /// into place with this one's.
    pub fn merge(&mut self, mut other: Outputs) {
        self.staged.append(&mut other.staged);
    }

    /// Move every output into place. A target that exists is first set aside and removed only
    /// after every output has moved; if any move fails, the earlier ones are undone.
    pub fn commit(mut self) -> Result<()> {
        for s in &self.staged {
            if s.kind == Kind::File && !s.tmp.exists() {
                return Err(IoError::content(&s.target, "was declared but not written"));
            }
            if s.kind == Kind::Dir {
                fs::create_dir_all(&s.tmp).map_err(|e| IoError::os(&s.tmp, e))?;
                let text = dir_marker_text(&self.tool, &s.tmp);
                fs::write(s.tmp.join(DIR_MARKER), text).map_err(|e| IoError::os(&s.tmp, e))?;
            }
            if let Some(parent) = s.target.parent() {
                fs::create_dir_all(parent).map_err(|e| IoError::os(parent, e))?;
            }
        }
        let mut moved: Vec<(usize, Option<PathBuf>)> = Vec::new();
        let mut failure = None;
        for (k, s) in self.staged.iter().enumerate() {
            let old = sibling(&s.target, "old", s.kind);
            let had_old = s.target.exists();
            if had_old {
                if let Err(e) = fs::rename(&s.target, &old) {
                    failure = Some(IoError::os(&s.target, e));
                    break;
                }
            }
            if let Err(e) = fs::rename(&s.tmp, &s.target) {
                if had_old {
                    let _ = fs::rename(&old, &s.target);
                }
                failure = Some(IoError::os(&s.target, e));
                break;
            }
            moved.push((k, had_old.then_some(old)));
        }
        if let Some(e) = failure {
            for (k, old) in moved.iter().rev() {
                let s = &self.staged[*k];
                let _ = fs::rename(&s.target, &s.tmp);
                if let Some(old) = old {
                    let _ = fs::rename(old, &s.target);
                }
            }
            return Err(e);
        }
        self.committed = true;
        for (k, old) in &moved {
            let s = &self.staged[*k];
            if let Some(old) = old {
                let _ = match s.kind {
                    Kind::File => fs::remove_file(old),
                    Kind::Dir => fs::remove_dir_all(old),
                };
            }
            if s.kind == Kind::File {
                let bytes = fs::metadata(&s.target).map(|m| m.len()).ok();
                let m = file_marker(&s.target);
                fs::write(&m, marker_text(&self.tool, bytes)).map_err(|e| IoError::os(&m, e))?;
            }
        }
        Ok(())
    }
}

impl Drop for Outputs {
    fn drop(&mut self) {
        if self.committed {
            return;
        }
        for s in &self.staged {
            let _ = match s.kind {
                Kind::File => fs::remove_file(&s.tmp),
                Kind::Dir => fs::remove_dir_all(&s.tmp),
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn listing(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn refuses_inputs_their_folders_and_the_campaign() {
        let d = tempfile::tempdir().unwrap();
        let camp = d.path().join("c");
        fs::create_dir_all(camp.join("raw")).unwrap();
        fs::write(camp.join("raw/a.csv"), "t\n1\n").unwrap();
        let mut o = Outputs::new("x");
        o.input(&camp.join("raw/a.csv")).unwrap();
        o.input(&camp.join("raw")).unwrap();
        o.protect(&camp).unwrap();
        assert!(o.file(&camp.join("raw/a.csv")).is_err());
        assert!(o.file(&camp.join("raw/../raw/./a.csv")).is_err());
        assert!(o.dir(&camp).is_err());
        assert!(o.dir(&camp.join("raw")).is_err());
        assert!(o.file(&camp.join("raw/new.csv")).is_err());
        assert!(o.dir(d.path()).is_err());
        let e = o.dir(&camp.join("..")).unwrap_err().to_string();
        assert!(e.contains("contains"), "{e}");
        assert!(o.file(&camp.join("out.csv")).is_ok());
        assert!(o.file(&camp.join("out.csv")).is_err(), "twice");
    }

    #[test]
    fn replaces_only_its_own_outputs() {
        let d = tempfile::tempdir().unwrap();
        let f = d.path().join("r.csv");
        fs::write(&f, "mine").unwrap();
        let mut o = Outputs::new("x");
        let e = o.file(&f).unwrap_err().to_string();
        assert!(e.contains("not written by x"), "{e}");
        fs::remove_file(&f).unwrap();
        let tmp = o.file(&f).unwrap();
        fs::write(&tmp, "one").unwrap();
        o.commit().unwrap();
        assert_eq!(fs::read_to_string(&f).unwrap(), "one");
        let mut o = Outputs::new("x");
        let tmp = o.file(&f).unwrap();
        fs::write(&tmp, "two").unwrap();
        o.commit().unwrap();
        assert_eq!(fs::read_to_string(&f).unwrap(), "two");
        // replaced by the user since: no longer ours
        fs::write(&f, "the user's").unwrap();
        assert!(Outputs::new("x").file(&f).is_err());
        // another tool's
        fs::write(&f, "two").unwrap();
        assert!(Outputs::new("y")
            .file(&f)
            .unwrap_err()
            .to_string()
            .contains("output of x"));
    }

    #[test]
    fn a_folder_holding_someone_elses_file_is_not_replaced() {
        let d = tempfile::tempdir().unwrap();
        let target = d.path().join("eval");
        let mut o = Outputs::new("x");
        let dir = o.dir(&target).unwrap();
        fs::write(dir.path("s.csv").unwrap(), "s").unwrap();
        fs::write(dir.path("sub/p.png").unwrap(), "p").unwrap();
        o.commit().unwrap();
        // the tool's own files, and another tool's marked product inside: replaceable
        let inner = target.join("synced");
        fs::create_dir_all(&inner).unwrap();
        fs::write(inner.join(DIR_MARKER), "tool = \"y\"\n").unwrap();
        fs::write(inner.join("u.csv"), "u").unwrap();
        assert!(Outputs::new("x").dir(&target).is_ok());
        // a file the user put there: refused, and named
        fs::write(target.join("sub/notes.txt"), "mine").unwrap();
        let e = Outputs::new("x").dir(&target).unwrap_err().to_string();
        assert!(
            e.contains("holds files x did not write (sub/notes.txt)"),
            "{e}"
        );
    }

    #[test]
    fn folders_that_do_not_exist_are_made_only_at_commit() {
        let d = tempfile::tempdir().unwrap();
        let target = d.path().join("new/sub/a.csv");
        {
            let mut o = Outputs::new("x");
            let tmp = o.file(&target).unwrap();
            assert_eq!(tmp.parent().unwrap(), d.path());
            fs::write(&tmp, "a").unwrap();
        }
        assert!(listing(d.path()).is_empty());
        let mut o = Outputs::new("x");
        fs::write(o.file(&target).unwrap(), "a").unwrap();
        o.commit().unwrap();
        assert_eq!(fs::read_to_string(&target).unwrap(), "a");
        assert_eq!(listing(d.path()), ["new"]);
    }

    #[test]
    fn nothing_moves_until_commit_and_nothing_stays_on_failure() {
        let d = tempfile::tempdir().unwrap();
        {
            let mut o = Outputs::new("x");
            let a = o.file(&d.path().join("a.parquet")).unwrap();
            assert!(a.to_string_lossy().ends_with(".parquet"));
            fs::write(&a, "a").unwrap();
            let dir = o.dir(&d.path().join("eval")).unwrap();
            fs::write(dir.path("s.csv").unwrap(), "s").unwrap();
            // dropped: an error after staging
        }
        assert!(listing(d.path()).is_empty(), "{:?}", listing(d.path()));
        let mut o = Outputs::new("x");
        let a = o.file(&d.path().join("a.csv")).unwrap();
        fs::write(&a, "a").unwrap();
        let _never = o.file(&d.path().join("b.csv")).unwrap();
        assert!(o.commit().is_err());
        assert!(listing(d.path()).is_empty(), "{:?}", listing(d.path()));
        let mut o = Outputs::new("x");
        let dir = o.dir(&d.path().join("eval")).unwrap();
        fs::write(dir.path("s.csv").unwrap(), "s").unwrap();
        o.commit().unwrap();
        assert_eq!(listing(&d.path().join("eval")), [DIR_MARKER, "s.csv"]);
        let mut o = Outputs::new("x");
        let dir = o.dir(&d.path().join("eval")).unwrap();
        fs::write(dir.path("t.csv").unwrap(), "t").unwrap();
        o.commit().unwrap();
        assert_eq!(listing(&d.path().join("eval")), [DIR_MARKER, "t.csv"]);
        assert_eq!(listing(d.path()), ["eval"]);
    }
}
