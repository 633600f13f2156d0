//! The trace of a run: per step the outcome, the times, the conversions and
//! approximations, and every part's belief (with the truth and its NEES when
//! the cell knows it). Serialised by `run --json` (schema:
//! `docs/trace.schema.json`) and drawn as the step table of LANGUAGE.md.

use super::store::{Frame, PartBelief, Representation};
use crate::belief::PoseGaussian;
use crate::cell::{CellError, GroundTruth};
pub use crate::record::{PoseRecord, Refusal};
use crate::record::{StepDetails, rows};
use nalgebra::Isometry3;
use schemars::JsonSchema;
use serde::Serialize;
use std::collections::BTreeMap;

/// σ per axis of the part's own frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct SigmaRecord {
    /// σ along the part's x (m).
    pub x_m: f64,
    /// σ along the part's y (m).
    pub y_m: f64,
    /// σ along the part's z (m).
    pub z_m: f64,
    /// σ of the rotation about the part's x (rad).
    pub rx_rad: f64,
    /// σ of the rotation about the part's y (rad).
    pub ry_rad: f64,
    /// σ of the rotation about the part's z (rad).
    pub rz_rad: f64,
}

impl SigmaRecord {
    /// σ along an axis: 0–2 translation x y z, 3–5 rotation.
    pub fn get(&self, index: usize) -> f64 {
        [
            self.x_m,
            self.y_m,
            self.z_m,
            self.rx_rad,
            self.ry_rad,
            self.rz_rad,
        ][index]
    }
}

/// One part's belief after a step.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct PartRecord {
    /// `base` or `gripper`.
    pub frame: Frame,
    /// `gaussian` or `particles`.
    pub representation: &'static str,
    /// The particle count, for particles.
    pub particles: Option<usize>,
    /// The mean pose (for particles: the Karcher mean).
    pub mean: PoseRecord,
    /// σ per axis in the part's frame.
    pub sigma_part_frame: SigmaRecord,
    /// Rotation covariance in the part's frame (rad²).
    pub cov_rot_part_frame: [[f64; 3]; 3],
    /// Translation covariance in the part's frame (m²).
    pub cov_trans_part_frame: [[f64; 3]; 3],
    /// √det of the 6×6 covariance (m³·rad³).
    pub volume: f64,
    /// The true pose in the belief's frame, when the cell knows it.
    pub truth: Option<PoseRecord>,
    /// The NEES of the truth under the belief.
    pub nees: Option<f64>,
    /// Its degrees of freedom (the rank of the covariance).
    pub nees_dof: Option<usize>,
    /// The position covariance in the belief frame's xy plane (m²): the
    /// table plane for a belief in the base.
    pub cov_xy: [[f64; 2]; 2],
    /// For particles: up to 200 of their positions in that plane (m),
    /// drawn in proportion to their weights.
    pub samples_xy_m: Option<Vec<[f64; 2]>>,
}

/// Particles shown in a trace, at most.
const SHOWN_PARTICLES: usize = 200;

impl PartRecord {
    /// The record of a belief, with the truth when known. `symmetries`
    /// are the turns of the part's frame that map the part onto itself
    /// (the identity alone for a part without any): its truth is then the
    /// equivalent pose nearest the belief, as no measurement can tell them
    /// apart.
    pub fn of(
        name: &str,
        belief: &PartBelief,
        truth: Option<&dyn GroundTruth>,
        symmetries: &[Isometry3<f64>],
    ) -> Option<PartRecord> {
        let (gaussian, particles) = match &belief.representation {
            Representation::Gaussian(g) => (g.clone(), None),
            Representation::Particles(p) => (p.fit_gaussian().ok()?, Some(p.len())),
        };
        let mut record =
            PartRecord::from_gaussian(name, belief.frame, &gaussian, particles, truth, symmetries);
        if let Representation::Particles(p) = &belief.representation {
            let picks = p
                .weights()
                .systematic_with_offset(SHOWN_PARTICLES.min(p.len()), 0.5);
            record.samples_xy_m = Some(
                picks
                    .iter()
                    .map(|&i| [p.poses()[i].translation.x, p.poses()[i].translation.y])
                    .collect(),
            );
        }
        Some(record)
    }

