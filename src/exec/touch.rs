//! `touch localize PART`: the probe touches the part's faces where the
//! planner says each touch tells the most, every touch planned from what the
//! earlier ones showed, and the Scaling Series turns the contacts into the
//! part's pose (`estimate::touch`).
//!
//! Motions: the tool points down and carries the probe's tip below the
//! pads. Between touches the tip rises to a safe height above every part
//! believed in the base, travels there, and descends outside the next
//! face; the touch itself is a guarded move along the face's believed
//! normal at the probe's speed, stopping on the trigger force.

use super::store::{Frame, PartBelief, Representation};
use super::trace::StepOutcome;
use super::{Context, Step, Stop};
use crate::belief::CorrelatedPose;
use crate::belief::left_perturbation;
use crate::cell::{FeatureShape, GuardedMove, GuardedOutcome, StopCondition};
use crate::check::PartShape;
use crate::estimate::touch::{
    Keepout, ProximityModel, ScalingSeries, TouchMesh, TouchReading, TouchSession, TouchSetting,
    TouchShape, localize_from,
};
use crate::record::{ReadingRecord, TouchOne, TouchRecord};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3, Vector6};
use std::sync::Arc;
use std::time::Instant;

/// The table's top in the base frame (m).
const TABLE_Z: f64 = 0.0;
/// Height of the tip above the highest part between touches (m).
const SAFE_CLEARANCE: f64 = 0.02;
/// Free travel before the expected contact, beyond 3σ (m).
const TOUCH_CLEARANCE: f64 = 0.003;
/// A rival pose less than this much less likely (nats) is reported.
const RIVAL_NATS: f64 = 3.0;
/// A reading this many σ from the model is a wrong contact.
const OUTLIER_SIGMAS: f64 = 5.0;

/// The tool pointing down, as it touches.
fn down() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

pub(super) fn touch(
    ctx: &mut Context<'_>,
    part: usize,
    touches: usize,
    particles: usize,
    out: &mut Step<TouchRecord>,
) -> Result<StepOutcome, Stop> {
    let geometry = ctx.geometry[part].clone();
    let name = geometry.name.clone();
    out.subjects = vec![name.clone()];
    let located = super::steps::in_base(ctx, &name, "touch localize", &mut out.log)?;
    let probe = ctx.description.probe.clone();
    let shape = match &ctx.shapes[part] {
        PartShape::Box(size) => TouchShape::Box(size / 2.0),
        PartShape::Mesh(mesh) => TouchShape::Mesh(Arc::new(TouchMesh::new(mesh.clone()))),
    };
    // A part not clamped to the table moves a little under each touch,
    // which no reading sees: its touches are that much less certain.
    let sigma_position = if geometry.fixed {
        probe.position_sigma_m
    } else {
        out.log.approximations.push(format!(
            "{name} is not clamped: each touch's σ includes {:.1} µm for the part's own move under the probe (the cell's free_part_sigma_m), independent per touch and alike along every normal",
            probe.free_part_sigma_m * 1e6
        ));
        probe.position_sigma_m.hypot(probe.free_part_sigma_m)
    };
    let model = ProximityModel {
        shape,
        tip_radius: probe.tip_radius_m,
        sigma_position,
        sigma_normal: probe.normal_sigma_rad,
        outlier_distance: OUTLIER_SIGMAS,
    };
    // Features on the top and bottom faces: a pin stands out of its face;
    // a hole's mouth is no face (a mesh's bore is in its faces' outlines
    // already, a box's is not).
    let keepouts = geometry
        .features
        .iter()
        .filter_map(|f| {
            let axis = Vector3::z() * f.position.z.signum();
            let face = model.shape.face_at(&f.position, &axis)?;
            Some(Keepout {
                face,
                centre: Point3::from(f.position),
                radius: f.radius + 1e-3,
                solid: f.shape == FeatureShape::Pin,
            })
        })
        .collect();
    let setting = TouchSetting {
        model: model.clone(),
        keepouts,
        table_z: TABLE_Z,
        reach: probe.reach_m,
        clearance: TOUCH_CLEARANCE,
        stand_out: geometry
            .features
            .iter()
            .filter(|f| f.shape == FeatureShape::Pin && f.position.z > 0.0)
            .map(|f| f.length)
            .fold(0.0, f64::max),
    };
    let prior = CorrelatedPose::from_decoupled(&located);
    let safe_z = safe_height(ctx, part, &prior) + SAFE_CLEARANCE;
    let offset = probe.tip_offset_m;
    // The tool pose that puts the tip's centre at `tip`.
    let tool_at = |tip: &Point3<f64>| {
        Isometry3::from_parts(
            Translation3::from(tip.coords + Vector3::z() * offset),
            down(),
        )
    };
    let free = ctx.free_speed();
    let speed = probe.speed_m_s.min(ctx.description.limits.max_speed_m_s);

    ctx.cell(|c, _| c.deploy_probe(true))?;
    let mut session = TouchSession::new(prior.clone(), setting, touches);
    // A fault or a cancel mid-touch: the touches so far stay in the trace,
    // and the probe is stowed if the cell still can (past the token: the
    // probe retracts, the arm does not move); a failure to stow is logged.
    let touched = touch_all(ctx, &mut session, &tool_at, safe_z, free, speed, out);
    if let Err(stop) = touched {
        if let Err(error) = ctx.cell.deploy_probe(false) {
            out.log.approximations.push(format!(
                "the probe could not be stowed after the stop: {error}"
            ));
        }
        return Err(stop);
    }
    ctx.cell(|c, _| c.deploy_probe(false))?;
    conclude(
        ctx,
        &name,
        &model,
        &prior,
        &session,
        particles,
        probe.reach_m,
        out,
    )
}

