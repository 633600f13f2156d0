//! One function per step kind. Each reads the beliefs it needs from the
//! store (converting them as its estimator requires), talks to the cell,
//! writes the beliefs it produces, and returns the step's outcome; a cell
//! fault ends the step at once.

use super::store::{
    CameraLink, Frame, PartBelief, Representation, Seat, Shared, StepLog, jointly_with_camera,
    through_camera,
};
use super::trace::StepOutcome;
use super::{Context, ExecError, Step, Stop};
use crate::belief::{Particles, PoseGaussian};
use crate::cell::{CellError, GripOutcome, Observation, PartGeometry};
use crate::check::PartShape;
use crate::estimate::camera::{
    BoxSurface, CameraModel, Surface, register_resting, register_to, register_without_prior,
    uncertainty_shared_to,
};
use crate::estimate::grasp::{self as grasp_filter, GraspUpdate, SqueezeKind, SqueezeModel};
use crate::estimate::handeye::{self, HandEyeNoise};
use crate::estimate::surface::{Face, Plane, Rest};
use crate::record::{
    CalibrateRecord, GraspRecord, LocateRecord, OutcomeMass, PointCloudRecord, PoseRecord, Refusal,
    ReleaseRecord, SigmaPair, TableRecord,
};
use nalgebra::{Isometry3, Matrix3, Translation3, Vector3};
use rand::RngExt;

/// A part's belief in the base as a Gaussian, for a step (`verb`) the
/// checker only lets through when it is there: its absence is an internal
/// error.
pub(super) fn in_base(
    ctx: &mut Context<'_>,
    name: &str,
    verb: &str,
    log: &mut StepLog,
) -> Result<PoseGaussian, ExecError> {
    let fit = ctx.config.fit.clone();
    let Some((frame, belief)) = ctx.store.as_gaussian(name, &fit, log) else {
        return Err(ExecError::Internal(format!(
            "{verb} of {name}, which has no belief"
        )));
    };
    if frame != Frame::Base {
        return Err(ExecError::Internal(format!(
            "{verb} of {name}, which is held"
        )));
    }
    Ok(belief)
}

/// `locate PART via CAMERA`: the camera's pose estimate composed with the
/// camera's pose in the base (hand-eye), first order.
pub(super) fn locate(
    ctx: &mut Context<'_>,
    part: usize,
    camera: &str,
    samples: usize,
    out: &mut Step<LocateRecord>,
) -> Result<StepOutcome, Stop> {
    let geometry = ctx.geometry[part].clone();
    let name = geometry.name.clone();
    out.subjects = vec![name.clone()];
    out.record.camera = camera.to_string();
    let base_from_camera = ctx.camera_pose(camera)?;
    let full = ctx.camera_full(camera)?;
    let hint = ctx.store.get(&name).and_then(|b| match &b.representation {
        Representation::Gaussian(g) if b.frame == Frame::Base => Some(*g.mean()),
        _ => None,
    });
    let observation = ctx.cell(|c, _| c.observe(camera, &geometry, hint.as_ref()))?;
    let (camera_from_part, intrinsics) = match observation {
        Observation::Pose {
            camera_from_part,
            cov_rot,
            cov_trans,
        } => match PoseGaussian::new(camera_from_part, cov_rot, cov_trans) {
            Ok(g) => (g, None),
            Err(error) => {
                return Err(Stop::Fault(CellError::Device {
                    message: format!("the camera reported an invalid pose estimate: {error}"),
                }));
            }
        },
        Observation::PointCloud {
            points_in_camera,
            intrinsics,
            depth_sigma,
        } => {
            let half = geometry.size / 2.0;
            let camera_mean = *base_from_camera.mean();
            let shape = ctx.shapes[part].clone();
            let boxed = BoxSurface(half);
            let surface: &dyn Surface = match &shape {
                PartShape::Box(_) => &boxed,
                PartShape::Mesh(mesh) => mesh.as_ref(),
            };
            let up = camera_mean.rotation.inverse() * Vector3::z();
            let fit = match (&hint, &shape) {
                (Some(prior), _) => {
                    register_to(&points_in_camera, surface, &(camera_mean.inverse() * prior))
                        .map_err(|e| e.to_string())
                }
                (None, PartShape::Box(_)) => register_without_prior(
                    &points_in_camera,
                    &half,
                    &up,
                    &camera_mean.rotation.inverse(),
                )
                .map_err(|e| e.to_string()),
                (None, PartShape::Mesh(mesh)) => resting(
                    &points_in_camera,
                    mesh,
                    &ctx.symmetries[part],
                    &up,
                    &name,
                    &mut out.log,
                ),
            };
            let model = CameraModel {
                focal: intrinsics.focal,
                principal: intrinsics.principal,
                focal_sigma: intrinsics.focal_sigma,
                principal_sigma: intrinsics.principal_sigma,
                depth_sigma,
            };
            let estimate = fit.and_then(|fit| {
                let belief = uncertainty_shared_to(
                    &points_in_camera,
                    surface,
                    &fit.camera_from_part,
                    &model,
                    samples,
                    &mut ctx.rng,
                )
                .map_err(|e| e.to_string())?;
                Ok((fit, belief))
            });
            match estimate {
                Ok((fit, (belief, share))) => {
                    out.record.point_cloud = Some(PointCloudRecord {
                        points: points_in_camera.len(),
                        rms_m: fit.rms,
                        iterations: fit.iterations,
                        samples,
                        from_prior: hint.is_some(),
                    });
                    out.log.approximations.push(format!(
                        "{name}: {} points registered to the {} (RMS {:.2} mm); covariance from {samples} Monte Carlo draws of the calibration and depth noise",
                        points_in_camera.len(),
                        match shape {
                            PartShape::Box(_) => "box",
                            PartShape::Mesh(_) => "mesh, point to plane",
                        },
                        fit.rms * 1e3
                    ));
                    // The calibration's error is the camera's, one for
                    // every cloud it takes: the parts it locates share it.
                    let from_calibration = share.jacobian.norm();
                    if from_calibration > 0.0 {
                        out.log.approximations.push(format!(
                            "{name}: its error from the camera's intrinsic calibration (linear in it, regressed on the draws) shared with every part the camera locates"
                        ));
                    }
                    (belief, (from_calibration > 0.0).then(|| Box::new(share)))
                }
                Err(error) => {
                    return Ok(StepOutcome::MeasurementInconsistent {
                        detail: format!("registration of {name}: {error}"),
                    });
                }
            }
        }
    };
    let base_from_part = full.compose(&camera_from_part);
    let dropped = base_from_camera.dropped_cross_covariance(&camera_from_part);
    out.log.approximations.push(format!(
        "{name}: first-order propagation through the camera pose; dropped rotation–translation correlation up to {:.2}",
        dropped.max_correlation
    ));
    if out.record.point_cloud.is_none() {
        out.log.approximations.push(format!(
            "{name}: the camera reported a pose with covariance; samples={samples} are for point clouds and were not drawn"
        ));
    }
    if ctx.store.get(&name).is_some() {
        out.log.approximations.push(format!(
            "{name}: the earlier belief is replaced, not fused (camera estimates share the hand-eye error)"
        ));
    }
    // What each source contributes, as σ in the part's frame.
    let only_camera = PoseGaussian::exact(*base_from_camera.mean()).compose(&camera_from_part);
    let only_hand_eye = full.compose(&PoseGaussian::exact(*camera_from_part.mean()));
    let sigmas = |g: &PoseGaussian| {
        let s = g.in_part_frame().sigmas();
        SigmaPair {
            rot_rad: [s.rot.x, s.rot.y, s.rot.z],
            trans_m: [s.trans.x, s.trans.y, s.trans.z],
        }
    };
    out.record.camera_contribution = Some(sigmas(&only_camera));
    out.record.hand_eye_contribution = Some(sigmas(&only_hand_eye));
    out.record.dropped_max_correlation = Some(dropped.max_correlation);
    let (base_from_part, rest) = on_table(
        ctx,
        &geometry,
        &ctx.shapes[part].clone(),
        base_from_part,
        &mut out.record,
        &mut out.log,
    );
    ctx.store.set(
        &name,
        PartBelief {
            frame: Frame::Base,
            representation: Representation::Gaussian(base_from_part),
            link: Some(CameraLink::Located {
                camera: camera.to_string(),
                camera_from_part,
                intrinsics,
                rest: rest.map(Box::new),
            }),
            robot: None,
        },
    );
    Ok(StepOutcome::Ok)
}

