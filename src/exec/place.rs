//! `place PART on table` and `place PART onto OTHER`: set the held part
//! down on a known surface under force control, let go, and grasp it again
//! where it stands.
//!
//! Let go on the surface, the part stands on it: its height and its two
//! tilts become the surface's (the table's stated plane, or a draw of the
//! other part's top face through the camera the two share), whatever they
//! were in the hand; the regrasp's squeeze then sets it across the jaws
//! again, and the grasp filter weights it by the width. In the hand, the
//! part's height and tilts are then those of the surface relative to the
//! tool, known to the arm's repeatability and the surface's own σ. A
//! welded grasp cannot turn in the fingers, so pressing alone would prove
//! only the lowest corner's height: letting go is what makes the face sit
//! flat, in the sim as on a real gripper.
//!
//! A mesh part is set down on the face of its convex hull that looks down
//! the surface's normal most (its resting faces, as for `locate`), the
//! gap measured to its lowest vertex, and regrasped on the hull of its
//! section at the pads' height where it now stands.
//!
//! The descent is a guarded move that starts a few millimetres plus 4σ
//! above where the belief puts the contact; a contact farther than 5σ
//! (plus the force's build-up) from where it was expected, or none within
//! the travel, is a measurement the belief does not explain, and the step
//! ends there with the part still held.

use super::steps::{Footprint, Squeeze, seated, squeeze};
use super::store::{CameraLink, Frame, PartBelief, Representation, Seat};
use super::trace::StepOutcome;
use super::{Context, ExecError, Step, Stop};
use crate::belief::Particles;
use crate::cell::{GuardedMove, GuardedOutcome, StopCondition};
use crate::check::{PartShape, PlaceSurface};
use crate::estimate::surface::{Face, Plane, Rest};
use crate::record::{PlaceRecord, PoseRecord};
use nalgebra::{Isometry3, Point3, Translation3, Unit, Vector3};

/// The held part's lowest point above the surface while it moves across
/// to another part (m).
const TRAVEL_CLEARANCE: f64 = 0.02;
/// The gap above the expected contact where the guarded descent starts,
/// before the belief's 4σ are added (m).
const APPROACH_GAP: f64 = 0.003;
/// Descent speed (m/s).
const PLACE_SPEED: f64 = 0.005;
/// How far the regrasped part is lifted off the surface (m).
const LIFT: f64 = 0.01;
/// Draws of the held belief that give the contact's σ.
const GAP_DRAWS: usize = 500;
/// What the force's build-up adds to where the contact is read (m): the
/// stop fires a few tenths of a millimetre after touching at 5 mm/s.
const CONTACT_SLACK: f64 = 0.5e-3;

/// The lowest point of the part's solid at `pose` along the plane's
/// normal, above the plane (m): a box's lowest corner, a mesh's lowest
/// vertex.
fn height_above(pose: &Isometry3<f64>, shape: &PartShape, plane: &Plane) -> f64 {
    let down = pose.rotation.inverse() * -plane.normal;
    let lowest = pose * Point3::from(shape.support(&down));
    plane.normal.dot(&(lowest.coords - plane.point))
}

