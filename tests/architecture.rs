//! The code stays the shape ARCHITECTURE.md promises: binaries that only parse, call and write
//! (at most about 200 lines), no function in lib/ or tools/ longer than about 120 lines, and no
//! `too_many_arguments` allowance (a function that needs many inputs takes a struct).

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// (name, first line, length in lines) of every `fn` with a body, in rustfmt's layout: from the
/// `fn` line to the closing brace at the same indentation.
fn functions(src: &str) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = src.lines().collect();
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        let indent = &l[..l.len() - t.len()];
        let t = t
            .strip_prefix("pub(super) ")
            .or(t.strip_prefix("pub(crate) "))
            .or(t.strip_prefix("pub "))
            .unwrap_or(t);
        let Some(rest) = t.strip_prefix("fn ") else {
            continue;
        };
        let name: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let Some(open) = (i..lines.len())
            .find(|&j| lines[j].trim_end().ends_with('{') || lines[j].trim_end().ends_with(';'))
        else {
            continue;
        };
        if lines[open].trim_end().ends_with(';') {
            continue; // a declaration in a trait
        }
        let close = format!("{indent}}}");
        if let Some(end) = (open + 1..lines.len()).find(|&j| lines[j] == close) {
            out.push((name, i + 1, end - i + 1));
        }
    }
    out
}

#[test]
fn the_function_scanner_measures_what_it_should() {
    let src = "fn a() {\n    x();\n}\n\npub fn b(\n    y: u8,\n) -> u8 {\n    y\n}\n";
    assert_eq!(
        functions(src),
        vec![("a".to_string(), 1, 3), ("b".to_string(), 5, 5)]
    );
}

#[test]
fn binaries_are_thin_and_functions_short() {
    let root = root();
    let mut long = Vec::new();
    for bin in std::fs::read_dir(root.join("tools/src/bin"))
        .unwrap()
        .flatten()
    {
        let n = std::fs::read_to_string(bin.path()).unwrap().lines().count();
        if n > 200 {
            long.push(format!("{}: {n} lines", bin.path().display()));
        }
    }
    let mut files = Vec::new();
    for d in ["lib", "tools/src"] {
        rust_files(&root.join(d), &mut files);
    }
    assert!(files.len() > 50, "found only {} sources", files.len());
    for f in &files {
        let src = std::fs::read_to_string(f).unwrap();
        for (name, line, n) in functions(&src) {
            if n > 120 {
                long.push(format!("{}:{line}: fn {name} has {n} lines", f.display()));
            }
        }
        assert!(
            !src.contains("too_many_arguments"),
            "{}: a too_many_arguments allowance",
            f.display()
        );
    }
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).unwrap();
    assert!(
        !manifest.contains("too_many_arguments"),
        "Cargo.toml allows too_many_arguments"
    );
    assert!(long.is_empty(), "too long:\n{}", long.join("\n"));
}
