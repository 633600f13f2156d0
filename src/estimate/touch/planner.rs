//! Touch planning: where to touch next from the current belief, and the
//! planning belief's update by each reading.

use super::*;
use crate::belief::{CorrelatedPose, so3};
use nalgebra::{Isometry3, Matrix6, Point3, Unit, Vector3, Vector6};
use serde::Serialize;

/// A feature to keep clear of: a circle on a face (part frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Keepout {
    /// The face it is on.
    pub face: usize,
    /// Its centre (part frame, m).
    pub centre: Point3<f64>,
    /// Its radius (m).
    pub radius: f64,
    /// It stands out of the face (a pin): the tip must clear it by 3σ all
    /// along its approach, since touching it is a collision, not a miss.
    pub solid: bool,
}

/// Where the probe may go, as the planner needs it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TouchSetting {
    /// The part and probe.
    pub model: ProximityModel,
    /// Features on faces (pins, holes) the tip must not land on.
    pub keepouts: Vec<Keepout>,
    /// The table's height (base z, m): no touch below it, none on a face
    /// that looks down.
    pub table_z: f64,
    /// How far below the hand's lowest point the tip's centre reaches (m):
    /// a side touch lower than this below the part's top would bring the
    /// hand onto the part.
    pub reach: f64,
    /// Free travel before the expected contact (m), on top of 3σ.
    pub clearance: f64,
    /// How far features (pins) stand above the box's top (m): the hand
    /// keeps clear of them too.
    pub stand_out: f64,
}

/// The series' best samples polished in search of a rival pose.
pub(super) const RIVAL_CANDIDATES: usize = 6;

/// Added to a contact's expected spread before it is gated (m): the
/// planner's linear prediction is no better than this.
pub(super) const GATE_FLOOR: f64 = 0.1e-3;

/// The least reading σ the planner judges information with (m).
pub(super) const PLANNING_SIGMA: f64 = 0.5e-3;

/// One planned touch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TouchPlan {
    /// The face to touch.
    pub face: usize,
    /// The point to touch on it (part frame, m).
    pub point_in_part: Point3<f64>,
    /// Where the tip's centre starts (base frame, m).
    pub start: Point3<f64>,
    /// The direction of the approach (base frame): into the face.
    pub direction: Unit<Vector3<f64>>,
    /// How far it may go (m).
    pub travel: f64,
    /// The expected information of the reading (nats).
    pub information: f64,
}

/// The height (base z) of the highest corner of a box with half-extents
/// `half` at `pose`.
///
/// ```
/// use nalgebra::{Isometry3, Vector3};
/// use sigmatask::estimate::touch::highest_corner;
/// let standing = Isometry3::translation(0.5, 0.0, 0.055);
/// assert!((highest_corner(&standing, &Vector3::new(0.01, 0.025, 0.055)) - 0.11).abs() < 1e-12);
/// ```
pub fn highest_corner(pose: &Isometry3<f64>, half: &Vector3<f64>) -> f64 {
    (0..8)
        .map(|i| {
            let corner = Vector3::new(
                if i & 1 == 0 { half.x } else { -half.x },
                if i & 2 == 0 { half.y } else { -half.y },
                if i & 4 == 0 { half.z } else { -half.z },
            );
            (pose * Point3::from(corner)).z
        })
        .fold(f64::NEG_INFINITY, f64::max)
}

/// The direction to approach a face whose outward normal is `n` (base
/// frame): vertical for a face within 25° of looking up, horizontal for
/// one within 25° of looking sideways, `−n` otherwise.
pub(super) fn approach_direction(n: &Vector3<f64>) -> Vector3<f64> {
    let limit = 25f64.to_radians().cos();
    if n.z > limit {
        -Vector3::z()
    } else if n.z.abs() < (1.0 - limit * limit).sqrt() {
        -Vector3::new(n.x, n.y, 0.0).normalize()
    } else {
        -n
    }
}

