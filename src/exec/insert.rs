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
//!
//! With `pins=2` the part is also turned about the axis to lay the line of
//! its features over the target's. The second feature's misalignment once
//! the first pair is aligned is drawn with the same samples. If its
//! `mean + kσ` (`rotate-bound`) stays within the clearance, the pattern
//! for the first pair inserts both. Otherwise the pattern is followed at
//! turns about the first target feature's axis (`plan::insert::RotationPlan`): the
//! turns step the second feature's arc by at most the pattern's spacing
//! over `±kσ` of the rotation belief about that axis, the mean first, then
//! alternately either side. Each further turn lifts off, turns and
//! approaches again; the pass half a spacing across comes after all the
//! turns. Both pins have the same length here, so the first cannot be
//! found alone (the paper tilts the part for that): each pass is a search
//! in the offset and the turn at once, and its drop means both are in.
//! The step refuses before moving when the misalignment along the line of
//! the features exceeds the clearance (no turn closes it) or the plan
//! would take more than [`MAX_TURNS`](crate::plan::insert::MAX_TURNS)
//! turns.
//!
//! The planning (the draws, the region, the turns) is `plan::insert`'s;
//! this file reads as the step's phases: [`plan`], [`approach`], the
//! search ([`search_passes`]), [`push_home`].

use super::store::{CameraLink, PartBelief, through_camera};
use super::trace::StepOutcome;
use super::{Context, ExecError, Step, Stop};
use crate::belief::PoseGaussian;
use crate::cell::{
    CompliantPath, FeatureGeometry, FeatureShape, GuardedMove, GuardedOutcome, PartGeometry,
    PathOutcome, StopCondition, StopReason,
};
use crate::check::{Insert, Spiral};
use crate::plan::insert::{
    FaceCarry, OffsetDraws, PairPoints, RotationPlan, SearchRegion, SecondPair, SecondPin,
    clearance, feature_end, offset_draws, plan_second_pin, turned_about, turning,
};
use crate::record::{InsertRecord, PatternRecord, PoseRecord, Refusal, RegionRecord};
use crate::search::pattern::lower_bound_length;
use crate::search::{Ellipse, Pattern};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector2, Vector3};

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

/// The passes of a search and how to move between them.
struct Passes<'a> {
    /// Each pass: its turn, its points (offsets in the target's plane), and
    /// where the points half a spacing across begin.
    list: Vec<(usize, Vec<Vector2<f64>>, usize)>,
    turns: &'a RotationPlan,
    /// The tool pose above the first contact, before any turn.
    start: Isometry3<f64>,
    /// The turns' pivot, and the target feature's axis.
    goal: Point3<f64>,
    axis: Vector3<f64>,
    /// How far above the contact the approach starts (m), free speed (m/s).
    gap: f64,
    free: f64,
    approach: GuardedMove,
    /// The target's orientation: its plane holds the offsets.
    plane: UnitQuaternion<f64>,
    speed: f64,
    force: f64,
    catch: f64,
    timeout: f64,
}

/// What the passes did.
#[derive(Default)]
struct Searched {
    /// Per pass followed: its turn, whether it reached the points half a
    /// spacing across, and the points it went through.
    passes: Vec<(usize, bool, Vec<Vector2<f64>>)>,
    found: bool,
    /// The cell time of the first contact, when the clock started.
    t0: Option<f64>,
    /// Where the last approach touched (none when it met no resistance).
    touched: Option<Isometry3<f64>>,
    catches: usize,
    /// From the first contact (s).
    search_time: f64,
    /// An approach went all the way down: the holes were over the pins.
    no_resistance: bool,
}

