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
//! turns about the first target feature's axis ([`RotationPlan`]): the
//! turns step the second feature's arc by at most the pattern's spacing
//! over `±kσ` of the rotation belief about that axis, the mean first, then
//! alternately either side. Each further turn lifts off, turns and
//! approaches again; the pass half a spacing across comes after all the
//! turns. Both pins have the same length here, so the first cannot be
//! found alone (the paper tilts the part for that): each pass is a search
//! in the offset and the turn at once, and its drop means both are in.
//! The step refuses before moving when the misalignment along the line of
//! the features exceeds the clearance (no turn closes it) or the plan
//! would take more than [`MAX_TURNS`] turns.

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

/// At most this many turns in a rotation search: beyond, the step refuses
/// (the search would take that many patterns), and says what would help.
const MAX_TURNS: usize = 15;

/// The turns of a rotation search about the first feature's axis. `ψ` is
/// the second feature's angular misalignment about that axis once the
/// first pair is aligned (the draws' `d·n / L`, `n` across the line of the
/// features, `L` their spacing); the turns `ψⱼ = μ + j Δ` step it by `Δ`
/// (the second feature's arc `L Δ` at most the pattern's spacing) out to
/// `μ ± kσ`, nearest the mean first. Turning the part by `−ψⱼ` cancels
/// `ψⱼ`.
struct RotationPlan {
    /// The draws' ψ (rad), in the order of the offset draws; empty for no
    /// rotation search.
    psi: Vec<f64>,
    mean: f64,
    sigma: f64,
    step: f64,
    k: f64,
    /// The features' spacing (m).
    spacing: f64,
    /// The ψⱼ, in the order they are searched.
    turns: Vec<f64>,
}

impl RotationPlan {
    /// One turn of 0: no rotation search.
    fn none() -> RotationPlan {
        RotationPlan {
            psi: Vec::new(),
            mean: 0.0,
            sigma: 0.0,
            step: 0.0,
            k: 0.0,
            spacing: 1.0,
            turns: vec![0.0],
        }
    }

