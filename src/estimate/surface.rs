//! A part resting on a known plane: the plane fixes the part's height and
//! its two tilts, and nothing else. The paper: "since we assume the table
//! plane to be known, we then project Obj2 uncertainty region onto this
//! surface".
//!
//! The measurement is the contact of a face of the part with the plane:
//! the distance of the part's centre from the plane is the face's
//! half-extent, and the face's outward normal is the plane's inward one.
//! In the perturbations of [`PoseGaussian`] (left, world axes) the first is
//! linear in the translation, `h₁ = n·(t − p) − h`, and the second is
//! `h₂ = (u·d, v·d)` for the face normal `d = R a` and a basis `u, v` of the
//! plane, with `∂h₂/∂ξ_R = [(d × u)ᵀ; (d × v)ᵀ]`. The plane's own
//! uncertainty is the measurement noise: σ of its height at the part and σ
//! of each tilt. The update is an iterated extended Kalman filter (the
//! rotation relinearised about each new estimate), and the same update
//! conditions a single draw of the prior with a draw of the plane's noise
//! (the ensemble form), so draws made jointly with other parts stay joint.
//!
//! Whether the part rests on the plane at all is a test, not an
//! assumption: the innovation's NIS (3 degrees of freedom) must be below
//! [`GATE_NIS`]; a part standing on another part, or leaning, fails it and
//! is left as it was.

use crate::belief::PoseGaussian;
use nalgebra::{Isometry3, Matrix2, Matrix3, RowVector3, UnitQuaternion, Vector2, Vector3};
use rand::Rng;
use rand::RngExt;
use rand_distr::StandardNormal;

/// χ² with 3 degrees of freedom at 99.9 %: beyond it the part is taken as
/// not resting on the plane.
pub const GATE_NIS: f64 = 16.27;

/// Relinearisations of the rotation.
const ITERATIONS: usize = 4;

/// A plane known up to its height and tilt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// A point of it, under the part (m).
    pub point: Vector3<f64>,
    /// Its normal, out of the surface (unit).
    pub normal: Vector3<f64>,
    /// σ of its height at `point` along the normal (m).
    pub sigma_height: f64,
    /// σ of each of its two tilts (rad).
    pub sigma_tilt: f64,
}

/// One draw of a surveyed table's error, common to every part standing on
/// it: its height along the normal at the point it was surveyed at (its
/// centre) and its two tilts, in the plane's basis (`h₂`'s components: a
/// part resting on the table has `h₂` equal to `tilt`). At a part a
/// distance `r` from the centre the tilt lifts the top by `tilt·r`, so two
/// parts drawn with the same draw share the height and tilts they take from
/// the table, and a part's height varies with σ² = σ_h² + σ_t² r² (the
/// σ a part's own [`Plane`] states).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableDraw {
    /// Where the table's height was surveyed (m).
    pub centre: Vector3<f64>,
    /// The height's error there, along the normal (m).
    pub height: f64,
    /// The tilts' errors (rad).
    pub tilt: Vector2<f64>,
}

impl TableDraw {
    /// A draw of a table known to `sigma_height` at `centre` and to
    /// `sigma_tilt` in each tilt.
    pub fn sample<R: Rng + RngExt + ?Sized>(
        centre: Vector3<f64>,
        sigma_height: f64,
        sigma_tilt: f64,
        rng: &mut R,
    ) -> TableDraw {
        TableDraw {
            centre,
            height: rng.sample::<f64, _>(StandardNormal) * sigma_height,
            tilt: Vector2::new(
                rng.sample::<f64, _>(StandardNormal),
                rng.sample::<f64, _>(StandardNormal),
            ) * sigma_tilt,
        }
    }

    /// The plane's noise `(z₁, z₂)` this draw gives a part resting on
    /// `plane` (a plane of the same table through the part's foot): the
    /// height at the plane's point, through the tilts' lever from the
    /// centre, and the tilts.
    pub fn noise_at(&self, plane: &Plane) -> (f64, Vector2<f64>) {
        let (u, v) = basis(&plane.normal);
        let lift = (u * self.tilt.x + v * self.tilt.y).dot(&(plane.point - self.centre));
        (self.height + lift, self.tilt)
    }
}

