//! Part geometry: one shape abstraction over the box and the triangle
//! mesh, on parry. The box keeps its closed forms; a mesh answers through
//! its BVH. STL files are read by [`stl`], proved to bound a solid by
//! [`mesh`], and their declared pins and holes are proved against the
//! surface by [`features`].
//!
//! **Architecture invariant:** a leaf beside `model`: it names no other
//! module of the crate (nalgebra and parry only), and never reads a file:
//! the caller hands it bytes.

pub mod faces;
pub mod features;
pub mod mesh;
pub mod stable;
pub mod stl;
pub mod symmetry;

use mesh::Mesh;
use nalgebra::{Point2, Vector3};
use std::sync::Arc;

/// A part's solid, in the part's frame.
#[derive(Debug, Clone, PartialEq)]
pub enum PartShape {
    /// A box centred on the frame with these full side lengths (m).
    Box(Vector3<f64>),
    /// A closed triangle mesh in the file's frame (m).
    Mesh(Arc<Mesh>),
}

impl serde::Serialize for PartShape {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut out = serializer.serialize_struct("PartShape", 4)?;
        match self {
            Self::Box(size) => {
                out.serialize_field("kind", "box")?;
                out.serialize_field("size", &[size.x, size.y, size.z])?;
            }
            Self::Mesh(mesh) => {
                out.serialize_field("kind", "mesh")?;
                out.serialize_field("vertices", &mesh.vertices().len())?;
                out.serialize_field("triangles", &mesh.triangles().len())?;
                out.serialize_field("volume", &mesh.volume())?;
            }
        }
        out.end()
    }
}

impl PartShape {
    /// The axis-aligned bounds (min, max) in the part's frame.
    pub fn bounds(&self) -> (Vector3<f64>, Vector3<f64>) {
        match self {
            Self::Box(size) => (-size / 2.0, size / 2.0),
            Self::Mesh(mesh) => mesh.bounds(),
        }
    }

    /// The bounds' side lengths (m).
    pub fn extent(&self) -> Vector3<f64> {
        let (lo, hi) = self.bounds();
        hi - lo
    }

    /// The enclosed volume (m³).
    pub fn volume(&self) -> f64 {
        match self {
            Self::Box(size) => size.x * size.y * size.z,
            Self::Mesh(mesh) => mesh.volume(),
        }
    }

    /// The centre of the volume (uniform density).
    pub fn centroid(&self) -> Vector3<f64> {
        match self {
            Self::Box(_) => Vector3::zeros(),
            Self::Mesh(mesh) => mesh.centroid(),
        }
    }

    /// The farthest point of the solid along `dir`.
    pub fn support(&self, dir: &Vector3<f64>) -> Vector3<f64> {
        match self {
            Self::Box(size) => Vector3::new(
                size.x / 2.0 * dir.x.signum(),
                size.y / 2.0 * dir.y.signum(),
                size.z / 2.0 * dir.z.signum(),
            ),
            Self::Mesh(mesh) => mesh
                .vertices()
                .iter()
                .copied()
                .max_by(|a, b| a.dot(dir).total_cmp(&b.dot(dir)))
                .unwrap_or_else(Vector3::zeros),
        }
    }

    /// The convex hull of the section at `height` (part frame),
    /// counter-clockwise: the footprint a pair of jaws closes on.
    pub fn footprint(&self, height: f64) -> Option<Vec<Point2<f64>>> {
        match self {
            Self::Box(size) => (height.abs() <= size.z / 2.0).then(|| {
                let (x, y) = (size.x / 2.0, size.y / 2.0);
                vec![
                    Point2::new(-x, -y),
                    Point2::new(x, -y),
                    Point2::new(x, y),
                    Point2::new(-x, y),
                ]
            }),
            Self::Mesh(mesh) => mesh.section_hull(height),
        }
    }

    /// The narrowest horizontal width of the footprint at `height` (m).
    pub fn narrowest_width(&self, height: f64) -> Option<f64> {
        match self {
            Self::Box(size) => (height.abs() <= size.z / 2.0).then(|| size.x.min(size.y)),
            Self::Mesh(_) => self
                .footprint(height)
                .map(|hull| mesh::narrowest_width(&hull)),
        }
    }

    /// The first surface point along a ray from `origin` in the unit
    /// direction `dir`, within `max`: its distance and outward normal.
    pub fn ray(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        max: f64,
    ) -> Option<(f64, Vector3<f64>)> {
        match self {
            Self::Box(size) => box_ray(size, origin, dir, max),
            Self::Mesh(mesh) => mesh.ray(origin, dir, max),
        }
    }
}

