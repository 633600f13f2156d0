//! The proximity model: a touch reading's distance from the part's faces
//! (edge-aware), misses as evidence, the outlier floor. A box answers in
//! closed form; a mesh through its BVH and its planar faces.

use crate::geometry::faces::{Landing, PlanarFace, PlanarFaces};
use crate::geometry::mesh::Mesh;
use nalgebra::{Isometry3, Point3, Unit, Vector3};
use serde::Serialize;
use std::sync::Arc;

/// The faces of a box, by index: `+x, −x, +y, −y, +z, −z`.
pub const FACE_NAMES: [&str; 6] = ["+x", "-x", "+y", "-y", "+z", "-z"];

/// The axis and sign of face `f`.
pub(super) fn face_axis(f: usize) -> (usize, f64) {
    (f / 2, if f % 2 == 0 { 1.0 } else { -1.0 })
}

/// The outward normal of face `f` of a box in the part frame.
///
/// ```
/// use nalgebra::Vector3;
/// use sigmatask::estimate::touch::face_normal;
/// assert_eq!(face_normal(3), -Vector3::y());
/// ```
pub fn face_normal(f: usize) -> Vector3<f64> {
    let (axis, sign) = face_axis(f);
    let mut u = Vector3::zeros();
    u[axis] = sign;
    u
}

/// The solid a probe touches, in the part's frame.
#[derive(Debug, Clone, PartialEq)]
pub enum TouchShape {
    /// A box centred on the frame, with these half side lengths (m).
    Box(Vector3<f64>),
    /// A closed mesh and its planar faces.
    Mesh(Arc<TouchMesh>),
}

/// A mesh as the probe meets it: the surface (signed distance through the
/// BVH) and its planar faces (the faces a touch is planned on).
#[derive(Debug, Clone, PartialEq)]
pub struct TouchMesh {
    mesh: Arc<Mesh>,
    faces: PlanarFaces,
    /// The highest vertex of the mesh along each of the part's directions
    /// is found among these: its convex hull's corners would do, all of
    /// them are kept for simplicity.
    vertices: Vec<Vector3<f64>>,
    /// Per face, the points a touch may be planned on and their room to
    /// the face's outline.
    candidates: Vec<Vec<Landing>>,
}

/// A mesh face's candidate touches: the points of a grid this fine over
/// its extent that fall on it.
const MESH_GRID: usize = 9;

impl TouchMesh {
    /// The mesh's planar faces and their candidate touches, found once.
    pub fn new(mesh: Arc<Mesh>) -> TouchMesh {
        let faces = PlanarFaces::of(&mesh);
        let vertices = mesh.vertices().to_vec();
        let candidates = faces
            .faces()
            .iter()
            .map(|face| face.grid(MESH_GRID, 0.0))
            .collect();
        TouchMesh {
            mesh,
            faces,
            vertices,
            candidates,
        }
    }

    /// The signed distance of `c` (part frame) to the surface, its
    /// gradient and the planar face its nearest point is on, found among
    /// the planar faces and their creases ([`PlanarFaces::signed_distance`]);
    /// the triangles' BVH answers only for a point that is not finite.
    pub fn signed_distance(&self, c: &Vector3<f64>) -> (f64, Vector3<f64>, usize) {
        if let Some(answer) = self.faces.signed_distance(c) {
            return answer;
        }
        let (distance, gradient, triangle) = self.mesh.signed_distance_on(c);
        let face = self.faces.face_of_triangle(triangle).unwrap_or(0);
        (distance, gradient, face)
    }

    /// [`TouchMesh::signed_distance`] where the surface is less than
    /// `limit` (m) from `c`; `None` where it is not, which does not say on
    /// which side of it `c` is. A point that is not finite gets the
    /// triangles' answer, as there.
    pub fn signed_distance_within(
        &self,
        c: &Vector3<f64>,
        limit: f64,
    ) -> Option<(f64, Vector3<f64>, usize)> {
        if !c.iter().all(|v| v.is_finite()) {
            return Some(self.signed_distance(c));
        }
        self.faces.signed_distance_within(c, limit)
    }

