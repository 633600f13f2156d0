//! `insert pin A.F onto B.F`: find the hole with a compliant search whose
//! pattern is fitted to the belief of where the held feature lies relative
//! to the target's, then push the part home.
//!
//! 1. **Plan.** The tool pose that puts the held feature on the target
//!    feature's axis, at the beliefs' means, its axis turned parallel.
//! 2. **Belief of the offset.** Samples of the held feature's offset from
//!    the target feature in the target's plane, each from a draw of the held
//!    belief (particles or Gaussian, gripper frame), the robot's
//!    positioning error and the target's belief: exact in distribution, so
//!    a non-Gaussian held belief is covered honestly.
//! 3. **Region and pattern.** The minimum-area ellipse enclosing the
//!    `coverage` mass of the samples (clarabel), the circular or elliptical
//!    pattern of spacing `pitch` inside it (default `[search] spacing_ratio`
//!    × the radial clearance), with its predicted expected time and the
//!    lower bound, both for the cell's effective capture width
//!    (`[search] capture_ratio` × the clearance).
//! 4. **Motion.** Lift clear, move above, descend to contact (guarded),
//!    follow the pattern pressing with `force` until the depth drops (the
//!    hole is found) or the path or `timeout` runs out (a pattern passed
//!    without a drop is followed once more, half a spacing across), then
//!    push to depth with the wrist re-centred where the hand is.

use super::steps::StepResult;
use super::store::{CameraLink, PartBelief, Representation};
use super::trace::{PoseRecord, StepOutcome};
use super::{Context, ExecError};
use crate::cell::{
    CancelToken, CompliantPath, FeatureGeometry, FeatureShape, GuardedMove, GuardedOutcome,
    PathOutcome, StopCondition, StopReason,
};
use crate::check::{Insert, Spiral};
use crate::search::pattern::lower_bound_length;
use crate::search::region::coverage_region;
use crate::search::{Ellipse, Pattern};
use nalgebra::{Isometry3, Matrix2, Point3, Translation3, Unit, UnitQuaternion, Vector2, Vector3};
use serde_json::json;

/// Samples of the offset belief.
const OFFSET_SAMPLES: usize = 2000;
/// The held feature starts this far above the target feature, plus 3σ of
/// the height offset (m).
const APPROACH_GAP: f64 = 0.005;
/// How far above everything the held part travels (m).
const TRAVEL_CLEARANCE: f64 = 0.02;
/// Guarded approach: speed (m/s) and the force that means contact (N).
const APPROACH_SPEED: f64 = 0.005;
const CONTACT_FORCE: f64 = 2.0;
/// The depth drop that means the hole is found (m). SIMULATION.md's 0.4 mm
/// also fires when the hole's rim settles on the pin's rounded edge (up to
/// 0.5 mm measured, 0.56 mm off the axis at 0.5 mm clearance), and the push
/// then jams; a hole found drops many millimetres within milliseconds.
const DEPTH_DROP: f64 = 1.0e-3;
/// A lateral catch: the force, as a share of the cell's limit, at which the
/// press lifts off (how many times before giving up), and how far (m).
const CATCH_FRACTION: f64 = 0.75;
const MAX_CATCHES: usize = 20;
const LIFT_OFF: f64 = 1e-3;
/// Push-in: speed (m/s) and how short of full depth still counts (m).
const PUSH_SPEED: f64 = 0.005;
const DEPTH_TOLERANCE: f64 = 1.5e-3;

/// The point of a feature where pin meets hole: a pin's tip, a hole's
/// mouth; and its outward direction along the part's z.
fn feature_end(feature: &FeatureGeometry) -> (Vector3<f64>, f64) {
    let outward = if feature.position.z >= 0.0 { 1.0 } else { -1.0 };
    match feature.shape {
        FeatureShape::Pin => (
            feature.position + Vector3::z() * outward * feature.length,
            outward,
        ),
        FeatureShape::Hole => (feature.position, outward),
    }
}

/// Draws of a camera's pose, with the camera's name.
type CameraDraws = (String, Vec<Isometry3<f64>>);

