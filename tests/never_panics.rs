//! The parser and the checker never panic, whatever the input: random
//! bytes, random text, and valid tasks mutated at random.

use proptest::prelude::*;

const VALID: &[&str] = &[
    include_str!("data/check/ok/language_single_pin.task"),
    include_str!("data/check/ok/language_double_pin.task"),
    include_str!("data/check/ok/every_form.task"),
];

/// Pieces of the language, so that mutations make near-valid tasks.
const TOKENS: &[&str] = &[
    "task",
    "part",
    "pin",
    "hole",
    "locate",
    "grasp",
    "insert",
    "pins=2",
    "release",
    "expect",
    "after",
    "{",
    "}",
    "(",
    ")",
    ",",
    "=",
    ":",
    ".",
    "σ",
    "2sigma",
    "mm",
    "mm/s",
    "%",
    "N",
    "\n",
    "\"",
    "#",
    "-",
    "1e999",
    "0",
    "obj1",
    "obj2.h1",
    "onto",
    "via camera",
    "succeeds",
    "in",
    "of runs",
    "shrink(",
    "sigma(x)",
    "<=",
    ">=",
    "fixed",
    "box(",
    "µm",
    "\t",
    " ",
];

fn compile(source: &str) {
    let compiled = sigmatask::compile(source, None);
    // Rendering must not panic either, and spans must lie in the source.
    let text = sigmatask::diagnostic::render(
        &compiled.diagnostics,
        "fuzz.task",
        source,
        sigmatask::diagnostic::Style::Plain,
        80,
    );
    assert!(compiled.diagnostics.is_empty() || !text.is_empty());
    for diagnostic in &compiled.diagnostics {
        for label in &diagnostic.labels {
            assert!(label.span.start <= label.span.end);
            assert!(label.span.end <= source.len());
            assert!(source.is_char_boundary(label.span.start));
            assert!(source.is_char_boundary(label.span.end));
        }
    }
}

#[derive(Debug, Clone)]
enum Edit {
    Delete(usize, usize),
    Insert(usize, usize),
    Replace(usize, usize, usize),
}

fn apply(source: &str, edits: &[Edit]) -> String {
    let mut text = source.to_string();
    for edit in edits {
        let boundary = |text: &str, at: usize| {
            let mut at = at % (text.len() + 1);
            while !text.is_char_boundary(at) {
                at -= 1;
            }
            at
        };
        match *edit {
            Edit::Delete(at, len) => {
                let start = boundary(&text, at);
                let end = boundary(&text, start + len % 12);
                text.replace_range(start..end.max(start), "");
            }
            Edit::Insert(at, token) => {
                let at = boundary(&text, at);
                text.insert_str(at, TOKENS[token % TOKENS.len()]);
            }
            Edit::Replace(at, len, token) => {
                let start = boundary(&text, at);
                let end = boundary(&text, start + len % 8);
                text.replace_range(start..end.max(start), TOKENS[token % TOKENS.len()]);
            }
        }
    }
    text
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Edit::Delete(a, b)),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Edit::Insert(a, b)),
        (any::<usize>(), any::<usize>(), any::<usize>())
            .prop_map(|(a, b, c)| Edit::Replace(a, b, c)),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, rng_seed: proptest::test_runner::RngSeed::Fixed(1), ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        compile(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn random_text_never_panics(text in "\\PC{0,300}") {
        compile(&text);
    }

    #[test]
    fn mutated_tasks_never_panic(which in 0..VALID.len(), edits in proptest::collection::vec(edit(), 1..8)) {
        compile(&apply(VALID[which], &edits));
    }
}
