//! The cell protocol, version 1: the messages a [`remote`](super::remote)
//! client and a [`serve`](super::serve) server (or the Python reference
//! server under `python/`) exchange. `docs/cell-protocol.md` is the prose;
//! `docs/cell-protocol.schema.json` is generated from these types
//! ([`json_schema`]).
//!
//! Newline-delimited JSON over TCP, one object per line. A request is
//! `{"id": N, "op": "…", "args": {…}}` and is answered by exactly one
//! `{"id": N, "ok": …, "now_s": T}` or `{"id": N, "error": {"kind": …},
//! "now_s": T}`, where the error is a [`CellError`]. `heartbeat` and
//! `cancel` carry no id and are never answered. Every quantity is SI and its
//! key names its unit; a pose is `{"xyz_m": [x, y, z], "quat_wxyz": [w, x,
//! y, z]}`; a point cloud is little-endian `f64` triples in base64.
//!
//! The wire types here are the protocol's own, not serde's view of the
//! library types: the conversions ([`Wire`]) keep every `f64` bit for bit
//! (a quaternion already of unit norm is not renormalised), so a run
//! through a served cell gives the trace an in-process run gives.

use super::description::CellDescription;
use super::*;
use schemars::JsonSchema;
use serde_json::Value;

/// The protocol version this build speaks.
pub const VERSION: u32 = 1;

/// The longest request line a server reads (bytes); a longer line is
/// answered with a protocol error and skipped.
pub const MAX_REQUEST_BYTES: usize = 1 << 20;

/// The longest reply line a client reads (bytes): a point cloud of a
/// megapixel camera at stride 1 is 24 MB of `f64` before base64.
pub const MAX_REPLY_BYTES: usize = 64 << 20;

/// The longest hello line (bytes): read before the token is checked, so
/// it is short.
pub const MAX_HELLO_BYTES: usize = 4096;

/// How the refusal of a second session begins.
pub const BUSY: &str = "busy:";

/// A pose: position (m) and unit quaternion (w, x, y, z).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// Position (m).
    pub xyz_m: [f64; 3],
    /// Orientation (w, x, y, z), unit norm.
    pub quat_wxyz: [f64; 4],
}

/// Conversion between a library type and its wire form; `from_wire`
/// validates what a peer sent.
pub trait Wire: Sized {
    /// The wire form.
    type On;
    /// To the wire.
    fn to_wire(&self) -> Self::On;
    /// From the wire; an error says which value is wrong.
    fn from_wire(on: &Self::On) -> Result<Self, String>;
}

fn finite(what: &str, values: &[f64]) -> Result<(), String> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(format!("{what} must be finite"))
    }
}

/// A unit vector from the wire: one of unit norm (to 1e-9) is taken bit
/// for bit, another is normalised, a zero one is an error.
fn unit(what: &str, v: [f64; 3]) -> Result<Unit<Vector3<f64>>, String> {
    finite(what, &v)?;
    let v = Vector3::from(v);
    let norm = v.norm();
    if norm < 1e-12 {
        return Err(format!("{what} must not be zero"));
    }
    Ok(if (norm - 1.0).abs() < 1e-9 {
        Unit::new_unchecked(v)
    } else {
        Unit::new_normalize(v)
    })
}

impl Wire for Isometry3<f64> {
    type On = Pose;

    fn to_wire(&self) -> Pose {
        let q = self.rotation.quaternion();
        let t = self.translation.vector;
        Pose {
            xyz_m: [t.x, t.y, t.z],
            quat_wxyz: [q.w, q.i, q.j, q.k],
        }
    }

    fn from_wire(on: &Pose) -> Result<Self, String> {
        finite("a pose", &on.xyz_m)?;
        finite("a pose", &on.quat_wxyz)?;
        let [w, x, y, z] = on.quat_wxyz;
        let q = nalgebra::Quaternion::new(w, x, y, z);
        let norm = q.norm();
        if norm < 1e-12 {
            return Err("a pose's quaternion must not be zero".to_string());
        }
        let rotation = if (norm - 1.0).abs() < 1e-9 {
            nalgebra::UnitQuaternion::new_unchecked(q)
        } else {
            nalgebra::UnitQuaternion::from_quaternion(q)
        };
        Ok(Isometry3::from_parts(
            nalgebra::Translation3::from(Vector3::from(on.xyz_m)),
            rotation,
        ))
    }
}

fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|i| [0, 1, 2].map(|j| m[(i, j)]))
}

fn matrix(what: &str, m: &[[f64; 3]; 3]) -> Result<Matrix3<f64>, String> {
    finite(what, m.as_flattened())?;
    Ok(Matrix3::from_fn(|i, j| m[i][j]))
}

/// A feature of a part on the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WireFeature {
    /// Its name.
    pub name: String,
    /// `pin` or `hole`.
    pub shape: WireShape,
    /// The centre of its base on the part's face (m, part frame).
    pub position_m: [f64; 3],
    /// Radius (m).
    pub radius_m: f64,
    /// Length of a pin or depth of a hole (m).
    pub length_m: f64,
}

/// Pin or hole.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum WireShape {
    /// A pin.
    Pin,
    /// A hole.
    Hole,
}

/// A part's known geometry on the wire: a box centred on its frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WirePart {
    /// Its name in the task.
    pub name: String,
    /// Full side lengths (m).
    pub size_m: [f64; 3],
    /// Clamped to the table.
    pub fixed: bool,
    /// Pins and holes.
    pub features: Vec<WireFeature>,
    /// A mesh part's closed surface in its frame; absent for a box.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mesh: Option<WireMesh>,
}

/// A closed, outward-oriented triangle mesh on the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WireMesh {
    /// The corners (m, part frame).
    pub vertices_m: Points,
    /// Three indices into the corners per triangle, counter-clockwise seen
    /// from outside.
    pub triangles: Vec<[u32; 3]>,
}

impl Wire for MeshGeometry {
    type On = WireMesh;

