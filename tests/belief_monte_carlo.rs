//! Every formula of the belief math against Monte Carlo, with stated
//! tolerances. Seeded; 100 000 samples unless said (the sampling error of a
//! 3×3 covariance is then ≈ 0.5 % relative Frobenius, leaving the rest of
//! each tolerance for the approximation under test).

use nalgebra::{Isometry3, Matrix3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};
use rand::SeedableRng;
use rand::rngs::StdRng;
use sigmatask::belief::covariance::{relative_frobenius, sqrt_psd};
use sigmatask::belief::so3::{exp, log};
use sigmatask::belief::{
    FitConfig, Fitted, LogWeights, Particles, PlanarParticles, PoseGaussian, PoseGaussianSe3,
};

const SAMPLES: usize = 100_000;

fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

/// A covariance with the given σ along axes turned by `turn`.
fn covariance(sigmas: [f64; 3], turn: Vector3<f64>) -> Matrix3<f64> {
    let r = exp(&turn).to_rotation_matrix();
    let d = Matrix3::from_diagonal(&Vector3::from(sigmas).map(|s| s * s));
    r.matrix() * d * r.matrix().transpose()
}

fn pose(translation: [f64; 3], rotation: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(translation[0], translation[1], translation[2]),
        exp(&Vector3::from(rotation)),
    )
}

/// `n` draws of the product `A · B` of independent draws of `a` and `b`.
fn composed_samples(
    a: &PoseGaussian,
    b: &PoseGaussian,
    n: usize,
    r: &mut StdRng,
) -> Vec<Isometry3<f64>> {
    let (pa, pb) = (a.sample(n, r), b.sample(n, r));
    pa.poses()
        .iter()
        .zip(pb.poses())
        .map(|(x, y)| x * y)
        .collect()
}

/// Second moments of the world-side perturbations of `poses` about `mean`.
fn empirical(poses: &[Isometry3<f64>], mean: &Isometry3<f64>) -> (Matrix3<f64>, Matrix3<f64>) {
    let n = poses.len() as f64;
    let (mut rot, mut trans) = (Matrix3::zeros(), Matrix3::zeros());
    for p in poses {
        let r = log(&(p.rotation * mean.rotation.inverse()));
        let t = p.translation.vector - mean.translation.vector;
        rot += r * r.transpose();
        trans += t * t.transpose();
    }
    (rot / n, trans / n)
}

/// The camera-in-base and part-in-camera beliefs of a perception chain:
/// rotation σ ≈ 0.08 rad, anisotropic, lever arms of 0.3–0.8 m.
fn chain(scale: f64) -> (PoseGaussian, PoseGaussian) {
    let a = PoseGaussian::new(
        pose([0.8, -0.2, 1.1], [0.3, -2.2, 0.4]),
        covariance(
            [0.08 * scale, 0.05 * scale, 0.1 * scale],
            Vector3::new(0.2, 0.1, -0.3),
        ),
        covariance([0.004, 0.002, 0.006], Vector3::new(-0.4, 0.0, 0.2)),
    )
    .expect("valid");
    let b = PoseGaussian::new(
        pose([0.1, 0.25, 0.6], [-0.5, 0.2, 1.0]),
        covariance(
            [0.06 * scale, 0.09 * scale, 0.07 * scale],
            Vector3::new(0.5, -0.2, 0.1),
        ),
        covariance([0.003, 0.005, 0.002], Vector3::new(0.1, 0.3, 0.0)),
    )
    .expect("valid");
    (a, b)
}

#[test]
fn compose_first_order_within_2_percent() {
    let (a, b) = chain(1.0);
    let predicted = a.compose(&b);
    let mut r = rng(1);
    let composed = composed_samples(&a, &b, SAMPLES, &mut r);
    let (rot, trans) = empirical(&composed, predicted.mean());
    let (e_rot, e_trans) = (
        relative_frobenius(predicted.cov_rot(), &rot),
        relative_frobenius(predicted.cov_trans(), &trans),
    );
    println!("compose: rotation error {e_rot:.4}, translation error {e_trans:.4}");
    assert!(e_rot <= 0.02, "rotation error {e_rot}");
    assert!(e_trans <= 0.02, "translation error {e_trans}");
}

