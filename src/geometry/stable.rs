//! The poses a part can rest in on a plane: the faces of its convex hull
//! whose plane the centre of mass projects inside of (a part tips off any
//! other). For a box, its six faces; for a hexagonal prism, its two ends
//! and six sides.

use super::mesh::{Mesh, convex_hull};
use nalgebra::{Point2, Rotation3, Unit, UnitQuaternion, Vector3};
use parry3d_f64::math::Vector as PVector;
use parry3d_f64::transformation::try_convex_hull;

/// One way a part rests on a plane.
#[derive(Debug, Clone, PartialEq)]
pub struct StablePose {
    /// The resting face's outward normal in the part's frame: it points
    /// straight down into the plane.
    pub down: Unit<Vector3<f64>>,
    /// The height of the centre of mass above the plane (m).
    pub centroid_height: f64,
    /// How far the centre of mass projects inside the face's boundary (m):
    /// the smaller, the more easily it tips.
    pub margin: f64,
    /// The face's area (m²).
    pub area: f64,
}

impl StablePose {
    /// The part's orientation resting this way (up to a turn about the
    /// plane's normal): the rotation taking `down` to −z.
    pub fn rotation(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::rotation_between(&self.down, &(-Vector3::z())).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        })
    }
}

/// Every stable resting pose of `mesh`, the widest margin first.
pub fn stable_poses(mesh: &Mesh) -> Vec<StablePose> {
    let points: Vec<PVector> = mesh
        .vertices()
        .iter()
        .map(|v| PVector::new(v.x, v.y, v.z))
        .collect();
    let Ok((hull, triangles)) = try_convex_hull(&points) else {
        return Vec::new();
    };
    let hull: Vec<Vector3<f64>> = hull.iter().map(|v| Vector3::new(v.x, v.y, v.z)).collect();
    let (lo, hi) = mesh.bounds();
    let scale = (hi - lo).norm().max(1e-9);
    let centre = mesh.centroid();
    // The hull's triangles grouped into faces by their plane: its normal,
    // offset, corners and area.
    type Face = (Vector3<f64>, f64, Vec<Vector3<f64>>, f64);
    let mut faces: Vec<Face> = Vec::new();
    for t in &triangles {
        let [a, b, c] = t.map(|i| hull[i as usize]);
        let cross = (b - a).cross(&(c - a));
        let area = cross.norm() / 2.0;
        if area <= 1e-12 * scale * scale {
            continue;
        }
        let normal = cross.normalize();
        let offset = normal.dot(&a);
        match faces
            .iter_mut()
            .find(|f| f.0.dot(&normal) > 1.0 - 1e-9 && (f.1 - offset).abs() < 1e-9 * scale)
        {
            Some(face) => {
                face.2.extend([a, b, c]);
                face.3 += area;
            }
            None => faces.push((normal, offset, vec![a, b, c], area)),
        }
    }
    let mut poses: Vec<StablePose> = faces
        .into_iter()
        .filter_map(|(normal, offset, corners, area)| {
            // The face in its own plane, and the centre of mass projected.
            let rotation =
                Rotation3::rotation_between(&normal, &Vector3::z()).unwrap_or_else(|| {
                    Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                });
            let flat = |v: &Vector3<f64>| {
                let q = rotation * v;
                Point2::new(q.x, q.y)
            };
            let polygon = convex_hull(corners.iter().map(flat).collect());
            if polygon.len() < 3 {
                return None;
            }
            let c = flat(&centre);
            let n = polygon.len();
            let margin = (0..n)
                .map(|i| {
                    let (a, b) = (polygon[i], polygon[(i + 1) % n]);
                    let e = (b - a).normalize();
                    // Counter-clockwise: inside is to the left.
                    e.x * (c.y - a.y) - e.y * (c.x - a.x)
                })
                .fold(f64::INFINITY, f64::min);
            (margin > 1e-9 * scale).then(|| StablePose {
                down: Unit::new_normalize(normal),
                centroid_height: offset - normal.dot(&centre),
                margin,
                area,
            })
        })
        .collect();
    poses.sort_by(|a, b| b.margin.total_cmp(&a.margin));
    poses
}
