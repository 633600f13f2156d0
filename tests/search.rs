//! Search patterns against their own claims: no gaps on a fine grid, the
//! predicted expected length against a Monte Carlo of hole positions, the
//! circular spiral against its closed form, the fitted pattern against the
//! lower bound, and the clarabel-fitted region against the analytic one.

use nalgebra::{Matrix2, Vector2};
use rand::SeedableRng;
use rand::rngs::StdRng;
use sigmatask::search::pattern::{circular_expected_length, lower_bound_length};
use sigmatask::search::region::coverage_region;
use sigmatask::search::{Ellipse, Pattern};

const W: f64 = 5e-4;

fn belief(ratio: f64) -> Matrix2<f64> {
    // σ2 = 0.5 mm, σ1 = ratio σ2, the major axis turned 30°.
    let (s1, s2) = (0.5e-3 * ratio, 0.5e-3);
    let r = nalgebra::Rotation2::new(30f64.to_radians());
    r.matrix() * Matrix2::new(s1 * s1, 0.0, 0.0, s2 * s2) * r.matrix().transpose()
}

fn brute_force_gap(pattern: &Pattern) -> f64 {
    let region = &pattern.region;
    let n = 120;
    let mut worst: f64 = 0.0;
    for i in 0..=n {
        for j in 0..=n {
            let u = Vector2::new(
                region.major * (2.0 * i as f64 / n as f64 - 1.0),
                region.minor * (2.0 * j as f64 / n as f64 - 1.0),
            );
            let p = region.to_plane(u);
            if !region.contains(p) {
                continue;
            }
            let d = pattern
                .waypoints
                .iter()
                .map(|q| (q - p).norm())
                .fold(f64::INFINITY, f64::min);
            worst = worst.max(d);
        }
    }
    worst
}

#[test]
fn patterns_leave_no_gap_and_cover_the_region_mass() {
    for ratio in [1.0, 2.0, 4.0, 8.0] {
        let cov = belief(ratio);
        let region = Ellipse::sigma(Vector2::new(0.01, -0.02), &cov, 3.0);
        for pattern in [
            Pattern::circular(region, W),
            Pattern::elliptical(region, &cov, W),
        ] {
            let gap = brute_force_gap(&pattern);
            assert!(
                gap <= 0.51 * W,
                "{:?} at σ1/σ2 = {ratio}: gap {gap}",
                pattern.kind
            );
            let coverage = pattern.coverage(&cov);
            assert!(coverage.largest_gap <= 0.51 * W);
            // 3σ holds 1 − e^(−9/2) = 98.89 % of a planar Gaussian.
            assert!(
                (coverage.covered_mass - 0.9889).abs() < 0.005,
                "{}",
                coverage.covered_mass
            );
        }
    }
}

#[test]
fn predicted_expected_lengths_match_monte_carlo_within_5_percent() {
    let mut rng = StdRng::seed_from_u64(9);
    for ratio in [1.0, 4.0, 8.0] {
        let cov = belief(ratio);
        let region = Ellipse::sigma(Vector2::zeros(), &cov, 3.0);
        for pattern in [
            Pattern::circular(region, W),
            Pattern::elliptical(region, &cov, W),
        ] {
            let predicted = pattern.coverage(&cov).expected_length;
            let sampled = pattern.monte_carlo_length(&cov, 20_000, &mut rng);
            let error = (predicted / sampled - 1.0).abs();
            println!(
                "{:?} σ1/σ2 = {ratio}: predicted {:.2} mm, Monte Carlo {:.2} mm",
                pattern.kind,
                predicted * 1e3,
                sampled * 1e3
            );
            assert!(error < 0.05, "{error}");
        }
    }
}