/// How far apart (m, rad) two registrations may be and still be one pose.
const SAME_POSE_M: f64 = 1e-3;
const SAME_POSE_RAD: f64 = 0.02;

/// A mesh part on the table registered without a prior: every way it rests
/// and turns that fits the cloud best is a mode. Modes that are the part
/// turned onto itself (its `symmetries`) are one pose, the best fit taken;
/// modes that are not are a real ambiguity, reported rather than guessed.
fn resting(
    points: &[nalgebra::Point3<f64>],
    mesh: &crate::geometry::mesh::Mesh,
    symmetries: &[Isometry3<f64>],
    up: &Vector3<f64>,
    name: &str,
    log: &mut StepLog,
) -> Result<crate::estimate::camera::Registration, String> {
    let poses = crate::geometry::stable::stable_poses(mesh);
    let mut modes = register_resting(points, mesh, &poses, up).map_err(|e| e.to_string())?;
    if modes.is_empty() {
        return Err("no resting pose fits the points".to_string());
    }
    let best = modes.remove(0);
    let same = |m: &crate::estimate::camera::Registration| {
        symmetries.iter().any(|s| {
            let apart = (best.camera_from_part * s).inverse() * m.camera_from_part;
            apart.translation.vector.norm() < SAME_POSE_M && apart.rotation.angle() < SAME_POSE_RAD
        })
    };
    let distinct = modes.iter().filter(|m| !same(m)).count();
    if distinct > 0 {
        return Err(format!(
            "{} poses of {name} on the table fit the points equally well and are not the part turned onto itself; a prior (an earlier locate) or another view would tell them apart",
            distinct + 1
        ));
    }
    if !modes.is_empty() {
        log.approximations.push(format!(
            "{name}: {} resting poses fit, all the part turned onto itself ({} symmetries); the best fit is taken and its truth is the nearest of them",
            modes.len() + 1,
            symmetries.len()
        ));
    }
    Ok(best)
}

/// The squeeze's lean and slip on each held particle (gripper frame): the
/// jaws take out the particle's lean towards a pad and leave one of σ
/// `lean_sigma` (the cell's `gripper.squeeze_lean_sigma_rad`, from `rng`),
/// turned about the part's own origin; it slips along the pads by σ
/// `slip_sigma` (`gripper.squeeze_slip_sigma_m`, from `slip_rng`). The
/// lean is that of the part's up axis: the axis of its frame nearest the
/// heaviest particle's up (a turn of a symmetric part about it, one of its
/// modes, leaves it).
fn with_squeeze_residuals(
    particles: Particles,
    (lean_sigma, slip_sigma): (f64, f64),
    rng: &mut rand::rngs::StdRng,
    slip_rng: &mut rand::rngs::StdRng,
) -> Result<Particles, crate::belief::BeliefError> {
    use rand_distr::{Distribution, StandardNormal};
    let heaviest = particles
        .weights()
        .log_values()
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i);
    let up = particles
        .poses()
        .get(heaviest)
        .map_or(Vector3::z(), |p| part_up(&p.rotation));
    let poses = particles
        .poses()
        .iter()
        .map(|p| {
            let angle: f64 = StandardNormal.sample(rng);
            let tilt = nalgebra::UnitQuaternion::from_scaled_axis(
                Vector3::y() * (lean(&(p.rotation * up)) + angle * lean_sigma),
            );
            let along: f64 = StandardNormal.sample(slip_rng);
            Isometry3::from_parts(
                nalgebra::Translation3::from(
                    p.translation.vector + Vector3::z() * (along * slip_sigma),
                ),
                tilt * p.rotation,
            )
        })
        .collect();
    Particles::from_log_weights(poses, particles.weights().log_values().to_vec())
}

/// The axis of a part's frame (±x, ±y or ±z) that points most nearly up
/// (the gripper's −z) at `mean`, a gripper-frame orientation.
fn part_up(mean: &nalgebra::UnitQuaternion<f64>) -> Vector3<f64> {
    let up = mean.inverse() * -Vector3::z();
    let k = up.iamax();
    let mut axis = Vector3::zeros();
    axis[k] = up[k].signum();
    axis
}

/// How far `up` (gripper frame) leans from the gripper's −z towards its
/// +x: the turn about the gripper's y that stands it up again (rad).
fn lean(up: &Vector3<f64>) -> f64 {
    up.x.atan2(-up.z)
}

/// A located part standing on the table: its height and two tilts from the
/// table's plane when the camera's estimate is consistent with it (the NIS
/// gate of [`Rest`]), else the estimate as it is. Returns the belief and
/// the conditioning every later draw through the camera repeats.
fn on_table(
    ctx: &Context<'_>,
    geometry: &PartGeometry,
    shape: &PartShape,
    located: PoseGaussian,
    record: &mut LocateRecord,
    log: &mut StepLog,
) -> (PoseGaussian, Option<Rest>) {
    let Some(table) = &ctx.description.table else {
        return (located, None);
    };
    let name = &geometry.name;
    let at = located.mean().translation.vector;
    let (height, sigma_height) = table.height_at([at.x, at.y]);
    let plane = Plane {
        point: Vector3::new(at.x, at.y, height),
        normal: Vector3::z(),
        sigma_height,
        sigma_tilt: table.sigma_tilt_rad,
    };
    let (face, _) = Face::lowest_of(located.mean(), shape, &plane.normal);
    let rest = Rest::new(&located, face, plane);
    let fused = rest.rests();
    record.table = Some(TableRecord {
        face: face.name.to_string(),
        nis: rest.nis,
        fused,
    });
    if !fused {
        log.approximations.push(format!(
            "{name}: not on the table (NIS {:.1} > {:.2} for its face {}): the camera's height and tilts kept",
            rest.nis,
            crate::estimate::surface::GATE_NIS,
            face.name
        ));
        return (located, None);
    }
    log.approximations.push(format!(
        "{name}: standing on the table on its face {}: height and tilts from the table (σ {:.2} mm, {:.3}°), the table's error taken as this part's own",
        face.name,
        sigma_height * 1e3,
        table.sigma_tilt_rad.to_degrees()
    ));
    (rest.posterior(&located), Some(rest))
}

/// `release PART`: open the gripper, retreat, and express the held belief
/// in the base through the robot's reported tool pose and its positioning
/// uncertainty.
pub(super) fn release(
    ctx: &mut Context<'_>,
    part: usize,
    out: &mut Step<ReleaseRecord>,
) -> Result<StepOutcome, Stop> {
    let name = ctx.geometry[part].name.clone();
    out.subjects = vec![name.clone()];
    out.record.retreat_m = ctx.config.retreat_m;
    let tool = ctx.cell(|c, _| c.tool_pose())?;
    out.record.tool = Some(PoseRecord::from(&tool));
    let opening = ctx.description.gripper.max_opening_m;
    ctx.cell(|c, _| c.open_gripper(opening))?;
    let retreat = Isometry3::from_parts(
        Translation3::from(tool.translation.vector + nalgebra::Vector3::z() * ctx.config.retreat_m),
        tool.rotation,
    );
    let speed = ctx.free_speed();
    ctx.cell(|c, k| c.move_to(&retreat, speed, k))?;
    // The push of the opening jaws along their closing axis is not
    // modelled (in the sim −52 ± 47 µm over seeds 0–199 of
    // `tasks/single_pin.task`, under the arm's error); their turn is.
    out.log.approximations.push(format!(
        "{name}: let go where the jaws held it, turned back about the gripper's z towards the hand's angle by their opening (their push along the closing axis is not modelled)"
    ));
    let Some(mut held) = ctx.store.get(&name).cloned() else {
        return Err(ExecError::Internal(format!("release of {name}, which has no belief")).into());
    };
    held.representation = {
        let mut side = ctx.side_rng();
        opened(held.representation, &mut side).map_err(|e| ExecError::Internal(e.to_string()))?
    };
    // Particles keep their camera draws (each maps one to one); a
    // Gaussian through the tool no longer factors through the camera.
    let link = match (&held.representation, held.link) {
        (Representation::Particles(_), Some(link @ CameraLink::Drawn { .. })) => Some(link),
        _ => None,
    };
    let in_base = match held.representation {
        Representation::Gaussian(gripper_from_part) => {
            out.log.approximations.push(format!(
                "{name}: first-order propagation through the tool pose (the arm's repeatability σ {:.3} mm, drawn afresh: a Gaussian does not keep the grasp's draw)",
                ctx.description.robot.repeatability_m * 1e3
            ));
            Representation::Gaussian(ctx.tool_belief(&tool)?.compose(&gripper_from_part))
        }
        Representation::Particles(particles) => {
            // Each particle through the arm's error it was grasped with.
            Representation::Particles(
                ctx.through_tool(&name, &particles, held.robot, &tool, &mut out.log)?
                    .0,
            )
        }
    };
    let seat = ctx.store.seat_of(&name).cloned();
    let (in_base, sat_on) = match &seat {
        Some(seat) => seated(ctx, &name, seat, in_base, link.as_ref(), &mut out.log)?,
        None => (in_base, None),
    };
    ctx.store.set(
        &name,
        PartBelief {
            frame: Frame::Base,
            representation: in_base,
            link,
            robot: None,
        },
    );
    // The seat keeps the target's draws each particle now sits on (a later
    // press on the part moves it about them: `insert`'s drag).
    if let Some(seat) = seat {
        ctx.store.seat(
            &name,
            Some(Seat {
                target_draws: sat_on,
                ..seat
            }),
        );
    }
    Ok(StepOutcome::Ok)
}