    /// The planar faces.
    pub fn faces(&self) -> &[PlanarFace] {
        self.faces.faces()
    }

    /// Face `f`'s candidate touches (part frame) and their room.
    pub fn candidates(&self, f: usize) -> &[Landing] {
        self.candidates.get(f).map_or(&[], |c| c.as_slice())
    }
}

impl Serialize for TouchShape {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut out = serializer.serialize_struct("TouchShape", 3)?;
        match self {
            TouchShape::Box(half) => {
                out.serialize_field("kind", "box")?;
                out.serialize_field("half_extents_m", &[half.x, half.y, half.z])?;
                out.skip_field("faces")?;
            }
            TouchShape::Mesh(mesh) => {
                out.serialize_field("kind", "mesh")?;
                out.serialize_field("triangles", &mesh.mesh.triangles().len())?;
                out.serialize_field("faces", &mesh.faces().len())?;
            }
        }
        out.end()
    }
}

impl TouchShape {
    /// How many faces a touch can be planned on.
    pub fn face_count(&self) -> usize {
        match self {
            TouchShape::Box(_) => 6,
            TouchShape::Mesh(mesh) => mesh.faces().len(),
        }
    }

    /// The outward normal of face `f` (part frame).
    pub fn face_outward(&self, f: usize) -> Vector3<f64> {
        match self {
            TouchShape::Box(_) => face_normal(f),
            TouchShape::Mesh(mesh) => mesh.faces().get(f).map_or_else(Vector3::z, |p| p.normal),
        }
    }

    /// Face `f`'s name in a trace: a box's by its axis (`+x`), a mesh's
    /// by its index among the planar faces (`face 3`).
    pub fn face_name(&self, f: usize) -> String {
        match self {
            TouchShape::Box(_) => FACE_NAMES.get(f).copied().unwrap_or("?").to_string(),
            TouchShape::Mesh(_) => format!("face {f}"),
        }
    }

    /// The highest point (base z) of the solid at `pose`.
    pub fn highest(&self, pose: &Isometry3<f64>) -> f64 {
        match self {
            TouchShape::Box(half) => super::highest_corner(pose, half),
            TouchShape::Mesh(mesh) => mesh
                .vertices
                .iter()
                .map(|v| (pose * Point3::from(*v)).z)
                .fold(f64::NEG_INFINITY, f64::max),
        }
    }

    /// Whether every size is positive and finite.
    pub(super) fn is_valid(&self) -> bool {
        match self {
            TouchShape::Box(half) => half.iter().all(|v| v.is_finite() && *v > 0.0),
            TouchShape::Mesh(mesh) => !mesh.faces().is_empty(),
        }
    }

    /// The face on which `point` (part frame) lies, with its outward
    /// normal within 1° of `axis`.
    pub fn face_at(&self, point: &Vector3<f64>, axis: &Vector3<f64>) -> Option<usize> {
        let aligned = 1f64.to_radians().cos();
        match self {
            TouchShape::Box(half) => (0..6).find(|&f| {
                let (i, sign) = face_axis(f);
                face_normal(f).dot(axis) > aligned && (sign * point[i] - half[i]).abs() < 1e-6
            }),
            TouchShape::Mesh(mesh) => mesh.faces().iter().position(|face| {
                face.normal.dot(axis) > aligned
                    && (face.normal.dot(point) - face.offset).abs() < 1e-6
                    && face.covers(point)
            }),
        }
    }
}

/// The probe, the part's solid and the noise of a reading, as the
/// estimator models them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProximityModel {
    /// The part's solid.
    pub shape: TouchShape,
    /// The probe tip's radius (m).
    pub tip_radius: f64,
    /// σ_p: of a reading's position along the face normal (m).
    pub sigma_position: f64,
    /// σ_n: of a reading's normal (rad).
    pub sigma_normal: f64,
    /// The distance (in σ) beyond which a reading counts as an outlier.
    pub outlier_distance: f64,
}

