//! A part's pose from a 3D camera's point cloud: registration of the
//! part's box to the points, and its uncertainty by Monte Carlo over the
//! camera's calibration and depth noise (ALGORITHMS.md §3).
//!
//! Registration is point-to-plane least squares: each point is paired with
//! the nearest face of the box at the current estimate, its residual is its
//! signed distance to that face, and Gauss–Newton moves the pose (left
//! perturbation in the camera frame) with Huber weights, so that points on
//! a pin or past an edge do not drag it. The start is the prior when there
//! is one; otherwise the box is taken upright on the table (whose normal
//! the caller gives in the camera frame), at the points' centroid pushed
//! half a side away from the camera, at each of four yaws 90° apart from
//! the points' principal direction, and the best fit wins (by the median
//! distance of the points, which a pin's points do not sway). A box's yaw
//! is ambiguous by 180° to its shape alone: of two equally good fits the one
//! nearer a reference orientation is kept (the executor gives the base's
//! axes). Each fit is trimmed: a second round leaves out the points beyond
//! 3 robust σ of the first (those on a pin or on another part).
//!
//! The uncertainty: for each of `samples` draws, the cloud is re-derived as
//! the camera would have computed it with a draw of its intrinsic
//! calibration (focal lengths, principal point) and fresh depth noise, and
//! registered again from the estimate; the spread of those estimates is the
//! covariance of the pose.

use crate::belief::left_perturbation;
use crate::belief::so3::hat;
use crate::belief::{PoseGaussian, left_perturbed};
use crate::geometry::mesh::Mesh;
use nalgebra::{
    Isometry3, Matrix3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6,
};
use rand::Rng;
use rand::RngExt;
use rand_distr::StandardNormal;

/// The camera's calibration as it reports it, and its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    /// Focal lengths (px).
    pub focal: [f64; 2],
    /// Principal point (px).
    pub principal: [f64; 2],
    /// σ of the focal lengths (px).
    pub focal_sigma: [f64; 2],
    /// σ of the principal point (px).
    pub principal_sigma: [f64; 2],
    /// σ of a depth at 1 m (m), growing with depth².
    pub depth_sigma: f64,
}

/// Why a cloud could not be registered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistrationError {
    /// Too few points to fix six degrees of freedom.
    #[error("the camera saw {0} points of the part; registration needs at least 12")]
    TooFewPoints(usize),
    /// The normal equations are singular: the points do not fix the pose.
    #[error("the points do not fix the part's pose (they lie on too few faces)")]
    Degenerate,
}

/// A registration.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// The part in the camera frame.
    pub camera_from_part: Isometry3<f64>,
    /// RMS distance of the points to the box (m).
    pub rms: f64,
    /// Gauss–Newton iterations.
    pub iterations: usize,
    /// The points fitted (after trimming).
    pub points: usize,
}

/// Huber threshold on a point's distance to the box (m).
const HUBER: f64 = 1.5e-3;

/// The signed distance of `q` (part frame) to the nearest face of the box
/// and that face's outward normal.
fn nearest_face(q: &Vector3<f64>, half: &Vector3<f64>) -> (f64, Vector3<f64>) {
    // The face whose plane is nearest, among those the point projects onto
    // or, outside the box, the one it is farthest beyond.
    let mut best = (f64::INFINITY, Vector3::zeros(), f64::INFINITY);
    for k in 0..3 {
        for sign in [-1.0, 1.0] {
            let d = sign * q[k] - half[k];
            // Distance to the face rectangle, not just its plane.
            let mut outside = 0.0;
            for j in 0..3 {
                if j != k {
                    outside += (q[j].abs() - half[j]).max(0.0).powi(2);
                }
            }
            let distance = (d * d + outside).sqrt();
            if distance < best.2 {
                let mut n = Vector3::zeros();
                n[k] = sign;
                best = (d, n, distance);
            }
        }
    }
    (best.0, best.1)
}

/// A solid a cloud registers to: the signed distance of a point (part
/// frame) to its surface, and the outward direction along which that
/// distance grows (the nearest face's normal).
pub trait Surface: Sync {
    /// `(signed distance, outward normal)` of `q` in the part's frame.
    fn signed_distance(&self, q: &Vector3<f64>) -> (f64, Vector3<f64>);
}