/// Follows the passes in order until the depth drops or the time is out.
/// A pass at the same turn as the one before goes on from where the press
/// is; another turn lifts off, turns and approaches again. The clock
/// starts at the first contact (the approach is not searching); later
/// turns' lift-offs and approaches count. On a fault `searched` holds
/// what was done, with the clock's start.
fn search_passes(
    ctx: &mut Context<'_>,
    plan: &Passes<'_>,
    searched: &mut Searched,
) -> Result<(), Stop> {
    let down = Unit::new_normalize(-plan.axis);
    for (index, (j, points, second_from)) in plan.list.iter().enumerate() {
        let j = *j;
        let turned = turned_about(&plan.start, &plan.goal, &plan.axis, -plan.turns.turns[j]);
        if searched.t0.is_some_and(|t0| ctx.now() - t0 >= plan.timeout) {
            break;
        }
        let same_turn = index > 0 && plan.list[index - 1].0 == j;
        if index > 0 && !same_turn {
            // Up off the pins, turned, and down again.
            let here = ctx.cell(|c, _| c.tool_pose())?;
            let lifted = Isometry3::from_parts(
                Translation3::from(here.translation.vector + plan.axis * plan.gap),
                here.rotation,
            );
            for (pose, v) in [(lifted, APPROACH_SPEED), (turned, plan.free)] {
                ctx.cell(|c, k| c.move_to(&pose, v, k))?;
            }
        }
        let contact = match searched.touched.filter(|_| same_turn) {
            Some(pose) => pose,
            None => match ctx.cell(|c, k| c.guarded_move(&plan.approach, k))? {
                GuardedOutcome::Contact { base_from_tool, .. } => base_from_tool,
                GuardedOutcome::NoContact { .. } => {
                    searched.no_resistance = true;
                    searched.touched = None;
                    searched.found = true;
                    searched.passes.push((j, false, Vec::new()));
                    break;
                }
            },
        };
        searched.touched = Some(contact);
        let now = ctx.now();
        let t0 = *searched.t0.get_or_insert(now);
        let centre = contact.translation.vector;
        let waypoints: Vec<Point3<f64>> = points
            .iter()
            .map(|q| Point3::from(centre - plan.plane * Vector3::new(q.x, q.y, 0.0)))
            .collect();
        let press = Press {
            speed: plan.speed,
            force: plan.force,
            down,
            lift: plan.axis * LIFT_OFF,
            catch: plan.catch,
            approach: &plan.approach,
            deadline: t0 + plan.timeout,
        };
        let (reached, hit) = press_along(
            ctx,
            &waypoints,
            turned.rotation,
            &press,
            &mut searched.catches,
        )?;
        searched.passes.push((
            j,
            reached >= *second_from,
            points[..(reached + 1).min(points.len())].to_vec(),
        ));
        if hit {
            searched.found = true;
            break;
        }
    }
    searched.search_time = searched.t0.map_or(0.0, |t0| ctx.now() - t0);
    Ok(())
}

/// How a search presses along its path.
struct Press<'a> {
    /// Path speed (m/s) and press force (N).
    speed: f64,
    force: f64,
    /// The press direction.
    down: Unit<Vector3<f64>>,
    /// A lift-off off a caught rim (m, base frame).
    lift: Vector3<f64>,
    /// The lateral force that means a caught rim (N).
    catch: f64,
    /// The guarded move that sets the press down again.
    approach: &'a GuardedMove,
    /// The cell time the search must end by (s).
    deadline: f64,
}

