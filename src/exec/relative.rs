//! Relative beliefs, for `expect A relative to B after STEP: …`: the
//! belief about `A`'s pose in `B`'s frame after a step, drawn jointly from
//! the store wherever the two share an error (a camera both were located
//! through, the table both stood on, the arm's error for the held one) and
//! recorded in the trace on `B`'s axes, with its NEES against the cell's
//! truth when it knows it.

use super::store::{
    CameraDraws, CameraLink, Frame, PartBelief, Representation, Shared, intrinsics_draws,
    jointly_with_camera, table_draws,
};
use super::trace::{RelativeRecord, SigmaRecord};
use super::{Context, Stop};
use crate::belief::Particles;
use crate::record::PoseRecord;
use nalgebra::Isometry3;
use rand::SeedableRng;
use rand::rngs::StdRng;

/// Joint draws per relative record: σ to about 2 % (1/√(2n)).
pub(super) const RELATIVE_DRAWS: usize = 2000;

/// The pairs (part, reference) the task's expectations ask about.
pub(super) fn pairs(task: &crate::check::Task) -> Vec<(String, String)> {
    let mut pairs: Vec<(String, String)> = Vec::new();
    for e in &task.expectations {
        if let crate::check::ExpectationKind::Belief {
            part,
            relative_to: Some(reference),
            ..
        } = &e.kind
        {
            let pair = (
                task.parts[*part].name.clone(),
                task.parts[*reference].name.clone(),
            );
            if !pairs.contains(&pair) {
                pairs.push(pair);
            }
        }
    }
    pairs
}

/// Joint draws of two parts in the base, and how they were drawn.
type Joint = (Vec<Isometry3<f64>>, Vec<Isometry3<f64>>, String);

/// Draws of one part in the base, with how they were made.
struct InBase {
    poses: Vec<Isometry3<f64>>,
    /// The camera draws they were made with, when kept, and the table's
    /// when kept too.
    cameras: Option<CameraDraws>,
}

/// The records of every asked pair whose two parts have beliefs after the
/// step. Drawn from their own generator, seeded from the run's seed and
/// the step, so that asking changes nothing else in the run.
pub(super) fn records(
    ctx: &mut Context<'_>,
    pairs: &[(String, String)],
    step: usize,
) -> Result<Vec<RelativeRecord>, Stop> {
    let mut out = Vec::new();
    if pairs.is_empty() {
        return Ok(out);
    }
    let mut rng = StdRng::seed_from_u64(
        ctx.config
            .seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(step as u64 + 1),
    );
    // The tool's pose, read once, when a held part is asked about.
    let mut tool: Option<Isometry3<f64>> = None;
    for (part, reference) in pairs {
        let (Some(a), Some(b)) = (
            ctx.store.get(part).cloned(),
            ctx.store.get(reference).cloned(),
        ) else {
            continue;
        };
        if tool.is_none() && (a.frame == Frame::Gripper || b.frame == Frame::Gripper) {
            tool = Some(ctx.cell(|c, _| c.tool_pose())?);
        }
        let (draws_a, draws_b, how) = joint(ctx, &a, &b, tool.as_ref(), &mut rng);
        let relative: Vec<Isometry3<f64>> = draws_a
            .iter()
            .zip(&draws_b)
            .map(|(a, b)| b.inverse() * a)
            .collect();
        let Ok(gaussian) = Particles::uniform(relative).fit_gaussian() else {
            continue;
        };
        let symmetries = |name: &str| {
            ctx.geometry
                .iter()
                .position(|g| g.name == name)
                .map_or(&[][..], |i| &ctx.symmetries[i][..])
        };
        let truth = ctx
            .truth()
            .and_then(|t| Some((t.part_in_base(reference)?, t.part_in_base(part)?)))
            .map(|(base_from_b, base_from_a)| {
                nearest_relative_truth(
                    &base_from_b,
                    &base_from_a,
                    (symmetries(part), symmetries(reference)),
                    |e| gaussian.nees(e).0,
                )
            });
        let nees = truth.map(|t| gaussian.nees(&t));
        let s = gaussian.sigmas();
        out.push(RelativeRecord {
            part: part.clone(),
            relative_to: reference.clone(),
            mean: PoseRecord::from(gaussian.mean()),
            sigma: SigmaRecord {
                x_m: s.trans.x,
                y_m: s.trans.y,
                z_m: s.trans.z,
                rx_rad: s.rot.x,
                ry_rad: s.rot.y,
                rz_rad: s.rot.z,
            },
            volume: gaussian.volume(),
            truth: truth.as_ref().map(PoseRecord::from),
            nees: nees.map(|(n, _)| n),
            nees_dof: nees.map(|(_, d)| d),
            drawn: how,
        });
    }
    Ok(out)
}