    fn from_gaussian(
        name: &str,
        frame: Frame,
        gaussian: &PoseGaussian,
        particles: Option<usize>,
        truth: Option<&dyn GroundTruth>,
        symmetries: &[Isometry3<f64>],
    ) -> PartRecord {
        let part_frame = gaussian.in_part_frame();
        let s = part_frame.sigmas();
        let true_pose = truth
            .and_then(|t| match frame {
                Frame::Base => t.part_in_base(name),
                Frame::Gripper => t.part_in_gripper(name),
            })
            .map(|t| {
                crate::geometry::symmetry::nearest_equivalent(&t, symmetries, |e| {
                    gaussian.nees(e).0
                })
            });
        let nees = true_pose.map(|t| gaussian.nees(&t));
        PartRecord {
            frame,
            representation: if particles.is_some() {
                "particles"
            } else {
                "gaussian"
            },
            particles,
            mean: PoseRecord::from(gaussian.mean()),
            sigma_part_frame: SigmaRecord {
                x_m: s.trans.x,
                y_m: s.trans.y,
                z_m: s.trans.z,
                rx_rad: s.rot.x,
                ry_rad: s.rot.y,
                rz_rad: s.rot.z,
            },
            cov_rot_part_frame: rows(part_frame.cov_rot()),
            cov_trans_part_frame: rows(part_frame.cov_trans()),
            volume: gaussian.volume(),
            truth: true_pose.as_ref().map(PoseRecord::from),
            nees: nees.map(|(n, _)| n),
            nees_dof: nees.map(|(_, d)| d),
            cov_xy: {
                let c = gaussian.cov_trans();
                [[c[(0, 0)], c[(0, 1)]], [c[(1, 0)], c[(1, 1)]]]
            },
            samples_xy_m: None,
        }
    }
}

/// What a step's outcome was. Expected failures are outcomes, not errors.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum StepOutcome {
    /// The step did what it should.
    Ok,
    /// The search pattern covered its region without finding the hole.
    HoleNotFound {
        /// The belief mass the pattern covered.
        covered_mass: f64,
    },
    /// The hole was found but the part stuck before reaching depth.
    Jammed {
        /// How deep it went past the hole's mouth (m).
        depth_m: f64,
    },
    /// A measurement no hypothesis of the belief explains.
    MeasurementInconsistent {
        /// What was measured and what was expected.
        detail: String,
    },
    /// The gripper closed on nothing.
    GraspMissed {
        /// The finger width (m).
        width: f64,
    },
    /// The planner refused the step before anything moved.
    Refused {
        /// Why.
        reason: Refusal,
    },
    /// The cell reported a fault; nothing was commanded after it.
    CellFault {
        /// The fault, with its measured numbers.
        error: CellError,
    },
    /// The run was cancelled during the step; the motion in progress
    /// stopped and nothing was commanded after it.
    Cancelled,
    /// This build cannot run the step.
    NotAvailable {
        /// What is missing.
        what: String,
    },
}

impl StepOutcome {
    /// True for [`StepOutcome::Ok`].
    pub fn is_ok(&self) -> bool {
        matches!(self, StepOutcome::Ok)
    }

    /// A short word for the table.
    pub fn word(&self) -> &'static str {
        match self {
            StepOutcome::Ok => "ok",
            StepOutcome::HoleNotFound { .. } => "hole not found",
            StepOutcome::Jammed { .. } => "jammed",
            StepOutcome::MeasurementInconsistent { .. } => "inconsistent",
            StepOutcome::GraspMissed { .. } => "grasp missed",
            StepOutcome::Refused { .. } => "refused",
            StepOutcome::CellFault { .. } => "cell fault",
            StepOutcome::Cancelled => "cancelled",
            StepOutcome::NotAvailable { .. } => "not available",
        }
    }
}

/// One step of a run.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct StepRecord {
    /// 0-based index in the task.
    pub index: usize,
    /// The label, if any.
    pub label: Option<String>,
    /// The verb.
    pub verb: &'static str,
    /// The source line.
    pub line: usize,
    /// The step's source text.
    pub text: String,
    /// What happened.
    pub outcome: StepOutcome,
    /// Cell time the step took (s).
    pub cell_time_s: f64,
    /// Wall time spent outside the cell: estimators and conversions (s).
    pub compute_time_s: f64,
    /// Wall time spent inside the cell's calls (s): for a simulated cell,
    /// what its cell time cost.
    pub cell_wall_time_s: f64,
    /// Representation changes.
    pub conversions: Vec<String>,
    /// Approximations made.
    pub approximations: Vec<String>,
    /// The parts this step acted on.
    pub subjects: Vec<String>,
    /// Every part's belief after the step.
    pub parts: BTreeMap<String, PartRecord>,
    /// The relative beliefs the task's expectations ask about (`expect A
    /// relative to B`), after the step.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub relative: Vec<RelativeRecord>,
    /// What the step measured, by its kind.
    pub details: StepDetails,
}