/// The linearised point-on-plane reading of touching `point` (part frame)
/// on the face whose outward normal is `outward` (part frame) of the part
/// at `mean`: `H` with `δd = H ξ` for the left
/// perturbation `ξ = [δR; δt]`, and the face's normal in the base.
pub(super) fn plane_jacobian(
    mean: &Isometry3<f64>,
    outward: &Vector3<f64>,
    point: &Point3<f64>,
) -> (Vector6<f64>, Vector3<f64>) {
    let n = mean.rotation * outward;
    let a = mean.rotation * point.coords;
    let an = a.cross(&n);
    (Vector6::new(an.x, an.y, an.z, n.x, n.y, n.z), n)
}

/// The next touch: of a grid of candidate points on the faces that do not
/// look down, the one whose reading is expected to tell the most about the
/// pose: the information of a point-on-plane reading,
/// `½ ln(1 + HΣHᵀ/σ²)`, times the chance that the tip lands on the face
/// (clear of its edges and keep-outs under the belief). Candidates with
/// less than 1σ of room, too near the table or an earlier touch, or that
/// would bring the hand onto the part, are never chosen; `None` when no
/// candidate is left.
///
/// ```
/// use nalgebra::{Isometry3, Matrix6, Vector3};
/// use sigmatask::belief::CorrelatedPose;
/// use sigmatask::estimate::touch::{plan_touch, ProximityModel, TouchSetting, TouchShape};
/// let model = ProximityModel { shape: TouchShape::Box(Vector3::new(0.03, 0.02, 0.015)), tip_radius: 0.002,
///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
/// let setting = TouchSetting { model: model.clone(), keepouts: vec![], table_z: 0.0, reach: 0.05, clearance: 0.003, stand_out: 0.0 };
/// let belief = CorrelatedPose::new(Isometry3::translation(0.5, 0.0, 0.015), Matrix6::identity() * 1e-6).unwrap();
/// let plan = plan_touch(&belief, &setting, &[]).unwrap();
/// assert_ne!(plan.face, 5, "never the face on the table");
/// ```
pub fn plan_touch(
    belief: &CorrelatedPose,
    setting: &TouchSetting,
    done: &[TouchPlan],
) -> Option<TouchPlan> {
    plan_judged(belief, belief.cov(), setting, done)
}

