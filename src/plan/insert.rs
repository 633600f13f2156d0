//! The insertion's plan: pure functions from the beliefs' draws and the
//! features' geometry to what the search does. Knows no cell and no
//! executor; `exec::insert` runs what these plan.
//!
//! - [`contact_pose`]: the tool pose that puts the held feature on the
//!   target's axis, at the means.
//! - [`offset_draws`]: where the held feature lies relative to the
//!   target's, per joint draw of the held belief, the robot's error and the
//!   target's belief (exact in distribution).
//! - [`SearchRegion::fit`]: the minimum-area ellipse enclosing the coverage
//!   mass of the draws, cut to where the held part's face still carries the
//!   other feature's end.
//! - [`plan_second_pin`] and [`RotationPlan`]: with two pairs, whether the
//!   clearance absorbs the second feature's misalignment, the turns of a
//!   rotation search about the first feature's axis when it does not, and
//!   the typed refusals when no turn can help.

use crate::belief::moments::{mean_cov, mean_sd};
use crate::model::{FeatureGeometry, FeatureShape};
use crate::record::{Refusal, RotationSearchRecord, SecondPinRecord};
use crate::search::Ellipse;
use crate::search::region::coverage_region;
use nalgebra::{Isometry3, Matrix2, Point3, Translation3, Unit, UnitQuaternion, Vector2, Vector3};

/// The point of a feature where pin meets hole: a pin's tip, a hole's
/// mouth; and its outward direction along the part's z (±1).
pub fn feature_end(feature: &FeatureGeometry) -> (Vector3<f64>, f64) {
    let outward = if feature.position.z >= 0.0 { 1.0 } else { -1.0 };
    match feature.shape {
        FeatureShape::Pin => (
            feature.position + Vector3::z() * outward * feature.length,
            outward,
        ),
        FeatureShape::Hole => (feature.position, outward),
    }
}

/// The radial clearance between a held feature and its mate (m).
pub fn clearance(moving: &FeatureGeometry, target: &FeatureGeometry) -> f64 {
    match (moving.shape, target.shape) {
        (FeatureShape::Hole, FeatureShape::Pin) => moving.radius - target.radius,
        _ => target.radius - moving.radius,
    }
}

/// The smallest rotation taking unit vector `from` to `to`.
pub fn turning(from: &Vector3<f64>, to: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(from, to).unwrap_or_else(UnitQuaternion::identity)
}

/// A pose turned by `a` about `axis` through `pivot` (the planned meeting
/// point of the first pair): the held feature stays where it was.
pub fn turned_about(
    pose: &Isometry3<f64>,
    pivot: &Point3<f64>,
    axis: &Vector3<f64>,
    a: f64,
) -> Isometry3<f64> {
    let q = UnitQuaternion::from_axis_angle(&Unit::new_normalize(*axis), a);
    Isometry3::from_parts(
        Translation3::from(pivot.coords + q * (pose.translation.vector - pivot.coords)),
        q * pose.rotation,
    )
}

/// The held and target features of one pair, in their parts' frames.
#[derive(Debug, Clone, Copy)]
pub struct PairPoints {
    /// The held feature's end (held part's frame, m).
    pub moving: Vector3<f64>,
    /// The target feature's end (target's frame, m).
    pub target: Vector3<f64>,
}

/// Where an insertion brings the tool: the contact pose that puts the held
/// feature on the target feature's axis, at the beliefs' means.
#[derive(Debug, Clone, Copy)]
pub struct ContactPose {
    /// The target feature's outward axis (base frame).
    pub axis: Vector3<f64>,
    /// The target feature's end: where the held feature goes, and the pivot
    /// of a rotation search (base frame).
    pub goal: Point3<f64>,
    /// The tool at contact, turned so that the held feature's opening faces
    /// the target's (and, with two pairs, the line of the held features
    /// lies over the target's).
    pub contact_tool: Isometry3<f64>,
}