/// The share of a held part's turn about the gripper's z (the axis along
/// the pads' faces, the part's own vertical in a grasp from above) that
/// the opening jaws take back, towards the hand's angle: the last pad in
/// contact squares the part against itself. What the sim shows, as the
/// regression of the turn at the release on the in-hand error, varies
/// with the task: 0.45 of it (and 0.12 mrad about that) over seeds 0–199
/// of `tasks/single_pin.task`, 0.36 (0.08 mrad) for the middle part of
/// `tasks/stack.task` over seeds 0–99, 0.06 (0.06 mrad) for its top part,
/// 0.22 (0.12 mrad) for the prism of `tasks/hexagon.task` over seeds 0–49.
/// 0.35 with [`OPENING_TURN_SIGMA_RAD`] minimises the sum of the squared
/// logs of the four angles' (error / σ)² after the release, which it
/// leaves at 0.80, 0.71, 1.16 and 1.55: the first two a little
/// conservative, the last two overconfident.
const OPENING_TURN_FRACTION: f64 = 0.35;

/// σ of the opening jaws' turn about the gripper's z beyond that share
/// (rad).
const OPENING_TURN_SIGMA_RAD: f64 = 0.09e-3;

/// A held belief (in the gripper frame) as the opening jaws leave it: the
/// turn about the gripper's z from the belief's mean (where the squeeze
/// put the hand's angle) shrunk by [`OPENING_TURN_FRACTION`], and
/// [`OPENING_TURN_SIGMA_RAD`] added (from `rng`). Particles turned more
/// than 0.1 rad from the mean (another of a symmetric part's modes) are
/// left as they are. A Gaussian's rotation covariance is mapped the same
/// way, to first order.
fn opened(
    held: Representation,
    rng: &mut rand::rngs::StdRng,
) -> Result<Representation, crate::belief::BeliefError> {
    use rand_distr::{Distribution, StandardNormal};
    let keep = 1.0 - OPENING_TURN_FRACTION;
    match held {
        Representation::Gaussian(g) => {
            let mut shrink = Matrix3::identity();
            shrink[(2, 2)] = keep;
            let mut cov_rot = shrink * g.cov_rot() * shrink;
            cov_rot[(2, 2)] += OPENING_TURN_SIGMA_RAD.powi(2);
            Ok(Representation::Gaussian(PoseGaussian::new(
                *g.mean(),
                cov_rot,
                *g.cov_trans(),
            )?))
        }
        Representation::Particles(particles) => {
            let mean = particles.fit_gaussian()?.mean().rotation;
            let poses = particles
                .poses()
                .iter()
                .map(|p| {
                    let turned = (p.rotation * mean.inverse()).scaled_axis().z;
                    let noise: f64 = StandardNormal.sample(rng);
                    if turned.abs() > 0.1 {
                        return *p;
                    }
                    let back = nalgebra::UnitQuaternion::from_scaled_axis(
                        Vector3::z()
                            * (-OPENING_TURN_FRACTION * turned + OPENING_TURN_SIGMA_RAD * noise),
                    );
                    Isometry3::from_parts(p.translation, back * p.rotation)
                })
                .collect();
            Ok(Representation::Particles(Particles::from_log_weights(
                poses,
                particles.weights().log_values().to_vec(),
            )?))
        }
    }
}

/// σ of a seated face's height on the face it sits on (m) and of its two
/// tilts (rad): flat machined faces pressed together, 5 µm of height and
/// 1 µm of flatness across a 20 mm face. The sim's faces are exact
/// (seated on the pin in `tasks/single_pin.task`, 60 seeds: 4 µrad and
/// 0.06 µm rms); what is stated here is for real parts.
const SEAT_SIGMA_HEIGHT: f64 = 5e-6;
const SEAT_SIGMA_TILT: f64 = 5e-5;

/// The target's draws a released part's particles were seated on, one each.
type SeatDraws = Vec<Isometry3<f64>>;

/// Where the draws of the part a seated part sits on come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum SupportSource {
    /// The seat's own: the draws each particle was seated on.
    Seated,
    /// Drawn through the camera the seated part's particles were drawn
    /// with.
    SharedCamera,
    /// Drawn afresh, independent of the seated part's particles.
    Independent,
}

/// `n` draws of `support` (the part a seated part sits on), one per
/// particle of the seated part: the seat's own draws when they are aligned
/// with those particles, else through the camera both share (`link`, the
/// seated part's), else independent ones (also with
/// [`ExecConfig::independent`](super::ExecConfig)).
pub(super) fn support_draws(
    ctx: &mut Context<'_>,
    support: &PartBelief,
    seat: &Seat,
    link: Option<&CameraLink>,
    n: usize,
) -> (Vec<Isometry3<f64>>, SupportSource) {
    if let Some(draws) = seat.target_draws.clone().filter(|d| d.len() == n) {
        return (draws, SupportSource::Seated);
    }
    if let Some((camera, shared)) = link.and_then(CameraLink::drawn)
        && shared.base_from_camera.len() == n
        && !ctx.config.independent
        && let Some(draws) = jointly_with_camera(support, camera, shared, &mut ctx.rng)
    {
        return (draws, SupportSource::SharedCamera);
    }
    (
        support.draws(n, &mut ctx.rng).poses,
        SupportSource::Independent,
    )
}

/// A released part conditioned on its face sitting on the target's: each
/// particle on the face of a draw of the target, drawn through the camera
/// the particle was drawn with when both share it (so the released part
/// keeps the target's height and tilts, with their correlation); a
/// Gaussian on the target's mean face, the target's σ added to the face's.
/// With particles, also the target's draws they were seated on, one each.
pub(super) fn seated(
    ctx: &mut Context<'_>,
    name: &str,
    seat: &Seat,
    released: Representation,
    link: Option<&CameraLink>,
    log: &mut StepLog,
) -> Result<(Representation, Option<SeatDraws>), ExecError> {
    let target = ctx.store.get(&seat.target).cloned().ok_or_else(|| {
        ExecError::Internal(format!(
            "{name} sits on {}, which has no belief",
            seat.target
        ))
    })?;
    let fit = ctx.config.fit.clone();
    match released {
        Representation::Gaussian(g) => {
            let Some((_, t)) = ctx.store.gaussian(&seat.target, &fit, Some(log)) else {
                return Ok((Representation::Gaussian(g), None));
            };
            let normal = t.mean().rotation * seat.face_normal;
            let plane = Plane {
                point: (t.mean() * nalgebra::Point3::from(seat.face_point)).coords,
                normal,
                sigma_height: ((normal.transpose() * t.cov_trans() * normal)[(0, 0)]
                    + SEAT_SIGMA_HEIGHT.powi(2))
                .sqrt(),
                sigma_tilt: (t.cov_rot().trace() / 3.0 + SEAT_SIGMA_TILT.powi(2)).sqrt(),
            };
            log.approximations.push(format!(
                "{name}: seated on {}'s face, the target's σ added to the face's (their correlation dropped)",
                seat.target
            ));
            Ok((
                Representation::Gaussian(Rest::set_down(&g, seat.face, plane).posterior(&g)),
                None,
            ))
        }
        Representation::Particles(particles) => {
            let n = particles.len();
            let (targets, source) = support_draws(ctx, &target, seat, link, n);
            log.approximations.push(match source {
                SupportSource::Seated => format!(
                    "{name}: seated on {}'s face, each particle on the target's draw the insertion fused it with",
                    seat.target
                ),
                SupportSource::SharedCamera => format!(
                    "{name}: seated on {}'s face, drawn through the camera they share",
                    seat.target
                ),
                SupportSource::Independent => format!(
                    "{name}: seated on {}'s face, its draws taken as independent of {name}'s",
                    seat.target
                ),
            });
            let prior = particles
                .fit_gaussian()
                .map_err(|e| ExecError::Internal(e.to_string()))?;
            let poses = particles
                .poses()
                .iter()
                .zip(&targets)
                .map(|(pose, t)| {
                    let plane = Plane {
                        point: (t * nalgebra::Point3::from(seat.face_point)).coords,
                        normal: t.rotation * seat.face_normal,
                        sigma_height: SEAT_SIGMA_HEIGHT,
                        sigma_tilt: SEAT_SIGMA_TILT,
                    };
                    Rest::set_down(&prior, seat.face, plane).condition_draw(pose, &mut ctx.rng)
                })
                .collect();
            Ok((
                Representation::Particles(
                    Particles::from_log_weights(poses, particles.weights().log_values().to_vec())
                        .map_err(|e| ExecError::Internal(e.to_string()))?,
                ),
                Some(targets),
            ))
        }
    }
}