/// The touches of a session, each planned from the ones before.
#[allow(clippy::too_many_arguments)]
fn touch_all(
    ctx: &mut Context<'_>,
    session: &mut TouchSession,
    tool_at: &dyn Fn(&Point3<f64>) -> Isometry3<f64>,
    safe_z: f64,
    free: f64,
    speed: f64,
    out: &mut Step<TouchRecord>,
) -> Result<(), Stop> {
    let probe = ctx.description.probe.clone();
    let offset = probe.tip_offset_m;
    let mut tip: Option<Point3<f64>> = None;
    while let Some(plan) = session.next_plan() {
        // Up, over, down to the start of the touch.
        let mut waypoints = Vec::new();
        if let Some(at) = tip {
            waypoints.push(Point3::new(at.x, at.y, safe_z.max(at.z)));
        }
        waypoints.push(Point3::new(
            plan.start.x,
            plan.start.y,
            safe_z.max(plan.start.z),
        ));
        waypoints.push(plan.start);
        for w in &waypoints {
            let target = tool_at(w);
            ctx.cell(|c, k| c.move_to(&target, free, k))?;
        }
        let motion = GuardedMove {
            direction: plan.direction,
            travel: plan.travel,
            speed,
            stop: StopCondition::Any(vec![
                StopCondition::ForceAbove {
                    newtons: probe.trigger_force_n,
                },
                StopCondition::Timeout {
                    seconds: plan.travel / speed + 2.0,
                },
            ]),
        };
        let outcome = ctx.cell(|c, k| c.guarded_move(&motion, k))?;
        let reading = match outcome {
            GuardedOutcome::Contact {
                base_from_tool,
                wrench,
                ..
            } => {
                let centre = base_from_tool * Point3::new(0.0, 0.0, offset);
                let force = base_from_tool.rotation * wrench.force;
                let normal = if force.norm() > 1e-9 {
                    Unit::new_normalize(force)
                } else {
                    -plan.direction
                };
                TouchReading::Contact { centre, normal }
            }
            GuardedOutcome::NoContact { .. } => TouchReading::Miss {
                from: plan.start,
                to: plan.start + plan.direction.into_inner() * plan.travel,
            },
        };
        session.record(plan, reading);
        let reading = session.readings().last().copied().unwrap_or(reading);
        let xyz = |p: &Point3<f64>| [p.x, p.y, p.z];
        out.record.touches.push(TouchOne {
            face: session.setting().model.shape.face_name(plan.face),
            point_in_part_m: xyz(&plan.point_in_part),
            start_m: xyz(&plan.start),
            direction: [plan.direction.x, plan.direction.y, plan.direction.z],
            travel_m: plan.travel,
            reading: match reading {
                TouchReading::Contact { centre, normal } => ReadingRecord::Contact {
                    centre: xyz(&centre),
                    normal: [normal.x, normal.y, normal.z],
                },
                TouchReading::Miss { from, to } => ReadingRecord::Miss {
                    from: xyz(&from),
                    to: xyz(&to),
                },
                TouchReading::AtStart { centre } => ReadingRecord::AtStart {
                    centre: xyz(&centre),
                },
            },
            innovation_sigmas: session.innovations().last().copied().flatten(),
            distance_sigmas: None,
            outlier: None,
        });
        // Back off along the approach before moving on.
        let back = tool_at(&plan.start);
        ctx.cell(|c, k| c.move_to(&back, free, k))?;
        tip = Some(plan.start);
    }
    if let Some(at) = tip {
        let up = tool_at(&Point3::new(at.x, at.y, safe_z.max(at.z)));
        ctx.cell(|c, k| c.move_to(&up, free, k))?;
    }
    Ok(())
}