/// `A`'s true pose in `B`'s frame, of the poses the two parts' symmetries
/// make of it the one `score` (the relative belief's NEES) finds lowest:
/// a part that looks the same turned (a hexagonal prism by 60°) is judged
/// by the turn of it the belief is about, as its own record is
/// ([`nearest_equivalent`](crate::geometry::symmetry::nearest_equivalent)).
/// `symmetries` are `A`'s and `B`'s, each in its own frame; none is the
/// identity alone.
fn nearest_relative_truth(
    base_from_b: &Isometry3<f64>,
    base_from_a: &Isometry3<f64>,
    symmetries: (&[Isometry3<f64>], &[Isometry3<f64>]),
    score: impl Fn(&Isometry3<f64>) -> f64,
) -> Isometry3<f64> {
    let identity = [Isometry3::identity()];
    let of_b = if symmetries.1.is_empty() {
        &identity[..]
    } else {
        symmetries.1
    };
    let b_from_a = base_from_b.inverse() * base_from_a;
    of_b.iter()
        .map(|s| {
            crate::geometry::symmetry::nearest_equivalent(
                &(s.inverse() * b_from_a),
                symmetries.0,
                &score,
            )
        })
        .min_by(|x, y| score(x).total_cmp(&score(y)))
        .unwrap_or(b_from_a)
}

/// Joint draws of `a` and `b` in the base, and how they were drawn. The
/// held part (if any) is drawn first, with the arm's error it keeps, else
/// one whose particles keep their camera draws; the other jointly with the
/// first's camera draws when it shares the camera;
/// two located parts through one set of draws of their common camera;
/// otherwise independently.
fn joint(
    ctx: &mut Context<'_>,
    a: &PartBelief,
    b: &PartBelief,
    tool: Option<&Isometry3<f64>>,
    rng: &mut StdRng,
) -> Joint {
    let n = RELATIVE_DRAWS;
    if let Some(draws) = aligned(ctx, a, b, tool, rng) {
        return draws;
    }
    let keeps_cameras = |p: &PartBelief| matches!(p.link, Some(CameraLink::Drawn { .. }));
    let swap = b.frame == Frame::Gripper
        || (a.frame != Frame::Gripper && !keeps_cameras(a) && keeps_cameras(b));
    let (first, second) = if swap { (b, a) } else { (a, b) };
    let drawn = in_base(ctx, first, tool, rng);
    let joint_second = match &drawn.cameras {
        Some(draws @ CameraDraws { camera, tables, .. }) if !ctx.config.independent => {
            jointly_with_camera(second, camera, draws.shared(), rng).map(|poses| {
                let how = match tables {
                    Some(_) if stands_on_table(second) || keeps_tables(second) => {
                        format!("jointly through `{camera}` and the table")
                    }
                    _ => format!("jointly through `{camera}`"),
                };
                (poses, how)
            })
        }
        _ => None,
    };
    let (first_poses, second_poses, how) = match joint_second {
        Some((poses, how)) => (drawn.poses, poses, how),
        None => match common_camera(first, second) {
            Some(camera) if !ctx.config.independent => match ctx.camera_full(&camera) {
                Ok(pose) => {
                    let cameras = pose.sample(n, rng);
                    let tables = table_draws(ctx.description.table.as_ref(), n, rng);
                    // The camera's calibration error too, when an estimate
                    // of either has a share of it.
                    let intrinsics = (shares_intrinsics(first) || shares_intrinsics(second))
                        .then(|| intrinsics_draws(n, rng));
                    let on_table =
                        tables.is_some() && stands_on_table(first) && stands_on_table(second);
                    let shared = Shared {
                        base_from_camera: &cameras,
                        tables: tables.as_deref(),
                        intrinsics: intrinsics.as_deref(),
                    };
                    let through =
                        |part, rng: &mut StdRng| jointly_with_camera(part, &camera, shared, rng);
                    match (through(first, rng), through(second, rng)) {
                        (Some(f), Some(s)) if on_table => (
                            f,
                            s,
                            format!("jointly through `{camera}` and the table both stand on"),
                        ),
                        (Some(f), Some(s)) => (f, s, format!("jointly through `{camera}`")),
                        _ => independent(ctx, drawn.poses, second, tool, rng),
                    }
                }
                Err(_) => independent(ctx, drawn.poses, second, tool, rng),
            },
            _ => independent(ctx, drawn.poses, second, tool, rng),
        },
    };
    if swap {
        (second_poses, first_poses, how)
    } else {
        (first_poses, second_poses, how)
    }
}