    fn to_wire(&self) -> WireMesh {
        let corners: Vec<Point3<f64>> = self.vertices.iter().map(|&v| Point3::from(v)).collect();
        WireMesh {
            vertices_m: corners.to_wire(),
            triangles: self.triangles.clone(),
        }
    }

    fn from_wire(on: &WireMesh) -> Result<Self, String> {
        let corners = Vec::<Point3<f64>>::from_wire(&on.vertices_m)
            .map_err(|e| format!("a mesh's corners: {e}"))?;
        if on.triangles.len() < 4 {
            return Err(format!(
                "a mesh has {} triangles; a closed one has at least 4",
                on.triangles.len()
            ));
        }
        if let Some(t) = on
            .triangles
            .iter()
            .find(|t| t.iter().any(|&i| i as usize >= corners.len()))
        {
            return Err(format!(
                "a mesh's triangle {t:?} names a corner beyond its {}",
                corners.len()
            ));
        }
        Ok(MeshGeometry {
            vertices: corners.into_iter().map(|p| p.coords).collect(),
            triangles: on.triangles.clone(),
        })
    }
}

impl Wire for PartGeometry {
    type On = WirePart;

    fn to_wire(&self) -> WirePart {
        WirePart {
            name: self.name.clone(),
            size_m: self.size.into(),
            fixed: self.fixed,
            features: self
                .features
                .iter()
                .map(|f| WireFeature {
                    name: f.name.clone(),
                    shape: match f.shape {
                        FeatureShape::Pin => WireShape::Pin,
                        FeatureShape::Hole => WireShape::Hole,
                    },
                    position_m: f.position.into(),
                    radius_m: f.radius,
                    length_m: f.length,
                })
                .collect(),
            mesh: self.mesh.as_ref().map(|m| m.to_wire()),
        }
    }

    fn from_wire(on: &WirePart) -> Result<Self, String> {
        finite("a part's size", &on.size_m)?;
        if on.size_m.iter().any(|&s| s <= 0.0) {
            return Err(format!("part `{}`: every side must be positive", on.name));
        }
        let mut features = Vec::new();
        for f in &on.features {
            finite("a feature", &f.position_m)?;
            finite("a feature", &[f.radius_m, f.length_m])?;
            features.push(FeatureGeometry {
                name: f.name.clone(),
                shape: match f.shape {
                    WireShape::Pin => FeatureShape::Pin,
                    WireShape::Hole => FeatureShape::Hole,
                },
                position: Vector3::from(f.position_m),
                radius: f.radius_m,
                length: f.length_m,
            });
        }
        Ok(PartGeometry {
            name: on.name.clone(),
            size: Vector3::from(on.size_m),
            fixed: on.fixed,
            features,
            mesh: match &on.mesh {
                Some(mesh) => Some(std::sync::Arc::new(
                    MeshGeometry::from_wire(mesh)
                        .map_err(|e| format!("part `{}`: {e}", on.name))?,
                )),
                None => None,
            },
        })
    }
}

/// Points in base64: little-endian `f64` x, y, z triples, `count` of them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Points {
    /// Always `f64le-xyz-base64`.
    pub encoding: String,
    /// How many points.
    pub count: usize,
    /// The standard base64 (RFC 4648, padded) of `24 · count` bytes.
    pub data: String,
}

/// The one encoding of [`Points`].
pub const POINTS_ENCODING: &str = "f64le-xyz-base64";

impl Wire for Vec<Point3<f64>> {
    type On = Points;

    fn to_wire(&self) -> Points {
        let mut bytes = Vec::with_capacity(self.len() * 24);
        for p in self {
            for c in [p.x, p.y, p.z] {
                bytes.extend_from_slice(&c.to_le_bytes());
            }
        }
        Points {
            encoding: POINTS_ENCODING.to_string(),
            count: self.len(),
            data: base64::encode(&bytes),
        }
    }

    fn from_wire(on: &Points) -> Result<Self, String> {
        if on.encoding != POINTS_ENCODING {
            return Err(format!(
                "points: unknown encoding `{}` (expected `{POINTS_ENCODING}`)",
                on.encoding
            ));
        }
        let bytes = base64::decode(&on.data)?;
        if bytes.len() != on.count.saturating_mul(24) {
            return Err(format!(
                "points: {} bytes for {} points (expected 24 per point)",
                bytes.len(),
                on.count
            ));
        }
        let value = |chunk: &[u8]| {
            let mut b = [0u8; 8];
            b.copy_from_slice(chunk);
            f64::from_le_bytes(b)
        };
        let points: Vec<Point3<f64>> = bytes
            .chunks_exact(24)
            .map(|c| Point3::new(value(&c[0..8]), value(&c[8..16]), value(&c[16..24])))
            .collect();
        if points
            .iter()
            .any(|p| !p.coords.iter().all(|v| v.is_finite()))
        {
            return Err("points must be finite".to_string());
        }
        Ok(points)
    }
}

/// A camera's intrinsics and their σ (px).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WireIntrinsics {
    /// fx, fy (px).
    pub focal_px: [f64; 2],
    /// cx, cy (px).
    pub principal_px: [f64; 2],
    /// σ of fx, fy (px).
    pub focal_sigma_px: [f64; 2],
    /// σ of cx, cy (px).
    pub principal_sigma_px: [f64; 2],
}

/// What a camera reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WireObservation {
    /// A pose estimate with the covariances of its left perturbations
    /// (camera axes).
    Pose {
        /// The part in the camera frame.
        camera_from_part: Pose,
        /// Rotation covariance (rad², row-major).
        cov_rot_rad2: [[f64; 3]; 3],
        /// Translation covariance (m², row-major).
        cov_trans_m2: [[f64; 3]; 3],
    },
    /// The points of the visible surfaces.
    PointCloud {
        /// Points in the camera frame (m).
        points_in_camera: Points,
        /// The intrinsic calibration and its uncertainty.
        intrinsics: WireIntrinsics,
        /// σ of the depth along the ray at 1 m (m).
        depth_sigma_m: f64,
    },
}