/// The touches turned into the part's pose by the Scaling Series.
#[allow(clippy::too_many_arguments)]
fn conclude(
    ctx: &mut Context<'_>,
    name: &str,
    model: &ProximityModel,
    prior: &CorrelatedPose,
    session: &TouchSession,
    particles: usize,
    reach_m: f64,
    out: &mut Step<TouchRecord>,
) -> Result<StepOutcome, Stop> {
    let readings = session.readings().to_vec();
    let contacts = readings
        .iter()
        .filter(|r| matches!(r, TouchReading::Contact { .. }))
        .count();
    if readings.is_empty() {
        return Ok(StepOutcome::MeasurementInconsistent {
            detail: format!(
                "no touch of `{name}` is safe under its belief: its faces are too small for its uncertainty, or out of the probe's reach ({:.0} mm below the hand)",
                reach_m * 1e3
            ),
        });
    }
    if contacts == 0 {
        return Ok(StepOutcome::MeasurementInconsistent {
            detail: format!(
                "none of {} touches found `{name}` within its travel (the belief puts its faces there to 3σ)",
                readings.len()
            ),
        });
    }
    let series = ScalingSeries {
        posterior_particles: particles,
        ..ScalingSeries::default()
    };
    let started = Instant::now();
    let hint = *session.belief().mean();
    let starts = vec![hint];
    let estimate = match localize_from(prior, &readings, model, &series, &starts, &mut ctx.rng) {
        Ok(e) => e,
        Err(error) => {
            return Ok(StepOutcome::MeasurementInconsistent {
                detail: format!("the touches of `{name}` give no estimate: {error}"),
            });
        }
    };
    let compute_s = started.elapsed().as_secs_f64();
    for (i, (record, fit)) in out
        .record
        .touches
        .iter_mut()
        .zip(&estimate.readings)
        .enumerate()
    {
        record.distance_sigmas = Some(fit.distance_sigmas);
        record.outlier = Some(fit.outlier);
        if fit.outlier {
            out.log.approximations.push(format!(
                "{name}: touch {} is {:.1}σ from the estimate: judged a wrong contact and outweighed",
                i + 1,
                fit.distance_sigmas
            ));
        }
    }
    if let Some(gap) = estimate.rival_nats.filter(|g| *g < RIVAL_NATS) {
        out.log.approximations.push(format!(
            "{name}: another pose explains the touches nearly as well ({gap:.1} nats less likely); the belief keeps the most likely"
        ));
    }
    let sd = |i: usize| estimate.gaussian.cov()[(i, i)].sqrt();
    let psd = |i: usize| prior.cov()[(i, i)].sqrt();
    let record = &mut out.record;
    record.contacts = Some(contacts);
    record.misses = Some(readings.len() - contacts);
    record.stages = Some(estimate.stages);
    record.evaluations = Some(estimate.evaluations);
    record.effective_sample_size = Some(estimate.effective_sample_size);
    record.rival_nats = estimate.rival_nats;
    record.series_mode = Some(estimate.series_mode);
    record.compute_s = Some(compute_s);
    record.sigma_rot_rad = Some([sd(0), sd(1), sd(2)]);
    record.sigma_trans_m = Some([sd(3), sd(4), sd(5)]);
    record.prior_sigma_rot_rad = Some([psd(0), psd(1), psd(2)]);
    record.prior_sigma_trans_m = Some([psd(3), psd(4), psd(5)]);
    if let Some(truth) = ctx.truth().and_then(|t| t.part_in_base(name)) {
        let mean = estimate.gaussian.mean();
        let inverse = estimate.gaussian.cov().try_inverse();
        let nees_of = |pose: &Isometry3<f64>| {
            let (rot, trans) = left_perturbation(mean, pose);
            let d = Vector6::new(rot.x, rot.y, rot.z, trans.x, trans.y, trans.z);
            inverse.map(|inv| (d.transpose() * inv * d)[0])
        };
        // A part that looks alike turned: its truth is the nearest of its
        // equivalents, as in the trace's part records.
        let part = ctx.geometry.iter().position(|g| g.name == name);
        let symmetries = part.map_or(&[][..], |p| &ctx.symmetries[p][..]);
        let truth = crate::geometry::symmetry::nearest_equivalent(&truth, symmetries, |e| {
            nees_of(e).unwrap_or(f64::INFINITY)
        });
        let (rot, trans) = left_perturbation(mean, &truth);
        let nees = nees_of(&truth);
        record.true_error_m = Some(trans.norm());
        record.true_error_rad = Some(rot.norm());
        record.true_nees = nees;
    }
    if estimate.is_contradictory() {
        return Ok(StepOutcome::MeasurementInconsistent {
            detail: format!(
                "{} of the {} touches of `{name}` are more than {OUTLIER_SIGMAS}σ from the best pose: the touches contradict each other (a wrong contact misled the plan, or the part is not the shape declared)",
                estimate.outliers(),
                readings.len()
            ),
        });
    }
    ctx.store.set(
        name,
        PartBelief::new(Frame::Base, Representation::Particles(estimate.particles)),
    );
    Ok(StepOutcome::Ok)
}