/// The contact pose for the tool now at `tool`, the held part at
/// `base_from_held` and the target at `base_from_target` (means), the held
/// feature's end opening along the held part's `moving_out` z and the
/// target's along its `target_out` z.
pub fn contact_pose(
    tool: &Isometry3<f64>,
    base_from_held: &Isometry3<f64>,
    base_from_target: &Isometry3<f64>,
    first: &PairPoints,
    second: Option<&PairPoints>,
    (moving_out, target_out): (f64, f64),
) -> ContactPose {
    let axis = base_from_target.rotation * (Vector3::z() * target_out);
    let opening = base_from_held.rotation * (Vector3::z() * moving_out);
    let align = turning(&opening, &(-axis));
    // With two pairs, also turn about the axis so that the line between the
    // held features lies over the line between the target's.
    let align = match second {
        Some(second) => {
            let flat = |v: Vector3<f64>| v - axis * axis.dot(&v);
            let held_line =
                flat(align * (base_from_held.rotation * (second.moving - first.moving)));
            let target_line = flat(base_from_target.rotation * (second.target - first.target));
            let angle = axis
                .dot(&held_line.cross(&target_line))
                .atan2(held_line.dot(&target_line));
            UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), angle) * align
        }
        None => align,
    };
    let point_now = base_from_held * Point3::from(first.moving);
    let point_turned =
        tool.translation.vector + align * (point_now.coords - tool.translation.vector);
    let goal = base_from_target * Point3::from(first.target);
    ContactPose {
        axis,
        goal,
        contact_tool: Isometry3::from_parts(
            Translation3::from(tool.translation.vector + (goal.coords - point_turned)),
            align * tool.rotation,
        ),
    }
}

/// The draws of an insertion's relative belief, one per joint draw.
#[derive(Debug, Clone, Default)]
pub struct OffsetDraws {
    /// The held feature's offset from the target's, in the target's plane
    /// (m).
    pub offsets: Vec<Vector2<f64>>,
    /// Its height above the target's end, outward (m).
    pub heights: Vec<f64>,
    /// With a second pair: the second feature's offset from its mate once
    /// the first pair is aligned (m).
    pub misalignments: Vec<Vector2<f64>>,
}

impl OffsetDraws {
    /// The offsets' mean and covariance.
    pub fn moments(&self) -> (Vector2<f64>, Matrix2<f64>) {
        mean_cov(&self.offsets)
    }

    /// σ of the height offset (m).
    pub fn height_sigma(&self) -> f64 {
        mean_sd(&self.heights).1
    }
}

/// The relative belief's draws: for each joint draw of the tool
/// (`base_from_gripper`), the held part (`gripper_from_part`) and the
/// target (`base_from_target`), where the first pair's held feature lies
/// from its mate, and where the second's does once the first is aligned.
pub fn offset_draws(
    tools: &[Isometry3<f64>],
    parts: &[Isometry3<f64>],
    targets: &[Isometry3<f64>],
    first: &PairPoints,
    second: Option<&PairPoints>,
    target_out: f64,
) -> OffsetDraws {
    let mut draws = OffsetDraws::default();
    for ((t, g), p) in tools.iter().zip(targets).zip(parts) {
        let q = g.inverse() * (t * p * Point3::from(first.moving));
        let d = q.coords - first.target;
        draws.offsets.push(Vector2::new(d.x, d.y));
        draws.heights.push(d.z * target_out);
        if let Some(second) = second {
            let q2 = g.inverse() * (t * p * Point3::from(second.moving));
            let d2 = q2.coords - second.target;
            draws
                .misalignments
                .push(Vector2::new(d2.x - d.x, d2.y - d.y));
        }
    }
    draws
}

/// The region an insertion searches, and how it was found.
#[derive(Debug, Clone)]
pub struct SearchRegion {
    /// The ellipse searched (target plane, m).
    pub ellipse: Ellipse,
    /// The share of the fitted ellipse kept (1: all of it).
    pub scale: f64,
    /// Why the conic fit failed, when it fell back to the kσ ellipse of the
    /// draws' Gaussian.
    pub fallback: Option<String>,
}

