//! The vocabulary the layers share: what is known of the world's parts
//! (their box and their pins and holes), a camera's intrinsics, and a
//! calibration station. A leaf: it knows no other module of the crate, so
//! cells, estimators and planners all speak it without copying it.

use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};

/// Pin or hole, for a cell that builds or renders parts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FeatureShape {
    /// A cylinder standing out of the part along its +z or −z.
    Pin,
    /// A cylindrical hole into the part.
    Hole,
}

/// A pin or hole of a part, in the part's frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureGeometry {
    /// The feature's name.
    pub name: String,
    /// Pin or hole.
    pub shape: FeatureShape,
    /// The centre of its base on the part's face (m, part frame).
    pub position: Vector3<f64>,
    /// Radius (m).
    pub radius: f64,
    /// Length of a pin or depth of a hole (m).
    pub length: f64,
}

/// The known geometry of a part: a box centred on its frame, z up, or a
/// closed triangle mesh in its own frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartGeometry {
    /// The part's name.
    pub name: String,
    /// Full side lengths along x, y, z (m): the box, or the mesh's bounds.
    pub size: Vector3<f64>,
    /// Clamped to the table.
    pub fixed: bool,
    /// Pins and holes.
    pub features: Vec<FeatureGeometry>,
    /// The surface of a mesh part (its holes are in it); `None` for a box.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mesh: Option<std::sync::Arc<MeshGeometry>>,
}

impl PartGeometry {
    /// The solid's axis-aligned bounds (min, max) in the part's frame,
    /// pins not included: `±size/2` for a box.
    pub fn bounds(&self) -> (Vector3<f64>, Vector3<f64>) {
        match &self.mesh {
            Some(mesh) if !mesh.vertices.is_empty() => mesh.bounds(),
            _ => (-self.size / 2.0, self.size / 2.0),
        }
    }
}

/// A closed, outward-oriented triangle mesh (m, part frame): counter-
/// clockwise corners seen from outside.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshGeometry {
    /// The corners.
    pub vertices: Vec<Vector3<f64>>,
    /// Three indices into `vertices` per triangle.
    pub triangles: Vec<[u32; 3]>,
}

impl MeshGeometry {
    /// The axis-aligned bounds (min, max) of the corners.
    pub fn bounds(&self) -> (Vector3<f64>, Vector3<f64>) {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for v in &self.vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        (lo, hi)
    }
}

/// A pinhole camera's intrinsic calibration and its uncertainty (σ of each
/// parameter, pixels).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal lengths fx, fy (px).
    pub focal: [f64; 2],
    /// Principal point cx, cy (px).
    pub principal: [f64; 2],
    /// σ of fx, fy (px).
    pub focal_sigma: [f64; 2],
    /// σ of cx, cy (px).
    pub principal_sigma: [f64; 2],
}

/// One robot/pattern pose pair for hand-eye calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Station {
    /// The gripper in the base, as the robot reports it.
    pub base_from_gripper: Isometry3<f64>,
    /// The calibration pattern (held by the gripper) in the camera frame.
    pub camera_from_pattern: Isometry3<f64>,
}
