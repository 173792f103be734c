//! The layout of the library crates: no import cycles among the files of a crate, and no source
//! file (libraries, tests, examples, xtask) over about 600 lines (620) unless its first lines say
//! why ("Longer than 600 lines: ...").
//!
//! A file imports another when it names a path into it: `use crate::a::b::..`, `crate::a::b::..`
//! in code, `super::..`, or a `use` of one of its own child modules. Paths resolve to the longest
//! prefix that is a module file. Comments are ignored.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const CRATES: [&str; 4] = ["dem-runtime", "dem-codegen", "dem-dsl", "dem-macros"];
const MAX_LINES: usize = 620;

/// Every `.rs` file under `dir`, with its module path (`cl::device`, `search` for
/// `search/mod.rs`, `` for `lib.rs`).
fn modules(src: &Path) -> BTreeMap<Vec<String>, PathBuf> {
    let mut out = BTreeMap::new();
    let mut stack = vec![src.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let rel = path.strip_prefix(src).unwrap();
                let mut segments: Vec<String> = rel
                    .iter()
                    .map(|s| s.to_string_lossy().trim_end_matches(".rs").to_string())
                    .collect();
                if matches!(segments.last().map(String::as_str), Some("mod" | "lib")) {
                    segments.pop();
                }
                out.insert(segments, path);
            }
        }
    }
    out
}

/// The code of a file without `//` comments (and so without doc comments).
fn code(text: &str) -> String {
    text.lines()
        .map(|l| match l.find("//") {
            Some(i) if !l[..i].contains('"') => &l[..i],
            _ => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The paths of a `use` tree, `a::{b, c::d}` → `a::b`, `a::c::d`.
fn expand_use(tree: &str) -> Vec<String> {
    let tree = tree.trim();
    let Some(open) = tree.find('{') else {
        return vec![tree.to_string()];
    };
    let prefix = &tree[..open];
    let close = tree.rfind('}').filter(|&c| c > open).unwrap_or(tree.len());
    let inner = &tree[open + 1..close];
    let mut parts = Vec::new();
    let (mut depth, mut start) = (0, 0);
    for (i, c) in inner.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&inner[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&inner[start..]);
    parts
        .into_iter()
        .filter(|p| !p.trim().is_empty())
        .flat_map(|p| expand_use(&format!("{prefix}{}", p.trim())))
        .collect()
}

/// Absolute module paths (segments after `crate`) that a file at `module` names.
fn referenced(module: &[String], code: &str, children: &BTreeSet<String>) -> Vec<Vec<String>> {
    let mut paths = Vec::new();
    for statement in code.split(';') {
        let s = statement.trim();
        let s = s
            .strip_prefix("pub(crate) ")
            .or_else(|| s.strip_prefix("pub "))
            .unwrap_or(s);
        if let Some(tree) = s.strip_prefix("use ") {
            for p in expand_use(tree) {
                let segs: Vec<String> = p.split("::").map(|x| x.trim().to_string()).collect();
                match segs.first().map(String::as_str) {
                    Some("crate") => paths.push(segs[1..].to_vec()),
                    Some("super") => {
                        let mut base = module[..module.len().saturating_sub(1)].to_vec();
                        base.extend(segs[1..].iter().cloned());
                        paths.push(base);
                    }
                    Some(first) if children.contains(first) => {
                        let mut base = module.to_vec();
                        base.extend(segs.iter().cloned());
                        paths.push(base);
                    }
                    _ => {}
                }
            }
        }
    }
    // Inline paths in code.
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        let tail = &rest[i + 7..];
        let end = tail
            .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
            .unwrap_or(tail.len());
        paths.push(tail[..end].split("::").map(str::to_string).collect());
        rest = &tail[end..];
    }
    paths
}

#[test]
fn library_files_import_without_cycles() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut failures = Vec::new();
    for krate in CRATES {
        let mods = modules(&root.join(krate).join("src"));
        let mut edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
        for (module, path) in &mods {
            let text = code(&std::fs::read_to_string(path).unwrap());
            let children: BTreeSet<String> = mods
                .keys()
                .filter(|m| m.len() == module.len() + 1 && m.starts_with(module))
                .map(|m| m[module.len()].clone())
                .collect();
            for p in referenced(module, &text, &children) {
                // The longest prefix that is a module file.
                let target = (0..=p.len())
                    .rev()
                    .map(|k| p[..k].to_vec())
                    .find(|prefix| mods.contains_key(prefix));
                if let Some(t) = target
                    && &t != module
                    && !t.is_empty()
                {
                    edges.entry(module.clone()).or_default().insert(t);
                }
            }
        }
        // Depth-first search for a cycle.
        fn visit(
            m: &Vec<String>,
            edges: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
            state: &mut BTreeMap<Vec<String>, u8>,
            stack: &mut Vec<Vec<String>>,
        ) -> Option<Vec<Vec<String>>> {
            match state.get(m) {
                Some(2) => return None,
                Some(1) => {
                    let start = stack.iter().position(|s| s == m).unwrap_or(0);
                    let mut cycle = stack[start..].to_vec();
                    cycle.push(m.clone());
                    return Some(cycle);
                }
                _ => {}
            }
            state.insert(m.clone(), 1);
            stack.push(m.clone());
            for n in edges.get(m).into_iter().flatten() {
                if let Some(c) = visit(n, edges, state, stack) {
                    return Some(c);
                }
            }
            stack.pop();
            state.insert(m.clone(), 2);
            None
        }
        let mut state = BTreeMap::new();
        for m in mods.keys() {
            if let Some(cycle) = visit(m, &edges, &mut state, &mut Vec::new()) {
                let names: Vec<String> = cycle.iter().map(|c| c.join("::")).collect();
                failures.push(format!("{krate}: {}", names.join(" -> ")));
                break;
            }
        }
    }
    assert!(failures.is_empty(), "import cycles: {failures:#?}");
}

#[test]
fn long_files_say_why() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut long = Vec::new();
    let others =
        ["src", "tests", "examples", "xtask/src", "dem-macros/tests"].map(|d| root.join(d));
    for dir in CRATES
        .iter()
        .map(|c| root.join(c).join("src"))
        .chain(others)
    {
        for path in modules(&dir).into_values() {
            let text = std::fs::read_to_string(&path).unwrap();
            let lines = text.lines().count();
            let says_why = text
                .lines()
                .take(25)
                .any(|l| l.contains("Longer than 600 lines:"));
            if lines > MAX_LINES && !says_why {
                long.push(format!("{} ({lines} lines)", path.display()));
            }
        }
    }
    assert!(
        long.is_empty(),
        "files over {MAX_LINES} lines without a reason: {long:#?}"
    );
}

#[test]
fn the_use_parser_expands_groups() {
    assert_eq!(
        expand_use("crate::a::{b, c::{d, e}}"),
        ["crate::a::b", "crate::a::c::d", "crate::a::c::e"]
    );
    let children = BTreeSet::from(["igm".to_string()]);
    let refs = referenced(
        &["search".to_string()],
        "use igm::Igm; use super::cl::x; fn f() { crate::model::scene::Scene::default(); }",
        &children,
    );
    assert!(refs.contains(&vec!["search".into(), "igm".into(), "Igm".into()]));
    assert!(refs.contains(&vec!["cl".into(), "x".into()]));
    assert!(refs.contains(&vec![
        "model".into(),
        "scene".into(),
        "Scene".into(),
        "default".into()
    ]));
}
