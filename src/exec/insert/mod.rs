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
//!    push to depth with the wrist re-centred where the hand is. A target
//!    free on another part's pin is searched by pecks instead
//!    (`search::Pecks`: lift, step, press along the axis, on a hexagonal
//!    lattice of the capture's radius, greedy in the belief's mass): a
//!    press sliding across it drags it and tips it within that pin's
//!    clearance (`drag.rs`), whatever its force, and the pecks still turn
//!    it a little about the pin (`drag::peck_turn`).
//! 5. **Measurement.** Home, the held feature is on the target's axis to
//!    the clearance: fused into both parts' beliefs (`fuse.rs`), and the
//!    part seated on the target's face for its release.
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
//! The planning (the contact pose, the draws, the region, the turns) is
//! `plan::insert`'s; the step reads as its phases: [`setup`], [`plan`]
//! (`plan.rs`: the plan in the executor and its record), [`approach`] and
//! [`search`] (`search.rs`: the motions), [`push_home`], [`fuse::fuse`].

mod drag;
mod fuse;
mod plan;
mod search;

use crate::belief::PoseGaussian;
use crate::cell::{FeatureGeometry, GuardedMove, GuardedOutcome, PartGeometry, StopCondition};
use crate::check::Insert;
use crate::estimate::surface::Face;
use crate::exec::store::{PartBelief, Pinned, Seat};
use crate::exec::trace::StepOutcome;
use crate::exec::{Context, ExecError, Step, Stop};
use crate::plan::insert::{PairPoints, clearance, feature_end};
use crate::record::InsertRecord;
use nalgebra::{Isometry3, Unit, Vector3};
use plan::{Plan, plan};
use search::{approach, covered_mass, search};

/// Samples of the offset belief.
const OFFSET_SAMPLES: usize = 2000;
/// The held feature starts this far above the target feature, plus 3σ of
/// the height offset (m).
const APPROACH_GAP: f64 = 0.005;
/// The least lift before a turn of a rotation search (m).
const TURN_LIFT: f64 = 0.012;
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
/// A peck's lift above the contact before its step (m): clear of a face
/// tilted by a camera's 0.3° over the few millimetres of a step.
const PECK_LIFT: f64 = 5e-4;
/// At most this many pecks: 0.45 mm cells over a 12 × 12 mm region.
const MAX_PECKS: usize = 800;
/// Push-in: speed (m/s) and how short of full depth still counts (m).
const PUSH_SPEED: f64 = 0.005;
const DEPTH_TOLERANCE: f64 = 1.5e-3;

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
    // The target's particles too stay as they are, to be drawn jointly.
    let (_, base_from_target) = ctx
        .store
        .gaussian(&target.name, &fit, Some(&mut out.log))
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
    let searched = search(ctx, insert, &s, &plan, start, out)?;
    if plan.pecks.is_some() {
        let pressed = out.record.search_time_s.unwrap_or(0.0);
        drag::peck_turn(ctx, &s.target.name, pressed, &mut out.log);
    } else if out.record.path_length_m.is_some_and(|l| l > 0.0) {
        let pressed = out.record.search_time_s.unwrap_or(0.0);
        drag::drag(ctx, &s.target.name, pressed, &mut out.log);
    }
    let record = &mut out.record;
    if !searched.found {
        let covered_mass = covered_mass(&plan, &searched);
        record.covered_mass = Some(covered_mass);
        out.log.approximations.push(format!(
            "{} on {}: the searched region held {:.0} % of the offset belief and not the hole; that evidence is not used: nothing is fused into either part's belief",
            s.moving.name,
            s.target.name,
            covered_mass * 100.0
        ));
        return Ok(StepOutcome::HoleNotFound { covered_mass });
    }
    if let Some(q) = searched.passes.last().and_then(|(_, _, p)| p.last()) {
        record.found_at_offset_m = Some([q.x, q.y]);
    }
    let outcome = push_home(
        ctx,
        &s,
        &plan,
        searched.touched,
        insert.search.force,
        record,
    )?;
    if !outcome.is_ok() {
        return Ok(outcome);
    }
    // Home: the insertion measures both parts (see `fuse`).
    let tool = ctx.cell(|c, _| c.tool_pose())?;
    let mut pairs = vec![fuse::Pair {
        moving: s.moving_point,
        target: s.target_point,
        clearance: s.clearance,
    }];
    if let Some(second) = &s.second {
        pairs.push(fuse::Pair {
            moving: second.moving,
            target: second.target,
            clearance: s.clearance,
        });
    }
    let fused = fuse::fuse(ctx, &s.moving.name, &s.target.name, &tool, &pairs)?;
    // The held part's face sits on the target's, which its release
    // conditions on, each particle on its own draw of the target.
    let sign = |z: f64| if z >= 0.0 { 1.0 } else { -1.0 };
    let (m, t) = (&s.moving_feature.position, &s.target_feature.position);
    ctx.store.seat(
        &s.moving.name,
        Some(Seat {
            target: s.target.name.clone(),
            face_point: *t,
            face_normal: Vector3::z() * sign(t.z),
            face: Face {
                axis: Vector3::z() * sign(m.z),
                half: m.z.abs(),
                name: if m.z >= 0.0 { "+z" } else { "-z" },
            },
            target_draws: Some(fused.target_draws),
            pinned: Some(Pinned {
                point: *m,
                clearance: s.clearance,
            }),
        }),
    );
    // In, the relative position is known to the clearance: within the
    // disc of radius c, σ = c/2 per axis (see `fuse`).
    out.record.relative_sigma_after_m = Some(fuse::offset_sigma(s.clearance));
    out.log.approximations.push(format!(
        "{} on {}: the feature{} on the target's axis to the clearance (σ {:.2} mm) fused into both parts (ensemble Kalman over their {} draws); the depth and tilts wait for the release's seat",
        s.moving.name,
        s.target.name,
        if pairs.len() > 1 { "s" } else { "" },
        fuse::offset_sigma(s.clearance) * 1e3,
        if fused.joint { "joint" } else { "independent" }
    ));
    Ok(StepOutcome::Ok)
}