    fn new(psi: &[f64], k: f64, step: f64, spacing: f64) -> RotationPlan {
        let n = psi.len().max(1) as f64;
        let mean = psi.iter().sum::<f64>() / n;
        let sigma =
            (psi.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
        let step = step.max(1e-9);
        // Cells of width Δ about the turns cover μ ± kσ.
        let reach = ((k * sigma / step) - 0.5).ceil().max(0.0) as i64;
        let turns = std::iter::once(0)
            .chain((1..=reach).flat_map(|j| [j, -j]))
            .map(|j| mean + j as f64 * step)
            .collect();
        RotationPlan {
            psi: psi.to_vec(),
            mean,
            sigma,
            step,
            k,
            spacing,
            turns,
        }
    }

    /// The first turn, in search order, that brings draw `i`'s second
    /// feature within `half_width` of its mate (its arc `L |ψ − ψⱼ|`).
    fn first_turn_of(&self, i: usize, half_width: f64) -> Option<usize> {
        (0..self.turns.len()).find(|&j| self.catches(j, i, half_width))
    }

    /// Whether turn `j` brings draw `i`'s second feature within
    /// `half_width` of its mate (always, without a rotation search).
    fn catches(&self, j: usize, i: usize, half_width: f64) -> bool {
        self.psi
            .get(i)
            .is_none_or(|psi| self.spacing * (self.turns[j] - psi).abs() <= half_width)
    }

    /// The expected number of turns searched before the one that catches
    /// the second feature within `half_width`, for a draw some turn catches.
    fn expected_extra_passes(&self, half_width: f64) -> f64 {
        let ranks: Vec<usize> = (0..self.psi.len())
            .filter_map(|i| self.first_turn_of(i, half_width))
            .collect();
        ranks.iter().sum::<usize>() as f64 / ranks.len().max(1) as f64
    }

    /// The lower bound on the expected path length of any search of the
    /// joint Gaussian of (offset, ψ) that sweeps `capture × capture_psi` of
    /// it per unit length: the volume of the Mahalanobis ball through the
    /// truth, `(4π/3) r³ √det S` with `E[r³] = 8√2/√π` for three degrees of
    /// freedom (the 2-D bound's `π r² √det S` with `E[r²] = 2`).
    fn lower_bound_length(&self, offsets: &[Vector2<f64>], capture: f64, capture_psi: f64) -> f64 {
        let n = offsets.len().min(self.psi.len());
        if n < 2 {
            return 0.0;
        }
        let points: Vec<Vector3<f64>> = (0..n)
            .map(|i| Vector3::new(offsets[i].x, offsets[i].y, self.psi[i]))
            .collect();
        let mean = points.iter().sum::<Vector3<f64>>() / n as f64;
        let cov = points
            .iter()
            .map(|p| (p - mean) * (p - mean).transpose())
            .sum::<nalgebra::Matrix3<f64>>()
            / (n as f64 - 1.0);
        let expected_cube = 8.0 * 2f64.sqrt() / std::f64::consts::PI.sqrt();
        4.0 / 3.0 * std::f64::consts::PI * expected_cube * cov.determinant().max(0.0).sqrt()
            / (capture * capture_psi).max(1e-300)
    }

    fn record(&self) -> serde_json::Value {
        json!({
            "psi_mean_rad": self.mean,
            "psi_sigma_rad": self.sigma,
            "bound_sigma": self.k,
            "step_rad": self.step,
            "turns_rad": self.turns.iter().map(|t| -t).collect::<Vec<_>>(),
        })
    }
}

/// The second pair of an insertion: what its plan needs to know.
struct SecondPair {
    /// From the first target feature to the second, in the target's
    /// plane (m).
    line: Vector2<f64>,
    /// The target features' outward direction along the target's z (±1).
    target_out: f64,
    /// The radial clearance (m).
    clearance: f64,
    /// The pattern's spacing (m).
    spacing: f64,
    /// `rotate-bound`, in σ.
    k: f64,
}

/// What the second pair needs.
enum SecondPin {
    /// The search can run: the turns (one turn of 0 when the clearance
    /// absorbs ±kσ), the trace's record and a line for the log.
    Planned {
        turns: RotationPlan,
        record: serde_json::Value,
        note: String,
    },
    /// The step cannot run; why, before anything moves.
    Refused {
        record: serde_json::Value,
        what: String,
    },
}

/// Plans the second pair from the draws of its misalignment once the first
/// pair is aligned: none when ±kσ of it stays within the clearance, turns
/// about the first feature's axis when a turn can close it, a refusal when
/// the misalignment along the features' line exceeds the clearance (no
/// turn closes that) or the turns would be more than [`MAX_TURNS`].
fn plan_second_pin(misalignments: &[Vector2<f64>], pair: &SecondPair, target: &str) -> SecondPin {
    let (clearance, k_rot) = (pair.clearance, pair.k);
    let m = misalignments.len().max(1) as f64;
    let mean2: Vector2<f64> = misalignments.iter().sum::<Vector2<f64>>() / m;
    let cov2 = misalignments
        .iter()
        .map(|o| (o - mean2) * (o - mean2).transpose())
        .sum::<Matrix2<f64>>()
        / (m - 1.0).max(1.0);
    let spacing = pair.line.norm().max(1e-9);
    let sigma2 = cov2.symmetric_eigenvalues().max().max(0.0).sqrt();
    let reach = mean2.norm() + k_rot * sigma2;
    let mut record = json!({
        "misalignment_mean_m": [mean2.x, mean2.y],
        "misalignment_sigma_m": sigma2,
        "rotation_sigma_rad": sigma2 / spacing,
        "rotate_bound_sigma": k_rot,
        "reach_m": reach,
    });
    if reach <= clearance {
        return SecondPin::Planned {
            turns: RotationPlan::none(),
            record,
            note: format!(
                "the second pin lies within {:.3} mm ({k_rot}σ) of its hole once the first is found, inside the {:.2} mm clearance: no rotation search is needed",
                reach * 1e3,
                clearance * 1e3
            ),
        };
    }
    // Along the line between the features a turn cannot help.
    let along = pair.line / spacing;
    let across = Vector2::new(-along.y, along.x) * pair.target_out;
    let (psi, spread): (Vec<f64>, Vec<f64>) = misalignments
        .iter()
        .map(|d| (d.dot(&across) / spacing, d.dot(&along)))
        .unzip();
    let stretch = {
        let mean = spread.iter().sum::<f64>() / m;
        let sd =
            (spread.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (m - 1.0).max(1.0)).sqrt();
        mean.abs() + k_rot * sd
    };
    if stretch > clearance {
        return SecondPin::Refused {
            record,
            what: format!(
                "a search for the second pin along the line between the pins: with the first found, the second lies up to {:.2} mm ({k_rot}σ) along that line from its hole, beyond the {:.2} mm clearance, and no turn about the first pin's axis closes that",
                stretch * 1e3,
                clearance * 1e3
            ),
        };
    }
    let turns = RotationPlan::new(&psi, k_rot, pair.spacing / spacing, spacing);
    record["rotation_search"] = turns.record();
    if turns.turns.len() > MAX_TURNS {
        return SecondPin::Refused {
            what: format!(
                "a rotation search of {} turns (±{k_rot}σ = ±{:.2}° about the first pin's axis in steps of {:.2}°; at most {MAX_TURNS}): localize {target} better first (e.g. `touch localize`)",
                turns.turns.len(),
                (k_rot * turns.sigma).to_degrees(),
                turns.step.to_degrees(),
            ),
            record,
        };
    }
    let note = format!(
        "the second pin lies up to {:.2} mm ({k_rot}σ) from its hole once the first is found, beyond the {:.2} mm clearance: the pattern is repeated at {} turns about the first pin's axis, {:.2}° apart, over ±{:.2}°",
        reach * 1e3,
        clearance * 1e3,
        turns.turns.len(),
        turns.step.to_degrees(),
        (k_rot * turns.sigma).to_degrees()
    );
    SecondPin::Planned {
        turns,
        record,
        note,
    }
}

/// A pose turned by `a` about `axis` through `pivot` (the planned meeting
/// point of the first pair): the held feature stays where it was.
fn turned_about(
    pose: &Isometry3<f64>,
    pivot: &Point3<f64>,
    axis: &Vector3<f64>,
    a: f64,
) -> Isometry3<f64> {
    let q = UnitQuaternion::from_axis_angle(&Unit::new_normalize(*axis), a);
    Isometry3::from_parts(
        Translation3::from(pivot.coords + q * (pose.translation.vector - pivot.coords)),
        q * pose.rotation,
    )
}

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
struct Searched {
    /// Per pass followed: its turn, whether it reached the points half a
    /// spacing across, and the points it went through.
    passes: Vec<(usize, bool, Vec<Vector2<f64>>)>,
    found: bool,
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
/// turns' lift-offs and approaches count. A fault comes with the search
/// time so far, once the clock has started.
fn search_passes(
    ctx: &mut Context<'_>,
    plan: &Passes<'_>,
) -> Result<Searched, (crate::cell::CellError, Option<f64>)> {
    let mut t0: Option<f64> = None;
    let mut searched = Searched {
        passes: Vec::new(),
        found: false,
        touched: None,
        catches: 0,
        search_time: 0.0,
        no_resistance: false,
    };
    let down = Unit::new_normalize(-plan.axis);
    for (index, (j, points, second_from)) in plan.list.iter().enumerate() {
        let j = *j;
        let turned = turned_about(&plan.start, &plan.goal, &plan.axis, -plan.turns.turns[j]);
        if t0.is_some_and(|t0| ctx.cell.now() - t0 >= plan.timeout) {
            break;
        }
        let elapsed = |ctx: &Context<'_>| t0.map(|t0| ctx.cell.now() - t0);
        let same_turn = index > 0 && plan.list[index - 1].0 == j;
        if index > 0 && !same_turn {
            // Up off the pins, turned, and down again.
            let here = ctx.cell(|c| c.tool_pose()).map_err(|e| (e, elapsed(ctx)))?;
            let lifted = Isometry3::from_parts(
                Translation3::from(here.translation.vector + plan.axis * plan.gap),
                here.rotation,
            );
            for (pose, v) in [(lifted, APPROACH_SPEED), (turned, plan.free)] {
                ctx.cell(|c| c.move_to(&pose, v))
                    .map_err(|e| (e, elapsed(ctx)))?;
            }
        }
        let contact = match searched.touched.filter(|_| same_turn) {
            Some(pose) => pose,
            None => match ctx
                .cell(|c| c.guarded_move(&plan.approach))
                .map_err(|e| (e, elapsed(ctx)))?
            {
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
        let t0 = *t0.get_or_insert(ctx.cell.now());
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
        )
        .map_err(|e| (e, Some(ctx.cell.now() - t0)))?;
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
    searched.search_time = t0.map_or(0.0, |t0| ctx.cell.now() - t0);
    Ok(searched)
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
) -> Result<(usize, bool), crate::cell::CellError> {
    let mut from = 0;
    loop {
        let remaining = (press.deadline - ctx.cell.now()).max(0.0);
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
        match ctx.cell(|c| c.follow_compliant(&path, &stop, &CancelToken::new()))? {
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
                ctx.cell(|c| c.move_to(&lifted, APPROACH_SPEED))?;
                let again = GuardedMove {
                    travel: 2.0 * press.lift.norm(),
                    ..press.approach.clone()
                };
                ctx.cell(|c| c.guarded_move(&again))?;
            }
            PathOutcome::Stopped { at_index, .. } => return Ok((from + at_index, false)),
            PathOutcome::Completed { .. } | PathOutcome::Cancelled { .. } => {
                return Ok((waypoints.len().saturating_sub(1), false));
            }
        }
    }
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
    // belief about the first's axis. When it is not, the pattern is
    // repeated at turns about the first feature's axis that step the
    // second's arc by at most the spacing, out to ±kσ (see `RotationPlan`).
    let search = &ctx.description.search;
    let w = insert
        .search
        .pitch
        .unwrap_or(search.spacing_ratio * clearance)
        .max(1e-5);
    let (turns, second_pin) = match &second {
        Some((moving2, target2)) => {
            let true2 = ctx.cell.truth().and_then(|t| {
                let held = t.part_in_gripper(&moving.name)?;
                let b = t.part_in_base(&target.name)?;
                let at_contact = contact_tool * held;
                let q1 = b.inverse() * (at_contact * Point3::from(moving_point));
                let q2 = b.inverse() * (at_contact * Point3::from(*moving2));
                let (d1, d2) = (q1.coords - target_point, q2.coords - target2);
                Some([d2.x - d1.x, d2.y - d1.y])
            });
            let geometry = SecondPair {
                line: (target2 - target_point).xy(),
                target_out,
                clearance,
                spacing: w,
                k: insert.rotate_bound_sigma.unwrap_or(2.0),
            };
            match plan_second_pin(&misalignments, &geometry, &target.name) {
                SecondPin::Refused { mut record, what } => {
                    record["true_misalignment_m"] = json!(true2);
                    result.details = json!({ "second_pin": record });
                    result.outcome = StepOutcome::NotAvailable { what };
                    return Ok(result);
                }
                SecondPin::Planned {
                    turns,
                    mut record,
                    note,
                } => {
                    record["true_misalignment_m"] = json!(true2);
                    result.log.approximations.push(note);
                    (turns, Some(record))
                }
            }
        }
        None => (RotationPlan::none(), None),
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

    // 4. Motion: lift clear, over, down to the start of the approach; the
    // pattern at each turn of the rotation plan (a single turn of 0 unless
    // the second pin needs one), then at each again half a spacing across.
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
    let about_axis = |pose: &Isometry3<f64>, a: f64| turned_about(pose, &goal, &axis, a);
    // How far off its mate the second feature may be at a turn and still go
    // in: the first may sit anywhere within the clearance c of its own
    // mate, so both go in where two discs of radius c, `m` apart, overlap.
    // Taken as caught while that lens's narrowest width, 2c − m, is at
    // least half the pattern's spacing (in the sim, at c = w = 0.5 mm: arcs
    // of 0.61 and 0.67 mm went in at the first turn, one of 0.89 mm did
    // not; `tasks/double_pin_rotation.task`, 40 seeds).
    let second_reach = (2.0 * clearance - w / 2.0).max(w / 2.0);
    if turns.turns.len() > 1 {
        // Each further turn costs a lift off the pins and a new approach.
        let extra = turns.expected_extra_passes(second_reach);
        let reposition = 2.0 * gap / APPROACH_SPEED;
        details["predicted_expected_time_s"] = json!(
            (coverage.expected_length + extra * coverage.length) / speed + extra * reposition
        );
        let bound = turns.lower_bound_length(&offsets, capture, capture / turns.spacing) / speed;
        details["lower_bound_translation_s"] = details["lower_bound_s"].clone();
        details["lower_bound_s"] = json!(bound);
        details["second_pin"]["rotation_search"]["reposition_s"] = json!(reposition);
        // Every turn's pattern to its end: say so when the timeout cuts it.
        let all = turns.turns.len() as f64 * (coverage.length / speed + reposition);
        if all > options.timeout {
            result.log.approximations.push(format!(
                "the pattern at all {} turns takes {all:.0} s, beyond the {:.0} s timeout: the outer turns are searched only if time is left (set `timeout=`)",
                turns.turns.len(),
                options.timeout
            ));
        }
    }
    let first_turn = -turns.turns[0];
    for pose in [
        up,
        about_axis(&over, first_turn),
        about_axis(&start, first_turn),
    ] {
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

    // The search. A rim that catches on the pin raises the lateral force
    // towards the cell's limit: the press is lifted off, set down again
    // where the hand is, and the pattern resumed. The pattern is followed
    // at each turn, then once more at each, half a spacing across its minor
    // axis (its arms between the first pass's): whether a pass drops into
    // the hole is chance near the edge of the capture band (the press
    // sticks and slips), and a second chance there costs only the runs
    // that need it.
    let across = Vector2::new(-region.angle.sin(), region.angle.cos()) * (w / 2.0);
    let shifted: Vec<Vector2<f64>> = pattern.waypoints.iter().map(|q| q + across).collect();
    // Each pass: its turn, its points, where the points half a spacing
    // across begin. With one turn, the two go on in one path.
    let passes: Vec<(usize, Vec<Vector2<f64>>, usize)> = if turns.turns.len() == 1 {
        let both = pattern.waypoints.iter().chain(&shifted).copied().collect();
        vec![(0, both, pattern.waypoints.len())]
    } else {
        let n = turns.turns.len();
        (0..n)
            .map(|j| (j, pattern.waypoints.clone(), usize::MAX))
            .chain((0..n).map(|j| (j, shifted.clone(), 0)))
            .collect()
    };
    let plan = Passes {
        list: passes,
        turns: &turns,
        start,
        goal,
        axis,
        gap,
        free,
        approach,
        plane: target_mean.rotation,
        speed,
        force: options.force,
        catch: CATCH_FRACTION * ctx.description.limits.max_force_n,
        timeout: options.timeout,
    };
    let Searched {
        passes: searched,
        found,
        touched,
        catches,
        search_time,
        no_resistance,
    } = match search_passes(ctx, &plan) {
        Ok(searched) => searched,
        Err((error, elapsed)) => {
            if let Some(elapsed) = elapsed {
                details["search_time_s"] = json!(elapsed);
            }
            result.details = details;
            return Ok(result.fault(error));
        }
    };
    if no_resistance {
        result.log.approximations.push(
            "the approach met no resistance: the hole passed over the pin without a search"
                .to_string(),
        );
    }
    let path_length: f64 = searched
        .iter()
        .map(|(_, _, p)| p.windows(2).map(|p| (p[1] - p[0]).norm()).sum::<f64>())
        .sum();
    details["second_pass"] = json!(searched.iter().any(|(_, second, _)| *second));
    details["search_time_s"] = json!(search_time);
    details["path_length_m"] = json!(path_length);
    details["catches"] = json!(catches);
    if turns.turns.len() > 1 {
        let record = &mut details["second_pin"]["rotation_search"];
        record["passes"] = json!(searched.len());
        record["found_at_turn_rad"] = json!(
            searched
                .last()
                .filter(|_| found)
                .map(|(j, _, _)| -turns.turns[*j])
        );
    }
    if !found {
        // The belief's mass the passes came within capture of: a draw counts
        // where a pass at a turn that catches its second feature passed its
        // offset.
        let r2 = (capture / 2.0).powi(2);
        let near = offsets
            .iter()
            .enumerate()
            .filter(|(i, o)| {
                searched.iter().any(|(j, _, points)| {
                    turns.catches(*j, *i, second_reach)
                        && points.iter().any(|p| (p - *o).norm_squared() <= r2)
                })
            })
            .count();
        let covered_mass = near as f64 / offsets.len().max(1) as f64;
        details["covered_mass"] = json!(covered_mass);
        result.details = details;
        result.outcome = StepOutcome::HoleNotFound { covered_mass };
        return Ok(result);
    }
    if let Some(q) = searched.last().and_then(|(_, _, p)| p.last()) {
        details["found_at_offset_m"] = json!([q.x, q.y]);
    }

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

#[cfg(test)]
mod tests {
    use super::RotationPlan;
    use nalgebra::{Matrix3, Vector2, Vector3};
    use rand::SeedableRng;
    use rand::rngs::StdRng;
    use rand_distr::{Distribution, StandardNormal};

    fn normal(rng: &mut StdRng) -> f64 {
        StandardNormal.sample(rng)
    }

    /// `∫ₐᵇ φ(x) dx` by Simpson's rule (the standard normal's density).
    fn mass(a: f64, b: f64) -> f64 {
        let n = 2000;
        let h = (b - a) / n as f64;
        let f = |x: f64| (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let inner: f64 = (1..n)
            .map(|i| f(a + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 })
            .sum();
        (f(a) + f(b) + inner) * h / 3.0
    }

    #[test]
    fn the_turns_step_out_from_the_mean_and_rank_as_the_gaussian_says() {
        // ψ ~ N(0.01, σ²), steps of σ, ±2σ: five turns, 0, +1, −1, +2, −2.
        let (mean, sigma) = (0.01, 0.02);
        let mut rng = StdRng::seed_from_u64(3);
        let psi: Vec<f64> = (0..40_000)
            .map(|_| mean + sigma * normal(&mut rng))
            .collect();
        let plan = RotationPlan::new(&psi, 2.0, sigma, 0.024);
        let offsets: Vec<f64> = plan.turns.iter().map(|t| (t - mean) / sigma).collect();
        for (got, want) in offsets.iter().zip([0.0, 1.0, -1.0, 2.0, -2.0]) {
            assert!((got - want).abs() < 0.02, "{offsets:?}");
        }
        assert_eq!(plan.turns.len(), 5);
        // Caught within half a step: rank r's cell, by the density.
        let cells = [
            (-0.5, 0.5),
            (0.5, 1.5),
            (-1.5, -0.5),
            (1.5, 2.5),
            (-2.5, -1.5),
        ];
        let p: Vec<f64> = cells.iter().map(|&(a, b)| mass(a, b)).collect();
        let expected =
            p.iter().enumerate().map(|(r, p)| r as f64 * p).sum::<f64>() / p.iter().sum::<f64>();
        let sampled = plan.expected_extra_passes(0.5 * sigma * 0.024);
        assert!(
            (sampled / expected - 1.0).abs() < 0.03,
            "{sampled} vs {expected}"
        );
    }

    #[test]
    fn the_second_pin_is_planned_by_which_way_it_is_off() {
        use super::{SecondPair, SecondPin, plan_second_pin};
        // Pins 24 mm apart along y, 0.5 mm clearance, 0.5 mm spacing, 2σ.
        let pair = SecondPair {
            line: Vector2::new(0.0, 0.024),
            target_out: 1.0,
            clearance: 0.5e-3,
            spacing: 0.5e-3,
            k: 2.0,
        };
        let mut rng = StdRng::seed_from_u64(8);
        let mut draws = |across: f64, along: f64| -> Vec<Vector2<f64>> {
            (0..4000)
                .map(|_| Vector2::new(across * normal(&mut rng), along * normal(&mut rng)))
                .collect()
        };
        let turns = |plan: &SecondPin| match plan {
            SecondPin::Planned { turns, .. } => Ok(turns.turns.len()),
            SecondPin::Refused { what, .. } => Err(what.clone()),
        };
        // 0.1 mm either way: inside the clearance, one turn of 0.
        assert_eq!(
            turns(&plan_second_pin(&draws(1e-4, 1e-4), &pair, "obj1")),
            Ok(1)
        );
        // 0.5 mm across the line (1.2°): ±2σ in 1.19° steps, five turns.
        assert_eq!(
            turns(&plan_second_pin(&draws(5e-4, 1e-5), &pair, "obj1")),
            Ok(5)
        );
        // 0.4 mm along the line: no turn closes it.
        let along = turns(&plan_second_pin(&draws(1e-5, 4e-4), &pair, "obj1"));
        assert!(
            along.as_ref().is_err_and(|w| w.contains("along that line")),
            "{along:?}"
        );
        // 2 mm across (4.8°): 17 turns, more than the plan allows.
        let wide = turns(&plan_second_pin(&draws(2e-3, 1e-5), &pair, "obj1"));
        assert!(
            wide.as_ref().is_err_and(|w| w.contains("touch localize")),
            "{wide:?}"
        );
    }

    #[test]
    fn the_three_dimensional_bound_is_the_mean_volume_of_the_ball_through_the_truth() {
        // S = diag(1 mm², 0.25 mm², (0.02 rad)²): the bound against a Monte
        // Carlo of (4π/3) r³ √det S / (w Δ), r the truth's Mahalanobis norm.
        let s = Vector3::new(1e-3, 0.5e-3, 0.02);
        let mut rng = StdRng::seed_from_u64(5);
        let draws: Vec<Vector3<f64>> = (0..40_000)
            .map(|_| Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)))
            .collect();
        let offsets: Vec<Vector2<f64>> = draws
            .iter()
            .map(|z| Vector2::new(s.x * z.x, s.y * z.y))
            .collect();
        let psi: Vec<f64> = draws.iter().map(|z| s.z * z.z).collect();
        let plan = RotationPlan::new(&psi, 2.0, 0.02, 0.024);
        let (w, dpsi) = (0.9e-3, 0.9e-3 / 0.024);
        let bound = plan.lower_bound_length(&offsets, w, dpsi);
        let det = Matrix3::from_diagonal(&s.component_mul(&s))
            .determinant()
            .sqrt();
        let mut rng = StdRng::seed_from_u64(6);
        let n = 100_000;
        let volume: f64 = (0..n)
            .map(|_| {
                let r2: f64 = (0..3).map(|_| normal(&mut rng).powi(2)).sum();
                4.0 / 3.0 * std::f64::consts::PI * r2.powf(1.5) * det
            })
            .sum::<f64>()
            / n as f64;
        let sampled = volume / (w * dpsi);
        assert!((bound / sampled - 1.0).abs() < 0.03, "{bound} vs {sampled}");
    }
}