/// [`plan_touch`] with the information judged on its own covariance.
pub(super) fn plan_judged(
    belief: &CorrelatedPose,
    judge: &Matrix6<f64>,
    setting: &TouchSetting,
    done: &[TouchPlan],
) -> Option<TouchPlan> {
    let model = &setting.model;
    let mean = belief.mean();
    let cov = belief.cov();
    let r = model.tip_radius;
    let top = model.shape.highest(mean) + setting.stand_out;
    let mut best: Option<TouchPlan> = None;
    let mut best_expected = f64::NEG_INFINITY;
    for f in 0..model.shape.face_count() {
        let outward = model.shape.face_outward(f);
        let n_base = mean.rotation * outward;
        if n_base.z < -0.5 {
            continue;
        }
        for (point, room) in candidates(&model.shape, f) {
            let (row, n) = plane_jacobian(mean, &outward, &point);
            // The 3σ displacement of the landing point, in the base.
            let a_vec = mean.rotation * point.coords;
            let mut jp = nalgebra::Matrix3x6::zeros();
            jp.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&(-so3::hat(&a_vec)));
            jp.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&nalgebra::Matrix3::identity());
            let point_cov = jp * cov * jp.transpose();
            let three_sigma = 3.0 * point_cov.symmetric_eigenvalues().amax().max(0.0).sqrt();
            // How far the landing point may stray along each of the
            // face's axes, and in its plane at worst.
            let sigma_along = |axis: usize| {
                let mut e = Vector3::zeros();
                e[axis] = 1.0;
                let e = mean.rotation * e;
                (e.transpose() * point_cov * e)[0].max(1e-18).sqrt()
            };
            let plane = nalgebra::Matrix3::identity() - n * n.transpose();
            let in_plane = (plane * point_cov * plane)
                .symmetric_eigenvalues()
                .amax()
                .max(1e-18)
                .sqrt();
            // Room to the face's edges and keep-outs, in σ, and the chance
            // that the tip lands on the face: a box's along each of its
            // face's axes, a mesh face's towards its outline's nearest
            // point.
            let spare = r + 1e-3;
            let (mut safety, mut hit) = match room {
                Room::Rectangle([(j, rj), (k, rk)]) => {
                    let sj = (rj - spare) / sigma_along(j);
                    let sk = (rk - spare) / sigma_along(k);
                    (
                        sj.min(sk),
                        (1.0 - 2.0 * upper_tail(sj)) * (1.0 - 2.0 * upper_tail(sk)),
                    )
                }
                Room::Outline(room, towards) => {
                    let e = mean.rotation * towards;
                    let sigma = (e.transpose() * point_cov * e)[0].max(1e-18).sqrt();
                    let s = (room - spare) / sigma;
                    (s, 1.0 - 2.0 * upper_tail(s))
                }
            };
            let variance = (row.transpose() * cov * row)[0];
            let along = variance.max(0.0).sqrt() * 3.0 + setting.clearance;
            // The approach: straight down onto a face that looks up, level
            // onto one that looks sideways, along the believed normal
            // otherwise (and then its start lies this far sideways of its
            // end).
            let approach = approach_direction(&n);
            let lean = along * (1.0 - approach.dot(&n).powi(2)).max(0.0).sqrt();
            let mut blocked = false;
            for o in setting.keepouts.iter().filter(|o| o.face == f) {
                let d = point.coords - o.centre.coords;
                let d = d - outward * d.dot(&outward);
                let room = d.norm() - o.radius - spare;
                if o.solid {
                    blocked |= room - lean < 3.0 * in_plane;
                } else {
                    let so = room / in_plane;
                    safety = safety.min(so);
                    hit *= 1.0 - upper_tail(so);
                }
            }
            if blocked {
                continue;
            }
            if safety < 1.0 {
                continue;
            }
            let target = mean * point + n * r;
            // The table, and the hand above a side touch.
            if n.z < 0.5 {
                if target.z - r - three_sigma - 2e-3 < setting.table_z {
                    continue;
                }
                if top + three_sigma + 2e-3 - target.z > setting.reach {
                    continue;
                }
            }
            // Earlier touches on this face.
            let spacing = match &model.shape {
                TouchShape::Box(h) => {
                    let (axis, _) = face_axis(f);
                    0.25 * h[(axis + 1) % 3].min(h[(axis + 2) % 3])
                }
                TouchShape::Mesh(mesh) => 0.25 * mesh.faces()[f].half_size(),
            };
            if done
                .iter()
                .any(|d| d.face == f && (d.point_in_part - point).norm() < spacing)
            {
                continue;
            }
            // Judged with a reading σ of at least 0.5 mm, a direction one
            // touch has found still gains from a second, so extra touches
            // spread over the directions and make each one checkable
            // against another (a wrong contact stands out).
            let judged = model.sigma_position.max(PLANNING_SIGMA);
            let judged_variance = (row.transpose() * judge * row)[0];
            let information = 0.5 * (1.0 + judged_variance / (judged * judged)).ln();
            // The expected information: a miss tells little.
            let expected = information * hit.max(0.0);
            if best.is_none_or(|_| expected > best_expected + 1e-12) {
                let start = target - approach * (along / approach.dot(&-n).max(0.5));
                // A mesh need not be convex: the tip's way there (down
                // from above the part, then along the approach to just
                // short of the face) must clear it at the mean.
                if let TouchShape::Mesh(_) = &model.shape {
                    let above = Point3::new(start.x, start.y, start.z.max(top + 0.02));
                    let short = target - approach * 0.5e-3;
                    if model.miss_depth(mean, &above, &start) > 0.0
                        || model.miss_depth(mean, &start, &short) > 0.0
                    {
                        continue;
                    }
                }
                best_expected = expected;
                best = Some(TouchPlan {
                    face: f,
                    point_in_part: point,
                    start,
                    direction: Unit::new_normalize(approach),
                    travel: 2.0 * along / approach.dot(&-n).max(0.5),
                    information,
                });
            }
        }
    }
    best
}