impl Wire for Observation {
    type On = WireObservation;

    fn to_wire(&self) -> WireObservation {
        match self {
            Observation::Pose {
                camera_from_part,
                cov_rot,
                cov_trans,
            } => WireObservation::Pose {
                camera_from_part: camera_from_part.to_wire(),
                cov_rot_rad2: rows(cov_rot),
                cov_trans_m2: rows(cov_trans),
            },
            Observation::PointCloud {
                points_in_camera,
                intrinsics,
                depth_sigma,
            } => WireObservation::PointCloud {
                points_in_camera: points_in_camera.to_wire(),
                intrinsics: WireIntrinsics {
                    focal_px: intrinsics.focal,
                    principal_px: intrinsics.principal,
                    focal_sigma_px: intrinsics.focal_sigma,
                    principal_sigma_px: intrinsics.principal_sigma,
                },
                depth_sigma_m: *depth_sigma,
            },
        }
    }

    fn from_wire(on: &WireObservation) -> Result<Self, String> {
        Ok(match on {
            WireObservation::Pose {
                camera_from_part,
                cov_rot_rad2,
                cov_trans_m2,
            } => Observation::Pose {
                camera_from_part: Isometry3::from_wire(camera_from_part)?,
                cov_rot: matrix("cov_rot_rad2", cov_rot_rad2)?,
                cov_trans: matrix("cov_trans_m2", cov_trans_m2)?,
            },
            WireObservation::PointCloud {
                points_in_camera,
                intrinsics,
                depth_sigma_m,
            } => {
                let i = intrinsics;
                finite("intrinsics", &[i.focal_px, i.principal_px].concat())?;
                finite("depth_sigma_m", &[*depth_sigma_m])?;
                Observation::PointCloud {
                    points_in_camera: Vec::from_wire(points_in_camera)?,
                    intrinsics: Intrinsics {
                        focal: i.focal_px,
                        principal: i.principal_px,
                        focal_sigma: i.focal_sigma_px,
                        principal_sigma: i.principal_sigma_px,
                    },
                    depth_sigma: *depth_sigma_m,
                }
            }
        })
    }
}

/// A hand-eye calibration station.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WireStation {
    /// The gripper in the base, as the robot reports it.
    pub base_from_gripper: Pose,
    /// The pattern in the camera frame.
    pub camera_from_pattern: Pose,
}

impl Wire for Station {
    type On = WireStation;

    fn to_wire(&self) -> WireStation {
        WireStation {
            base_from_gripper: self.base_from_gripper.to_wire(),
            camera_from_pattern: self.camera_from_pattern.to_wire(),
        }
    }

    fn from_wire(on: &WireStation) -> Result<Self, String> {
        Ok(Station {
            base_from_gripper: Isometry3::from_wire(&on.base_from_gripper)?,
            camera_from_pattern: Isometry3::from_wire(&on.camera_from_pattern)?,
        })
    }
}

/// When a motion stops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WireStop {
    /// The force along the motion (or press) axis exceeds this.
    ForceAbove {
        /// Threshold (N).
        newtons: f64,
    },
    /// The tool dropped this far along the press axis.
    DepthDrop {
        /// Drop (m).
        metres: f64,
    },
    /// The press force stayed in `[min_n, max_n]` for `hold_s`.
    ForceBand {
        /// Lower bound (N).
        min_n: f64,
        /// Upper bound (N).
        max_n: f64,
        /// How long (s).
        hold_s: f64,
    },
    /// The motion took this long.
    Timeout {
        /// Limit (s).
        seconds: f64,
    },
    /// Whichever comes first.
    Any {
        /// The conditions.
        of: Vec<WireStop>,
    },
}

impl Wire for StopCondition {
    type On = WireStop;

    fn to_wire(&self) -> WireStop {
        match self {
            StopCondition::ForceAbove { newtons } => WireStop::ForceAbove { newtons: *newtons },
            StopCondition::DepthDrop { metres } => WireStop::DepthDrop { metres: *metres },
            StopCondition::ForceBand { min, max, hold } => WireStop::ForceBand {
                min_n: *min,
                max_n: *max,
                hold_s: *hold,
            },
            StopCondition::Timeout { seconds } => WireStop::Timeout { seconds: *seconds },
            StopCondition::Any(all) => WireStop::Any {
                of: all.iter().map(Wire::to_wire).collect(),
            },
        }
    }

    fn from_wire(on: &WireStop) -> Result<Self, String> {
        Ok(match on {
            WireStop::ForceAbove { newtons } => {
                finite("a stop force", &[*newtons])?;
                StopCondition::ForceAbove { newtons: *newtons }
            }
            WireStop::DepthDrop { metres } => {
                finite("a stop depth", &[*metres])?;
                StopCondition::DepthDrop { metres: *metres }
            }
            WireStop::ForceBand {
                min_n,
                max_n,
                hold_s,
            } => {
                finite("a force band", &[*min_n, *max_n, *hold_s])?;
                StopCondition::ForceBand {
                    min: *min_n,
                    max: *max_n,
                    hold: *hold_s,
                }
            }
            WireStop::Timeout { seconds } => {
                finite("a timeout", &[*seconds])?;
                StopCondition::Timeout { seconds: *seconds }
            }
            WireStop::Any { of } => {
                StopCondition::Any(of.iter().map(Wire::from_wire).collect::<Result<_, _>>()?)
            }
        })
    }
}

/// A straight motion that stops on contact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WireGuardedMove {
    /// Direction of motion, base frame (unit).
    pub direction: [f64; 3],
    /// The farthest it may go (m).
    pub travel_m: f64,
    /// Speed (m/s).
    pub speed_m_s: f64,
    /// When to stop.
    pub stop: WireStop,
}

impl Wire for GuardedMove {
    type On = WireGuardedMove;

    fn to_wire(&self) -> WireGuardedMove {
        WireGuardedMove {
            direction: self.direction.into_inner().into(),
            travel_m: self.travel,
            speed_m_s: self.speed,
            stop: self.stop.to_wire(),
        }
    }

