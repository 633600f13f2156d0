//! `tasks/place.task` in the sim: `place peg on table` leaves the peg's
//! height in the hand within the arm's stated accuracy and its tilts below
//! 0.1°, honestly (NEES against the sim's truth); `place peg onto plate`
//! sets it down where the plate's top face is; the relative expectations
//! are measured on joint draws.
//!
//! Seeds: 4 in the debug default suite, 16 in release;
//! `SIGMATASK_PLACE_SEEDS=200 cargo test --release --test place --
//! --nocapture` is the long run (it prints the figures; `python3
//! scripts/honesty.py tasks/place.task 200` prints every step's).

#[path = "common/runs.rs"]
mod runs;

use sigmatask::exec::{RunOutcome, StepRecord, Trace};

fn seeds() -> u64 {
    std::env::var("SIGMATASK_PLACE_SEEDS")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(if cfg!(debug_assertions) { 4 } else { 16 })
}

fn step<'a>(trace: &'a Trace, label: &str) -> &'a StepRecord {
    trace
        .steps
        .iter()
        .find(|s| s.label.as_deref() == Some(label))
        .unwrap_or_else(|| panic!("seed {}: no step `{label}`", trace.seed))
}

/// The mean of a NEES over runs must be within this of its dof `d`: 4σ of
/// the mean of `n` χ²_d draws (σ² = 2d/n), so that an honest belief fails
/// about once in 30 000 runs of the test.
fn nees_band(d: f64, n: usize) -> f64 {
    4.0 * (2.0 * d / n as f64).sqrt()
}

#[test]
fn placed_on_the_table_the_peg_takes_its_height_and_tilts_from_it_honestly() {
    let n = seeds();
    let traces = runs::traces("tasks/place.task", None, n);
    let description = sigmatask::compile(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tasks/place.task"))
            .expect("task"),
        Some(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tasks/place.task"
        ))),
    )
    .cell;
    let accuracy = description.robot.position_sigma_m;
    let mut nees = Vec::new();
    for trace in &traces {
        assert_eq!(
            trace.outcome,
            RunOutcome::Succeeded,
            "seed {}: {:?}",
            trace.seed,
            trace.steps.last().map(|s| &s.outcome)
        );
        let down = step(trace, "down");
        let peg = &down.parts["peg"];
        let s = &peg.sigma_part_frame;
        assert!(
            s.z_m <= accuracy,
            "seed {}: σz in the hand {:.3} mm",
            trace.seed,
            s.z_m * 1e3
        );
        assert!(
            s.rx_rad.to_degrees() < 0.1 && s.ry_rad.to_degrees() < 0.1,
            "seed {}: tilts {:.3}° {:.3}°",
            trace.seed,
            s.rx_rad.to_degrees(),
            s.ry_rad.to_degrees()
        );
        nees.push(peg.nees.expect("the sim knows the truth"));
        // Set down on the plate, the peg stands on its top face: the
        // physics agrees with the plan (the contact came where expected).
        let up = step(trace, "up");
        let record = match &up.details {
            sigmatask::record::StepDetails::Place(record) => record,
            other => panic!("not a place record: {other:?}"),
        };
        let (expected, travelled, sigma) = (
            record.expected_travel_m.expect("expected"),
            record.travelled_m.expect("travelled"),
            record.sigma_travel_m.expect("σ"),
        );
        assert!(
            (travelled - expected).abs() < 5.0 * sigma + 0.5e-3,
            "seed {}: met the plate {:.2} mm from where expected",
            trace.seed,
            (travelled - expected) * 1e3
        );
        let relative = up
            .relative
            .iter()
            .find(|r| r.part == "peg" && r.relative_to == "plate")
            .expect("the relative belief the expectation asks about");
        assert!(relative.drawn.contains("jointly"), "{}", relative.drawn);
        let truth = relative.truth.as_ref().expect("truth");
        // The peg stood with its centre 55 mm above the plate's top, 65
        // above its centre, and was lifted 10 mm once grasped again.
        assert!(
            (truth.xyz_m[2] - 0.075).abs() < 0.5e-3,
            "seed {}: the peg's centre is {:.2} mm above the plate's",
            trace.seed,
            truth.xyz_m[2] * 1e3
        );
    }
    let mean = nees.iter().sum::<f64>() / nees.len() as f64;
    let inside = nees.iter().filter(|&&v| v <= 12.592).count() as f64 / nees.len() as f64;
    println!(
        "place peg on table, {n} seeds: NEES in the hand {mean:.2} / 6, {:.1} % inside the 95 % region",
        inside * 100.0
    );
    // Located, the peg and the plate both stand on the table and take
    // their heights and tilts from it: from one table, so the peg's height
    // and tilts in the plate's frame are known to the table's tilt over the
    // 0.2 m between them, not to √2 × the table's σ (150 µm, 0.4 mrad,
    // with (error / σ)² of 0.00 for all three over 40 seeds).
    let mut z2 = Vec::new();
    for trace in &traces {
        let located = trace
            .steps
            .iter()
            .rev()
            .find(|s| s.verb == "locate")
            .expect("a locate step");
        let relative = located
            .relative
            .iter()
            .find(|r| r.part == "peg" && r.relative_to == "plate")
            .expect("the relative belief after the locates");
        assert!(relative.drawn.contains("table"), "{}", relative.drawn);
        let s = &relative.sigma;
        assert!(
            s.z_m < 30e-6,
            "seed {}: relative σz {:.1} µm",
            trace.seed,
            s.z_m * 1e6
        );
        let (mean, truth) = (&relative.mean, relative.truth.as_ref().expect("truth"));
        let rotation = |q: [f64; 4]| {
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q[0], q[1], q[2], q[3],
            ))
        };
        // Perturbations about the plate's axes, as the σ are.
        let turn = (rotation(truth.quat_wxyz) * rotation(mean.quat_wxyz).inverse()).scaled_axis();
        z2.push(((truth.xyz_m[2] - mean.xyz_m[2]) / s.z_m).powi(2));
        z2.push((turn.x / s.rx_rad).powi(2));
        z2.push((turn.y / s.ry_rad).powi(2));
    }
    let mean_z2 = z2.iter().sum::<f64>() / z2.len() as f64;
    println!("peg in plate after locate: mean (error / σ)² of z, rx, ry {mean_z2:.2}");
    // 4σ of the mean of χ²₁ draws (σ² = 2 / count), as for the NEES.
    assert!(
        (mean_z2 - 1.0).abs() < 4.0 * (2.0 / z2.len() as f64).sqrt(),
        "relative z, rx, ry: mean (error / σ)² {mean_z2:.2} over {n} seeds"
    );
    assert!(
        (mean - 6.0).abs() < nees_band(6.0, nees.len()),
        "NEES {mean:.2} over {n} seeds"
    );
}

