//! The insertion's plan in the executor: the contact pose and the draws of
//! the relative belief (from the store, the robot's error and the cell's
//! description), the second pin's plan, the region and the pattern, and the
//! trace's record of them. The planning itself is `plan::insert`'s.

use super::{
    APPROACH_GAP, APPROACH_SPEED, DEPTH_DROP, MAX_PECKS, OFFSET_SAMPLES, PECK_LIFT, Setup,
    TURN_LIFT,
};
use crate::check::{Insert, Spiral};
use crate::exec::store::jointly_with_camera;
use crate::exec::{Context, ExecError, Step};
use crate::plan::insert::{
    ContactPose, FaceCarry, OffsetDraws, PairPoints, RotationPlan, SearchRegion, SecondPair,
    SecondPin, contact_pose, offset_draws, plan_second_pin,
};
use crate::record::{
    InsertRecord, PatternRecord, PeckRecord, PoseRecord, Refusal, RegionRecord, SecondPinRecord,
};
use crate::search::pattern::Coverage;
use crate::search::pattern::lower_bound_length;
use crate::search::{Ellipse, Pattern, Pecks};
use nalgebra::{Isometry3, Matrix2, Point3, Vector2, Vector3};

/// The plan of the motion and the search.
pub(super) struct Plan {
    pub(super) draws: OffsetDraws,
    pub(super) height_sigma: f64,
    pub(super) turns: RotationPlan,
    pub(super) region: Ellipse,
    pub(super) pattern: Pattern,
    /// Pecks instead of the pattern, for a target a sliding press drags.
    pub(super) pecks: Option<Pecks>,
    /// The pattern's spacing and the effective capture width (m).
    pub(super) w: f64,
    pub(super) capture: f64,
    /// The turns' pivot and the target feature's axis (base frame).
    pub(super) goal: Point3<f64>,
    pub(super) axis: Vector3<f64>,
    /// The tool now, and at the first contact (its orientation aligns the
    /// held feature with the target's).
    pub(super) tool: Isometry3<f64>,
    pub(super) contact_tool: Isometry3<f64>,
    /// How far above the contact the approach starts (m).
    pub(super) gap: f64,
    /// How far off its mate the second feature may be at a turn and still
    /// go in (m).
    pub(super) second_reach: f64,
}

/// Plans the insertion at the beliefs' means, samples its relative belief
/// at the planned contact pose and fits the region and the pattern; a
/// refusal of the second pin's plan ends it before anything moves.
pub(super) fn plan(
    ctx: &mut Context<'_>,
    insert: &Insert,
    s: &Setup,
    tool: Isometry3<f64>,
    out: &mut Step<InsertRecord>,
) -> Result<Result<Plan, Refusal>, ExecError> {
    let held_mean = tool * s.held_gaussian.mean();
    let first = PairPoints {
        moving: s.moving_point,
        target: s.target_point,
    };
    let ContactPose {
        axis,
        goal,
        contact_tool,
    } = contact_pose(
        &tool,
        &held_mean,
        s.base_from_target.mean(),
        &first,
        s.second.as_ref(),
        (s.moving_out, s.target_out),
    );
    let draws = relative_draws(ctx, s, &first, &contact_tool, out)?;
    let truth = Truth::at(ctx, s, &tool, &contact_tool);
    let w = insert
        .search
        .pitch
        .unwrap_or(ctx.description.search.spacing_ratio * s.clearance)
        .max(1e-5);
    let (turns, second_pin) = match second_pair(insert, s, &draws, w, &truth, out) {
        Ok(planned) => planned,
        Err(reason) => return Ok(Err(reason)),
    };
    out.record.second_pin = second_pin;
    let relative_yaw = {
        let r = (s.base_from_target.mean().rotation.inverse() * held_mean.rotation)
            .to_rotation_matrix();
        r[(1, 0)].atan2(r[(0, 0)])
    };
    let capture = (ctx.description.search.capture_ratio * s.clearance).max(1e-5);
    let moments = draws.moments();
    let (region, pattern, coverage) =
        region_and_pattern(insert, s, &draws, moments, relative_yaw, (w, capture), out);
    out.record.contact_tool = Some(PoseRecord::from(&contact_tool));
    if let Some(q) = truth.offset {
        let (mean, cov) = moments;
        let d = q - mean;
        out.record.true_offset_m = Some([q.x, q.y]);
        out.record.true_offset_nees = cov.try_inverse().map(|inv| (d.transpose() * inv * d)[0]);
    }
    let height_sigma = draws.height_sigma();
    let pecks = pecked(ctx, s, &draws, capture, &coverage, turns.turns.len(), out);
    let plan = Plan {
        draws,
        height_sigma,
        turns,
        region,
        pattern,
        pecks,
        w,
        capture,
        goal,
        axis,
        tool,
        contact_tool,
        gap: APPROACH_GAP + 3.0 * height_sigma,
        // How far off its mate the second feature may be at a turn and
        // still go in: the first may sit anywhere within the clearance c of
        // its own mate, so both go in where two discs of radius c, `m`
        // apart, overlap, which they do while m ≤ 2c (the press finds the
        // lens: with the first in, the part slides within its clearance).
        // In the sim, at c = 0.5 mm, over seeds 0–249 of
        // `tasks/double_pin_rotation.task`: the 246 that went in at the
        // first turn were up to 0.976 mm off there, the 4 that did not
        // 1.043 mm and more. It was 2c − w/2, which predicted a further
        // turn in one run of eight. Never below half the turns' arc, w/2,
        // for the turns to cover every ψ between them.
        second_reach: (2.0 * s.clearance).max(w / 2.0),
    };
    if plan.turns.turns.len() > 1 {
        let settle = ctx.description.robot.settle_s;
        rotation_search_times(insert, &plan, &coverage, settle, out);
    }
    Ok(Ok(plan))
}