    fn from_wire(on: &WireGuardedMove) -> Result<Self, String> {
        finite("a guarded move", &[on.travel_m, on.speed_m_s])?;
        Ok(GuardedMove {
            direction: unit("a guarded move's direction", on.direction)?,
            travel: on.travel_m,
            speed: on.speed_m_s,
            stop: StopCondition::from_wire(&on.stop)?,
        })
    }
}

/// Force (N) and torque (N·m) at the wrist, tool frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WireWrench {
    /// Force (N).
    pub force_n: [f64; 3],
    /// Torque (N·m).
    pub torque_nm: [f64; 3],
}

impl Wire for Wrench {
    type On = WireWrench;

    fn to_wire(&self) -> WireWrench {
        WireWrench {
            force_n: self.force.into(),
            torque_nm: self.torque.into(),
        }
    }

    fn from_wire(on: &WireWrench) -> Result<Self, String> {
        finite("a wrench", &[on.force_n, on.torque_nm].concat())?;
        Ok(Wrench {
            force: on.force_n.into(),
            torque: on.torque_nm.into(),
        })
    }
}

/// What a guarded move found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WireGuardedOutcome {
    /// It stopped on a contact.
    Contact {
        /// Where the tool stopped.
        base_from_tool: Pose,
        /// The wrench when it stopped.
        wrench: WireWrench,
        /// How far it went (m).
        travelled_m: f64,
    },
    /// It went the whole travel without touching anything.
    NoContact {
        /// Where the tool stopped.
        base_from_tool: Pose,
    },
}

impl Wire for GuardedOutcome {
    type On = WireGuardedOutcome;

    fn to_wire(&self) -> WireGuardedOutcome {
        match self {
            GuardedOutcome::Contact {
                base_from_tool,
                wrench,
                travelled,
            } => WireGuardedOutcome::Contact {
                base_from_tool: base_from_tool.to_wire(),
                wrench: wrench.to_wire(),
                travelled_m: *travelled,
            },
            GuardedOutcome::NoContact { base_from_tool } => WireGuardedOutcome::NoContact {
                base_from_tool: base_from_tool.to_wire(),
            },
        }
    }

    fn from_wire(on: &WireGuardedOutcome) -> Result<Self, String> {
        Ok(match on {
            WireGuardedOutcome::Contact {
                base_from_tool,
                wrench,
                travelled_m,
            } => {
                finite("travelled_m", &[*travelled_m])?;
                GuardedOutcome::Contact {
                    base_from_tool: Isometry3::from_wire(base_from_tool)?,
                    wrench: Wrench::from_wire(wrench)?,
                    travelled: *travelled_m,
                }
            }
            WireGuardedOutcome::NoContact { base_from_tool } => GuardedOutcome::NoContact {
                base_from_tool: Isometry3::from_wire(base_from_tool)?,
            },
        })
    }
}

/// A path followed under force control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WirePath {
    /// Tool positions to pass, base frame (m).
    pub waypoints_m: Vec<[f64; 3]>,
    /// Path speed (m/s).
    pub speed_m_s: f64,
    /// Press force (N).
    pub press_force_n: f64,
    /// Press direction, base frame (unit).
    pub press_axis: [f64; 3],
}

impl Wire for CompliantPath {
    type On = WirePath;

    fn to_wire(&self) -> WirePath {
        WirePath {
            waypoints_m: self
                .waypoints_in_base
                .iter()
                .map(|p| p.coords.into())
                .collect(),
            speed_m_s: self.speed,
            press_force_n: self.press_force,
            press_axis: self.press_axis.into_inner().into(),
        }
    }

    fn from_wire(on: &WirePath) -> Result<Self, String> {
        finite("a path", on.waypoints_m.as_flattened())?;
        finite("a path", &[on.speed_m_s, on.press_force_n])?;
        Ok(CompliantPath {
            waypoints_in_base: on.waypoints_m.iter().map(|&p| Point3::from(p)).collect(),
            speed: on.speed_m_s,
            press_force: on.press_force_n,
            press_axis: unit("a path's press axis", on.press_axis)?,
        })
    }
}

/// Why a compliant path stopped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WireStopReason {
    /// The depth dropped.
    DepthDrop {
        /// The measured drop (m).
        metres: f64,
    },
    /// The force rose above the threshold.
    ForceAbove {
        /// The measured force (N).
        newtons: f64,
    },
    /// The force stayed in the band.
    ForceBand,
    /// Time ran out.
    Timeout {
        /// Elapsed (s).
        seconds: f64,
    },
}

/// What following a compliant path did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WirePathOutcome {
    /// A stop condition fired.
    Stopped {
        /// The waypoint being approached.
        at_index: usize,
        /// Where the tool was.
        base_from_tool: Pose,
        /// The wrench.
        wrench: WireWrench,
        /// Which condition.
        reason: WireStopReason,
    },
    /// The whole path was followed.
    Completed {
        /// Where the tool ended.
        base_from_tool: Pose,
    },
}

impl Wire for PathOutcome {
    type On = WirePathOutcome;

    fn to_wire(&self) -> WirePathOutcome {
        match self {
            PathOutcome::Stopped {
                at_index,
                base_from_tool,
                wrench,
                reason,
            } => WirePathOutcome::Stopped {
                at_index: *at_index,
                base_from_tool: base_from_tool.to_wire(),
                wrench: wrench.to_wire(),
                reason: match reason {
                    StopReason::DepthDrop { metres } => {
                        WireStopReason::DepthDrop { metres: *metres }
                    }
                    StopReason::ForceAbove { newtons } => {
                        WireStopReason::ForceAbove { newtons: *newtons }
                    }
                    StopReason::ForceBand => WireStopReason::ForceBand,
                    StopReason::Timeout { seconds } => {
                        WireStopReason::Timeout { seconds: *seconds }
                    }
                },
            },
            PathOutcome::Completed { base_from_tool } => WirePathOutcome::Completed {
                base_from_tool: base_from_tool.to_wire(),
            },
        }
    }

