//! The crate's modules depend on each other one way only: every `crate::` path in `src/` (use lines and inline
//! paths, test modules included) is an arrow from its file's module to the module it names, and the arrows must
//! form no cycle. `spatial` (collision, grids) must not reach the graph side at all.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

/// Items of the crate root and the module they come from: `#[macro_export]` macros and `lib.rs` re-exports
/// live in `error`; `test_rng` is an inline module of `lib.rs` that uses nothing.
const ROOT_ITEMS: &[(&str, &str)] =
    &[("invalid", "error"), ("CoreError", "error"), ("Result", "error"), ("test_rng", "test_rng")];

/// Module path (`graph`, `spatial::grid`) of every `.rs` file under `src/` except `lib.rs`.
fn modules(src: &Path) -> BTreeMap<String, PathBuf> {
    fn walk(dir: &Path, prefix: &[String], out: &mut BTreeMap<String, PathBuf>) {
        let mut entries: Vec<_> = fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
        entries.sort();
        for path in entries {
            let stem = path.file_stem().unwrap().to_string_lossy().to_string();
            if path.is_dir() {
                walk(&path, &[prefix, &[stem]].concat(), out);
            } else if path.extension().is_some_and(|e| e == "rs") && !(prefix.is_empty() && stem == "lib") {
                let parts: Vec<String> = if stem == "mod" { prefix.to_vec() } else { [prefix, &[stem]].concat() };
                out.insert(parts.join("::"), path);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(src, &[], &mut out);
    out
}

/// The paths after each `crate::` in `text` (comments skipped), split into identifiers. `super::` is not
/// followed: this crate writes it only inside a file's own nested modules (`mod tests`, `mod x86`), where it
/// names the file itself, and a submodule folder reaches its siblings through `crate::` like everyone else.
fn referenced_paths(text: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    for line in text.lines() {
        let mut rest = line.split("//").next().unwrap_or("");
        while let Some(at) = rest.find("crate::") {
            let before = rest[..at].chars().last();
            rest = &rest[at + "crate::".len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '$') {
                continue; // `$crate::` in a macro, or another crate's path
            }
            let segments: Vec<String> = rest
                .split("::")
                .map(|s| s.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect::<String>())
                .take_while(|s| !s.is_empty())
                .collect();
            out.push(segments);
        }
    }
    out
}

/// The module a referenced path lands in: its longest prefix that is a module, or the home of a root item.
fn resolve(path: &[String], modules: &BTreeMap<String, PathBuf>) -> Option<String> {
    for len in (1..=path.len()).rev() {
        let name = path[..len].join("::");
        if modules.contains_key(&name) {
            return Some(name);
        }
    }
    let first = path.first()?;
    ROOT_ITEMS.iter().find(|(item, _)| item == first).map(|(_, home)| home.to_string())
}

type Graph = BTreeMap<String, BTreeSet<String>>;

fn dependency_graph() -> Graph {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let modules = modules(&src);
    let mut graph = Graph::new();
    for (module, path) in &modules {
        let text = fs::read_to_string(path).unwrap();
        let deps = graph.entry(module.clone()).or_default();
        for referenced in referenced_paths(&text) {
            let target = resolve(&referenced, &modules)
                .unwrap_or_else(|| panic!("{}: `crate::{}` names no module", path.display(), referenced.join("::")));
            // A file naming its own submodule (`spatial` -> `spatial::grid`) or itself is not an arrow.
            if target != *module && !target.starts_with(&format!("{module}::")) {
                deps.insert(target);
            }
        }
    }
    graph
}

/// One cycle of `graph` as a list of modules (first repeated at the end), or None.
fn find_cycle(graph: &Graph) -> Option<Vec<String>> {
    #[derive(Clone, Copy, PartialEq)]
    enum State {
        Open,
        Done,
    }
    fn visit(node: &str, graph: &Graph, state: &mut BTreeMap<String, State>, stack: &mut Vec<String>) -> Option<Vec<String>> {
        match state.get(node) {
            Some(State::Done) => return None,
            Some(State::Open) => {
                let from = stack.iter().position(|m| m == node).unwrap();
                return Some([&stack[from..], &[node.to_string()]].concat());
            }
            None => {}
        }
        state.insert(node.to_string(), State::Open);
        stack.push(node.to_string());
        for next in graph.get(node).into_iter().flatten() {
            if let Some(cycle) = visit(next, graph, state, stack) {
                return Some(cycle);
            }
        }
        stack.pop();
        state.insert(node.to_string(), State::Done);
        None
    }
    let mut state = BTreeMap::new();
    graph.keys().find_map(|node| visit(node, graph, &mut state, &mut Vec::new()))
}

#[test]
fn module_graph_has_no_cycle() {
    let graph = dependency_graph();
    for expected in ["graph", "build", "retrieval", "kernels", "config", "spatial::grid", "spatial::collision"] {
        assert!(graph.contains_key(expected), "module {expected} not found: {:?}", graph.keys());
    }
    // The arrows the split was made for: the graph needs neither its builder nor retrieval.
    assert!(graph["graph"].contains("config") && !graph["graph"].contains("build"), "{:?}", graph["graph"]);
    if let Some(cycle) = find_cycle(&graph) {
        panic!("module cycle: {}\nfull graph: {graph:#?}", cycle.join(" -> "));
    }
}

#[test]
fn spatial_modules_use_only_the_error_type() {
    let graph = dependency_graph();
    for (module, deps) in graph.iter().filter(|(m, _)| m.starts_with("spatial")) {
        let outside: Vec<_> = deps.iter().filter(|d| !d.starts_with("spatial") && *d != "error").collect();
        assert!(outside.is_empty(), "{module} depends on {outside:?}; collision and grids stay apart from the graph");
    }
}

#[test]
fn the_check_sees_cycles_and_paths() {
    let graph: Graph = [("a", vec!["b"]), ("b", vec!["c"]), ("c", vec!["a"]), ("d", vec![])]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v.into_iter().map(String::from).collect()))
        .collect();
    assert_eq!(find_cycle(&graph).unwrap(), ["a", "b", "c", "a"]);
    let text = "use crate::graph::{SmgGraph, Link};\nlet x = crate::kernels::dot(a, b); // crate::build here is a comment\n";
    let paths = referenced_paths(text);
    assert_eq!(paths, vec![vec!["graph".to_string()], vec!["kernels".to_string(), "dot".to_string()]]);
}