/// `calibrate CAMERA handeye pairs=N`: the cell moves the pattern through
/// `2N` stations; `A X = X B` on the disjoint pairs gives the camera's pose
/// with its covariance, which every later `locate` through this camera uses.
pub(super) fn calibrate(
    ctx: &mut Context<'_>,
    camera: &str,
    pairs: usize,
    out: &mut Step<CalibrateRecord>,
) -> Result<StepOutcome, Stop> {
    out.record.camera = camera.to_string();
    let description = ctx
        .description
        .camera(camera)
        .ok_or_else(|| ExecError::Description(format!("no camera `{camera}`")))?
        .clone();
    let stations = ctx.cell(|c, _| c.calibration_stations(camera, 2 * pairs))?;
    let robot = &ctx.description.robot;
    let (camera_rot, camera_trans) = description.estimate_noise();
    let noise = HandEyeNoise {
        robot_rot: Matrix3::identity() * robot.orientation_sigma_rad.powi(2),
        robot_trans: Matrix3::identity() * robot.position_sigma_m.powi(2),
        camera_rot,
        camera_trans,
    };
    let solved = match handeye::calibrate(&stations, &noise) {
        Ok(solved) => solved,
        Err(error) => {
            return Ok(StepOutcome::MeasurementInconsistent {
                detail: format!("calibration of `{camera}`: {error}"),
            });
        }
    };
    let pose = solved.base_from_camera.clone();
    let s = pose.sigmas();
    let record = &mut out.record;
    record.pairs = Some(solved.pairs);
    record.iterations = Some(solved.iterations);
    record.normalized_cost = Some(solved.normalized_cost);
    record.base_from_camera = Some(PoseRecord::from(pose.mean()));
    record.sigma_rot_rad = Some([s.rot.x, s.rot.y, s.rot.z]);
    record.sigma_trans_m = Some([s.trans.x, s.trans.y, s.trans.z]);
    if let Some(truth) = ctx.truth().and_then(|t| t.camera_in_base(camera)) {
        let (nees, dof) = pose.nees(&truth);
        out.record.nees = Some(nees);
        out.record.nees_dof = Some(dof);
    }
    out.log.approximations.push(format!(
        "`{camera}`: the calibration's rotation–translation cross-covariance is dropped (decoupled Gaussian)"
    ));
    ctx.calibrated
        .insert(camera.to_string(), solved.full.clone());
    Ok(StepOutcome::Ok)
}

/// How far above a part's top the gripper comes before it descends (m).
const APPROACH_CLEARANCE: f64 = 0.03;
/// Descent speed onto a part (m/s).
const APPROACH_SPEED: f64 = 0.05;
/// Closing speed of each jaw (m/s).
const CLOSING_SPEED: f64 = 0.03;

/// `grasp PART planar`: close the jaws on the part where the belief says
/// it is, then move its particles through the quasi-static squeeze and
/// weight them by the measured finger width. The belief is handed on as
/// particles in the gripper frame.
pub(super) fn grasp(
    ctx: &mut Context<'_>,
    part: usize,
    particles: usize,
    force: f64,
    sigma_width: f64,
    out: &mut Step<GraspRecord>,
) -> Result<StepOutcome, Stop> {
    let geometry = ctx.geometry[part].clone();
    let name = geometry.name.clone();
    out.subjects = vec![name.clone()];
    let located = in_base(ctx, &name, "grasp", &mut out.log)?;
    // Picked up, it no longer sits on anything.
    ctx.store.seat(&name, None);
    let gripper = &ctx.description.gripper;
    let pad_width = gripper.pad_width_m;
    let footprint = match &ctx.shapes[part] {
        PartShape::Box(_) => None,
        PartShape::Mesh(mesh) => match Footprint::of(mesh, &name, located.mean(), pad_width) {
            Ok(footprint) => Some(footprint),
            Err(reason) => return Ok(StepOutcome::Refused { reason }),
        },
    };
    let tool = match &footprint {
        Some(f) => crate::plan::grasp::grasp_pose_at(located.mean(), &f.centre, &f.closing),
        None => crate::plan::grasp::grasp_pose(located.mean(), &geometry.size, pad_width),
    };
    let gripper = &ctx.description.gripper;
    let above = Isometry3::from_parts(
        Translation3::from(
            tool.translation.vector + Vector3::z() * (geometry.size.z + APPROACH_CLEARANCE),
        ),
        tool.rotation,
    );
    let opening = gripper.max_opening_m;
    let free = ctx.free_speed();
    out.record.grasp = Some(PoseRecord::from(&tool));
    ctx.cell(|c, _| c.open_gripper(opening))?;
    ctx.cell(|c, k| c.move_to(&above, free, k))?;
    ctx.cell(|c, k| c.move_to(&tool, APPROACH_SPEED.min(free), k))?;
    squeeze(
        ctx,
        &geometry,
        footprint.as_ref(),
        Squeeze {
            particles,
            force,
            sigma_width,
        },
        &mut out.record,
        &mut out.log,
    )
}

/// Below this posterior mass a grasp's jammed mode is dropped: the
/// squeeze's edge noise leaves a few particles jammed degrees away from
/// the squared grasp the width confirms (0.02–0.2 % in
/// `tasks/double_pin_rotation.task`), and moment-matched they made the
/// held part's yaw σ 1.5–3 times its error.
const RARE_JAM_MASS: f64 = 0.01;

/// What the jaws close on of a mesh part standing upright: the convex
/// hull of its section at the pads' height.
pub(super) struct Footprint {
    /// The hull's centre of area at the pads' height (m, part frame): the
    /// point the jaws close about.
    pub centre: Vector3<f64>,
    /// The direction (part frame) the jaws close along: across the
    /// hull's narrowest width.
    pub closing: nalgebra::Vector2<f64>,
    /// The hull about its centre as the gripper sees it from above (its
    /// z down: y mirrored), counter-clockwise.
    pub outline: Vec<nalgebra::Vector2<f64>>,
}

impl Footprint {
    /// The footprint of `mesh` standing at `mean`; an error says why the
    /// planar squeeze does not apply (the part lies on a side, or the
    /// pads' plane misses it).
    pub(super) fn of(
        mesh: &crate::geometry::mesh::Mesh,
        part: &str,
        mean: &Isometry3<f64>,
        pad_width: f64,
    ) -> Result<Footprint, Refusal> {
        let up = mean.rotation.inverse() * Vector3::z();
        if up.z < 0.99 {
            return Err(Refusal::NotUpright {
                part: part.to_string(),
                tilt_rad: up.z.clamp(-1.0, 1.0).acos(),
            });
        }
        let (lo, hi) = mesh.bounds();
        let height = lo.z + crate::plan::grasp::pad_height(hi.z - lo.z, pad_width);
        let no_section = || Refusal::NoSection {
            part: part.to_string(),
            height_m: height,
        };
        let hull = mesh.section_hull(height).ok_or_else(no_section)?;
        let corners: Vec<nalgebra::Vector2<f64>> = hull.iter().map(|p| p.coords).collect();
        let (_, centre) = crate::estimate::grasp::area_and_centre(&corners);
        let (_, across) = crate::geometry::mesh::narrowest(&hull).ok_or_else(no_section)?;
        let mut outline: Vec<nalgebra::Vector2<f64>> = corners
            .iter()
            .map(|c| nalgebra::Vector2::new(c.x - centre.x, centre.y - c.y))
            .collect();
        outline.reverse();
        Ok(Footprint {
            centre: Vector3::new(centre.x, centre.y, height),
            closing: across,
            outline,
        })
    }
}

