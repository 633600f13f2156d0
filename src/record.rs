//! The trace's vocabulary of measurements, shared by the executor that
//! writes it, the planners whose plans it records, and the pictures and
//! campaigns that read it; it knows nothing of any of them.
//!
//! What each step measured, as types: one record per step kind, serialised
//! into the trace's `details` (tagged by `kind`) and read back by the
//! pictures, the campaign and the tests through these fields, never by
//! string keys. `docs/trace.schema.json` is generated from them
//! (`sigmatask schema`), and a test fails when the two differ.
//!
//! Every quantity has one name, suffixed with its unit; a field a step did
//! not reach (it faulted, or the cell knows no truth) is absent.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use nalgebra::{Isometry3, Matrix3};

/// A pose in the trace: position (m) and unit quaternion (w, x, y, z).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PoseRecord {
    /// Position (m).
    pub xyz_m: [f64; 3],
    /// Orientation (w, x, y, z).
    pub quat_wxyz: [f64; 4],
}

impl From<&Isometry3<f64>> for PoseRecord {
    fn from(pose: &Isometry3<f64>) -> Self {
        let q = pose.rotation.quaternion();
        PoseRecord {
            xyz_m: [pose.translation.x, pose.translation.y, pose.translation.z],
            quat_wxyz: [q.w, q.i, q.j, q.k],
        }
    }
}

/// Whatever a step measured, by step kind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum StepDetails {
    /// The cell's preparation for the task's parts.
    Prepare,
    /// `calibrate CAMERA handeye`.
    Calibrate(CalibrateRecord),
    /// `locate PART via CAMERA`.
    Locate(LocateRecord),
    /// `grasp PART planar`.
    Grasp(GraspRecord),
    /// `touch localize PART`.
    Touch(TouchRecord),
    /// `insert pin …` and `insert pins=2 …`.
    Insert(Box<InsertRecord>),
    /// `release PART`.
    Release(ReleaseRecord),
    /// `place PART on table` / `place PART onto OTHER`.
    Place(PlaceRecord),
}

impl StepDetails {
    /// The insertion's record, for an insertion.
    pub fn insert(&self) -> Option<&InsertRecord> {
        match self {
            StepDetails::Insert(record) => Some(record),
            _ => None,
        }
    }

    /// The touch's record, for a touch.
    pub fn touch(&self) -> Option<&TouchRecord> {
        match self {
            StepDetails::Touch(record) => Some(record),
            _ => None,
        }
    }

    /// The calibration's record, for a calibration.
    pub fn calibrate(&self) -> Option<&CalibrateRecord> {
        match self {
            StepDetails::Calibrate(record) => Some(record),
            _ => None,
        }
    }

    /// The grasp's record, for a grasp.
    pub fn grasp(&self) -> Option<&GraspRecord> {
        match self {
            StepDetails::Grasp(record) => Some(record),
            _ => None,
        }
    }

    /// The locate's record, for a locate.
    pub fn locate(&self) -> Option<&LocateRecord> {
        match self {
            StepDetails::Locate(record) => Some(record),
            _ => None,
        }
    }
}

/// σ of a pose's rotation and translation, per axis of the part's frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SigmaPair {
    /// σ of the rotation about x, y, z (rad).
    pub rot_rad: [f64; 3],
    /// σ of the translation along x, y, z (m).
    pub trans_m: [f64; 3],
}

/// `calibrate CAMERA handeye pairs=N`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CalibrateRecord {
    /// The camera calibrated.
    pub camera: String,
    /// Disjoint station pairs used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pairs: Option<usize>,
    /// Gauss–Newton iterations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iterations: Option<usize>,
    /// The residual cost over its degrees of freedom (≈ 1 when the noise
    /// model is right).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normalized_cost: Option<f64>,
    /// The camera's pose found.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_from_camera: Option<PoseRecord>,
    /// σ of its rotation (rad, camera axes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_rot_rad: Option<[f64; 3]>,
    /// σ of its translation (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_trans_m: Option<[f64; 3]>,
    /// NEES of the true camera pose, when the cell knows it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nees: Option<f64>,
    /// Its degrees of freedom.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nees_dof: Option<usize>,
}

/// `locate PART via CAMERA`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LocateRecord {
    /// The camera that saw the part.
    pub camera: String,
    /// σ the camera's estimate alone contributes (part frame).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_contribution: Option<SigmaPair>,
    /// σ the camera's pose in the base alone contributes (part frame).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand_eye_contribution: Option<SigmaPair>,
    /// The largest rotation–translation correlation the decoupled belief
    /// drops.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dropped_max_correlation: Option<f64>,
    /// The registration, for a point cloud.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point_cloud: Option<PointCloudRecord>,
    /// The part on the table: whether its height and tilts were taken from
    /// the table's plane.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<TableRecord>,
}