/// A box of these half-sides, centred on its frame: the distance to the
/// plane of its nearest face, in closed form.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxSurface(pub Vector3<f64>);

impl Surface for BoxSurface {
    fn signed_distance(&self, q: &Vector3<f64>) -> (f64, Vector3<f64>) {
        nearest_face(q, &self.0)
    }
}

/// A closed mesh: the distance to its nearest face, edge or corner through
/// parry's BVH.
impl Surface for Mesh {
    fn signed_distance(&self, q: &Vector3<f64>) -> (f64, Vector3<f64>) {
        Mesh::signed_distance(self, q)
    }
}

fn perturb(pose: &Isometry3<f64>, delta: &Vector6<f64>) -> Isometry3<f64> {
    left_perturbed(
        pose,
        &delta.fixed_rows::<3>(0).into_owned(),
        &delta.fixed_rows::<3>(3).into_owned(),
    )
}

/// Registers the box of half-sides `half` to `points` (camera frame) from
/// `start`.
///
/// ```
/// use nalgebra::{Isometry3, Point3, Vector3};
/// use sigmatask::estimate::camera::register;
/// let half = Vector3::new(0.01, 0.025, 0.055);
/// let truth = Isometry3::new(Vector3::new(0.0, 0.0, 0.7), Vector3::new(0.3, 0.2, 0.1));
/// // Points on three faces of the box.
/// let mut points = Vec::new();
/// for i in 0..10 { for j in 0..10 {
///     let (a, b) = (i as f64 / 9.0 * 2.0 - 1.0, j as f64 / 9.0 * 2.0 - 1.0);
///     for q in [Vector3::new(-half.x, a * half.y, b * half.z), Vector3::new(a * half.x, -half.y, b * half.z), Vector3::new(a * half.x, b * half.y, -half.z)] {
///         points.push(truth * Point3::from(q));
///     }
/// }}
/// let start = Isometry3::new(Vector3::new(0.003, -0.002, 0.705), Vector3::new(0.33, 0.18, 0.12));
/// let fit = register(&points, &half, &start).unwrap();
/// assert!((fit.camera_from_part.translation.vector - truth.translation.vector).norm() < 1e-9);
/// ```
pub fn register(
    points: &[Point3<f64>],
    half: &Vector3<f64>,
    start: &Isometry3<f64>,
) -> Result<Registration, RegistrationError> {
    register_to(points, &BoxSurface(*half), start)
}

/// Registers any [`Surface`] (a box, a mesh) to `points` (camera frame)
/// from `start`: point-to-plane Gauss–Newton on the nearest faces, Huber
/// weights, one trimmed round.
pub fn register_to(
    points: &[Point3<f64>],
    half: &dyn Surface,
    start: &Isometry3<f64>,
) -> Result<Registration, RegistrationError> {
    if points.len() < 12 {
        return Err(RegistrationError::TooFewPoints(points.len()));
    }
    let first = gauss_newton(points, half, start)?;
    // Trimmed: points far from the fitted box (on a pin, on another part)
    // are left out and the fit repeated from where it stands.
    let distances = distances(points, half, &first.camera_from_part);
    let scale = 1.4826 * median(&distances);
    let threshold = (3.0 * scale).max(TRIM_FLOOR);
    let kept: Vec<Point3<f64>> = points
        .iter()
        .zip(&distances)
        .filter(|(_, d)| **d <= threshold)
        .map(|(p, _)| *p)
        .collect();
    if kept.len() == points.len() || kept.len() < 12 {
        return Ok(first);
    }
    let mut second = gauss_newton(&kept, half, &first.camera_from_part)?;
    second.iterations += first.iterations;
    Ok(second)
}

/// Points farther than this from the box are always kept out of a trimmed
/// fit's second round only beyond 3 robust σ of the first (m).
const TRIM_FLOOR: f64 = 1e-3;

fn distances(points: &[Point3<f64>], half: &dyn Surface, pose: &Isometry3<f64>) -> Vec<f64> {
    let inverse = pose.rotation.inverse();
    points
        .iter()
        .map(|p| {
            half.signed_distance(&(inverse * (p.coords - pose.translation.vector)))
                .0
                .abs()
        })
        .collect()
}

fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// Gauss–Newton from `start` on all `points`.
fn gauss_newton(
    points: &[Point3<f64>],
    half: &dyn Surface,
    start: &Isometry3<f64>,
) -> Result<Registration, RegistrationError> {
    let mut pose = *start;
    let mut iterations = 0;
    for iteration in 0..50 {
        iterations = iteration + 1;
        let (mut h, mut g) = (Matrix6::zeros(), Vector6::zeros());
        let r_t = pose.rotation.to_rotation_matrix().into_inner().transpose();
        for p in points {
            let rel = p.coords - pose.translation.vector;
            let q = r_t * rel;
            let (d, n) = half.signed_distance(&q);
            // dq/dω = Rᵀ [p − t]x, dq/dv = −Rᵀ.
            let dq_dw = r_t * hat(&rel);
            let mut j = Vector6::zeros();
            j.fixed_rows_mut::<3>(0).copy_from(&(dq_dw.transpose() * n));
            j.fixed_rows_mut::<3>(3)
                .copy_from(&(-(r_t.transpose() * n)));
            let w = if d.abs() <= HUBER {
                1.0
            } else {
                HUBER / d.abs()
            };
            h += j * j.transpose() * w;
            g += j * d * w;
        }
        let Some(inverse) = h.try_inverse() else {
            return Err(RegistrationError::Degenerate);
        };
        let step = -inverse * g;
        if !step.iter().all(|v| v.is_finite()) {
            return Err(RegistrationError::Degenerate);
        }
        pose = perturb(&pose, &step);
        if step.norm() < 1e-10 {
            break;
        }
    }
    let d = distances(points, half, &pose);
    let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
    Ok(Registration {
        camera_from_part: pose,
        rms,
        iterations,
        points: points.len(),
    })
}

/// A start for [`register`] without a prior: the box upright (`up` is the
/// table's normal in the camera frame), at four yaws about the points'
/// principal direction in the table plane, at their centroid pushed half a
/// side away from the camera; the best of the four registrations.
pub fn register_without_prior(
    points: &[Point3<f64>],
    half: &Vector3<f64>,
    up: &Vector3<f64>,
    reference: &UnitQuaternion<f64>,
) -> Result<Registration, RegistrationError> {
    if points.len() < 12 {
        return Err(RegistrationError::TooFewPoints(points.len()));
    }
    let up = up.normalize();
    let centroid: Vector3<f64> =
        points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / points.len() as f64;
    // The table-plane axes: the camera's view direction projected, and its
    // perpendicular.
    let view = (Vector3::z() - up * up.z)
        .try_normalize(1e-9)
        .unwrap_or(Vector3::x());
    let side = up.cross(&view);
    let mut scatter = nalgebra::Matrix2::zeros();
    for p in points {
        let d = p.coords - centroid;
        let v = nalgebra::Vector2::new(d.dot(&view), d.dot(&side));
        scatter += v * v.transpose();
    }
    let eigen = scatter.symmetric_eigen();
    let major = if eigen.eigenvalues[0] >= eigen.eigenvalues[1] {
        eigen.eigenvectors.column(0).into_owned()
    } else {
        eigen.eigenvectors.column(1).into_owned()
    };
    let principal = (view * major.x + side * major.y).normalize();
    let centre = centroid + view * half.x.min(half.y) - up * half.z * 0.5;
    // Each start's fit, scored by the median distance of all points (robust
    // to a pin's points); near-ties, as a box's two 180° turns are, go to
    // the orientation nearer `reference`.
    let mut best: Option<(f64, f64, Registration)> = None;
    for k in 0..4 {
        let yaw = UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(up),
            k as f64 * std::f64::consts::FRAC_PI_2,
        );
        // The box's y (long side) along the principal direction, z up.
        let y = yaw * principal;
        let x = y.cross(&up);
        let Some(rotation) =
            crate::belief::so3::nearest_rotation(&Matrix3::from_columns(&[x, y, up]))
        else {
            continue;
        };
        let start = Isometry3::from_parts(Translation3::from(centre), rotation);
        if let Ok(fit) = register(points, half, &start) {
            let score = median(&distances(
                points,
                &BoxSurface(*half),
                &fit.camera_from_part,
            ));
            let turn = fit.camera_from_part.rotation.angle_to(reference);
            let better = match &best {
                None => true,
                Some((s, t, _)) => score < s - 0.05e-3 || (score < s + 0.05e-3 && turn < *t),
            };
            if better {
                best = Some((score, turn, fit));
            }
        }
    }
    best.map(|(_, _, fit)| fit)
        .ok_or(RegistrationError::Degenerate)
}