/// The highest point (base z) of any part believed in the base, at 3σ:
/// the touched part (`part`, believed `prior`) and every other.
fn safe_height(ctx: &Context<'_>, part: usize, prior: &CorrelatedPose) -> f64 {
    // The solid's highest point at `mean`, and its pins above that.
    let top = |i: usize, mean: &Isometry3<f64>, sigma_z: f64| {
        let up = mean.rotation.inverse() * Vector3::z();
        let highest = (mean * Point3::from(ctx.shapes[i].support(&up))).z;
        let pins = ctx.geometry[i]
            .features
            .iter()
            .filter(|f| f.shape == FeatureShape::Pin)
            .map(|f| f.length)
            .fold(0.0, f64::max);
        highest + 3.0 * sigma_z + pins
    };
    let mut highest = top(part, prior.mean(), prior.cov()[(5, 5)].sqrt() + 1e-3);
    for (other, belief) in ctx.store.iter() {
        if belief.frame != Frame::Base {
            continue;
        }
        let Some(i) = ctx.geometry.iter().position(|g| &g.name == other) else {
            continue;
        };
        let (mean, sz) = match &belief.representation {
            Representation::Gaussian(gauss) => (*gauss.mean(), gauss.cov_trans()[(2, 2)].sqrt()),
            Representation::Particles(p) => match p.fit_gaussian() {
                Ok(gauss) => (*gauss.mean(), gauss.cov_trans()[(2, 2)].sqrt()),
                Err(_) => continue,
            },
        };
        highest = highest.max(top(i, &mean, sz + 1e-3));
    }
    highest
}