/// The relative belief's draws at the planned contact pose (the gap
/// closed): each from a draw of the robot's error, of the held belief and
/// of the target's, the target drawn through the camera the held
/// particles were drawn with when both share it.
fn relative_draws(
    ctx: &mut Context<'_>,
    s: &Setup,
    first: &PairPoints,
    contact_tool: &Isometry3<f64>,
    out: &mut Step<InsertRecord>,
) -> Result<OffsetDraws, ExecError> {
    let n = OFFSET_SAMPLES;
    let held = s.held.draws(n, &mut ctx.rng);
    let (parts, cameras) = (held.poses, held.cameras);
    // The tool with the arm's error each held particle was grasped with:
    // the same arm, the same error.
    let errors = match held.robot {
        Some(errors) => errors,
        None => {
            out.log.approximations.push(format!(
                "{}: the arm's error at the grasp is not kept; drawn afresh for the insertion",
                s.moving.name
            ));
            ctx.robot_errors(n)
        }
    };
    let tools: Vec<Isometry3<f64>> = errors.iter().map(|e| e.apply(contact_tool)).collect();
    let (moving_name, target_name) = (&s.moving.name, &s.target.name);
    let target = ctx.store.get(target_name).cloned();
    let joint = match (&cameras, &target) {
        (Some(held_camera), Some(target)) if !ctx.config.independent => jointly_with_camera(
            target,
            &held_camera.camera,
            held_camera.shared(),
            &mut ctx.rng,
        )
        .map(|draws| (held_camera.camera.clone(), draws)),
        _ => None,
    };
    let targets: Vec<Isometry3<f64>> = match joint {
        Some((camera, draws)) => {
            out.log.approximations.push(format!(
                "{moving_name} and {target_name}: drawn jointly through `{camera}`, whose pose error they share{}{}",
                if cameras.as_ref().is_some_and(|c| c.intrinsics.is_some()) {
                    " and its calibration's"
                } else {
                    ""
                },
                if cameras.as_ref().is_some_and(|c| c.tables.is_some()) {
                    ", and the table's error the held part was grasped with"
                } else {
                    ""
                }
            ));
            draws
        }
        None => {
            out.log.approximations.push(format!(
                "{moving_name} and {target_name}: their beliefs are taken as independent"
            ));
            s.base_from_target.sample(n, &mut ctx.rng).poses().to_vec()
        }
    };
    Ok(offset_draws(
        &tools,
        &parts,
        &targets,
        first,
        s.second.as_ref(),
        s.target_out,
    ))
}

/// For the trace only: where the held features truly are relative to the
/// target's at the planned contact pose, when the cell knows (estimators
/// never see it). The held part rides in the hand, which goes where it is
/// sent up to the arm's error: the truth gives the hand's true pose now
/// (the held part's pose in the base and in the hand), the arm its reading
/// `tool`, and the hand at contact is off the planned pose as much.
struct Truth {
    /// The first held feature's offset from its mate (target plane, m).
    offset: Option<Vector2<f64>>,
    /// The second's misalignment once the first is aligned (m).
    misalignment: Option<[f64; 2]>,
}

