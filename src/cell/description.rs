//! Cell descriptions: TOML files (`tasks/cells/*.toml`) that say what a cell
//! has. All numbers are SI, and every key names its unit (`max_opening_m`).
//! A pose is `{ xyz_m = [x, y, z], quat_wxyz = [w, x, y, z] }`. Unknown keys
//! are errors, so a typo never silently falls back to a default.
//!
//! ```toml
//! name = "Denso VS060 cell"
//! kind = "sim"                      # sim | scripted | hardware
//!
//! [robot]
//! position_sigma_m = 0.0003
//!
//! [gripper]
//! max_opening_m = 0.085
//!
//! [[camera]]
//! name = "camera"
//! base_from_camera = { xyz_m = [0.9, 0.0, 0.7], quat_wxyz = [0.0, 0.3827, 0.9239, 0.0] }
//! sigma_rot_rad = [0.002, 0.002, 0.002]
//! sigma_trans_m = [0.001, 0.001, 0.001]
//! ```

use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A pose as written in a description.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PoseDescription {
    /// Position (m).
    pub xyz_m: [f64; 3],
    /// Orientation as a unit quaternion (w, x, y, z); normalised on load.
    pub quat_wxyz: [f64; 4],
}

impl PoseDescription {
    /// The pose as an isometry.
    ///
    /// ```
    /// use sigmatask::cell::description::PoseDescription;
    /// let pose = PoseDescription { xyz_m: [1.0, 0.0, 0.0], quat_wxyz: [2.0, 0.0, 0.0, 0.0] };
    /// assert_eq!(pose.isometry().translation.x, 1.0);
    /// assert_eq!(pose.isometry().rotation.w, 1.0);
    /// ```
    pub fn isometry(&self) -> Isometry3<f64> {
        let [w, x, y, z] = self.quat_wxyz;
        Isometry3::from_parts(
            Translation3::new(self.xyz_m[0], self.xyz_m[1], self.xyz_m[2]),
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
        )
    }

    /// The description of an isometry.
    pub fn from_isometry(pose: &Isometry3<f64>) -> PoseDescription {
        let q = pose.rotation.quaternion();
        PoseDescription {
            xyz_m: [pose.translation.x, pose.translation.y, pose.translation.z],
            quat_wxyz: [q.w, q.i, q.j, q.k],
        }
    }
}

/// What kind of cell a description is for.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum CellKind {
    /// The built-in physically simulated cell.
    #[default]
    Sim,
    /// A cell that replays a script of measurements (`script = "file.json"`).
    Scripted,
    /// Real hardware, through an integrator's implementation of the trait.
    Hardware,
    /// A cell another process serves over the cell protocol
    /// (`docs/cell-protocol.md`): the file gives `address` and
    /// `token_file`; the facts come from the server's answer to `hello`.
    Remote,
}

/// A remote cell's file: where its server listens and the token to show
/// it. Nothing else: the cell's facts come from the server.
///
/// ```toml
/// name = "UR5e cell"        # optional: the server's name otherwise
/// kind = "remote"
/// address = "127.0.0.1:7070"
/// token_file = "cell.token" # relative to this file; optional on loopback
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RemoteDescription {
    /// A name for messages, instead of the server's.
    #[serde(default)]
    pub name: Option<String>,
    /// Always `remote`.
    pub kind: CellKind,
    /// `HOST:PORT` of the server.
    pub address: String,
    /// The file holding the session token (resolved against the cell
    /// file's folder on load).
    #[serde(default)]
    pub token_file: Option<PathBuf>,
    /// How long to wait for the connection and the hello (s).
    #[serde(default = "default_connect_timeout")]
    pub connect_timeout_s: f64,
}

fn default_connect_timeout() -> f64 {
    5.0
}

impl RemoteDescription {
    /// The token, read from the token file (trimmed); empty without one.
    pub fn token(&self) -> Result<String, String> {
        match &self.token_file {
            None => Ok(String::new()),
            Some(path) => std::fs::read_to_string(path)
                .map(|t| t.trim().to_string())
                .map_err(|e| format!("cannot read the token file {}: {e}", path.display())),
        }
    }
}

/// A cell file: a description of a cell this process opens, or the
/// address of one another process serves.
#[derive(Debug, Clone, PartialEq)]
pub enum CellFile {
    /// A cell described in full (sim, scripted, hardware).
    Local(Box<CellDescription>),
    /// A served cell.
    Remote(RemoteDescription),
}

/// The robot arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotDescription {
    /// σ of the arm's absolute positioning error, each axis (m): how far
    /// a pose it reports is from the world's. The cameras (through the
    /// hand-eye calibration, whose stations carry it) and the table (a
    /// survey with the probe) are stated in the arm's own frame, where it
    /// cancels: from one pose to the next the arm is off by its
    /// repeatability.
    pub position_sigma_m: f64,
    /// σ of the orientation error of the tool, each axis (rad).
    #[serde(default)]
    pub orientation_sigma_rad: f64,
    /// σ of the arm's repeatability, each axis (m): where it stands or
    /// reads itself at a pose, in its own frame. A touch reads it, and the
    /// executor's chains (grasp, insert, release) allow it.
    #[serde(default = "default_repeatability")]
    pub repeatability_m: f64,
    /// How long the arm rests around a motion (s): before each motion, while
    /// the force sensor is tared at rest, and again after each free move,
    /// while the arm settles on its target. A search's predicted time counts
    /// it; a simulated cell rests this long (to its step).
    #[serde(default = "default_settle")]
    pub settle_s: f64,
}