/// Follows `waypoints` pressing until the depth drops, the deadline passes
/// or the path ends. A rim that catches on the pin raises the lateral
/// force towards the cell's limit: the press is lifted off, set down again
/// where the hand is and the path resumed, at most [`MAX_CATCHES`] times
/// in all (`catches` counts them). Returns the index of the waypoint
/// reached and whether the depth dropped.
fn press_along(
    ctx: &mut Context<'_>,
    waypoints: &[Point3<f64>],
    rotation: UnitQuaternion<f64>,
    press: &Press<'_>,
    catches: &mut usize,
) -> Result<(usize, bool), Stop> {
    let mut from = 0;
    loop {
        let remaining = (press.deadline - ctx.now()).max(0.0);
        let path = CompliantPath {
            waypoints_in_base: waypoints[from..].to_vec(),
            speed: press.speed,
            press_force: press.force,
            press_axis: press.down,
        };
        let stop = StopCondition::Any(vec![
            StopCondition::DepthDrop { metres: DEPTH_DROP },
            StopCondition::Timeout { seconds: remaining },
            StopCondition::ForceAbove {
                newtons: press.catch,
            },
        ]);
        match ctx.cell(|c, k| c.follow_compliant(&path, &stop, k))? {
            PathOutcome::Stopped {
                at_index,
                reason: StopReason::DepthDrop { .. },
                ..
            } => return Ok((from + at_index, true)),
            PathOutcome::Stopped {
                at_index,
                reason: StopReason::ForceAbove { .. },
                base_from_tool,
                ..
            } if *catches < MAX_CATCHES => {
                *catches += 1;
                from += at_index;
                let lifted = Isometry3::from_parts(
                    Translation3::from(base_from_tool.translation.vector + press.lift),
                    rotation,
                );
                ctx.cell(|c, k| c.move_to(&lifted, APPROACH_SPEED, k))?;
                let again = GuardedMove {
                    travel: 2.0 * press.lift.norm(),
                    ..press.approach.clone()
                };
                ctx.cell(|c, k| c.guarded_move(&again, k))?;
            }
            PathOutcome::Stopped { at_index, .. } => return Ok((from + at_index, false)),
            PathOutcome::Completed { .. } => {
                return Ok((waypoints.len().saturating_sub(1), false));
            }
        }
    }
}

/// What the step knows before it plans: the pairs' features and the
/// beliefs it plans from.
struct Setup {
    moving: PartGeometry,
    target: PartGeometry,
    moving_feature: FeatureGeometry,
    target_feature: FeatureGeometry,
    /// The second pair's feature ends, with two pins.
    second: Option<PairPoints>,
    clearance: f64,
    moving_point: Vector3<f64>,
    moving_out: f64,
    target_point: Vector3<f64>,
    target_out: f64,
    /// The held belief as it is (particles kept), and as a Gaussian.
    held: PartBelief,
    held_gaussian: PoseGaussian,
    base_from_target: PoseGaussian,
}

fn setup(
    ctx: &mut Context<'_>,
    insert: &Insert,
    out: &mut Step<InsertRecord>,
) -> Result<Setup, ExecError> {
    let moving = ctx.geometry[insert.moving].clone();
    let target = ctx.geometry[insert.target].clone();
    out.subjects = vec![moving.name.clone(), target.name.clone()];
    let feature = |part: &PartGeometry, i: usize| {
        part.features
            .get(i)
            .cloned()
            .ok_or_else(|| ExecError::Internal("a feature index out of range".into()))
    };
    let (Some(pair), true) = (insert.pairs.first(), insert.pairs.len() <= super::MAX_PINS) else {
        return Err(ExecError::Internal(format!(
            "an insertion of {} pairs reached the executor",
            insert.pairs.len()
        )));
    };
    let second = match insert.pairs.get(1) {
        Some(p) => Some(PairPoints {
            moving: feature_end(&feature(&moving, p.moving)?).0,
            target: feature_end(&feature(&target, p.target)?).0,
        }),
        None => None,
    };
    let moving_feature = feature(&moving, pair.moving)?;
    let target_feature = feature(&target, pair.target)?;
    let clearance = clearance(&moving_feature, &target_feature);
    let (moving_point, moving_out) = feature_end(&moving_feature);
    let (target_point, target_out) = feature_end(&target_feature);
    let fit = ctx.config.fit.clone();
    let no_belief = |name: &str| ExecError::Internal(format!("{name} has no belief"));
    let held = ctx
        .store
        .get(&moving.name)
        .cloned()
        .ok_or_else(|| no_belief(&moving.name))?;
    // The held belief stays as it is (its particles are drawn below).
    let (_, held_gaussian) = ctx
        .store
        .gaussian(&moving.name, &fit, Some(&mut out.log))
        .ok_or_else(|| no_belief(&moving.name))?;
    let (_, base_from_target) = ctx
        .store
        .as_gaussian(&target.name, &fit, &mut out.log)
        .ok_or_else(|| no_belief(&target.name))?;
    Ok(Setup {
        moving,
        target,
        moving_feature,
        target_feature,
        second,
        clearance,
        moving_point,
        moving_out,
        target_point,
        target_out,
        held,
        held_gaussian,
        base_from_target,
    })
}