/// A part's pose in another's frame after a step, drawn jointly from the
/// belief store.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct RelativeRecord {
    /// The part.
    pub part: String,
    /// The part whose frame it is expressed in.
    pub relative_to: String,
    /// The mean pose of `part` in `relative_to`'s frame.
    pub mean: PoseRecord,
    /// σ per axis of `relative_to`'s frame (translation, and rotation
    /// perturbations about its axes).
    pub sigma: SigmaRecord,
    /// √det of the 6×6 covariance (m³·rad³).
    pub volume: f64,
    /// The true relative pose, when the cell knows it.
    pub truth: Option<PoseRecord>,
    /// The NEES of the truth under the relative belief.
    pub nees: Option<f64>,
    /// Its degrees of freedom.
    pub nees_dof: Option<usize>,
    /// How the two were drawn: `jointly through `camera`` or
    /// `independently`.
    pub drawn: String,
}

/// The result of one expectation.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct ExpectationRecord {
    /// The expectation's text.
    pub text: String,
    /// Its line.
    pub line: usize,
    /// Whether it held in this run.
    pub passed: bool,
    /// The measured value (m, rad, or a fraction), when there was one.
    pub measured: Option<f64>,
    /// Why it could not be measured, when it could not.
    pub note: Option<String>,
    /// `in P% of runs`, as a fraction.
    pub min_pass_rate: Option<f64>,
}

/// How the run ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum RunOutcome {
    /// Every step succeeded and every expectation held.
    Succeeded,
    /// Every step succeeded; an expectation did not hold.
    ExpectationFailed,
    /// A step did not succeed; the run stopped there.
    StepFailed,
    /// The run was cancelled (Ctrl-C, or its token from another thread).
    Cancelled,
}

/// A whole run.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
#[schemars(
    title = "sigmatask run trace",
    description = "One run of a task (`sigmatask run FILE --json OUT`). Lengths in m, angles in rad, forces in N, times in s."
)]
pub struct Trace {
    /// The task's name.
    pub task: String,
    /// The run's seed.
    pub seed: u64,
    /// The cell's name.
    pub cell: String,
    /// How it ended.
    pub outcome: RunOutcome,
    /// The steps that ran, in order (a failed step is the last).
    pub steps: Vec<StepRecord>,
    /// Every expectation, in source order.
    pub expectations: Vec<ExpectationRecord>,
    /// What the cell measured of its motions over the run (largest contact
    /// force, tool speed, search excursion), where it measures them.
    pub extremes: Option<crate::cell::Extremes>,
    /// The cell's `[limits]` on the same three figures.
    pub limits: crate::cell::Extremes,
}

impl Trace {
    /// The JSON Schema of a trace, as `docs/trace.schema.json` holds it.
    pub fn json_schema() -> String {
        let mut schema = schemars::generate::SchemaSettings::draft2020_12()
            .into_generator()
            .into_root_schema_for::<Trace>();
        schema.insert(
            "$id".to_string(),
            "https://sigmatask.invalid/trace.schema.json".into(),
        );
        serde_json::to_string_pretty(&schema).unwrap_or_default() + "\n"
    }