/// How a grasp closes and filters.
#[derive(Debug, Clone, Copy)]
pub(super) struct Squeeze {
    /// Particles of the grasp filter.
    pub particles: usize,
    /// Grip force (N).
    pub force: f64,
    /// σ of the finger-width reading (m).
    pub sigma_width: f64,
}

/// Closes the jaws where the tool stands (the open jaws already around the
/// part) and moves the part's base-frame belief through the squeeze into
/// the gripper frame at the tool's pose read once the squeeze has settled,
/// weighted by the measured width.
pub(super) fn squeeze(
    ctx: &mut Context<'_>,
    geometry: &PartGeometry,
    footprint: Option<&Footprint>,
    Squeeze {
        particles,
        force,
        sigma_width,
    }: Squeeze,
    record: &mut GraspRecord,
    log: &mut StepLog,
) -> Result<StepOutcome, Stop> {
    let name = geometry.name.clone();
    let fit = ctx.config.fit.clone();
    let gripper = &ctx.description.gripper;
    let pad_width = gripper.pad_width_m;
    let measured = match ctx.cell(|c, _| c.close_gripper(CLOSING_SPEED, force))? {
        GripOutcome::Holding { width } => width,
        GripOutcome::Empty { width } => {
            record.measured_width_m = Some(width);
            return Ok(StepOutcome::GraspMissed { width });
        }
    };
    record.measured_width_m = Some(measured);
    // Where the hand stands once the squeeze has settled: a compliant hand
    // gives under the grip (in the sim it sinks 30–45 µm on its joint
    // while the pads close on a part standing on the table), and the part
    // is held where the hand is, not where it was sent.
    let held_at = ctx.cell(|c, _| c.tool_pose())?;
    // The prior in the gripper frame: each particle through its own draw of
    // the robot's positioning error, kept with it for the later steps.
    // A located belief is sampled through its camera: each particle with
    // its own draw of the camera's pose, kept, so that later steps can draw
    // other parts this camera located with the same camera error.
    let located_by = ctx
        .store
        .get(&name)
        .and_then(|b| match (&b.representation, &b.link) {
            (
                Representation::Gaussian(_),
                Some(CameraLink::Located {
                    camera,
                    camera_from_part,
                    intrinsics,
                    rest,
                }),
            ) => Some((
                camera.clone(),
                camera_from_part.clone(),
                intrinsics.clone(),
                rest.clone(),
            )),
            _ => None,
        });
    let mut kept_errors = None;
    let (in_base, camera_draws) = match located_by {
        Some((camera, camera_from_part, intrinsics, rest)) => {
            let cameras = ctx.camera_full(&camera)?.sample(particles, &mut ctx.rng);
            // Standing on the table, each particle keeps the table's
            // error it was drawn with, as it keeps the camera's (and the
            // camera's calibration error, when its estimate shares it).
            let drawn = through_camera(
                Shared::cameras(&cameras),
                ctx.description.table.as_ref(),
                &camera_from_part,
                intrinsics.as_deref(),
                rest.as_deref(),
                &mut ctx.rng,
            );
            let (poses, tables) = (drawn.poses, drawn.tables);
            log.conversions.push(format!(
                "{name}: Gaussian -> {particles} particles, drawn through `{camera}` (its pose error kept per particle{}{})",
                if drawn.intrinsics.is_some() {
                    ", and its calibration's"
                } else {
                    ""
                },
                if tables.is_some() { ", and the table's" } else { "" }
            ));
            (
                Particles::uniform(poses),
                Some(CameraLink::Drawn {
                    camera,
                    base_from_camera: cameras,
                    tables,
                    intrinsics: drawn.intrinsics,
                }),
            )
        }
        None => {
            // Particles drawn through a camera (a released or placed part)
            // keep their camera draws.
            let drawn = ctx
                .store
                .get(&name)
                .and_then(|b| match (&b.representation, &b.link) {
                    (
                        Representation::Particles(p),
                        Some(
                            link @ CameraLink::Drawn {
                                base_from_camera, ..
                            },
                        ),
                    ) if base_from_camera.len() == p.len() => Some(link.clone()),
                    _ => None,
                });
            // A part the arm set down keeps the arm's error it was set
            // down with: the same arm at the same pose.
            kept_errors = ctx
                .store
                .get(&name)
                .and_then(|b| match (&b.representation, &b.robot) {
                    (Representation::Particles(p), Some(errors)) if errors.len() == p.len() => {
                        Some(errors.clone())
                    }
                    _ => None,
                });
            let Some((_, in_base)) = ctx.store.as_particles(&name, particles, &mut ctx.rng, log)
            else {
                return Err(ExecError::Internal(format!("{name} lost its belief")).into());
            };
            (in_base, drawn)
        }
    };
    let errors = match kept_errors {
        Some(errors) => errors,
        None => ctx.robot_errors(in_base.len()),
    };
    let relative: Vec<Isometry3<f64>> = in_base
        .poses()
        .iter()
        .zip(&errors)
        .map(|(p, e)| e.apply(&held_at).inverse() * p)
        .collect();
    // The squeeze moves the footprint's centre: a mesh part's particles
    // are of that point (the part's frame moved there) while it runs.
    let offset = Isometry3::translation(
        footprint.map_or(0.0, |f| f.centre.x),
        footprint.map_or(0.0, |f| f.centre.y),
        0.0,
    );
    let relative: Vec<Isometry3<f64>> = match footprint {
        None => relative,
        Some(_) => relative.iter().map(|p| p * offset).collect(),
    };
    let prior = Particles::from_log_weights(relative, in_base.weights().log_values().to_vec())
        .map_err(|e| ExecError::Internal(e.to_string()))?;
    // Which of the part's sides lies along the jaws follows from the plan.
    let model = match footprint {
        None => SqueezeModel::new(
            geometry.size.x,
            geometry.size.y,
            pad_width,
            gripper.pad_friction,
        ),
        Some(f) => {
            SqueezeModel::polygon(&f.outline, pad_width, gripper.pad_friction).ok_or_else(|| {
                ExecError::Internal(format!("{name}: its footprint is not a convex polygon"))
            })?
        }
    };
    let seed = ctx.rng.random::<u64>();
    match grasp_filter::update(&prior, &model, measured, sigma_width, seed) {
        GraspUpdate::Inconsistent { measured, nearest } => {
            record.nearest_predicted_m = Some(nearest);
            Ok(StepOutcome::MeasurementInconsistent {
                detail: format!(
                    "the fingers read {:.2} mm; the nearest width the belief predicts is {:.2} mm",
                    measured * 1e3,
                    nearest * 1e3
                ),
            })
        }
        GraspUpdate::Updated(posterior) => {
            let [aligned, jammed, missed] = posterior.outcome_mass;
            if jammed >= RARE_JAM_MASS {
                log.approximations.push(format!(
                    "{name}: {:.0} % of the belief is a jammed grasp (a corner on a pad)",
                    jammed * 100.0
                ));
            }
            let posterior = if jammed > 0.0 && jammed < RARE_JAM_MASS {
                log.approximations.push(format!(
                    "{name}: the {:.2} % of the belief that is a jammed grasp is dropped (a mode that rare, degrees away, would only widen the Gaussian later steps plan with)",
                    jammed * 100.0
                ));
                // Some particle is not jammed: the jammed mass is below 1.
                posterior.without(SqueezeKind::Jammed).ok_or_else(|| {
                    ExecError::Internal(format!("{name}: every particle of the grasp jammed"))
                })?
            } else {
                posterior
            };
            if let Ok(report) = posterior.particles.fit(&fit) {
                super::store::note_fit(&name, &report, log);
            }
            record.sigma_width_m = Some(sigma_width);
            record.ess = Some(posterior.ess);
            record.resampled = Some(posterior.resampled);
            record.outcome_mass = Some(OutcomeMass {
                aligned,
                jammed,
                missed,
            });
            record.log_evidence = Some(posterior.log_evidence);
            let link = camera_draws.map(|link| link.picked(&posterior.ancestors));
            let robot = Some(posterior.ancestors.iter().map(|&i| errors[i]).collect());
            let particles = match footprint {
                None => posterior.particles,
                Some(_) => {
                    let back = offset.inverse();
                    let centred = posterior.particles;
                    Particles::from_log_weights(
                        centred.poses().iter().map(|p| p * back).collect(),
                        centred.weights().log_values().to_vec(),
                    )
                    .map_err(|e| ExecError::Internal(e.to_string()))?
                }
            };
            let gripper = &ctx.description.gripper;
            let residuals = (gripper.squeeze_lean_sigma_rad, gripper.squeeze_slip_sigma_m);
            let mut slip = ctx.side_rng();
            let particles = with_squeeze_residuals(particles, residuals, &mut ctx.rng, &mut slip)
                .map_err(|e| ExecError::Internal(e.to_string()))?;
            log.approximations.push(format!(
                "{name}: the jaws stand it up between them: its lean towards a pad before the squeeze is replaced by a zero-mean one of σ {:.2} mrad (the cell's `gripper.squeeze_lean_sigma_rad`), the same for every part",
                residuals.0 * 1e3
            ));
            ctx.store.set(
                &name,
                PartBelief {
                    frame: Frame::Gripper,
                    representation: Representation::Particles(particles),
                    link,
                    robot,
                },
            );
            Ok(StepOutcome::Ok)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cell::faults::FaultInjector;
    use crate::cell::recorder::Recorder;
    use crate::cell::scripted::ScriptedCell;
    use crate::cell::{
        CallKind, Cell, CellDescription, FeatureGeometry, GripOutcome, PartGeometry,
    };
    use crate::exec::{BeliefStore, ExecConfig, finish};
    use crate::record::StepDetails;
    use nalgebra::{UnitQuaternion, Vector3};
    use rand::SeedableRng;

    fn part() -> PartGeometry {
        PartGeometry {
            name: "obj2".to_string(),
            size: Vector3::new(0.02, 0.05, 0.11),
            fixed: false,
            features: Vec::<FeatureGeometry>::new(),
            mesh: None,
        }
    }

    fn held_gaussian() -> PoseGaussian {
        PoseGaussian::new(
            Isometry3::translation(0.0, 0.0, 0.03),
            Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 4e-6)),
            Matrix3::from_diagonal(&Vector3::new(1e-8, 4e-7, 1e-8)),
        )
        .expect("valid")
    }

    fn with_context<T>(
        cell: &mut dyn Cell,
        held: Representation,
        body: impl FnOnce(&mut Context<'_>) -> T,
    ) -> T {
        with_config(cell, held, &ExecConfig::default(), body)
    }

    /// [`with_context`] under `config`.
    fn with_config<T>(
        cell: &mut dyn Cell,
        held: Representation,
        config: &ExecConfig,
        body: impl FnOnce(&mut Context<'_>) -> T,
    ) -> T {
        let description = CellDescription::builtin();
        let mut store = BeliefStore::new();
        store.set("obj2", PartBelief::new(Frame::Gripper, held));
        let mut ctx = Context {
            description: &description,
            config,
            geometry: vec![part()],
            shapes: vec![PartShape::Box(part().size)],
            symmetries: vec![vec![Isometry3::identity()]],
            store,
            rng: rand::rngs::StdRng::seed_from_u64(1),
            cell,
            cell_wall: 0.0,
            calibrated: Default::default(),
            side_streams: 0,
        };
        body(&mut ctx)
    }

    /// A seat on `obj1`, with `draws` of it aligned with the seated part.
    fn seat_on_obj1(draws: Option<Vec<Isometry3<f64>>>) -> Seat {
        Seat {
            target: "obj1".into(),
            face_point: Vector3::new(0.0, 0.0, 0.055),
            face_normal: Vector3::z(),
            face: crate::estimate::surface::Face {
                axis: -Vector3::z(),
                half: 0.055,
                name: "-z",
            },
            target_draws: draws,
            pinned: None,
        }
    }

    #[test]
    fn the_support_is_drawn_from_the_seat_then_through_the_shared_camera_then_afresh() {
        let n = 4;
        // Camera draws a metre apart, and a support located by that camera
        // to 1 µm: a draw through the camera lies by its own camera draw.
        let cameras: Vec<Isometry3<f64>> = (0..n)
            .map(|i| Isometry3::translation(i as f64, 0.0, 1.0))
            .collect();
        let seen = PoseGaussian::new(
            Isometry3::translation(0.0, 0.0, -0.9),
            Matrix3::identity() * 1e-12,
            Matrix3::identity() * 1e-12,
        )
        .expect("valid");
        let support = PartBelief {
            link: Some(CameraLink::Located {
                camera: "camera".into(),
                camera_from_part: seen,
                intrinsics: None,
                rest: None,
            }),
            ..PartBelief::new(Frame::Base, Representation::Gaussian(located()))
        };
        let drawn = CameraLink::Drawn {
            camera: "camera".into(),
            base_from_camera: cameras.clone(),
            tables: None,
            intrinsics: None,
        };
        let own: Vec<Isometry3<f64>> = (0..n)
            .map(|i| Isometry3::translation(0.0, i as f64, 0.0))
            .collect();
        let mut cell = ScriptedCell::new();
        with_context(
            &mut cell,
            Representation::Gaussian(held_gaussian()),
            |ctx| {
                // The seat's own draws, aligned one to one, come first.
                let (draws, source) = support_draws(
                    ctx,
                    &support,
                    &seat_on_obj1(Some(own.clone())),
                    Some(&drawn),
                    n,
                );
                assert_eq!(source, SupportSource::Seated);
                assert_eq!(draws, own);
                // Draws of another count are not aligned: through the camera.
                let (draws, source) = support_draws(
                    ctx,
                    &support,
                    &seat_on_obj1(Some(own[..2].to_vec())),
                    Some(&drawn),
                    n,
                );
                assert_eq!(source, SupportSource::SharedCamera);
                for (draw, camera) in draws.iter().zip(&cameras) {
                    let expected = camera.translation.vector - Vector3::new(0.0, 0.0, 0.9);
                    assert!((draw.translation.vector - expected).norm() < 1e-4);
                }
                // No camera shared: independent draws of the support's belief.
                let (draws, source) = support_draws(ctx, &support, &seat_on_obj1(None), None, n);
                assert_eq!(source, SupportSource::Independent);
                assert_eq!(draws.len(), n);
                assert!(draws.iter().all(|d| {
                    (d.translation.vector - located().mean().translation.vector).norm() < 0.05
                }));
            },
        );
        // The comparison switch takes every pair as independent.
        let config = ExecConfig {
            independent: true,
            ..ExecConfig::default()
        };
        let source = with_config(
            &mut cell,
            Representation::Gaussian(held_gaussian()),
            &config,
            |ctx| support_draws(ctx, &support, &seat_on_obj1(None), Some(&drawn), n).1,
        );
        assert_eq!(source, SupportSource::Independent);
    }

    fn tool() -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.5, 0.1, 0.2),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        )
    }

    #[test]
    fn release_expresses_a_held_gaussian_in_the_base_through_the_tool_pose() {
        let mut cell = Recorder::new(ScriptedCell::new().with_tool_pose(tool()));
        let (result, belief) = with_context(
            &mut cell,
            Representation::Gaussian(held_gaussian()),
            |ctx| {
                let result = finish(ctx, StepDetails::Release, |ctx, out| release(ctx, 0, out))
                    .expect("runs");
                (result, ctx.store.get("obj2").cloned())
            },
        );
        assert!(result.outcome.is_ok());
        let belief = belief.expect("a belief");
        assert_eq!(belief.frame, Frame::Base);
        let Representation::Gaussian(g) = belief.representation else {
            panic!("a Gaussian stays a Gaussian");
        };
        // Hand computation: the tool turned 180° about x maps the held
        // offset (0, 0, 0.03) to (0, 0, −0.03) below the tool; the arm's
        // repeatability (10 µm) adds 1e-10 m² on every axis; the rotation
        // about x swaps the signs of y and z but not the variances.
        assert!((g.mean().translation.vector - Vector3::new(0.5, 0.1, 0.17)).norm() < 1e-12);
        let expected = Vector3::new(1e-8 + 1e-10, 4e-7 + 1e-10, 1e-8 + 1e-10);
        assert!(
            (g.cov_trans().diagonal() - expected).norm() < 1e-18,
            "{}",
            g.cov_trans()
        );
        // The commands: read the tool, open, retreat up.
        let calls: Vec<CallKind> = cell.records().iter().map(|r| r.call).collect();
        assert_eq!(
            calls,
            vec![CallKind::ToolPose, CallKind::OpenGripper, CallKind::MoveTo]
        );
    }

    /// The opening's turn about the gripper's z: a Gaussian's variance
    /// about it is (1 − k)² σ² + σ_o² exactly, the other axes untouched;
    /// particles turned about it spread the same: to 1 % against their own
    /// spread before (the added turn's sampling error is 0.01 % of it), to
    /// 7 % against the Gaussian's (4 000 draws: 3 of the variance's
    /// standard errors); their translations kept; a particle in another
    /// mode is left alone.
    #[test]
    fn the_opening_jaws_take_back_a_share_of_the_turn_in_the_hand() {
        let held = held_gaussian();
        let keep = 1.0 - OPENING_TURN_FRACTION;
        let expected = keep * keep * 4e-6 + OPENING_TURN_SIGMA_RAD.powi(2);
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
        let Ok(Representation::Gaussian(g)) =
            opened(Representation::Gaussian(held.clone()), &mut rng)
        else {
            panic!("a Gaussian stays a Gaussian");
        };
        assert!((g.cov_rot()[(2, 2)] - expected).abs() < 1e-18);
        assert_eq!(g.cov_rot()[(0, 0)], 1e-6);
        assert_eq!(g.cov_trans(), held.cov_trans());
        let mut particles = held
            .sample(4000, &mut rand::rngs::StdRng::seed_from_u64(5))
            .poses()
            .to_vec();
        let far = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.03),
            UnitQuaternion::from_scaled_axis(Vector3::z() * std::f64::consts::FRAC_PI_2),
        );
        particles.push(far);
        let Ok(Representation::Particles(p)) = opened(
            Representation::Particles(Particles::uniform(particles.clone())),
            &mut rng,
        ) else {
            panic!("particles stay particles");
        };
        assert_eq!(p.poses()[4000], far);
        let fit = |poses: &[Isometry3<f64>]| {
            Particles::uniform(poses.to_vec())
                .fit_gaussian()
                .expect("particles")
        };
        let (before, after) = (fit(&particles[..4000]), fit(&p.poses()[..4000]));
        let zz = after.cov_rot()[(2, 2)];
        let drawn = keep * keep * before.cov_rot()[(2, 2)] + OPENING_TURN_SIGMA_RAD.powi(2);
        assert!((zz / drawn - 1.0).abs() < 0.01, "{zz} against {drawn}");
        assert!(
            (zz / expected - 1.0).abs() < 0.07,
            "{zz} against {expected}"
        );
        let xx = (after.cov_rot()[(0, 0)], before.cov_rot()[(0, 0)]);
        assert!((xx.0 / xx.1 - 1.0).abs() < 0.01, "{xx:?}");
        for (a, b) in p.poses().iter().zip(&particles) {
            assert_eq!(a.translation, b.translation);
        }
    }

    /// The squeeze stands a held part up between the jaws: whatever it
    /// leaned towards a pad before (3 mrad σ here) is replaced by a lean
    /// of the cell's σ that does not depend on it (4 000 particles: σ
    /// within 5 %, the correlation within 0.1: 4.5 and 6 standard errors);
    /// its lean along the pads and its place across the jaws and along them
    /// are kept exactly, and it slips along the pads by the cell's σ (within
    /// 5 %); a particle turned 60° about its up axis (another mode of a
    /// hexagon) is stood up the same way.
    #[test]
    fn the_squeeze_stands_the_part_up_between_the_jaws() {
        let upright = UnitQuaternion::from_scaled_axis(Vector3::x() * std::f64::consts::PI)
            * UnitQuaternion::from_scaled_axis(Vector3::z() * 0.3);
        let mean = Isometry3::from_parts(Translation3::new(0.0, 0.0, -0.01), upright);
        let prior = PoseGaussian::new(
            mean,
            Matrix3::from_diagonal(&Vector3::new(4e-6, 9e-6, 1e-6)),
            Matrix3::from_diagonal(&Vector3::new(1e-8, 1e-8, 1e-8)),
        )
        .expect("valid");
        let mut poses = prior
            .sample(4000, &mut rand::rngs::StdRng::seed_from_u64(8))
            .poses()
            .to_vec();
        let turned = Isometry3::from_parts(
            mean.translation,
            UnitQuaternion::from_scaled_axis(Vector3::y() * 0.02)
                * upright
                * UnitQuaternion::from_scaled_axis(Vector3::z() * std::f64::consts::FRAC_PI_3),
        );
        poses.push(turned);
        let up = part_up(&upright);
        assert_eq!(up, Vector3::z());
        let gripper = CellDescription::builtin().gripper;
        let (sigma, slip_sigma) = (gripper.squeeze_lean_sigma_rad, gripper.squeeze_slip_sigma_m);
        let mut rng = rand::rngs::StdRng::seed_from_u64(9);
        let mut slip = rand::rngs::StdRng::seed_from_u64(10);
        let after = with_squeeze_residuals(
            Particles::uniform(poses.clone()),
            (sigma, slip_sigma),
            &mut rng,
            &mut slip,
        )
        .expect("particles");
        let leans = |p: &[Isometry3<f64>]| -> Vec<f64> {
            p[..4000].iter().map(|q| lean(&(q.rotation * up))).collect()
        };
        let (before, now) = (leans(&poses), leans(after.poses()));
        let n = 4000.0;
        let mean_of = |v: &[f64]| v.iter().sum::<f64>() / n;
        let (mb, ma) = (mean_of(&before), mean_of(&now));
        let var = |v: &[f64], m: f64| v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n;
        let (vb, va) = (var(&before, mb), var(&now, ma));
        assert!(vb.sqrt() > 2.5e-3, "the prior leans: {}", vb.sqrt());
        assert!(
            (va.sqrt() / sigma - 1.0).abs() < 0.05,
            "{} against {sigma}",
            va.sqrt()
        );
        let cov = before
            .iter()
            .zip(&now)
            .map(|(b, a)| (b - mb) * (a - ma))
            .sum::<f64>()
            / n;
        assert!((cov / (vb * va).sqrt()).abs() < 0.1, "correlated");
        for (a, b) in after.poses().iter().zip(&poses) {
            let (ua, ub) = (a.rotation * up, b.rotation * up);
            assert!((ua.y - ub.y).abs() < 1e-12, "the lean along the pads");
            assert_eq!(a.translation.x, b.translation.x);
            assert_eq!(a.translation.y, b.translation.y);
        }
        let slipped = after
            .poses()
            .iter()
            .zip(&poses)
            .map(|(a, b)| (a.translation.z - b.translation.z).powi(2))
            .sum::<f64>()
            / poses.len() as f64;
        assert!(
            (slipped.sqrt() / slip_sigma - 1.0).abs() < 0.05,
            "{} against {slip_sigma}",
            slipped.sqrt()
        );
        let last = lean(&(after.poses()[4000].rotation * up));
        assert!(last.abs() < 5.0 * sigma, "{last}");
    }

    #[test]
    fn release_keeps_particles_as_particles() {
        let particles = held_gaussian().sample(2000, &mut rand::rngs::StdRng::seed_from_u64(2));
        let mut cell = ScriptedCell::new().with_tool_pose(tool());
        let belief = with_context(&mut cell, Representation::Particles(particles), |ctx| {
            let done = finish(ctx, StepDetails::Release, |ctx, out| release(ctx, 0, out));
            assert!(done.expect("runs").outcome.is_ok());
            ctx.store.get("obj2").cloned()
        });
        let Some(PartBelief {
            frame: Frame::Base,
            representation: Representation::Particles(p),
            ..
        }) = belief
        else {
            panic!("particles in the base expected");
        };
        let fitted = p.fit_gaussian().expect("particles");
        // y: 4e-7 held + 1e-10 the arm's, within sampling error of 2000
        // particles.
        let yy = fitted.cov_trans()[(1, 1)];
        assert!((yy / 4.001e-7 - 1.0).abs() < 0.1, "{yy}");
    }

    #[test]
    fn a_seated_part_is_released_onto_its_targets_face() {
        // obj2 held 3 mm off in height and tilted 1° about x in the hand's
        // belief, seated on obj1's top face (z = +55 mm), its bottom face
        // (z = −55 mm) on it; obj1 known to 0.1 mm in height, 0.02° in tilt.
        let held = PoseGaussian::new(
            Isometry3::new(Vector3::new(0.0, 0.0, 0.033), Vector3::x() * 0.0175),
            Matrix3::from_diagonal(&Vector3::new(3e-4, 3e-4, 1e-6)),
            Matrix3::from_diagonal(&Vector3::new(1e-8, 4e-7, 9e-6)),
        )
        .expect("valid");
        let particles = held.sample(4000, &mut rand::rngs::StdRng::seed_from_u64(3));
        let target = PoseGaussian::new(
            Isometry3::translation(0.5, 0.1, -0.1),
            Matrix3::identity() * (0.02f64.to_radians()).powi(2),
            Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 1e-8)),
        )
        .expect("valid");
        let mut cell = ScriptedCell::new().with_tool_pose(tool());
        let belief = with_context(&mut cell, Representation::Particles(particles), |ctx| {
            ctx.store.set(
                "obj1",
                PartBelief::new(Frame::Base, Representation::Gaussian(target.clone())),
            );
            ctx.store.seat(
                "obj2",
                Some(Seat {
                    target: "obj1".to_string(),
                    face_point: Vector3::new(0.0, 0.0, 0.055),
                    face_normal: Vector3::z(),
                    face: crate::estimate::surface::Face {
                        axis: -Vector3::z(),
                        half: 0.055,
                        name: "-z",
                    },
                    target_draws: None,
                    pinned: None,
                }),
            );
            let done = finish(ctx, StepDetails::Release, |ctx, out| release(ctx, 0, out));
            assert!(done.expect("runs").outcome.is_ok());
            ctx.store.get("obj2").cloned()
        });
        let Some(PartBelief {
            representation: Representation::Particles(p),
            ..
        }) = belief
        else {
            panic!("particles expected");
        };
        let g = p.fit_gaussian().expect("particles");
        // On the face: the centre 55 mm above obj1's top (z = −0.045 m),
        // its height σ obj1's 0.1 mm with the seat's 5 µm, its tilts
        // obj1's 0.02° with the seat's 0.05 mrad, whatever the hand said
        // (set down, not fused; 4000-draw tolerance 10 %).
        assert!(
            (g.mean().translation.z - 0.01).abs() < 2e-5,
            "{}",
            g.mean().translation.z
        );
        let sz = g.cov_trans()[(2, 2)].sqrt();
        assert!((sz / (1e-8f64 + 2.5e-11).sqrt() - 1.0).abs() < 0.1, "{sz}");
        let tilt = (0.02f64.to_radians().powi(2) + 2.5e-9).sqrt();
        for axis in 0..2 {
            let s = g.cov_rot()[(axis, axis)].sqrt();
            assert!((s / tilt - 1.0).abs() < 0.1, "{axis}: {s} vs {tilt}");
        }
        // Its turn about the vertical is the hand's (1 mrad) as the
        // opening jaws leave it.
        let keep = 1.0 - OPENING_TURN_FRACTION;
        let turn = (keep * keep * 1e-6 + OPENING_TURN_SIGMA_RAD.powi(2)).sqrt();
        let s = g.cov_rot()[(2, 2)].sqrt();
        assert!((s / turn - 1.0).abs() < 0.1, "{s} vs {turn}");
    }

    #[test]
    fn a_fault_at_each_release_call_is_a_cell_fault_and_the_last_command() {
        for kind in [CallKind::ToolPose, CallKind::OpenGripper, CallKind::MoveTo] {
            let faulty = FaultInjector::new(ScriptedCell::new().with_tool_pose(tool())).fail(
                kind,
                1,
                CellError::Device {
                    message: "e-stop".to_string(),
                },
            );
            let mut cell = Recorder::new(faulty);
            let result = with_context(
                &mut cell,
                Representation::Gaussian(held_gaussian()),
                |ctx| {
                    finish(ctx, StepDetails::Release, |ctx, out| release(ctx, 0, out))
                        .expect("runs")
                },
            );
            assert!(
                matches!(result.outcome, StepOutcome::CellFault { .. }),
                "{kind:?}"
            );
            let last = cell.records().last().expect("a call");
            assert_eq!(last.call, kind, "nothing is commanded after the fault");
        }
    }

    /// A located box at (0.5, 0.08) with the camera's σ, for the grasp.
    fn located() -> PoseGaussian {
        PoseGaussian::new(
            Isometry3::new(Vector3::new(0.5, 0.08, 0.055), Vector3::z() * 0.1),
            Matrix3::from_diagonal(&Vector3::new(2e-5, 2e-5, 2e-5)),
            Matrix3::from_diagonal(&Vector3::new(3e-6, 2e-6, 2e-6)),
        )
        .expect("valid")
    }

    fn grasp_with(cell: &mut dyn Cell) -> (crate::exec::Done, Option<PartBelief>) {
        let description = CellDescription::builtin();
        let config = ExecConfig::default();
        let mut store = BeliefStore::new();
        store.set(
            "obj2",
            PartBelief::new(Frame::Base, Representation::Gaussian(located())),
        );
        let mut ctx = Context {
            description: &description,
            config: &config,
            geometry: vec![part()],
            shapes: vec![PartShape::Box(part().size)],
            symmetries: vec![vec![Isometry3::identity()]],
            store,
            rng: rand::rngs::StdRng::seed_from_u64(5),
            cell,
            cell_wall: 0.0,
            calibrated: Default::default(),
            side_streams: 0,
        };
        let result = finish(&mut ctx, StepDetails::Grasp, |ctx, out| {
            grasp(ctx, 0, 2000, 30.0, 0.5e-3, out)
        })
        .expect("runs");
        (result, ctx.store.get("obj2").cloned())
    }

    #[test]
    fn grasp_closes_over_the_mean_along_the_short_side_and_collapses_it() {
        let mut cell =
            Recorder::new(ScriptedCell::new().with_grip(GripOutcome::Holding { width: 0.01996 }));
        let (result, belief) = grasp_with(&mut cell);
        assert!(result.outcome.is_ok(), "{:?}", result.outcome);
        let calls: Vec<CallKind> = cell.records().iter().map(|r| r.call).collect();
        assert_eq!(
            calls,
            vec![
                CallKind::OpenGripper,
                CallKind::MoveTo,
                CallKind::MoveTo,
                CallKind::CloseGripper,
                // Where the hand stands once the squeeze settled.
                CallKind::ToolPose
            ]
        );
        // The plan: over the mean, z down, closing (tool x) along the box's x.
        let tool = crate::plan::grasp::grasp_pose(located().mean(), &part().size, 0.02);
        assert!((tool.translation.vector - Vector3::new(0.5, 0.08, 0.0367)).norm() < 1e-4);
        let closing = tool.rotation * Vector3::x();
        let box_x = located().mean().rotation * Vector3::x();
        assert!(closing.dot(&box_x) > 0.9999);
        assert!((tool.rotation * Vector3::z()).z < -0.9999);
        let Some(PartBelief {
            frame: Frame::Gripper,
            representation: Representation::Particles(p),
            ..
        }) = belief
        else {
            panic!("particles in the gripper expected");
        };
        let fit = p.fit_gaussian().expect("particles");
        // Across the jaws: √3 mm before, tens of µm after; along the jaws
        // the prior's √2 mm and the robot's 0.3 mm remain.
        assert!(fit.cov_trans()[(0, 0)].sqrt() < 0.1e-3);
        let along = fit.cov_trans()[(1, 1)].sqrt();
        assert!(
            (along / (2e-6f64 + 9e-8).sqrt() - 1.0).abs() < 0.1,
            "{along}"
        );
    }

    #[test]
    fn a_width_the_belief_cannot_explain_is_an_outcome_with_both_numbers() {
        let mut cell = ScriptedCell::new().with_grip(GripOutcome::Holding { width: 0.035 });
        let (result, _) = grasp_with(&mut cell);
        let StepOutcome::MeasurementInconsistent { detail } = &result.outcome else {
            panic!("{:?}", result.outcome);
        };
        assert!(
            detail.contains("35.00 mm") && detail.contains("19.96 mm"),
            "{detail}"
        );
    }

    #[test]
    fn closing_on_nothing_is_a_missed_grasp() {
        let mut cell = ScriptedCell::new().with_grip(GripOutcome::Empty { width: 0.0 });
        let (result, belief) = grasp_with(&mut cell);
        assert_eq!(result.outcome, StepOutcome::GraspMissed { width: 0.0 });
        // The belief stays where it was: in the base.
        assert_eq!(belief.map(|b| b.frame), Some(Frame::Base));
    }
}