/// What one touch read.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TouchReading {
    /// The probe stopped on a contact.
    Contact {
        /// The tip's centre when the force rose (base frame, m).
        centre: Point3<f64>,
        /// The contact normal, out of the touched surface (base frame).
        normal: Unit<Vector3<f64>>,
    },
    /// The tip went from `from` to `to` (its centre, base frame) without a
    /// contact.
    Miss {
        /// Where the tip's centre started.
        from: Point3<f64>,
        /// Where it stopped.
        to: Point3<f64>,
    },
    /// The tip was against the part before it moved: the force rose at the
    /// start of its travel (its centre there, base frame). All that says is
    /// that the surface is within the tip's radius of `centre`, pressed in
    /// by an unknown depth: a one-sided reading, as a miss is the other way
    /// ([`TouchReading::judged`]).
    AtStart {
        /// The tip's centre where it started.
        centre: Point3<f64>,
    },
}

/// A contact this near its start (a share of the tip's radius) is read as
/// [`TouchReading::AtStart`].
pub const AT_START_SHARE: f64 = 0.01;

impl TouchReading {
    /// `reading` of a touch that started at `start`, with a tip of radius
    /// `tip_radius`: a contact with the
    /// tip's centre less than [`AT_START_SHARE`] of the radius from `start`
    /// is [`TouchReading::AtStart`] (the tip was already against the part,
    /// so its centre is not where the surface is one radius away); any
    /// other reading as it is (a contact behind the start, which no
    /// guarded move can read, stays a contact for the estimate to
    /// outvote).
    ///
    /// ```
    /// use nalgebra::{Point3, Unit, Vector3};
    /// use sigmatask::estimate::touch::TouchReading;
    /// let start = Point3::new(0.0, 0.0, 0.05);
    /// let down = Vector3::new(0.0, 0.0, -1.0);
    /// let normal = Unit::new_normalize(Vector3::z());
    /// let at = TouchReading::Contact { centre: start + down * 1e-6, normal };
    /// assert!(matches!(at.judged(&start, 0.003), TouchReading::AtStart { .. }));
    /// let on = TouchReading::Contact { centre: start + down * 0.004, normal };
    /// assert_eq!(on.judged(&start, 0.003), on);
    /// // Behind the start: no guarded move reads that, and it stays a contact.
    /// let behind = TouchReading::Contact { centre: start - down * 0.01, normal };
    /// assert_eq!(behind.judged(&start, 0.003), behind);
    /// ```
    pub fn judged(self, start: &Point3<f64>, tip_radius: f64) -> TouchReading {
        match self {
            TouchReading::Contact { centre, .. }
                if (centre - start).norm() < AT_START_SHARE * tip_radius =>
            {
                TouchReading::AtStart { centre }
            }
            reading => reading,
        }
    }
}