    fn from_wire(on: &WirePathOutcome) -> Result<Self, String> {
        Ok(match on {
            WirePathOutcome::Stopped {
                at_index,
                base_from_tool,
                wrench,
                reason,
            } => PathOutcome::Stopped {
                at_index: *at_index,
                base_from_tool: Isometry3::from_wire(base_from_tool)?,
                wrench: Wrench::from_wire(wrench)?,
                reason: match reason {
                    WireStopReason::DepthDrop { metres } => {
                        StopReason::DepthDrop { metres: *metres }
                    }
                    WireStopReason::ForceAbove { newtons } => {
                        StopReason::ForceAbove { newtons: *newtons }
                    }
                    WireStopReason::ForceBand => StopReason::ForceBand,
                    WireStopReason::Timeout { seconds } => {
                        StopReason::Timeout { seconds: *seconds }
                    }
                },
            },
            WirePathOutcome::Completed { base_from_tool } => PathOutcome::Completed {
                base_from_tool: Isometry3::from_wire(base_from_tool)?,
            },
        })
    }
}

/// What closing the gripper did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WireGrip {
    /// The fingers stopped on a part.
    Holding {
        /// Finger width (m).
        width_m: f64,
    },
    /// The fingers closed on nothing.
    Empty {
        /// Finger width (m).
        width_m: f64,
    },
}

impl Wire for GripOutcome {
    type On = WireGrip;

    fn to_wire(&self) -> WireGrip {
        match *self {
            GripOutcome::Holding { width } => WireGrip::Holding { width_m: width },
            GripOutcome::Empty { width } => WireGrip::Empty { width_m: width },
        }
    }

    fn from_wire(on: &WireGrip) -> Result<Self, String> {
        Ok(match *on {
            WireGrip::Holding { width_m } => {
                finite("width_m", &[width_m])?;
                GripOutcome::Holding { width: width_m }
            }
            WireGrip::Empty { width_m } => {
                finite("width_m", &[width_m])?;
                GripOutcome::Empty { width: width_m }
            }
        })
    }
}

/// Which ground truth a `truth` request asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TruthOf {
    /// A part's true pose in the base frame.
    PartInBase,
    /// A held part's true pose in the gripper frame.
    PartInGripper,
    /// A camera's true pose in the base frame.
    CameraInBase,
}

/// The first message of a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Hello {
    /// The protocol version the client speaks ([`VERSION`]).
    pub protocol: u32,
    /// The shared secret (the token file's content, trimmed); empty when
    /// the server has none.
    #[serde(default)]
    pub token: String,
    /// Who is asking, for the server's log.
    #[serde(default)]
    pub client: String,
    /// The run's seed: a simulated server started without `--seed` draws
    /// this session's world from it; hardware ignores it.
    #[serde(default)]
    pub seed: Option<u64>,
}

/// The requests, with their arguments (`{"op": …, "args": {…}}`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(
    tag = "op",
    content = "args",
    rename_all = "snake_case",
    deny_unknown_fields
)]
pub enum Op {
    /// Opens the session; must be the first line.
    Hello(Hello),
    /// Renews the session's lease; never answered.
    Heartbeat,
    /// Stops the request with this id (it answers `cancelled`); never
    /// answered itself.
    Cancel {
        /// The request to stop.
        id: u64,
    },
    /// [`Cell::prepare`]
    Prepare {
        /// The task's parts.
        parts: Vec<WirePart>,
    },
    /// [`Cell::observe`]
    Observe {
        /// The camera.
        camera: String,
        /// The part.
        part: WirePart,
        /// Where the part is believed to be (base frame).
        #[serde(default)]
        hint: Option<Pose>,
    },
    /// [`Cell::calibration_stations`]
    CalibrationStations {
        /// The camera.
        camera: String,
        /// How many stations.
        n: usize,
    },
    /// [`Cell::move_to`]
    MoveTo {
        /// The goal.
        base_from_tool: Pose,
        /// Speed (m/s).
        speed_m_s: f64,
    },
    /// [`Cell::guarded_move`]
    GuardedMove {
        /// The motion.
        motion: WireGuardedMove,
    },
    /// [`Cell::follow_compliant`]
    FollowCompliant {
        /// The path.
        path: WirePath,
        /// When to stop.
        stop: WireStop,
    },
    /// [`Cell::tool_pose`]
    ToolPose,
    /// [`Cell::open_gripper`]
    OpenGripper {
        /// Width (m).
        width_m: f64,
    },
    /// [`Cell::close_gripper`]
    CloseGripper {
        /// Speed (m/s).
        speed_m_s: f64,
        /// Force (N).
        force_n: f64,
    },
    /// [`Cell::deploy_probe`]
    DeployProbe {
        /// Deployed or stowed.
        deployed: bool,
    },
    /// [`Cell::extremes`]: what the cell measured of the session's
    /// motions (largest contact force, tool speed, search excursion), or
    /// null.
    Extremes,
    /// [`GroundTruth`], answered only by a server started to serve it.
    Truth {
        /// What.
        of: TruthOf,
        /// The part or camera.
        name: String,
    },
}

impl Op {
    /// The op's name on the wire.
    pub fn name(&self) -> &'static str {
        match self {
            Op::Hello(_) => "hello",
            Op::Heartbeat => "heartbeat",
            Op::Cancel { .. } => "cancel",
            Op::Prepare { .. } => "prepare",
            Op::Observe { .. } => "observe",
            Op::CalibrationStations { .. } => "calibration_stations",
            Op::MoveTo { .. } => "move_to",
            Op::GuardedMove { .. } => "guarded_move",
            Op::FollowCompliant { .. } => "follow_compliant",
            Op::ToolPose => "tool_pose",
            Op::OpenGripper { .. } => "open_gripper",
            Op::CloseGripper { .. } => "close_gripper",
            Op::DeployProbe { .. } => "deploy_probe",
            Op::Extremes => "extremes",
            Op::Truth { .. } => "truth",
        }
    }

    /// Every op name, in the order of the documentation.
    pub const NAMES: [&'static str; 15] = [
        "hello",
        "heartbeat",
        "cancel",
        "prepare",
        "observe",
        "calibration_stations",
        "move_to",
        "guarded_move",
        "follow_compliant",
        "tool_pose",
        "open_gripper",
        "close_gripper",
        "deploy_probe",
        "extremes",
        "truth",
    ];
}