/// `tests/data/exec/place_mesh.task`: the hexagonal prism, set down and
/// placed on a plate, is judged in the plate's frame by the turn of it its
/// belief is about (the prism looks the same turned by 60°), as its own
/// record is. Judged by the sim's labelling of its frame, its NEES in the
/// plate was 3.3 million over 40 seeds. The gate is 100, not χ²₆'s 40:
/// held, the prism shares the table with the plate, so their relative
/// height and tilts are known to the grip's residuals, and the sim tips
/// the prism in the grip by more than the squeeze model's 1 mrad (issue
/// #19): over seeds 0–19 the relative NEES averages 10.9 after the grasp
/// and 14.9 after the set-down, at most 41.8 (seed 3), where a 60° turn
/// of the symmetry, what this test is about, reads in the millions.
#[test]
fn a_prism_in_the_plates_frame_is_judged_by_the_turn_its_belief_is_about() {
    let n = if cfg!(debug_assertions) { 1 } else { 8 };
    let traces = runs::traces("tests/data/exec/place_mesh.task", None, n);
    let mut judged = 0;
    for trace in &traces {
        for step in &trace.steps {
            for relative in &step.relative {
                let nees = relative.nees.expect("the sim knows the truth");
                assert!(
                    nees < 100.0,
                    "seed {}, step {}: {} in {}'s frame has NEES {nees:.1}",
                    trace.seed,
                    step.index,
                    relative.part,
                    relative.relative_to
                );
                judged += 1;
            }
        }
    }
    assert!(judged >= 4 * traces.len(), "{judged} relative records");
}