/// `place PART on table` / `place PART onto OTHER`.
pub(super) fn place(
    ctx: &mut Context<'_>,
    part: usize,
    surface: PlaceSurface,
    press: f64,
    regrasp: Squeeze,
    out: &mut Step<PlaceRecord>,
) -> Result<StepOutcome, Stop> {
    let geometry = ctx.geometry[part].clone();
    let name = geometry.name.clone();
    let shape = ctx.shapes[part].clone();
    out.subjects = vec![name.clone()];
    out.record.press_n = press;
    let fit = ctx.config.fit.clone();
    let internal = |what: String| Stop::Misuse(ExecError::Internal(what));
    let held = match ctx.store.get(&name) {
        Some(belief) if belief.frame == Frame::Gripper => belief.clone(),
        _ => return Err(internal(format!("place of {name}, which is not held"))),
    };
    let Some((_, held_mean)) = ctx.store.gaussian(&name, &fit, None) else {
        return Err(internal(format!("{name} lost its belief")));
    };
    let tool = ctx.cell(|c, _| c.tool_pose())?;
    let part_now = tool * held_mean.mean();
    // The surface, as the belief has it: its plane under the part, and for
    // another part its top face.
    let (plane, target) = match surface {
        PlaceSurface::Table => {
            out.record.surface = "table".to_string();
            let table = ctx.description.table.as_ref().ok_or_else(|| {
                Stop::Misuse(ExecError::Description(
                    "`place … on table` needs the cell's `[table]`".to_string(),
                ))
            })?;
            let at = part_now.translation.vector;
            let (height, sigma_height) = table.height_at([at.x, at.y]);
            let plane = Plane {
                point: Vector3::new(at.x, at.y, height),
                normal: Vector3::z(),
                sigma_height,
                sigma_tilt: table.sigma_tilt_rad,
            };
            (plane, None)
        }
        PlaceSurface::Onto(other) => {
            let other_geometry = ctx.geometry[other].clone();
            let other_name = other_geometry.name.clone();
            out.record.surface = other_name.clone();
            out.subjects.push(other_name.clone());
            let Some((Frame::Base, g)) = ctx.store.gaussian(&other_name, &fit, Some(&mut out.log))
            else {
                return Err(internal(format!(
                    "place onto {other_name}, which has no belief in the base"
                )));
            };
            let (top, _) = Face::lowest_of(g.mean(), &ctx.shapes[other], &-Vector3::z());
            let normal = g.mean().rotation * top.axis;
            let plane = Plane {
                point: (g.mean() * Point3::from(top.axis * top.half)).coords,
                normal,
                sigma_height: (normal.transpose() * g.cov_trans() * normal)[(0, 0)].sqrt(),
                sigma_tilt: (g.cov_rot().trace() / 2.0).sqrt(),
            };
            (plane, Some((other_name, top)))
        }
    };
    let (face, _) = Face::lowest_of(&part_now, &shape, &plane.normal);
    out.record.face = Some(face.name.to_string());
    // The gap's spread at the current tool pose: the held belief through
    // the arm's error it keeps, and the surface's height.
    let draws = held.draws(GAP_DRAWS, &mut ctx.rng);
    let errors = match draws.robot {
        Some(errors) => errors,
        None => ctx.robot_errors(GAP_DRAWS),
    };
    let gaps: Vec<f64> = draws
        .poses
        .iter()
        .zip(&errors)
        .map(|(p, e)| height_above(&(e.apply(&tool) * p), &shape, &plane))
        .collect();
    let mean_gap = gaps.iter().sum::<f64>() / gaps.len() as f64;
    let var_gap =
        gaps.iter().map(|g| (g - mean_gap).powi(2)).sum::<f64>() / (gaps.len() - 1) as f64;
    let sigma = (var_gap + plane.sigma_height.powi(2)).sqrt();
    out.record.sigma_travel_m = Some(sigma);
    // Up (clear of whatever it stands on), across over the target's face,
    // down to the start of the descent.
    let start_gap = APPROACH_GAP + 4.0 * sigma;
    let shift = match &target {
        Some(_) => {
            let d = plane.point - part_now.translation.vector;
            Vector3::new(d.x, d.y, 0.0)
        }
        None => Vector3::zeros(),
    };
    let moved = |by: Vector3<f64>| {
        Isometry3::from_parts(
            Translation3::from(tool.translation.vector + by),
            tool.rotation,
        )
    };
    let gap_shifted = height_above(&(moved(shift) * held_mean.mean()), &shape, &plane);
    let to_start = (start_gap - gap_shifted) / plane.normal.z.max(0.5);
    let approach = moved(shift + Vector3::z() * to_start);
    let free = ctx.free_speed();
    if target.is_some() {
        let lift = (TRAVEL_CLEARANCE + 4.0 * sigma - gap_shifted).max(APPROACH_GAP);
        let up = moved(Vector3::z() * lift.max(to_start));
        let across = moved(shift + Vector3::z() * lift.max(to_start));
        ctx.cell(|c, k| c.move_to(&up, free, k))?;
        ctx.cell(|c, k| c.move_to(&across, free, k))?;
    }
    ctx.cell(|c, k| c.move_to(&approach, free.min(0.05), k))?;
    out.record.approach = Some(PoseRecord::from(&approach));
    out.record.expected_travel_m = Some(start_gap);
    let travel = start_gap + 4.0 * sigma + 2e-3;
    let descent = GuardedMove {
        direction: Unit::new_normalize(-Vector3::z()),
        travel,
        speed: PLACE_SPEED.min(ctx.description.limits.max_speed_m_s),
        stop: StopCondition::Any(vec![
            StopCondition::ForceAbove { newtons: press },
            StopCondition::Timeout {
                seconds: 2.0 * travel / PLACE_SPEED + 1.0,
            },
        ]),
    };
    let contact = match ctx.cell(|c, k| c.guarded_move(&descent, k))? {
        GuardedOutcome::Contact {
            base_from_tool,
            travelled,
            ..
        } => {
            out.record.travelled_m = Some(travelled);
            out.record.contact = Some(PoseRecord::from(&base_from_tool));
            let off = travelled - start_gap;
            if off.abs() > 5.0 * sigma + CONTACT_SLACK {
                return Ok(StepOutcome::MeasurementInconsistent {
                    detail: format!(
                        "{name} met {} {:.2} mm {} than expected (σ {:.2} mm)",
                        out.record.surface,
                        off.abs() * 1e3,
                        if off > 0.0 { "lower" } else { "higher" },
                        sigma * 1e3
                    ),
                });
            }
            base_from_tool
        }
        GuardedOutcome::NoContact { .. } => {
            out.record.travelled_m = Some(travel);
            return Ok(StepOutcome::MeasurementInconsistent {
                detail: format!(
                    "{name} met nothing within {:.1} mm of the descent; the belief put {} {:.2} mm below its start (σ {:.2} mm)",
                    travel * 1e3,
                    out.record.surface,
                    start_gap * 1e3,
                    sigma * 1e3
                ),
            });
        }
    };
    let opening = ctx.description.gripper.max_opening_m;
    ctx.cell(|c, _| c.open_gripper(opening))?;
    // Let go, the part stands on the surface: each held particle through
    // the tool at contact with the arm's error it keeps, then on the
    // surface's plane.
    let link = match &held.link {
        Some(link @ CameraLink::Drawn { .. }) => Some(link.clone()),
        _ => None,
    };
    let Some((_, particles)) =
        ctx.store
            .as_particles(&name, regrasp.particles, &mut ctx.rng, &mut out.log)
    else {
        return Err(internal(format!("{name} lost its belief")));
    };
    let link = link.filter(|l| match l {
        CameraLink::Drawn {
            base_from_camera, ..
        } => base_from_camera.len() == particles.len(),
        CameraLink::Located { .. } => false,
    });
    let kept = ctx.store.get(&name).and_then(|b| b.robot.clone());
    let (in_base, errors) = ctx.through_tool(&name, &particles, kept, &contact, &mut out.log)?;
    let weights = in_base.weights().log_values().to_vec();
    let standing = match &target {
        None => {
            let prior = in_base
                .fit_gaussian()
                .map_err(|e| internal(e.to_string()))?;
            let rest = Rest::set_down(&prior, face, plane);
            out.log.approximations.push(format!(
                "{name}: set down on the table on its face {}: height and tilts from the table (σ {:.2} mm, {:.3}°)",
                face.name,
                plane.sigma_height * 1e3,
                plane.sigma_tilt.to_degrees()
            ));
            // On the table it was grasped off, each particle with the
            // table's draw it keeps, when it keeps one.
            let kept_tables = match &link {
                Some(CameraLink::Drawn {
                    tables: Some(tables),
                    ..
                }) if tables.len() == in_base.len() => Some(tables),
                _ => None,
            };
            let poses = in_base
                .poses()
                .iter()
                .enumerate()
                .map(|(k, p)| match kept_tables {
                    Some(tables) => rest.condition_on_table(p, &tables[k]),
                    None => rest.condition_draw(p, &mut ctx.rng),
                })
                .collect();
            Representation::Particles(
                Particles::from_log_weights(poses, weights).map_err(|e| internal(e.to_string()))?,
            )
        }
        Some((other, top)) => {
            let seat = Seat {
                target: other.clone(),
                face_point: top.axis * top.half,
                face_normal: top.axis,
                face,
                target_draws: None,
                pinned: None,
            };
            seated(
                ctx,
                &name,
                &seat,
                Representation::Particles(in_base),
                link.as_ref(),
                &mut out.log,
            )?
            .0
        }
    };
    ctx.store.set(
        &name,
        PartBelief {
            frame: Frame::Base,
            representation: standing,
            link,
            robot: Some(errors),
        },
    );
    // A mesh part is squeezed again on its section's hull where it now
    // stands.
    let footprint = match &shape {
        PartShape::Box(_) => None,
        PartShape::Mesh(mesh) => {
            let Some((_, standing)) = ctx.store.gaussian(&name, &fit, None) else {
                return Err(internal(format!("{name} lost its belief")));
            };
            let pad_width = ctx.description.gripper.pad_width_m;
            match Footprint::of(mesh, &name, standing.mean(), pad_width) {
                Ok(footprint) => Some(footprint),
                Err(reason) => return Ok(StepOutcome::Refused { reason }),
            }
        }
    };
    let outcome = squeeze(
        ctx,
        &geometry,
        footprint.as_ref(),
        regrasp,
        &mut out.record.regrasp,
        &mut out.log,
    )?;
    if outcome.is_ok() {
        // Off the surface, so that the next motion does not drag what it
        // stood on.
        let lifted = Isometry3::from_parts(
            Translation3::from(contact.translation.vector + Vector3::z() * LIFT),
            contact.rotation,
        );
        ctx.cell(|c, k| c.move_to(&lifted, free.min(0.05), k))?;
    }
    Ok(outcome)
}