#[test]
fn the_circular_spiral_matches_its_closed_form() {
    // `π E[r²] / w` with the hole inside the 3σ region: in whitened
    // coordinates |z|² is χ²₂ (exponential, mean 2) cut at 9, whose mean is
    // 2 − 9 e^(−9/2) / (1 − e^(−9/2)); each axis has half of it.
    let cut = (-4.5f64).exp();
    let truncation = (2.0 - 9.0 * cut / (1.0 - cut)) / 2.0;
    for ratio in [1.0, 2.0, 4.0] {
        let cov = belief(ratio);
        let region = Ellipse::sigma(Vector2::zeros(), &cov, 3.0);
        let grid = Pattern::circular(region, W).coverage(&cov).expected_length;
        let formula = circular_expected_length(&cov, W) * truncation;
        assert!(
            (grid / formula - 1.0).abs() < 0.02,
            "σ1/σ2 = {ratio}: {grid} vs {formula}"
        );
    }
}

#[test]
fn the_fitted_pattern_beats_the_circular_one_and_stays_near_the_bound() {
    // The targets at σ1/σ2 = 4 and 8; the rest as measured with a
    // few per cent to spare. (The truncation to the 3σ region puts the
    // round belief's spiral under the bound: see the closed-form test.)
    for (ratio, max_over_bound, min_speedup) in [
        (1.0, 1.0, 0.99),
        (2.0, 1.05, 1.15),
        (4.0, 1.15, 1.8),
        (8.0, 1.3, 3.0),
    ] {
        let cov = belief(ratio);
        let region = Ellipse::sigma(Vector2::zeros(), &cov, 3.0);
        let elliptical = Pattern::elliptical(region, &cov, W)
            .coverage(&cov)
            .expected_length;
        let circular = Pattern::circular(region, W).coverage(&cov).expected_length;
        let bound = lower_bound_length(&cov, W);
        println!(
            "σ1/σ2 = {ratio}: elliptical {:.3}× the bound, circular {:.3}×, speed-up {:.2}",
            elliptical / bound,
            circular / bound,
            circular / elliptical
        );
        assert!(
            elliptical / bound <= max_over_bound,
            "{}",
            elliptical / bound
        );
        assert!(
            circular / elliptical >= min_speedup,
            "{}",
            circular / elliptical
        );
    }
}

#[test]
fn the_clarabel_region_of_samples_matches_the_gaussian_level_set() {
    let cov = belief(4.0);
    let centre = Vector2::new(0.002, 0.001);
    let l = cov.cholesky().expect("SPD").l();
    let mut rng = StdRng::seed_from_u64(3);
    let samples: Vec<Vector2<f64>> = (0..5000)
        .map(|_| {
            use rand::RngExt;
            centre
                + l * Vector2::new(
                    rng.sample(rand_distr::StandardNormal),
                    rng.sample(rand_distr::StandardNormal),
                )
        })
        .collect();
    let fitted = coverage_region(&samples, 3.0).expect("solves");
    let analytic = Ellipse::sigma(centre, &cov, 3.0);
    // The samples within 3σ reach out to about 3σ: the enclosing ellipse
    // has the level set's axes within a few per cent.
    assert!(
        (fitted.major / analytic.major - 1.0).abs() < 0.05,
        "{} vs {}",
        fitted.major,
        analytic.major
    );
    assert!(
        (fitted.minor / analytic.minor - 1.0).abs() < 0.05,
        "{} vs {}",
        fitted.minor,
        analytic.minor
    );
    let turn = (fitted.angle - analytic.angle).rem_euclid(std::f64::consts::PI);
    assert!(
        turn.min(std::f64::consts::PI - turn) < 0.02,
        "axes differ by {turn} rad"
    );
    assert!((fitted.centre - centre).norm() < 0.05 * analytic.minor);
    // Every sample within 3σ is inside.
    let inverse = cov.try_inverse().expect("SPD");
    for s in &samples {
        if ((s - centre).transpose() * inverse * (s - centre))[0] <= 9.0 * 0.98 {
            assert!(fitted.contains(*s));
        }
    }
}