/// Of a resting registration's candidates, the excess of squared residual
/// (in units of one point's noise variance) within which two are alike.
const MODE_CHI2: f64 = 16.0;
/// The least per-point noise assumed (m).
const MODE_NOISE_FLOOR_M: f64 = 20e-6;

/// Registrations of a mesh part resting on the table without a prior, its
/// ambiguities kept: from each of its stable poses (`poses`, from
/// [`crate::geometry::stable::stable_poses`]) at twelve yaws 30° apart
/// about the table's normal `up` (camera frame), centred where the points
/// are; every distinct fit whose sum of squared point distances (each
/// point counted at most 1 mm) exceeds the best's by at most 16 times one
/// point's noise variance (estimated from the best fit) is a mode. A symmetric part (a hexagonal prism seen from
/// above) gives one mode per way it looks the same; a part whose view
/// tells its pose gives one. Best first.
pub fn register_resting(
    points: &[Point3<f64>],
    mesh: &Mesh,
    poses: &[crate::geometry::stable::StablePose],
    up: &Vector3<f64>,
) -> Result<Vec<Registration>, RegistrationError> {
    if points.len() < 12 {
        return Err(RegistrationError::TooFewPoints(points.len()));
    }
    let up = up.normalize();
    let centroid: Vector3<f64> =
        points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / points.len() as f64;
    // The table frame in the camera's: z up, x along the view projected.
    let view = (Vector3::z() - up * up.z)
        .try_normalize(1e-9)
        .unwrap_or(Vector3::x());
    let Some(table) =
        crate::belief::so3::nearest_rotation(&Matrix3::from_columns(&[view, up.cross(&view), up]))
    else {
        return Err(RegistrationError::Degenerate);
    };
    let centre_of_mass = mesh.centroid();
    let mut fits: Vec<(f64, Registration)> = Vec::new();
    for pose in poses {
        for k in 0..12 {
            let yaw = UnitQuaternion::from_axis_angle(
                &Vector3::z_axis(),
                k as f64 * std::f64::consts::PI / 6.0,
            );
            let rotation = table * yaw * pose.rotation();
            // The centre of mass behind the visible points, half its height
            // down.
            let target = centroid + view * pose.margin * 0.5 - up * pose.centroid_height * 0.5;
            let start = Isometry3::from_parts(
                Translation3::from(target - rotation * centre_of_mass),
                rotation,
            );
            if let Ok(fit) = register_to(points, mesh, &start) {
                // Every point counts, each at most 1 mm: a point the pose
                // cannot explain (over a bore it puts where the part is
                // solid) is evidence against it, which a median would hide.
                let d = distances(points, mesh, &fit.camera_from_part);
                let score = d.iter().map(|x| x.min(1e-3).powi(2)).sum::<f64>();
                fits.push((score, fit));
            }
        }
    }
    fits.sort_by(|a, b| a.0.total_cmp(&b.0));
    let best = fits.first().ok_or(RegistrationError::Degenerate)?.0;
    // The points' noise, from the best fit's residual (at least 20 µm, for
    // a cloud without noise): a pose whose residual exceeds the best's by
    // more than 16 of it (4σ of one point) is told apart by the points.
    let noise = (best / (points.len() as f64 - 6.0)).max(MODE_NOISE_FLOOR_M.powi(2));
    let mut modes: Vec<Registration> = Vec::new();
    for (score, fit) in fits {
        if (score - best) / noise > MODE_CHI2 {
            break;
        }
        let known = modes.iter().any(|m| {
            let apart = m.camera_from_part.inverse() * fit.camera_from_part;
            apart.translation.vector.norm() < 1e-3 && apart.rotation.angle() < 1f64.to_radians()
        });
        if !known {
            modes.push(fit);
        }
    }
    Ok(modes)
}

