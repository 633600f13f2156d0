//! The module boundaries of ARCHITECTURE.md, enforced: each rule names a
//! folder or file of `src/` and the paths its code must not mention.

use std::path::{Path, PathBuf};

fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return files;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            files.extend(rust_files(&path));
        } else if path.extension().is_some_and(|e| e == "rs") {
            files.push(path);
        }
    }
    files
}

/// Code lines of a file, without `//` comments (doc comments may name
/// other modules in prose).
fn code(path: &Path) -> String {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .map(|line| line.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n")
}

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// Files under `scope` (relative to src/) must not mention any of `banned`,
/// except files under the `allowed` paths.
fn forbid(scope: &str, banned: &[&str], allowed: &[&str]) -> Vec<String> {
    let root = src();
    let mut violations = Vec::new();
    for file in rust_files(&root.join(scope)) {
        let relative = file
            .strip_prefix(&root)
            .unwrap_or(&file)
            .display()
            .to_string();
        if allowed.iter().any(|a| relative.starts_with(a)) {
            continue;
        }
        let text = code(&file);
        for word in banned {
            if text.contains(word) {
                violations.push(format!("src/{relative} mentions `{word}`"));
            }
        }
    }
    violations
}

#[test]
fn module_boundaries_hold() {
    let mut violations = Vec::new();
    // The belief math knows nothing of the language, the executor or cells.
    violations.extend(forbid(
        "belief",
        &[
            "crate::syntax",
            "crate::check",
            "crate::exec",
            "crate::cell",
            "crate::search",
            "crate::estimate",
            "crate::diagnostic",
            "pest",
            "rapier",
            "parry",
            "miette",
            "clarabel",
        ],
        &[],
    ));
    // Estimators and search patterns use beliefs and geometry, never the
    // language, the executor or a cell.
    for scope in ["estimate", "search"] {
        violations.extend(forbid(
            scope,
            &[
                "crate::syntax",
                "crate::check",
                "crate::exec",
                "crate::cell",
                "pest",
                "rapier",
                "miette",
            ],
            &[],
        ));
    }
    // Cells speak measurements and poses, never beliefs.
    violations.extend(forbid(
        "cell",
        &["crate::belief", "crate::exec", "crate::syntax", "pest"],
        &[],
    ));
    // The checker proves facts about the text and the files it is handed;
    // it runs nothing and reads nothing.
    violations.extend(forbid(
        "check",
        &[
            "crate::belief",
            "crate::exec",
            "crate::cell",
            "pest",
            "rapier",
            "std::fs",
        ],
        &[],
    ));
    // The geometry layer proves and queries shapes on parry; the caller
    // hands it bytes: it reads no file and knows no other layer.
    violations.extend(forbid(
        "geometry",
        &["std::fs", "rapier", "pest", "miette", "crate::"],
        &[],
    ));
    // Only the sim cell touches rapier; only the parser touches pest; only
    // the diagnostic module renders with miette.
    violations.extend(forbid("", &["rapier3d"], &["cell/sim/"]));
    violations.extend(forbid(
        "",
        &["pest::", "pest_derive"],
        &["syntax/parser.rs"],
    ));
    violations.extend(forbid("", &["miette::"], &["diagnostic.rs", "span.rs"]));
    // Only the pictures draw.
    violations.extend(forbid("", &["plotters"], &["plot.rs"]));
    assert!(
        violations.is_empty(),
        "boundary violations:\n{}",
        violations.join("\n")
    );
}

/// The modules a file's code names: `crate::NAME`, the names of a grouped
/// `crate::{A, B::c}`, and `super::NAME` where `super` is the crate root.
fn named_modules(text: &str, super_is_root: bool) -> std::collections::BTreeSet<String> {
    let mut names = std::collections::BTreeSet::new();
    let prefixes: &[&str] = if super_is_root {
        &["crate::", "super::"]
    } else {
        &["crate::"]
    };
    for prefix in prefixes {
        let mut rest = text;
        while let Some(at) = rest.find(prefix) {
            let after = &rest[at + prefix.len()..];
            if let Some(group) = after.strip_prefix('{') {
                // Every top-level name of the group, at brace depth 0.
                let (mut depth, mut name, mut at_start) = (0usize, String::new(), true);
                for c in group.chars() {
                    match c {
                        '{' => depth += 1,
                        '}' if depth == 0 => break,
                        '}' => depth -= 1,
                        ',' if depth == 0 => at_start = true,
                        c if depth == 0 && at_start && (c.is_alphanumeric() || c == '_') => {
                            name.push(c)
                        }
                        _ if depth == 0 && at_start && !name.is_empty() => {
                            names.insert(std::mem::take(&mut name));
                            at_start = false;
                        }
                        _ => {}
                    }
                }
                if !name.is_empty() {
                    names.insert(name);
                }
            } else {
                let name: String = after
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if !name.is_empty() {
                    names.insert(name);
                }
            }
            rest = after;
        }
    }
    names
}

/// The top-level modules of `src/` and the top-level modules each names.
fn module_graph() -> std::collections::BTreeMap<String, std::collections::BTreeSet<String>> {
    let root = src();
    let mut graph = std::collections::BTreeMap::new();
    for file in rust_files(&root) {
        let relative = file.strip_prefix(&root).unwrap_or(&file).to_path_buf();
        let parts: Vec<String> = relative
            .with_extension("")
            .iter()
            .map(|p| p.to_string_lossy().to_string())
            .collect();
        let top = parts[0].clone();
        if top == "lib" || top == "main" {
            continue;
        }
        // `super` is the crate root in src/NAME.rs and src/NAME/mod.rs.
        let super_is_root = parts.len() == 1 || (parts.len() == 2 && parts[1] == "mod");
        let names = named_modules(&code(&file), super_is_root);
        let entry: &mut std::collections::BTreeSet<String> = graph.entry(top.clone()).or_default();
        entry.extend(names.into_iter().filter(|n| *n != top && n != "self"));
    }
    graph
}

#[test]
fn the_layers_depend_only_downwards_and_never_in_a_cycle() {
    let graph = module_graph();
    // Each module and what it may name; anything else is a violation.
    let allowed: &[(&str, &[&str])] = &[
        ("span", &[]),
        ("stats", &[]),
        ("suggest", &[]),
        ("model", &[]),
        ("geometry", &[]),
        ("belief", &[]),
        ("diagnostic", &["span"]),
        ("syntax", &["span", "diagnostic", "suggest"]),
        (
            "check",
            &["span", "syntax", "diagnostic", "suggest", "geometry"],
        ),
        ("search", &["belief", "geometry"]),
        ("record", &["search"]),
        ("estimate", &["belief", "geometry", "model"]),
        ("plan", &["belief", "model", "record", "search"]),
        ("cell", &["model", "geometry"]),
        (
            "exec",
            &[
                "belief",
                "cell",
                "check",
                "diagnostic",
                "estimate",
                "geometry",
                "model",
                "plan",
                "record",
                "search",
            ],
        ),
        ("calibration", &["cell", "estimate", "record"]),
        ("campaign", &["cell", "exec", "record", "stats"]),
        ("plot", &["exec", "campaign", "record"]),
    ];
    let mut violations = Vec::new();
    for (module, names) in &graph {
        let Some((_, may)) = allowed.iter().find(|(m, _)| m == module) else {
            violations.push(format!("src/{module}: a module without a rule here"));
            continue;
        };
        for name in names {
            if graph.contains_key(name) && !may.contains(&name.as_str()) {
                violations.push(format!("{module} names {name}"));
            }
        }
    }
    // No cycle: a depth-first search finds no module on its own path.
    fn visit<'a>(
        node: &'a str,
        graph: &'a std::collections::BTreeMap<String, std::collections::BTreeSet<String>>,
        path: &mut Vec<&'a str>,
        done: &mut std::collections::BTreeSet<&'a str>,
        cycles: &mut Vec<String>,
    ) {
        if let Some(at) = path.iter().position(|n| *n == node) {
            cycles.push(format!("cycle: {} -> {node}", path[at..].join(" -> ")));
            return;
        }
        if !done.insert(node) {
            return;
        }
        path.push(node);
        for next in graph.get(node).into_iter().flatten() {
            if graph.contains_key(next) {
                visit(next, graph, path, done, cycles);
            }
        }
        path.pop();
    }
    // The graph is read, not empty: the executor runs the plans.
    assert!(graph["exec"].contains("plan"), "{graph:?}");
    let mut done = std::collections::BTreeSet::new();
    for node in graph.keys() {
        visit(node, &graph, &mut Vec::new(), &mut done, &mut violations);
    }
    assert!(violations.is_empty(), "{}", violations.join("\n"));
}

#[test]
fn grouped_imports_are_read_name_by_name() {
    let names = named_modules(
        "use crate::{belief::PoseGaussian, cell::{Cell, CellError}, exec};\nuse super::syntax::Span;",
        true,
    );
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    assert_eq!(names, ["belief", "cell", "exec", "syntax"]);
    assert!(named_modules("use super::store::Frame;", false).is_empty());
}

#[test]
fn the_rules_can_fail() {
    // A rule that finds nothing because it reads nothing would pass vacuously.
    assert!(!rust_files(&src().join("syntax")).is_empty());
    assert!(
        !forbid("syntax", &["pest::"], &[]).is_empty(),
        "the parser does use pest"
    );
}
