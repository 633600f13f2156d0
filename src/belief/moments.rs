//! Sample moments: the mean and the unbiased covariance of equally weighted
//! samples, in one place (every planner that samples a belief uses these).

use nalgebra::{SMatrix, SVector};

/// The mean and the covariance (divided by `n − 1`, by 1 below two
/// samples) of `points`; zeros for none.
///
/// ```
/// use nalgebra::Vector2;
/// use sigmatask::belief::moments::mean_cov;
/// let (mean, cov) = mean_cov(&[Vector2::new(0.0, 0.0), Vector2::new(2.0, 0.0)]);
/// assert_eq!(mean, Vector2::new(1.0, 0.0));
/// assert_eq!(cov[(0, 0)], 2.0);
/// ```
pub fn mean_cov<const D: usize>(
    points: &[SVector<f64, D>],
) -> (SVector<f64, D>, SMatrix<f64, D, D>) {
    let n = points.len().max(1) as f64;
    let mean = points.iter().sum::<SVector<f64, D>>() / n;
    let cov = points
        .iter()
        .map(|p| (p - mean) * (p - mean).transpose())
        .sum::<SMatrix<f64, D, D>>()
        / (n - 1.0).max(1.0);
    (mean, cov)
}

/// The mean and the standard deviation (over `n − 1`) of scalars.
///
/// ```
/// use sigmatask::belief::moments::mean_sd;
/// let (mean, sd) = mean_sd(&[1.0, 3.0]);
/// assert_eq!((mean, sd), (2.0, 2f64.sqrt()));
/// ```
pub fn mean_sd(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, var.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    #[test]
    fn the_moments_of_gaussian_draws_are_the_gaussian_s() {
        // x ~ N((1, −2), diag(4, 0.25)) with correlation 0.5, 20 000 draws:
        // within 3 standard errors.
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
        let l = Matrix2::new(2.0, 0.0, 0.25, 0.5f64 * 0.75f64.sqrt());
        let points: Vec<Vector2<f64>> = (0..20_000)
            .map(|_| {
                let z = Vector2::new(
                    StandardNormal.sample(&mut rng),
                    StandardNormal.sample(&mut rng),
                );
                Vector2::new(1.0, -2.0) + l * z
            })
            .collect();
        let (mean, cov) = mean_cov(&points);
        let want = l * l.transpose();
        assert!((mean - Vector2::new(1.0, -2.0)).norm() < 3.0 * 2.0 / 141.0);
        assert!(
            (cov - want).norm() < 3.0 * 4.0 * (2.0f64 / 20_000.0).sqrt(),
            "{cov}"
        );
    }
}
