//! The typed task: what the checker proves and the executor runs.
//!
//! Every quantity is in SI (`f64`: m, rad, N, s, m/s), every name resolved to
//! an index, every step in source order with its options filled in from
//! documented defaults.

pub use crate::geometry::PartShape;
use crate::syntax::Span;
use nalgebra::Vector3;
use serde::Serialize;

/// Index of a part in [`Task::parts`].
pub type PartId = usize;
/// Index of a feature in [`Part::features`].
pub type FeatureId = usize;
/// Index of a step in [`Task::steps`].
pub type StepId = usize;

/// A checked task.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Task {
    /// The name of `task NAME`.
    pub name: String,
    /// The cell file named by `cell "PATH"`, as written (relative to the task file).
    pub cell: Option<String>,
    /// The parts, in declaration order.
    pub parts: Vec<Part>,
    /// The steps, in execution order.
    pub steps: Vec<Step>,
    /// The expectations, in source order.
    pub expectations: Vec<Expectation>,
}

impl Task {
    /// The part with this name.
    pub fn part_named(&self, name: &str) -> Option<PartId> {
        self.parts.iter().position(|p| p.name == name)
    }
}

/// A part of known geometry. A box's frame is at its centre, z up; a
/// mesh's is the file's own frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Part {
    /// The part's name.
    pub name: String,
    /// The box's full side lengths along the part's x, y, z (m); for a
    /// mesh, its bounds' side lengths.
    pub size: Vector3<f64>,
    /// The solid: a box, or a mesh proved closed, oriented and carrying
    /// its declared holes and pin seats.
    pub shape: PartShape,
    /// A mesh's file, as written (relative to the task file).
    pub mesh_file: Option<String>,
    /// Clamped in the cell: never moves.
    pub fixed: bool,
    /// Pins and holes, in declaration order.
    pub features: Vec<Feature>,
    /// Where the part is declared.
    pub span: Span,
}

/// Pin or hole.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FeatureKind {
    /// Stands out of the part along its z axis.
    Pin,
    /// Goes into the part along its z axis.
    Hole,
}

/// A cylindrical feature, its axis along the part's z.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Feature {
    /// The feature's name.
    pub name: String,
    /// Pin or hole.
    pub kind: FeatureKind,
    /// The centre of the feature's base, in the part's frame (m).
    pub position_in_part: Vector3<f64>,
    /// The way the feature faces along the part's z (±1): a pin stands out
    /// and a hole opens this way. A box's is the sign of the feature's z; a
    /// mesh's is found on the mesh.
    pub outward: f64,
    /// Radius (m).
    pub radius: f64,
    /// A pin's length or a hole's depth (m).
    pub length: f64,
    /// Where the feature is declared.
    pub span: Span,
}

/// One step of the task.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Step {
    /// The step's label, if it has one.
    pub label: Option<String>,
    /// What the step does.
    pub kind: StepKind,
    /// The 1-based line where the step starts.
    pub line: usize,
    /// The step's text in the source.
    pub span: Span,
    /// The step's source text, whitespace folded, comment removed.
    pub text: String,
}

impl Step {
    /// The step's verb as the language spells it.
    pub fn verb(&self) -> &'static str {
        self.kind.verb()
    }

    /// The label, or the verb when the step has no label.
    pub fn name(&self) -> &str {
        self.label.as_deref().unwrap_or(self.verb())
    }
}

/// The search pattern of an insertion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Spiral {
    /// Archimedean spiral from the mean, its arms `pitch` apart.
    Circular,
    /// Gap-free pattern following the level sets of the belief.
    Elliptical,
}

/// Options of the compliant search of an insertion (SI).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SearchOptions {
    /// The pattern.
    pub spiral: Spiral,
    /// The search region covers the `coverage` σ mass of the belief.
    pub coverage_sigma: f64,
    /// Path spacing (m); `None`: the cell's `[search] spacing_ratio` × the
    /// radial clearance.
    pub pitch: Option<f64>,
    /// Press force along the insertion axis (N).
    pub force: f64,
    /// Path speed (m/s).
    pub speed: f64,
    /// Give up after this long (s).
    pub timeout: f64,
}

