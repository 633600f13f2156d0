//! A target that is not fixed but sits on another part's pin, pressed and
//! swept across by a search: the press can drag it within that pin's
//! clearance and turn it about the pin, which nothing measures. A
//! one-pin search over such a target pecks instead (`search.rs`) and is
//! not dragged, though the pecks and the push home still turn it a little
//! about the pin ([`peck_turn`]); a rotation search (`pins=2`) still
//! slides at each turn, and [`drag`] models what that does.
//!
//! Measured in the sim on `tasks/stack.task` (the top part's search over
//! the middle part, free on the base's pin), seeds 0–19 and 73: a hole
//! caught at first contact leaves the middle part within 7 µm and 0.1
//! mrad; a search of 1–3 s turns it by 0.3–9 mrad and slides it by up to
//! 0.27 mm within the 0.5 mm clearance; the 13 s search of seed 73 turned
//! it by 45 mrad, and its hole moved out of the searched region. The turn
//! grows with the time pressed, about [`DRAG_TURN_RATE`]; the slide ends
//! anywhere on the clearance. (A second internal PGS iteration in rapier
//! does not stop it: 9 mrad on seed 2.)
//!
//! After such a search each draw of the target has its feature's offset
//! from the pin's axis drawn afresh on the clearance's circle (where a
//! pressed part rests, as the insertion's fusion takes it), about the
//! draw of the part it sits on, and a turn about the axis of σ
//! `DRAG_TURN_RATE × t` for `t` seconds of search; its height and tilts on
//! the face are kept. The target's offset from its own pin is then known
//! only to the clearance, and the insertion's fusion tells where it went.

use crate::exec::steps::{SupportSource, support_draws};
use crate::exec::store::{Frame, PartBelief, Pinned, Representation, Seat};
use crate::exec::{Context, StepLog};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::RngExt;
use rand_distr::StandardNormal;

/// σ of the turn about the pin a search gives a free target, per second
/// of pressing (rad/s): the sim's, above.
pub const DRAG_TURN_RATE: f64 = 3e-3;

/// Moves the draws of `target`, swept across by a search for `pressed`
/// seconds, as its pin allows (see the module documentation). Does nothing to a target not
/// seated on a pin; a Gaussian target is left as it is, and the trace says
/// so.
pub(super) fn drag(ctx: &mut Context<'_>, target: &str, pressed: f64, log: &mut StepLog) {
    let turn_sigma = DRAG_TURN_RATE * pressed.max(0.0);
    let Some((seat, pinned, belief, particles)) = on_pin(
        ctx,
        target,
        log,
        "swept across by the search, but a Gaussian: a drag within the clearance is not modelled",
    ) else {
        return;
    };
    let Some(support) = ctx.store.get(&seat.target).cloned() else {
        return;
    };
    let n = particles.len();
    let (supports, source) = support_draws(ctx, &support, &seat, belief.link.as_ref(), n);
    let how = match source {
        SupportSource::Seated => "the draws it was seated on",
        SupportSource::SharedCamera => "draws through the camera they share",
        SupportSource::Independent => "independent draws",
    };
    let poses: Vec<Isometry3<f64>> = particles
        .poses()
        .iter()
        .zip(&supports)
        .map(|(pose, support)| {
            let theta = ctx.rng.random::<f64>() * std::f64::consts::TAU;
            let turn = turn_sigma * ctx.rng.sample::<f64, _>(StandardNormal);
            dragged(
                pose,
                support,
                &seat,
                pinned.point,
                pinned.clearance,
                theta,
                turn,
            )
        })
        .collect();
    let weights = particles.weights().log_values().to_vec();
    if !moved(ctx, target, belief, poses, weights) {
        return;
    }
    log.approximations.push(format!(
        "{target}: free on {}'s pin and swept across by the search: its offset from the pin drawn afresh on the clearance's circle ({:.2} mm) about {how}, turned about the pin by σ {:.1} mrad for {pressed:.1} s pressed",
        seat.target,
        pinned.clearance * 1e3,
        turn_sigma * 1e3
    ));
    ctx.store.seat(
        target,
        Some(Seat {
            target_draws: Some(supports),
            ..seat
        }),
    );
}