impl Truth {
    fn at(
        ctx: &Context<'_>,
        s: &Setup,
        tool: &Isometry3<f64>,
        contact_tool: &Isometry3<f64>,
    ) -> Truth {
        let truly = |point: &Vector3<f64>| {
            let t = ctx.truth()?;
            let held = t.part_in_gripper(&s.moving.name)?;
            let hand = t.part_in_base(&s.moving.name)? * held.inverse();
            let error = hand.translation.vector - tool.translation.vector;
            let contact = Isometry3::from_parts(
                (contact_tool.translation.vector + error).into(),
                hand.rotation * tool.rotation.inverse() * contact_tool.rotation,
            );
            let b = t.part_in_base(&s.target.name)?;
            Some(b.inverse() * ((contact * held) * Point3::from(*point)))
        };
        let first = truly(&s.moving_point);
        let misalignment = s.second.as_ref().and_then(|second| {
            let (q1, q2) = (first?, truly(&second.moving)?);
            let (d1, d2) = (q1.coords - s.target_point, q2.coords - second.target);
            Some([d2.x - d1.x, d2.y - d1.y])
        });
        Truth {
            offset: first.map(|q| Vector2::new(q.x - s.target_point.x, q.y - s.target_point.y)),
            misalignment,
        }
    }
}

/// With two pairs, the pattern searches for the first; the second must
/// then be within its clearance of its hole over ±kσ of the rotation belief
/// about the first's axis, or the pattern is repeated at turns. One turn of
/// 0 and no record with one pair.
fn second_pair(
    insert: &Insert,
    s: &Setup,
    draws: &OffsetDraws,
    w: f64,
    truth: &Truth,
    out: &mut Step<InsertRecord>,
) -> Result<(RotationPlan, Option<SecondPinRecord>), Refusal> {
    let Some(second) = &s.second else {
        return Ok((RotationPlan::none(), None));
    };
    let geometry = SecondPair {
        line: (second.target - s.target_point).xy(),
        target_out: s.target_out,
        clearance: s.clearance,
        spacing: w,
        k: insert.rotate_bound_sigma,
    };
    match plan_second_pin(&draws.misalignments, &geometry, &s.target.name) {
        SecondPin::Refused { mut record, reason } => {
            record.true_misalignment_m = truth.misalignment;
            out.record.second_pin = Some(record);
            Err(reason)
        }
        SecondPin::Planned {
            turns,
            mut record,
            note,
        } => {
            record.true_misalignment_m = truth.misalignment;
            out.log.approximations.push(note);
            Ok((turns, Some(record)))
        }
    }
}

/// The region (cut to where the held face carries the other end) and the
/// pattern in it, with their record and the log of what was cut or fell
/// back.
fn region_and_pattern(
    insert: &Insert,
    s: &Setup,
    draws: &OffsetDraws,
    (mean, cov): (Vector2<f64>, Matrix2<f64>),
    relative_yaw: f64,
    (w, capture): (f64, f64),
    out: &mut Step<InsertRecord>,
) -> (Ellipse, Pattern, Coverage) {
    let options = &insert.search;
    let k = options.coverage_sigma;
    let moving_half = s.moving.size.xy() / 2.0;
    let carry = FaceCarry {
        edge: Vector2::new(
            moving_half.x - s.moving_feature.position.x.abs(),
            moving_half.y - s.moving_feature.position.y.abs(),
        ),
        end_radius: s.target_feature.radius.min(s.moving_feature.radius),
        relative_yaw,
    };
    let fitted = SearchRegion::fit(draws, k, &carry);
    if let Some(error) = &fitted.fallback {
        out.log.approximations.push(format!(
            "the enclosing ellipse could not be fitted ({error}); the {k}σ ellipse of the samples' Gaussian is searched"
        ));
    }
    let region = fitted.ellipse;
    if fitted.scale < 1.0 {
        out.log.approximations.push(format!(
            "the search region is cut to {:.1} × {:.1} mm, where {}'s face still carries {}'s end: {:.1}σ of the belief is searched, not {k}σ",
            2.0 * region.major * 1e3,
            2.0 * region.minor * 1e3,
            s.moving.name,
            s.target.name,
            k * fitted.scale
        ));
    }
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
    record.relative_sigma_before_m = Some([s1, s2]);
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
    record.path_m = Some(
        pattern
            .waypoints
            .iter()
            .step_by(pattern.waypoints.len().div_ceil(400).max(1))
            .map(|p| [p.x, p.y])
            .collect(),
    );
    (region, pattern, coverage)
}

