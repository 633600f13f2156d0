//! Properties of the belief math over random inputs: covariances stay
//! symmetric positive semi-definite through every operation, compose then
//! inverse gives the identity, and the conversions keep their invariants.

use nalgebra::{Isometry3, Matrix3, Translation3, Vector3};
use proptest::prelude::*;
use sigmatask::belief::so3::exp;
use sigmatask::belief::{PoseGaussian, PoseGaussianSe3};

fn vector(scale: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-scale..scale, -scale..scale, -scale..scale).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

fn pose() -> impl Strategy<Value = Isometry3<f64>> {
    (vector(2.0), vector(3.0))
        .prop_map(|(t, r)| Isometry3::from_parts(Translation3::from(t), exp(&r)))
}

/// A PSD matrix `A Aᵀ` with σ up to `sigma`, sometimes singular.
fn psd(sigma: f64) -> impl Strategy<Value = Matrix3<f64>> {
    (vector(sigma), vector(sigma), vector(sigma), 0usize..4).prop_map(|(a, b, c, zeroed)| {
        let mut m = Matrix3::from_columns(&[a, b, c]);
        if zeroed < 3 {
            m.set_column(zeroed, &Vector3::zeros());
        }
        m * m.transpose()
    })
}

fn belief() -> impl Strategy<Value = PoseGaussian> {
    (pose(), psd(0.2), psd(0.01))
        .prop_map(|(m, r, t)| PoseGaussian::new(m, r, t).expect("valid by construction"))
}

fn is_symmetric_psd(m: &Matrix3<f64>) -> bool {
    let scale = m.amax().max(1e-300);
    let symmetric = (m - m.transpose()).amax() <= 1e-12 * scale;
    let eigen = nalgebra::SymmetricEigen::new(*m);
    symmetric && eigen.eigenvalues.iter().all(|&l| l >= -1e-10 * scale)
}

fn check(b: &PoseGaussian) -> Result<(), TestCaseError> {
    prop_assert!(is_symmetric_psd(b.cov_rot()), "Σ_R {}", b.cov_rot());
    prop_assert!(is_symmetric_psd(b.cov_trans()), "Σ_t {}", b.cov_trans());
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(2), ..ProptestConfig::default() })]
    #[test]
    fn every_operation_keeps_covariances_symmetric_psd(a in belief(), b in belief()) {
        check(&a.compose(&b))?;
        check(&a.compose_fourth_order(&b))?;
        check(&a.inverse())?;
        check(&a.in_part_frame())?;
        check(&a.transformed(b.mean()))?;
        let (back, _) = PoseGaussianSe3::from_decoupled(&a).to_decoupled();
        check(&back)?;
        let coupled = PoseGaussianSe3::from_decoupled(&a).compose(&PoseGaussianSe3::from_decoupled(&b));
        let (decoupled, _) = coupled.inverse().to_decoupled();
        check(&decoupled)?;
        let planar = a.planar();
        let eigen = nalgebra::SymmetricEigen::new(*planar.cov());
        prop_assert!(eigen.eigenvalues.iter().all(|&l| l >= -1e-12));
    }

    #[test]
    fn fusion_keeps_covariances_psd_and_shrinks_them(a in belief(), b in belief()) {
        // Fuse two estimates of one pose: b's mean moved near a's.
        let near = PoseGaussian::new(*a.mean(), *b.cov_rot() + Matrix3::identity() * 1e-6, *b.cov_trans() + Matrix3::identity() * 1e-8).expect("valid");
        let a = PoseGaussian::new(*a.mean(), *a.cov_rot() + Matrix3::identity() * 1e-6, *a.cov_trans() + Matrix3::identity() * 1e-8).expect("valid");
        let fused = PoseGaussian::fuse(&[a.clone(), near]).expect("regular");
        check(&fused)?;
        prop_assert!(fused.cov_rot().trace() <= a.cov_rot().trace() * (1.0 + 1e-9));
        prop_assert!(fused.cov_trans().trace() <= a.cov_trans().trace() * (1.0 + 1e-9));
    }

    #[test]
    fn compose_then_inverse_is_the_identity(a in belief()) {
        let round = a.compose(&a.inverse());
        let mean = round.mean();
        prop_assert!(mean.translation.vector.norm() < 1e-9, "{}", mean.translation.vector);
        prop_assert!(mean.rotation.angle() < 1e-9);
        let back = a.inverse().inverse();
        prop_assert!((back.mean().to_homogeneous() - a.mean().to_homogeneous()).amax() < 1e-9);
        prop_assert!((back.cov_rot() - a.cov_rot()).amax() <= 1e-12 * a.cov_rot().amax().max(1e-300));
    }

    #[test]
    fn volume_does_not_depend_on_the_frame(a in belief()) {
        let part = a.in_part_frame();
        let (v1, v2) = (a.volume(), part.volume());
        // Determinants of singular matrices are rounding noise: compare on
        // the scale of the traces.
        let scale = (a.cov_rot().trace().powi(3) * a.cov_trans().trace().powi(3)).sqrt();
        prop_assert!((v1 - v2).abs() <= 1e-9 * scale.max(1e-300), "{v1} {v2}");
    }
}
