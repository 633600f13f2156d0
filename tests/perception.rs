//! Perception in the simulated cell: the hand-eye calibration and the
//! located beliefs through it are honest over 200 seeds.

use rayon::prelude::*;

#[test]
fn calibrated_and_located_beliefs_are_honest() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/exec/calibrate.task");
    let source = std::fs::read_to_string(&path).expect("task");
    let compiled = sigmatask::compile(&source, Some(&path));
    let task = compiled.task.expect("checks");
    let runs: Vec<(f64, f64)> = (0..200u64)
        .into_par_iter()
        .map(|seed| {
            let mut cell = sigmatask::cell::open(&compiled.cell, seed).expect("opens");
            let config = sigmatask::exec::ExecConfig {
                seed,
                ..Default::default()
            };
            let trace =
                sigmatask::exec::run(&task, &compiled.cell, &mut cell, &config).expect("runs");
            let calibration = trace.steps[0].details["nees"]
                .as_f64()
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