/// σ of the turn about its pin a pecked target takes from the press that
/// finds the hole and pushes home (rad): in the sim, the middle part of
/// `tasks/stack.task` under the top part's pecks, seeds 0–99, 0.10 mrad
/// RMS for the 67 holes caught at the first peck.
pub const PECK_TURN_SIGMA_RAD: f64 = 0.1e-3;

/// The growth of that turn's variance per second of pecking (rad²/s): the
/// same 100 seeds, the turn's square regressed on the search's time,
/// (0.2 mrad)² per second (0.57 mrad RMS after 1.5 s, 0.15 after 3 s,
/// 0.62 after 6.7 s: the pecks that land on the part's face, not their
/// number, turn it).
pub const PECK_TURN_VARIANCE_RATE: f64 = 0.04e-6;

/// Turns the draws of `target`, pecked for `pressed` seconds, about its
/// pin by σ √([`PECK_TURN_SIGMA_RAD`]² + [`PECK_TURN_VARIANCE_RATE`] · t),
/// each about its own feature point on the pin's axis, its offset from the
/// pin, height and tilts kept; the turns from a side stream, so the run's
/// own stays as it was. Does nothing to a target not seated on a pin; a
/// Gaussian target is left as it is, and the trace says so.
pub(super) fn peck_turn(ctx: &mut Context<'_>, target: &str, pressed: f64, log: &mut StepLog) {
    let sigma = (PECK_TURN_SIGMA_RAD.powi(2) + PECK_TURN_VARIANCE_RATE * pressed.max(0.0)).sqrt();
    let Some((seat, pinned, belief, particles)) = on_pin(
        ctx,
        target,
        log,
        "pecked, but a Gaussian: the pecks' turn about the pin is not modelled",
    ) else {
        return;
    };
    let mut side = ctx.side_rng();
    let poses: Vec<Isometry3<f64>> = particles
        .poses()
        .iter()
        .map(|pose| {
            let axis = Unit::new_normalize(pose.rotation * -seat.face.axis);
            let pivot = pose * Point3::from(pinned.point);
            turned(
                pose,
                &axis,
                &pivot,
                sigma * side.sample::<f64, _>(StandardNormal),
            )
        })
        .collect();
    let weights = particles.weights().log_values().to_vec();
    if !moved(ctx, target, belief, poses, weights) {
        return;
    }
    log.approximations.push(format!(
        "{target}: free on {}'s pin and pecked for {pressed:.1} s: turned about the pin by σ {:.2} mrad (the pecks press along the axis; their slide is not modelled)",
        seat.target,
        sigma * 1e3
    ));
}

/// `target`'s seat, its pin, its belief and its particles, when it is
/// seated on a pin and held as particles; a Gaussian on a pin is logged
/// as "free on the pin and `gaussian`".
fn on_pin(
    ctx: &Context<'_>,
    target: &str,
    log: &mut StepLog,
    gaussian: &str,
) -> Option<(Seat, Pinned, PartBelief, crate::belief::Particles)> {
    let seat = ctx.store.seat_of(target).cloned()?;
    let pinned = seat.pinned?;
    let belief = ctx.store.get(target).cloned()?;
    let Representation::Particles(particles) = &belief.representation else {
        log.approximations.push(format!(
            "{target}: free on {}'s pin and {gaussian}",
            seat.target
        ));
        return None;
    };
    let particles = particles.clone();
    Some((seat, pinned, belief, particles))
}