/// A located part tested against the table's plane.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TableRecord {
    /// The face that would stand on it (`-z`, `+x`, …).
    pub face: String,
    /// The NIS of the camera's estimate against the table (3 degrees of
    /// freedom); beyond 16.27 (99.9 %) the part is taken as not on it.
    pub nis: f64,
    /// Whether the height and tilts were fused with the table's.
    pub fused: bool,
}

/// A point cloud's registration to the part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PointCloudRecord {
    /// Points in the cloud.
    pub points: usize,
    /// RMS of the point-to-plane residuals (m).
    pub rms_m: f64,
    /// Gauss–Newton iterations.
    pub iterations: usize,
    /// Monte Carlo draws behind the covariance.
    pub samples: usize,
    /// Started from a prior (else from the upright poses).
    pub from_prior: bool,
}

/// The share of a grasp's belief in each squeeze outcome.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct OutcomeMass {
    /// Squared flat between the pads.
    pub aligned: f64,
    /// Jammed on a corner.
    pub jammed: f64,
    /// Missed by the pads.
    pub missed: f64,
}

/// `grasp PART planar`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct GraspRecord {
    /// The planned tool pose at closing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grasp: Option<PoseRecord>,
    /// The finger width measured (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_width_m: Option<f64>,
    /// For a width no particle explains: the nearest one predicted (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nearest_predicted_m: Option<f64>,
    /// σ of the width measurement (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_width_m: Option<f64>,
    /// Effective sample size after weighting.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ess: Option<f64>,
    /// Whether the particles were resampled.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resampled: Option<bool>,
    /// The posterior's share in each squeeze outcome.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outcome_mass: Option<OutcomeMass>,
    /// Log of the measurement's evidence under the prior.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_evidence: Option<f64>,
}

/// What one touch read (base frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ReadingRecord {
    /// The probe stopped on a contact.
    Contact {
        /// The tip's centre (m).
        centre: [f64; 3],
        /// The contact normal, out of the surface.
        normal: [f64; 3],
    },
    /// The tip travelled without a contact.
    Miss {
        /// Where its centre started (m).
        from: [f64; 3],
        /// Where it stopped (m).
        to: [f64; 3],
    },
    /// The tip was against the part before it moved (its centre at the
    /// start, m): the surface within its radius, no more.
    AtStart {
        /// The tip's centre (m).
        centre: [f64; 3],
    },
}

/// One touch of a `touch localize`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TouchOne {
    /// The face planned: a box's by its axis (`+x`, `-x`, …, `-z`), a
    /// mesh's by its index among its planar faces (`face 3`).
    pub face: String,
    /// The planned point on it (part frame, m).
    pub point_in_part_m: [f64; 3],
    /// Where the tip's centre started (base, m).
    pub start_m: [f64; 3],
    /// The direction of the guarded move (base).
    pub direction: [f64; 3],
    /// Its travel (m).
    pub travel_m: f64,
    /// What it read.
    pub reading: ReadingRecord,
    /// The reading's innovation against the belief of the touches before
    /// it, in σ (none for the first of a face the plan has no belief of).
    pub innovation_sigmas: Option<f64>,
    /// Its distance from the final estimate, in σ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_sigmas: Option<f64>,
    /// Judged a wrong contact by the final estimate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outlier: Option<bool>,
}

/// `touch localize PART`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TouchRecord {
    /// The touches, in order.
    pub touches: Vec<TouchOne>,
    /// Touches that met the part.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contacts: Option<usize>,
    /// Touches that went their travel.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub misses: Option<usize>,
    /// Stages of the Scaling Series.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stages: Option<usize>,
    /// Likelihood evaluations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evaluations: Option<usize>,
    /// Effective sample size of the posterior's particles.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effective_sample_size: Option<f64>,
    /// How much less likely the best rival pose is (nats), when one was
    /// found.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rival_nats: Option<f64>,
    /// Whether the series' own mode won over the planner's estimate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub series_mode: Option<bool>,
    /// Wall time of the localization (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compute_s: Option<f64>,
    /// σ of the posterior's rotation (rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_rot_rad: Option<[f64; 3]>,
    /// σ of the posterior's translation (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_trans_m: Option<[f64; 3]>,
    /// σ of the prior's rotation (rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prior_sigma_rot_rad: Option<[f64; 3]>,
    /// σ of the prior's translation (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prior_sigma_trans_m: Option<[f64; 3]>,
    /// The estimate's position error against the truth (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_error_m: Option<f64>,
    /// Its rotation error (rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_error_rad: Option<f64>,
    /// The truth's NEES under the posterior (6 degrees of freedom).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_nees: Option<f64>,
}

