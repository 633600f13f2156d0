//! SO(3) tools: the skew map, the exponential and logarithm, the left
//! Jacobian and its inverse, and Barfoot's `<<A>>`, `<<A,B>>` operators.
//!
//! Rotations are `UnitQuaternion<f64>` (the rotation of nalgebra's
//! `Isometry3`); rotation vectors ξ are `Vector3<f64>` with |ξ| the angle.
//! Every function is numerically safe near the identity (series expansions
//! below 1e-8 rad) and near a half turn.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Below this angle (rad) the closed forms are replaced by their series.
const SMALL_ANGLE: f64 = 1e-8;

/// The skew-symmetric matrix `[v]x`, with `[v]x w = v × w`.
///
/// ```
/// use nalgebra::Vector3;
/// use sigmatask::belief::so3::hat;
/// let (v, w) = (Vector3::new(1.0, 2.0, 3.0), Vector3::new(-2.0, 0.5, 4.0));
/// assert!((hat(&v) * w - v.cross(&w)).norm() < 1e-15);
/// ```
pub fn hat(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The inverse of [`hat`]: the vector of a skew-symmetric matrix (the
/// skew-symmetric part of any matrix).
///
/// ```
/// use nalgebra::Vector3;
/// use sigmatask::belief::so3::{hat, vee};
/// let v = Vector3::new(0.3, -0.2, 0.1);
/// assert_eq!(vee(&hat(&v)), v);
/// ```
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        0.5 * (m[(2, 1)] - m[(1, 2)]),
        0.5 * (m[(0, 2)] - m[(2, 0)]),
        0.5 * (m[(1, 0)] - m[(0, 1)]),
    )
}

/// The exponential map: the rotation by |ξ| about ξ/|ξ|.
///
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector3;
/// use sigmatask::belief::so3::exp;
/// let quarter = exp(&Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
/// assert_relative_eq!(quarter * Vector3::x(), Vector3::y(), epsilon = 1e-15);
/// assert_eq!(exp(&Vector3::zeros()), nalgebra::UnitQuaternion::identity());
/// ```
pub fn exp(xi: &Vector3<f64>) -> UnitQuaternion<f64> {
    let angle = xi.norm();
    let half = 0.5 * angle;
    // sin(θ/2)/θ, with its series near zero.
    let scale = if angle < SMALL_ANGLE {
        0.5 - angle * angle / 48.0
    } else {
        half.sin() / angle
    };
    UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
        half.cos(),
        scale * xi.x,
        scale * xi.y,
        scale * xi.z,
    ))
}

/// The logarithm map: the rotation vector of `r`, with angle in `[0, π]`.
/// Computed from the quaternion, so it stays accurate near a half turn.
///
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector3;
/// use sigmatask::belief::so3::{exp, log};
/// let xi = Vector3::new(0.4, -1.1, 2.0);
/// assert_relative_eq!(log(&exp(&xi)), xi, epsilon = 1e-12);
/// let near_half_turn = Vector3::new(0.0, 0.0, std::f64::consts::PI - 1e-9);
/// assert_relative_eq!(log(&exp(&near_half_turn)), near_half_turn, epsilon = 1e-9);
/// ```
pub fn log(r: &UnitQuaternion<f64>) -> Vector3<f64> {
    let q = r.quaternion();
    // q and -q are one rotation; take w >= 0 for the angle in [0, π].
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let n = v.norm();
    if n < SMALL_ANGLE {
        // θ = 2 atan2(n, w) ≈ 2n/w (1 - n²/(3w²)); ξ = θ v/n.
        return v * (2.0 / w) * (1.0 - n * n / (3.0 * w * w));
    }
    let angle = 2.0 * n.atan2(w);
    v * (angle / n)
}