/// Where the held part's face ends around its feature, for
/// [`SearchRegion::fit`].
#[derive(Debug, Clone, Copy)]
pub struct FaceCarry {
    /// The distance from the held feature to its face's edges along the
    /// held part's x and y (m).
    pub edge: Vector2<f64>,
    /// The radius of the smaller feature's end (m).
    pub end_radius: f64,
    /// The held part's yaw relative to the target's (rad).
    pub relative_yaw: f64,
}

impl SearchRegion {
    /// The minimum-area ellipse enclosing the `k`σ mass of the offsets
    /// (the `k`σ ellipse of their Gaussian when the conic program fails),
    /// cut to where the held part's face still carries the other feature's
    /// end under every hypothesis it tries: with the edge `d` from the
    /// feature and the end's radius `r`, a region within (d + r)/2 of its
    /// centre keeps any two hypotheses less than d + r apart, so a drop is
    /// the hole, not the end slipping off the face.
    pub fn fit(draws: &OffsetDraws, k: f64, carry: &FaceCarry) -> SearchRegion {
        let (region, fallback) = match coverage_region(&draws.offsets, k) {
            Ok(region) => (region, None),
            Err(error) => {
                let (mean, cov) = draws.moments();
                (Ellipse::sigma(mean, &cov, k), Some(error.to_string()))
            }
        };
        let admissible = (carry.edge + Vector2::repeat(carry.end_radius)) / 2.0;
        let along = |angle: f64| {
            // The region's half-extent along a direction at `angle`.
            let a = region.angle - angle;
            (region.major.powi(2) * a.cos().powi(2) + region.minor.powi(2) * a.sin().powi(2)).sqrt()
        };
        let scale = (admissible.x / along(carry.relative_yaw))
            .min(admissible.y / along(carry.relative_yaw + std::f64::consts::FRAC_PI_2))
            .min(1.0);
        let ellipse = if scale < 1.0 {
            Ellipse {
                major: region.major * scale,
                minor: region.minor * scale,
                ..region
            }
        } else {
            region
        };
        SearchRegion {
            ellipse,
            scale,
            fallback,
        }
    }
}

/// At most this many turns in a rotation search: beyond, the step refuses
/// (the search would take that many patterns), and says what would help.
pub const MAX_TURNS: usize = 15;

/// The turns of a rotation search about the first feature's axis. `ψ` is
/// the second feature's angular misalignment about that axis once the
/// first pair is aligned (the draws' `d·n / L`, `n` across the line of the
/// features, `L` their spacing); the turns `ψⱼ = μ + j Δ` step it by `Δ`
/// (the second feature's arc `L Δ` at most the pattern's spacing) out to
/// `μ ± kσ`, nearest the mean first. Turning the part by `−ψⱼ` cancels
/// `ψⱼ`.
pub struct RotationPlan {
    /// The draws' ψ (rad), in the order of the offset draws; empty for no
    /// rotation search.
    pub psi: Vec<f64>,
    /// ψ's mean (rad).
    pub mean: f64,
    /// ψ's σ (rad).
    pub sigma: f64,
    /// The step between turns (rad).
    pub step: f64,
    /// `rotate-bound`, in σ.
    pub k: f64,
    /// The features' spacing (m).
    pub spacing: f64,
    /// The ψⱼ, in the order they are searched.
    pub turns: Vec<f64>,
}

impl RotationPlan {
    /// One turn of 0: no rotation search.
    pub fn none() -> RotationPlan {
        RotationPlan {
            psi: Vec::new(),
            mean: 0.0,
            sigma: 0.0,
            step: 0.0,
            k: 0.0,
            spacing: 1.0,
            turns: vec![0.0],
        }
    }