/// A request line: an op with its id (none for `heartbeat` and `cancel`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Request<'a> {
    /// The id its reply carries.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub id: Option<u64>,
    /// The op and its arguments.
    #[serde(flatten)]
    pub op: &'a Op,
}

/// Reads a request line: its id (when it has one that can be read) and
/// the op, or a message saying what is wrong with it.
pub fn parse_request(line: &str) -> (Option<u64>, Result<Op, String>) {
    let value: Value = match serde_json::from_str(line) {
        Ok(value) => value,
        Err(error) => return (None, Err(format!("not a JSON object: {error}"))),
    };
    let Value::Object(mut object) = value else {
        return (None, Err("a request is a JSON object".to_string()));
    };
    let id = match object.remove("id") {
        None | Some(Value::Null) => None,
        Some(Value::Number(n)) if n.as_u64().is_some() => n.as_u64(),
        Some(other) => {
            return (
                None,
                Err(format!("`id` must be a whole number, found {other}")),
            );
        }
    };
    let op = match object.get("op") {
        Some(Value::String(op)) => op.clone(),
        Some(_) => return (id, Err("`op` must be a string".to_string())),
        None => return (id, Err("a request needs an `op`".to_string())),
    };
    if !Op::NAMES.contains(&op.as_str()) {
        return (
            id,
            Err(format!(
                "unknown op `{op}` (protocol {VERSION} has: {})",
                Op::NAMES.join(", ")
            )),
        );
    }
    let parsed = serde_json::from_value::<Op>(Value::Object(object))
        .map_err(|error| format!("`{op}`: {error}"));
    match (&parsed, id) {
        (Ok(Op::Heartbeat | Op::Cancel { .. }), _) | (Err(_), _) | (_, Some(_)) => (id, parsed),
        (Ok(_), None) => (None, Err(format!("`{op}` needs an `id`"))),
    }
}

/// What a server offers, sent in answer to `hello`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Capabilities {
    /// The cameras, by name.
    pub cameras: Vec<String>,
    /// A gripper.
    pub gripper: bool,
    /// A touch probe.
    pub probe: bool,
    /// The limits the server enforces itself.
    pub limits: WireLimits,
    /// The rate at which the server checks stop conditions (Hz).
    pub control_rate_hz: f64,
    /// σ of the force sensor's noise (N).
    pub force_sigma_n: f64,
    /// `simulated`: `now_s` advances only with calls; `wall`: it is the
    /// server's clock and runs between them.
    pub clock: Clock,
    /// Whether `truth` is answered.
    pub truth: bool,
    /// How often the client must send `heartbeat` (ms).
    pub heartbeat_ms: u64,
    /// Motions stop this long after the last message (ms).
    pub lease_ms: u64,
    /// The longest request line read (bytes).
    pub max_request_bytes: usize,
}

/// The server's limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WireLimits {
    /// The largest force a motion may command (N).
    pub max_force_n: f64,
    /// The fastest tool speed (m/s).
    pub max_speed_m_s: f64,
    /// The largest search radius (m).
    pub max_search_radius_m: f64,
}

/// How a server's clock runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Clock {
    /// Simulated time: it advances only during calls.
    Simulated,
    /// Wall time.
    Wall,
}

/// The answer to `hello`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Welcome {
    /// The protocol version the server speaks.
    pub protocol: u32,
    /// The server's name and version.
    pub server: String,
    /// This session's number (from 1).
    pub session: u64,
    /// What the server offers.
    pub capabilities: Capabilities,
    /// The cell's facts, as a cell description (`tasks/cells/*.toml` in
    /// JSON): the task is checked, and the estimators modelled, against
    /// these. A simulated cell's true placements are not among them.
    pub cell: CellDescription,
}

/// A reply line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Reply {
    /// The request's id; none when the request's id could not be read.
    pub id: Option<u64>,
    /// The answer, whose shape the op's documentation gives.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ok: Option<Value>,
    /// Or the error.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<CellError>,
    /// The cell clock when the answer was sent (s).
    #[serde(default)]
    pub now_s: f64,
}

impl Reply {
    /// A reply line for `result`, newline included.
    pub fn line(id: Option<u64>, result: Result<Value, CellError>, now_s: f64) -> String {
        let (ok, error) = match result {
            Ok(value) => (Some(value), None),
            Err(error) => (None, Some(error)),
        };
        let reply = Reply {
            id,
            ok,
            error,
            now_s,
        };
        let mut line = serde_json::to_string(&reply).unwrap_or_else(|_| {
            r#"{"id":null,"error":{"kind":"protocol","message":"unserialisable reply"}}"#
                .to_string()
        });
        line.push('\n');
        line
    }
}

/// The JSON Schema of every message: each op's `args` and the shape of
/// its `ok`, the reply, the hello's answer and the error
/// (`docs/cell-protocol.schema.json`).
pub fn json_schema() -> String {
    use schemars::schema_for;
    let ok = serde_json::json!({
        "hello": schema_for!(Welcome),
        "prepare": {"type": "null"},
        "observe": schema_for!(WireObservation),
        "calibration_stations": schema_for!(Vec<WireStation>),
        "move_to": {"type": "null"},
        "guarded_move": schema_for!(WireGuardedOutcome),
        "follow_compliant": schema_for!(WirePathOutcome),
        "tool_pose": schema_for!(Pose),
        "open_gripper": {"type": "null"},
        "close_gripper": schema_for!(WireGrip),
        "deploy_probe": {"type": "null"},
        "extremes": schema_for!(Option<super::Extremes>),
        "truth": schema_for!(Option<Pose>),
    });
    let document = serde_json::json!({
        "$comment": "generated by `sigmatask schema --protocol`; do not edit",
        "protocol": VERSION,
        "request": schema_for!(Op),
        "reply": schema_for!(Reply),
        "ok": ok,
        "error": schema_for!(CellError),
    });
    serde_json::to_string_pretty(&document).unwrap_or_default() + "\n"
}

