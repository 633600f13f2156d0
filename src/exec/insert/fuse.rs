//! A successful insertion as a measurement of both parts.
//!
//! Home, the held feature stands on the target feature's axis to within
//! the clearance `c`: its offset from the axis, in the target's frame, is
//! taken as uniform over the disc of radius `c`, σ = c/2 per axis (with
//! two pins, the second pair's offset too, which fixes the turn about the
//! first). Measured in the sim at c = 0.5 mm over 100 seeds of
//! `tasks/single_pin.task`, seated: 0.19 mm rms across the target's short
//! side, 0.29 mm along its long one, 0.34 mm radial (the disc's c/√2),
//! never beyond c. The rim's c/√2 per axis, taken before, left the
//! clamped target's x conservative after the insertion ((err/σ)² 0.50).
//! The update is an ensemble Kalman filter over joint draws of the two
//! parts: each held particle in the base through the tool with the arm's
//! error it keeps, with a draw of the target made through the camera the particle
//! was drawn with when they share it, and conditioned on the table's draw
//! the particle was grasped with when both stood on the table
//! (`store::jointly_with_camera`). The
//! state of a draw is both poses' left perturbations (12), the measurement
//! the offsets (2 or 4); each draw is moved by the ensemble's gain towards
//! a draw of the measurement (perturbed observations), so the joint
//! structure is kept: a part known well in the hand tells where an
//! uncertain target is, and the other way round.
//!
//! Afterwards the held part keeps its particles (moved, the same weights,
//! camera draws and arm errors), the target becomes particles aligned one
//! to one with them (the same camera and table draws), and the seat keeps the
//! target's draws so that the release composes each held particle with
//! its own target draw.

use crate::belief::{Particles, left_perturbation, left_perturbed};
use crate::exec::store::{CameraLink, Frame, PartBelief, Representation};
use crate::exec::{
    Context, ExecError, Stop,
    store::{Shared, jointly_with_camera},
};
use nalgebra::{DMatrix, DVector, Isometry3, Point3, Vector3};
use rand::RngExt;
use rand_distr::StandardNormal;

/// σ per axis (m) of the held feature's offset from the target's axis,
/// home, for a radial clearance `c`: uniform over the disc of radius `c`.
pub(super) fn offset_sigma(clearance: f64) -> f64 {
    clearance / 2.0
}

/// One pair's feature ends: held (its part's frame) and target (the
/// target's frame).
pub(super) struct Pair {
    pub moving: Vector3<f64>,
    pub target: Vector3<f64>,
    pub clearance: f64,
}

/// What the fusion did, for the trace.
pub(super) struct Fused {
    /// The target's draws after the update, aligned with the held particles.
    pub target_draws: Vec<Isometry3<f64>>,
    /// How the target was drawn.
    pub joint: bool,
}

/// The offsets of every pair in the target's frame (x, y of each).
fn offsets(held: &Isometry3<f64>, target: &Isometry3<f64>, pairs: &[Pair]) -> Vec<f64> {
    let relative = target.inverse() * held;
    pairs
        .iter()
        .flat_map(|p| {
            let q = relative * Point3::from(p.moving) - Point3::from(p.target);
            [q.x, q.y]
        })
        .collect()
}

fn tangent(from: &Isometry3<f64>, to: &Isometry3<f64>) -> [f64; 6] {
    let (r, t) = left_perturbation(from, to);
    [r.x, r.y, r.z, t.x, t.y, t.z]
}

fn moved(from: &Isometry3<f64>, xi: &[f64]) -> Isometry3<f64> {
    left_perturbed(
        from,
        &Vector3::new(xi[0], xi[1], xi[2]),
        &Vector3::new(xi[3], xi[4], xi[5]),
    )
}