/// The plan of the motion and the search.
struct Plan {
    draws: OffsetDraws,
    height_sigma: f64,
    turns: RotationPlan,
    region: Ellipse,
    pattern: Pattern,
    /// The pattern's spacing and the effective capture width (m).
    w: f64,
    capture: f64,
    /// The turns' pivot and the target feature's axis (base frame).
    goal: Point3<f64>,
    axis: Vector3<f64>,
    /// The tool now, and at the first contact (its orientation aligns the
    /// held feature with the target's).
    tool: Isometry3<f64>,
    contact_tool: Isometry3<f64>,
    /// How far above the contact the approach starts (m).
    gap: f64,
    /// How far off its mate the second feature may be at a turn and still
    /// go in (m).
    second_reach: f64,
}

/// Plans the insertion at the beliefs' means, samples its relative belief
/// at the planned contact pose and fits the region and the pattern; a
/// refusal of the second pin's plan ends it before anything moves.
fn plan(
    ctx: &mut Context<'_>,
    insert: &Insert,
    s: &Setup,
    tool: Isometry3<f64>,
    out: &mut Step<InsertRecord>,
) -> Result<Result<Plan, Refusal>, ExecError> {
    // The tool pose that puts the held feature on the target's axis.
    let target_mean = *s.base_from_target.mean();
    let axis = target_mean.rotation * (Vector3::z() * s.target_out);
    let held_mean = tool * s.held_gaussian.mean();
    let opening = held_mean.rotation * (Vector3::z() * s.moving_out);
    let align = turning(&opening, &(-axis));
    // With two pairs, also turn about the axis so that the line between the
    // held features lies over the line between the target's.
    let align = match &s.second {
        Some(second) => {
            let flat = |v: Vector3<f64>| v - axis * axis.dot(&v);
            let held_line = flat(align * (held_mean.rotation * (second.moving - s.moving_point)));
            let target_line = flat(target_mean.rotation * (second.target - s.target_point));
            let angle = axis
                .dot(&held_line.cross(&target_line))
                .atan2(held_line.dot(&target_line));
            UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), angle) * align
        }
        None => align,
    };
    let rotation = align * tool.rotation;
    let point_now = held_mean * Point3::from(s.moving_point);
    let point_turned =
        tool.translation.vector + align * (point_now.coords - tool.translation.vector);
    let goal = target_mean * Point3::from(s.target_point);

    // The offset belief at the planned contact pose (the gap closed).
    let contact_tool = Isometry3::from_parts(
        Translation3::from(tool.translation.vector + (goal.coords - point_turned)),
        rotation,
    );
    let base_from_gripper = ctx.tool_belief(&contact_tool)?;
    let n = OFFSET_SAMPLES;
    let tools = base_from_gripper.sample(n, &mut ctx.rng);
    let (parts, cameras) = s.held.draws(n, &mut ctx.rng);
    // Parts the same camera located share its pose error: draw the target
    // with the camera pose each held particle was drawn with.
    let target_link = ctx.store.get(&s.target.name).and_then(|b| b.link.clone());
    let (moving_name, target_name) = (&s.moving.name, &s.target.name);
    let targets: Vec<Isometry3<f64>> = match (&cameras, target_link) {
        (
            Some(held_camera),
            Some(CameraLink::Located {
                camera,
                camera_from_part,
            }),
        ) if held_camera.camera == camera => {
            out.log.approximations.push(format!(
                "{moving_name} and {target_name}: drawn jointly through `{camera}`, whose pose error they share"
            ));
            through_camera(
                &held_camera.base_from_camera,
                &camera_from_part,
                &mut ctx.rng,
            )
        }
        _ => {
            out.log.approximations.push(format!(
                "{moving_name} and {target_name}: their beliefs are taken as independent"
            ));
            s.base_from_target.sample(n, &mut ctx.rng).poses().to_vec()
        }
    };
    let first = PairPoints {
        moving: s.moving_point,
        target: s.target_point,
    };
    let draws = offset_draws(
        tools.poses(),
        &parts,
        &targets,
        &first,
        s.second.as_ref(),
        s.target_out,
    );
    let (mean, cov) = draws.moments();
    let height_sigma = draws.height_sigma();

    // For the trace only: where the held feature truly is, relative to the
    // target's, at the planned contact pose (estimators never see it). The
    // held part rides in the hand, which goes where it is sent.
    let truly = |point: &Vector3<f64>| {
        let t = ctx.truth()?;
        let held = t.part_in_gripper(moving_name)?;
        let b = t.part_in_base(target_name)?;
        Some(b.inverse() * ((contact_tool * held) * Point3::from(*point)))
    };
    let truth = truly(&s.moving_point)
        .map(|q| Vector2::new(q.x - s.target_point.x, q.y - s.target_point.y));

    // With two pairs, the pattern searches for the first; the second must
    // then be within its clearance of its hole over ±kσ of the rotation
    // belief about the first's axis, or the pattern is repeated at turns.
    let search = &ctx.description.search;
    let w = insert
        .search
        .pitch
        .unwrap_or(search.spacing_ratio * s.clearance)
        .max(1e-5);
    let (turns, second_pin) = match &s.second {
        Some(second) => {
            let true2 = truly(&s.moving_point)
                .zip(truly(&second.moving))
                .map(|(q1, q2)| {
                    let (d1, d2) = (q1.coords - s.target_point, q2.coords - second.target);
                    [d2.x - d1.x, d2.y - d1.y]
                });
            let geometry = SecondPair {
                line: (second.target - s.target_point).xy(),
                target_out: s.target_out,
                clearance: s.clearance,
                spacing: w,
                k: insert.rotate_bound_sigma,
            };
            match plan_second_pin(&draws.misalignments, &geometry, target_name) {
                SecondPin::Refused { mut record, reason } => {
                    record.true_misalignment_m = true2;
                    out.record.second_pin = Some(record);
                    return Ok(Err(reason));
                }
                SecondPin::Planned {
                    turns,
                    mut record,
                    note,
                } => {
                    record.true_misalignment_m = true2;
                    out.log.approximations.push(note);
                    (turns, Some(record))
                }
            }
        }
        None => (RotationPlan::none(), None),
    };

    // Region and pattern.
    let options = &insert.search;
    let k = options.coverage_sigma;
    let moving_half = s.moving.size.xy() / 2.0;
    let carry = FaceCarry {
        edge: Vector2::new(
            moving_half.x - s.moving_feature.position.x.abs(),
            moving_half.y - s.moving_feature.position.y.abs(),
        ),
        end_radius: s.target_feature.radius.min(s.moving_feature.radius),
        relative_yaw: {
            let r = (target_mean.rotation.inverse() * held_mean.rotation).to_rotation_matrix();
            r[(1, 0)].atan2(r[(0, 0)])
        },
    };
    let fitted = SearchRegion::fit(&draws, k, &carry);
    if let Some(error) = &fitted.fallback {
        out.log.approximations.push(format!(
            "the enclosing ellipse could not be fitted ({error}); the {k}σ ellipse of the samples' Gaussian is searched"
        ));
    }
    let region = fitted.ellipse;
    if fitted.scale < 1.0 {
        out.log.approximations.push(format!(
            "the search region is cut to {:.1} × {:.1} mm, where {moving_name}'s face still carries {target_name}'s end: {:.1}σ of the belief is searched, not {k}σ",
            2.0 * region.major * 1e3,
            2.0 * region.minor * 1e3,
            k * fitted.scale
        ));
    }
    let capture = (search.capture_ratio * s.clearance).max(1e-5);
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
    let record = &mut out.record;
    record.clearance_m = Some(s.clearance);
    record.spacing_m = Some(w);
    record.offset_mean_m = Some([mean.x, mean.y]);
    record.offset_cov_m2 = Some([[cov[(0, 0)], cov[(0, 1)]], [cov[(1, 0)], cov[(1, 1)]]]);
    record.sigma_ratio = Some(s1 / s2);
    record.region = Some(RegionRecord {
        centre_m: [region.centre.x, region.centre.y],
        angle_rad: region.angle,
        major_m: region.major,
        minor_m: region.minor,
    });
    record.pattern = Some(PatternRecord {
        kind: pattern.kind,
        length_m: coverage.length,
        half_segment_m: pattern.half_segment,
        lobe_turns: pattern.lobe_turns,
        largest_gap_m: coverage.largest_gap,
        covered_mass: coverage.covered_mass,
    });
    record.predicted_expected_time_s = Some(coverage.expected_length / speed);
    record.lower_bound_offset_s = Some(lower_bound_length(&cov, capture) / speed);
    record.capture_width_m = Some(capture);
    record.region_scale = Some(fitted.scale);
    record.contact_tool = Some(PoseRecord::from(&contact_tool));
    record.path_m = Some(
        pattern
            .waypoints
            .iter()
            .step_by(pattern.waypoints.len().div_ceil(400).max(1))
            .map(|p| [p.x, p.y])
            .collect(),
    );
    record.second_pin = second_pin;
    record.relative_sigma_before_m = Some([s1, s2]);
    if let Some(q) = truth {
        let d = q - mean;
        record.true_offset_m = Some([q.x, q.y]);
        record.true_offset_nees = cov.try_inverse().map(|inv| (d.transpose() * inv * d)[0]);
    }
    let gap = APPROACH_GAP + 3.0 * height_sigma;
    // How far off its mate the second feature may be at a turn and still go
    // in: the first may sit anywhere within the clearance c of its own
    // mate, so both go in where two discs of radius c, `m` apart, overlap.
    // Taken as caught while that lens's narrowest width, 2c − m, is at
    // least half the pattern's spacing (in the sim, at c = w = 0.5 mm: arcs
    // of 0.61 and 0.67 mm went in at the first turn, one of 0.89 mm did
    // not; `tasks/double_pin_rotation.task`, 40 seeds).
    let second_reach = (2.0 * s.clearance - w / 2.0).max(w / 2.0);
    if turns.turns.len() > 1 {
        // Each further turn costs a lift off the pins and a new approach.
        let extra = turns.expected_extra_passes(second_reach);
        let reposition = 2.0 * gap / APPROACH_SPEED;
        record.predicted_expected_time_s =
            Some((coverage.expected_length + extra * coverage.length) / speed + extra * reposition);
        record.lower_bound_offset_turn_s = Some(
            turns.lower_bound_length(&draws.offsets, capture, capture / turns.spacing) / speed,
        );
        if let Some(search) = record
            .second_pin
            .as_mut()
            .and_then(|p| p.rotation_search.as_mut())
        {
            search.reposition_s = Some(reposition);
        }
        // Every turn's pattern to its end: say so when the timeout cuts it.
        let all = turns.turns.len() as f64 * (coverage.length / speed + reposition);
        if all > options.timeout {
            out.log.approximations.push(format!(
                "the pattern at all {} turns takes {all:.0} s, beyond the {:.0} s timeout: the outer turns are searched only if time is left (set `timeout=`)",
                turns.turns.len(),
                options.timeout
            ));
        }
    }
    Ok(Ok(Plan {
        draws,
        height_sigma,
        turns,
        region,
        pattern,
        w,
        capture,
        goal,
        axis,
        tool,
        contact_tool,
        gap,
        second_reach,
    }))
}

