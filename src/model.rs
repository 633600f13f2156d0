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

/// The known geometry of a part: a box centred on its frame, z up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartGeometry {
    /// The part's name.
    pub name: String,
    /// Full side lengths along x, y, z (m).
    pub size: Vector3<f64>,
    /// Clamped to the table.
    pub fixed: bool,
    /// Pins and holes.
    pub features: Vec<FeatureGeometry>,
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
