//! The simulated cell through the `Cell` trait, as the executor uses it.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use sigmatask::cell::description::PlacementDescription;
use sigmatask::cell::{
    CancelToken, Cell, CellDescription, FeatureGeometry, GripOutcome, GuardedMove, GuardedOutcome,
    Observation, PartGeometry, StopCondition,
};

fn block(name: &str, fixed: bool) -> PartGeometry {
    PartGeometry {
        name: name.to_string(),
        size: Vector3::new(0.02, 0.05, 0.11),
        fixed,
        features: Vec::<FeatureGeometry>::new(),
        mesh: None,
    }
}

fn down_at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

fn cell_with(placements: Vec<PlacementDescription>, seed: u64) -> Box<dyn Cell> {
    let mut description = CellDescription::builtin();
    description.placements = placements;
    // These tests measure the physics against the nominal world: the table
    // exactly level at z = 0 (no draw of its stated uncertainty).
    description.table = None;
    sigmatask::cell::open(&description, seed).expect("the sim opens")
}

#[test]
fn a_guarded_move_stops_within_a_fifth_of_a_millimetre_of_first_contact() {
    let mut cell = cell_with(Vec::new(), 1);
    cell.prepare(&[]).expect("prepares");
    // Pads 10 mm below the TCP: they touch the table when the TCP is at 10 mm.
    cell.move_to(&down_at(0.3, 0.2, 0.03), 0.1, &CancelToken::new())
        .expect("moves");
    let outcome = cell
        .guarded_move(
            &GuardedMove {
                direction: -Vector3::z_axis(),
                travel: 0.05,
                speed: 0.005,
                stop: StopCondition::ForceAbove { newtons: 0.4 },
            },
            &CancelToken::new(),
        )
        .expect("no fault");
    let GuardedOutcome::Contact {
        base_from_tool,
        wrench,
        ..
    } = outcome
    else {
        panic!("the table is there: {outcome:?}");
    };
    let error = (base_from_tool.translation.z - 0.01).abs();
    assert!(error < 0.2e-3, "stopped {error} m from first contact");
    assert!(wrench.force.norm() > 0.4);
}

#[test]
fn a_guarded_move_into_free_space_reports_no_contact() {
    let mut cell = cell_with(Vec::new(), 2);
    cell.prepare(&[]).expect("prepares");
    cell.move_to(&down_at(0.3, 0.2, 0.2), 0.1, &CancelToken::new())
        .expect("moves");
    let outcome = cell
        .guarded_move(
            &GuardedMove {
                direction: -Vector3::z_axis(),
                travel: 0.02,
                speed: 0.01,
                stop: StopCondition::ForceAbove { newtons: 0.4 },
            },
            &CancelToken::new(),
        )
        .expect("no fault");
    assert!(
        matches!(outcome, GuardedOutcome::NoContact { .. }),
        "{outcome:?}"
    );
}

#[test]
fn closing_on_a_turned_box_aligns_it_and_reads_its_width() {
    let placement = PlacementDescription {
        part: "b".to_string(),
        xy_m: [0.5, 0.0],
        yaw_deg: 30.0,
        sigma_xy_m: 0.0,
        sigma_yaw_deg: 0.0,
    };
    let mut cell = cell_with(vec![placement], 3);
    cell.prepare(&[block("b", false)]).expect("prepares");
    // Above the box first, then straight down around it.
    cell.move_to(&down_at(0.5, 0.0, 0.2), 0.1, &CancelToken::new())
        .expect("moves");
    cell.move_to(&down_at(0.5, 0.0, 0.03), 0.05, &CancelToken::new())
        .expect("moves");
    let grip = cell.close_gripper(0.03, 30.0).expect("no fault");
    let GripOutcome::Holding { width } = grip else {
        panic!("the box is between the pads: {grip:?}");
    };
    assert!((width - 0.02).abs() < 1e-3, "width {width}");
    let held = cell
        .truth()
        .and_then(|t| t.part_in_gripper("b"))
        .expect("held");
    // The box's short side (x) now lies along the closing axis.
    let axis = held.rotation * Vector3::x();
    assert!(axis.x.abs() > 0.9999, "box x in the gripper: {axis}");
    assert!(
        held.translation.x.abs() < 0.2e-3,
        "off centre {}",
        held.translation.x
    );
}