#[test]
fn inverse_within_2_percent() {
    let (a, _) = chain(1.0);
    let predicted = a.inverse();
    let samples = a.sample(SAMPLES, &mut rng(2));
    let inverted: Vec<_> = samples.poses().iter().map(|p| p.inverse()).collect();
    let (rot, trans) = empirical(&inverted, predicted.mean());
    let (e_rot, e_trans) = (
        relative_frobenius(predicted.cov_rot(), &rot),
        relative_frobenius(predicted.cov_trans(), &trans),
    );
    println!("inverse: rotation error {e_rot:.4}, translation error {e_trans:.4}");
    assert!(e_rot <= 0.02 && e_trans <= 0.02, "{e_rot} {e_trans}");
    // The bug the design notes in the public code (Σ_R' = Σ_R) is far off.
    assert!(relative_frobenius(a.cov_rot(), &rot) > 0.2);
}

#[test]
fn fourth_order_beats_first_order_at_large_rotations() {
    // At σ ≈ 0.25 rad the first-order error is ≈ 2 %; the sampling floor at
    // 400 000 samples is ≈ 0.5 %, so the fourth order must come down near it.
    let (a, b) = chain(0.25 / 0.08);
    let (first, fourth) = (a.compose(&b), a.compose_fourth_order(&b));
    let mut r = rng(3);
    let n = 400_000;
    let composed = composed_samples(&a, &b, n, &mut r);
    let (rot, _) = empirical(&composed, first.mean());
    let (e1, e4) = (
        relative_frobenius(first.cov_rot(), &rot),
        relative_frobenius(fourth.cov_rot(), &rot),
    );
    println!("σ ≈ 0.25 rad: first order {e1:.4}, fourth order {e4:.4}");
    assert!(
        e4 < 0.6 * e1,
        "fourth order {e4} is not clearly better than first {e1}"
    );
}

#[test]
fn sample_then_fit_recovers_the_belief_within_2_percent() {
    let (a, _) = chain(1.0);
    let particles = a.sample(SAMPLES, &mut rng(4));
    let fitted = particles.fit_gaussian().expect("particles");
    let e_rot = relative_frobenius(fitted.cov_rot(), a.cov_rot());
    let e_trans = relative_frobenius(fitted.cov_trans(), a.cov_trans());
    // The mean's error in units of σ along the worst direction.
    let (dr, dt) = a.perturbation_to(fitted.mean());
    let mean_rot = (a.cov_rot().try_inverse().expect("regular") * dr)
        .dot(&dr)
        .sqrt();
    let mean_trans = (a.cov_trans().try_inverse().expect("regular") * dt)
        .dot(&dt)
        .sqrt();
    println!(
        "round trip: Σ_R {e_rot:.4}, Σ_t {e_trans:.4}, mean {mean_rot:.4}σ / {mean_trans:.4}σ"
    );
    assert!(e_rot <= 0.02 && e_trans <= 0.02);
    assert!(mean_rot <= 0.02 && mean_trans <= 0.02);
    let report = particles.fit(&FitConfig::default()).expect("particles");
    assert!(
        !report.is_multimodal(),
        "a Gaussian sample is unimodal: {:?}",
        report.diagnostics
    );
}

