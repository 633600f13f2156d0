//! The checker's tests as data: every `tests/data/check/ok/*.task` checks
//! cleanly; every `tests/data/check/err/NNNN_name.task` fails with exactly
//! the codes its first line lists (`# codes: unknown_part not_located`), in
//! source order, and its colourless rendering matches the snapshot in
//! `tests/snapshots/`. Regenerate snapshots with `INSTA_UPDATE=always cargo test`.

use sigmatask::diagnostic::{Style, render};
use std::path::{Path, PathBuf};

fn fixtures(folder: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/check")
        .join(folder);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
        .map(|entry| entry.expect("directory entry").path())
        .filter(|path| path.extension().is_some_and(|e| e == "task"))
        .collect();
    files.sort();
    files
}

fn relative(path: &Path) -> String {
    path.strip_prefix(env!("CARGO_MANIFEST_DIR"))
        .unwrap_or(path)
        .display()
        .to_string()
}

#[test]
fn every_ok_fixture_checks_cleanly() {
    let files = fixtures("ok");
    assert!(files.len() >= 5, "the ok fixtures are missing");
    for file in files {
        let source = std::fs::read_to_string(&file).expect("readable fixture");
        let compiled = sigmatask::compile(&source, Some(&file));
        let name = relative(&file);
        assert!(
            compiled.diagnostics.is_empty(),
            "{name} should check cleanly:\n{}",
            render(&compiled.diagnostics, &name, &source, Style::Plain, 100)
        );
        assert!(compiled.task.is_some(), "{name}: no task");
        assert!(
            sigmatask::syntax::grammar_accepts_file(&source),
            "{name}: the grammar's task_file rule disagrees with the statement parse"
        );
    }
}

#[test]
fn every_err_fixture_fails_with_its_codes() {
    let files = fixtures("err");
    assert!(files.len() >= 25, "expected at least 25 error fixtures");
    let mut codes_seen = std::collections::BTreeSet::new();
    let mut mismatches = Vec::new();
    for file in files {
        let source = std::fs::read_to_string(&file).expect("readable fixture");
        let name = relative(&file);
        let expected: Vec<String> = source
            .lines()
            .next()
            .and_then(|line| line.strip_prefix("# codes:"))
            .unwrap_or_else(|| panic!("{name}: the first line must be `# codes: …`"))
            .split_whitespace()
            .map(str::to_string)
            .collect();
        let compiled = sigmatask::compile(&source, Some(&file));
        let found: Vec<String> = compiled
            .diagnostics
            .iter()
            .map(|d| d.code.rsplit("::").next().unwrap_or(d.code).to_string())
            .collect();
        let rendered = render(&compiled.diagnostics, &name, &source, Style::Plain, 100);
        if found != expected {
            mismatches.push(format!(
                "{name}: expected {expected:?}, found {found:?}\n{rendered}"
            ));
            continue;
        }
        assert!(
            compiled.task.is_none(),
            "{name}: a task with errors must not be produced"
        );
        for diagnostic in &compiled.diagnostics {
            assert!(
                diagnostic.help.is_some(),
                "{name}: `{}` has no help line",
                diagnostic.code
            );
            let span = diagnostic
                .primary_span()
                .unwrap_or_else(|| panic!("{name}: `{}` has no label", diagnostic.code));
            assert!(span.end <= source.len(), "{name}: span past the end");
        }
        codes_seen.extend(found);
        let snapshot = file
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("fixture")
            .to_string();
        insta::assert_snapshot!(snapshot, rendered);
    }
    assert!(mismatches.is_empty(), "{}", mismatches.join("\n"));
    // Every checker code is exercised by at least one fixture, except those
    // listed here with the reason.
    let untested: Vec<&str> = sigmatask::check::codes::ALL
        .iter()
        .map(|c| c.rsplit("::").next().unwrap_or(c))
        .filter(|c| !codes_seen.contains(*c))
        .collect();
    assert!(
        untested.is_empty(),
        "codes without an error fixture: {untested:?}"
    );
}

#[test]
fn five_mistakes_give_five_diagnostics_at_the_right_text() {
    let file =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/check/err/0039_five_mistakes.task");
    let source = std::fs::read_to_string(&file).expect("fixture");
    let compiled = sigmatask::compile(&source, Some(&file));
    let pointed: Vec<&str> = compiled
        .diagnostics
        .iter()
        .filter_map(|d| d.primary_span())
        .map(|s| &source[s.start..s.end])
        .collect();
    assert_eq!(pointed, vec!["camra", "4 mm", "ellipse", "obj1", "q"]);
}