/// One feature of the held part matched with one of the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct FeaturePair {
    /// The held part's feature.
    pub moving: FeatureId,
    /// The target part's feature.
    pub target: FeatureId,
}

/// `insert pin …` or `insert pins=N …`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Insert {
    /// The held part.
    pub moving: PartId,
    /// The part it goes onto.
    pub target: PartId,
    /// The matched features; the first is found by the search pattern.
    pub pairs: Vec<FeaturePair>,
    /// The search.
    pub search: SearchOptions,
    /// For several pins: search the rotation about the first pin's axis
    /// within ±`rotate_bound_sigma` σ of the rotation belief (`rotate-bound`,
    /// default [`defaults::ROTATE_BOUND_SIGMA`](super::defaults::ROTATE_BOUND_SIGMA);
    /// unused with one pin).
    pub rotate_bound_sigma: f64,
}

/// What a step does, with its options in SI.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "verb", rename_all = "lowercase")]
pub enum StepKind {
    /// `calibrate CAMERA handeye [pairs=N]`
    Calibrate {
        /// The camera.
        camera: String,
        /// The number of robot/pattern pose pairs.
        pairs: usize,
    },
    /// `locate PART via CAMERA [samples=N]`
    Locate {
        /// The part.
        part: PartId,
        /// The camera.
        camera: String,
        /// Monte Carlo samples of the camera's uncertainty.
        samples: usize,
    },
    /// `grasp PART planar [particles=N] [force=F] [sigma-width=L]`
    Grasp {
        /// The part.
        part: PartId,
        /// Particles of the grasp filter.
        particles: usize,
        /// Grip force (N).
        force: f64,
        /// Finger-width measurement noise σ_d (m).
        sigma_width: f64,
    },
    /// `touch localize PART [touches=N] [particles=N]`
    Touch {
        /// The part.
        part: PartId,
        /// Number of touches.
        touches: usize,
        /// Particles of the posterior the Scaling Series returns.
        particles: usize,
    },
    /// `insert …`
    Insert(Insert),
    /// `release PART`
    Release {
        /// The part.
        part: PartId,
    },
    /// `place PART on table` or `place PART onto OTHER [press=F]`: set the
    /// held part down on a known surface, let go, and grasp it again where
    /// it stands, with the grasp that took it.
    Place {
        /// The held part.
        part: PartId,
        /// What it is set down on.
        surface: PlaceSurface,
        /// The force the contact is detected at (N).
        press: f64,
        /// The grasp filter's particles for the regrasp.
        particles: usize,
        /// The regrasp's grip force (N).
        force: f64,
        /// The regrasp's finger-width σ (m).
        sigma_width: f64,
    },
}

/// What `place` sets a part down on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(tag = "kind", content = "part", rename_all = "snake_case")]
pub enum PlaceSurface {
    /// The cell's table.
    Table,
    /// The top face of another part (its face whose normal is nearest the
    /// base's +z).
    Onto(PartId),
}

impl StepKind {
    /// The parts the step acts on or measures.
    pub fn parts(&self) -> Vec<PartId> {
        match self {
            StepKind::Calibrate { .. } => Vec::new(),
            StepKind::Locate { part, .. }
            | StepKind::Grasp { part, .. }
            | StepKind::Touch { part, .. }
            | StepKind::Release { part } => vec![*part],
            StepKind::Insert(insert) => vec![insert.moving, insert.target],
            StepKind::Place { part, surface, .. } => match surface {
                PlaceSurface::Table => vec![*part],
                PlaceSurface::Onto(other) => vec![*part, *other],
            },
        }
    }

    /// The step's verb as the language spells it.
    pub fn verb(&self) -> &'static str {
        match self {
            StepKind::Calibrate { .. } => "calibrate",
            StepKind::Locate { .. } => "locate",
            StepKind::Grasp { .. } => "grasp",
            StepKind::Touch { .. } => "touch",
            StepKind::Insert(_) => "insert",
            StepKind::Release { .. } => "release",
            StepKind::Place { .. } => "place",
        }
    }
}