/// The geodesic distance between two rotations (rad), in `[0, π]`.
///
/// ```
/// use nalgebra::{UnitQuaternion, Vector3};
/// use sigmatask::belief::so3::{angle_between, exp};
/// let a = exp(&Vector3::new(0.0, 0.0, 0.3));
/// assert!((angle_between(&a, &UnitQuaternion::identity()) - 0.3).abs() < 1e-12);
/// ```
pub fn angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    log(&(a * b.inverse())).norm()
}

/// The left Jacobian `J(φ) = (sin θ/θ) I + (1 − sin θ/θ) a aᵀ + ((1 − cos θ)/θ)[a]x`,
/// θ = |φ|, a = φ/θ: `exp(φ + δ) ≈ exp(J(φ) δ) exp(φ)`.
///
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::{Matrix3, Vector3};
/// use sigmatask::belief::so3::left_jacobian;
/// assert_relative_eq!(left_jacobian(&Vector3::zeros()), Matrix3::identity());
/// let phi = Vector3::new(0.1, 0.2, -0.3);
/// assert_relative_eq!(left_jacobian(&phi) * phi, phi, epsilon = 1e-14); // J φ = φ
/// ```
pub fn left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let angle = phi.norm();
    let k = hat(phi);
    let a2 = angle * angle;
    // (1 − cos θ)/θ² as 2 sin²(θ/2)/θ², free of cancellation.
    let a = if angle < SMALL_ANGLE {
        0.5 - a2 / 24.0
    } else {
        let s = (0.5 * angle).sin();
        2.0 * s * s / a2
    };
    // (θ − sin θ)/θ³ cancels badly for small θ: use its series there.
    let b = if angle < 1e-4 {
        1.0 / 6.0 - a2 / 120.0 + a2 * a2 / 5040.0
    } else {
        (angle - angle.sin()) / (a2 * angle)
    };
    Matrix3::identity() + k * a + k * k * b
}

/// The inverse of the left Jacobian, in closed form (valid for |φ| < 2π):
/// `J⁻¹ = I − ½[φ]x + (1/θ²)(1 − (θ/2) cot(θ/2)) [φ]x²`.
///
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::{Matrix3, Vector3};
/// use sigmatask::belief::so3::{left_jacobian, left_jacobian_inverse};
/// let phi = Vector3::new(1.0, -2.0, 0.5);
/// assert_relative_eq!(left_jacobian(&phi) * left_jacobian_inverse(&phi), Matrix3::identity(), epsilon = 1e-12);
/// ```
pub fn left_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
    let angle = phi.norm();
    let k = hat(phi);
    let c = if angle < 1e-4 {
        // 1/12 + θ²/720 + θ⁴/30240: the series of the closed form below.
        1.0 / 12.0 + angle * angle / 720.0 + angle.powi(4) / 30240.0
    } else {
        let half = 0.5 * angle;
        (1.0 - half / half.tan()) / (angle * angle)
    };
    Matrix3::identity() - k * 0.5 + k * k * c
}

/// Barfoot's `<<A>> = −tr(A) I + A`.
///
/// ```
/// use nalgebra::Matrix3;
/// use sigmatask::belief::so3::bracket;
/// assert_eq!(bracket(&Matrix3::identity()), Matrix3::identity() * -2.0);
/// ```
pub fn bracket(a: &Matrix3<f64>) -> Matrix3<f64> {
    a - Matrix3::identity() * a.trace()
}