/// Lift clear of everything, over the contact, down to the start of the
/// approach, turned to the first turn of the plan.
fn approach(ctx: &mut Context<'_>, s: &Setup, plan: &Plan) -> Result<Isometry3<f64>, Stop> {
    let (tool, contact_tool) = (&plan.tool, &plan.contact_tool);
    let free = ctx.free_speed();
    let held_mean = tool * s.held_gaussian.mean();
    let target_mean = s.base_from_target.mean();
    let lowest_held = held_mean.translation.z - s.moving.size.norm() / 2.0;
    let highest_target = target_mean.translation.z
        + s.target.size.norm() / 2.0
        + s.target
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
        contact_tool.rotation,
    );
    let start = Isometry3::from_parts(
        Translation3::from(contact_tool.translation.vector + plan.axis * plan.gap),
        contact_tool.rotation,
    );
    let first_turn = -plan.turns.turns[0];
    for pose in [
        up,
        turned_about(&over, &plan.goal, &plan.axis, first_turn),
        turned_about(&start, &plan.goal, &plan.axis, first_turn),
    ] {
        ctx.cell(|c, k| c.move_to(&pose, free, k))?;
    }
    Ok(start)
}

/// The passes of the plan: the pattern at each turn (a single turn of 0
/// unless the second pin needs one), then at each again half a spacing
/// across its minor axis (its arms between the first pass's): whether a
/// pass drops into the hole is chance near the edge of the capture band
/// (the press sticks and slips), and a second chance there costs only the
/// runs that need it. With one turn, the two go on as one path.
fn passes(plan: &Plan) -> Vec<(usize, Vec<Vector2<f64>>, usize)> {
    let region = &plan.region;
    let across = Vector2::new(-region.angle.sin(), region.angle.cos()) * (plan.w / 2.0);
    let waypoints = &plan.pattern.waypoints;
    let shifted: Vec<Vector2<f64>> = waypoints.iter().map(|q| q + across).collect();
    let n = plan.turns.turns.len();
    if n == 1 {
        let both = waypoints.iter().chain(&shifted).copied().collect();
        vec![(0, both, waypoints.len())]
    } else {
        (0..n)
            .map(|j| (j, waypoints.clone(), usize::MAX))
            .chain((0..n).map(|j| (j, shifted.clone(), 0)))
            .collect()
    }
}