    /// The turns for the draws' ψ, `±k`σ of them in steps of `step`, the
    /// features `spacing` apart.
    pub fn new(psi: &[f64], k: f64, step: f64, spacing: f64) -> RotationPlan {
        let (mean, sigma) = mean_sd(psi);
        let step = step.max(1e-9);
        // Cells of width Δ about the turns cover μ ± kσ.
        let reach = ((k * sigma / step) - 0.5).ceil().max(0.0) as i64;
        let turns = std::iter::once(0)
            .chain((1..=reach).flat_map(|j| [j, -j]))
            .map(|j| mean + j as f64 * step)
            .collect();
        RotationPlan {
            psi: psi.to_vec(),
            mean,
            sigma,
            step,
            k,
            spacing,
            turns,
        }
    }

    /// The first turn, in search order, that brings draw `i`'s second
    /// feature within `half_width` of its mate (its arc `L |ψ − ψⱼ|`).
    pub fn first_turn_of(&self, i: usize, half_width: f64) -> Option<usize> {
        (0..self.turns.len()).find(|&j| self.catches(j, i, half_width))
    }

    /// Whether turn `j` brings draw `i`'s second feature within
    /// `half_width` of its mate (always, without a rotation search).
    pub fn catches(&self, j: usize, i: usize, half_width: f64) -> bool {
        self.psi
            .get(i)
            .is_none_or(|psi| self.spacing * (self.turns[j] - psi).abs() <= half_width)
    }

    /// The expected number of turns searched before the one that catches
    /// the second feature within `half_width`, for a draw some turn catches.
    pub fn expected_extra_passes(&self, half_width: f64) -> f64 {
        let ranks: Vec<usize> = (0..self.psi.len())
            .filter_map(|i| self.first_turn_of(i, half_width))
            .collect();
        ranks.iter().sum::<usize>() as f64 / ranks.len().max(1) as f64
    }

    /// The lower bound on the expected path length of any search of the
    /// joint Gaussian of (offset, ψ) that sweeps `capture × capture_psi` of
    /// it per unit length: the volume of the Mahalanobis ball through the
    /// truth, `(4π/3) r³ √det S` with `E[r³] = 8√2/√π` for three degrees of
    /// freedom (the 2-D bound's `π r² √det S` with `E[r²] = 2`).
    pub fn lower_bound_length(
        &self,
        offsets: &[Vector2<f64>],
        capture: f64,
        capture_psi: f64,
    ) -> f64 {
        let n = offsets.len().min(self.psi.len());
        if n < 2 {
            return 0.0;
        }
        let points: Vec<Vector3<f64>> = (0..n)
            .map(|i| Vector3::new(offsets[i].x, offsets[i].y, self.psi[i]))
            .collect();
        let (_, cov) = mean_cov(&points);
        let expected_cube = 8.0 * 2f64.sqrt() / std::f64::consts::PI.sqrt();
        4.0 / 3.0 * std::f64::consts::PI * expected_cube * cov.determinant().max(0.0).sqrt()
            / (capture * capture_psi).max(1e-300)
    }

    /// The plan as the trace records it (the turns as given to the part).
    pub fn record(&self) -> RotationSearchRecord {
        RotationSearchRecord {
            psi_mean_rad: self.mean,
            psi_sigma_rad: self.sigma,
            bound_sigma: self.k,
            step_rad: self.step,
            turns_rad: self.turns.iter().map(|t| -t).collect(),
            reposition_s: None,
            passes: None,
            found_at_turn_rad: None,
        }
    }
}

/// The second pair of an insertion: what its plan needs to know.
pub struct SecondPair {
    /// From the first target feature to the second, in the target's
    /// plane (m).
    pub line: Vector2<f64>,
    /// The target features' outward direction along the target's z (±1).
    pub target_out: f64,
    /// The radial clearance (m).
    pub clearance: f64,
    /// The pattern's spacing (m).
    pub spacing: f64,
    /// `rotate-bound`, in σ.
    pub k: f64,
}

