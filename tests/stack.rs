//! `tasks/stack.task`: the top insertion searches the region the joint
//! belief leaves (the camera's pose error shared by the three parts, kept
//! through the first insertion, the release onto the base and the second
//! grasp), against the same runs with every pair of parts taken as
//! independent (`ExecConfig::independent`).
//!
//! The test asserts the joint region and predicted time at least 1.5×
//! smaller; the success rate and the offset's NEES are printed. In the
//! long run (100 seeds, each pin 1 mm shorter than its hole is deep):
//! region 1.36 against 3.16 mm² (2.33×), predicted time 0.20 against
//! 1.36 s (6.90×), offset NEES 1.76 for 2, 99 of 100 succeed (the target is
//! all of them). The failure, seed 73, is a 14 s search over the middle
//! part, free on the base's pin: the press's friction drags its top
//! sideways and tips it within that pin's clearance by 77 mrad (4.4°;
//! the clearance leaves 2c over the 14 mm engaged, 71 mrad) and turns it
//! by 40 mrad, so its pin leaves the searched region. A press of 4 N instead of
//! 10 N tips it as far (`exec/insert/drag.rs` models the drag for the
//! beliefs afterwards, not for the search).
//!
//! Seeds: 4 in the debug default suite, 20 in release;
//! `SIGMATASK_STACK_SEEDS=100 cargo test --release --test stack --
//! --nocapture` is the documented long run (it prints the figures).

#[path = "common/runs.rs"]
mod runs;

use sigmatask::exec::{RunOutcome, Trace};

fn seeds() -> u64 {
    std::env::var("SIGMATASK_STACK_SEEDS")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(if cfg!(debug_assertions) { 4 } else { 20 })
}

/// The second insertion's searched ellipse area (m²) and predicted time (s).
fn top_search(trace: &Trace) -> (f64, f64) {
    let step = trace
        .steps
        .iter()
        .find(|s| s.label.as_deref() == Some("second"))
        .unwrap_or_else(|| panic!("seed {}: no second insertion", trace.seed));
    let record = step.details.insert().expect("an insertion");
    let region = record
        .region
        .as_ref()
        .unwrap_or_else(|| panic!("seed {}: no region ({:?})", trace.seed, step.outcome));
    (
        std::f64::consts::PI * region.major_m * region.minor_m,
        record.predicted_expected_time_s.expect("a prediction"),
    )
}

#[test]
fn the_top_insertion_searches_what_the_joint_belief_leaves() {
    let n = seeds();
    let joint = runs::traces("tasks/stack.task", None, n);
    let independent =
        runs::traces_configured("tasks/stack.task", None, n, |c| c.independent = true);
    let mean = |traces: &[Trace], f: fn((f64, f64)) -> f64| {
        traces.iter().map(|t| f(top_search(t))).sum::<f64>() / traces.len() as f64
    };
    let (area_j, area_i) = (mean(&joint, |a| a.0), mean(&independent, |a| a.0));
    let (time_j, time_i) = (mean(&joint, |a| a.1), mean(&independent, |a| a.1));
    let nees: Vec<f64> = joint
        .iter()
        .filter_map(|t| {
            let step = t
                .steps
                .iter()
                .find(|s| s.label.as_deref() == Some("second"))?;
            step.details.insert()?.true_offset_nees
        })
        .collect();
    let mean_nees = nees.iter().sum::<f64>() / nees.len().max(1) as f64;
    println!(
        "stack, {n} seeds: top search region {:.2} mm² joint vs {:.2} mm² independent ({:.2}×); predicted {time_j:.2} s vs {time_i:.2} s ({:.2}×); offset NEES {mean_nees:.2} (2 dof)",
        area_j * 1e6,
        area_i * 1e6,
        area_i / area_j,
        time_i / time_j
    );
    let failed: Vec<u64> = joint
        .iter()
        .filter(|t| t.outcome != RunOutcome::Succeeded)
        .map(|t| t.seed)
        .collect();
    println!(
        "succeeded {} of {n}; failed seeds {failed:?}",
        n as usize - failed.len()
    );
    assert!(area_i / area_j >= 1.5, "{area_i} vs {area_j}");
    assert!(time_i / time_j >= 1.5, "{time_i} vs {time_j}");
}