/// Sets `target`'s belief to `poses` (base) with `log_weights`, the rest
/// of `belief` kept; false, the belief left as it was, when they do not
/// make particles.
fn moved(
    ctx: &mut Context<'_>,
    target: &str,
    belief: PartBelief,
    poses: Vec<Isometry3<f64>>,
    log_weights: Vec<f64>,
) -> bool {
    let Ok(moved) = crate::belief::Particles::from_log_weights(poses, log_weights) else {
        return false;
    };
    ctx.store.set(
        target,
        PartBelief {
            frame: Frame::Base,
            representation: Representation::Particles(moved),
            ..belief
        },
    );
    true
}

/// `pose` turned by `turn` about `axis` through `pivot` (base).
fn turned(
    pose: &Isometry3<f64>,
    axis: &Unit<Vector3<f64>>,
    pivot: &Point3<f64>,
    turn: f64,
) -> Isometry3<f64> {
    let rotation = UnitQuaternion::from_axis_angle(axis, turn);
    Translation3::from(pivot.coords) * rotation * Translation3::from(-pivot.coords) * pose
}

/// `pose` (base) with its feature `point` (its own frame) moved onto the
/// circle of radius `clearance` about the seat's axis on `support` (base),
/// at angle `theta`, and turned by `turn` about that axis.
fn dragged(
    pose: &Isometry3<f64>,
    support: &Isometry3<f64>,
    seat: &Seat,
    point: Vector3<f64>,
    clearance: f64,
    theta: f64,
    turn: f64,
) -> Isometry3<f64> {
    let axis = Unit::new_normalize(support.rotation * seat.face_normal);
    let root = support * Point3::from(seat.face_point);
    let q = pose * Point3::from(point);
    let r = q - root;
    let d = r - axis.into_inner() * axis.dot(&r);
    let e1 = Unit::new_normalize(
        axis.cross(&Vector3::x())
            .try_normalize(1e-9)
            .unwrap_or_else(|| axis.cross(&Vector3::y())),
    );
    let e2 = axis.cross(&e1);
    let u = (e1.into_inner() * theta.cos() + e2 * theta.sin()) * clearance;
    let shifted = Translation3::from(u - d) * pose;
    // The turn about the axis through the feature's new place.
    let pivot = root + u + axis.into_inner() * axis.dot(&r);
    turned(&shifted, &axis, &pivot, turn)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::surface::Face;

    fn seat() -> Seat {
        Seat {
            target: "base".into(),
            face_point: Vector3::new(0.0, 0.0, 0.03),
            face_normal: Vector3::z(),
            face: Face {
                axis: -Vector3::z(),
                half: 0.03,
                name: "-z",
            },
            target_draws: None,
            pinned: None,
        }
    }

    /// A pecked target turns about its pin through its own feature point
    /// (which stays where it was) by the stated σ after 2 s, its tilts
    /// kept; 4 000 draws, the turn's variance to 7 % (3 of its standard
    /// errors). A target not seated on a pin is left as it is.
    #[test]
    fn a_pecked_target_turns_about_its_pin() {
        use crate::belief::PoseGaussian;
        use crate::cell::CellDescription;
        use crate::cell::scripted::ScriptedCell;
        use crate::exec::store::{BeliefStore, Pinned};
        use crate::exec::{ExecConfig, StepLog};
        use nalgebra::Matrix3;
        use rand::SeedableRng;
        let centre = Isometry3::new(Vector3::new(0.5, 0.1, 0.09), Vector3::new(0.0, 0.0, 0.3));
        let belief = PoseGaussian::new(
            centre,
            Matrix3::from_diagonal(&Vector3::new(1e-8, 1e-8, 1e-8)),
            Matrix3::identity() * 1e-10,
        )
        .expect("valid");
        let particles = belief.sample(4000, &mut rand::rngs::StdRng::seed_from_u64(6));
        let point = Vector3::new(0.0, 0.0, -0.03);
        let description = CellDescription::builtin();
        let config = ExecConfig::default();
        let mut cell = ScriptedCell::new();
        let mut store = BeliefStore::new();
        for name in ["mid", "loose"] {
            store.set(
                name,
                PartBelief::new(Frame::Base, Representation::Particles(particles.clone())),
            );
        }
        store.seat(
            "mid",
            Some(Seat {
                pinned: Some(Pinned {
                    point,
                    clearance: 0.5e-3,
                }),
                ..seat()
            }),
        );
        let mut ctx = Context {
            description: &description,
            config: &config,
            geometry: vec![],
            shapes: vec![],
            symmetries: vec![],
            store,
            rng: rand::rngs::StdRng::seed_from_u64(1),
            cell: &mut cell,
            cell_wall: 0.0,
            calibrated: Default::default(),
            side_streams: 0,
        };
        let mut log = StepLog::default();
        peck_turn(&mut ctx, "mid", 2.0, &mut log);
        peck_turn(&mut ctx, "loose", 2.0, &mut log);
        let poses = |name: &str| match &ctx.store.get(name).expect("a belief").representation {
            Representation::Particles(p) => p.poses().to_vec(),
            Representation::Gaussian(_) => panic!("particles stay particles"),
        };
        assert_eq!(poses("loose"), particles.poses());
        let (mut turn2, mut tilt2) = (0.0, 0.0);
        for (after, before) in poses("mid").iter().zip(particles.poses()) {
            let moved = after * Point3::from(point) - before * Point3::from(point);
            assert!(moved.norm() < 1e-12, "{moved}");
            let axis = before.rotation * Vector3::z();
            let turned = (after.rotation * before.rotation.inverse()).scaled_axis();
            assert!((turned - axis * turned.dot(&axis)).norm() < 1e-12);
            turn2 += turned.dot(&axis).powi(2);
            tilt2 += ((after.rotation.inverse() * before.rotation)
                .scaled_axis()
                .xy())
            .norm_squared();
        }
        let expected = PECK_TURN_SIGMA_RAD.powi(2) + PECK_TURN_VARIANCE_RATE * 2.0;
        assert!(
            (turn2 / 4000.0 / expected - 1.0).abs() < 0.07,
            "{}",
            turn2 / 4000.0
        );
        assert!(tilt2 / 4000.0 < 1e-18, "{tilt2}");
    }

    /// The feature ends on the circle about the support's axis, its height
    /// kept; half a turn of the angle puts it opposite; the turn is about
    /// the axis.
    #[test]
    fn a_dragged_draw_sits_on_the_clearance_circle() {
        let support = Isometry3::new(Vector3::new(0.5, 0.1, 0.03), Vector3::new(0.01, 0.0, 0.3));
        let pose = Isometry3::new(
            Vector3::new(0.5001, 0.1002, 0.09),
            Vector3::new(0.01, 0.0, 0.31),
        );
        let point = Vector3::new(0.0, 0.0, -0.03);
        let c = 0.5e-3;
        let before = support.inverse() * (pose * Point3::from(point));
        let feature = |theta: f64, turn: f64| {
            let moved = dragged(&pose, &support, &seat(), point, c, theta, turn);
            (support.inverse() * (moved * Point3::from(point)), moved)
        };
        for (theta, turn) in [(0.0, 0.0), (1.0, 0.004), (4.0, -0.01)] {
            let (q, moved) = feature(theta, turn);
            assert!((q.x.hypot(q.y) - c).abs() < 1e-12, "{q}");
            assert!((q.z - before.z).abs() < 1e-12);
            let (opposite, _) = feature(theta + std::f64::consts::PI, 0.0);
            assert!((q.coords.xy() + opposite.coords.xy()).norm() < 1e-12);
            let axis = support.rotation * Vector3::z();
            let turned = (moved.rotation * pose.rotation.inverse()).scaled_axis();
            assert!((turned - axis * turn).norm() < 1e-12, "{turned}");
        }
    }
}