fn default_repeatability() -> f64 {
    1e-5
}

fn default_settle() -> f64 {
    0.1
}

/// The table the parts stand on: a level plane at `height_m` in the base,
/// known to `sigma_height_m` at `centre_xy_m` and to `sigma_tilt_rad` in
/// each tilt. A part standing on it has its height and its two tilts set by
/// this knowledge, not the camera's (`locate` fuses them); a simulated cell
/// draws the table's true height and tilts from these σ in each run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TableDescription {
    /// The height of its top in the base at `centre_xy_m` (m).
    #[serde(default)]
    pub height_m: f64,
    /// Where the height is stated (m); the tilts pivot about it.
    #[serde(default = "default_table_centre")]
    pub centre_xy_m: [f64; 2],
    /// σ of the height at the centre (m).
    pub sigma_height_m: f64,
    /// σ of each of its two tilts (rad).
    pub sigma_tilt_rad: f64,
}

fn default_table_centre() -> [f64; 2] {
    [0.5, 0.0]
}

impl TableDescription {
    /// The height of the top at `xy` under the nominal (level) plane, with
    /// its σ there: the height's and the tilts' lever arm (m).
    pub fn height_at(&self, xy: [f64; 2]) -> (f64, f64) {
        let lever2 = (xy[0] - self.centre_xy_m[0]).powi(2) + (xy[1] - self.centre_xy_m[1]).powi(2);
        (
            self.height_m,
            (self.sigma_height_m.powi(2) + self.sigma_tilt_rad.powi(2) * lever2).sqrt(),
        )
    }
}

/// The touch probe: a ball-tipped stylus the end-effector carries along
/// its z axis, deployed for `touch localize`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ProbeDescription {
    /// The tip ball's radius (m).
    #[serde(default = "default_tip_radius")]
    pub tip_radius_m: f64,
    /// The tip centre's distance from the TCP along the tool's z (m).
    #[serde(default = "default_tip_offset")]
    pub tip_offset_m: f64,
    /// How far the tip centre reaches below the hand's lowest point (m).
    #[serde(default = "default_reach")]
    pub reach_m: f64,
    /// σ of a touch's position along the surface normal, everything
    /// included (repeatability, detection, the part's form error) (m).
    #[serde(default = "default_touch_sigma")]
    pub position_sigma_m: f64,
    /// σ of how far a part that is not clamped to the table moves under
    /// one touch (m): added to `position_sigma_m` (in quadrature) for such a
    /// part. The default is the sim's: the free prism of
    /// `tests/data/exec/touch_mesh.task` slides 18 µm (x) and 13 µm (y) rms
    /// in its own frame over six touches (100 seeds), about 6 µm a touch.
    #[serde(default = "default_free_part_sigma")]
    pub free_part_sigma_m: f64,
    /// σ of the contact normal read from the force's direction (rad).
    #[serde(default = "default_normal_sigma")]
    pub normal_sigma_rad: f64,
    /// The force rise that is a contact (N).
    #[serde(default = "default_trigger")]
    pub trigger_force_n: f64,
    /// Approach speed (m/s).
    #[serde(default = "default_touch_speed")]
    pub speed_m_s: f64,
    /// Friction between the tip and a part (the sim's physics).
    #[serde(default = "default_tip_friction")]
    pub tip_friction: f64,
}

fn default_tip_radius() -> f64 {
    0.003
}
fn default_tip_offset() -> f64 {
    0.13
}
fn default_reach() -> f64 {
    0.12
}
fn default_touch_sigma() -> f64 {
    10e-6
}
fn default_free_part_sigma() -> f64 {
    6e-6
}
fn default_normal_sigma() -> f64 {
    0.1
}
fn default_trigger() -> f64 {
    0.4
}
fn default_touch_speed() -> f64 {
    0.005
}
fn default_tip_friction() -> f64 {
    0.1
}

impl Default for ProbeDescription {
    fn default() -> ProbeDescription {
        ProbeDescription {
            tip_radius_m: default_tip_radius(),
            tip_offset_m: default_tip_offset(),
            reach_m: default_reach(),
            position_sigma_m: default_touch_sigma(),
            free_part_sigma_m: default_free_part_sigma(),
            normal_sigma_rad: default_normal_sigma(),
            trigger_force_n: default_trigger(),
            speed_m_s: default_touch_speed(),
            tip_friction: default_tip_friction(),
        }
    }
}