/// The belief's mass the passes came within capture of, for a hole not
/// found: a draw counts where a pass at a turn that catches its second
/// feature passed its offset.
fn covered_mass(plan: &Plan, searched: &Searched) -> f64 {
    let r2 = (plan.capture / 2.0).powi(2);
    let offsets = &plan.draws.offsets;
    let near = offsets
        .iter()
        .enumerate()
        .filter(|(i, o)| {
            searched.passes.iter().any(|(j, _, points)| {
                plan.turns.catches(*j, *i, plan.second_reach)
                    && points.iter().any(|p| (p - *o).norm_squared() <= r2)
            })
        })
        .count();
    near as f64 / offsets.len().max(1) as f64
}

/// Pushes the found part home from where the hand is, and judges the depth
/// reached: from where the approach touched (the part's face on the pin's
/// end), or, when nothing was touched, by the planned geometry, known to
/// 3σ of the height offset.
fn push_home(
    ctx: &mut Context<'_>,
    s: &Setup,
    plan: &Plan,
    touched: Option<Isometry3<f64>>,
    force: f64,
    record: &mut InsertRecord,
) -> Result<StepOutcome, Stop> {
    let depth = s.moving_feature.length.min(s.target_feature.length);
    let down = Unit::new_normalize(-plan.axis);
    let push = GuardedMove {
        direction: down,
        travel: depth + 3.0 * plan.height_sigma + 0.002,
        speed: PUSH_SPEED,
        stop: StopCondition::ForceAbove {
            newtons: force + 5.0,
        },
    };
    let end = match ctx.cell(|c, k| c.guarded_move(&push, k))? {
        GuardedOutcome::Contact { base_from_tool, .. }
        | GuardedOutcome::NoContact { base_from_tool } => base_from_tool,
    };
    let (reference, tolerance) = match touched {
        Some(contact) => (contact.translation.vector, DEPTH_TOLERANCE),
        None => (
            plan.contact_tool.translation.vector,
            DEPTH_TOLERANCE.max(3.0 * plan.height_sigma),
        ),
    };
    let reached = (end.translation.vector - reference).dot(&down);
    record.depth_m = Some(reached);
    record.depth_tolerance_m = Some(tolerance);
    if reached + tolerance < depth {
        return Ok(StepOutcome::Jammed { depth_m: reached });
    }
    Ok(StepOutcome::Ok)
}