#[test]
fn fusion_matches_the_information_form_and_monte_carlo() {
    let truth = pose([0.4, 0.1, 0.2], [0.1, 0.2, 0.3]);
    let (s1, s2) = (
        covariance([0.02, 0.05, 0.03], Vector3::new(0.3, 0.0, 0.0)),
        covariance([0.04, 0.01, 0.03], Vector3::new(0.0, 0.5, 0.2)),
    );
    let (t1, t2) = (
        covariance([0.002, 0.004, 0.001], Vector3::zeros()),
        covariance([0.003, 0.001, 0.002], Vector3::new(0.0, 0.0, 0.7)),
    );
    let information = |a: &Matrix3<f64>, b: &Matrix3<f64>| {
        (a.try_inverse().expect("regular") + b.try_inverse().expect("regular"))
            .try_inverse()
            .expect("regular")
    };
    let (info_rot, info_trans) = (information(&s1, &s2), information(&t1, &t2));
    // Two estimates that agree: the fused belief is the information form.
    let agree = PoseGaussian::fuse(&[
        PoseGaussian::new(truth, s1, t1).expect("valid"),
        PoseGaussian::new(truth, s2, t2).expect("valid"),
    ])
    .expect("regular");
    assert!(relative_frobenius(agree.cov_rot(), &info_rot) < 1e-9);
    assert!(relative_frobenius(agree.cov_trans(), &info_trans) < 1e-9);
    // Noisy estimates: the spread of the fused means matches the predicted
    // covariance (averaged over runs: the Jacobians depend on the residuals).
    let (l1, l2, m1, m2) = (sqrt_psd(&s1), sqrt_psd(&s2), sqrt_psd(&t1), sqrt_psd(&t2));
    let mut r = rng(5);
    let runs = 20_000;
    let mut means = Vec::with_capacity(runs);
    let (mut predicted_rot, mut predicted_trans) = (Matrix3::zeros(), Matrix3::zeros());
    let z = |r: &mut StdRng| {
        use rand::RngExt;
        Vector3::new(
            r.sample(rand_distr::StandardNormal),
            r.sample(rand_distr::StandardNormal),
            r.sample(rand_distr::StandardNormal),
        )
    };
    for _ in 0..runs {
        let e1 = Isometry3::from_parts(
            Translation3::from(truth.translation.vector + m1 * z(&mut r)),
            exp(&(l1 * z(&mut r))) * truth.rotation,
        );
        let e2 = Isometry3::from_parts(
            Translation3::from(truth.translation.vector + m2 * z(&mut r)),
            exp(&(l2 * z(&mut r))) * truth.rotation,
        );
        let fused = PoseGaussian::fuse(&[
            PoseGaussian::new(e1, s1, t1).expect("valid"),
            PoseGaussian::new(e2, s2, t2).expect("valid"),
        ])
        .expect("regular");
        predicted_rot += fused.cov_rot() / runs as f64;
        predicted_trans += fused.cov_trans() / runs as f64;
        means.push(*fused.mean());
    }
    let (rot, trans) = empirical(&means, &truth);
    let e_rot = relative_frobenius(&predicted_rot, &rot);
    let e_trans = relative_frobenius(&predicted_trans, &trans);
    println!("fusion: predicted vs Monte Carlo, rotation {e_rot:.4}, translation {e_trans:.4}");
    assert!(e_rot <= 0.03 && e_trans <= 0.03, "{e_rot} {e_trans}");
}

#[test]
fn coupled_compose_and_inverse_within_2_percent_and_the_decoupled_loss_is_measured() {
    let (a, b) = chain(1.0);
    let (ca, cb) = (
        PoseGaussianSe3::from_decoupled(&a),
        PoseGaussianSe3::from_decoupled(&b),
    );
    let mut r = rng(6);
    let (pa, pb) = (ca.sample(SAMPLES, &mut r), cb.sample(SAMPLES, &mut r));
    let check = |predicted: &PoseGaussianSe3, poses: &[Isometry3<f64>]| {
        let mut cov = Matrix6::zeros();
        for p in poses {
            let xi: Vector6<f64> = predicted.perturbation_to(p);
            cov += xi * xi.transpose();
        }
        relative_frobenius(predicted.cov(), &(cov / poses.len() as f64))
    };
    let composed: Vec<_> = pa
        .poses()
        .iter()
        .zip(pb.poses())
        .map(|(x, y)| x * y)
        .collect();
    let e_compose = check(&ca.compose(&cb), &composed);
    let inverted: Vec<_> = pa.poses().iter().map(|p| p.inverse()).collect();
    let e_inverse = check(&ca.inverse(), &inverted);
    println!("coupled: compose {e_compose:.4}, inverse {e_inverse:.4}");
    assert!(
        e_compose <= 0.02 && e_inverse <= 0.02,
        "{e_compose} {e_inverse}"
    );

    // The decoupled compose drops Cov(ξ_t, ξ_R); Monte Carlo shows it is
    // there and the reported value matches it.
    let dropped = a.dropped_cross_covariance(&b);
    let decoupled = a.compose(&b);
    let (pa, pb) = (a.sample(SAMPLES, &mut r), b.sample(SAMPLES, &mut r));
    let mut cross = Matrix3::zeros();
    for (x, y) in pa.poses().iter().zip(pb.poses()) {
        let (dr, dt) = decoupled.perturbation_to(&(x * y));
        cross += dt * dr.transpose();
    }
    cross /= SAMPLES as f64;
    let e_cross = relative_frobenius(&dropped.cov_trans_rot, &cross);
    println!(
        "dropped cross-covariance: error {e_cross:.4}, max correlation {:.3}",
        dropped.max_correlation
    );
    assert!(e_cross <= 0.03, "{e_cross}");
    assert!(
        dropped.max_correlation > 0.1,
        "this chain has a real coupling"
    );
}

