//! The house keeps its shape: in no crate does a module import from one that imports it
//! back (the `crate::` and `super::` references of each file, doc links included, outside
//! its unit tests), no source file grows past 750 lines before its unit tests, and the
//! launcher crate depends on no plotting, MCAP or WebSocket library.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const CRATES: [&str; 7] =
    ["src", "launcher/src", "common/src", "plant/src", "estimator/src", "controller/src", "bridge/src"];

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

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

/// A file's text before its unit tests.
fn before_tests(text: &str) -> &str {
    text.find("\n#[cfg(test)]\nmod tests").map_or(text, |i| &text[..i])
}

/// The module path of a file under its crate's `src` (`a/b.rs` and `a/b/mod.rs`: `[a, b]`).
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().to_string()).collect();
    if matches!(parts.last().map(String::as_str), Some("mod" | "lib" | "main")) {
        parts.pop();
    }
    parts
}

/// The file of the longest prefix of `path` that is a module of the crate.
fn file_of(src: &Path, path: &[String]) -> Option<PathBuf> {
    (1..=path.len()).rev().find_map(|n| {
        let p = path[..n].iter().fold(src.to_path_buf(), |p, s| p.join(s));
        [p.with_extension("rs"), p.join("mod.rs")].into_iter().find(|c| c.is_file())
    })
}

/// The paths after `prefix::` in `text` (`crate::a::b`, and each head of `super::{a, b}`).
fn references(text: &str, prefix: &str) -> Vec<Vec<String>> {
    let word = |c: char| c.is_ascii_alphanumeric() || c == '_';
    let mut found = Vec::new();
    for (i, _) in text.match_indices(prefix) {
        if text[..i].chars().next_back().is_some_and(word) {
            continue;
        }
        let rest = &text[i + prefix.len()..];
        if let Some(group) = rest.strip_prefix('{') {
            for item in group.split('}').next().unwrap_or("").split(',') {
                let head = item.trim().split("::").next().unwrap_or("").to_string();
                if !head.is_empty() && head != "*" && head != "self" {
                    found.push(vec![head]);
                }
            }
            continue;
        }
        let end = rest.find(|c: char| !(word(c) || c == ':')).unwrap_or(rest.len());
        let path: Vec<String> = rest[..end]
            .split("::")
            .take_while(|s| s.starts_with(|c: char| c.is_ascii_lowercase()))
            .map(str::to_string)
            .collect();
        if !path.is_empty() {
            found.push(path);
        }
    }
    found
}

/// Each file of the crate at `src`, with the files of the crate it refers to.
fn graph(src: &Path) -> BTreeMap<PathBuf, BTreeSet<PathBuf>> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let mut g = BTreeMap::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let text = before_tests(&text);
        let module = module_of(src, f);
        // `super` of `a/b.rs` and of `a/b/mod.rs` alike is `a`.
        let parent = &module[..module.len().saturating_sub(1)];
        let mut to = BTreeSet::new();
        for path in references(text, "crate::") {
            to.extend(file_of(src, &path));
        }
        for path in references(text, "super::") {
            let full: Vec<String> = parent.iter().cloned().chain(path).collect();
            to.extend(file_of(src, &full));
        }
        to.remove(f);
        g.insert(f.clone(), to);
    }
    g
}

/// The circles of a graph (strongly connected parts of more than one file).
fn circles(g: &BTreeMap<PathBuf, BTreeSet<PathBuf>>) -> Vec<Vec<PathBuf>> {
    // Each file's reach, then the files that reach each other.
    let reach = |from: &PathBuf| {
        let (mut seen, mut todo) = (BTreeSet::new(), vec![from.clone()]);
        while let Some(f) = todo.pop() {
            for t in g.get(&f).into_iter().flatten() {
                if seen.insert(t.clone()) {
                    todo.push(t.clone());
                }
            }
        }
        seen
    };
    let reaches: BTreeMap<&PathBuf, BTreeSet<PathBuf>> = g.keys().map(|f| (f, reach(f))).collect();
    let mut out: Vec<Vec<PathBuf>> = Vec::new();
    for (f, r) in &reaches {
        if !r.contains(*f) {
            continue;
        }
        let mut circle: Vec<PathBuf> = r.iter().filter(|t| reaches[t].contains(*f)).cloned().collect();
        circle.sort();
        if !out.contains(&circle) {
            out.push(circle);
        }
    }
    out
}

#[test]
fn no_module_imports_from_one_that_imports_it_back() {
    let mut found = Vec::new();
    for c in CRATES {
        for circle in circles(&graph(&root().join(c))) {
            let names: Vec<String> =
                circle.iter().map(|p| p.strip_prefix(root()).unwrap().display().to_string()).collect();
            found.push(names.join(" ⇄ "));
        }
    }
    assert!(found.is_empty(), "import circles:\n{}", found.join("\n"));
}

#[test]
fn the_circle_finder_finds_a_circle() {
    let dir = std::env::temp_dir().join(format!("house-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("m")).unwrap();
    std::fs::write(dir.join("lib.rs"), "pub mod m;\n").unwrap();
    std::fs::write(dir.join("m/mod.rs"), "pub mod a;\npub mod b;\n").unwrap();
    std::fs::write(dir.join("m/a.rs"), "use super::b::B;\n").unwrap();
    std::fs::write(dir.join("m/b.rs"), "/// Made by [`crate::m::a`].\npub struct B;\n").unwrap();
    let found = circles(&graph(&dir));
    assert_eq!(found, vec![vec![dir.join("m/a.rs"), dir.join("m/b.rs")]]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn no_source_file_is_over_750_lines_before_its_unit_tests() {
    let mut long = Vec::new();
    for c in CRATES {
        let mut files = Vec::new();
        rust_files(&root().join(c), &mut files);
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap();
            let lines = before_tests(&text).lines().count();
            if lines > 750 {
                long.push(format!("{} ({lines})", f.strip_prefix(root()).unwrap().display()));
            }
        }
    }
    assert!(long.is_empty(), "split these by concern: {long:?}");
}

#[test]
fn the_launcher_crate_draws_nothing_and_serves_nothing() {
    let manifest = std::fs::read_to_string(root().join("launcher/Cargo.toml")).unwrap();
    let manifest: toml::Table = toml::from_str(&manifest).unwrap();
    let deps = manifest["dependencies"].as_table().unwrap();
    for banned in ["plotters", "mcap", "tungstenite"] {
        assert!(!deps.contains_key(banned), "the launcher depends on {banned}");
    }
    // Nor through a crate of the workspace that does.
    for dep in deps.keys().filter(|d| d.starts_with("omnifuzz-")) {
        let dir = root().join(dep.trim_start_matches("omnifuzz-")).join("Cargo.toml");
        let m: toml::Table = toml::from_str(&std::fs::read_to_string(&dir).unwrap()).unwrap();
        let theirs = m.get("dependencies").and_then(|d| d.as_table()).cloned().unwrap_or_default();
        for banned in ["plotters", "mcap", "tungstenite"] {
            assert!(!theirs.contains_key(banned), "{dep} depends on {banned}");
        }
    }
}
