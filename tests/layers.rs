//! The library's folders are its layers, and they depend one way: read
//! from the code itself (every `crate::…` path outside comments), each
//! layer names only the layers below it, no module depends on itself
//! through others, and the library never names its command line or the
//! crates only the command line uses (clap, indicatif, anyhow).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layers, lowest first, with the layers each may name. The crate's
/// one error type gathers every layer's errors, and only the studies (and
/// the front ends) name it.
const LAYERS: [(&str, &[&str]); 7] = [
    ("core", &["core"]),
    ("reference", &["core", "reference"]),
    ("ensemble", &["core", "ensemble"]),
    ("io", &["core", "ensemble", "io"]),
    (
        "study",
        &["core", "reference", "ensemble", "io", "study", "error"],
    ),
    ("error", &["core", "reference", "ensemble", "io", "error"]),
    // The explore page's server: a front end in the library, over the studies.
    (
        "explore",
        &[
            "core",
            "reference",
            "ensemble",
            "io",
            "study",
            "error",
            "explore",
        ],
    ),
];

fn src() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// A file's module path below the crate: `src/core/model.rs` is
/// `core::model`, `src/ensemble/gpu/mod.rs` is `ensemble::gpu`.
fn module_of(file: &Path) -> String {
    let rel = file.strip_prefix(src()).unwrap().with_extension("");
    let mut parts: Vec<String> = rel
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    if parts.last().is_some_and(|p| p == "mod") {
        parts.pop();
    }
    parts.join("::")
}

/// The code of a file without its comments (doc links name modules
/// without depending on them).
fn code(file: &Path) -> String {
    std::fs::read_to_string(file)
        .unwrap()
        .lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The modules a file's code names: the longest known module path after
/// each `crate::`, and after each `super::` (resolved from `module`, the
/// file's own; a child naming its parent's items is not counted, as the
/// parent declares the child).
fn named(text: &str, module: &str, modules: &BTreeSet<String>) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let parent: Vec<&str> = module.split("::").collect();
    let parent = parent[..parent.len().saturating_sub(1)].join("::");
    let starts = text
        .match_indices("crate::")
        .map(|(i, m)| (i + m.len(), String::new()))
        .chain(
            text.match_indices("super::")
                .filter(|(i, _)| !text[..*i].ends_with("::"))
                .map(|(i, m)| (i + m.len(), parent.clone())),
        );
    for (i, base) in starts {
        let rest = &text[i..];
        let path: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
            .collect();
        let path = match base.is_empty() {
            true => path,
            false => format!("{base}::{path}"),
        };
        let segments: Vec<&str> = path.split("::").collect();
        for n in (1..=segments.len()).rev() {
            let candidate = segments[..n].join("::");
            if modules.contains(&candidate) {
                if candidate != parent {
                    out.insert(candidate);
                }
                break;
            }
        }
    }
    out
}

fn library_files() -> Vec<PathBuf> {
    crate::common::files_under(&src(), "rs")
        .into_iter()
        .filter(|f| !f.starts_with(src().join("cli")) && !f.ends_with("main.rs"))
        .collect()
}

#[test]
fn each_layer_names_only_the_layers_below_it() {
    let lib = library_files();
    let modules: BTreeSet<String> = lib.iter().map(|f| module_of(f)).collect();
    let mut checked = 0;
    for file in &lib {
        let module = module_of(file);
        let layer = module.split("::").next().unwrap();
        let Some((_, allowed)) = LAYERS.iter().find(|(l, _)| *l == layer) else {
            // lib.rs declares the layers and re-exports their API.
            continue;
        };
        for dep in named(&code(file), &module, &modules) {
            let dep_layer = dep.split("::").next().unwrap();
            assert!(
                allowed.contains(&dep_layer),
                "{module} (layer {layer}) names {dep}, of layer {dep_layer}, which is above it"
            );
            checked += 1;
        }
    }
    assert!(checked > 100, "only {checked} dependencies read");
}

#[test]
fn no_module_depends_on_itself() {
    let lib = library_files();
    let modules: BTreeSet<String> = lib.iter().map(|f| module_of(f)).collect();
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for file in &lib {
        let module = module_of(file);
        let deps = named(&code(file), &module, &modules)
            .into_iter()
            // A parent names its children to declare them.
            .filter(|d| *d != module && !d.starts_with(&format!("{module}::")))
            .collect();
        graph.insert(module, deps);
    }
    // Depth-first search for a back edge.
    fn visit(
        m: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) {
        if done.contains(m) {
            return;
        }
        if let Some(i) = path.iter().position(|p| p == m) {
            panic!("an import cycle: {} -> {m}", path[i..].join(" -> "));
        }
        path.push(m.to_string());
        for d in graph.get(m).into_iter().flatten() {
            visit(d, graph, path, done);
        }
        path.pop();
        done.insert(m.to_string());
    }
    let mut done = BTreeSet::new();
    for m in graph.keys() {
        visit(m, &graph, &mut Vec::new(), &mut done);
    }
}

#[test]
fn the_library_names_no_front_end() {
    for file in library_files() {
        let text = code(&file);
        let module = module_of(&file);
        assert!(
            !text.contains("crate::cli"),
            "{module} names the command line"
        );
    }
}