#[test]
fn nees_of_the_truth_averages_its_degrees_of_freedom() {
    let (a, _) = chain(1.0);
    let truths = a.sample(SAMPLES, &mut rng(7));
    let mut total = 0.0;
    for t in truths.poses() {
        let (nees, dof) = a.nees(t);
        assert_eq!(dof, 6);
        total += nees;
    }
    let mean = total / SAMPLES as f64;
    println!("mean NEES {mean:.3} (dof 6)");
    assert!((mean - 6.0).abs() < 0.06, "{mean}");
}

#[test]
fn systematic_resampling_counts_are_floor_or_ceil_of_n_w() {
    let log_weights: Vec<f64> = (0..50).map(|i| (i as f64 * 0.37).sin() * 3.0).collect();
    let weights = LogWeights::from_log(log_weights).expect("finite");
    let w = weights.normalized();
    for seed in 0..20 {
        let n = 1000;
        let picks = weights.systematic_indices(n, &mut rng(seed));
        for (i, wi) in w.iter().enumerate() {
            let count = picks.iter().filter(|&&p| p == i).count() as f64;
            let expected = wi * n as f64;
            assert!(
                count >= expected.floor() - 1e-9 && count <= expected.ceil() + 1e-9,
                "particle {i}: {count} picks for n·w = {expected}"
            );
        }
    }
}

#[test]
fn roughening_widens_by_the_stated_factor_and_keeps_the_mean() {
    let (a, _) = chain(1.0);
    let mut particles = a.sample(50_000, &mut rng(8));
    let before = particles.fit_gaussian().expect("particles");
    particles.roughen(0.5, &mut rng(9));
    let after = particles.fit_gaussian().expect("particles");
    // Per coordinate the jitter adds (k · σ · N^(−1/6))² to σ².
    let factor = 1.0 + (0.5f64 * 50_000f64.powf(-1.0 / 6.0)).powi(2);
    for i in 0..3 {
        let ratio = after.cov_trans()[(i, i)] / before.cov_trans()[(i, i)];
        assert!(
            (ratio - factor).abs() < 0.02,
            "axis {i}: {ratio} vs {factor}"
        );
    }
    let (dr, dt) = before.perturbation_to(after.mean());
    assert!(dr.norm() < 0.003 && dt.norm() < 1e-4);
}

#[test]
fn planar_sampling_and_fit_match_the_table_marginal() {
    let mean = pose([0.3, 0.1, 0.055], [0.0, 0.0, 2.5]);
    let belief = PoseGaussian::new(
        mean,
        covariance([0.01, 0.01, 0.06], Vector3::zeros()),
        covariance([0.004, 0.002, 0.001], Vector3::new(0.0, 0.0, 0.4)),
    )
    .expect("valid");
    let planar: PlanarParticles = belief.sample_planar(SAMPLES, &mut rng(10));
    let fit = planar.fit().expect("particles");
    let marginal = belief.planar();
    let e = relative_frobenius(fit.cov(), marginal.cov());
    assert!(e <= 0.02, "{e}");
    assert!((fit.mean() - marginal.mean()).norm() < 1e-3);
    // As SE(3) particles the yaw spread is the rotation's z variance.
    let fitted3 = planar
        .to_pose_particles()
        .fit_gaussian()
        .expect("particles");
    let ratio = fitted3.cov_rot()[(2, 2)] / belief.cov_rot()[(2, 2)];
    assert!((ratio - 1.0).abs() < 0.02, "{ratio}");
    assert!(
        fitted3.cov_rot()[(0, 0)] < 1e-20,
        "no tilt spread in a planar set"
    );
}

