//! The pictures, parsed back: a run's SVG has a panel per step and part
//! with its ellipses, particles and truth; a campaign's has every trial.

use sigmatask::campaign::{TrialRecord, summarize};

fn parse(svg: &str) -> (Vec<String>, usize, usize) {
    let doc = roxmltree::Document::parse(svg).expect("well-formed SVG");
    let texts = doc
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| n.text())
        .map(|t| t.trim().to_string())
        .collect();
    let lines = doc
        .descendants()
        .filter(|n| n.has_tag_name("polyline"))
        .count();
    let circles = doc
        .descendants()
        .filter(|n| n.has_tag_name("circle"))
        .count();
    (texts, lines, circles)
}

#[test]
fn a_runs_picture_has_a_panel_per_belief_and_the_search() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/single_pin.task");
    let source = std::fs::read_to_string(&path).expect("task");
    let compiled = sigmatask::compile(&source, Some(&path));
    let task = compiled.task.expect("checks");
    let mut cell = sigmatask::cell::open(&compiled.cell, 3).expect("opens");
    let config = sigmatask::exec::ExecConfig {
        seed: 3,
        ..Default::default()
    };
    let trace = sigmatask::exec::run(&task, &compiled.cell, &mut cell, &config).expect("runs");
    let svg = sigmatask::plot::run_svg(&trace).expect("draws");
    let (texts, lines, circles) = parse(&svg);
    for title in [
        "1 locate: obj1 (table, mm)",
        "3 grasp: obj2 (gripper, mm)",
        "5 release: obj2 (table, mm)",
    ] {
        assert!(texts.iter().any(|t| t == title), "{title} in {texts:?}");
    }
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("4 insert: offset searched"))
    );
    // Seven panels: two ellipses each, the search's region and path.
    assert!(lines >= 7 * 2 + 2, "{lines} lines");
    // The grasp's particles are dots.
    assert!(circles >= 200, "{circles} dots");
}

#[test]
fn a_campaigns_picture_shows_every_trial() {
    let trial = |v: &str, seed: u64, t: f64| TrialRecord {
        variant: v.into(),
        seed,
        succeeded: true,
        failure: None,
        search_time_s: Some(t),
        predicted_s: Some(5.0),
        lower_bound_s: Some(4.0),
        sigma_ratio: Some(4.0),
        cell_time_s: 30.0,
        fault_step: None,
        extremes: None,
    };
    let records: Vec<TrialRecord> = (0..10)
        .flat_map(|i| {
            [
                trial("spiral=circular", i, 10.0 + i as f64),
                trial("spiral=elliptical", i, 5.0 + 0.5 * i as f64),
            ]
        })
        .collect();
    let svg = sigmatask::plot::campaign_svg(&records, &summarize(&records)).expect("draws");
    let (texts, lines, circles) = parse(&svg);
    assert!(texts.iter().any(|t| t == "spiral=elliptical"), "{texts:?}");
    assert_eq!(circles, 20);
    // A mean and a bound per variant.
    assert!(lines >= 4, "{lines}");
}