/// `n` draws of a belief's poses, with the camera pose each particle was
/// drawn with when the belief keeps them.
fn draws(
    belief: &PartBelief,
    n: usize,
    rng: &mut rand::rngs::StdRng,
) -> (Vec<Isometry3<f64>>, Option<CameraDraws>) {
    match &belief.representation {
        Representation::Gaussian(g) => (g.sample(n, rng).poses().to_vec(), None),
        Representation::Particles(p) => {
            let picks = p.weights().systematic_indices(n, rng);
            let poses = picks.iter().map(|&i| p.poses()[i]).collect();
            let cameras = match &belief.link {
                Some(CameraLink::Drawn {
                    camera,
                    base_from_camera,
                }) if base_from_camera.len() == p.len() => Some((
                    camera.clone(),
                    picks.iter().map(|&i| base_from_camera[i]).collect(),
                )),
                _ => None,
            };
            (poses, cameras)
        }
    }
}

/// The smallest rotation taking unit vector `from` to `to`.
fn turning(from: &Vector3<f64>, to: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(from, to).unwrap_or_else(UnitQuaternion::identity)
}

/// The mass of `samples` within `half_width` of the path `points`.
fn mass_near(samples: &[Vector2<f64>], points: &[Vector2<f64>], half_width: f64) -> f64 {
    if samples.is_empty() {
        return 0.0;
    }
    let r2 = half_width * half_width;
    let near = samples
        .iter()
        .filter(|s| points.iter().any(|p| (*p - **s).norm_squared() <= r2))
        .count();
    near as f64 / samples.len() as f64
}