/// The ellipse an insertion searched, in the target's plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RegionRecord {
    /// Its centre (m).
    pub centre_m: [f64; 2],
    /// Its major axis's angle from the target's x (rad).
    pub angle_rad: f64,
    /// Semi-major axis (m).
    pub major_m: f64,
    /// Semi-minor axis (m).
    pub minor_m: f64,
}

/// The search pattern and its coverage analysis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PatternRecord {
    /// Which pattern.
    pub kind: crate::search::pattern::PatternKind,
    /// Its path's length (m).
    pub length_m: f64,
    /// Half the stadium's segment (m); 0 for the circular spiral.
    pub half_segment_m: f64,
    /// End-lobe arcs per visit (none: one lobe after the other).
    pub lobe_turns: Option<usize>,
    /// The largest distance from a point of the region to the path (m).
    pub largest_gap_m: f64,
    /// The belief's mass inside the region.
    pub covered_mass: f64,
}

/// A search by pecks (lift, step, press), in place of a pattern.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PeckRecord {
    /// How many pecks are planned.
    pub count: usize,
    /// The radius each catches within (m): half the capture width.
    pub reach_m: f64,
    /// The belief's mass they catch.
    pub covered_mass: f64,
    /// The expected number until the hole is caught (every peck for the
    /// mass none catches).
    pub expected_count: f64,
    /// Their offsets, in order (target plane, m).
    pub points_m: Vec<[f64; 2]>,
}

/// The rotation search of `insert pins=2` about the first pin's axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RotationSearchRecord {
    /// Mean of ψ, the second feature's angular misalignment (rad).
    pub psi_mean_rad: f64,
    /// Its σ (rad).
    pub psi_sigma_rad: f64,
    /// `rotate-bound`, in σ.
    pub bound_sigma: f64,
    /// The step between turns (rad).
    pub step_rad: f64,
    /// The turns the part is given, in search order (rad).
    pub turns_rad: Vec<f64>,
    /// The time each further turn costs to lift off and approach (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reposition_s: Option<f64>,
    /// Patterns followed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub passes: Option<usize>,
    /// The turn at which the part went in (rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub found_at_turn_rad: Option<f64>,
}

/// The second pair of `insert pins=2`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SecondPinRecord {
    /// Mean misalignment of the second feature once the first is aligned
    /// (target plane, m).
    pub misalignment_mean_m: [f64; 2],
    /// The largest σ of it (m).
    pub misalignment_sigma_m: f64,
    /// That σ as a rotation about the first feature's axis (rad).
    pub rotation_sigma_rad: f64,
    /// `rotate-bound`, in σ.
    pub rotate_bound_sigma: f64,
    /// Mean plus `rotate-bound` σ of the misalignment (m).
    pub reach_m: f64,
    /// The true misalignment, when the cell knows it (m).
    pub true_misalignment_m: Option<[f64; 2]>,
    /// The rotation search, when the clearance does not absorb the reach.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation_search: Option<RotationSearchRecord>,
}

/// `insert pin A.F onto B.F` and `insert pins=2 A onto B`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct InsertRecord {
    /// The radial clearance (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clearance_m: Option<f64>,
    /// The pattern's spacing (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spacing_m: Option<f64>,
    /// Mean offset of the held feature from the target's (target plane, m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_mean_m: Option<[f64; 2]>,
    /// Its covariance (m²).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_cov_m2: Option<[[f64; 2]; 2]>,
    /// σ1/σ2 of the offset belief.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_ratio: Option<f64>,
    /// The region searched.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub region: Option<RegionRecord>,
    /// The pattern and its coverage.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pattern: Option<PatternRecord>,
    /// Pecks in place of the pattern, for a target free on a pin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pecks: Option<PeckRecord>,
    /// The predicted expected search time of the search that runs (s): the
    /// pattern's, with the turns of a rotation search, or the pecks'.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub predicted_expected_time_s: Option<f64>,
    /// The lower bound on any search of the offset belief (s): the 2-D
    /// bound `2π √det S / (w v)`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower_bound_offset_s: Option<f64>,
    /// With a rotation search, the lower bound on any search of the joint
    /// belief of (offset, turn) (s): the larger of the 3-D bound, a turn
    /// catching the second feature within the plan's reach either side,
    /// and the offset's own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower_bound_offset_turn_s: Option<f64>,
    /// The effective capture width (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capture_width_m: Option<f64>,
    /// The share of the fitted region kept where the held face carries the
    /// other end (1: all of it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub region_scale: Option<f64>,
    /// The planned tool pose at contact.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact_tool: Option<PoseRecord>,
    /// The path, for pictures: at most 400 of its points (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path_m: Option<Vec<[f64; 2]>>,
    /// The second pair, with two pins.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub second_pin: Option<SecondPinRecord>,
    /// The true offset, when the cell knows it (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_offset_m: Option<[f64; 2]>,
    /// Its NEES under the offset belief (2 degrees of freedom).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_offset_nees: Option<f64>,
    /// Whether a pass half a spacing across was followed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub second_pass: Option<bool>,
    /// Search time from the first contact (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub search_time_s: Option<f64>,
    /// Length of the path followed (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path_length_m: Option<f64>,
    /// Lift-offs on a caught rim.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub catches: Option<usize>,
    /// For a hole not found: the belief's mass the passes came within
    /// capture of.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covered_mass: Option<f64>,
    /// Where the pattern was when the depth dropped (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub found_at_offset_m: Option<[f64; 2]>,
    /// How far the held feature went past the target's end (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_m: Option<f64>,
    /// How short of full depth still counts (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_tolerance_m: Option<f64>,
    /// σ of the relative position once in (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relative_sigma_after_m: Option<f64>,
    /// σ1, σ2 of the relative position before the search (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relative_sigma_before_m: Option<[f64; 2]>,
}