#[test]
fn runs_are_reproducible_from_the_seed() {
    let observe = |seed: u64| {
        let mut cell = cell_with(Vec::new(), seed);
        cell.prepare(&[block("obj1", true)]).expect("prepares");
        let seen = cell
            .observe("camera", &block("obj1", true), None)
            .expect("sees it");
        let truth = cell
            .truth()
            .and_then(|t| t.part_in_base("obj1"))
            .expect("truth");
        let Observation::Pose {
            camera_from_part, ..
        } = seen
        else {
            panic!("a pose estimate");
        };
        (camera_from_part, truth)
    };
    assert_eq!(observe(7), observe(7));
    assert_ne!(observe(7).1, observe(8).1);
}

#[test]
fn located_beliefs_in_the_sim_are_honest() {
    // The truth's NEES under the located belief averages its 6 degrees of
    // freedom, and the truth lies in the 95 % region (χ²₆ ≤ 12.59) as often
    // as it should: over 200 seeded runs.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/perception.task");
    let source = std::fs::read_to_string(&path).expect("task");
    let compiled = sigmatask::compile(&source, Some(&path));
    let task = compiled.task.expect("checks");
    let (mut total, mut inside, mut count) = (0.0, 0, 0);
    for seed in 0..200 {
        let mut cell = sigmatask::cell::open(&compiled.cell, seed).expect("opens");
        let config = sigmatask::exec::ExecConfig {
            seed,
            ..Default::default()
        };
        let trace = sigmatask::exec::run(&task, &compiled.cell, &mut cell, &config).expect("runs");
        for part in ["obj1", "obj2"] {
            let record = &trace.steps[1].parts[part];
            let nees = record.nees.expect("the sim knows the truth");
            assert_eq!(record.nees_dof, Some(6));
            total += nees;
            inside += usize::from(nees <= 12.59);
            count += 1;
        }
    }
    let mean = total / count as f64;
    let rate = inside as f64 / count as f64;
    println!(
        "mean NEES {mean:.2} over {count} beliefs; inside the 95 % region {:.1} %",
        rate * 100.0
    );
    assert!((mean - 6.0).abs() < 0.6, "mean NEES {mean}");
    assert!((0.90..=0.98).contains(&rate), "coverage {rate}");
}

#[path = "common/search.rs"]
mod search;

#[test]
fn a_spiral_pressed_onto_the_pin_finds_the_hole() {
    // 1.5 mm off, beyond the 0.5 mm clearance: the part rests on the pin
    // until the spiral brings the hole over it.
    let (mut cell, pin) = search::pressed_on_the_pin(1.5e-3, 11);
    let start = cell.now();
    let outcome = search::search(
        cell.as_mut(),
        search::spiral([pin[0], pin[1] + 1.5e-3], 0.5e-3, 3e-3),
        5.0,
        60.0,
    );
    let sigmatask::cell::PathOutcome::Stopped {
        reason,
        base_from_tool,
        ..
    } = outcome
    else {
        panic!("the hole is within the spiral: {outcome:?}");
    };
    assert!(
        matches!(reason, sigmatask::cell::StopReason::DepthDrop { .. }),
        "{reason:?}"
    );
    let lateral = ((base_from_tool.translation.x - pin[0]).powi(2)
        + (base_from_tool.translation.y - pin[1]).powi(2))
    .sqrt();
    assert!(lateral < 0.6e-3, "found {lateral} m from the pin axis");
    println!("found after {:.1} s of cell time", cell.now() - start);
}

/// Distance of a point (part frame) from the surface of a centred box.
fn box_distance(p: &nalgebra::Point3<f64>, half: &Vector3<f64>) -> f64 {
    let q = p.coords.abs() - half;
    let outside = q.map(|v| v.max(0.0)).norm();
    let inside = q.max().min(0.0);
    outside + inside.abs()
}

fn cloud_of(focal_sigma: f64, seed: u64) -> (Vec<nalgebra::Point3<f64>>, Isometry3<f64>) {
    let mut description = CellDescription::builtin();
    description.cameras[0].cloud = Some(sigmatask::cell::description::CloudDescription {
        resolution_px: [1280, 1024],
        focal_px: [1000.0, 1000.0],
        principal_px: [640.0, 512.0],
        focal_sigma_px: [focal_sigma, focal_sigma],
        principal_sigma_px: [0.0, 0.0],
        depth_sigma_m: 0.3e-3,
        stride_px: 3,
    });
    let mut cell = sigmatask::cell::open(&description, seed).expect("opens");
    cell.prepare(&[block("obj2", false)]).expect("prepares");
    let seen = cell
        .observe("camera", &block("obj2", false), None)
        .expect("sees");
    let Observation::PointCloud {
        points_in_camera, ..
    } = seen
    else {
        panic!("a point cloud");
    };
    // The true camera pose is the described one up to its hand-eye error;
    // compare in the camera frame through the true part pose seen from the
    // described camera, which the error only shifts rigidly.
    let truth = cell.truth().expect("truth");
    let camera = truth.camera_in_base("camera").expect("camera");
    let part = truth.part_in_base("obj2").expect("part");
    (points_in_camera, camera.inverse() * part)
}

