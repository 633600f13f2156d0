//! Limits proven: over many trials of every task in `tasks/`, the
//! simulated cell's measured extremes (the largest contact force at the
//! tool, the largest tool speed, the farthest a search strayed from its
//! start) never exceed the cell's `[limits]`.
//!
//! Trials per task: 100 in a release build (`.ci/run` runs `cargo test
//! --release --test limits`); the debug default suite leaves these tests to
//! that run (they cost it 139 s for 10 trials each, the sim being several
//! times slower there), unless asked with `--ignored`, then 10 trials each.
//! `SIGMATASK_LIMIT_TRIALS=N` sets the count. The documented long run:
//! `SIGMATASK_LIMIT_TRIALS=1000 cargo test --release --test limits --
//! --nocapture` (it prints the worst figures per task).

#[path = "common/runs.rs"]
mod runs;

fn trials() -> u64 {
    std::env::var("SIGMATASK_LIMIT_TRIALS")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(if cfg!(debug_assertions) { 10 } else { 100 })
}

fn within_limits(task: &str) {
    within_limits_of(task, trials());
}

fn within_limits_of(task: &str, n: u64) {
    let traces = runs::traces(task, None, n);
    let mut worst = sigmatask::cell::Extremes::default();
    for trace in &traces {
        let e = trace
            .extremes
            .unwrap_or_else(|| panic!("{task} seed {}: no extremes", trace.seed));
        let l = &trace.limits;
        assert!(
            e.max_contact_force_n <= l.max_contact_force_n
                && e.max_tool_speed_m_s <= l.max_tool_speed_m_s
                && e.max_search_excursion_m <= l.max_search_excursion_m,
            "{task} seed {}: {e:?} beyond {l:?}",
            trace.seed
        );
        worst = worst.max(e);
    }
    println!("{task}: {n} trials, worst {worst:?}");
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "run in release: cargo test --release --test limits"
)]
fn stack_stays_within_the_limits() {
    // Three parts and two insertions: half the trials (as many insertions
    // as the other tasks'), a quarter in the debug suite, which runs the
    // sim several times slower. Its 100 trials were 700 s of the release
    // stage's CPU.
    let n = trials();
    within_limits_of(
        "tasks/stack.task",
        if cfg!(debug_assertions) {
            n.div_ceil(4)
        } else {
            n.div_ceil(2)
        },
    );
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "run in release: cargo test --release --test limits"
)]
fn hexagon_stays_within_the_limits() {
    // A mesh part registered without a prior (24 starts) costs a second
    // of compute per run: a quarter of the trials.
    within_limits_of("tasks/hexagon.task", trials().div_ceil(4));
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "run in release: cargo test --release --test limits"
)]
fn place_stays_within_the_limits() {
    within_limits("tasks/place.task");
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "run in release: cargo test --release --test limits"
)]
fn single_pin_stays_within_the_limits() {
    within_limits("tasks/single_pin.task");
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "run in release: cargo test --release --test limits"
)]
fn double_pin_stays_within_the_limits() {
    within_limits("tasks/double_pin.task");
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "run in release: cargo test --release --test limits"
)]
fn double_pin_rotation_stays_within_the_limits() {
    within_limits("tasks/double_pin_rotation.task");
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "run in release: cargo test --release --test limits"
)]
fn perception_stays_within_the_limits() {
    within_limits("tasks/perception.task");
}

#[test]
fn every_task_in_tasks_is_covered() {
    let mut tasks: Vec<String> = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/tasks"))
        .expect("tasks/")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".task"))
        .collect();
    tasks.sort();
    assert_eq!(
        tasks,
        [
            "double_pin.task",
            "double_pin_rotation.task",
            "hexagon.task",
            "perception.task",
            "place.task",
            "single_pin.task",
            "stack.task"
        ],
        "a new task needs its limits test here"
    );
}