impl InsertRecord {
    /// The lower bound of the search that ran (s): the joint bound with a
    /// rotation search, the offset's bound without.
    pub fn lower_bound_s(&self) -> Option<f64> {
        self.lower_bound_offset_turn_s.or(self.lower_bound_offset_s)
    }
}

/// `release PART`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ReleaseRecord {
    /// The tool pose the robot reported at release.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool: Option<PoseRecord>,
    /// How far the tool retreated (m).
    pub retreat_m: f64,
}

/// What `place` did: where it expected the surface, where it met it, and
/// the regrasp.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PlaceRecord {
    /// `table`, or the part it was placed onto.
    pub surface: String,
    /// The held part's face set down on it (`-z`, `+x`, …).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub face: Option<String>,
    /// Where the guarded descent started (tool pose, base).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub approach: Option<PoseRecord>,
    /// How far the belief expected the descent to go before contact (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub expected_travel_m: Option<f64>,
    /// σ of that distance: the held part's height in the hand, the arm's
    /// repeatability and the surface's height (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_travel_m: Option<f64>,
    /// How far it went (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub travelled_m: Option<f64>,
    /// The force the descent stopped at (N).
    pub press_n: f64,
    /// The tool pose at contact, where the part was let go and grasped again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact: Option<PoseRecord>,
    /// The regrasp where the part stands.
    pub regrasp: GraspRecord,
}

/// Why a planner refused a step before anything moved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Refusal {
    /// `insert pins=2`: the second feature's misalignment along the line of
    /// the features exceeds the clearance, and no turn about the first
    /// feature's axis closes it.
    MisalignedAlongPinLine {
        /// The misalignment's mean plus `rotate-bound` σ along the line (m).
        reach_m: f64,
        /// The radial clearance (m).
        clearance_m: f64,
        /// The target part.
        target: String,
    },
    /// `insert pins=2`: the rotation search would take more turns than a
    /// search may.
    TooManyTurns {
        /// Turns the plan needs.
        turns: usize,
        /// Turns allowed.
        max: usize,
        /// ±`rotate-bound` σ of the rotation belief (rad).
        reach_rad: f64,
        /// The target part.
        target: String,
    },
    /// `grasp planar` of a mesh part lying on a side: the planar squeeze
    /// holds a part standing on its `-z` side.
    NotUpright {
        /// The part.
        part: String,
        /// The angle of its +z from up (rad).
        tilt_rad: f64,
    },
    /// `grasp planar`: the pads' plane misses the part's section.
    NoSection {
        /// The part.
        part: String,
        /// The plane's height in the part's frame (m).
        height_m: f64,
    },
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::MisalignedAlongPinLine {
                reach_m,
                clearance_m,
                target,
            } => write!(
                f,
                "the second pin may lie {:.2} mm along the line of the pins from its hole, beyond the {:.2} mm clearance: no turn about the first pin closes that; localize {target} better first (e.g. `touch localize {target}`)",
                reach_m * 1e3,
                clearance_m * 1e3
            ),
            Refusal::TooManyTurns {
                turns,
                max,
                reach_rad,
                target,
            } => write!(
                f,
                "the rotation search needs {turns} turns over ±{:.2}° (at most {max}); localize {target} better first (e.g. `touch localize {target}`)",
                reach_rad.to_degrees()
            ),
            Refusal::NotUpright { part, tilt_rad } => write!(
                f,
                "{part} stands with its +z {:.0}° from up; a planar grasp of a mesh part holds it standing on its -z side",
                tilt_rad.to_degrees()
            ),
            Refusal::NoSection { part, height_m } => write!(
                f,
                "the pads' plane at z = {:.1} mm in {part}'s frame misses the part",
                height_m * 1e3
            ),
        }
    }
}

/// A 3 × 3 matrix as rows, for JSON.
pub fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}
