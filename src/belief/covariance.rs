//! Covariance matrices: validation, symmetric square roots, and the
//! comparisons the Monte Carlo tests use.

use super::BeliefError;
use nalgebra::{DMatrix, SMatrix, SymmetricEigen};

/// Eigenvalues and eigenvectors of a symmetric matrix of any fixed size
/// (through nalgebra's dynamic decomposition, which has no bound on `D`).
fn symmetric_eigen<const D: usize>(m: &SMatrix<f64, D, D>) -> (Vec<f64>, SMatrix<f64, D, D>) {
    let eigen = SymmetricEigen::new(DMatrix::from_column_slice(D, D, m.as_slice()));
    let vectors = SMatrix::<f64, D, D>::from_column_slice(eigen.eigenvectors.as_slice());
    (eigen.eigenvalues.iter().copied().collect(), vectors)
}

/// Checks that `m` is finite, symmetric and positive semi-definite, within a
/// tolerance relative to its size; returns its exactly symmetric part.
/// `what` names the matrix in the error.
///
/// ```
/// use nalgebra::Matrix3;
/// use sigmatask::belief::covariance::validated;
/// assert!(validated(&Matrix3::identity(), "cov").is_ok());
/// assert!(validated(&Matrix3::from_diagonal_element(-1.0), "cov").is_err());
/// ```
pub fn validated<const D: usize>(
    m: &SMatrix<f64, D, D>,
    what: &'static str,
) -> Result<SMatrix<f64, D, D>, BeliefError> {
    if m.iter().any(|x| !x.is_finite()) {
        return Err(BeliefError::NotFinite { what });
    }
    let scale = m.amax().max(f64::MIN_POSITIVE);
    let asymmetry = (m - m.transpose()).amax();
    if asymmetry > 1e-9 * scale {
        return Err(BeliefError::NotSymmetric { what, asymmetry });
    }
    let symmetric = (m + m.transpose()) * 0.5;
    let min_eigenvalue = symmetric_eigen(&symmetric)
        .0
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    if min_eigenvalue < -1e-9 * scale {
        return Err(BeliefError::NotPositiveSemidefinite {
            what,
            min_eigenvalue,
        });
    }
    Ok(symmetric)
}

/// The exact symmetric part `(m + mᵀ)/2`.
///
/// ```
/// use nalgebra::Matrix2;
/// use sigmatask::belief::covariance::symmetrized;
/// assert_eq!(symmetrized(&Matrix2::new(1.0, 2.0, 0.0, 1.0)), Matrix2::new(1.0, 1.0, 1.0, 1.0));
/// ```
pub fn symmetrized<const D: usize>(m: &SMatrix<f64, D, D>) -> SMatrix<f64, D, D> {
    (m + m.transpose()) * 0.5
}

/// A square root `L` with `L Lᵀ = Σ` of a symmetric positive semi-definite
/// matrix, by eigen-decomposition (so singular covariances, such as a belief
/// that is exact along one axis, are fine; tiny negative eigenvalues from
/// rounding count as zero).
///
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Matrix3;
/// use sigmatask::belief::covariance::sqrt_psd;
/// let cov = Matrix3::new(4.0, 1.0, 0.0, 1.0, 2.0, 0.0, 0.0, 0.0, 0.0);
/// let l = sqrt_psd(&cov);
/// assert_relative_eq!(l * l.transpose(), cov, epsilon = 1e-12);
/// ```
pub fn sqrt_psd<const D: usize>(m: &SMatrix<f64, D, D>) -> SMatrix<f64, D, D> {
    let (values, mut l) = symmetric_eigen(&symmetrized(m));
    for (j, lambda) in values.iter().enumerate() {
        let s = lambda.max(0.0).sqrt();
        for i in 0..D {
            l[(i, j)] *= s;
        }
    }
    l
}

/// The relative Frobenius error `‖a − b‖_F / ‖b‖_F` of `a` against the
/// reference `b`.
///
/// ```
/// use nalgebra::Matrix2;
/// use sigmatask::belief::covariance::relative_frobenius;
/// let b = Matrix2::identity();
/// assert!((relative_frobenius(&(b * 1.01), &b) - 0.01).abs() < 1e-12);
/// ```
pub fn relative_frobenius<const D: usize>(a: &SMatrix<f64, D, D>, b: &SMatrix<f64, D, D>) -> f64 {
    (a - b).norm() / b.norm().max(f64::MIN_POSITIVE)
}
