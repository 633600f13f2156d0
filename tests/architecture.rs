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
    // The checker proves facts about the text; it runs nothing.
    violations.extend(forbid(
        "check",
        &[
            "crate::belief",
            "crate::exec",
            "crate::cell",
            "pest",
            "rapier",
        ],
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
    violations.extend(forbid(
        "",
        &["miette::"],
        &["diagnostic.rs", "syntax/span.rs"],
    ));
    // Only the pictures draw.
    violations.extend(forbid("", &["plotters"], &["plot.rs"]));
    assert!(
        violations.is_empty(),
        "boundary violations:\n{}",
        violations.join("\n")
    );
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