/// Fuses the insertion into the held part (`moving`) and the target, the
/// tool at `tool`. Writes both beliefs; returns the target's draws.
pub(super) fn fuse(
    ctx: &mut Context<'_>,
    moving: &str,
    target: &str,
    tool: &Isometry3<f64>,
    pairs: &[Pair],
) -> Result<Fused, Stop> {
    let internal = |what: String| Stop::Misuse(ExecError::Internal(what));
    let held = ctx
        .store
        .get(moving)
        .cloned()
        .ok_or_else(|| internal(format!("{moving} has no belief")))?;
    let target_belief = ctx
        .store
        .get(target)
        .cloned()
        .ok_or_else(|| internal(format!("{target} has no belief")))?;
    let mut log = crate::exec::StepLog::default();
    let n = crate::check::defaults::GRASP_PARTICLES;
    let Some((_, particles)) = ctx.store.as_particles(moving, n, &mut ctx.rng, &mut log) else {
        return Err(internal(format!("{moving} lost its belief")));
    };
    let n = particles.len();
    // The held belief's own shared errors, index-aligned with its particles
    // (as_particles keeps particles as they are).
    let held = ctx.store.get(moving).cloned().unwrap_or(held);
    let (cameras, tables, intrinsics) = match &held.link {
        Some(CameraLink::Drawn {
            camera,
            base_from_camera,
            tables,
            intrinsics,
        }) if base_from_camera.len() == n => (
            Some((camera.clone(), base_from_camera.clone())),
            tables.clone().filter(|t| t.len() == n),
            intrinsics.clone().filter(|z| z.len() == n),
        ),
        _ => (None, None, None),
    };
    let errors = match &held.robot {
        Some(errors) if errors.len() == n => errors.clone(),
        _ => ctx.robot_errors(n),
    };
    let joint = match &cameras {
        Some((camera, draws)) if !ctx.config.independent => jointly_with_camera(
            &target_belief,
            camera,
            Shared {
                base_from_camera: draws,
                tables: tables.as_deref(),
                intrinsics: intrinsics.as_deref(),
            },
            &mut ctx.rng,
        ),
        _ => None,
    };
    let is_joint = joint.is_some();
    let targets = match joint {
        Some(draws) => draws,
        None => target_belief.draws(n, &mut ctx.rng).poses,
    };
    let (held_poses, target_poses) = ensemble_update(
        &particles,
        |k, p| errors[k].apply(tool) * p,
        &targets,
        pairs,
        &mut ctx.rng,
    )
    .map_err(internal)?;
    let log_weights = particles.weights().log_values().to_vec();
    let held_particles = Particles::from_log_weights(held_poses, log_weights.clone())
        .map_err(|e| internal(e.to_string()))?;
    let target_particles = Particles::from_log_weights(target_poses.clone(), log_weights)
        .map_err(|e| internal(e.to_string()))?;
    ctx.store.set(
        moving,
        PartBelief {
            representation: Representation::Particles(held_particles),
            ..held
        },
    );
    ctx.store.set(
        target,
        PartBelief {
            frame: Frame::Base,
            representation: Representation::Particles(target_particles),
            link: match (&cameras, is_joint) {
                (Some((camera, draws)), true) => Some(CameraLink::Drawn {
                    camera: camera.clone(),
                    base_from_camera: draws.clone(),
                    tables: tables.clone(),
                    intrinsics: intrinsics.clone(),
                }),
                _ => None,
            },
            robot: None,
        },
    );
    Ok(Fused {
        target_draws: target_poses,
        joint: is_joint,
    })
}

/// The held part's draws and the target's, index-aligned.
type JointDraws = (Vec<Isometry3<f64>>, Vec<Isometry3<f64>>);

