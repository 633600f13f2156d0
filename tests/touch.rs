//! Touch localization against synthetic touches of a known box and of a
//! mesh (the hexagonal prism of `tasks/parts/`): the planner's touches, read
//! from the true pose with the model's noise, and the Scaling Series'
//! posterior judged against the truth (accuracy, NEES of the full 6 × 6
//! covariance, robustness to a wrong contact); the mesh model of a box
//! against the box's closed form. The statistics of `touch localize` in the
//! simulated cell (200 seeds of a box, 100 of a free mesh part) run in a
//! release build only (CI's release stage; `cargo test --release --test
//! touch`).

use nalgebra::{Isometry3, Matrix6, Point3, Translation3, Unit, UnitQuaternion, Vector3, Vector6};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use sigmatask::belief::CorrelatedPose;
use sigmatask::estimate::touch::{
    ProximityModel, ScalingSeries, TouchMesh, TouchReading, TouchSession, TouchSetting, TouchShape,
    localize_from,
};
use sigmatask::geometry::mesh::Mesh;
use sigmatask::geometry::stl;
use std::sync::Arc;

const HALF: [f64; 3] = [0.03, 0.02, 0.015];

fn model() -> ProximityModel {
    ProximityModel {
        shape: TouchShape::Box(Vector3::from(HALF)),
        tip_radius: 0.003,
        sigma_position: 5e-5,
        sigma_normal: 0.08,
        outlier_distance: 5.0,
    }
}

/// The signed distance from a point to the box (part frame).
fn box_sdf(p: &Vector3<f64>) -> f64 {
    let q = Vector3::new(
        p.x.abs() - HALF[0],
        p.y.abs() - HALF[1],
        p.z.abs() - HALF[2],
    );
    let outside = Vector3::new(q.x.max(0.0), q.y.max(0.0), q.z.max(0.0)).norm();
    outside + q.x.max(q.y).max(q.z).min(0.0)
}

fn normal(rng: &mut StdRng) -> Vector3<f64> {
    Vector3::new(
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
    )
}