/// What the second pair needs.
pub enum SecondPin {
    /// The search can run: the turns (one turn of 0 when the clearance
    /// absorbs ±kσ), the trace's record and a line for the log.
    Planned {
        /// The turns.
        turns: RotationPlan,
        /// What the trace records of the plan.
        record: SecondPinRecord,
        /// A line for the step's log.
        note: String,
    },
    /// The step cannot run; why, before anything moves.
    Refused {
        /// What the trace records of the plan.
        record: SecondPinRecord,
        /// Why.
        reason: Refusal,
    },
}

/// Plans the second pair from the draws of its misalignment once the first
/// pair is aligned: none when ±kσ of it stays within the clearance, turns
/// about the first feature's axis when a turn can close it, a refusal when
/// the misalignment along the features' line exceeds the clearance (no
/// turn closes that) or the turns would be more than [`MAX_TURNS`].
pub fn plan_second_pin(
    misalignments: &[Vector2<f64>],
    pair: &SecondPair,
    target: &str,
) -> SecondPin {
    let (clearance, k_rot) = (pair.clearance, pair.k);
    let (mean2, cov2) = mean_cov(misalignments);
    let spacing = pair.line.norm().max(1e-9);
    let sigma2 = cov2.symmetric_eigenvalues().max().max(0.0).sqrt();
    let reach = mean2.norm() + k_rot * sigma2;
    let mut record = SecondPinRecord {
        misalignment_mean_m: [mean2.x, mean2.y],
        misalignment_sigma_m: sigma2,
        rotation_sigma_rad: sigma2 / spacing,
        rotate_bound_sigma: k_rot,
        reach_m: reach,
        true_misalignment_m: None,
        rotation_search: None,
    };
    if reach <= clearance {
        return SecondPin::Planned {
            turns: RotationPlan::none(),
            record,
            note: format!(
                "the second pin lies within {:.3} mm ({k_rot}σ) of its hole once the first is found, inside the {:.2} mm clearance: no rotation search is needed",
                reach * 1e3,
                clearance * 1e3
            ),
        };
    }
    // Along the line between the features a turn cannot help.
    let along = pair.line / spacing;
    let across = Vector2::new(-along.y, along.x) * pair.target_out;
    let (psi, spread): (Vec<f64>, Vec<f64>) = misalignments
        .iter()
        .map(|d| (d.dot(&across) / spacing, d.dot(&along)))
        .unzip();
    let stretch = {
        let (mean, sd) = mean_sd(&spread);
        mean.abs() + k_rot * sd
    };
    if stretch > clearance {
        return SecondPin::Refused {
            record,
            reason: Refusal::MisalignedAlongPinLine {
                reach_m: stretch,
                clearance_m: clearance,
                target: target.to_string(),
            },
        };
    }
    let turns = RotationPlan::new(&psi, k_rot, pair.spacing / spacing, spacing);
    record.rotation_search = Some(turns.record());
    if turns.turns.len() > MAX_TURNS {
        return SecondPin::Refused {
            reason: Refusal::TooManyTurns {
                turns: turns.turns.len(),
                max: MAX_TURNS,
                reach_rad: k_rot * turns.sigma,
                target: target.to_string(),
            },
            record,
        };
    }
    let note = format!(
        "the second pin lies up to {:.2} mm ({k_rot}σ) from its hole once the first is found, beyond the {:.2} mm clearance: the pattern is repeated at {} turns about the first pin's axis, {:.2}° apart, over ±{:.2}°",
        reach * 1e3,
        clearance * 1e3,
        turns.turns.len(),
        turns.step.to_degrees(),
        (k_rot * turns.sigma).to_degrees()
    );
    SecondPin::Planned {
        turns,
        record,
        note,
    }
}

#[cfg(test)]
mod tests {
    use super::RotationPlan;
    use nalgebra::{Matrix3, Vector2, Vector3};
    use rand::SeedableRng;
    use rand::rngs::StdRng;
    use rand_distr::{Distribution, StandardNormal};

