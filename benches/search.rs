//! Benchmarks of the search patterns (divan). Run: `cargo bench --bench search`.

use divan::{Bencher, black_box};
use nalgebra::{Matrix2, Vector2};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use sigmatask::search::region::coverage_region;
use sigmatask::search::{Ellipse, Pattern};

fn main() {
    divan::main();
}

const W: f64 = 5e-4;

fn belief() -> Matrix2<f64> {
    Matrix2::new(4e-6, 0.0, 0.0, 0.25e-6) // σ1/σ2 = 4
}

/// 5 000 draws of the belief.
fn samples(seed: u64) -> Vec<Vector2<f64>> {
    let l = belief().cholesky().map(|c| c.l()).unwrap_or_default();
    let mut rng = StdRng::seed_from_u64(seed);
    let mut normal = || -> f64 { rng.sample(rand_distr::StandardNormal) };
    (0..5000)
        .map(|_| l * Vector2::new(normal(), normal()))
        .collect()
}

/// The region of 5 000 belief samples (clarabel), then the fitted pattern.
#[divan::bench(sample_count = 20)]
fn fit_pattern_to_5000_samples(bencher: Bencher) {
    let (cov, samples) = (belief(), samples(1));
    bencher.bench(|| {
        let region = coverage_region(black_box(&samples), 3.0).expect("solves");
        Pattern::elliptical(region, &cov, W)
    });
}

#[divan::bench]
fn enclosing_ellipse_of_the_3_sigma_samples(bencher: Bencher) {
    let samples = samples(2);
    bencher.bench(|| coverage_region(black_box(&samples), 3.0));
}

#[divan::bench]
fn coverage_analysis(bencher: Bencher) {
    let cov = belief();
    let pattern = Pattern::elliptical(Ellipse::sigma(Vector2::zeros(), &cov, 3.0), &cov, W);
    bencher.bench(|| black_box(&pattern).coverage(&cov));
}