impl ProximityModel {
    /// The squared distance `D²` of a contact reading (`c`, `n` in the
    /// part frame) from face `f`, and its four scaled residuals.
    pub(super) fn face_distance2(
        &self,
        f: usize,
        c: &Vector3<f64>,
        n: &Vector3<f64>,
    ) -> (f64, [f64; 4]) {
        let (gap, expected) = match &self.shape {
            TouchShape::Box(h) => {
                let (axis, sign) = face_axis(f);
                let (j, k) = ((axis + 1) % 3, (axis + 2) % 3);
                // The closest point of the face (a rectangle) to the tip's
                // centre.
                let mut q = *c;
                q[axis] = sign * h[axis];
                q[j] = c[j].clamp(-h[j], h[j]);
                q[k] = c[k].clamp(-h[k], h[k]);
                let v = c - q;
                let over_face = q[j] == c[j] && q[k] == c[k];
                // Over the face the tip's centre lies r out along its
                // normal (or less, pressed in); past an edge it lies r from
                // the edge, and the contact normal points from the edge to
                // it.
                if over_face || v.norm() < 1e-12 {
                    (sign * c[axis] - h[axis] - self.tip_radius, face_normal(f))
                } else {
                    (v.norm() - self.tip_radius, v.normalize())
                }
            }
            TouchShape::Mesh(mesh) => {
                let Some(face) = mesh.faces().get(f) else {
                    return (f64::INFINITY, [f64::INFINITY; 4]);
                };
                // The same on a polygon: over the face by its plane, past
                // its outline from the outline's nearest point.
                let v = c - face.nearest(c);
                let sideways = v - face.normal * v.dot(&face.normal);
                if sideways.norm() < 1e-12 || v.norm() < 1e-12 {
                    (
                        face.normal.dot(c) - face.offset - self.tip_radius,
                        face.normal,
                    )
                } else {
                    (v.norm() - self.tip_radius, v.normalize())
                }
            }
        };
        let dn = n - expected;
        let r = [
            gap / self.sigma_position,
            dn.x / self.sigma_normal,
            dn.y / self.sigma_normal,
            dn.z / self.sigma_normal,
        ];
        (r.iter().map(|v| v * v).sum(), r)
    }

    /// A contact's residuals against the nearest point of a mesh's
    /// surface (any face, edge or corner), and the face it is on.
    fn mesh_distance2(
        mesh: &TouchMesh,
        model: &ProximityModel,
        c: &Vector3<f64>,
        n: &Vector3<f64>,
    ) -> (usize, f64, [f64; 4]) {
        Self::mesh_residuals(model, mesh.signed_distance(c), n)
    }

    /// A contact's residuals against the surface's nearest point, given as
    /// its signed distance, the gradient there and its face.
    fn mesh_residuals(
        model: &ProximityModel,
        (distance, gradient, face): (f64, Vector3<f64>, usize),
        n: &Vector3<f64>,
    ) -> (usize, f64, [f64; 4]) {
        let dn = n - gradient;
        let r = [
            (distance - model.tip_radius) / model.sigma_position,
            dn.x / model.sigma_normal,
            dn.y / model.sigma_normal,
            dn.z / model.sigma_normal,
        ];
        (face, r.iter().map(|v| v * v).sum(), r)
    }

    /// The best-explaining face of a contact (part frame), its `D²` and
    /// residuals: a box's least over its six faces, a mesh's at the
    /// surface's nearest point.
    fn nearest_face2(&self, c: &Vector3<f64>, n: &Vector3<f64>) -> (usize, f64, [f64; 4]) {
        match &self.shape {
            TouchShape::Box(h) => {
                // The first face of least D², skipping a face whose plane
                // alone puts the tip farther than the best so far: its gap
                // is at least |c·n − h| − r (over the face or past its
                // edge), so its D² cannot win or tie.
                let (d2, r) = self.face_distance2(0, c, n);
                let mut best = (0, d2, r);
                for f in 1..6 {
                    let (axis, sign) = face_axis(f);
                    let plane = ((sign * c[axis] - h[axis]).abs() - self.tip_radius).max(0.0)
                        / self.sigma_position;
                    if plane * plane > best.1 {
                        continue;
                    }
                    let (d2, r) = self.face_distance2(f, c, n);
                    if d2 < best.1 {
                        best = (f, d2, r);
                    }
                }
                best
            }
            TouchShape::Mesh(mesh) => Self::mesh_distance2(mesh, self, c, n),
        }
    }

