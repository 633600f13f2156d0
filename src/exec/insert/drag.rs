//! A target that is not fixed but sits on another part's pin, pressed and
//! swept across by a search: the press can drag it within that pin's
//! clearance and turn it about the pin, which nothing measures. A
//! one-pin search over such a target pecks instead (`search.rs`) and is
//! not dragged; a rotation search (`pins=2`) still slides at each turn,
//! and this models what that does.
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
use crate::exec::store::{Frame, PartBelief, Representation, Seat};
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
    let Some(seat) = ctx.store.seat_of(target).cloned() else {
        return;
    };
    let Some(pinned) = seat.pinned else {
        return;
    };
    let Some(belief) = ctx.store.get(target).cloned() else {
        return;
    };
    let Representation::Particles(particles) = &belief.representation else {
        log.approximations.push(format!(
            "{target}: free on {}'s pin and swept across by the search, but a Gaussian: a drag within the clearance is not modelled",
            seat.target
        ));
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
    let Ok(moved) = crate::belief::Particles::from_log_weights(
        poses,
        particles.weights().log_values().to_vec(),
    ) else {
        return;
    };
    ctx.store.set(
        target,
        PartBelief {
            frame: Frame::Base,
            representation: Representation::Particles(moved),
            ..belief
        },
    );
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
    let rotation = UnitQuaternion::from_axis_angle(&axis, turn);
    Translation3::from(pivot.coords) * rotation * Translation3::from(-pivot.coords) * shifted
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
