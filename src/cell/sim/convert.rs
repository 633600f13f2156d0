//! The one place that converts between nalgebra (the project's math) and
//! rapier's glam types. Everything else in `sim/` speaks nalgebra at its
//! edges and calls these.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::math::{Pose, Rotation, Vector};

/// nalgebra vector → rapier vector.
pub fn vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// rapier vector → nalgebra vector.
pub fn from_vector(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// nalgebra rotation → rapier rotation.
pub fn rotation(q: &UnitQuaternion<f64>) -> Rotation {
    let c = q.quaternion();
    Rotation::from_xyzw(c.i, c.j, c.k, c.w)
}

/// rapier rotation → nalgebra rotation (renormalised).
pub fn from_rotation(q: Rotation) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z))
}

/// nalgebra isometry → rapier pose.
pub fn pose(iso: &Isometry3<f64>) -> Pose {
    Pose::from_parts(vector(&iso.translation.vector), rotation(&iso.rotation))
}

/// rapier pose → nalgebra isometry.
pub fn from_pose(pose: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(from_vector(pose.translation)),
        from_rotation(pose.rotation),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(4), ..ProptestConfig::default() })]
        #[test]
        fn isometries_round_trip(x in -2.0f64..2.0, y in -2.0f64..2.0, z in -2.0f64..2.0,
                                 rx in -3.0f64..3.0, ry in -3.0f64..3.0, rz in -3.0f64..3.0) {
            let iso = Isometry3::new(Vector3::new(x, y, z), Vector3::new(rx, ry, rz));
            let back = from_pose(&pose(&iso));
            prop_assert!((back.translation.vector - iso.translation.vector).norm() < 1e-15);
            prop_assert!(back.rotation.angle_to(&iso.rotation) < 1e-12);
        }
    }

    #[test]
    fn a_converted_pose_moves_points_as_the_isometry_does() {
        let iso = Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.4, 0.5, -0.6));
        let p = Point3::new(0.7, -0.8, 0.9);
        let ours = iso * p;
        let theirs = pose(&iso).transform_point(vector(&p.coords));
        assert!((from_vector(theirs) - ours.coords).norm() < 1e-14);
    }
}