/// `insert pin …`: see the module documentation.
pub(super) fn insert(ctx: &mut Context<'_>, insert: &Insert) -> Result<StepResult, ExecError> {
    let moving = ctx.geometry[insert.moving].clone();
    let target = ctx.geometry[insert.target].clone();
    let mut result = StepResult::new(vec![moving.name.clone(), target.name.clone()]);
    let Some(pair) = insert.pairs.first() else {
        return Err(ExecError::Internal("an insertion without features".into()));
    };
    if insert.pairs.len() > 2 {
        result.outcome = StepOutcome::NotAvailable {
            what: format!(
                "insertion of {} pins at once (two at most)",
                insert.pairs.len()
            ),
        };
        return Ok(result);
    }
    // A second pair: its features, and the bound of the rotation search.
    let second = match insert.pairs.get(1) {
        Some(p) => match (moving.features.get(p.moving), target.features.get(p.target)) {
            (Some(m), Some(t)) => Some((feature_end(m).0, feature_end(t).0)),
            _ => return Err(ExecError::Internal("a feature index out of range".into())),
        },
        None => None,
    };
    let (Some(moving_feature), Some(target_feature)) = (
        moving.features.get(pair.moving),
        target.features.get(pair.target),
    ) else {
        return Err(ExecError::Internal("a feature index out of range".into()));
    };
    let clearance = match (moving_feature.shape, target_feature.shape) {
        (FeatureShape::Hole, FeatureShape::Pin) => moving_feature.radius - target_feature.radius,
        _ => target_feature.radius - moving_feature.radius,
    };
    let (moving_point, moving_out) = feature_end(moving_feature);
    let (target_point, target_out) = feature_end(target_feature);
    let fit = ctx.config.fit.clone();

    let Some(held) = ctx.store.get(&moving.name).cloned() else {
        return Err(ExecError::Internal(format!(
            "{} has no belief",
            moving.name
        )));
    };
    let Some((_, held_gaussian)) = ctx.store.as_gaussian(&moving.name, &fit, &mut result.log)
    else {
        return Err(ExecError::Internal(format!(
            "{} has no belief",
            moving.name
        )));
    };
    // `as_gaussian` may have replaced particles by their fit; keep them.
    ctx.store.set(&moving.name, held.clone());
    let Some((_, base_from_target)) = ctx.store.as_gaussian(&target.name, &fit, &mut result.log)
    else {
        return Err(ExecError::Internal(format!(
            "{} has no belief",
            target.name
        )));
    };

    let tool = match ctx.cell(|c| c.tool_pose()) {
        Ok(t) => t,
        Err(error) => return Ok(result.fault(error)),
    };

    // 1. The plan, at the means.
    let target_mean = *base_from_target.mean();
    let axis = target_mean.rotation * (Vector3::z() * target_out);
    let held_mean = tool * held_gaussian.mean();
    let opening = held_mean.rotation * (Vector3::z() * moving_out);
    let align = turning(&opening, &(-axis));
    // With two pairs, also turn about the axis so that the line between the
    // held features lies over the line between the target's.
    let align = match &second {
        Some((moving2, target2)) => {
            let flat = |v: Vector3<f64>| v - axis * axis.dot(&v);
            let held_line = flat(align * (held_mean.rotation * (moving2 - moving_point)));
            let target_line = flat(target_mean.rotation * (target2 - target_point));
            let angle = axis
                .dot(&held_line.cross(&target_line))
                .atan2(held_line.dot(&target_line));
            UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), angle) * align
        }
        None => align,
    };
    let rotation = align * tool.rotation;
    let point_now = held_mean * Point3::from(moving_point);
    let point_turned =
        tool.translation.vector + align * (point_now.coords - tool.translation.vector);
    let goal = target_mean * Point3::from(target_point);

    // 2. The offset belief at the planned contact pose (the gap closed).
    let contact_tool = Isometry3::from_parts(
        Translation3::from(tool.translation.vector + (goal.coords - point_turned)),
        rotation,
    );
    let base_from_gripper = ctx.tool_belief(&contact_tool)?;
    let n = OFFSET_SAMPLES;
    let tools = base_from_gripper.sample(n, &mut ctx.rng);
    let (parts, cameras) = draws(&held, n, &mut ctx.rng);
    // Parts the same camera located share its pose error: draw the target
    // with the camera pose each held particle was drawn with.
    let target_link = ctx.store.get(&target.name).and_then(|b| b.link.clone());
    let targets: Vec<Isometry3<f64>> = match (&cameras, target_link) {
        (
            Some((held_camera, cameras)),
            Some(CameraLink::Located {
                camera,
                camera_from_part,
            }),
        ) if *held_camera == camera => {
            result.log.approximations.push(format!(
                "{} and {}: drawn jointly through `{camera}`, whose pose error they share",
                moving.name, target.name
            ));
            let seen = camera_from_part.sample(n, &mut ctx.rng);
            cameras
                .iter()
                .zip(seen.poses())
                .map(|(c, p)| c * p)
                .collect()
        }
        _ => {
            result.log.approximations.push(format!(
                "{} and {}: their beliefs are taken as independent",
                moving.name, target.name
            ));
            base_from_target.sample(n, &mut ctx.rng).poses().to_vec()
        }
    };
    let (mut offsets, mut heights) = (Vec::with_capacity(n), Vec::with_capacity(n));
    // With two pairs: where the second held feature lies from the second
    // target feature once the first pair is aligned.
    let mut misalignments = Vec::new();
    for ((t, g), p) in tools.poses().iter().zip(&targets).zip(&parts) {
        let q = g.inverse() * (t * p * Point3::from(moving_point));
        let d = q.coords - target_point;
        offsets.push(Vector2::new(d.x, d.y));
        heights.push(d.z * target_out);
        if let Some((moving2, target2)) = &second {
            let q2 = g.inverse() * (t * p * Point3::from(*moving2));
            let d2 = q2.coords - target2;
            misalignments.push(Vector2::new(d2.x - d.x, d2.y - d.y));
        }
    }
    let mean: Vector2<f64> = offsets.iter().sum::<Vector2<f64>>() / n as f64;
    let cov = offsets
        .iter()
        .map(|o| (o - mean) * (o - mean).transpose())
        .sum::<Matrix2<f64>>()
        / (n as f64 - 1.0);
    let height_sigma = {
        let h = heights.iter().sum::<f64>() / n as f64;
        (heights.iter().map(|x| (x - h).powi(2)).sum::<f64>() / (n as f64 - 1.0)).sqrt()
    };

    // For the trace only: where the held feature truly is, relative to the
    // target's, at the planned contact pose (estimators never see it).
    let truth = ctx.cell.truth().and_then(|t| {
        let held = t.part_in_gripper(&moving.name)?;
        let b = t.part_in_base(&target.name)?;
        // The held part rides in the hand, which goes where it is sent.
        let at_contact = contact_tool * held;
        let q = b.inverse() * (at_contact * Point3::from(moving_point));
        Some(Vector2::new(q.x - target_point.x, q.y - target_point.y))
    });

    // With two pairs, the pattern searches for the first; the second must
    // then be within its clearance of its hole, over ±kσ of the rotation
    // belief about the first's axis. A wider rotation needs a search about
    // that axis, which this build does not have: said before anything moves.
    let second_pin = if let Some((moving2, target2)) = &second {
        let m = misalignments.len().max(1) as f64;
        let mean2: Vector2<f64> = misalignments.iter().sum::<Vector2<f64>>() / m;
        let cov2 = misalignments
            .iter()
            .map(|o| (o - mean2) * (o - mean2).transpose())
            .sum::<Matrix2<f64>>()
            / (m - 1.0).max(1.0);
        let spacing = (target2 - target_point).xy().norm().max(1e-9);
        let sigma2 = cov2.symmetric_eigenvalues().max().max(0.0).sqrt();
        let k_rot = insert.rotate_bound_sigma.unwrap_or(2.0);
        let reach = mean2.norm() + k_rot * sigma2;
        let true2 = ctx.cell.truth().and_then(|t| {
            let held = t.part_in_gripper(&moving.name)?;
            let b = t.part_in_base(&target.name)?;
            let at_contact = contact_tool * held;
            let q1 = b.inverse() * (at_contact * Point3::from(moving_point));
            let q2 = b.inverse() * (at_contact * Point3::from(*moving2));
            let (d1, d2) = (q1.coords - target_point, q2.coords - target2);
            Some([d2.x - d1.x, d2.y - d1.y])
        });
        let record = json!({
            "misalignment_mean_m": [mean2.x, mean2.y],
            "misalignment_sigma_m": sigma2,
            "rotation_sigma_rad": sigma2 / spacing,
            "rotate_bound_sigma": k_rot,
            "reach_m": reach,
            "true_misalignment_m": true2,
        });
        if reach > clearance {
            result.details = json!({ "second_pin": record });
            result.outcome = StepOutcome::NotAvailable {
                what: format!(
                    "the rotation search about the first pin's axis: with the first pin found, the second lies up to {:.2} mm ({k_rot}σ, rotation σ {:.3}°) from its hole, beyond the {:.2} mm clearance",
                    reach * 1e3,
                    (sigma2 / spacing).to_degrees(),
                    clearance * 1e3
                ),
            };
            return Ok(result);
        }
        result.log.approximations.push(format!(
            "the second pin lies within {:.3} mm ({k_rot}σ) of its hole once the first is found, inside the {:.2} mm clearance: no rotation search is needed",
            reach * 1e3,
            clearance * 1e3
        ));
        Some(record)
    } else {
        None
    };

    // 3. Region and pattern.
    let options = &insert.search;
    let k = options.coverage_sigma;
    let mut details_clip: Option<f64> = None;
    let region = match coverage_region(&offsets, k) {
        Ok(region) => region,
        Err(error) => {
            result.log.approximations.push(format!(
                "the enclosing ellipse could not be fitted ({error}); the {k}σ ellipse of the samples' Gaussian is searched"
            ));
            Ellipse::sigma(mean, &cov, k)
        }
    };
    // Where a drop means the hole: the held part's face must still carry
    // the other feature's end under every hypothesis the pattern tries, or
    // the end slips off the face's edge and the drop is a false find. With
    // the edge `d` from the moving feature and the end's radius `r`, a
    // region within (d + r)/2 of its centre keeps any two hypotheses less
    // than d + r apart.
    let moving_half = moving.size.xy() / 2.0;
    let (edge_x, edge_y) = (
        moving_half.x - moving_feature.position.x.abs(),
        moving_half.y - moving_feature.position.y.abs(),
    );
    let end_radius = target_feature.radius.min(moving_feature.radius);
    let relative_yaw = {
        let r = (target_mean.rotation.inverse() * held_mean.rotation).to_rotation_matrix();
        r[(1, 0)].atan2(r[(0, 0)])
    };
    let (admissible_x, admissible_y) = ((edge_x + end_radius) / 2.0, (edge_y + end_radius) / 2.0);
    let along = |angle: f64| {
        // The region's half-extent along a direction at `angle`.
        let a = region.angle - angle;
        (region.major.powi(2) * a.cos().powi(2) + region.minor.powi(2) * a.sin().powi(2)).sqrt()
    };
    let scale = (admissible_x / along(relative_yaw))
        .min(admissible_y / along(relative_yaw + std::f64::consts::FRAC_PI_2))
        .min(1.0);
    let region = if scale < 1.0 {
        let clipped = Ellipse {
            major: region.major * scale,
            minor: region.minor * scale,
            ..region
        };
        result.log.approximations.push(format!(
            "the search region is cut to {:.1} × {:.1} mm, where {}'s face still carries {}'s end: {:.1}σ of the belief is searched, not {k}σ",
            2.0 * clipped.major * 1e3,
            2.0 * clipped.minor * 1e3,
            moving.name,
            target.name,
            k * scale
        ));
        details_clip = Some(scale);
        clipped
    } else {
        region
    };
    let search = &ctx.description.search;
    let capture = (search.capture_ratio * clearance).max(1e-5);
    let w = options
        .pitch
        .unwrap_or(search.spacing_ratio * clearance)
        .max(1e-5);
    let pattern = match options.spiral {
        Spiral::Circular => Pattern::circular(region, w),
        Spiral::Elliptical => Pattern::elliptical(region, &cov, w),
    };
    let coverage = pattern.coverage_with_capture(&cov, capture);
    let speed = options.speed;
    let eigen = cov.symmetric_eigen();
    let (s1, s2) = (
        eigen.eigenvalues.max().max(0.0).sqrt(),
        eigen.eigenvalues.min().max(1e-18).sqrt(),
    );
    let mut details = json!({
        "clearance_m": clearance,
        "spacing_m": w,
        "offset_mean_m": [mean.x, mean.y],
        "offset_cov_m2": [[cov[(0, 0)], cov[(0, 1)]], [cov[(1, 0)], cov[(1, 1)]]],
        "sigma_ratio": s1 / s2,
        "region": { "centre_m": [region.centre.x, region.centre.y], "angle_rad": region.angle, "major_m": region.major, "minor_m": region.minor },
        "pattern": { "kind": pattern.kind, "length_m": coverage.length, "half_segment_m": pattern.half_segment, "lobe_turns": pattern.lobe_turns, "largest_gap_m": coverage.largest_gap, "covered_mass": coverage.covered_mass },
        "predicted_expected_time_s": coverage.expected_length / speed,
        "lower_bound_s": lower_bound_length(&cov, capture) / speed,
        "capture_width_m": capture,
        "region_scale": details_clip.unwrap_or(1.0),
        "contact_tool": PoseRecord::from(&contact_tool),
        // The path for pictures: at most 400 of its points.
        "path_m": pattern
            .waypoints
            .iter()
            .step_by(pattern.waypoints.len().div_ceil(400).max(1))
            .map(|p| [p.x, p.y])
            .collect::<Vec<_>>(),
    });
    if let Some(record) = second_pin {
        details["second_pin"] = record;
    }
    if let Some(q) = truth {
        let d = q - mean;
        let nees = cov.try_inverse().map(|inv| (d.transpose() * inv * d)[0]);
        details["true_offset_m"] = json!([q.x, q.y]);
        details["true_offset_nees"] = json!(nees);
    }

    // 4. Motion: lift clear, over, down to the start of the approach.
    let free = ctx.free_speed();
    let lowest_held = held_mean.translation.z - moving.size.norm() / 2.0;
    let highest_target = target_mean.translation.z
        + target.size.norm() / 2.0
        + target
            .features
            .iter()
            .filter(|f| f.shape == FeatureShape::Pin)
            .map(|f| f.length)
            .fold(0.0, f64::max);
    let lift = (highest_target + TRAVEL_CLEARANCE - lowest_held).max(TRAVEL_CLEARANCE);
    let travel_z = tool.translation.z + lift;
    let up = Isometry3::from_parts(
        Translation3::new(tool.translation.x, tool.translation.y, travel_z),
        tool.rotation,
    );
    let over = Isometry3::from_parts(
        Translation3::new(
            contact_tool.translation.x,
            contact_tool.translation.y,
            travel_z,
        ),
        rotation,
    );
    let gap = APPROACH_GAP + 3.0 * height_sigma;
    let start = Isometry3::from_parts(
        Translation3::from(contact_tool.translation.vector + axis * gap),
        rotation,
    );
    for pose in [up, over, start] {
        if let Err(error) = ctx.cell(|c| c.move_to(&pose, free)) {
            result.details = details;
            return Ok(result.fault(error));
        }
    }
    let down = Unit::new_normalize(-axis);
    let approach = GuardedMove {
        direction: down,
        travel: gap + 3.0 * height_sigma + 0.003,
        speed: APPROACH_SPEED,
        stop: StopCondition::ForceAbove {
            newtons: CONTACT_FORCE,
        },
    };
    let touched = match ctx.cell(|c| c.guarded_move(&approach)) {
        Ok(GuardedOutcome::Contact { base_from_tool, .. }) => Some(base_from_tool),
        Ok(GuardedOutcome::NoContact { .. }) => None,
        Err(error) => {
            result.details = details;
            return Ok(result.fault(error));
        }
    };

    // The search. A rim that catches on the pin raises the lateral force
    // towards the cell's limit: the press is lifted off, set down again
    // where the hand is, and the pattern resumed.
    let mut search_time = 0.0;
    let mut catches = 0;
    if let Some(contact) = touched {
        let centre = contact.translation.vector;
        let lateral = |q: &Vector2<f64>| {
            let shift = target_mean.rotation * Vector3::new(q.x, q.y, 0.0);
            Point3::from(centre - shift)
        };
        // The pattern, then once more half a spacing across its minor axis
        // (its arms between the first pass's): whether a pass drops into
        // the hole is chance near the edge of the capture band (the press
        // sticks and slips), and a second chance there costs only the runs
        // that need it.
        let across = Vector2::new(-region.angle.sin(), region.angle.cos()) * (w / 2.0);
        let passes: Vec<Vector2<f64>> = pattern
            .waypoints
            .iter()
            .copied()
            .chain(pattern.waypoints.iter().map(|q| q + across))
            .collect();
        let waypoints: Vec<Point3<f64>> = passes.iter().map(lateral).collect();
        let catch = CATCH_FRACTION * ctx.description.limits.max_force_n;
        let t0 = ctx.cell.now();
        let mut from = 0;
        let (reached, found) = loop {
            let remaining = (options.timeout - (ctx.cell.now() - t0)).max(0.0);
            let path = CompliantPath {
                waypoints_in_base: waypoints[from..].to_vec(),
                speed,
                press_force: options.force,
                press_axis: down,
            };
            let stop = StopCondition::Any(vec![
                StopCondition::DepthDrop { metres: DEPTH_DROP },
                StopCondition::Timeout { seconds: remaining },
                StopCondition::ForceAbove { newtons: catch },
            ]);
            let followed = match ctx.cell(|c| c.follow_compliant(&path, &stop, &CancelToken::new()))
            {
                Ok(outcome) => outcome,
                Err(error) => {
                    details["search_time_s"] = json!(ctx.cell.now() - t0);
                    result.details = details;
                    return Ok(result.fault(error));
                }
            };
            match followed {
                PathOutcome::Stopped {
                    at_index,
                    reason: StopReason::DepthDrop { .. },
                    ..
                } => break (from + at_index, true),
                PathOutcome::Stopped {
                    at_index,
                    reason: StopReason::ForceAbove { .. },
                    base_from_tool,
                    ..
                } if catches < MAX_CATCHES => {
                    catches += 1;
                    from += at_index;
                    let lifted = Isometry3::from_parts(
                        Translation3::from(base_from_tool.translation.vector + axis * LIFT_OFF),
                        rotation,
                    );
                    if let Err(error) = ctx.cell(|c| c.move_to(&lifted, APPROACH_SPEED)) {
                        result.details = details;
                        return Ok(result.fault(error));
                    }
                    let again = GuardedMove {
                        travel: 2.0 * LIFT_OFF,
                        ..approach.clone()
                    };
                    if let Err(error) = ctx.cell(|c| c.guarded_move(&again)) {
                        result.details = details;
                        return Ok(result.fault(error));
                    }
                }
                PathOutcome::Stopped { at_index, .. } => break (from + at_index, false),
                PathOutcome::Completed { .. } | PathOutcome::Cancelled { .. } => {
                    break (waypoints.len().saturating_sub(1), false);
                }
            }
        };
        search_time = ctx.cell.now() - t0;
        let prefix = &passes[..(reached + 1).min(passes.len())];
        details["second_pass"] = json!(reached >= pattern.waypoints.len());
        let path_length: f64 = prefix.windows(2).map(|p| (p[1] - p[0]).norm()).sum();
        details["search_time_s"] = json!(search_time);
        details["path_length_m"] = json!(path_length);
        details["catches"] = json!(catches);
        if !found {
            let covered_mass = mass_near(&offsets, prefix, capture / 2.0);
            details["covered_mass"] = json!(covered_mass);
            result.details = details;
            result.outcome = StepOutcome::HoleNotFound { covered_mass };
            return Ok(result);
        }
        if let Some(q) = prefix.last() {
            details["found_at_offset_m"] = json!([q.x, q.y]);
        }
    } else {
        result.log.approximations.push(
            "the approach met no resistance: the hole passed over the pin without a search"
                .to_string(),
        );
    }
    details["search_time_s"] = json!(search_time);

    // Push home, from where the hand is.
    let depth = moving_feature.length.min(target_feature.length);
    let push = GuardedMove {
        direction: down,
        travel: depth + 3.0 * height_sigma + 0.002,
        speed: PUSH_SPEED,
        stop: StopCondition::ForceAbove {
            newtons: options.force + 5.0,
        },
    };
    let end = match ctx.cell(|c| c.guarded_move(&push)) {
        Ok(GuardedOutcome::Contact { base_from_tool, .. })
        | Ok(GuardedOutcome::NoContact { base_from_tool }) => base_from_tool,
        Err(error) => {
            result.details = details;
            return Ok(result.fault(error));
        }
    };
    // How far the held feature went past the target's end: measured from
    // where the approach touched it (the part's face on the pin's end), or,
    // when nothing was touched, by the planned geometry, known to 3σ of
    // the height offset.
    let (reference, tolerance) = match touched {
        Some(contact) => (contact.translation.vector, DEPTH_TOLERANCE),
        None => (
            contact_tool.translation.vector,
            DEPTH_TOLERANCE.max(3.0 * height_sigma),
        ),
    };
    let reached = (end.translation.vector - reference).dot(&down);
    details["depth_m"] = json!(reached);
    details["depth_tolerance_m"] = json!(tolerance);
    if reached + tolerance < depth {
        result.details = details;
        result.outcome = StepOutcome::Jammed { depth_m: reached };
        return Ok(result);
    }
    // In, the relative position is known to the clearance: uniform over a
    // disc of radius c, σ = c/2 per axis.
    details["relative_sigma_after_m"] = json!(clearance / 2.0);
    details["relative_sigma_before_m"] = json!([s1, s2]);
    result.log.approximations.push(format!(
        "{} on {}: the relative position collapsed to the clearance (σ {:.2} mm); the parts' own beliefs are not fused with it",
        moving.name,
        target.name,
        clearance / 2.0 * 1e3
    ));
    result.details = details;
    Ok(result)
}