/// A candidate's room to the edges of its face (m).
enum Room {
    /// On a box's face: to the edges along each of the face's two axes
    /// (axis index, room).
    Rectangle([(usize, f64); 2]),
    /// On a mesh's face: to its outline, and the direction it is nearest
    /// in (part frame).
    Outline(f64, Vector3<f64>),
}

/// The points of face `f` a touch may be planned on, with their room: a
/// box face's 7 × 7 grid from −0.9 to 0.9 of its half sides; a mesh
/// face's grid over its extent, the points on it.
fn candidates(shape: &TouchShape, f: usize) -> Vec<(Point3<f64>, Room)> {
    match shape {
        TouchShape::Box(h) => {
            const GRID: usize = 7;
            let (axis, sign) = face_axis(f);
            let (j, k) = ((axis + 1) % 3, (axis + 2) % 3);
            let frac = |i: usize| -0.9 + 1.8 * i as f64 / (GRID - 1) as f64;
            let mut out = Vec::with_capacity(GRID * GRID);
            for a in 0..GRID {
                for b in 0..GRID {
                    let mut p = Vector3::zeros();
                    p[axis] = sign * h[axis];
                    p[j] = frac(a) * h[j];
                    p[k] = frac(b) * h[k];
                    out.push((
                        Point3::from(p),
                        Room::Rectangle([(j, h[j] - p[j].abs()), (k, h[k] - p[k].abs())]),
                    ));
                }
            }
            out
        }
        TouchShape::Mesh(mesh) => mesh
            .candidates(f)
            .iter()
            .map(|l| (Point3::from(l.point), Room::Outline(l.room, l.towards)))
            .collect(),
    }
}

/// The planning belief after a reading of `plan`: a Kalman step on the
/// point-on-plane residual of a contact (the belief unchanged by a miss,
/// or by a contact more than `gate` σ from where it was expected, which
/// the planner does not trust and the estimator judges). Returns the new
/// belief and the reading's innovation in σ.
///
/// ```
/// use nalgebra::{Isometry3, Matrix6, Point3, Vector3, Unit};
/// use sigmatask::belief::CorrelatedPose;
/// use sigmatask::estimate::touch::{plan_touch, update_plan_belief, ProximityModel, TouchReading, TouchSetting, TouchShape};
/// let model = ProximityModel { shape: TouchShape::Box(Vector3::new(0.03, 0.02, 0.015)), tip_radius: 0.002,
///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
/// let setting = TouchSetting { model: model.clone(), keepouts: vec![], table_z: 0.0, reach: 0.05, clearance: 0.003, stand_out: 0.0 };
/// let belief = CorrelatedPose::new(Isometry3::translation(0.5, 0.0, 0.015), Matrix6::identity() * 1e-6).unwrap();
/// let plan = plan_touch(&belief, &setting, &[]).unwrap();
/// // The face was exactly where it was believed to be.
/// let reading = TouchReading::Contact { centre: plan.start + plan.direction.into_inner() * plan.travel / 2.0,
///     normal: -plan.direction };
/// let (after, innovation) = update_plan_belief(&belief, &model, &plan, &reading, 4.0);
/// assert!(innovation.unwrap().abs() < 1e-9);
/// assert!(after.cov().determinant() < belief.cov().determinant());
/// ```
pub fn update_plan_belief(
    belief: &CorrelatedPose,
    model: &ProximityModel,
    plan: &TouchPlan,
    reading: &TouchReading,
    gate: f64,
) -> (CorrelatedPose, Option<f64>) {
    let Some((row, innovation, s)) = contact_residual(belief, model, plan, reading) else {
        return (belief.clone(), None);
    };
    let (mean, cov) = (belief.mean(), belief.cov());
    let in_sigmas = innovation / s.sqrt();
    if in_sigmas.abs() > gate {
        return (belief.clone(), Some(in_sigmas));
    }
    let gain = cov * row / s;
    let xi = gain * innovation;
    let new_cov = crate::belief::covariance::symmetrized(
        &((Matrix6::identity() - gain * row.transpose()) * cov),
    );
    let new_mean = perturbed(mean, &xi);
    match CorrelatedPose::new(new_mean, new_cov) {
        Ok(updated) => (updated, Some(in_sigmas)),
        Err(_) => (belief.clone(), Some(in_sigmas)),
    }
}

