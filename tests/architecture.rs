//! The layering docs/architecture.md states, checked on the source: no import cycle between the
//! top-level modules (every `crate::MODULE` path outside comments and test code), nothing under
//! `src/measure/` from `identify`, nothing outside `src/cli/` and `src/main.rs` from `cli` or clap.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Every `.rs` file under `dir`.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The lines of a source file that are code, not comments and not test code (a `tests.rs` file,
/// a file under a `tests` folder, or anything after `#[cfg(test)]`).
fn code_lines(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap();
    let is_test = rel.iter().any(|c| c == "tests" || c == "tests.rs");
    if is_test {
        return Vec::new();
    }
    let text = std::fs::read_to_string(file).unwrap();
    let mut out = Vec::new();
    for line in text.lines() {
        let t = line.trim_start();
        if t.starts_with("#[cfg(test)]") {
            break;
        }
        if !t.starts_with("//") {
            out.push(line.to_string());
        }
    }
    out
}

/// The top-level module of a file: `src/NAME.rs` or `src/NAME/...`.
fn top(src: &Path, file: &Path) -> String {
    let first = file.strip_prefix(src).unwrap().iter().next().unwrap();
    first.to_str().unwrap().trim_end_matches(".rs").to_string()
}

/// The modules a line names as `crate::NAME`.
fn named(line: &str) -> Vec<String> {
    line.match_indices("crate::")
        .filter(|(i, _)| {
            // Not the tail of a longer path such as `kincal::crate_name`.
            *i == 0 || !line.as_bytes()[i - 1].is_ascii_alphanumeric()
        })
        .map(|(i, m)| {
            line[i + m.len()..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect()
        })
        .filter(|n: &String| !n.is_empty())
        .collect()
}

fn files() -> (PathBuf, Vec<PathBuf>) {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut all = Vec::new();
    sources(&src, &mut all);
    all.sort();
    (src, all)
}

#[test]
fn top_level_modules_import_each_other_without_a_cycle() {
    let (src, all) = files();
    let modules: BTreeSet<String> = all.iter().map(|f| top(&src, f)).collect();
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in &all {
        let from = top(&src, f);
        if from == "lib" || from == "main" {
            continue;
        }
        for line in code_lines(&src, f) {
            for to in named(&line) {
                if to != from && modules.contains(&to) {
                    edges.entry(from.clone()).or_default().insert(to);
                }
            }
        }
    }
    assert!(
        edges.get("identify").is_some_and(|e| e.contains("solve")),
        "the scan finds no imports at all: {edges:?}"
    );
    // Depth-first search; a module met again while still on the path closes a cycle.
    fn visit(
        m: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) {
        if done.contains(m) {
            return;
        }
        if let Some(at) = path.iter().position(|p| p == m) {
            panic!("import cycle: {} -> {m}", path[at..].join(" -> "));
        }
        path.push(m.to_string());
        for n in edges.get(m).into_iter().flatten() {
            visit(n, edges, path, done);
        }
        path.pop();
        done.insert(m.to_string());
    }
    let mut done = BTreeSet::new();
    for m in &modules {
        visit(m, &edges, &mut Vec::new(), &mut done);
    }
}

#[test]
fn measure_uses_no_identify_and_only_the_command_line_uses_cli_and_clap() {
    let (src, all) = files();
    let mut wrong = Vec::new();
    for f in &all {
        let rel = f.strip_prefix(&src).unwrap().to_str().unwrap().to_string();
        let text = std::fs::read_to_string(f).unwrap();
        let cli = rel.starts_with("cli") || rel == "main.rs";
        for (n, line) in text.lines().enumerate() {
            let t = line.trim_start();
            if t.starts_with("//") {
                continue;
            }
            if rel.starts_with("measure") && t.contains("use crate::identify") {
                wrong.push(format!("{rel}:{}: {t}", n + 1));
            }
            if !cli && (t.contains("crate::cli") || t.contains("clap::") || t.contains("use clap"))
            {
                wrong.push(format!("{rel}:{}: {t}", n + 1));
            }
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}
