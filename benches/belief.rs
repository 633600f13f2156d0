//! Benchmarks of the belief math (divan). Run: `cargo bench --bench belief`.

use divan::{Bencher, black_box};
use nalgebra::{Isometry3, Matrix3, Vector3};
use rand::SeedableRng;
use rand::rngs::StdRng;
use sigmatask::belief::{FitConfig, PoseGaussian};

fn main() {
    divan::main();
}

fn belief() -> PoseGaussian {
    PoseGaussian::new(
        Isometry3::new(Vector3::new(0.8, -0.2, 1.1), Vector3::new(0.3, -2.2, 0.4)),
        Matrix3::new(6.4e-3, 1e-4, 0.0, 1e-4, 2.5e-3, 2e-4, 0.0, 2e-4, 1e-2),
        Matrix3::from_diagonal(&Vector3::new(1.6e-5, 4e-6, 3.6e-5)),
    )
    .expect("valid")
}

#[divan::bench]
fn compose_first_order(bencher: Bencher) {
    let (a, b) = (belief(), belief().inverse());
    bencher.bench(|| black_box(&a).compose(black_box(&b)));
}

#[divan::bench]
fn compose_fourth_order(bencher: Bencher) {
    let (a, b) = (belief(), belief().inverse());
    bencher.bench(|| black_box(&a).compose_fourth_order(black_box(&b)));
}

#[divan::bench]
fn inverse(bencher: Bencher) {
    let a = belief();
    bencher.bench(|| black_box(&a).inverse());
}

#[divan::bench]
fn sample_10000(bencher: Bencher) {
    let a = belief();
    let mut rng = StdRng::seed_from_u64(1);
    bencher.bench_local(|| a.sample(10_000, &mut rng));
}

#[divan::bench]
fn fit_gaussian_10000(bencher: Bencher) {
    let particles = belief().sample(10_000, &mut StdRng::seed_from_u64(2));
    bencher.bench(|| black_box(&particles).fit_gaussian());
}

#[divan::bench]
fn fit_with_mixture_test_10000(bencher: Bencher) {
    let particles = belief().sample(10_000, &mut StdRng::seed_from_u64(3));
    let config = FitConfig::default();
    bencher.bench(|| black_box(&particles).fit(&config));
}

#[divan::bench]
fn resample_10000(bencher: Bencher) {
    let mut particles = belief().sample(10_000, &mut StdRng::seed_from_u64(4));
    let log_likelihoods: Vec<f64> = (0..10_000).map(|i| -((i % 97) as f64) * 0.05).collect();
    particles.weights_mut().update(&log_likelihoods);
    let mut rng = StdRng::seed_from_u64(5);
    bencher.bench_local(|| {
        let mut p = particles.clone();
        p.resample(10_000, &mut rng);
        p
    });
}