/// The parallel-jaw gripper.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GripperDescription {
    /// The widest opening of the fingers (m).
    pub max_opening_m: f64,
    /// The weakest grip force (N).
    #[serde(default = "default_min_force")]
    pub min_force_n: f64,
    /// The strongest grip force (N).
    #[serde(default = "default_max_force")]
    pub max_force_n: f64,
    /// σ of the finger-width reading (m).
    #[serde(default = "default_width_sigma")]
    pub width_sigma_m: f64,
    /// Width of a pad's face along the jaws (m); the pads are square. What
    /// the grasp model assumes (the sim cell's pads are 20 mm).
    #[serde(default = "default_pad_width")]
    pub pad_width_m: f64,
    /// Friction between the pads and a part, as the grasp model assumes it
    /// (the sim cell's physics uses `[sim] pad_friction`).
    #[serde(default = "default_pad_friction")]
    pub pad_friction: f64,
    /// σ of the lean a squeeze leaves a part standing between the jaws
    /// (rad): its tilt towards a pad, about the jaws' axis, once both pads
    /// hold it. The jaws stand the part up (what it leaned before is gone)
    /// and their pads' give under the grip sets what is left, so this is
    /// the gripper's to state. Default 1 mrad, measured in the sim cell
    /// (the figures are in `cell/description.rs`).
    #[serde(default = "default_squeeze_lean_sigma")]
    pub squeeze_lean_sigma_rad: f64,
    /// σ of where a held part sits along the pads (the gripper's z, m)
    /// once the squeeze has settled and the arm moves it, against where the
    /// hand stood at the squeeze: the pads give and the part creeps in the
    /// grip. Default 21 µm, measured in the sim cell.
    #[serde(default = "default_squeeze_slip_sigma")]
    pub squeeze_slip_sigma_m: f64,
}

/// The sim cell's lean after a squeeze. Each squeeze ends in one of two
/// tight states, by the side of the jaws' centre the part stood on before
/// it (along the gripper's x; the pad on that side pushes it first): the
/// truth against the belief's mean in the gripper frame, the lean as the
/// turn about the gripper's y (mrad; positive tips the part's top towards
/// −x) and the offset across the jaws (µm), mean ± sd within a side
/// (seeds 0–99 of `hexagon`, 0–59 of `stack`, `single_pin` and `place`;
/// before the squeeze the leans spread 0.18–0.39 mrad):
///
/// | part | stood at −x | stood at +x |
/// |---|---|---|
/// | `hexagon`'s prism (60 mm) | +0.83 ± 0.15 mrad, −15 ± 18 µm | −2.02 ± 0.13 mrad, +27 ± 15 µm |
/// | `stack`'s 60 mm boxes (middle, top) | +0.87, +0.83 ± 0.12 mrad, −4 ± 1, −5 ± 7 µm | −1.15 ± 0.05 mrad, +22.5 ± 0.7, +22 ± 1 µm |
/// | `single_pin`'s 110 mm box | −0.65 ± 0.44 mrad, +3 ± 18 µm | −0.72 ± 0.16 mrad, +14 ± 18 µm |
/// | `place`'s peg (the same box) | −0.56 ± 0.40 mrad, +2 ± 20 µm | −0.72 ± 0.16 mrad, +11 ± 19 µm |
///
/// The turn about the gripper's z spreads by side too: 0.11–0.20 mrad
/// from +x, 0.34–0.48 from −x. A regrasp after `place` starts from the
/// centre and ends in the second state: the prism at −1.97 ± 0.56 mrad
/// (100 seeds of `place_mesh`), the peg at −0.75 ± 0.56. `python3
/// scripts/squeeze_sides.py DIR` gives these from the traces
/// `honesty.py --keep DIR` leaves.
///
/// Over the 100 steps the grip settles, the hand sinks on its stiff z by
/// the part's weight (31.7 µm for the stack's 160 g boxes at 50 kN/m): the
/// weight moves from the table to the pads, and the part ends in its
/// state (the same to 0.1 mrad after 300 steps). Its size is the
/// contacts' give: with `[sim] contact_hz` at 400
/// the stack's boxes lean 5.2 mrad (3 seeds); at 1 500 (12 substeps) the
/// boxes −0.20 ± 0.07 or +0.14 ± 0.03 (20 seeds of `stack`) and the prism
/// −0.37 ± 0.14 or +0.19 ± 0.05 (12 of `hexagon`); with only the contacts
/// between moving bodies (the pads') at 1 500, the boxes −0.30 or +0.20,
/// `single_pin`'s −0.51 or +0.33, the prism −0.77 or +0.36 (20–40 seeds).
/// Stiffer, every part leans less, but the prism still about twice as
/// much as the boxes, by side as before: the softness sets the scale, not
/// what differs between parts.
/// The states depend on the part in a way no model here has, so the
/// belief takes a zero-mean lean the same for every part; 1 mrad is about
/// the parts' pooled RMS (1.53 the prism, 1.03 the stack's boxes, 0.76 and
/// 0.72 the tall box in `single_pin` and `place`).
fn default_squeeze_lean_sigma() -> f64 {
    1.0e-3
}

/// The sim cell's slip along the pads: over seeds 0–99 of
/// `tasks/stack.task`, the middle part held against the top one on the
/// same table (their relative height, in which the table's error
/// cancels), −14.5 µm on average with 15.2 µm about it, 21 µm RMS.
fn default_squeeze_slip_sigma() -> f64 {
    21e-6
}

fn default_pad_width() -> f64 {
    0.02
}
fn default_pad_friction() -> f64 {
    0.8
}

fn default_min_force() -> f64 {
    20.0
}
fn default_max_force() -> f64 {
    235.0
}
fn default_width_sigma() -> f64 {
    0.2e-3
}

/// The wrist force/torque sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ForceSensorDescription {
    /// Range of each force axis (N).
    pub max_force_n: f64,
    /// Range of each torque axis (N·m).
    pub max_torque_nm: f64,
    /// σ of the force noise (N).
    pub force_sigma_n: f64,
    /// σ of the torque noise (N·m).
    #[serde(default = "default_torque_sigma")]
    pub torque_sigma_nm: f64,
}