#[test]
fn multimodality_is_detected_and_spread_is_reported() {
    let cov = (
        covariance([0.01, 0.01, 0.02], Vector3::zeros()),
        covariance([0.001, 0.001, 0.001], Vector3::zeros()),
    );
    let mut r = rng(11);
    let mode = |yaw: f64, r: &mut StdRng, n| {
        PoseGaussian::new(pose([0.0, 0.0, 0.0], [0.0, 0.0, yaw]), cov.0, cov.1)
            .expect("valid")
            .sample(n, r)
            .poses()
            .to_vec()
    };
    // Two face alignments 90° apart, 70/30.
    let mut poses = mode(0.0, &mut r, 7000);
    poses.extend(mode(std::f64::consts::FRAC_PI_2, &mut r, 3000));
    let report = Particles::uniform(poses)
        .fit(&FitConfig::default())
        .expect("particles");
    match &report.fitted {
        Fitted::Mixture(components) => {
            assert_eq!(components.len(), 2, "{:?}", report.diagnostics);
            assert!((components[0].weight - 0.7).abs() < 0.02);
            let yaw = log(&components[1].gaussian.mean().rotation).z;
            assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 0.01, "{yaw}");
        }
        Fitted::Gaussian(_) => panic!("two modes not detected: {:?}", report.diagnostics),
    }
    // Three modes 120° apart: no single mean within π/2 of them all.
    let mut poses = mode(0.0, &mut r, 1000);
    poses.extend(mode(2.0 * std::f64::consts::FRAC_PI_3, &mut r, 1000));
    poses.extend(mode(-2.0 * std::f64::consts::FRAC_PI_3, &mut r, 1000));
    let report = Particles::uniform(poses)
        .fit(&FitConfig::default())
        .expect("particles");
    assert!(
        report.diagnostics.spread_beyond_half_pi,
        "{:?}",
        report.diagnostics
    );
    assert!(report.is_multimodal());
    let _ = UnitQuaternion::<f64>::identity();
}

#[test]
fn correlated_compose_within_2_percent_where_the_decoupled_one_is_far_off() {
    // A calibrated camera 1 m from the part: its rotation and position
    // errors compensate at the workspace (cross-correlation −0.9).
    let mut cov = Matrix6::zeros();
    let (sr, st) = (1e-3, 1e-3);
    for i in 0..3 {
        cov[(i, i)] = sr * sr;
        cov[(i + 3, i + 3)] = st * st;
    }
    // δt_x ≈ −δR_y · 1 m and δt_y ≈ +δR_x · 1 m: the part at +z sees little.
    cov[(1, 3)] = -0.9 * sr * st;
    cov[(3, 1)] = -0.9 * sr * st;
    cov[(0, 4)] = 0.9 * sr * st;
    cov[(4, 0)] = 0.9 * sr * st;
    let camera =
        sigmatask::belief::CorrelatedPose::new(pose([0.7, 0.0, 0.7], [0.0, -2.3, 0.0]), cov)
            .expect("valid");
    let part = PoseGaussian::new(
        pose([0.0, 0.0, 1.0], [0.1, 0.0, 0.2]),
        covariance([0.005, 0.005, 0.003], Vector3::zeros()),
        covariance([0.4e-3, 0.4e-3, 1.6e-3], Vector3::zeros()),
    )
    .expect("valid");
    let mut r = rng(77);
    let cameras = camera.sample(SAMPLES, &mut r);
    let parts = part.sample(SAMPLES, &mut r);
    let poses: Vec<Isometry3<f64>> = cameras
        .iter()
        .zip(parts.poses())
        .map(|(c, p)| c * p)
        .collect();
    let predicted = camera.compose(&part);
    let (rot, trans) = empirical(&poses, predicted.mean());
    let (e_rot, e_trans) = (
        relative_frobenius(&rot, predicted.cov_rot()),
        relative_frobenius(&trans, predicted.cov_trans()),
    );
    let decoupled = camera.marginal().compose(&part);
    let e_decoupled = relative_frobenius(&trans, decoupled.cov_trans());
    println!(
        "correlated compose: rotation {:.2} %, translation {:.2} %; decoupled translation {:.1} %",
        e_rot * 100.0,
        e_trans * 100.0,
        e_decoupled * 100.0
    );
    assert!(e_rot < 0.02 && e_trans < 0.02);
    assert!(
        e_decoupled > 0.2,
        "the decoupled compose should be visibly off"
    );
}
