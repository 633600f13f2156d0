//! `tasks/stack.task`: the top insertion searches the region the joint
//! belief leaves (the camera's pose error shared by the three parts, kept
//! through the first insertion, the release onto the base and the second
//! grasp), against the same runs with every pair of parts taken as
//! independent (`ExecConfig::independent`).
//!
//! The test asserts the joint region and predicted time at least 1.5×
//! smaller; the success rate and the offset's NEES are printed. The top
//! part's search is by pecks (lift, step, press), since the middle part is
//! free on the base's pin: a press sliding across it drags it (seed 73
//! failed so, its middle part tipped 77 mrad within the base pin's
//! clearance, 99 of 100 succeeding), and pecks are planned for either
//! belief, so the predicted times compared are the pecks'. In the long
//! run (100 seeds, below): region 1.36 against 3.16 mm² (2.33×), the
//! pecks' predicted time 1.41 against 6.09 s (4.32×), the top offset's
//! NEES 1.76 for 2, and 100 of 100 succeed.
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

/// The middle part, free on the base's pin, is searched over by pecks
/// (lift, step, press) and not by a press sliding across it. Seed 73 is
/// the run whose sliding search dragged it 1.6 mm and tipped it 77 mrad
/// until its pin left the searched region (14 s, hole not found): pecked,
/// its hole is found by the second peck and the middle part moves by
/// about 0.1 mm and 2 mrad while the top part goes on.
#[test]
fn a_free_target_is_pecked_not_dragged() {
    let traces = runs::traces_over("tasks/stack.task", None, 73..74, |_| {});
    let trace = &traces[0];
    assert_eq!(trace.outcome, RunOutcome::Succeeded, "{:?}", trace.outcome);
    let at = trace
        .steps
        .iter()
        .position(|s| s.label.as_deref() == Some("second"))
        .expect("the second insertion");
    let record = trace.steps[at].details.insert().expect("an insertion");
    let pecks = record.pecks.as_ref().expect("pecked");
    assert!(pecks.count > 1 && pecks.covered_mass > 0.95, "{pecks:?}");
    // The pecks took what the prediction's model of a peck allows them
    // (`insert/plan.rs`): the lift (0.5 mm) and the step as minimum-jerk
    // moves at the approach's 5 mm/s, the press, the arm's five rests of
    // the cell's 0.1 s, and 2 mm more of press for the peck that goes in.
    // Measured 1.02× at this seed; without the rests and the last press it
    // allowed 0.58 s for this peck, 2.6×.
    let found = record.found_at_offset_m.expect("found at a peck");
    let taken = pecks
        .points_m
        .iter()
        .position(|p| *p == found)
        .expect("a planned peck");
    let cost = |p: &[[f64; 2]]| {
        let step = (p[1][0] - p[0][0]).hypot(p[1][1] - p[0][1]);
        (1.875 * (0.5e-3 + step) + 0.5e-3) / 5e-3 + 5.0 * 0.1
    };
    let model = pecks.points_m[..=taken].windows(2).map(cost).sum::<f64>() + 2e-3 / 5e-3;
    let took = record.search_time_s.expect("timed") / model;
    assert!(
        taken >= 1 && (0.95..1.1).contains(&took),
        "peck {taken}: {took:.3}×"
    );
    let truth = |i: usize| {
        trace.steps[i].parts["mid"]
            .truth
            .expect("the sim knows the truth")
    };
    let (before, after) = (truth(at - 1), truth(at));
    let moved = (0..3)
        .map(|i| (after.xyz_m[i] - before.xyz_m[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    let dot = (0..4)
        .map(|i| after.quat_wxyz[i] * before.quat_wxyz[i])
        .sum::<f64>()
        .abs()
        .min(1.0);
    let turned = 2.0 * dot.acos();
    assert!(
        moved < 3e-4 && turned < 5e-3,
        "the middle part moved {:.3} mm and turned {:.2} mrad",
        moved * 1e3,
        turned * 1e3
    );
}