    /// The face that best explains a contact at `centre` with `normal`
    /// (base frame) if the part is at `pose`, and its `D²`.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Point3, Vector3, Unit};
    /// use sigmatask::estimate::touch::{ProximityModel, TouchShape};
    /// let model = ProximityModel { shape: TouchShape::Box(Vector3::new(0.01, 0.02, 0.03)), tip_radius: 0.002,
    ///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
    /// // The tip resting on the top face: distance zero from face +z (4).
    /// let (face, d2) = model.contact_distance2(&Isometry3::identity(),
    ///     &Point3::new(0.0, 0.0, 0.032), &Unit::new_normalize(Vector3::z()));
    /// assert_eq!(face, 4);
    /// assert!(d2 < 1e-12);
    /// ```
    pub fn contact_distance2(
        &self,
        pose: &Isometry3<f64>,
        centre: &Point3<f64>,
        normal: &Unit<Vector3<f64>>,
    ) -> (usize, f64) {
        let inverse = pose.inverse();
        let c = (inverse * centre).coords;
        let n = inverse.rotation * normal.into_inner();
        let (face, d2, _) = self.nearest_face2(&c, &n);
        (face, d2)
    }

    /// How deep (m) the tip, swept from `from` to `to`, would have entered
    /// the solid at `pose`; zero when it passes clear. A box's in closed
    /// form; a mesh's from its signed distance sampled along the sweep
    /// every quarter of the tip's radius and refined around the sample that
    /// goes in farthest (the distance is 1-Lipschitz: a sampled depth is short of
    /// the true one by at most an eighth of the radius, and a sweep that
    /// passes clear reads zero).
    ///
    /// ```
    /// use nalgebra::{Isometry3, Point3, Vector3};
    /// use sigmatask::estimate::touch::{ProximityModel, TouchShape};
    /// let model = ProximityModel { shape: TouchShape::Box(Vector3::new(0.01, 0.01, 0.01)), tip_radius: 0.001,
    ///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
    /// let through = model.miss_depth(&Isometry3::identity(), &Point3::new(-0.1, 0.0, 0.0), &Point3::new(0.1, 0.0, 0.0));
    /// assert!((through - 0.011).abs() < 1e-6);
    /// let clear = model.miss_depth(&Isometry3::identity(), &Point3::new(-0.1, 0.02, 0.0), &Point3::new(0.1, 0.02, 0.0));
    /// assert_eq!(clear, 0.0);
    /// ```
    pub fn miss_depth(&self, pose: &Isometry3<f64>, from: &Point3<f64>, to: &Point3<f64>) -> f64 {
        let inverse = pose.inverse();
        let a = (inverse * from).coords;
        let b = (inverse * to).coords;
        let h = match &self.shape {
            TouchShape::Box(half) => half.add_scalar(self.tip_radius),
            TouchShape::Mesh(mesh) => return self.mesh_miss_depth(mesh, &a, &b),
        };
        // The depth inside the (inflated) box is concave along the segment:
        // a ternary search finds its largest value.
        let depth = |t: f64| {
            let p = a + (b - a) * t;
            (0..3)
                .map(|i| h[i] - p[i].abs())
                .fold(f64::INFINITY, f64::min)
        };
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        for _ in 0..60 {
            let m1 = lo + (hi - lo) / 3.0;
            let m2 = hi - (hi - lo) / 3.0;
            if depth(m1) < depth(m2) {
                lo = m1;
            } else {
                hi = m2;
            }
        }
        depth(0.5 * (lo + hi))
            .max(depth(0.0))
            .max(depth(1.0))
            .max(0.0)
    }