/// What the probe reads touching the true box along a planned line: the
/// tip's centre where the sphere first meets the box, and the surface
/// normal there, both with the model's noise.
fn read(
    solid: &Solid,
    truth: &Isometry3<f64>,
    start: &Point3<f64>,
    direction: &Vector3<f64>,
    travel: f64,
    rng: &mut StdRng,
) -> TouchReading {
    let m = &solid.model;
    let box_sdf = &solid.sdf;
    let inverse = truth.inverse();
    let gap = |s: f64| box_sdf(&(inverse * (start + direction * s)).coords) - m.tip_radius;
    if gap(travel) > 0.0 {
        // The sphere's closest approach is at the end only if it never
        // crosses; march to be sure.
        let steps = 400;
        if (0..=steps).all(|i| gap(travel * i as f64 / steps as f64) > 0.0) {
            return TouchReading::Miss {
                from: *start,
                to: start + direction * travel,
            };
        }
    }
    let steps = 400;
    let mut hi = travel;
    for i in 0..=steps {
        let s = travel * i as f64 / steps as f64;
        if gap(s) <= 0.0 {
            hi = s;
            break;
        }
    }
    let mut lo = (hi - travel / steps as f64).max(0.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if gap(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let centre = start + direction * hi;
    let local = (inverse * centre).coords;
    let e = 1e-7;
    let grad = Vector3::new(
        box_sdf(&(local + Vector3::x() * e)) - box_sdf(&(local - Vector3::x() * e)),
        box_sdf(&(local + Vector3::y() * e)) - box_sdf(&(local - Vector3::y() * e)),
        box_sdf(&(local + Vector3::z() * e)) - box_sdf(&(local - Vector3::z() * e)),
    );
    let n_true = truth.rotation * grad.normalize();
    let noisy_centre = centre + normal(rng) * m.sigma_position / 3f64.sqrt() * 3f64.sqrt();
    let tilt = normal(rng) * m.sigma_normal / 2f64.sqrt();
    let tilt = tilt - n_true * n_true.dot(&tilt);
    TouchReading::Contact {
        centre: noisy_centre,
        normal: Unit::new_normalize(n_true + tilt),
    }
}

struct Run {
    translation_error: f64,
    rotation_error: f64,
    nees: f64,
    outliers: usize,
    contradictory: bool,
}

fn prior_cov() -> Matrix6<f64> {
    let s = Vector6::new(
        5f64.to_radians(),
        5f64.to_radians(),
        5f64.to_radians(),
        5e-3,
        5e-3,
        5e-3,
    );
    Matrix6::from_diagonal(&s.component_mul(&s))
}

/// A signed distance (part frame, m).
type Sdf = Box<dyn Fn(&Vector3<f64>) -> f64 + Sync>;

/// A solid touched: its model and its true signed distance (part frame).
struct Solid {
    model: ProximityModel,
    sdf: Sdf,
    /// Its frame's height above the table when it stands on it (m).
    height: f64,
}

fn the_box() -> Solid {
    Solid {
        model: model(),
        sdf: Box::new(box_sdf),
        height: HALF[2],
    }
}

fn read_part(name: &str) -> Mesh {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tasks/parts/").to_string() + name;
    let bytes = std::fs::read(&path).expect("the example part");
    Mesh::from_facets(&stl::parse(&bytes).expect("STL"), 1e-3).expect("a solid")
}

/// The hexagonal prism (40 mm across flats, 60 mm tall, its frame at its
/// centre) as a mesh, touched by the cells' default probe (σ_p 10 µm): its
/// turn about its axis is seen only by touches off the middle of a flat
/// (at most about 8 mm of its 23 mm), so at the box's 50 µm a 0.5° bound
/// is out of reach of six touches (the posterior's σ(rz) is 0.5°).
fn the_hexagon() -> Solid {
    let mesh = Arc::new(read_part("hex_bore.stl"));
    let truth = mesh.clone();
    Solid {
        model: ProximityModel {
            shape: TouchShape::Mesh(Arc::new(TouchMesh::new(mesh))),
            sigma_position: 10e-6,
            ..model()
        },
        sdf: Box::new(move |p| truth.signed_distance(p).0),
        height: 0.03,
    }
}

/// One seeded run on the box.
fn run(seed: u64, touches: usize, corrupt: Option<usize>) -> Run {
    run_on(&the_box(), seed, touches, corrupt)
}

/// One seeded run: a true pose drawn from the 5 mm / 5° prior, `touches`
/// planned and read, `corrupt` (if any) replaced by a contact 10 mm off.
fn run_on(solid: &Solid, seed: u64, touches: usize, corrupt: Option<usize>) -> Run {
    let mut rng = StdRng::seed_from_u64(seed);
    let nominal = Isometry3::from_parts(
        Translation3::new(0.5, 0.1, solid.height),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
    );
    let prior = CorrelatedPose::new(nominal, prior_cov()).unwrap();
    let truth = prior.sample(1, &mut rng)[0];
    let setting = TouchSetting {
        model: solid.model.clone(),
        keepouts: vec![],
        table_z: -1.0,
        reach: 1.0,
        clearance: 3e-3,
        stand_out: 0.0,
    };
    let mut session = TouchSession::new(prior.clone(), setting, touches);
    let mut k = 0;
    while let Some(plan) = session.next_plan() {
        let mut reading = read(
            solid,
            &truth,
            &plan.start,
            &plan.direction.into_inner(),
            plan.travel,
            &mut rng,
        );
        if corrupt == Some(k) {
            if let TouchReading::Contact { centre, normal } = reading {
                reading = TouchReading::Contact {
                    centre: centre - plan.direction.into_inner() * 0.01,
                    normal,
                };
            }
        }
        session.record(plan, reading);
        k += 1;
    }
    let readings = session.readings().to_vec();
    let hint = *session.belief().mean();
    let estimate = localize_from(
        &prior,
        &readings,
        &solid.model,
        &ScalingSeries::default(),
        &[hint],
        &mut rng,
    )
    .expect("estimate");
    let mean = estimate.gaussian.mean();
    let rot = sigmatask::belief::so3::log(&(truth.rotation * mean.rotation.inverse()));
    let trans = truth.translation.vector - mean.translation.vector;
    let d = Vector6::new(rot.x, rot.y, rot.z, trans.x, trans.y, trans.z);
    let nees = (d.transpose() * estimate.gaussian.cov().try_inverse().unwrap() * d)[0];
    Run {
        translation_error: trans.norm(),
        rotation_error: rot.norm(),
        nees,
        outliers: estimate.outliers(),
        contradictory: estimate.is_contradictory(),
    }
}

fn summary(runs: &[Run]) -> (f64, f64, f64, f64) {
    let n = runs.len() as f64;
    let within = runs
        .iter()
        .filter(|r| r.translation_error <= 0.5e-3 && r.rotation_error <= 0.5f64.to_radians())
        .count() as f64
        / n;
    let mean_nees = runs.iter().map(|r| r.nees).sum::<f64>() / n;
    let inside = runs.iter().filter(|r| r.nees <= 12.59).count() as f64 / n;
    let worst = runs.iter().map(|r| r.translation_error).fold(0.0, f64::max);
    (within, mean_nees, inside, worst)
}

#[test]
fn six_planned_touches_localize_a_box_honestly() {
    let runs: Vec<Run> = (0..100u64)
        .into_par_iter()
        .map(|s| run(s, 6, None))
        .collect();
    let (within, nees, inside, worst) = summary(&runs);
    for (i, r) in runs.iter().enumerate() {
        if r.rotation_error > 0.5f64.to_radians() {
            println!(
                "seed {i}: rotation error {:.3}°, NEES {:.1}",
                r.rotation_error.to_degrees(),
                r.nees
            );
        }
    }
    println!(
        "6 touches, 100 seeds: {:.0} % within 0.5 mm / 0.5°, worst {:.3} mm, mean NEES {nees:.2} (dof 6), {:.0} % inside the 95 % region",
        within * 100.0,
        worst * 1e3,
        inside * 100.0
    );
    assert!(within >= 0.95, "{within}");
    assert!((nees - 6.0).abs() < 1.0, "{nees}");
    assert!((0.90..=0.99).contains(&inside), "{inside}");
}

#[test]
fn six_planned_touches_localize_a_mesh_honestly() {
    // The hexagonal prism: touches planned on its planar faces (sides and
    // top), readings judged against its triangles through the BVH.
    let solid = the_hexagon();
    let runs: Vec<Run> = (0..60u64)
        .into_par_iter()
        .map(|s| run_on(&solid, 2000 + s, 6, None))
        .collect();
    let (within, nees, inside, worst) = summary(&runs);
    println!(
        "hexagon, 6 touches, 60 seeds: {:.0} % within 0.5 mm / 0.5°, worst {:.3} mm, mean NEES {nees:.2} (dof 6), {:.0} % inside the 95 % region",
        within * 100.0,
        worst * 1e3,
        inside * 100.0
    );
    assert!(within >= 0.95, "{within}");
    // The mean of 60 χ²₆ is 6 ± 0.45: within 2σ. Seed 2003 once owned it
    // (a NEES of some 3·10⁴, 2.2° off): a touch planned from a belief a
    // miss had misled started with the tip already against the part, and
    // its contact at the start was read as the surface one radius away.
    // It is now a one-sided reading (`TouchReading::AtStart`).
    assert!((5.1..=6.9).contains(&nees), "mean NEES {nees}");
    assert!((0.88..=1.0).contains(&inside), "{inside}");
}

/// A box written as a mesh: its model reads every contact on a face and
/// every miss as the box's closed form does.
#[test]
fn the_mesh_model_of_a_box_is_the_box_model() {
    let facets = stl::box_facets(&Vector3::from(HALF));
    let mesh = Arc::new(Mesh::from_facets(&facets, 1.0).expect("a box"));
    let boxed = model();
    let meshed = ProximityModel {
        shape: TouchShape::Mesh(Arc::new(TouchMesh::new(mesh))),
        ..model()
    };
    assert_eq!(meshed.shape.face_count(), 6);
    let mut rng = StdRng::seed_from_u64(5);
    for _ in 0..300 {
        // A reading on a face, at least 5 mm inside its edges, then judged
        // at a pose 1 mm / 1° off.
        let f = (rng.random::<u32>() % 6) as usize;
        let (axis, sign) = (f / 2, if f % 2 == 0 { 1.0 } else { -1.0 });
        let mut p = Vector3::zeros();
        for i in 0..3 {
            let u: f64 = rng.random::<f64>() * 2.0 - 1.0;
            p[i] = u * (HALF[i] - 0.005);
        }
        p[axis] = sign * (HALF[axis] + boxed.tip_radius);
        let mut n = Vector3::zeros();
        n[axis] = sign;
        let reading = TouchReading::Contact {
            centre: Point3::from(p),
            normal: Unit::new_normalize(n + normal(&mut rng) * 0.02),
        };
        let xi = normal(&mut rng);
        let pose = Isometry3::from_parts(
            Translation3::from(normal(&mut rng) * 1e-3),
            UnitQuaternion::from_scaled_axis(xi * 1f64.to_radians()),
        );
        let (a, b) = (
            boxed.log_likelihood(&pose, &[reading], 1.0),
            meshed.log_likelihood(&pose, &[reading], 1.0),
        );
        assert!((a - b).abs() < 1e-6 * (1.0 + a.abs()), "{a} against {b}");
        // A miss through the box's side, and one past it.
        let from = Point3::from(p + n * 0.01);
        let to = Point3::from(p - n * 0.004);
        let (a, b) = (
            boxed.miss_depth(&pose, &from, &to),
            meshed.miss_depth(&pose, &from, &to),
        );
        assert!((a - b).abs() < 1e-6, "miss depth {a} against {b}");
        // A touch against the part at its start, pressed in 1 mm or
        // standing 1 mm short.
        for off in [-1e-3, 1e-3] {
            let c = Point3::from(p + n * off);
            let (a, b) = (
                boxed.beyond_reach(&pose, &c),
                meshed.beyond_reach(&pose, &c),
            );
            assert!((a - b).abs() < 1e-9, "beyond reach {a} against {b}");
        }
    }
}

/// On a mesh the likelihood does not look for a surface beyond where a
/// reading's term is the outlier's: its value is the exact one to the bit,
/// at poses near and far and at every temper the series uses.
#[test]
fn the_likelihood_on_a_mesh_is_exact_though_it_skips_far_surfaces() {
    let model = the_hexagon().model;
    let cap = model.outlier_distance * model.outlier_distance;
    let mut rng = StdRng::seed_from_u64(11);
    let (mut near, mut far) = (0, 0);
    for _ in 0..400 {
        // A contact on the top, a flat or the bore's wall (with its
        // normal), judged at a pose up to some millimetres and degrees off.
        let angle = rng.random::<f64>() * std::f64::consts::TAU;
        let (p, n) = match rng.random::<u32>() % 3 {
            0 => (Vector3::new(0.01, -0.005, 0.03), Vector3::z()),
            1 => {
                let n = Vector3::new(angle.cos(), angle.sin(), 0.0);
                (n * 0.0225 + Vector3::z() * -0.02, -n)
            }
            _ => {
                let a = (angle / std::f64::consts::FRAC_PI_3).floor() * std::f64::consts::FRAC_PI_3
                    + std::f64::consts::FRAC_PI_6;
                let n = Vector3::new(a.cos(), a.sin(), 0.0);
                (n * 0.02 + Vector3::z() * 0.01, n)
            }
        };
        let centre = Point3::from(p + n * model.tip_radius);
        let read_normal = Unit::new_normalize(n + normal(&mut rng) * 0.05);
        let reading = TouchReading::Contact {
            centre,
            normal: read_normal,
        };
        let scale = [1e-5, 1e-4, 1e-3, 5e-3][(rng.random::<u32>() % 4) as usize];
        let pose = Isometry3::from_parts(
            Translation3::from(normal(&mut rng) * scale),
            UnitQuaternion::from_scaled_axis(normal(&mut rng) * (scale * 10.0)),
        );
        for tau in [1.0, 30.0, 1e4] {
            let (_, d2) = model.contact_distance2(&pose, &centre, &read_normal);
            let (a, b) = (-d2 / (2.0 * tau), -cap / (2.0 * tau));
            let m = a.max(b);
            let want = m + ((a - m).exp() + (b - m).exp()).ln();
            let got = model.log_likelihood(&pose, &[reading], tau);
            assert_eq!(got.to_bits(), want.to_bits(), "D² {d2} at τ {tau}");
            if d2 > cap + 76.0 * tau {
                far += 1;
            } else {
                near += 1;
            }
        }
    }
    // Both ways are taken: surfaces skipped and surfaces found.
    assert!(near > 200 && far > 200, "near {near}, far {far}");
}

/// One contact 10 mm off among twelve, at each position in turn: it is
/// outvoted (the estimate within tolerance), or the touches are reported
/// contradictory, or at worst the belief is broad enough to hold the
/// truth. What must never happen: a confident belief that is wrong.
#[test]
fn a_wrong_contact_is_outvoted_or_reported() {
    let runs: Vec<Run> = (0..48u64)
        .into_par_iter()
        .map(|s| run(1000 + s, 12, Some((s % 12) as usize)))
        .collect();
    let ok = |r: &Run| r.translation_error <= 0.5e-3 && r.rotation_error <= 0.5f64.to_radians();
    let outvoted = runs.iter().filter(|r| ok(r)).count();
    let reported = runs.iter().filter(|r| !ok(r) && r.contradictory).count();
    let broad = runs
        .iter()
        .filter(|r| !ok(r) && !r.contradictory && r.nees <= 12.59)
        .count();
    let wrong = runs.len() - outvoted - reported - broad;
    let late = runs
        .iter()
        .enumerate()
        .filter(|(i, r)| i % 12 >= 6 && ok(r))
        .count();
    for (i, r) in runs.iter().enumerate().filter(|(_, r)| !ok(r)) {
        println!(
            "seed {i} (touch {} wrong): errors {:.3} mm {:.3}°, NEES {:.1}, outliers {}",
            i % 12 + 1,
            r.translation_error * 1e3,
            r.rotation_error.to_degrees(),
            r.nees,
            r.outliers
        );
    }
    println!(
        "12 touches, one 10 mm off, 48 seeds: outvoted {outvoted}, reported contradictory {reported}, broad but honest {broad}, confidently wrong {wrong}; outvoted when it is touch 7–12: {late} of 24"
    );
    assert_eq!(wrong, 0);
    assert_eq!(late, 24);
}

#[path = "common/runs.rs"]
mod runs;

/// Each trace's touch (its second step, which must have succeeded) against
/// the truth.
fn touch_runs(traces: &[sigmatask::exec::Trace]) -> Vec<Run> {
    traces
        .iter()
        .map(|trace| {
            let step = &trace.steps[1];
            assert!(
                step.outcome.is_ok(),
                "seed {}: {:?}",
                trace.seed,
                step.outcome
            );
            let d = step.details.touch().expect("a touch");
            Run {
                translation_error: d.true_error_m.expect("truth"),
                rotation_error: d.true_error_rad.expect("truth"),
                nees: d.true_nees.expect("truth"),
                outliers: 0,
                contradictory: false,
            }
        })
        .collect()
}

/// The `touch localize` step in the simulated cell over 200 seeds, from
/// the rough camera's 5 mm / 5° belief: accuracy against the truth and
/// honesty of the full 6 × 6 covariance.
#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "run in release (CI's release stage): 200 seeds of the sim"
)]
fn touch_localize_in_the_sim_is_accurate_and_honest() {
    let traces = runs::traces("tests/data/exec/touch.task", None, 200);
    let series = traces
        .iter()
        .filter(|t| t.steps[1].details.touch().and_then(|d| d.series_mode) == Some(true))
        .count();
    let rivals = traces
        .iter()
        .filter(|t| {
            t.steps[1]
                .details
                .touch()
                .and_then(|d| d.rival_nats)
                .is_some_and(|g| g < 3.0)
        })
        .count();
    println!(
        "the series' own mode won in {series} of 200 (else the planner's); a rival pose within 3 nats in {rivals}"
    );
    let runs = touch_runs(&traces);
    for (seed, r) in runs.iter().enumerate() {
        if r.translation_error > 0.5e-3 || r.rotation_error > 0.5f64.to_radians() {
            println!(
                "seed {seed}: error {:.3} mm / {:.3}°, NEES {:.1}",
                r.translation_error * 1e3,
                r.rotation_error.to_degrees(),
                r.nees
            );
        }
    }
    let mut sorted: Vec<f64> = runs.iter().map(|r| r.nees).collect();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let (within, nees, inside, worst) = summary(&runs);
    let worst_rot = runs.iter().map(|r| r.rotation_error).fold(0.0, f64::max);
    println!(
        "sim, 200 seeds: {:.1} % within 0.5 mm / 0.5°, worst {:.3} mm / {:.3}°, mean NEES {nees:.2}, median {median:.2} (dof 6: 5.35), {:.1} % inside the 95 % region",
        within * 100.0,
        worst * 1e3,
        worst_rot.to_degrees(),
        inside * 100.0
    );
    assert!(within >= 0.95, "{within}");
    assert!((0.90..=0.98).contains(&inside), "{inside}");
    // The median, which one failed run cannot move: χ²₆'s is 5.35.
    assert!((median - 5.35).abs() <= 1.0, "{median}");
}