/// Barfoot's `<<A, B>> = <<A>><<B>> + <<B A>>`.
///
/// ```
/// use nalgebra::Matrix3;
/// use sigmatask::belief::so3::{bracket, bracket2};
/// let (a, b) = (Matrix3::identity(), Matrix3::from_diagonal_element(2.0));
/// assert_eq!(bracket2(&a, &b), bracket(&a) * bracket(&b) + bracket(&(b * a)));
/// ```
pub fn bracket2(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix3<f64> {
    bracket(a) * bracket(b) + bracket(&(b * a))
}

/// The rotation nearest a matrix that should be one (orthonormal to within
/// rounding), by nalgebra's iteration bounded to 100 steps: `None` for a
/// matrix that is not finite or whose determinant is not positive (a
/// reflection or a degenerate frame, on which an unbounded iteration never
/// ends; found by fuzzing the hand-eye pairs).
///
/// ```
/// use nalgebra::{Matrix3, UnitQuaternion, Vector3};
/// use sigmatask::belief::so3::nearest_rotation;
/// let r = UnitQuaternion::from_scaled_axis(Vector3::new(0.1, -0.2, 0.3));
/// let back = nearest_rotation(&r.to_rotation_matrix().into_inner()).unwrap();
/// assert!(back.angle_to(&r) < 1e-12);
/// assert!(nearest_rotation(&-Matrix3::identity()).is_none());
/// assert!(nearest_rotation(&(Matrix3::identity() * f64::NAN)).is_none());
/// ```
pub fn nearest_rotation(m: &Matrix3<f64>) -> Option<UnitQuaternion<f64>> {
    if !m.iter().all(|v| v.is_finite()) || m.determinant() <= 0.0 {
        return None;
    }
    let rotation =
        nalgebra::Rotation3::from_matrix_eps(m, f64::EPSILON, 100, nalgebra::Rotation3::identity());
    Some(UnitQuaternion::from_rotation_matrix(&rotation))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn rotation_vector() -> impl Strategy<Value = Vector3<f64>> {
        // |ξ| < π, from tiny to near a half turn.
        (
            -1.0f64..1.0,
            -1.0f64..1.0,
            -1.0f64..1.0,
            prop_oneof![0.0f64..1e-7, 0.0f64..(std::f64::consts::PI - 1e-5)],
        )
            .prop_filter("a direction", |(x, y, z, _)| x * x + y * y + z * z > 1e-6)
            .prop_map(|(x, y, z, angle)| Vector3::new(x, y, z).normalize() * angle)
    }

    proptest! {
        #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(3), ..ProptestConfig::default() })]
        #[test]
        fn log_inverts_exp(xi in rotation_vector()) {
            let back = log(&exp(&xi));
            prop_assert!((back - xi).norm() <= 1e-9 * (1.0 + xi.norm()), "{xi} -> {back}");
        }

        #[test]
        fn exp_matches_nalgebra(xi in rotation_vector()) {
            let ours = exp(&xi);
            let theirs = UnitQuaternion::from_scaled_axis(xi);
            prop_assert!(ours.angle_to(&theirs) < 1e-12);
        }

        #[test]
        fn jacobian_times_inverse_is_identity(xi in rotation_vector()) {
            let product = left_jacobian(&xi) * left_jacobian_inverse(&xi);
            prop_assert!((product - Matrix3::identity()).norm() < 1e-9 * (1.0 + 1.0 / (std::f64::consts::PI - xi.norm()).max(1e-3)));
        }
    }

    #[test]
    fn left_jacobian_is_the_derivative_of_exp() {
        // exp(φ + δ) ≈ exp(J(φ) δ) exp(φ), checked by finite differences.
        let phi = Vector3::new(0.7, -0.4, 1.2);
        let delta = Vector3::new(1e-6, -2e-6, 0.5e-6);
        let lhs = exp(&(phi + delta));
        let rhs = exp(&(left_jacobian(&phi) * delta)) * exp(&phi);
        assert!(lhs.angle_to(&rhs) < 1e-11);
    }

    #[test]
    fn series_and_closed_forms_agree_at_the_switch() {
        for angle in [0.9e-8, 1.1e-8, 0.9e-4, 1.1e-4] {
            let phi = Vector3::new(1.0, 2.0, 2.0).normalize() * angle;
            assert_relative_eq!(
                left_jacobian(&phi) * left_jacobian_inverse(&phi),
                Matrix3::identity(),
                epsilon = 1e-14
            );
        }
    }
}