/// Which face of the part rests on the plane: a part-frame axis (unit,
/// outward) and the half-extent along it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Face {
    /// The face's outward normal in the part's frame.
    pub axis: Vector3<f64>,
    /// The part's half-extent along it (m).
    pub half: f64,
    /// Its name (`-z`, `+x`, …).
    pub name: &'static str,
}

impl Face {
    /// The face of a box (half-extents `half`) that faces down the plane's
    /// normal most at `pose`, with the cosine of its angle to it.
    pub fn lowest(
        pose: &Isometry3<f64>,
        half: &Vector3<f64>,
        normal: &Vector3<f64>,
    ) -> (Face, f64) {
        const NAMES: [[&str; 2]; 3] = [["+x", "-x"], ["+y", "-y"], ["+z", "-z"]];
        let mut best = (
            Face {
                axis: -Vector3::z(),
                half: half.z,
                name: "-z",
            },
            f64::NEG_INFINITY,
        );
        for k in 0..3 {
            for (s, sign) in [1.0, -1.0].into_iter().enumerate() {
                let mut axis = Vector3::zeros();
                axis[k] = sign;
                let alignment = -(pose.rotation * axis).dot(normal);
                if alignment > best.1 {
                    best = (
                        Face {
                            axis,
                            half: half[k],
                            name: NAMES[k][s],
                        },
                        alignment,
                    );
                }
            }
        }
        best
    }