/// The `touch localize` step on the free hexagonal prism of
/// `tests/data/exec/touch_mesh.task` in the simulated cell, over 100 seeds:
/// the prism is not clamped and slides some 20 µm under the probe, which
/// the cell's `free_part_sigma_m` widens each touch for. Over these seeds
/// the mean NEES is 5.93 with it (95 % inside) and 7.44 without it. The
/// band is 2σ of a mean of 100 χ²₆ (σ 0.35).
#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "run in release (CI's release stage): 100 seeds of the sim"
)]
fn touch_localize_of_a_free_mesh_part_in_the_sim_is_honest() {
    let traces = runs::traces("tests/data/exec/touch_mesh.task", None, 100);
    for trace in &traces {
        assert!(
            trace.steps[1]
                .approximations
                .iter()
                .any(|a| a.contains("is not clamped")),
            "seed {}: the widening is in the trace",
            trace.seed
        );
    }
    let runs = touch_runs(&traces);
    let (within, nees, inside, worst) = summary(&runs);
    println!(
        "free prism, 100 seeds: {:.0} % within 0.5 mm / 0.5°, worst {:.3} mm, mean NEES {nees:.2} (dof 6), {:.0} % inside the 95 % region",
        within * 100.0,
        worst * 1e3,
        inside * 100.0
    );
    assert_eq!(within, 1.0);
    assert!((5.31..=6.69).contains(&nees), "{nees}");
    assert!((0.90..=0.98).contains(&inside), "{inside}");
}