/// Pecks in place of the pattern when the target sits free on another
/// part's pin (a sliding press drags it: `drag.rs`), with their record; the
/// predicted time becomes theirs. A rotation search keeps its pattern (its
/// passes lift off between turns already), and says so.
fn pecked(
    ctx: &Context<'_>,
    s: &Setup,
    draws: &OffsetDraws,
    capture: f64,
    coverage: &Coverage,
    turns: usize,
    out: &mut Step<InsertRecord>,
) -> Option<Pecks> {
    let seat = ctx.store.seat_of(&s.target.name)?;
    seat.pinned?;
    let target = &s.target.name;
    if turns > 1 {
        out.log.approximations.push(format!(
            "{target}: free on {}'s pin, searched by sliding at each turn (pecks are for one pin): the press may drag it",
            seat.target
        ));
        return None;
    }
    let pecks = Pecks::plan(
        &draws.offsets,
        capture / 2.0,
        coverage.covered_mass,
        MAX_PECKS,
    );
    // Each peck after the first: the lift and its own step as minimum-jerk
    // moves (1.875 × distance / peak speed), the press down at speed, and
    // the arm's rests: before each of the three motions and after each of
    // the two free moves. The peck that goes in presses on through the
    // press's whole travel, 2 × DEPTH_DROP further.
    let count = pecks.expected_count();
    let settle = ctx.description.robot.settle_s;
    let caught_later = pecks.covered_mass() - pecks.masses[0];
    let predicted = pecks.expected_cost(|step| {
        (1.875 * (PECK_LIFT + step) + PECK_LIFT) / APPROACH_SPEED + 5.0 * settle
    }) + caught_later.max(0.0) * 2.0 * DEPTH_DROP / APPROACH_SPEED;
    out.log.approximations.push(format!(
        "{target}: free on {}'s pin: searched by {} pecks (lift {:.1} mm, step, press along the axis), not by sliding across it, which drags it",
        seat.target,
        pecks.points.len(),
        PECK_LIFT * 1e3
    ));
    out.record.pecks = Some(PeckRecord {
        count: pecks.points.len(),
        reach_m: pecks.reach,
        covered_mass: pecks.covered_mass(),
        expected_count: count,
        points_m: pecks.points.iter().map(|p| [p.x, p.y]).collect(),
    });
    out.record.predicted_expected_time_s = Some(predicted);
    Some(pecks)
}

/// The time from one turn's pass to the next's first contact, as
/// `search_passes` moves: up off the pins by the lift, turned, down to the
/// approach's start and the approach's gap down to contact, at the
/// approach's speed (the free moves minimum-jerk, 1.875 × distance / peak
/// speed), with the arm's `settle` (s) before each of the five motions and
/// after each of the three free moves. The turn itself (hundredths of a
/// second) is not counted.
fn reposition_time(gap: f64, settle: f64) -> f64 {
    let lift = gap.max(TURN_LIFT);
    (1.875 * (lift + (lift - gap)) + gap) / APPROACH_SPEED + 8.0 * settle
}

/// A rotation search's predicted time (the expected passes before the turn
/// that catches, each with a lift-off and an approach) and its lower bound
/// over (offset, turn); the log says when every turn's pattern
/// outlasts the timeout.
fn rotation_search_times(
    insert: &Insert,
    plan: &Plan,
    coverage: &Coverage,
    settle: f64,
    out: &mut Step<InsertRecord>,
) {
    let options = &insert.search;
    let speed = options.speed;
    let turns = &plan.turns;
    let extra = turns.expected_extra_passes(plan.second_reach);
    let reposition = reposition_time(plan.gap, settle);
    let record = &mut out.record;
    record.predicted_expected_time_s =
        Some((coverage.expected_length + extra * coverage.length) / speed + extra * reposition);
    // A pass at a turn catches the offsets within the capture's strip and
    // the turns that leave the second feature within `second_reach` of its
    // mate, 2 × second_reach of arc; the offset's own bound holds for any
    // search of the pair too, and is the larger when the turn's catch
    // exceeds its belief (the sim's pins catch 2 mm of arc, the turn's σ
    // is 0.5 mm of it on `tasks/double_pin_rotation.task`).
    let joint = turns.lower_bound_length(
        &plan.draws.offsets,
        plan.capture,
        2.0 * plan.second_reach / turns.spacing,
    );
    record.lower_bound_offset_turn_s =
        Some((joint / speed).max(record.lower_bound_offset_s.unwrap_or(0.0)));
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