fn default_torque_sigma() -> f64 {
    0.5e-3
}

/// Safety limits, enforced by the executor and by the cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LimitsDescription {
    /// The largest contact force any step may command (N).
    pub max_force_n: f64,
    /// The fastest tool speed any step may command (m/s).
    pub max_speed_m_s: f64,
    /// The largest radius a search pattern may reach (m).
    pub max_search_radius_m: f64,
}

/// A camera of the cell and what is known of its pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraDescription {
    /// The name a task uses (`locate obj1 via NAME`).
    pub name: String,
    /// The camera's pose in the robot base (the hand-eye result).
    pub base_from_camera: Option<PoseDescription>,
    /// σ of the camera pose's rotation perturbation, base axes (rad).
    #[serde(default)]
    pub sigma_rot_rad: [f64; 3],
    /// σ of the camera pose's translation perturbation, base axes (m).
    #[serde(default)]
    pub sigma_trans_m: [f64; 3],
    /// A full rotation covariance (rad², row-major), instead of `sigma_rot_rad`.
    pub cov_rot_rad2: Option<[[f64; 3]; 3]>,
    /// A full translation covariance (m², row-major), instead of `sigma_trans_m`.
    pub cov_trans_m2: Option<[[f64; 3]; 3]>,
    /// The cross-covariance `E[δR δtᵀ]` of the pose (rad·m, row-major), as
    /// a hand-eye calibration gives it (`sigmatask calibrate`); zero when
    /// absent.
    pub cov_rot_trans: Option<[[f64; 3]; 3]>,
    /// How a simulated camera errs (ignored by other kinds).
    pub noise: Option<CameraNoiseDescription>,
    /// A 3D camera that reports point clouds rather than pose estimates:
    /// its image and its intrinsic calibration with the calibration's
    /// uncertainty. Absent: the camera reports pose estimates.
    pub cloud: Option<CloudDescription>,
}

/// A pinhole 3D camera's image, calibration and depth noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CloudDescription {
    /// Image size, width and height (px).
    pub resolution_px: [usize; 2],
    /// Focal lengths fx, fy (px), as calibrated.
    pub focal_px: [f64; 2],
    /// Principal point cx, cy (px), as calibrated.
    pub principal_px: [f64; 2],
    /// σ of the calibrated focal lengths (px).
    #[serde(default)]
    pub focal_sigma_px: [f64; 2],
    /// σ of the calibrated principal point (px).
    #[serde(default)]
    pub principal_sigma_px: [f64; 2],
    /// σ of a point's depth along its ray at 1 m (m); it grows with the
    /// square of the depth, as a stereo camera's does.
    pub depth_sigma_m: f64,
    /// Every how many pixels a point is reported (default 4).
    #[serde(default = "default_stride")]
    pub stride_px: usize,
}

fn default_stride() -> usize {
    4
}

/// The noise of a simulated 3D camera's pose estimates, in the camera frame
/// (z along the optical axis). A stereo camera measures depth several times
/// worse than it measures across the image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraNoiseDescription {
    /// σ of the position across the image, x and y (m).
    pub lateral_sigma_m: f64,
    /// σ of the position along the optical axis (m).
    pub depth_sigma_m: f64,
    /// σ of the rotation about the camera's x, y, z axes (rad).
    pub rotation_sigma_rad: [f64; 3],
}

/// Where a simulated part really stands: a distribution the sim draws from
/// with the run's seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlacementDescription {
    /// The part's name in the task.
    pub part: String,
    /// Mean position of the part's centre on the table, x and y (m).
    pub xy_m: [f64; 2],
    /// Mean yaw about the table's normal (degrees).
    #[serde(default)]
    pub yaw_deg: f64,
    /// σ of each of x and y (m).
    #[serde(default)]
    pub sigma_xy_m: f64,
    /// σ of the yaw (degrees).
    #[serde(default)]
    pub sigma_yaw_deg: f64,
}

/// Physics settings of the simulated cell (see SIMULATION.md for why).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SimDescription {
    /// Time step (s).
    pub dt_s: f64,
    /// Solver substeps per step.
    pub substeps: usize,
    /// Contact softness (Hz).
    pub contact_hz: f64,
    /// Friction of the table.
    pub table_friction: f64,
    /// Friction of the parts.
    pub part_friction: f64,
    /// Friction of the gripper pads.
    pub pad_friction: f64,
    /// Density of the parts (kg/m³).
    pub part_density_kg_m3: f64,
    /// Lateral stiffness of the compliant wrist (N/m).
    pub wrist_lateral_stiffness_n_m: f64,
}

impl Default for SimDescription {
    fn default() -> Self {
        SimDescription {
            dt_s: 2e-3,
            substeps: 8,
            contact_hz: 800.0,
            table_friction: 0.5,
            part_friction: 0.8,
            pad_friction: 0.8,
            part_density_kg_m3: 2700.0,
            wrist_lateral_stiffness_n_m: 15_000.0,
        }
    }
}