/// The pose's uncertainty by Monte Carlo: `samples` re-derivations of the
/// cloud with drawn intrinsics and depth noise, each registered from
/// `estimate`; the result is centred on `estimate` with the spread of the
/// re-registrations as its covariance (camera frame).
///
/// ```
/// use nalgebra::{Isometry3, Point3, Vector3};
/// use rand::SeedableRng;
/// use sigmatask::estimate::camera::{register, uncertainty, CameraModel};
/// let half = Vector3::new(0.01, 0.025, 0.055);
/// let truth = Isometry3::new(Vector3::new(0.0, 0.0, 0.7), Vector3::new(0.3, 0.2, 0.1));
/// let mut points = Vec::new();
/// for i in 0..10 { for j in 0..10 {
///     let (a, b) = (i as f64 / 9.0 * 2.0 - 1.0, j as f64 / 9.0 * 2.0 - 1.0);
///     for q in [Vector3::new(-half.x, a * half.y, b * half.z), Vector3::new(a * half.x, -half.y, b * half.z), Vector3::new(a * half.x, b * half.y, -half.z)] {
///         points.push(truth * Point3::from(q));
///     }
/// }}
/// let camera = CameraModel { focal: [1000.0; 2], principal: [640.0, 512.0], focal_sigma: [2.0; 2], principal_sigma: [1.0; 2], depth_sigma: 3e-4 };
/// let fit = register(&points, &half, &truth).unwrap();
/// let belief = uncertainty(&points, &half, &fit.camera_from_part, &camera, 50, &mut rand::rngs::StdRng::seed_from_u64(1)).unwrap();
/// assert!(belief.cov_trans().trace().sqrt() > 1e-5); // a calibration error of 2 px moves the box
/// ```
pub fn uncertainty<R: Rng + ?Sized>(
    points: &[Point3<f64>],
    half: &Vector3<f64>,
    estimate: &Isometry3<f64>,
    camera: &CameraModel,
    samples: usize,
    rng: &mut R,
) -> Result<PoseGaussian, RegistrationError> {
    uncertainty_to(points, &BoxSurface(*half), estimate, camera, samples, rng)
}

/// [`uncertainty`] for any [`Surface`] (a box, a mesh).
pub fn uncertainty_to<R: Rng + ?Sized>(
    points: &[Point3<f64>],
    half: &dyn Surface,
    estimate: &Isometry3<f64>,
    camera: &CameraModel,
    samples: usize,
    rng: &mut R,
) -> Result<PoseGaussian, RegistrationError> {
    uncertainty_shared_to(points, half, estimate, camera, samples, rng).map(|(g, _)| g)
}

/// How a registration's error follows the camera's intrinsic calibration
/// error, which is one error of the camera, common to every cloud it takes:
/// the pose's left perturbation `[ξ_R; ξ_t] ≈ J z + e`, `z` the
/// calibration's error in its σ (focal x, focal y, principal x, principal
/// y; a standard normal), `e` the registration's own (the depth noise),
/// independent of any other's.
#[derive(Debug, Clone, PartialEq)]
pub struct IntrinsicsShare {
    /// `J` (rad and m per σ).
    pub jacobian: nalgebra::SMatrix<f64, 6, 4>,
    /// The estimate with the covariance of `e` alone.
    pub own: PoseGaussian,
}

