//! The code's shape: the render crate's modules import one another downwards only (their
//! `crate::` paths form no circle, tests aside), and no source file of the workspace is
//! over 800 lines — the two rules that keep each room to one job.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// A file's code without its comments and without its test module (`#[cfg(test)]` then
/// `mod … {` to the end of the file, where this project keeps them).
fn code_of(text: &str) -> String {
    let mut code = String::new();
    let mut lines = text.lines().peekable();
    while let Some(l) = lines.next() {
        let t = l.trim_start();
        if t.starts_with("#[cfg(test)]") {
            if let Some(next) = lines.peek() {
                let n = next.trim_start();
                if (n.starts_with("mod ") || n.starts_with("pub(crate) mod ")) && n.ends_with('{') {
                    break;
                }
            }
            continue;
        }
        if !t.starts_with("//") {
            code.push_str(l);
            code.push('\n');
        }
    }
    code
}

/// The render crate's top-level modules and the ones each names in a `crate::` path.
fn module_graph() -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in files {
        let rel = f.strip_prefix(&src).unwrap();
        let top = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy();
        let top = top.trim_end_matches(".rs").to_string();
        if top == "lib" || rel.ends_with("tests.rs") {
            continue;
        }
        let code = code_of(&std::fs::read_to_string(&f).unwrap());
        let deps = graph.entry(top.clone()).or_default();
        for (at, _) in code.match_indices("crate::") {
            let name: String = code[at + 7..]
                .chars()
                .take_while(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '_')
                .collect();
            if !name.is_empty() && name != top {
                deps.insert(name);
            }
        }
    }
    graph
}

#[test]
fn render_modules_import_downwards_only() {
    let graph = module_graph();
    assert!(graph.len() >= 10, "found only {} modules", graph.len());
    // Take modules whose imports are all taken, layer by layer; what is left is in a circle.
    let mut placed: BTreeSet<String> = BTreeSet::new();
    loop {
        let layer: Vec<String> = graph
            .iter()
            .filter(|(m, deps)| {
                !placed.contains(*m)
                    && deps
                        .iter()
                        .all(|d| placed.contains(d) || !graph.contains_key(d))
            })
            .map(|(m, _)| m.clone())
            .collect();
        if layer.is_empty() {
            break;
        }
        placed.extend(layer);
    }
    let circle: Vec<_> = graph
        .iter()
        .filter(|(m, _)| !placed.contains(*m))
        .map(|(m, d)| format!("{m} -> {d:?}"))
        .collect();
    assert!(
        circle.is_empty(),
        "modules in a circle of imports:\n{}",
        circle.join("\n")
    );
}

#[test]
fn no_source_file_is_over_800_lines() {
    let crates = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = Vec::new();
    rust_files(&crates, &mut files);
    rust_files(&crates.join("../tests"), &mut files);
    assert!(files.len() > 50, "found only {} files", files.len());
    let long: Vec<_> = files
        .iter()
        .map(|f| (f, std::fs::read_to_string(f).unwrap().lines().count()))
        .filter(|&(_, n)| n > 800)
        .map(|(f, n)| format!("{}: {n} lines", f.display()))
        .collect();
    assert!(
        long.is_empty(),
        "files over 800 lines:\n{}",
        long.join("\n")
    );
}