impl CameraDescription {
    /// The covariances of the camera's own pose estimates (rotation,
    /// translation; camera frame): from `noise`, or 5 mrad and 1 mm when
    /// the file gives none.
    ///
    /// ```
    /// let camera = &sigmatask::cell::CellDescription::builtin().cameras[0];
    /// let (_, trans) = camera.estimate_noise();
    /// assert!((trans[(2, 2)].sqrt() - 0.0016).abs() < 1e-12); // depth
    /// ```
    pub fn estimate_noise(&self) -> (Matrix3<f64>, Matrix3<f64>) {
        match &self.noise {
            Some(noise) => (
                Matrix3::from_diagonal(&Vector3::from(noise.rotation_sigma_rad).map(|s| s * s)),
                Matrix3::from_diagonal(&Vector3::new(
                    noise.lateral_sigma_m.powi(2),
                    noise.lateral_sigma_m.powi(2),
                    noise.depth_sigma_m.powi(2),
                )),
            ),
            None => (
                Matrix3::identity() * 0.005f64.powi(2),
                Matrix3::identity() * 0.001f64.powi(2),
            ),
        }
    }

    /// The cross-covariance `E[δR δtᵀ]` of the camera pose.
    pub fn cross_covariance(&self) -> Matrix3<f64> {
        self.cov_rot_trans
            .as_ref()
            .map_or_else(Matrix3::zeros, |m| Matrix3::from_fn(|i, j| m[i][j]))
    }

    /// The covariances of the camera pose (rotation, translation).
    pub fn covariances(&self) -> (Matrix3<f64>, Matrix3<f64>) {
        let full = |m: &[[f64; 3]; 3]| Matrix3::from_fn(|i, j| m[i][j]);
        let diagonal = |s: &[f64; 3]| Matrix3::from_diagonal(&Vector3::from(*s).map(|x| x * x));
        (
            self.cov_rot_rad2
                .as_ref()
                .map_or_else(|| diagonal(&self.sigma_rot_rad), full),
            self.cov_trans_m2
                .as_ref()
                .map_or_else(|| diagonal(&self.sigma_trans_m), full),
        )
    }
}

/// The compliant search as this cell performs it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SearchDescription {
    /// The effective capture width of a search path (the band around it in
    /// which a hole is found), as a multiple of the radial clearance:
    /// geometry alone gives 2, compliance lag and the detector's depth
    /// threshold less. Predicted search times and the lower bound use it.
    /// Default 1.
    pub capture_ratio: f64,
    /// The default spacing of a pattern's arms, as a multiple of the radial
    /// clearance (`pitch=` overrides it): below the capture width, so the
    /// point midway between two arms is still caught reliably. Default 1
    /// (SIMULATION.md: a spacing of twice the clearance is marginal).
    pub spacing_ratio: f64,
}

impl Default for SearchDescription {
    fn default() -> Self {
        SearchDescription {
            capture_ratio: 1.0,
            spacing_ratio: 1.0,
        }
    }
}

/// What a cell has.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CellDescription {
    /// A human name for messages.
    pub name: String,
    /// Which kind of cell.
    #[serde(default)]
    pub kind: CellKind,
    /// For a scripted cell: the script (JSON), relative to the description.
    pub script: Option<PathBuf>,
    /// The robot.
    #[serde(default = "default_robot")]
    pub robot: RobotDescription,
    /// The gripper.
    pub gripper: GripperDescription,
    /// The force/torque sensor.
    #[serde(default = "default_force_sensor")]
    pub force_sensor: ForceSensorDescription,
    /// Safety limits.
    #[serde(default = "default_limits")]
    pub limits: LimitsDescription,
    /// The cameras.
    #[serde(default, rename = "camera")]
    pub cameras: Vec<CameraDescription>,
    /// How the cell's compliant search behaves.
    #[serde(default)]
    pub search: SearchDescription,
    /// The touch probe.
    #[serde(default)]
    pub probe: ProbeDescription,
    /// The table, when its plane is known (without it no part's height or
    /// tilt is taken from it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<TableDescription>,
    /// Physics settings, for a simulated cell.
    #[serde(default)]
    pub sim: SimDescription,
    /// True placements of the parts, for a simulated cell.
    #[serde(default, rename = "placement")]
    pub placements: Vec<PlacementDescription>,
    /// For a remote cell: where it is served (set when the file is a
    /// remote one and the facts came from the server; never in a file).
    #[serde(skip)]
    pub remote: Option<RemoteDescription>,
}

fn default_robot() -> RobotDescription {
    RobotDescription {
        position_sigma_m: 0.3e-3,
        orientation_sigma_rad: 0.0,
        repeatability_m: default_repeatability(),
        settle_s: default_settle(),
    }
}

fn default_force_sensor() -> ForceSensorDescription {
    // An ATI Gamma SI-65-5.
    ForceSensorDescription {
        max_force_n: 65.0,
        max_torque_nm: 5.0,
        force_sigma_n: 0.025,
        torque_sigma_nm: default_torque_sigma(),
    }
}

fn default_limits() -> LimitsDescription {
    LimitsDescription {
        max_force_n: 40.0,
        max_speed_m_s: 0.25,
        max_search_radius_m: 0.03,
    }
}

/// Why a cell description could not be used.
#[derive(Debug, thiserror::Error)]
pub enum DescriptionError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The path tried.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The TOML is malformed or does not fit the schema.
    #[error("{path}{at} is not a valid cell description: {message}", at = at.map(|(l, c)| format!(":{l}:{c}")).unwrap_or_default())]
    Parse {
        /// The file.
        path: String,
        /// The line and column (from 1) where the parser stopped, when it
        /// says.
        at: Option<(usize, usize)>,
        /// The same place as a byte range of the file.
        span: Option<std::ops::Range<usize>>,
        /// What the TOML parser said.
        message: String,
    },
    /// The description parses but makes no physical sense.
    #[error("{path}: {message}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
}