#[test]
fn a_point_cloud_lies_on_the_seen_faces_within_its_depth_noise() {
    let half = Vector3::new(0.01, 0.025, 0.055);
    let (points, camera_from_part) = cloud_of(0.0, 5);
    assert!(points.len() > 200, "{} points", points.len());
    let in_part: Vec<_> = points
        .iter()
        .map(|p| camera_from_part.inverse() * p)
        .collect();
    let rms = (in_part
        .iter()
        .map(|p| box_distance(p, &half).powi(2))
        .sum::<f64>()
        / in_part.len() as f64)
        .sqrt();
    // Depth σ 0.3 mm at 1 m, about 0.14 mm at 0.68 m; along oblique rays
    // the distance to the face is smaller still.
    assert!(rms < 0.2e-3, "rms {rms}");
    // At least two faces are seen (the top and the one facing the camera).
    let top = in_part
        .iter()
        .filter(|p| (p.z - half.z).abs() < 1e-3)
        .count();
    let side = in_part
        .iter()
        .filter(|p| (p.x - half.x).abs() < 1e-3)
        .count();
    assert!(top > 20 && side > 20, "top {top}, side {side}");
    // A miscalibrated focal length (σ 10 px) distorts the cloud well
    // beyond its noise: what the registration's Monte Carlo accounts for.
    let worst = (0..6)
        .map(|seed| {
            let (points, camera_from_part) = cloud_of(10.0, seed);
            let d: Vec<f64> = points
                .iter()
                .map(|p| box_distance(&(camera_from_part.inverse() * p), &half))
                .collect();
            (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt()
        })
        .fold(0.0, f64::max);
    println!(
        "point cloud: {} points, {top} on the top face, {side} on the side; RMS distance to the true surface {:.3} mm, {:.3} mm at worst with a 10 px focal error",
        points.len(),
        rms * 1e3,
        worst * 1e3
    );
    assert!(worst > 2.0 * rms, "miscalibrated rms {worst} vs {rms}");
}

#[test]
fn a_token_cancelled_from_another_thread_stops_a_compliant_path() {
    // Pressed onto the pin 1.5 mm off, a spiral whose end is a minute of
    // cell time away; another thread cancels after 200 ms of wall time.
    let (mut cell, pin) = search::pressed_on_the_pin(1.5e-3, 11);
    let far = search::spiral([pin[0] + 0.02, pin[1] + 0.02], 0.5e-3, 6e-3);
    let path = sigmatask::cell::CompliantPath {
        waypoints_in_base: far,
        speed: 0.002,
        press_force: 5.0,
        press_axis: -Vector3::z_axis(),
    };
    let stop = StopCondition::Timeout { seconds: 600.0 };
    let cancel = CancelToken::new();
    let canceller = {
        let cancel = cancel.clone();
        std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(200));
            cancel.cancel();
        })
    };
    let (wall, cell_start) = (std::time::Instant::now(), cell.now());
    let outcome = cell.follow_compliant(&path, &stop, &cancel);
    let (wall, cell_time) = (wall.elapsed().as_secs_f64(), cell.now() - cell_start);
    canceller.join().expect("the canceller ends");
    assert_eq!(outcome, Err(sigmatask::cell::CellError::Cancelled));
    // It stopped soon after the cancel, not at the path's end, and the
    // cell still answers: a cancelled motion is no fault of the cell.
    assert!(wall < 5.0, "{wall} s of wall time");
    assert!(cell_time < 60.0, "{cell_time} s of cell time");
    assert!(cell.tool_pose().is_ok());
    // A motion given a cancelled token does not start.
    let moved = cell.move_to(&down_at(0.5, 0.0, 0.3), 0.1, &cancel);
    assert_eq!(moved, Err(sigmatask::cell::CellError::Cancelled));
}