#[test]
fn the_feature_offset_belief_matches_monte_carlo() {
    use nalgebra::{Isometry3, Matrix3, Vector3};
    use sigmatask::belief::PoseGaussian;
    use sigmatask::search::relative::feature_offset;
    // obj1 located by the camera; obj2 held 0.2 m above it, both uncertain.
    let target = PoseGaussian::new(
        Isometry3::new(Vector3::new(0.5, -0.08, 0.055), Vector3::z() * 0.3),
        Matrix3::from_diagonal(&Vector3::new(2e-5, 2e-5, 4e-5)),
        Matrix3::from_diagonal(&Vector3::new(2e-6, 1e-6, 2e-6)),
    )
    .expect("valid");
    let moving = PoseGaussian::new(
        Isometry3::new(
            Vector3::new(0.501, -0.079, 0.2),
            Vector3::new(0.0, 0.02, 0.31),
        ),
        Matrix3::from_diagonal(&Vector3::new(1e-5, 3e-5, 2e-5)),
        Matrix3::from_diagonal(&Vector3::new(1e-7, 2e-6, 3e-7)),
    )
    .expect("valid");
    let (pin, hole) = (
        Vector3::new(0.0, 0.0, 0.055),
        Vector3::new(0.0, 0.0, -0.055),
    );
    let predicted = feature_offset(&target, &moving, &pin, &hole);
    let mut rng = StdRng::seed_from_u64(21);
    let n = 100_000;
    let (ts, ms) = (target.sample(n, &mut rng), moving.sample(n, &mut rng));
    let offsets: Vec<Vector2<f64>> = ts
        .poses()
        .iter()
        .zip(ms.poses())
        .map(|(t, m)| {
            let d = t.inverse() * (m * nalgebra::Point3::from(hole)) - nalgebra::Point3::from(pin);
            Vector2::new(d.x, d.y)
        })
        .collect();
    let mean: Vector2<f64> = offsets.iter().sum::<Vector2<f64>>() / n as f64;
    let cov = offsets
        .iter()
        .map(|o| (o - mean) * (o - mean).transpose())
        .sum::<Matrix2<f64>>()
        / n as f64;
    let error = (predicted.cov - cov).norm() / cov.norm();
    println!(
        "offset covariance error {error:.4}, mean error {:.2e} m",
        (predicted.mean - mean).norm()
    );
    assert!(error < 0.03, "{error}");
    assert!((predicted.mean - mean).norm() < 0.05 * cov.trace().sqrt());
    // Why the coupled model: the decoupled one drops the correlation the
    // inverse creates and overstates the relative uncertainty.
    let decoupled = target.inverse().compose(&moving);
    let lever = decoupled.mean().rotation * hole;
    let point_cov = decoupled.cov_trans()
        + sigmatask::belief::so3::hat(&lever)
            * decoupled.cov_rot()
            * sigmatask::belief::so3::hat(&lever).transpose();
    let decoupled_error =
        (point_cov.fixed_view::<2, 2>(0, 0).into_owned() - cov).norm() / cov.norm();
    println!("decoupled model error {decoupled_error:.2}");
    assert!(decoupled_error > 1.0);
}

#[test]
fn a_belief_tighter_than_the_grid_is_found_at_once() {
    // σ = 1 µm: the 3σ region is smaller than a grid cell; its centre
    // stands for it, and the pattern starts there.
    let cov = Matrix2::identity() * 1e-12;
    let region = Ellipse::sigma(Vector2::new(0.1, 0.2), &cov, 3.0);
    for pattern in [
        Pattern::circular(region, W),
        Pattern::elliptical(region, &cov, W),
    ] {
        let coverage = pattern.coverage(&cov);
        assert!(coverage.expected_length < 1e-9, "{coverage:?}");
        assert!(coverage.largest_gap <= W / 2.0, "{coverage:?}");
        assert!(coverage.covered_mass > 0.98, "{coverage:?}");
    }
}