    /// The trace as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|_| "{}".to_string())
    }

    /// The step table of LANGUAGE.md: one row per step and part it acted
    /// on, σ in mm and degrees in the part's frame, the shrink of σx and of
    /// the volume against the step before, the conversions, the outcome and
    /// the times; then each expectation.
    pub fn table(&self) -> String {
        let mut out = String::new();
        out.push_str(&format!(
            "{:>2}  {:<34} {:<6} {:<15} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6}  {:>8} {:>8}  {:<14} {:>7} {:>8}\n",
            "#", "step", "part", "belief", "σx mm", "σy", "σz", "σrx °", "σry", "σrz", "shrink x", "vol", "outcome", "cell s", "compute"
        ));
        let mut previous: Option<&BTreeMap<String, PartRecord>> = None;
        for step in &self.steps {
            let mut first = true;
            let subjects: Vec<&String> = if step.subjects.is_empty() {
                Vec::new()
            } else {
                step.subjects.iter().collect()
            };
            let step_text: String = step.text.chars().take(34).collect();
            let tail = format!(
                "{:<14} {:>7.2} {:>6.2}ms",
                step.outcome.word(),
                step.cell_time_s,
                step.compute_time_s * 1e3
            );
            if subjects.is_empty() {
                out.push_str(&format!(
                    "{:>2}  {:<34} {:<6} {:<15} {:>73}  {}\n",
                    step.index + 1,
                    step_text,
                    "",
                    "",
                    "",
                    tail
                ));
            }
            for part in subjects {
                let (index, text) = if first {
                    ((step.index + 1).to_string(), step_text.clone())
                } else {
                    (String::new(), String::new())
                };
                match step.parts.get(part) {
                    Some(record) => {
                        let s = &record.sigma_part_frame;
                        let before = previous.and_then(|p| p.get(part));
                        let shrink_x = before
                            .map(|b| {
                                format!("{:.0}%", 100.0 * (1.0 - s.x_m / b.sigma_part_frame.x_m))
                            })
                            .unwrap_or_else(|| "—".to_string());
                        let shrink_v = before
                            .filter(|b| b.volume > 0.0)
                            .map(|b| format!("{:.0}%", 100.0 * (1.0 - record.volume / b.volume)))
                            .unwrap_or_else(|| "—".to_string());
                        let belief = match record.particles {
                            Some(n) => format!("{n} particles"),
                            None => "Gaussian".to_string(),
                        };
                        out.push_str(&format!(
                            "{:>2}  {:<34} {:<6} {:<15} {:>6.2} {:>6.2} {:>6.2} {:>6.3} {:>6.3} {:>6.3}  {:>8} {:>8}  {}\n",
                            index,
                            text,
                            part,
                            belief,
                            s.x_m * 1e3,
                            s.y_m * 1e3,
                            s.z_m * 1e3,
                            s.rx_rad.to_degrees(),
                            s.ry_rad.to_degrees(),
                            s.rz_rad.to_degrees(),
                            shrink_x,
                            shrink_v,
                            if first { tail.as_str() } else { "" }
                        ));
                    }
                    None => out.push_str(&format!(
                        "{:>2}  {:<34} {:<6} {:<15} {:>73}  {}\n",
                        index,
                        text,
                        part,
                        "no belief",
                        "",
                        if first { tail.as_str() } else { "" }
                    )),
                }
                first = false;
            }
            for line in step.conversions.iter().chain(&step.approximations) {
                out.push_str(&format!("    ↳ {line}\n"));
            }
            match &step.outcome {
                StepOutcome::CellFault { error } => {
                    out.push_str(&format!("    ↳ cell fault: {error}\n"));
                }
                StepOutcome::Refused { reason } => {
                    out.push_str(&format!("    ↳ refused: {reason}\n"));
                }
                StepOutcome::NotAvailable { what } => {
                    out.push_str(&format!("    ↳ not available: {what}\n"));
                }
                _ => {}
            }
            previous = Some(&step.parts);
        }
        let cell: f64 = self.steps.iter().map(|s| s.cell_time_s).sum();
        let wall: f64 = self.steps.iter().map(|s| s.cell_wall_time_s).sum();
        if cell > 0.0 && wall > 0.0 {
            out.push_str(&format!(
                "\ncell time {cell:.1} s in {wall:.2} s of wall time ({:.0}× real time)\n",
                cell / wall
            ));
        }
        if let Some(e) = &self.extremes {
            let l = &self.limits;
            out.push_str(&format!(
                "largest contact force {:.1} N (limit {:.0}), tool speed {:.3} m/s (limit {:.2}), search excursion {:.1} mm (limit {:.0})\n",
                e.max_contact_force_n,
                l.max_contact_force_n,
                e.max_tool_speed_m_s,
                l.max_tool_speed_m_s,
                e.max_search_excursion_m * 1e3,
                l.max_search_excursion_m * 1e3,
            ));
        }
        if !self.expectations.is_empty() {
            out.push('\n');
        }
        for e in &self.expectations {
            let measured = match (e.measured, &e.note) {
                (Some(v), _) => format!("   (measured {})", format_measured(&e.text, v)),
                (None, Some(note)) => format!("   ({note})"),
                (None, None) => String::new(),
            };
            out.push_str(&format!(
                "{}  line {:>3}  {}{measured}\n",
                if e.passed { "PASS" } else { "FAIL" },
                e.line,
                e.text
            ));
        }
        out
    }
}

/// A measured value in the unit the expectation reads best in.
fn format_measured(text: &str, value: f64) -> String {
    if text.contains("shrink") {
        format!("{:.1}%", value * 100.0)
    } else if text.contains("sigma(r") {
        format!("{:.3} deg", value.to_degrees())
    } else if text.contains("sigma(") {
        format!("{:.3} mm", value * 1e3)
    } else {
        format!("{value}")
    }
}