/// Why a line could not be read.
#[derive(Debug)]
pub enum LineError {
    /// The peer closed the connection.
    Eof,
    /// The line was longer than allowed; it was skipped up to its newline.
    TooLong {
        /// The limit (bytes).
        limit: usize,
    },
    /// The line is not UTF-8.
    NotUtf8,
    /// The read failed or timed out (`WouldBlock`, `TimedOut`: try again;
    /// what was read so far is kept).
    Io(std::io::Error),
}

/// Reads newline-terminated lines of bounded length from a stream that may
/// time out: a timeout loses nothing, an overlong line is skipped whole.
#[derive(Debug)]
pub struct LineReader<R> {
    inner: R,
    buffer: Vec<u8>,
    scanned: usize,
    skipping: bool,
}

impl<R: std::io::Read> LineReader<R> {
    /// Reads from `inner`.
    pub fn new(inner: R) -> LineReader<R> {
        LineReader {
            inner,
            buffer: Vec::new(),
            scanned: 0,
            skipping: false,
        }
    }

    /// The next line, without its `\n` (or `\r\n`), at most `limit` bytes.
    ///
    /// ```
    /// use sigmatask::cell::protocol::{LineError, LineReader};
    /// let mut lines = LineReader::new(&b"ok\r\ntoo long\nnext\n"[..]);
    /// assert_eq!(lines.read_line(4).unwrap(), "ok");
    /// assert!(matches!(lines.read_line(4), Err(LineError::TooLong { limit: 4 })));
    /// assert_eq!(lines.read_line(4).unwrap(), "next");
    /// assert!(matches!(lines.read_line(4), Err(LineError::Eof)));
    /// ```
    pub fn read_line(&mut self, limit: usize) -> Result<String, LineError> {
        loop {
            if let Some(at) = self.buffer[self.scanned..].iter().position(|&b| b == b'\n') {
                let end = self.scanned + at;
                let mut line: Vec<u8> = self.buffer.drain(..=end).collect();
                self.scanned = 0;
                line.pop();
                if line.last() == Some(&b'\r') {
                    line.pop();
                }
                if std::mem::take(&mut self.skipping) || line.len() > limit {
                    return Err(LineError::TooLong { limit });
                }
                return String::from_utf8(line).map_err(|_| LineError::NotUtf8);
            }
            self.scanned = self.buffer.len();
            if self.buffer.len() > limit {
                self.buffer.clear();
                self.scanned = 0;
                self.skipping = true;
            }
            let mut chunk = [0u8; 1 << 16];
            match self.inner.read(&mut chunk) {
                Ok(0) => return Err(LineError::Eof),
                Ok(n) => self.buffer.extend_from_slice(&chunk[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(LineError::Io(e)),
            }
        }
    }

    /// The stream.
    pub fn get_ref(&self) -> &R {
        &self.inner
    }
}

/// True when an I/O error is a read timeout, not a failure.
pub fn timed_out(error: &std::io::Error) -> bool {
    matches!(
        error.kind(),
        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
    )
}

/// Compares a presented token with the expected one in time that depends
/// only on the expected token's length, not on where they differ.
///
/// ```
/// use sigmatask::cell::protocol::same_token;
/// assert!(same_token(b"s3cret", b"s3cret"));
/// assert!(!same_token(b"s3cret", b"s3creT"));
/// assert!(!same_token(b"s3cret", b"s3cre"));
/// assert!(!same_token(b"s3cret", b"s3crets"));
/// ```
pub fn same_token(expected: &[u8], presented: &[u8]) -> bool {
    let mut difference = u8::from(expected.len() != presented.len());
    for (i, &e) in expected.iter().enumerate() {
        difference |= e ^ presented.get(i).copied().unwrap_or(!e);
    }
    std::hint::black_box(difference) == 0
}

/// Standard base64 (RFC 4648 with padding), for point clouds.
pub mod base64 {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

    /// Encodes bytes.
    ///
    /// ```
    /// use sigmatask::cell::protocol::base64;
    /// assert_eq!(base64::encode(b"sigma"), "c2lnbWE=");
    /// assert_eq!(base64::decode("c2lnbWE=").unwrap(), b"sigma");
    /// ```
    pub fn encode(bytes: &[u8]) -> String {
        let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
        for chunk in bytes.chunks(3) {
            let b = [
                chunk[0],
                chunk.get(1).copied().unwrap_or(0),
                chunk.get(2).copied().unwrap_or(0),
            ];
            let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
            for i in 0..4 {
                if i <= chunk.len() {
                    out.push(ALPHABET[((n >> (18 - 6 * i)) & 63) as usize] as char);
                } else {
                    out.push('=');
                }
            }
        }
        out
    }

    /// Decodes padded standard base64; an error says where it is wrong.
    pub fn decode(text: &str) -> Result<Vec<u8>, String> {
        let bytes = text.as_bytes();
        if bytes.len() % 4 != 0 {
            return Err(format!(
                "base64: length {} is not a multiple of 4",
                bytes.len()
            ));
        }
        let value = |c: u8, at: usize| -> Result<u32, String> {
            match c {
                b'A'..=b'Z' => Ok(u32::from(c - b'A')),
                b'a'..=b'z' => Ok(u32::from(c - b'a') + 26),
                b'0'..=b'9' => Ok(u32::from(c - b'0') + 52),
                b'+' => Ok(62),
                b'/' => Ok(63),
                _ => Err(format!("base64: invalid character at {at}")),
            }
        };
        let mut out = Vec::with_capacity(bytes.len() / 4 * 3);
        let quads = bytes.len() / 4;
        for (q, quad) in bytes.chunks(4).enumerate() {
            let last = q + 1 == quads;
            let pad = quad.iter().rev().take_while(|&&c| c == b'=').count();
            if pad > 2 || (pad > 0 && !last) {
                return Err(format!("base64: misplaced padding at {}", q * 4));
            }
            let mut n = 0u32;
            for (i, &c) in quad.iter().enumerate() {
                let v = if i >= 4 - pad {
                    0
                } else {
                    value(c, q * 4 + i)?
                };
                n = (n << 6) | v;
            }
            let decoded = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
            out.extend_from_slice(&decoded[..3 - pad]);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn base64_round_trips(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
            prop_assert_eq!(base64::decode(&base64::encode(&bytes)).unwrap(), bytes);
        }

        #[test]
        fn poses_cross_the_wire_bit_for_bit(
            xyz in proptest::array::uniform3(-2.0f64..2.0),
            axis in proptest::array::uniform3(-1.0f64..1.0),
        ) {
            let pose = Isometry3::new(Vector3::from(xyz), Vector3::from(axis));
            let line = serde_json::to_string(&pose.to_wire()).unwrap();
            let back = Isometry3::from_wire(&serde_json::from_str(&line).unwrap()).unwrap();
            prop_assert_eq!(back, pose);
        }
    }

    #[test]
    fn a_point_cloud_crosses_the_wire_bit_for_bit() {
        let points = vec![
            Point3::new(0.1, -0.2, 1.0 / 3.0),
            Point3::new(1e-300, 5.0, -7.25),
        ];
        let line = serde_json::to_string(&points.to_wire()).unwrap();
        let back = Vec::<Point3<f64>>::from_wire(&serde_json::from_str(&line).unwrap()).unwrap();
        assert_eq!(back, points);
        let mut short = points.to_wire();
        short.count = 3;
        assert!(
            Vec::<Point3<f64>>::from_wire(&short)
                .unwrap_err()
                .contains("24 per point")
        );
    }

    #[test]
    fn a_mesh_part_crosses_the_wire_and_a_box_part_keeps_its_old_form() {
        let tetrahedron = MeshGeometry {
            vertices: vec![
                Vector3::zeros(),
                Vector3::new(0.01, 0.0, 0.0),
                Vector3::new(0.0, 0.01, 0.0),
                Vector3::new(0.0, 0.0, 1.0 / 300.0),
            ],
            triangles: vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]],
        };
        let part = PartGeometry {
            name: "t".into(),
            size: Vector3::new(0.01, 0.01, 1.0 / 300.0),
            fixed: false,
            features: Vec::new(),
            mesh: Some(std::sync::Arc::new(tetrahedron)),
        };
        let line = serde_json::to_string(&part.to_wire()).unwrap();
        let back = PartGeometry::from_wire(&serde_json::from_str(&line).unwrap()).unwrap();
        assert_eq!(back, part);
        let boxed = PartGeometry {
            mesh: None,
            ..part.clone()
        };
        let line = serde_json::to_string(&boxed.to_wire()).unwrap();
        assert!(!line.contains("mesh"), "{line}");
        let mut wrong = part.to_wire();
        if let Some(mesh) = &mut wrong.mesh {
            mesh.triangles[2] = [1, 2, 4];
        }
        let error = PartGeometry::from_wire(&wrong).unwrap_err();
        assert!(
            error.contains("part `t`") && error.contains("beyond its 4"),
            "{error}"
        );
    }

    #[test]
    fn requests_read_with_their_ids_and_clear_errors() {
        let (id, op) =
            parse_request(r#"{"id": 7, "op": "open_gripper", "args": {"width_m": 0.08}}"#);
        assert_eq!((id, op), (Some(7), Ok(Op::OpenGripper { width_m: 0.08 })));
        let (id, op) = parse_request(r#"{"id": 3, "op": "tool_pose"}"#);
        assert_eq!((id, op), (Some(3), Ok(Op::ToolPose)));
        let (_, op) = parse_request(r#"{"op": "heartbeat"}"#);
        assert_eq!(op, Ok(Op::Heartbeat));
        let (id, op) = parse_request(r#"{"id": 4, "op": "fly"}"#);
        assert_eq!(id, Some(4));
        assert!(op.unwrap_err().starts_with("unknown op `fly`"));
        let (_, op) = parse_request(r#"{"id": 5, "op": "move_to", "args": {"speed_m_s": 1}}"#);
        assert!(op.unwrap_err().contains("base_from_tool"));
        let (_, op) = parse_request(r#"{"op": "tool_pose"}"#);
        assert_eq!(op, Err("`tool_pose` needs an `id`".to_string()));
        let (_, op) = parse_request("[1, 2]");
        assert!(op.is_err());
    }

    #[test]
    fn a_request_line_is_id_op_args() {
        let op = Op::OpenGripper { width_m: 0.05 };
        let line = serde_json::to_string(&Request {
            id: Some(2),
            op: &op,
        })
        .unwrap();
        assert_eq!(
            line,
            r#"{"id":2,"op":"open_gripper","args":{"width_m":0.05}}"#
        );
        assert_eq!(parse_request(&line), (Some(2), Ok(op)));
        let line = serde_json::to_string(&Request {
            id: None,
            op: &Op::Heartbeat,
        })
        .unwrap();
        assert_eq!(line, r#"{"op":"heartbeat"}"#);
    }

    #[test]
    fn every_op_has_a_name_on_the_list() {
        let ops = [
            Op::Heartbeat,
            Op::ToolPose,
            Op::Cancel { id: 1 },
            Op::DeployProbe { deployed: true },
        ];
        for op in ops {
            assert!(Op::NAMES.contains(&op.name()));
            let json = serde_json::to_value(&op).unwrap();
            assert_eq!(json["op"], op.name());
        }
    }
}