/// The ensemble Kalman update of joint draws: `held` (weighted, in its own
/// frame; `in_base` takes particle `k` to the base) and `targets` (base,
/// one per particle), measured by the pairs' offsets being zero with
/// σ = c/√2 per axis. Returns both sets of draws moved.
pub(super) fn ensemble_update<R: rand::Rng + ?Sized>(
    held: &Particles,
    in_base: impl Fn(usize, &Isometry3<f64>) -> Isometry3<f64>,
    targets: &[Isometry3<f64>],
    pairs: &[Pair],
    rng: &mut R,
) -> Result<JointDraws, String> {
    if targets.len() != held.len() || held.is_empty() {
        return Err("the target's draws do not match the held particles".into());
    }
    // x = [ξ_held (its frame), ξ_target (base)], g the offsets, weighted
    // by the particles' weights.
    let w = held.weights().normalized();
    let (held_ref, target_ref) = (held.poses()[0], targets[0]);
    let m = 2 * pairs.len();
    let xs: Vec<DVector<f64>> = held
        .poses()
        .iter()
        .zip(targets)
        .map(|(p, t)| {
            let (a, b) = (tangent(&held_ref, p), tangent(&target_ref, t));
            DVector::from_iterator(12, a.into_iter().chain(b))
        })
        .collect();
    let gs: Vec<DVector<f64>> = held
        .poses()
        .iter()
        .enumerate()
        .zip(targets)
        .map(|((k, p), t)| DVector::from_vec(offsets(&in_base(k, p), t, pairs)))
        .collect();
    let weighted_mean = |v: &[DVector<f64>], dim: usize| {
        v.iter()
            .zip(&w)
            .fold(DVector::zeros(dim), |acc, (x, w)| acc + x * *w)
    };
    let (x_bar, g_bar) = (weighted_mean(&xs, 12), weighted_mean(&gs, m));
    let mut c_xg = DMatrix::zeros(12, m);
    let mut c_gg = DMatrix::zeros(m, m);
    for ((x, g), w) in xs.iter().zip(&gs).zip(&w) {
        let (dx, dg) = (x - &x_bar, g - &g_bar);
        c_xg += &dx * dg.transpose() * *w;
        c_gg += &dg * dg.transpose() * *w;
    }
    let sigmas: Vec<f64> = pairs
        .iter()
        .flat_map(|p| [offset_sigma(p.clearance), offset_sigma(p.clearance)])
        .collect();
    let r = DMatrix::from_diagonal(&DVector::from_iterator(m, sigmas.iter().map(|s| s * s)));
    let inverse = (c_gg + r)
        .try_inverse()
        .ok_or("the insertion's innovation covariance is singular")?;
    let gain = c_xg * inverse;
    let mut held_poses = Vec::with_capacity(held.len());
    let mut target_poses = Vec::with_capacity(held.len());
    for (x, g) in xs.iter().zip(&gs) {
        let noise = DVector::from_fn(m, |i, _| sigmas[i] * rng.sample::<f64, _>(StandardNormal));
        let updated = x + &gain * (noise - g);
        held_poses.push(moved(&held_ref, &updated.as_slice()[..6]));
        target_poses.push(moved(&target_ref, &updated.as_slice()[6..]));
    }
    Ok((held_poses, target_poses))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::PoseGaussian;
    use nalgebra::Matrix3;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    /// Nearly linear (rotations of 10 µrad): the ensemble's covariance
    /// after the update is the Kalman filter's, `P − P Hᵀ (H P Hᵀ + R)⁻¹ H P`
    /// with `H = [I −I]` on the two parts' x and y.
    #[test]
    fn the_update_has_the_kalman_posterior_covariance() {
        let mut rng = StdRng::seed_from_u64(5);
        let n = 20_000;
        let tiny = Matrix3::identity() * 1e-10;
        let held = PoseGaussian::new(
            Isometry3::translation(0.5, 0.0, 0.1),
            tiny,
            Matrix3::from_diagonal(&Vector3::new(0.02e-3f64.powi(2), 1.2e-3f64.powi(2), 1e-8)),
        )
        .expect("valid")
        .sample(n, &mut rng);
        let target = PoseGaussian::new(
            Isometry3::translation(0.5, 0.0, 0.0),
            tiny,
            Matrix3::from_diagonal(&Vector3::new(1.5e-3f64.powi(2), 1.3e-3f64.powi(2), 1e-8)),
        )
        .expect("valid")
        .sample(n, &mut rng);
        let c = 0.5e-3;
        let pairs = [Pair {
            moving: Vector3::new(0.0, 0.0, -0.05),
            target: Vector3::new(0.0, 0.0, 0.05),
            clearance: c,
        }];
        let (h, t) =
            ensemble_update(&held, |_, p| *p, target.poses(), &pairs, &mut rng).expect("updates");
        let var = |v: Vec<f64>| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64
        };
        let r = offset_sigma(c).powi(2);
        for (axis, (ph, pt)) in [
            (0, (0.02e-3f64.powi(2), 1.5e-3f64.powi(2))),
            (1, (1.2e-3f64.powi(2), 1.3e-3f64.powi(2))),
        ] {
            // Per axis, independent: s = ph + pt + r.
            let s = ph + pt + r;
            let (post_h, post_t) = (ph - ph * ph / s, pt - pt * pt / s);
            let (vh, vt) = (
                var(h.iter().map(|p| p.translation.vector[axis]).collect()),
                var(t.iter().map(|p| p.translation.vector[axis]).collect()),
            );
            // 20 000 draws: a variance within 3 %.
            assert!(
                (vh / post_h - 1.0).abs() < 0.03,
                "axis {axis}: held {vh:e} vs {post_h:e}"
            );
            assert!(
                (vt / post_t - 1.0).abs() < 0.03,
                "axis {axis}: target {vt:e} vs {post_t:e}"
            );
        }
        // The relative position ends within the measurement's σ.
        let rel = var(h
            .iter()
            .zip(&t)
            .map(|(a, b)| a.translation.x - b.translation.x)
            .collect());
        let (ph, pt) = (0.02e-3f64.powi(2), 1.5e-3f64.powi(2));
        let expected = (ph + pt) * r / (ph + pt + r);
        assert!(
            (rel / expected - 1.0).abs() < 0.03,
            "relative {rel:e} vs {expected:e}"
        );
    }
}