/// Particles of two parts aligned one to one (an insertion's fusion leaves
/// the target's particles drawn with the held ones' camera draws, index by
/// index): drawn with the same indices, so their joint is kept exactly.
fn aligned(
    ctx: &mut Context<'_>,
    a: &PartBelief,
    b: &PartBelief,
    tool: Option<&Isometry3<f64>>,
    rng: &mut StdRng,
) -> Option<Joint> {
    use super::store::Representation;
    let (Representation::Particles(pa), Representation::Particles(pb)) =
        (&a.representation, &b.representation)
    else {
        return None;
    };
    let (
        Some(CameraLink::Drawn {
            camera,
            base_from_camera: ca,
            ..
        }),
        Some(CameraLink::Drawn {
            base_from_camera: cb,
            ..
        }),
    ) = (&a.link, &b.link)
    else {
        return None;
    };
    if pa.len() != pb.len() || ca.len() != pa.len() || ca != cb || ctx.config.independent {
        return None;
    }
    let picks = pa.weights().systematic_indices(RELATIVE_DRAWS, rng);
    let robot = ctx.description.robot.clone();
    let to_base = |belief: &PartBelief,
                   p: &crate::belief::Particles,
                   rng: &mut StdRng|
     -> Vec<Isometry3<f64>> {
        match (belief.frame, tool) {
            (Frame::Gripper, Some(tool)) => {
                let errors = match &belief.robot {
                    Some(errors) if errors.len() == p.len() => errors.clone(),
                    _ => super::store::RobotError::draw(
                        p.len(),
                        robot.orientation_sigma_rad,
                        robot.repeatability_m,
                        rng,
                    ),
                };
                picks
                    .iter()
                    .map(|&k| errors[k].apply(tool) * p.poses()[k])
                    .collect()
            }
            _ => picks.iter().map(|&k| p.poses()[k]).collect(),
        }
    };
    let (da, db) = (to_base(a, pa, rng), to_base(b, pb, rng));
    Some((
        da,
        db,
        format!("jointly, particle by particle (drawn through `{camera}` together)"),
    ))
}

fn independent(
    ctx: &mut Context<'_>,
    first: Vec<Isometry3<f64>>,
    second: &PartBelief,
    tool: Option<&Isometry3<f64>>,
    rng: &mut StdRng,
) -> Joint {
    let second = in_base(ctx, second, tool, rng).poses;
    (first, second, "independently".to_string())
}

/// Whether a belief is a part located standing on the table.
fn stands_on_table(belief: &PartBelief) -> bool {
    matches!(
        (&belief.representation, &belief.link),
        (
            Representation::Gaussian(_),
            Some(CameraLink::Located { rest: Some(_), .. })
        )
    )
}

/// Whether a belief's particles keep the table draws they were drawn with.
fn keeps_tables(belief: &PartBelief) -> bool {
    matches!(
        belief.link,
        Some(CameraLink::Drawn {
            tables: Some(_),
            ..
        })
    )
}