/// A contact's point-on-plane residual on `plan`'s face: the Jacobian row,
/// the innovation (m) and its variance; `None` for a miss.
pub(super) fn contact_residual(
    belief: &CorrelatedPose,
    model: &ProximityModel,
    plan: &TouchPlan,
    reading: &TouchReading,
) -> Option<(Vector6<f64>, f64, f64)> {
    let TouchReading::Contact { centre, .. } = reading else {
        return None;
    };
    let mean = belief.mean();
    let (row, n) = plane_jacobian(
        mean,
        &model.shape.face_outward(plan.face),
        &plan.point_in_part,
    );
    let face_point = mean * plan.point_in_part;
    let innovation = n.dot(&(centre - face_point)) - model.tip_radius;
    let s = (row.transpose() * belief.cov() * row)[0]
        + model.sigma_position * model.sigma_position
        + GATE_FLOOR * GATE_FLOOR;
    Some((row, innovation, s))
}

/// How far, in σ, a contact landed from where the planning belief
/// expected it on `plan`'s face (`None` for a miss): the innovation of
/// [`update_plan_belief`] without the update.
///
/// ```
/// use nalgebra::{Isometry3, Matrix6, Vector3};
/// use sigmatask::belief::CorrelatedPose;
/// use sigmatask::estimate::touch::{innovation, plan_touch, ProximityModel, TouchReading, TouchSetting, TouchShape};
/// let model = ProximityModel { shape: TouchShape::Box(Vector3::new(0.03, 0.02, 0.015)), tip_radius: 0.002,
///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
/// let setting = TouchSetting { model: model.clone(), keepouts: vec![], table_z: 0.0, reach: 0.05, clearance: 0.003, stand_out: 0.0 };
/// let belief = CorrelatedPose::new(Isometry3::translation(0.5, 0.0, 0.015), Matrix6::identity() * 1e-8).unwrap();
/// let plan = plan_touch(&belief, &setting, &[]).unwrap();
/// // The face was met 1 mm early along the approach: some 6σ.
/// let centre = plan.start + plan.direction.into_inner() * (plan.travel / 2.0 - 1e-3);
/// let reading = TouchReading::Contact { centre, normal: -plan.direction };
/// assert!(innovation(&belief, &model, &plan, &reading).unwrap().abs() > 4.0);
/// ```
pub fn innovation(
    belief: &CorrelatedPose,
    model: &ProximityModel,
    plan: &TouchPlan,
    reading: &TouchReading,
) -> Option<f64> {
    contact_residual(belief, model, plan, reading).map(|(_, innovation, s)| innovation / s.sqrt())
}

/// The covariance the planner judges information with, after a contact
/// on `plan`'s line: a Kalman step with the reading's σ taken as at least
/// 0.5 mm, so that a direction one touch has found still gains from a
/// second and extra touches spread over the directions (each then
/// checkable against another: a wrong contact stands out).
pub(super) fn judged_update(
    judge: &Matrix6<f64>,
    mean: &Isometry3<f64>,
    model: &ProximityModel,
    plan: &TouchPlan,
) -> Matrix6<f64> {
    let (row, _) = plane_jacobian(
        mean,
        &model.shape.face_outward(plan.face),
        &plan.point_in_part,
    );
    let judged = model.sigma_position.max(PLANNING_SIGMA);
    let s = (row.transpose() * judge * row)[0] + judged * judged;
    let gain = judge * row / s;
    crate::belief::covariance::symmetrized(
        &((Matrix6::identity() - gain * row.transpose()) * judge),
    )
}
