//! The files of `sigmatask calibrate`: robot/pattern station pairs in, the
//! camera's pose with its covariances out, ready for a cell description.
//!
//! The pairs file (JSON, SI units, metres):
//!
//! ```json
//! {
//!   "stations": [
//!     { "base_from_gripper":   { "xyz_m": [0.4, 0.0, 0.3], "quat_wxyz": [0, 1, 0, 0] },
//!       "camera_from_pattern": { "matrix_row_major": [1,0,0,0, 0,1,0,0, 0,0,1,0.9, 0,0,0,1] } }
//!   ],
//!   "noise": {
//!     "robot_position_sigma_m": 0.0003, "robot_orientation_sigma_rad": 0.0005,
//!     "camera_lateral_sigma_m": 0.0004, "camera_depth_sigma_m": 0.0016,
//!     "camera_rotation_sigma_rad": [0.005, 0.005, 0.003]
//!   }
//! }
//! ```
//!
//! A pose is either `xyz_m` + `quat_wxyz` or a 4 × 4 `matrix_row_major`.
//! Stations are paired in order (0–1, 2–3, …); robot noise is in the base
//! frame, camera noise in the camera frame (depth along its z).

use crate::cell::description::PoseDescription;
use crate::estimate::handeye::{self, HandEye, HandEyeNoise, Station};
use crate::record::rows;
use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A pose in a pairs file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum PoseInput {
    /// Position and unit quaternion.
    Quaternion(PoseDescription),
    /// A homogeneous transform, row-major, metres.
    Matrix {
        /// The 16 entries.
        matrix_row_major: [f64; 16],
    },
}

impl PoseInput {
    fn isometry(&self) -> Result<Isometry3<f64>, String> {
        match self {
            PoseInput::Quaternion(p) => {
                let n = p.quat_wxyz.iter().map(|v| v * v).sum::<f64>().sqrt();
                if !(n.is_finite() && n > 1e-9) {
                    return Err("a quaternion is zero or not finite".into());
                }
                Ok(p.isometry())
            }
            PoseInput::Matrix { matrix_row_major } => {
                let m = Matrix4::from_row_slice(matrix_row_major);
                let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
                let orthogonal = (r.transpose() * r - Matrix3::identity()).amax();
                if !(orthogonal < 1e-6 && r.determinant() > 0.0) {
                    return Err(format!(
                        "a matrix's rotation block is not a rotation (‖RᵀR − I‖ = {orthogonal:.1e})"
                    ));
                }
                let rotation =
                    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
                Ok(Isometry3::from_parts(
                    Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
                    rotation,
                ))
            }
        }
    }
}

/// One station in a pairs file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StationInput {
    /// The gripper in the base, as the robot reports it.
    pub base_from_gripper: PoseInput,
    /// The pattern in the camera frame.
    pub camera_from_pattern: PoseInput,
}

/// The noise of the measurements.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseInput {
    /// σ of the robot's reported position (m).
    pub robot_position_sigma_m: f64,
    /// σ of the robot's reported orientation (rad).
    #[serde(default)]
    pub robot_orientation_sigma_rad: f64,
    /// σ of the pattern's position across the image (m).
    pub camera_lateral_sigma_m: f64,
    /// σ of the pattern's position along the optical axis (m).
    pub camera_depth_sigma_m: f64,
    /// σ of the pattern's orientation about the camera's x, y, z (rad).
    pub camera_rotation_sigma_rad: [f64; 3],
}

/// A pairs file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairsFile {
    /// The stations, paired in order.
    pub stations: Vec<StationInput>,
    /// The measurement noise.
    pub noise: NoiseInput,
}