/// Whether a part's belief has a share of its camera's intrinsic error.
fn shares_intrinsics(p: &PartBelief) -> bool {
    matches!(
        &p.link,
        Some(CameraLink::Located {
            intrinsics: Some(_),
            ..
        }) | Some(CameraLink::Drawn {
            intrinsics: Some(_),
            ..
        })
    )
}

/// The camera both parts were located through, as Gaussians.
fn common_camera(a: &PartBelief, b: &PartBelief) -> Option<String> {
    let located = |p: &PartBelief| match &p.link {
        Some(CameraLink::Located { camera, .. }) => Some(camera.clone()),
        _ => None,
    };
    let camera = located(a)?;
    (located(b)? == camera).then_some(camera)
}

/// Draws of a belief in the base: a held one through the tool with the
/// arm's error each particle keeps (fresh draws when it keeps none).
fn in_base(
    ctx: &mut Context<'_>,
    belief: &PartBelief,
    tool: Option<&Isometry3<f64>>,
    rng: &mut StdRng,
) -> InBase {
    let n = RELATIVE_DRAWS;
    let draws = belief.draws(n, rng);
    let cameras = draws.cameras;
    let poses = match (belief.frame, tool) {
        (Frame::Gripper, Some(tool)) => {
            let robot = &ctx.description.robot;
            let errors = draws.robot.unwrap_or_else(|| {
                super::store::RobotError::draw(
                    n,
                    robot.orientation_sigma_rad,
                    robot.repeatability_m,
                    rng,
                )
            });
            draws
                .poses
                .iter()
                .zip(&errors)
                .map(|(p, e)| e.apply(tool) * p)
                .collect()
        }
        _ => draws.poses,
    };
    InBase { poses, cameras }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    /// Turns by `k` sixths of a turn about z: a hexagonal prism's.
    fn sixths() -> Vec<Isometry3<f64>> {
        (0..6)
            .map(|k| Isometry3::rotation(Vector3::z() * (k as f64 * std::f64::consts::FRAC_PI_3)))
            .collect()
    }

    #[test]
    fn a_symmetric_part_is_judged_by_the_turn_of_it_the_belief_is_about() {
        // B a plate at an arbitrary pose; A stands on it turned 2° from
        // where the belief has it, which is 120° round from the sim's
        // labelling of A's frame.
        let base_from_b = Isometry3::from_parts(
            Translation3::new(0.5, -0.1, 0.02),
            UnitQuaternion::from_euler_angles(0.01, -0.02, 0.7),
        );
        let believed = Isometry3::from_parts(
            Translation3::new(0.001, 0.002, 0.05),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -2.0),
        );
        let seen_as = believed
            * Isometry3::rotation(Vector3::z() * 2f64.to_radians())
            * Isometry3::rotation(Vector3::z() * (2.0 * std::f64::consts::FRAC_PI_3));
        let base_from_a = base_from_b * seen_as;
        let score = |e: &Isometry3<f64>| (believed.inverse() * e).rotation.angle();
        let truth = nearest_relative_truth(&base_from_b, &base_from_a, (&sixths(), &[]), score);
        assert!(
            (score(&truth) - 2f64.to_radians()).abs() < 1e-9,
            "{}",
            score(&truth)
        );
        assert!((truth.translation.vector - believed.translation.vector).norm() < 1e-12);
        // Without A's symmetries the same truth is 122° off the belief.
        let raw = nearest_relative_truth(&base_from_b, &base_from_a, (&[], &[]), score);
        assert!(
            (score(&raw).to_degrees() - 122.0).abs() < 1e-6,
            "{}",
            score(&raw).to_degrees()
        );
        // B's symmetries act in B's frame: a plate turned a quarter is the
        // same plate, and A in it is judged the same way.
        let quarters: Vec<Isometry3<f64>> = (0..4)
            .map(|k| Isometry3::rotation(Vector3::z() * (k as f64 * std::f64::consts::FRAC_PI_2)))
            .collect();
        let turned_b = base_from_b * quarters[1];
        let via_b = nearest_relative_truth(&turned_b, &base_from_a, (&sixths(), &quarters), score);
        assert!(
            (score(&via_b) - 2f64.to_radians()).abs() < 1e-9,
            "{}",
            score(&via_b)
        );
    }
}