/// The slab method, from outside or inside the box.
fn box_ray(
    size: &Vector3<f64>,
    origin: &Vector3<f64>,
    dir: &Vector3<f64>,
    max: f64,
) -> Option<(f64, Vector3<f64>)> {
    let half = size / 2.0;
    let inside = (0..3).all(|i| origin[i].abs() <= half[i]);
    let (mut enter, mut exit) = (f64::NEG_INFINITY, f64::INFINITY);
    let (mut enter_axis, mut exit_axis) = (0, 0);
    for i in 0..3 {
        if dir[i] == 0.0 {
            if origin[i].abs() > half[i] {
                return None;
            }
            continue;
        }
        let (a, b) = (
            (-half[i] - origin[i]) / dir[i],
            (half[i] - origin[i]) / dir[i],
        );
        let (near, far) = (a.min(b), a.max(b));
        if near > enter {
            enter = near;
            enter_axis = i;
        }
        if far < exit {
            exit = far;
            exit_axis = i;
        }
    }
    if enter > exit {
        return None;
    }
    let (t, axis, sign) = if inside {
        (exit, exit_axis, dir[exit_axis].signum())
    } else {
        (enter, enter_axis, -dir[enter_axis].signum())
    };
    if !(0.0..=max).contains(&t) {
        return None;
    }
    let mut normal = Vector3::zeros();
    normal[axis] = sign;
    Some((t, normal))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A box as twelve triangles.
    fn box_facets(size: Vector3<f64>) -> Vec<stl::Facet> {
        stl::box_facets(&(size / 2.0))
    }

    #[test]
    fn the_box_and_its_mesh_answer_alike() {
        let size = Vector3::new(0.02, 0.05, 0.11);
        let boxed = PartShape::Box(size);
        let meshed = PartShape::Mesh(Arc::new(Mesh::from_facets(&box_facets(size), 1.0).unwrap()));
        assert!((boxed.volume() - meshed.volume()).abs() < 1e-15);
        assert!(meshed.centroid().norm() < 1e-12);
        assert!((boxed.extent() - meshed.extent()).norm() < 1e-15);
        for height in [-0.05, 0.0, 0.03] {
            let a = boxed.narrowest_width(height).unwrap();
            let b = meshed.narrowest_width(height).unwrap();
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
        assert_eq!(meshed.footprint(0.06), None);
        let dirs = [
            Vector3::new(1.0, 0.2, -0.1).normalize(),
            Vector3::new(-0.3, 1.0, 0.4).normalize(),
            Vector3::new(0.1, -0.2, -1.0).normalize(),
        ];
        for origin in [
            Vector3::new(-0.1, 0.001, 0.002),
            Vector3::new(0.001, 0.002, 0.003),
        ] {
            for d in &dirs {
                let a = boxed.ray(&origin, d, 1.0);
                let b = meshed.ray(&origin, d, 1.0);
                match (a, b) {
                    (Some((ta, na)), Some((tb, nb))) => {
                        assert!((ta - tb).abs() < 1e-12, "{ta} vs {tb}");
                        assert!((na - nb).norm() < 1e-9, "{na} vs {nb}");
                    }
                    (None, None) => {}
                    other => panic!("box and mesh disagree: {other:?}"),
                }
            }
        }
        for d in &dirs {
            assert!((boxed.support(d) - meshed.support(d)).norm() < 1e-15);
        }
    }

    #[test]
    fn open_flipped_and_inside_out_meshes_are_named() {
        let facets = box_facets(Vector3::new(1.0, 1.0, 1.0));
        let open = &facets[1..];
        match Mesh::from_facets(open, 1.0) {
            Err(mesh::MeshError::NotSolid(t)) => {
                assert_eq!((t.open_edges, t.flipped_edges), (3, 0))
            }
            other => panic!("{other:?}"),
        }
        let mut flipped = facets.clone();
        flipped[0].swap(1, 2);
        match Mesh::from_facets(&flipped, 1.0) {
            Err(mesh::MeshError::NotSolid(t)) => {
                assert_eq!((t.open_edges, t.flipped_edges), (0, 3))
            }
            other => panic!("{other:?}"),
        }
        let inverted: Vec<_> = facets.iter().map(|f| [f[0], f[2], f[1]]).collect();
        assert!(matches!(
            Mesh::from_facets(&inverted, 1.0),
            Err(mesh::MeshError::InsideOut { .. })
        ));
        let mesh = Mesh::from_facets(&facets, 1.0).unwrap();
        assert!(mesh.contains(&Vector3::new(0.1, 0.2, 0.3)));
        assert!(!mesh.contains(&Vector3::new(0.6, 0.2, 0.3)));
    }
}