/// The result file: the camera's pose and its covariances, under the keys
/// of a cell description's `[[camera]]` table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationOutput {
    /// The camera in the base.
    pub base_from_camera: PoseDescription,
    /// Rotation covariance (rad², base axes).
    pub cov_rot_rad2: [[f64; 3]; 3],
    /// Translation covariance (m²).
    pub cov_trans_m2: [[f64; 3]; 3],
    /// Cross-covariance `E[δR δtᵀ]` (rad·m).
    pub cov_rot_trans: [[f64; 3]; 3],
    /// Pairs used.
    pub pairs: usize,
    /// Gauss–Newton iterations.
    pub iterations: usize,
    /// Weighted residual per degree of freedom: about 1 when the stated
    /// noise is right.
    pub normalized_cost: f64,
}

/// Reads a pairs file and calibrates.
///
/// ```
/// let text = r#"{"stations": [], "noise": {"robot_position_sigma_m": 0.0003,
///   "camera_lateral_sigma_m": 0.0004, "camera_depth_sigma_m": 0.0016,
///   "camera_rotation_sigma_rad": [0.005, 0.005, 0.003]}}"#;
/// let error = sigmatask::calibration::calibrate_text(text).unwrap_err();
/// assert!(error.contains("at least 3 pairs"), "{error}");
/// ```
pub fn calibrate_text(text: &str) -> Result<CalibrationOutput, String> {
    let file: PairsFile = serde_json::from_str(text).map_err(|e| format!("the pairs file: {e}"))?;
    let mut stations = Vec::with_capacity(file.stations.len());
    for (i, s) in file.stations.iter().enumerate() {
        let at = |e: String| format!("station {i}: {e}");
        stations.push(Station {
            base_from_gripper: s.base_from_gripper.isometry().map_err(at)?,
            camera_from_pattern: s.camera_from_pattern.isometry().map_err(at)?,
        });
    }
    let n = &file.noise;
    let noise = HandEyeNoise {
        robot_rot: Matrix3::identity() * n.robot_orientation_sigma_rad.powi(2),
        robot_trans: Matrix3::identity() * n.robot_position_sigma_m.powi(2),
        camera_rot: Matrix3::from_diagonal(
            &Vector3::from(n.camera_rotation_sigma_rad).map(|s| s * s),
        ),
        camera_trans: Matrix3::from_diagonal(&Vector3::new(
            n.camera_lateral_sigma_m.powi(2),
            n.camera_lateral_sigma_m.powi(2),
            n.camera_depth_sigma_m.powi(2),
        )),
    };
    let solved: HandEye = handeye::calibrate(&stations, &noise).map_err(|e| e.to_string())?;
    let cov = solved.full.cov();
    Ok(CalibrationOutput {
        base_from_camera: PoseDescription::from_isometry(solved.full.mean()),
        cov_rot_rad2: rows(&cov.fixed_view::<3, 3>(0, 0).into_owned()),
        cov_trans_m2: rows(&cov.fixed_view::<3, 3>(3, 3).into_owned()),
        cov_rot_trans: rows(&cov.fixed_view::<3, 3>(0, 3).into_owned()),
        pairs: solved.pairs,
        iterations: solved.iterations,
        normalized_cost: solved.normalized_cost,
    })
}

impl CalibrationOutput {
    /// The lines to paste into a cell description's `[[camera]]` table.
    pub fn toml(&self) -> String {
        let matrix = |m: &[[f64; 3]; 3]| {
            format!(
                "[{}]",
                m.iter()
                    .map(|r| format!("[{:e}, {:e}, {:e}]", r[0], r[1], r[2]))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        };
        let p = &self.base_from_camera;
        format!(
            "base_from_camera = {{ xyz_m = [{}, {}, {}], quat_wxyz = [{}, {}, {}, {}] }}\ncov_rot_rad2 = {}\ncov_trans_m2 = {}\ncov_rot_trans = {}\n",
            p.xyz_m[0],
            p.xyz_m[1],
            p.xyz_m[2],
            p.quat_wxyz[0],
            p.quat_wxyz[1],
            p.quat_wxyz[2],
            p.quat_wxyz[3],
            matrix(&self.cov_rot_rad2),
            matrix(&self.cov_trans_m2),
            matrix(&self.cov_rot_trans),
        )
    }
}