    fn mesh_miss_depth(&self, mesh: &TouchMesh, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
        let r = self.tip_radius;
        let depth = |t: f64| r - mesh.signed_distance(&(a + (b - a) * t)).0;
        let length = (b - a).norm();
        let steps = ((length / (0.25 * r)).ceil() as usize).clamp(1, 10_000);
        let (best, farthest) = (0..=steps)
            .map(|i| {
                let t = i as f64 / steps as f64;
                (t, depth(t))
            })
            .max_by(|x, y| x.1.total_cmp(&y.1))
            .unwrap_or((0.0, f64::NEG_INFINITY));
        if farthest <= 0.0 {
            return 0.0;
        }
        // Golden-section refinement between the farthest sample's neighbours.
        let h = 1.0 / steps as f64;
        let (mut lo, mut hi) = ((best - h).max(0.0), (best + h).min(1.0));
        let g = (5f64.sqrt() - 1.0) / 2.0;
        for _ in 0..30 {
            let (m1, m2) = (hi - g * (hi - lo), lo + g * (hi - lo));
            if depth(m1) < depth(m2) {
                lo = m1;
            } else {
                hi = m2;
            }
        }
        farthest.max(depth(0.5 * (lo + hi))).max(0.0)
    }

    /// `D²` of one reading at `pose` where it is below `limit2`; where it
    /// is not, `D²` or anything at least `limit2` (infinity). A contact
    /// with a mesh is where this saves: a surface farther than the tip's
    /// radius plus `√limit2` σ of position is not searched for, whatever
    /// the normals say, since the position's term alone reaches `limit2`.
    fn reading_distance2_below(
        &self,
        pose: &Isometry3<f64>,
        reading: &TouchReading,
        limit2: f64,
    ) -> f64 {
        match (&self.shape, reading) {
            (TouchShape::Mesh(mesh), TouchReading::Contact { centre, normal }) => {
                let inverse = pose.inverse();
                let c = (inverse * centre).coords;
                let n = inverse.rotation * normal.into_inner();
                let reach = self.tip_radius + self.sigma_position * limit2.sqrt();
                mesh.signed_distance_within(&c, reach)
                    .map_or(f64::INFINITY, |nearest| {
                        Self::mesh_residuals(self, nearest, &n).1
                    })
            }
            _ => self.reading_distance2(pose, reading),
        }
    }

    /// `D²` of one reading at `pose`.
    pub(super) fn reading_distance2(&self, pose: &Isometry3<f64>, reading: &TouchReading) -> f64 {
        match reading {
            TouchReading::Contact { centre, normal } => {
                self.contact_distance2(pose, centre, normal).1
            }
            TouchReading::Miss { from, to } => {
                let g = self.miss_depth(pose, from, to) / self.sigma_position;
                g * g
            }
            TouchReading::AtStart { centre } => {
                let g = self.beyond_reach(pose, centre) / self.sigma_position;
                g * g
            }
        }
    }

    /// How far (m) beyond the tip's radius the surface is from a tip
    /// centred at `centre` (base frame) if the part is at `pose`; zero when
    /// the tip touches or is pressed in.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Point3, Vector3};
    /// use sigmatask::estimate::touch::{ProximityModel, TouchShape};
    /// let model = ProximityModel { shape: TouchShape::Box(Vector3::new(0.01, 0.02, 0.03)), tip_radius: 0.002,
    ///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
    /// let at = |z: f64| model.beyond_reach(&Isometry3::identity(), &Point3::new(0.0, 0.0, z));
    /// assert!((at(0.033) - 0.001).abs() < 1e-12);   // 1 mm short of the top
    /// assert_eq!(at(0.031), 0.0);                    // pressed in 1 mm
    /// assert_eq!(at(0.0), 0.0);                      // inside
    /// ```
    pub fn beyond_reach(&self, pose: &Isometry3<f64>, centre: &Point3<f64>) -> f64 {
        let c = (pose.inverse() * centre).coords;
        let distance = match &self.shape {
            TouchShape::Box(h) => {
                let q = c.abs() - h;
                let outside = q.sup(&Vector3::zeros()).norm();
                outside + q.max().min(0.0)
            }
            TouchShape::Mesh(mesh) => mesh.signed_distance(&c).0,
        };
        (distance - self.tip_radius).max(0.0)
    }

