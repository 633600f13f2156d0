//! The insertion's motions: the approach, the search passes over the turns
//! of the plan (with lift-off on a caught rim), and what they covered.

use super::plan::Plan;
use super::{
    APPROACH_SPEED, CATCH_FRACTION, CONTACT_FORCE, DEPTH_DROP, LIFT_OFF, MAX_CATCHES, PECK_LIFT,
    Setup, TRAVEL_CLEARANCE, TURN_LIFT,
};
use crate::cell::{
    CompliantPath, FeatureShape, GuardedMove, GuardedOutcome, PathOutcome, StopCondition,
    StopReason,
};
use crate::check::Insert;
use crate::exec::{Context, Step, Stop};
use crate::plan::insert::{RotationPlan, turned_about};
use crate::record::InsertRecord;
use crate::search::Pecks;
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector2, Vector3};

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
pub(super) struct Searched {
    /// Per pass followed: its turn, whether it reached the points half a
    /// spacing across, and the points it went through.
    pub(super) passes: Vec<(usize, bool, Vec<Vector2<f64>>)>,
    pub(super) found: bool,
    /// The cell time of the first contact, when the clock started.
    pub(super) t0: Option<f64>,
    /// Where the last approach touched (none when it met no resistance).
    pub(super) touched: Option<Isometry3<f64>>,
    pub(super) catches: usize,
    /// From the first contact (s).
    pub(super) search_time: f64,
    /// An approach went all the way down: the holes were over the pins.
    pub(super) no_resistance: bool,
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
            // Up off the pins, turned, and down again. The lift is at least
            // the approach's own gap at a camera's height σ: a belief that
            // knows the height from the table leaves a gap of 5 mm, and a
            // turn over that little swung a pin into the target (41 N, seed
            // 108 of `tasks/double_pin_rotation.task`).
            let here = ctx.cell(|c, _| c.tool_pose())?;
            let lift = plan.gap.max(TURN_LIFT);
            let lifted = Isometry3::from_parts(
                Translation3::from(here.translation.vector + plan.axis * lift),
                here.rotation,
            );
            // Turned up there, then straight down to the approach's start.
            let turned_high = Isometry3::from_parts(
                Translation3::from(turned.translation.vector + plan.axis * (lift - plan.gap)),
                turned.rotation,
            );
            for (pose, v) in [
                (lifted, APPROACH_SPEED),
                (turned_high, plan.free),
                (turned, APPROACH_SPEED),
            ] {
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

/// Pecks in order from the first contact (the first peck) until one goes
/// down: each lifts [`PECK_LIFT`] off, steps to its point and presses along
/// the axis, all at the approach's speed (lifted, the step presses nothing:
/// the search's path speed is for sliding). A peck that goes
/// [`DEPTH_DROP`] deeper than the first contact (or meets nothing) has
/// found the hole. Nothing slides across the target.
fn peck_passes(
    ctx: &mut Context<'_>,
    plan: &Passes<'_>,
    pecks: &Pecks,
    searched: &mut Searched,
) -> Result<(), Stop> {
    let down = Unit::new_normalize(-plan.axis);
    let contact = match ctx.cell(|c, k| c.guarded_move(&plan.approach, k))? {
        GuardedOutcome::Contact { base_from_tool, .. } => base_from_tool,
        GuardedOutcome::NoContact { .. } => {
            searched.no_resistance = true;
            searched.found = true;
            searched.passes.push((0, false, Vec::new()));
            return Ok(());
        }
    };
    searched.touched = Some(contact);
    let t0 = ctx.now();
    searched.t0 = Some(t0);
    let centre = contact.translation.vector;
    let mut visited = vec![pecks.points[0]];
    let press = GuardedMove {
        direction: down,
        travel: PECK_LIFT + 2.0 * DEPTH_DROP,
        speed: APPROACH_SPEED,
        stop: StopCondition::ForceAbove {
            newtons: CONTACT_FORCE,
        },
    };
    let mut here = contact;
    for q in &pecks.points[1..] {
        if ctx.now() - t0 >= plan.timeout {
            break;
        }
        let at = centre - plan.plane * Vector3::new(q.x, q.y, 0.0);
        let lifted = Isometry3::from_parts(
            Translation3::from(here.translation.vector + plan.axis * PECK_LIFT),
            contact.rotation,
        );
        let over = Isometry3::from_parts(
            Translation3::from(at + plan.axis * PECK_LIFT),
            contact.rotation,
        );
        ctx.cell(|c, k| c.move_to(&lifted, APPROACH_SPEED, k))?;
        ctx.cell(|c, k| c.move_to(&over, APPROACH_SPEED, k))?;
        visited.push(*q);
        let end = match ctx.cell(|c, k| c.guarded_move(&press, k))? {
            GuardedOutcome::Contact { base_from_tool, .. } => base_from_tool,
            GuardedOutcome::NoContact { .. } => {
                searched.found = true;
                break;
            }
        };
        here = end;
        if (end.translation.vector - centre).dot(&down) >= DEPTH_DROP {
            searched.found = true;
            break;
        }
    }
    searched.passes.push((0, false, visited));
    searched.search_time = ctx.now() - t0;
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

/// Lift clear of everything, over the contact, down to the start of the
/// approach, turned to the first turn of the plan.
pub(super) fn approach(
    ctx: &mut Context<'_>,
    s: &Setup,
    plan: &Plan,
) -> Result<Isometry3<f64>, Stop> {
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
pub(super) fn covered_mass(plan: &Plan, searched: &Searched) -> f64 {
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

/// The search: the passes of the plan from `start` until the depth drops
/// or the time is out, with its figures in the record (also the time so
/// far on a fault or a cancel).
pub(super) fn search(
    ctx: &mut Context<'_>,
    insert: &Insert,
    s: &Setup,
    plan: &Plan,
    start: Isometry3<f64>,
    out: &mut Step<InsertRecord>,
) -> Result<Searched, Stop> {
    let options = &insert.search;
    let passes = Passes {
        list: passes(plan),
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
    let done = match &plan.pecks {
        Some(pecks) => peck_passes(ctx, &passes, pecks, &mut searched),
        None => search_passes(ctx, &passes, &mut searched),
    };
    if let Err(stop) = done {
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
    Ok(searched)
}