/// `insert pin …`: see the module documentation.
pub(super) fn insert(
    ctx: &mut Context<'_>,
    insert: &Insert,
    out: &mut Step<InsertRecord>,
) -> Result<StepOutcome, Stop> {
    let s = setup(ctx, insert, out)?;
    let tool = ctx.cell(|c, _| c.tool_pose())?;
    let plan = match plan(ctx, insert, &s, tool, out)? {
        Ok(plan) => plan,
        Err(reason) => return Ok(StepOutcome::Refused { reason }),
    };
    let start = approach(ctx, &s, &plan)?;
    let options = &insert.search;
    let passes = Passes {
        list: passes(&plan),
        turns: &plan.turns,
        start,
        goal: plan.goal,
        axis: plan.axis,
        gap: plan.gap,
        free: ctx.free_speed(),
        approach: GuardedMove {
            direction: Unit::new_normalize(-plan.axis),
            travel: plan.gap + 3.0 * plan.height_sigma + 0.003,
            speed: APPROACH_SPEED,
            stop: StopCondition::ForceAbove {
                newtons: CONTACT_FORCE,
            },
        },
        plane: s.base_from_target.mean().rotation,
        speed: options.speed,
        force: options.force,
        catch: CATCH_FRACTION * ctx.description.limits.max_force_n,
        timeout: options.timeout,
    };
    let mut searched = Searched::default();
    if let Err(stop) = search_passes(ctx, &passes, &mut searched) {
        out.record.search_time_s = searched.t0.map(|t0| ctx.now() - t0);
        return Err(stop);
    }
    if searched.no_resistance {
        out.log.approximations.push(
            "the approach met no resistance: the hole passed over the pin without a search"
                .to_string(),
        );
    }
    let record = &mut out.record;
    record.second_pass = Some(searched.passes.iter().any(|(_, second, _)| *second));
    record.search_time_s = Some(searched.search_time);
    record.path_length_m = Some(
        searched
            .passes
            .iter()
            .map(|(_, _, p)| p.windows(2).map(|p| (p[1] - p[0]).norm()).sum::<f64>())
            .sum(),
    );
    record.catches = Some(searched.catches);
    if plan.turns.turns.len() > 1
        && let Some(search) = record
            .second_pin
            .as_mut()
            .and_then(|p| p.rotation_search.as_mut())
    {
        search.passes = Some(searched.passes.len());
        search.found_at_turn_rad = searched
            .passes
            .last()
            .filter(|_| searched.found)
            .map(|(j, _, _)| -plan.turns.turns[*j]);
    }
    if !searched.found {
        let covered_mass = covered_mass(&plan, &searched);
        record.covered_mass = Some(covered_mass);
        return Ok(StepOutcome::HoleNotFound { covered_mass });
    }
    if let Some(q) = searched.passes.last().and_then(|(_, _, p)| p.last()) {
        record.found_at_offset_m = Some([q.x, q.y]);
    }
    let outcome = push_home(ctx, &s, &plan, searched.touched, options.force, record)?;
    if !outcome.is_ok() {
        return Ok(outcome);
    }
    // In, the relative position is known to the clearance: uniform over a
    // disc of radius c, σ = c/2 per axis.
    record.relative_sigma_after_m = Some(s.clearance / 2.0);
    out.log.approximations.push(format!(
        "{} on {}: the relative position collapsed to the clearance (σ {:.2} mm); the parts' own beliefs are not fused with it",
        s.moving.name,
        s.target.name,
        s.clearance / 2.0 * 1e3
    ));
    Ok(StepOutcome::Ok)
}