/// The line and column (from 1) of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

impl CellDescription {
    /// The built-in simulated cell: the paper's platform (Robotiq 2F-85
    /// gripper opening to 85 mm, an ATI Gamma F/T sensor, one 3D camera
    /// named `camera` on a tripod about 1 m from the parts, looking down at
    /// about 45°, robot positioning error 0.3 mm).
    ///
    /// ```
    /// let cell = sigmatask::cell::CellDescription::builtin();
    /// assert_eq!(cell.cameras[0].name, "camera");
    /// ```
    pub fn builtin() -> CellDescription {
        let text = include_str!("../../tasks/cells/builtin.toml");
        // The built-in file is part of the crate and is tested to load.
        CellDescription::from_toml(text, "tasks/cells/builtin.toml").unwrap_or_else(|_| {
            CellDescription {
                name: "the built-in simulated cell".to_string(),
                kind: CellKind::Sim,
                script: None,
                robot: default_robot(),
                gripper: GripperDescription {
                    max_opening_m: 0.085,
                    min_force_n: default_min_force(),
                    max_force_n: default_max_force(),
                    width_sigma_m: default_width_sigma(),
                    pad_width_m: default_pad_width(),
                    pad_friction: default_pad_friction(),
                    squeeze_lean_sigma_rad: default_squeeze_lean_sigma(),
                    squeeze_slip_sigma_m: default_squeeze_slip_sigma(),
                },
                force_sensor: default_force_sensor(),
                limits: default_limits(),
                cameras: Vec::new(),
                search: SearchDescription::default(),
                probe: ProbeDescription::default(),
                table: None,
                sim: SimDescription::default(),
                placements: Vec::new(),
                remote: None,
            }
        })
    }

    /// Parses and validates a description; `path` names it in errors.
    ///
    /// ```
    /// use sigmatask::cell::CellDescription;
    /// let text = "name = \"c\"\n[gripper]\nmax_opening_m = 0.05\n[[camera]]\nname = \"top\"\n";
    /// let cell = CellDescription::from_toml(text, "c.toml").unwrap();
    /// assert_eq!(cell.gripper.max_opening_m, 0.05);
    /// assert!(CellDescription::from_toml("name = 3", "bad.toml").is_err());
    /// // A parse error says where, as `path:line:column`.
    /// let error = CellDescription::from_toml("name = \"c\"\n[gripper]\nmax_openi\n", "c.toml");
    /// assert!(error.unwrap_err().to_string().starts_with("c.toml:3:10 "));
    /// ```
    pub fn from_toml(text: &str, path: &str) -> Result<CellDescription, DescriptionError> {
        let cell: CellDescription = toml::from_str(text).map_err(|e| DescriptionError::Parse {
            path: path.to_string(),
            at: e.span().map(|span| line_column(text, span.start)),
            span: e.span(),
            message: e.message().to_string(),
        })?;
        cell.validate(path)?;
        Ok(cell)
    }

    /// Reads and validates a description sent as JSON (a server's facts);
    /// `shown` names it in errors.
    pub fn from_json(
        value: serde_json::Value,
        shown: &str,
    ) -> Result<CellDescription, DescriptionError> {
        let cell: CellDescription =
            serde_json::from_value(value).map_err(|e| DescriptionError::Parse {
                path: shown.to_string(),
                at: None,
                span: None,
                message: e.to_string(),
            })?;
        cell.validate(shown)?;
        Ok(cell)
    }

