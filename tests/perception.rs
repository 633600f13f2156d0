//! Perception in the simulated cell: the hand-eye calibration and the
//! located beliefs through it are honest over 200 seeds. In a release build
//! only (CI's release stage; `cargo test --release --test perception`): the
//! debug build's sim is several times slower.

#[path = "common/runs.rs"]
mod runs;

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "run in release (CI's release stage): 200 seeds of the sim"
)]
fn calibrated_and_located_beliefs_are_honest() {
    let runs: Vec<(f64, f64)> = runs::traces("tests/data/exec/calibrate.task", None, 200)
        .iter()
        .map(|trace| {
            let calibration = trace.steps[0]
                .details
                .calibrate()
                .and_then(|c| c.nees)
                .expect("the sim knows the camera");
            let located = trace.steps[1].parts["obj1"]
                .nees
                .expect("the sim knows the part");
            (calibration, located)
        })
        .collect();
    let n = runs.len() as f64;
    // χ²₆: mean 6, 95 % below 12.59.
    for (what, pick) in [("calibration", 0usize), ("located", 1)] {
        let values: Vec<f64> = runs
            .iter()
            .map(|r| if pick == 0 { r.0 } else { r.1 })
            .collect();
        let mean = values.iter().sum::<f64>() / n;
        let inside = values.iter().filter(|v| **v <= 12.59).count() as f64 / n;
        println!(
            "{what}: mean NEES {mean:.2} (dof 6), inside the 95 % region {:.1} %",
            inside * 100.0
        );
        assert!((mean - 6.0).abs() <= 0.6, "{what}: mean NEES {mean}");
        assert!((0.90..=0.98).contains(&inside), "{what}: coverage {inside}");
    }
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "run in release (CI's release stage): 100 seeds of the sim"
)]
fn beliefs_registered_from_point_clouds_are_honest() {
    // The built-in cell with its camera reporting point clouds: the box
    // registered to the cloud, the covariance by Monte Carlo over the
    // calibration (σ 2 px focal, 1.5 px principal point) and the depth
    // noise, composed with the hand-eye pose. 100 seeds, both parts.
    let nees: Vec<f64> = runs::traces("tasks/perception.task", Some("tasks/cells/cloud.toml"), 100)
        .iter()
        .flat_map(|trace| {
            let seed = trace.seed;
            assert!(trace.steps.iter().all(|s| s.outcome.is_ok()), "seed {seed}");
            [
                trace.steps[0].parts["obj1"].nees.expect("truth"),
                trace.steps[1].parts["obj2"].nees.expect("truth"),
            ]
        })
        .collect();
    let n = nees.len() as f64;
    let mean = nees.iter().sum::<f64>() / n;
    let inside = nees.iter().filter(|v| **v <= 12.59).count() as f64 / n;
    println!(
        "point clouds: mean NEES {mean:.2} (dof 6) over {n} beliefs, inside the 95 % region {:.1} %",
        inside * 100.0
    );
    assert!((mean - 6.0).abs() <= 0.6, "mean NEES {mean}");
    assert!((0.90..=0.98).contains(&inside), "coverage {inside}");
}