    fn normal(rng: &mut StdRng) -> f64 {
        StandardNormal.sample(rng)
    }

    /// `∫ₐᵇ φ(x) dx` by Simpson's rule (the standard normal's density).
    fn mass(a: f64, b: f64) -> f64 {
        let n = 2000;
        let h = (b - a) / n as f64;
        let f = |x: f64| (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let inner: f64 = (1..n)
            .map(|i| f(a + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 })
            .sum();
        (f(a) + f(b) + inner) * h / 3.0
    }

    #[test]
    fn the_contact_pose_puts_the_held_features_on_the_targets() {
        use super::{PairPoints, contact_pose};
        use nalgebra::{Isometry3, Point3, Vector3};
        // A held part tilted and turned in a tool off to the side; a target
        // turned 0.3 rad with two pins 24 mm apart, pointing up; the held
        // part's holes open downwards.
        let tool = Isometry3::new(Vector3::new(0.4, 0.2, 0.3), Vector3::new(3.0, 0.1, 0.0));
        let gripper_from_held = Isometry3::new(
            Vector3::new(0.0, 0.001, 0.03),
            Vector3::new(0.02, -0.01, 0.4),
        );
        let base_from_held = tool * gripper_from_held;
        let target = Isometry3::new(Vector3::new(0.5, -0.08, 0.055), Vector3::z() * 0.3);
        let first = PairPoints {
            moving: Vector3::new(0.0, -0.012, -0.055),
            target: Vector3::new(0.0, -0.012, 0.085),
        };
        let second = PairPoints {
            moving: Vector3::new(0.0, 0.012, -0.055),
            target: Vector3::new(0.0, 0.012, 0.085),
        };
        let c = contact_pose(
            &tool,
            &base_from_held,
            &target,
            &first,
            Some(&second),
            (-1.0, 1.0),
        );
        let held_at_contact = c.contact_tool * gripper_from_held;
        // The first held feature on the first target's end.
        let p1 = held_at_contact * Point3::from(first.moving);
        assert!((p1 - c.goal).norm() < 1e-12, "{}", (p1 - c.goal).norm());
        // The opening faces down the target's axis.
        let opening = held_at_contact.rotation * -Vector3::z();
        assert!((opening + c.axis).norm() < 1e-12);
        // And the second held feature on the second target's end.
        let p2 = held_at_contact * Point3::from(second.moving);
        let t2 = target * Point3::from(second.target);
        assert!((p2 - t2).norm() < 1e-9, "{}", (p2 - t2).norm());
    }

    #[test]
    fn the_turns_step_out_from_the_mean_and_rank_as_the_gaussian_says() {
        // ψ ~ N(0.01, σ²), steps of σ, ±2σ: five turns, 0, +1, −1, +2, −2.
        let (mean, sigma) = (0.01, 0.02);
        let mut rng = StdRng::seed_from_u64(3);
        let psi: Vec<f64> = (0..40_000)
            .map(|_| mean + sigma * normal(&mut rng))
            .collect();
        let plan = RotationPlan::new(&psi, 2.0, sigma, 0.024);
        let offsets: Vec<f64> = plan.turns.iter().map(|t| (t - mean) / sigma).collect();
        for (got, want) in offsets.iter().zip([0.0, 1.0, -1.0, 2.0, -2.0]) {
            assert!((got - want).abs() < 0.02, "{offsets:?}");
        }
        assert_eq!(plan.turns.len(), 5);
        // Caught within half a step: rank r's cell, by the density.
        let cells = [
            (-0.5, 0.5),
            (0.5, 1.5),
            (-1.5, -0.5),
            (1.5, 2.5),
            (-2.5, -1.5),
        ];
        let p: Vec<f64> = cells.iter().map(|&(a, b)| mass(a, b)).collect();
        let expected =
            p.iter().enumerate().map(|(r, p)| r as f64 * p).sum::<f64>() / p.iter().sum::<f64>();
        let sampled = plan.expected_extra_passes(0.5 * sigma * 0.024);
        assert!(
            (sampled / expected - 1.0).abs() < 0.03,
            "{sampled} vs {expected}"
        );
    }

    #[test]
    fn the_second_pin_is_planned_by_which_way_it_is_off() {
        use super::{Refusal, SecondPair, SecondPin, plan_second_pin};
        // Pins 24 mm apart along y, 0.5 mm clearance, 0.5 mm spacing, 2σ.
        let pair = SecondPair {
            line: Vector2::new(0.0, 0.024),
            target_out: 1.0,
            clearance: 0.5e-3,
            spacing: 0.5e-3,
            k: 2.0,
        };
        let mut rng = StdRng::seed_from_u64(8);
        let mut draws = |across: f64, along: f64| -> Vec<Vector2<f64>> {
            (0..4000)
                .map(|_| Vector2::new(across * normal(&mut rng), along * normal(&mut rng)))
                .collect()
        };
        let turns = |plan: &SecondPin| match plan {
            SecondPin::Planned { turns, .. } => Ok(turns.turns.len()),
            SecondPin::Refused { reason, .. } => Err(reason.clone()),
        };
        // 0.1 mm either way: inside the clearance, one turn of 0.
        assert_eq!(
            turns(&plan_second_pin(&draws(1e-4, 1e-4), &pair, "obj1")),
            Ok(1)
        );
        // 0.5 mm across the line (1.2°): ±2σ in 1.19° steps, five turns.
        assert_eq!(
            turns(&plan_second_pin(&draws(5e-4, 1e-5), &pair, "obj1")),
            Ok(5)
        );
        // 0.4 mm along the line: no turn closes it.
        let along = turns(&plan_second_pin(&draws(1e-5, 4e-4), &pair, "obj1"));
        assert!(
            matches!(along, Err(Refusal::MisalignedAlongPinLine { .. })),
            "{along:?}"
        );
        // 2 mm across (4.8°): 17 turns, more than the plan allows.
        let wide = turns(&plan_second_pin(&draws(2e-3, 1e-5), &pair, "obj1"));
        assert!(
            matches!(wide, Err(Refusal::TooManyTurns { turns: 17, .. })),
            "{wide:?}"
        );
    }

    #[test]
    fn the_three_dimensional_bound_is_the_mean_volume_of_the_ball_through_the_truth() {
        // S = diag(1 mm², 0.25 mm², (0.02 rad)²): the bound against a Monte
        // Carlo of (4π/3) r³ √det S / (w Δ), r the truth's Mahalanobis norm.
        let s = Vector3::new(1e-3, 0.5e-3, 0.02);
        let mut rng = StdRng::seed_from_u64(5);
        let draws: Vec<Vector3<f64>> = (0..40_000)
            .map(|_| Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)))
            .collect();
        let offsets: Vec<Vector2<f64>> = draws
            .iter()
            .map(|z| Vector2::new(s.x * z.x, s.y * z.y))
            .collect();
        let psi: Vec<f64> = draws.iter().map(|z| s.z * z.z).collect();
        let plan = RotationPlan::new(&psi, 2.0, 0.02, 0.024);
        let (w, dpsi) = (0.9e-3, 0.9e-3 / 0.024);
        let bound = plan.lower_bound_length(&offsets, w, dpsi);
        let det = Matrix3::from_diagonal(&s.component_mul(&s))
            .determinant()
            .sqrt();
        let mut rng = StdRng::seed_from_u64(6);
        let n = 100_000;
        let volume: f64 = (0..n)
            .map(|_| {
                let r2: f64 = (0..3).map(|_| normal(&mut rng).powi(2)).sum();
                4.0 / 3.0 * std::f64::consts::PI * r2.powf(1.5) * det
            })
            .sum::<f64>()
            / n as f64;
        let sampled = volume / (w * dpsi);
        assert!((bound / sampled - 1.0).abs() < 0.03, "{bound} vs {sampled}");
    }
}