    /// The face of a part's solid that faces down the plane's normal most
    /// at `pose`: a box's face ([`Face::lowest`]), or the one of a mesh's
    /// stable resting faces (its convex hull's) turned most down, its
    /// `half` the mesh's support along that face's normal. A mesh face along
    /// one of the frame's axes takes that axis's name; another is `hull`.
    pub fn lowest_of(
        pose: &Isometry3<f64>,
        shape: &crate::geometry::PartShape,
        normal: &Vector3<f64>,
    ) -> (Face, f64) {
        use crate::geometry::PartShape;
        let mesh = match shape {
            PartShape::Box(size) => return Face::lowest(pose, &(size / 2.0), normal),
            PartShape::Mesh(mesh) => mesh,
        };
        const NAMES: [(&str, [f64; 3]); 6] = [
            ("+x", [1.0, 0.0, 0.0]),
            ("-x", [-1.0, 0.0, 0.0]),
            ("+y", [0.0, 1.0, 0.0]),
            ("-y", [0.0, -1.0, 0.0]),
            ("+z", [0.0, 0.0, 1.0]),
            ("-z", [0.0, 0.0, -1.0]),
        ];
        crate::geometry::stable::stable_poses(mesh)
            .into_iter()
            .map(|rest| {
                let axis = rest.down.into_inner();
                let half = shape.support(&axis).dot(&axis);
                let name = NAMES
                    .iter()
                    .find(|(_, a)| Vector3::from(*a).dot(&axis) > 1.0 - 1e-9)
                    .map_or("hull", |(n, _)| n);
                let alignment = -(pose.rotation * axis).dot(normal);
                (Face { axis, half, name }, alignment)
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or_else(|| Face::lowest(pose, &(shape.extent() / 2.0), normal))
    }
}

/// A belief conditioned on resting on a plane, and how the conditioning
/// went.
#[derive(Debug, Clone, PartialEq)]
pub struct Rest {
    /// The plane.
    pub plane: Plane,
    /// The face on it.
    pub face: Face,
    /// The prior's covariances, which every draw's gain is computed from.
    prior_rot: Matrix3<f64>,
    prior_trans: Matrix3<f64>,
    /// The innovation's NIS at the prior's mean (3 degrees of freedom).
    pub nis: f64,
    /// When the part settles onto the plane ([`Rest::set_down`]), the
    /// rotation's covariance it had (not the one the gains are computed
    /// from): the tilt it loses turns it about its face, which moves its
    /// centre.
    settles: Option<Matrix3<f64>>,
}

/// A basis of the plane.
fn basis(normal: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let seed = if normal.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = normal.cross(&seed).normalize();
    (u, normal.cross(&u))
}

impl Rest {
    /// The conditioning of `prior` on `face` resting on `plane`; the NIS
    /// says whether the part rests there ([`Rest::rests`]).
    pub fn new(prior: &PoseGaussian, face: Face, plane: Plane) -> Rest {
        let mut rest = Rest {
            plane,
            face,
            prior_rot: *prior.cov_rot(),
            prior_trans: *prior.cov_trans(),
            nis: 0.0,
            settles: None,
        };
        let (h1, h2) = rest.residuals(prior.mean());
        let (_, s1) = rest.translation_gain_terms(&rest.prior_trans);
        let (hr, _) = rest.rotation_jacobian(prior.mean());
        let s2 =
            hr * rest.prior_rot * hr.transpose() + Matrix2::identity() * plane.sigma_tilt.powi(2);
        let nis2 = s2
            .try_inverse()
            .map_or(f64::INFINITY, |inv| (h2.transpose() * inv * h2)[(0, 0)]);
        rest.nis = if s1 > 0.0 {
            h1 * h1 / s1 + nis2
        } else {
            f64::INFINITY
        };
        rest
    }

    /// A part set down on `plane` (let go on it): its height and its two
    /// tilts become the plane's, whatever the prior said of them, and the
    /// rest of the pose follows them as far as the prior correlates it.
    /// Let go, a tilted part settles by turning about the edge it stands
    /// on, not about its centre: the centre moves across the plane by the
    /// tilt lost times its height above the face (a 1 mrad tilt moves the
    /// centre of a box 55 mm above its face by 55 µm). Any point of the
    /// face gives that move to first order (their differences lie in the
    /// face, across which the turn moves a point only along the normal,
    /// which the height then sets), so the turn is about the foot of the
    /// centre on the face.
    /// [`Rest::new`] fuses the plane with the prior, right for a part the
    /// camera saw standing there; a part that was held and is now put down
    /// brings no independent knowledge of the plane's error (it would count
    /// the same table twice). The prior's variance along the measured
    /// directions is taken as unknown (0.1 m, 0.1 rad: the gains differ
    /// from one by 10⁻⁶ for a plane known to 0.1 mm).
    pub fn set_down(prior: &PoseGaussian, face: Face, plane: Plane) -> Rest {
        const UNKNOWN_HEIGHT: f64 = 0.1;
        const UNKNOWN_TILT: f64 = 0.1;
        let n = plane.normal;
        let (u, v) = basis(&n);
        let trans = prior.cov_trans() + n * n.transpose() * UNKNOWN_HEIGHT.powi(2);
        let rot = prior.cov_rot() + (u * u.transpose() + v * v.transpose()) * UNKNOWN_TILT.powi(2);
        let unknown =
            PoseGaussian::new(*prior.mean(), rot, trans).unwrap_or_else(|_| prior.clone());
        Rest {
            settles: Some(*prior.cov_rot()),
            ..Rest::new(&unknown, face, plane)
        }
    }

    /// Whether the part rests on the plane (the NIS within the gate).
    pub fn rests(&self) -> bool {
        self.nis.is_finite() && self.nis <= GATE_NIS
    }

    /// `h₁` (m) and `h₂` at a pose.
    fn residuals(&self, pose: &Isometry3<f64>) -> (f64, Vector2<f64>) {
        let n = self.plane.normal;
        let h1 = n.dot(&(pose.translation.vector - self.plane.point)) - self.face.half;
        let d = pose.rotation * self.face.axis;
        let (u, v) = basis(&n);
        (h1, Vector2::new(u.dot(&d), v.dot(&d)))
    }

    /// `∂h₁/∂ξ_t` and its innovation variance.
    fn translation_gain_terms(&self, trans: &Matrix3<f64>) -> (RowVector3<f64>, f64) {
        let ht = self.plane.normal.transpose();
        let s = (ht * trans * ht.transpose())[(0, 0)] + self.plane.sigma_height.powi(2);
        (ht, s)
    }

    /// `∂h₂/∂ξ_R` at a pose.
    fn rotation_jacobian(&self, pose: &Isometry3<f64>) -> (nalgebra::Matrix2x3<f64>, Vector3<f64>) {
        let d = pose.rotation * self.face.axis;
        let (u, v) = basis(&self.plane.normal);
        let mut h = nalgebra::Matrix2x3::zeros();
        h.set_row(0, &d.cross(&u).transpose());
        h.set_row(1, &d.cross(&v).transpose());
        (h, d)
    }

    /// The pose conditioned on the measurement `(z₁, z₂)` (the plane's noise
    /// draw, zero for the mean) from `start`, with the gains of the prior's
    /// covariances: the translation in one step (it is linear), the
    /// rotation relinearised [`ITERATIONS`] times. Returns the pose and the
    /// last gains.
    fn condition(
        &self,
        start: &Isometry3<f64>,
        z1: f64,
        z2: Vector2<f64>,
    ) -> (
        Isometry3<f64>,
        Vector3<f64>,
        nalgebra::Matrix3x2<f64>,
        nalgebra::Matrix2x3<f64>,
    ) {
        let r0 = start.rotation;
        let mut xi = Vector3::zeros();
        let mut kr = nalgebra::Matrix3x2::zeros();
        let mut hr_last = nalgebra::Matrix2x3::zeros();
        for _ in 0..ITERATIONS {
            let pose =
                Isometry3::from_parts(start.translation, UnitQuaternion::from_scaled_axis(xi) * r0);
            let (hr, _) = self.rotation_jacobian(&pose);
            let (_, h2) = self.residuals(&pose);
            let s2 = hr * self.prior_rot * hr.transpose()
                + Matrix2::identity() * self.plane.sigma_tilt.powi(2);
            let Some(inv) = s2.try_inverse() else {
                break;
            };
            kr = self.prior_rot * hr.transpose() * inv;
            hr_last = hr;
            xi = kr * (z2 - h2 + hr * xi);
        }
        let turn = UnitQuaternion::from_scaled_axis(xi);
        let turned = match self.settles {
            // About the foot of the centre on the face.
            Some(_) => {
                let foot = start * nalgebra::Point3::from(self.face.axis * self.face.half);
                foot.coords + turn * (start.translation.vector - foot.coords)
            }
            None => start.translation.vector,
        };
        let settled = self.settled_trans(start, &kr, &hr_last);
        let (ht, s1) = self.translation_gain_terms(&settled);
        let kt = settled * ht.transpose() / s1;
        let (h1, _) = self.residuals(&Isometry3::from_parts(turned.into(), start.rotation));
        (
            Isometry3::from_parts((turned + kt * (z1 - h1)).into(), turn * r0),
            kt,
            kr,
            hr_last,
        )
    }

    /// The translation's covariance once the part has settled: the prior's,
    /// plus what the turn about the face adds, `[r]ₓ K H P_R Hᵀ Kᵀ [r]ₓᵀ`
    /// with `r` from the face to the centre (the tilt removed, times the
    /// lever); the prior's when it does not settle.
    fn settled_trans(
        &self,
        pose: &Isometry3<f64>,
        kr: &nalgebra::Matrix3x2<f64>,
        hr: &nalgebra::Matrix2x3<f64>,
    ) -> Matrix3<f64> {
        let Some(tilts) = self.settles else {
            return self.prior_trans;
        };
        let lever = pose.rotation * -(self.face.axis * self.face.half);
        let removed = kr * hr * tilts * hr.transpose() * kr.transpose();
        let cross = lever.cross_matrix();
        self.prior_trans + cross * removed * cross.transpose()
    }

    /// The Gaussian posterior: the mean conditioned on a noiseless
    /// measurement, the covariances `(I − K H) P`.
    pub fn posterior(&self, prior: &PoseGaussian) -> PoseGaussian {
        let (mean, kt, kr, hr) = self.condition(prior.mean(), 0.0, Vector2::zeros());
        let ht = self.plane.normal.transpose();
        let sym = |m: Matrix3<f64>| (m + m.transpose()) / 2.0;
        let settled = self.settled_trans(prior.mean(), &kr, &hr);
        let cov_trans = sym((Matrix3::identity() - kt * ht) * settled);
        let cov_rot = sym((Matrix3::identity() - kr * hr) * self.prior_rot);
        PoseGaussian::new(mean, cov_rot, cov_trans).unwrap_or_else(|_| prior.clone())
    }

    /// One draw of the prior conditioned with one draw of the plane's
    /// noise: a draw of the posterior (exactly so for a linear measurement),
    /// which keeps whatever the prior draw shares with other draws.
    pub fn condition_draw<R: Rng + RngExt + ?Sized>(
        &self,
        draw: &Isometry3<f64>,
        rng: &mut R,
    ) -> Isometry3<f64> {
        let z1 = rng.sample::<f64, _>(StandardNormal) * self.plane.sigma_height;
        let z2 = Vector2::new(
            rng.sample::<f64, _>(StandardNormal),
            rng.sample::<f64, _>(StandardNormal),
        ) * self.plane.sigma_tilt;
        self.condition(draw, z1, z2).0
    }

    /// [`Rest::condition_draw`] with the plane's noise from a draw of the
    /// table's error shared with other parts ([`TableDraw`]), so that parts
    /// conditioned on one draw keep the table's error in common.
    pub fn condition_on_table(&self, draw: &Isometry3<f64>, table: &TableDraw) -> Isometry3<f64> {
        let (z1, z2) = table.noise_at(&self.plane);
        self.condition(draw, z1, z2).0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::moments::mean_cov;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    fn table() -> Plane {
        Plane {
            point: Vector3::new(0.5, 0.0, 0.0),
            normal: Vector3::z(),
            sigma_height: 1e-4,
            sigma_tilt: 5e-4,
        }
    }

    /// A 20 × 50 × 110 mm box seen 2 mm too high and tilted 3° by a rough
    /// camera.
    fn rough() -> PoseGaussian {
        PoseGaussian::new(
            Isometry3::new(
                Vector3::new(0.5, 0.0, 0.057),
                Vector3::new(0.05, -0.02, 0.3),
            ),
            Matrix3::from_diagonal(&Vector3::new(0.0076, 0.0076, 0.0076)),
            Matrix3::from_diagonal(&Vector3::new(25e-6, 25e-6, 25e-6)),
        )
        .expect("valid")
    }

    /// Two boxes 0.3 m apart seen roughly, each conditioned on the table
    /// with a draw of its error ([`TableDraw`]): a draw is where the table
    /// moved rigidly by that error (lifted at its centre, turned about it,
    /// as the simulated cell moves its table) puts each box, to 0.1 µm and
    /// 0.1 µrad, the tilt's lever lifting the far box. Drawn with the same
    /// draws the two share the table's error: their relative height varies
    /// only by the tilts' lever across them, σ_t·0.3 m = 90 µm, against
    /// √2 σ of either's height (and 0 µm for their relative tilts).
    #[test]
    fn parts_drawn_on_one_table_draw_stand_where_the_moved_table_puts_them() {
        let half = Vector3::new(0.01, 0.025, 0.055);
        let centre = Vector3::new(0.5, 0.0, 0.0);
        let (sigma_height, sigma_tilt): (f64, f64) = (1e-4, 3e-4);
        // A prior vague in height and tilts (σ 0.1 m, 0.7 rad): the
        // posterior is the plane's.
        let at = |x: f64, y: f64| {
            let prior = PoseGaussian::new(
                Isometry3::new(Vector3::new(x, y, 0.057), Vector3::new(0.04, -0.03, 0.2)),
                Matrix3::identity() * 0.5,
                Matrix3::identity() * 0.01,
            )
            .expect("valid");
            let lever2 = (x - centre.x).powi(2) + (y - centre.y).powi(2);
            let plane = Plane {
                point: Vector3::new(x, y, 0.0),
                normal: Vector3::z(),
                sigma_height: (sigma_height.powi(2) + sigma_tilt.powi(2) * lever2).sqrt(),
                sigma_tilt,
            };
            let (face, _) = Face::lowest(prior.mean(), &half, &plane.normal);
            let rest = Rest::new(&prior, face, plane);
            (prior, rest)
        };
        let (near, near_rest) = at(0.5, 0.05);
        let (far, far_rest) = at(0.65, -0.25);
        let mut rng = StdRng::seed_from_u64(11);
        let (mut dz, mut dtilt) = (Vec::new(), Vec::new());
        for _ in 0..4000 {
            let table = TableDraw::sample(centre, sigma_height, sigma_tilt, &mut rng);
            // The table's rigid motion this draw states: its top's normal
            // n' with (u·(−n'), v·(−n')) = tilt, through the centre lifted.
            let (u, v) = basis(&Vector3::z());
            let normal = (Vector3::z() - u * table.tilt.x - v * table.tilt.y).normalize();
            let top = centre + Vector3::z() * table.height;
            for (prior, rest) in [(&near, &near_rest), (&far, &far_rest)] {
                let drawn = rest.condition_on_table(prior.mean(), &table);
                let foot = drawn * nalgebra::Point3::from(-Vector3::z() * half.z);
                let gap = normal.dot(&(foot.coords - top));
                // The prior keeps a share σ²_plane/σ²_prior of its own
                // height and tilt (1.2 ppm, 0.2 ppm): a few nm and nrad.
                assert!(gap.abs() < 1e-7, "the face {gap} m off the moved table");
                let down = drawn.rotation * -Vector3::z();
                assert!(
                    (down + normal).norm() < 1e-7,
                    "the face tilted off the table"
                );
            }
            let a = near_rest.condition_on_table(near.mean(), &table);
            let b = far_rest.condition_on_table(far.mean(), &table);
            dz.push(b.translation.z - a.translation.z);
            let (ta, tb) = (a.rotation * Vector3::z(), b.rotation * Vector3::z());
            dtilt.push((tb - ta).norm());
        }
        let n = dz.len() as f64;
        let mean = dz.iter().sum::<f64>() / n;
        let sd = (dz.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let lever = (0.15f64.powi(2) + 0.3f64.powi(2)).sqrt();
        // 4000 draws: σ to 1.1 %.
        assert!(
            (sd / (sigma_tilt * lever) - 1.0).abs() < 0.04,
            "σ of the relative height {sd}"
        );
        assert!(dtilt.iter().all(|t| *t < 1e-6), "relative tilt");
    }

    #[test]
    fn the_standing_face_is_found_and_the_height_and_tilts_come_from_the_plane() {
        let half = Vector3::new(0.01, 0.025, 0.055);
        let prior = rough();
        let (face, alignment) = Face::lowest(prior.mean(), &half, &Vector3::z());
        assert_eq!(face.name, "-z");
        assert!(alignment > 0.99);
        let rest = Rest::new(&prior, face, table());
        assert!(rest.rests(), "NIS {}", rest.nis);
        let post = rest.posterior(&prior);
        // The centre at the half height, the face level, to the plane's σ.
        assert!((post.mean().translation.z - 0.055).abs() < 1e-6);
        let down = post.mean().rotation * Vector3::new(0.0, 0.0, -1.0);
        // (The prior keeps a share σ²_plane/σ²_prior of its tilt: 2 µrad.)
        assert!((down + Vector3::z()).norm() < 1e-5, "{down}");
        // σ(z) is the plane's (prior 5 mm), the tilts the plane's (prior 5°);
        // x, y and the turn about z are untouched.
        assert!((post.cov_trans()[(2, 2)].sqrt() / 1e-4 - 1.0).abs() < 0.01);
        assert!((post.cov_rot()[(0, 0)].sqrt() / 5e-4 - 1.0).abs() < 0.02);
        assert!((post.cov_rot()[(1, 1)].sqrt() / 5e-4 - 1.0).abs() < 0.02);
        assert!((post.cov_rot()[(2, 2)] / 0.0076 - 1.0).abs() < 0.02);
        assert_eq!(post.cov_trans()[(0, 0)], 25e-6);
        // The yaw stays the camera's.
        let yaw = |p: &Isometry3<f64>| {
            let x = p.rotation * Vector3::x();
            x.y.atan2(x.x)
        };
        assert!((yaw(post.mean()) - yaw(prior.mean())).abs() < 2e-3);
    }

    #[test]
    fn a_part_on_another_part_does_not_rest_on_the_table() {
        let mut prior = rough();
        let lifted = Isometry3::translation(0.0, 0.0, 0.11) * prior.mean();
        prior =
            PoseGaussian::new(lifted, *prior.cov_rot(), Matrix3::identity() * 1e-6).expect("valid");
        let (face, _) = Face::lowest(
            prior.mean(),
            &Vector3::new(0.01, 0.025, 0.055),
            &Vector3::z(),
        );
        let rest = Rest::new(&prior, face, table());
        assert!(!rest.rests(), "NIS {}", rest.nis);
    }

    /// Monte Carlo: draws of a joint prior conditioned one by one have the
    /// Gaussian posterior's moments (tolerance: 5 % on σ with 4000 draws,
    /// three times the sampling error).
    #[test]
    fn a_part_set_down_takes_the_planes_height_and_tilts_not_a_fusion() {
        // A held part known to 0.1 mm in height and 0.05° in tilt set down
        // on a table known as well: its height's σ is the table's (0.1 mm),
        // not the fusion's 0.07 mm; its in-plane position is untouched.
        let mut rng = StdRng::seed_from_u64(11);
        let prior = PoseGaussian::new(
            Isometry3::new(Vector3::new(0.5, 0.0, 0.0552), Vector3::new(0.0, 0.0, 0.3)),
            Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 1e-4)),
            Matrix3::from_diagonal(&Vector3::new(1e-6, 4e-6, 1e-8)),
        )
        .expect("valid");
        let plane = Plane {
            point: Vector3::new(0.5, 0.0, 0.0),
            normal: Vector3::z(),
            sigma_height: 1e-4,
            sigma_tilt: 3e-4,
        };
        let half = Vector3::new(0.01, 0.025, 0.055);
        let (face, _) = Face::lowest(prior.mean(), &half, &plane.normal);
        let rest = Rest::set_down(&prior, face, plane);
        let n = 20_000;
        let draws: Vec<Isometry3<f64>> = prior
            .sample(n, &mut rng)
            .poses()
            .iter()
            .map(|p| rest.condition_draw(p, &mut rng))
            .collect();
        let stats = |f: &dyn Fn(&Isometry3<f64>) -> f64| {
            let v: Vec<f64> = draws.iter().map(f).collect();
            let m = v.iter().sum::<f64>() / n as f64;
            let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
            (m, s)
        };
        let (z, sz) = stats(&|p| p.translation.z);
        assert!((z - 0.055).abs() < 5e-6, "the height is the plane's: {z}");
        // 20 000 draws: σ within 2 %.
        assert!((sz / 1e-4 - 1.0).abs() < 0.02, "σ(z) {sz}");
        let (_, sy) = stats(&|p| p.translation.y);
        assert!((sy / 2e-3 - 1.0).abs() < 0.02, "σ(y) {sy}");
        let (_, tilt) = stats(&|p| (p.rotation * Vector3::z()).x);
        assert!((tilt / 3e-4 - 1.0).abs() < 0.03, "σ(tilt) {tilt}");
    }

    /// A held part let go on an exact plane: each conditioned draw is where
    /// the physics puts it (turned flat about the corner it stands on, then
    /// down on the plane) to 0.5 µm (what is left is second order, the
    /// tilt squared times the face's size: 0.1 µm at 3 mrad), and the Gaussian posterior's σ across
    /// the plane is the settled draws' to 3 % (4000 draws: 1.1 % sampling
    /// error), 1 mrad of tilt over 55 mm of height widening 20 µm to 59 µm.
    #[test]
    fn a_part_let_go_settles_about_the_edge_it_stands_on() {
        let half = Vector3::new(0.01, 0.025, 0.055);
        let prior = PoseGaussian::new(
            Isometry3::new(Vector3::new(0.5, 0.0, 0.0552), Vector3::new(0.0, 0.0, 0.3)),
            Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 1e-4)),
            Matrix3::from_diagonal(&Vector3::new(4e-10, 4e-10, 1e-8)),
        )
        .expect("valid");
        let plane = Plane {
            point: Vector3::new(0.5, 0.0, 0.0),
            normal: Vector3::z(),
            sigma_height: 1e-9,
            sigma_tilt: 1e-9,
        };
        let (face, _) = Face::lowest(prior.mean(), &half, &plane.normal);
        let rest = Rest::set_down(&prior, face, plane);
        let settle = |p: &Isometry3<f64>| {
            let corners = [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)]
                .map(|(a, b)| p * nalgebra::Point3::new(a * half.x, b * half.y, -half.z));
            let pivot = corners
                .iter()
                .min_by(|a, b| a.z.total_cmp(&b.z))
                .expect("four corners");
            let down = p.rotation * -Vector3::z();
            let flat = UnitQuaternion::rotation_between(&down, &-Vector3::z()).expect("small tilt");
            let centre = pivot.coords + flat * (p.translation.vector - pivot.coords);
            Isometry3::from_parts(
                Vector3::new(centre.x, centre.y, half.z).into(),
                flat * p.rotation,
            )
        };
        let mut rng = StdRng::seed_from_u64(5);
        let draws = prior.sample(4000, &mut rng);
        let mut settled = Vec::new();
        for d in draws.poses() {
            let physical = settle(d);
            let conditioned = rest.condition_draw(d, &mut rng);
            let gap = (physical.translation.vector - conditioned.translation.vector).norm();
            assert!(gap < 5e-7, "{gap} m from where it settles");
            let turn = (physical.rotation.inverse() * conditioned.rotation).angle();
            assert!(turn < 1e-7, "{turn} rad from how it settles");
            settled.push(Vector2::new(physical.translation.x, physical.translation.y));
        }
        let (_, cov) = mean_cov(&settled);
        let post = rest.posterior(&prior);
        for axis in 0..2 {
            let ratio = (post.cov_trans()[(axis, axis)] / cov[(axis, axis)]).sqrt();
            assert!((ratio - 1.0).abs() < 0.03, "axis {axis}: σ ratio {ratio}");
        }
        assert!(
            post.cov_trans()[(0, 0)].sqrt() > 55e-6,
            "{}",
            post.cov_trans()
        );
    }

    #[test]
    fn conditioned_draws_have_the_posterior_moments() {
        let prior = PoseGaussian::new(
            Isometry3::new(
                Vector3::new(0.5, 0.0, 0.0565),
                Vector3::new(0.004, -0.003, 0.3),
            ),
            Matrix3::new(2e-5, 5e-6, 0.0, 5e-6, 3e-5, 0.0, 0.0, 0.0, 1e-5),
            Matrix3::new(2e-6, 0.0, 1e-6, 0.0, 2e-6, 0.0, 1e-6, 0.0, 3e-6),
        )
        .expect("valid");
        let half = Vector3::new(0.01, 0.025, 0.055);
        let (face, _) = Face::lowest(prior.mean(), &half, &Vector3::z());
        let rest = Rest::new(&prior, face, table());
        let post = rest.posterior(&prior);
        let mut rng = StdRng::seed_from_u64(3);
        let draws = prior.sample(4000, &mut rng);
        let conditioned: Vec<Isometry3<f64>> = draws
            .poses()
            .iter()
            .map(|d| rest.condition_draw(d, &mut rng))
            .collect();
        let z: Vec<Vector2<f64>> = conditioned
            .iter()
            .map(|p| Vector2::new(p.translation.x, p.translation.z))
            .collect();
        let (mean, cov) = mean_cov(&z);
        assert!((mean.y - post.mean().translation.z).abs() < 1e-5);
        let ratio = |a: f64, b: f64| (a.sqrt() / b.sqrt() - 1.0).abs();
        assert!(ratio(cov[(1, 1)], post.cov_trans()[(2, 2)]) < 0.05, "{cov}");
        assert!(ratio(cov[(0, 0)], post.cov_trans()[(0, 0)]) < 0.05, "{cov}");
        let tilts: Vec<Vector2<f64>> = conditioned
            .iter()
            .map(|p| {
                let d = p.rotation * -Vector3::z();
                Vector2::new(d.x, d.y)
            })
            .collect();
        let (_, tilt_cov) = mean_cov(&tilts);
        assert!(ratio(tilt_cov[(0, 0)], 25e-8) < 0.05, "{tilt_cov}");
        assert!(ratio(tilt_cov[(1, 1)], 25e-8) < 0.05, "{tilt_cov}");
    }
}