/// [`uncertainty_to`] and the estimate's share of the camera's intrinsic
/// error: the least-squares regression of each Monte Carlo draw's
/// perturbation on the calibration error it was drawn with, and the
/// covariance of what is left ([`IntrinsicsShare`]). The draws are the
/// same, in the same order, as [`uncertainty_to`]'s.
pub fn uncertainty_shared_to<R: Rng + ?Sized>(
    points: &[Point3<f64>],
    half: &dyn Surface,
    estimate: &Isometry3<f64>,
    camera: &CameraModel,
    samples: usize,
    rng: &mut R,
) -> Result<(PoseGaussian, IntrinsicsShare), RegistrationError> {
    use nalgebra::{Matrix4, SMatrix, Vector4};
    let samples = samples.max(2);
    let (mut cov_rot, mut cov_trans) = (Matrix3::zeros(), Matrix3::zeros());
    let mut used = 0usize;
    let mut drawn: Vec<(Vector6<f64>, Vector4<f64>)> = Vec::with_capacity(samples);
    for _ in 0..samples {
        let mut normal = || rng.sample::<f64, _>(StandardNormal);
        let z = Vector4::new(normal(), normal(), normal(), normal());
        let focal = [
            camera.focal[0] + camera.focal_sigma[0] * z[0],
            camera.focal[1] + camera.focal_sigma[1] * z[1],
        ];
        let principal = [
            camera.principal[0] + camera.principal_sigma[0] * z[2],
            camera.principal[1] + camera.principal_sigma[1] * z[3],
        ];
        let cloud: Vec<Point3<f64>> = points
            .iter()
            .map(|p| {
                // The pixel the point came from, and its depth.
                let u = camera.focal[0] * p.x / p.z + camera.principal[0];
                let v = camera.focal[1] * p.y / p.z + camera.principal[1];
                let z = p.z + camera.depth_sigma * p.z * p.z * normal();
                Point3::new(
                    z * (u - principal[0]) / focal[0],
                    z * (v - principal[1]) / focal[1],
                    z,
                )
            })
            .collect();
        let Ok(fit) = register_to(&cloud, half, estimate) else {
            continue;
        };
        let (r, t) = left_perturbation(estimate, &fit.camera_from_part);
        cov_rot += r * r.transpose();
        cov_trans += t * t.transpose();
        drawn.push((Vector6::new(r.x, r.y, r.z, t.x, t.y, t.z), z));
        used += 1;
    }
    if used < 2 {
        return Err(RegistrationError::Degenerate);
    }
    let gaussian = PoseGaussian::new(*estimate, cov_rot / used as f64, cov_trans / used as f64)
        .map_err(|_| RegistrationError::Degenerate)?;
    // J = Σ ξ zᵀ (Σ z zᵀ)⁻¹ over the draws (no intercept: both are zero
    // mean by construction); with fewer draws than unknowns, or a
    // calibration stated exact, nothing is the camera's.
    let (xz, zz) = drawn.iter().fold(
        (SMatrix::<f64, 6, 4>::zeros(), Matrix4::zeros()),
        |(xz, zz), (xi, z)| (xz + xi * z.transpose(), zz + z * z.transpose()),
    );
    let jacobian = if used > 8 {
        zz.try_inverse().map_or_else(SMatrix::zeros, |inv| xz * inv)
    } else {
        SMatrix::zeros()
    };
    let (mut own_rot, mut own_trans) = (Matrix3::zeros(), Matrix3::zeros());
    for (xi, z) in &drawn {
        let e = xi - jacobian * z;
        let (r, t) = (e.fixed_rows::<3>(0), e.fixed_rows::<3>(3));
        own_rot += r * r.transpose();
        own_trans += t * t.transpose();
    }
    // What is left may be no covariance the Gaussian takes (a camera with
    // no depth noise): then the camera's share is not split off.
    let share = match PoseGaussian::new(*estimate, own_rot / used as f64, own_trans / used as f64) {
        Ok(own) => IntrinsicsShare { jacobian, own },
        Err(_) => IntrinsicsShare {
            jacobian: SMatrix::zeros(),
            own: gaussian.clone(),
        },
    };
    Ok((gaussian, share))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector4;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    /// Points on the three faces of a box the camera sees (10 × 10 a face).
    fn faces(truth: &Isometry3<f64>, half: &Vector3<f64>) -> Vec<Point3<f64>> {
        let mut points = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                let (a, b) = (
                    f64::from(i) / 9.0 * 2.0 - 1.0,
                    f64::from(j) / 9.0 * 2.0 - 1.0,
                );
                for q in [
                    Vector3::new(-half.x, a * half.y, b * half.z),
                    Vector3::new(a * half.x, -half.y, b * half.z),
                    Vector3::new(a * half.x, b * half.y, -half.z),
                ] {
                    points.push(truth * Point3::from(q));
                }
            }
        }
        points
    }

    /// Two boxes 0.2 m apart, their clouds taken with one error of the
    /// camera's calibration and each its own depth noise, registered: the
    /// spread of their relative position is the one their shares of the
    /// calibration error predict (NEES 3 for 3 within 0.5 over 300 trials,
    /// 4 standard errors; 3.00 here), and far less than the marginals,
    /// taken as independent, predict.
    #[test]
    fn two_clouds_of_one_camera_share_its_calibration_error() {
        let camera = CameraModel {
            focal: [1000.0; 2],
            principal: [640.0, 512.0],
            focal_sigma: [2.0; 2],
            principal_sigma: [1.5; 2],
            depth_sigma: 5e-4,
        };
        let half = Vector3::new(0.01, 0.025, 0.03);
        let surface = BoxSurface(half);
        let truths = [
            Isometry3::new(Vector3::new(0.1, 0.05, 0.7), Vector3::new(0.5, 0.3, 0.2)),
            Isometry3::new(Vector3::new(-0.1, 0.0, 0.75), Vector3::new(0.4, -0.3, 0.6)),
        ];
        let mut rng = StdRng::seed_from_u64(3);
        let shares: Vec<(PoseGaussian, IntrinsicsShare)> = truths
            .iter()
            .map(|t| {
                uncertainty_shared_to(&faces(t, &half), &surface, t, &camera, 300, &mut rng)
                    .expect("registers")
            })
            .collect();
        let trans = |g: &PoseGaussian| *g.cov_trans();
        let jt = |s: &IntrinsicsShare| s.jacobian.fixed_rows::<3>(3).into_owned();
        let dj = jt(&shares[0].1) - jt(&shares[1].1);
        let joint = dj * dj.transpose() + trans(&shares[0].1.own) + trans(&shares[1].1.own);
        let apart = trans(&shares[0].0) + trans(&shares[1].0);
        let (joint_inv, apart_inv) = (
            joint.try_inverse().expect("full rank"),
            apart.try_inverse().expect("full rank"),
        );
        let mut normal = || rng.sample::<f64, _>(StandardNormal);
        let (mut nees_joint, mut nees_apart) = (0.0, 0.0);
        let trials = 300;
        for _ in 0..trials {
            // The calibration error of this camera, and the clouds it
            // reports with its nominal calibration.
            let z = Vector4::new(normal(), normal(), normal(), normal());
            let (f, c) = (
                [
                    camera.focal[0] + camera.focal_sigma[0] * z[0],
                    camera.focal[1] + camera.focal_sigma[1] * z[1],
                ],
                [
                    camera.principal[0] + camera.principal_sigma[0] * z[2],
                    camera.principal[1] + camera.principal_sigma[1] * z[3],
                ],
            );
            let mut offsets = Vec::new();
            for truth in &truths {
                let cloud: Vec<Point3<f64>> = faces(truth, &half)
                    .iter()
                    .map(|p| {
                        let (u, v) = (f[0] * p.x / p.z + c[0], f[1] * p.y / p.z + c[1]);
                        let depth = p.z + camera.depth_sigma * p.z * p.z * normal();
                        Point3::new(
                            depth * (u - camera.principal[0]) / camera.focal[0],
                            depth * (v - camera.principal[1]) / camera.focal[1],
                            depth,
                        )
                    })
                    .collect();
                let fit = register_to(&cloud, &surface, truth).expect("registers");
                offsets.push(left_perturbation(truth, &fit.camera_from_part).1);
            }
            let d = offsets[0] - offsets[1];
            nees_joint += (d.transpose() * joint_inv * d)[0];
            nees_apart += (d.transpose() * apart_inv * d)[0];
        }
        let (nees_joint, nees_apart) = (nees_joint / trials as f64, nees_apart / trials as f64);
        assert!((nees_joint - 3.0).abs() < 0.5, "joint NEES {nees_joint}");
        // (0.88 here: the independent marginals hold the calibration twice.)
        assert!(nees_apart < 1.5, "independent NEES {nees_apart}");
    }
}