    /// The log-likelihood of the readings at `pose`, annealed to `tau`
    /// (`tau = 1` is the model itself): each reading contributes
    /// `ln(e^{−D²/2τ} + e^{−c²/2τ})`.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Point3, Vector3, Unit};
    /// use sigmatask::estimate::touch::{ProximityModel, TouchReading, TouchShape};
    /// let model = ProximityModel { shape: TouchShape::Box(Vector3::new(0.01, 0.02, 0.03)), tip_radius: 0.002,
    ///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
    /// let on_top = TouchReading::Contact { centre: Point3::new(0.0, 0.0, 0.032), normal: Unit::new_normalize(Vector3::z()) };
    /// let here = model.log_likelihood(&Isometry3::identity(), &[on_top], 1.0);
    /// let lower = Isometry3::translation(0.0, 0.0, -1e-4);   // 1σ away
    /// let there = model.log_likelihood(&lower, &[on_top], 1.0);
    /// assert!((here - there - 0.5).abs() < 1e-3);
    /// // Far off, a reading costs no more than an outlier does.
    /// let far = model.log_likelihood(&Isometry3::translation(0.0, 0.0, -0.01), &[on_top], 1.0);
    /// assert!((far - (-8.0)).abs() < 1e-6);
    /// ```
    pub fn log_likelihood(
        &self,
        pose: &Isometry3<f64>,
        readings: &[TouchReading],
        tau: f64,
    ) -> f64 {
        let cap = self.outlier_distance * self.outlier_distance;
        // Beyond this a reading's term is the outlier's to the last bit:
        // e^{-38} is below half an ulp of 1, so ln(e^{-(D²-cap)/2τ} + 1)
        // rounds to 0, and the distance need not be known.
        let limit2 = cap + 2.0 * tau * SATURATED_NATS;
        readings
            .iter()
            .map(|reading| {
                let d2 = self.reading_distance2_below(pose, reading, limit2);
                log_add_exp(-d2 / (2.0 * tau), -cap / (2.0 * tau))
            })
            .sum()
    }

    /// The stacked residuals of the readings at `pose` (four per contact at
    /// its best face, one per miss or touch at its start), each scaled by the square root of the
    /// reading's inlier weight.
    pub(super) fn residuals(
        &self,
        pose: &Isometry3<f64>,
        readings: &[TouchReading],
        weights: &[f64],
        faces: Option<&[usize]>,
    ) -> Vec<f64> {
        let inverse = pose.inverse();
        let mut out = Vec::with_capacity(readings.len() * 4);
        for (i, (reading, w)) in readings.iter().zip(weights).enumerate() {
            let s = w.sqrt();
            match reading {
                TouchReading::Contact { centre, normal } => {
                    let c = (inverse * centre).coords;
                    let n = inverse.rotation * normal.into_inner();
                    let r = match faces.and_then(|f| f.get(i)) {
                        Some(&f) => self.face_distance2(f, &c, &n).1,
                        None => self.nearest_face2(&c, &n).2,
                    };
                    out.extend(r.iter().map(|v| v * s));
                }
                TouchReading::Miss { from, to } => {
                    out.push(s * self.miss_depth(pose, from, to) / self.sigma_position);
                }
                TouchReading::AtStart { centre } => {
                    out.push(s * self.beyond_reach(pose, centre) / self.sigma_position);
                }
            }
        }
        out
    }
}

/// `P(Z > s)` for a standard normal `Z` (Abramowitz & Stegun 7.1.26,
/// error below 1.5e-7).
pub(super) fn upper_tail(s: f64) -> f64 {
    let x = s / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erfc = poly * (-x * x).exp();
    let tail = 0.5 * erfc;
    if s >= 0.0 { tail } else { 1.0 - tail }
}

/// How far (nats) below the outlier's term a reading's inlier term is lost
/// in rounding: `1 + e^{-38}` is `1` in f64.
const SATURATED_NATS: f64 = 38.0;

pub(super) fn log_add_exp(a: f64, b: f64) -> f64 {
    let m = a.max(b);
    m + ((a - m).exp() + (b - m).exp()).ln()
}