/// A pose axis in the part's own frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
#[allow(missing_docs)]
pub enum Axis {
    X,
    Y,
    Z,
    Rx,
    Ry,
    Rz,
}

impl Axis {
    /// All six axes, translation first.
    pub const ALL: [Axis; 6] = [Axis::X, Axis::Y, Axis::Z, Axis::Rx, Axis::Ry, Axis::Rz];

    /// The axis's spelling.
    pub fn name(self) -> &'static str {
        match self {
            Axis::X => "x",
            Axis::Y => "y",
            Axis::Z => "z",
            Axis::Rx => "rx",
            Axis::Ry => "ry",
            Axis::Rz => "rz",
        }
    }

    /// True for rx, ry, rz.
    pub fn is_rotation(self) -> bool {
        matches!(self, Axis::Rx | Axis::Ry | Axis::Rz)
    }

    /// 0, 1, 2 for x/rx, y/ry, z/rz.
    pub fn index(self) -> usize {
        match self {
            Axis::X | Axis::Rx => 0,
            Axis::Y | Axis::Ry => 1,
            Axis::Z | Axis::Rz => 2,
        }
    }
}

/// What a belief expectation measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(tag = "measure", content = "axis", rename_all = "snake_case")]
pub enum Measure {
    /// σ along an axis after the step (m or rad).
    Sigma(Axis),
    /// 1 − σ_after/σ_before along an axis, over the step (a fraction).
    Shrink(Axis),
    /// 1 − V_after/V_before with V = √det Σ, over the step (a fraction).
    ShrinkVolume,
}

/// A comparison of a measured value with a bound.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Comparison {
    /// `<=`
    AtMost,
    /// `<`
    Below,
    /// `>=`
    AtLeast,
    /// `>`
    Above,
}

impl Comparison {
    /// Whether `measured` satisfies the comparison with `bound`.
    ///
    /// ```
    /// use sigmatask::check::Comparison;
    /// assert!(Comparison::AtLeast.holds(0.8, 0.8));
    /// assert!(!Comparison::Below.holds(1.0, 1.0));
    /// ```
    pub fn holds(self, measured: f64, bound: f64) -> bool {
        match self {
            Comparison::AtMost => measured <= bound,
            Comparison::Below => measured < bound,
            Comparison::AtLeast => measured >= bound,
            Comparison::Above => measured > bound,
        }
    }

    /// The comparison's spelling.
    pub fn symbol(self) -> &'static str {
        match self {
            Comparison::AtMost => "<=",
            Comparison::Below => "<",
            Comparison::AtLeast => ">=",
            Comparison::Above => ">",
        }
    }
}

/// What an expectation tests.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ExpectationKind {
    /// A measure of a part's belief after a step, compared with a bound (SI
    /// or a fraction).
    Belief {
        /// The part.
        part: PartId,
        /// `relative to OTHER`: measured on the part's pose in `OTHER`'s
        /// frame, on `OTHER`'s axes.
        relative_to: Option<PartId>,
        /// The step.
        step: StepId,
        /// What is measured.
        measure: Measure,
        /// How it is compared.
        comparison: Comparison,
        /// The bound (m, rad, or a fraction for shrinks).
        bound: f64,
    },
    /// The step's outcome is success.
    Succeeds {
        /// The step.
        step: StepId,
    },
}

/// An expectation, evaluated on the trace after a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Expectation {
    /// The expectation's source text.
    pub text: String,
    /// The 1-based line.
    pub line: usize,
    /// What it tests.
    pub kind: ExpectationKind,
    /// `in P% of runs` as a fraction; `None`: in every run.
    pub min_pass_rate: Option<f64>,
}

/// What the checker needs to know of the cell the task will run in.
#[derive(Debug, Clone, PartialEq)]
pub struct CellFacts {
    /// The cell's name, for messages ("the built-in simulated cell").
    pub name: String,
    /// The cameras the cell has.
    pub cameras: Vec<String>,
    /// The widest opening of the gripper (m).
    pub gripper_max_opening: f64,
    /// Whether the cell states its table (`[table]`), which `place … on
    /// table` needs.
    pub has_table: bool,
}