    fn validate(&self, path: &str) -> Result<(), DescriptionError> {
        let invalid = |message: String| DescriptionError::Invalid {
            path: path.to_string(),
            message,
        };
        let positive = |what: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(format!("{what} must be positive, found {v}")))
            }
        };
        let non_negative = |what: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(invalid(format!(
                    "{what} must be zero or positive, found {v}"
                )))
            }
        };
        positive("gripper.max_opening_m", self.gripper.max_opening_m)?;
        if let Some(table) = &self.table {
            non_negative("table.sigma_height_m", table.sigma_height_m)?;
            non_negative("table.sigma_tilt_rad", table.sigma_tilt_rad)?;
            if !(table.height_m.is_finite() && table.centre_xy_m.iter().all(|v| v.is_finite())) {
                return Err(invalid(
                    "table.height_m and table.centre_xy_m must be finite".to_string(),
                ));
            }
        }
        positive("gripper.max_force_n", self.gripper.max_force_n)?;
        non_negative("gripper.min_force_n", self.gripper.min_force_n)?;
        non_negative("gripper.width_sigma_m", self.gripper.width_sigma_m)?;
        non_negative(
            "gripper.squeeze_lean_sigma_rad",
            self.gripper.squeeze_lean_sigma_rad,
        )?;
        non_negative(
            "gripper.squeeze_slip_sigma_m",
            self.gripper.squeeze_slip_sigma_m,
        )?;
        if self.gripper.min_force_n > self.gripper.max_force_n {
            return Err(invalid(format!(
                "gripper.min_force_n ({}) exceeds gripper.max_force_n ({})",
                self.gripper.min_force_n, self.gripper.max_force_n
            )));
        }
        non_negative("robot.position_sigma_m", self.robot.position_sigma_m)?;
        non_negative("robot.settle_s", self.robot.settle_s)?;
        non_negative(
            "robot.orientation_sigma_rad",
            self.robot.orientation_sigma_rad,
        )?;
        positive("force_sensor.max_force_n", self.force_sensor.max_force_n)?;
        positive(
            "force_sensor.max_torque_nm",
            self.force_sensor.max_torque_nm,
        )?;
        non_negative(
            "force_sensor.force_sigma_n",
            self.force_sensor.force_sigma_n,
        )?;
        positive("limits.max_force_n", self.limits.max_force_n)?;
        positive("limits.max_speed_m_s", self.limits.max_speed_m_s)?;
        positive(
            "limits.max_search_radius_m",
            self.limits.max_search_radius_m,
        )?;
        positive("sim.dt_s", self.sim.dt_s)?;
        positive("sim.contact_hz", self.sim.contact_hz)?;
        positive("sim.part_density_kg_m3", self.sim.part_density_kg_m3)?;
        positive(
            "sim.wrist_lateral_stiffness_n_m",
            self.sim.wrist_lateral_stiffness_n_m,
        )?;
        if self.sim.substeps == 0 {
            return Err(invalid("sim.substeps must be at least 1".to_string()));
        }
        for f in [
            self.sim.table_friction,
            self.sim.part_friction,
            self.sim.pad_friction,
        ] {
            non_negative("a sim friction coefficient", f)?;
        }
        for placement in &self.placements {
            non_negative("placement sigma_xy_m", placement.sigma_xy_m)?;
            non_negative("placement sigma_yaw_deg", placement.sigma_yaw_deg)?;
        }
        if self.kind == CellKind::Remote {
            return Err(invalid(
                "a remote cell's file has only `name`, `kind`, `address`, `token_file` and `connect_timeout_s`: its facts come from its server".to_string(),
            ));
        }
        if self.kind == CellKind::Scripted && self.script.is_none() {
            return Err(invalid(
                "a scripted cell needs `script = \"FILE.json\"`".to_string(),
            ));
        }
        let mut seen = std::collections::HashSet::new();
        for camera in &self.cameras {
            if !seen.insert(camera.name.as_str()) {
                return Err(invalid(format!("two cameras are named `{}`", camera.name)));
            }
            let sigmas = camera.sigma_rot_rad.iter().chain(&camera.sigma_trans_m);
            for s in sigmas {
                non_negative(&format!("camera `{}` sigma", camera.name), *s)?;
            }
            if let Some(pose) = &camera.base_from_camera {
                let q = pose.quat_wxyz;
                let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
                if !(norm.is_finite() && norm > 1e-9) || pose.xyz_m.iter().any(|x| !x.is_finite()) {
                    return Err(invalid(format!(
                        "camera `{}`: base_from_camera is not a valid pose",
                        camera.name
                    )));
                }
            }
            if let Some(noise) = &camera.noise {
                non_negative("camera noise lateral_sigma_m", noise.lateral_sigma_m)?;
                non_negative("camera noise depth_sigma_m", noise.depth_sigma_m)?;
                for s in noise.rotation_sigma_rad {
                    non_negative("camera noise rotation_sigma_rad", s)?;
                }
            }
            let (cov_rot, cov_trans) = camera.covariances();
            for (what, cov) in [("cov_rot_rad2", cov_rot), ("cov_trans_m2", cov_trans)] {
                let symmetric = (cov - cov.transpose()).amax() <= 1e-12 * cov.amax().max(1e-300);
                let eigen = nalgebra::SymmetricEigen::new(cov);
                if !symmetric || eigen.eigenvalues.iter().any(|&l| l.is_nan() || l < -1e-15) {
                    return Err(invalid(format!(
                        "camera `{}`: {what} is not a covariance (symmetric, positive semi-definite)",
                        camera.name
                    )));
                }
            }
        }
        Ok(())
    }

    /// Reads and validates a description file.
    pub fn load(path: &Path) -> Result<CellDescription, DescriptionError> {
        CellDescription::load_as(path, &path.display().to_string())
    }

    /// Like [`load`](Self::load), naming the file `shown` in errors (the
    /// path as the user wrote it, not as it was resolved).
    pub fn load_as(path: &Path, shown: &str) -> Result<CellDescription, DescriptionError> {
        let shown = shown.to_string();
        let text = std::fs::read_to_string(path).map_err(|source| DescriptionError::Read {
            path: shown.clone(),
            source,
        })?;
        let mut cell = CellDescription::from_toml(&text, &shown)?;
        // Paths inside a description are relative to the description.
        if let (Some(script), Some(folder)) = (&cell.script, path.parent()) {
            cell.script = Some(folder.join(script));
        }
        Ok(cell)
    }

    /// Reads a cell file of any kind: a remote one gives its address (its
    /// token file resolved against the file's folder), any other its
    /// validated description.
    ///
    /// ```
    /// use sigmatask::cell::description::{CellDescription, CellFile};
    /// let dir = std::env::temp_dir().join("sigmatask-doc-remote");
    /// std::fs::create_dir_all(&dir).unwrap();
    /// let path = dir.join("remote.toml");
    /// std::fs::write(&path, "kind = \"remote\"\naddress = \"127.0.0.1:7070\"\ntoken_file = \"t\"\n").unwrap();
    /// let CellFile::Remote(remote) = CellDescription::load_file(&path, "remote.toml").unwrap() else { panic!() };
    /// assert_eq!(remote.token_file, Some(dir.join("t")));
    /// ```
    pub fn load_file(path: &Path, shown: &str) -> Result<CellFile, DescriptionError> {
        let text = std::fs::read_to_string(path).map_err(|source| DescriptionError::Read {
            path: shown.to_string(),
            source,
        })?;
        #[derive(Deserialize)]
        struct Kind {
            #[serde(default)]
            kind: Option<String>,
        }
        let remote = toml::from_str::<Kind>(&text)
            .ok()
            .and_then(|k| k.kind)
            .is_some_and(|k| k == "remote");
        if !remote {
            return CellDescription::load_as(path, shown).map(|d| CellFile::Local(Box::new(d)));
        }
        let mut remote: RemoteDescription =
            toml::from_str(&text).map_err(|e| DescriptionError::Parse {
                path: shown.to_string(),
                at: e.span().map(|span| line_column(&text, span.start)),
                span: e.span(),
                message: e.message().to_string(),
            })?;
        if let (Some(token), Some(folder)) = (&remote.token_file, path.parent()) {
            remote.token_file = Some(folder.join(token));
        }
        if !(remote.connect_timeout_s.is_finite() && remote.connect_timeout_s > 0.0) {
            return Err(DescriptionError::Invalid {
                path: shown.to_string(),
                message: format!(
                    "connect_timeout_s must be positive, found {}",
                    remote.connect_timeout_s
                ),
            });
        }
        Ok(CellFile::Remote(remote))
    }

    /// The camera with this name.
    pub fn camera(&self, name: &str) -> Option<&CameraDescription> {
        self.cameras.iter().find(|c| c.name == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_description_loads_as_written() {
        // `builtin()` falls back to defaults only if its own file is broken:
        // this test keeps that path dead.
        let cell =
            CellDescription::from_toml(include_str!("../../tasks/cells/builtin.toml"), "builtin")
                .expect("the built-in description is valid");
        assert_eq!(cell, CellDescription::builtin());
        assert!(cell.cameras[0].noise.is_some());
        assert_eq!(cell.placements.len(), 2);
    }

    #[test]
    fn every_shipped_description_loads() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/cells");
        for entry in std::fs::read_dir(dir).expect("tasks/cells").flatten() {
            let path = entry.path();
            if path.extension().is_some_and(|e| e == "toml") {
                CellDescription::load_file(&path, &path.display().to_string())
                    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            }
        }
    }

    #[test]
    fn a_typo_in_a_key_is_an_error_not_a_default() {
        let text = "name = \"c\"\n[gripper]\nmax_openning_m = 0.05\n";
        assert!(CellDescription::from_toml(text, "c.toml").is_err());
    }

    /// The built-in description with the lines starting `drop` taken out
    /// and `line` put first in `section`, parsed.
    fn builtin_with(
        section: &str,
        drop: &str,
        line: &str,
    ) -> Result<CellDescription, DescriptionError> {
        let text: String = include_str!("../../tasks/cells/builtin.toml")
            .lines()
            .filter(|l| !l.starts_with(drop))
            .map(|l| {
                if l == section {
                    format!("{section}\n{line}")
                } else {
                    format!("{l}\n")
                }
            })
            .collect();
        CellDescription::from_toml(&text, "c.toml")
    }

    #[test]
    fn the_arm_rests_a_tenth_of_a_second_unless_told_and_never_less_than_zero() {
        let rest = |line: &str| builtin_with("[robot]", "settle_s", line).map(|c| c.robot.settle_s);
        assert_eq!(rest("").expect("valid"), 0.1);
        assert_eq!(rest("settle_s = 0.02\n").expect("valid"), 0.02);
        let error = rest("settle_s = -0.1\n").expect_err("refused");
        assert!(error.to_string().contains("robot.settle_s"), "{error}");
    }

    #[test]
    fn the_squeeze_leaves_a_milliradian_of_lean_unless_told_and_never_less_than_zero() {
        let builtin = include_str!("../../tasks/cells/builtin.toml");
        assert_eq!(
            CellDescription::builtin().gripper.squeeze_lean_sigma_rad,
            CellDescription::from_toml(builtin, "c.toml")
                .expect("valid")
                .gripper
                .squeeze_lean_sigma_rad
        );
        let gripper = |line: &str| builtin_with("[gripper]", "squeeze_", line).map(|c| c.gripper);
        let unsaid = gripper("").expect("valid");
        assert_eq!(unsaid.squeeze_lean_sigma_rad, 1e-3);
        assert_eq!(unsaid.squeeze_slip_sigma_m, 21e-6);
        let said = gripper("squeeze_lean_sigma_rad = 0.004\n").expect("valid");
        assert_eq!(said.squeeze_lean_sigma_rad, 0.004);
        for line in [
            "squeeze_lean_sigma_rad = -0.001\n",
            "squeeze_slip_sigma_m = -1e-6\n",
        ] {
            let error = gripper(line).expect_err("refused");
            let key = line.split(' ').next().expect("a key");
            assert!(error.to_string().contains(key), "{error}");
        }
    }
}
