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

/// Ten parts standing on the table, as located: the table's plane.
fn standing(i: usize) -> (PoseGaussian, sigmatask::estimate::surface::Plane) {
    let mean = Isometry3::new(
        Vector3::new(0.4 + 0.02 * i as f64, -0.1 + 0.02 * i as f64, 0.056),
        Vector3::new(0.004, -0.003, 0.3 * i as f64),
    );
    let located = PoseGaussian::new(
        mean,
        Matrix3::from_diagonal(&Vector3::new(2.5e-5, 2.5e-5, 1.6e-5)),
        Matrix3::from_diagonal(&Vector3::new(2e-6, 2e-6, 2.5e-6)),
    )
    .expect("valid");
    let plane = sigmatask::estimate::surface::Plane {
        point: Vector3::new(mean.translation.x, mean.translation.y, 0.0),
        normal: Vector3::z(),
        sigma_height: 1e-4,
        sigma_tilt: 3e-4,
    };
    (located, plane)
}

/// The belief store's update after `locate` for ten parts on the table:
/// the face, the NIS gate and the Kalman update of each.
#[divan::bench]
fn table_fusion_ten_parts(bencher: Bencher) {
    use sigmatask::estimate::surface::{Face, Rest};
    let parts: Vec<_> = (0..10).map(standing).collect();
    let half = Vector3::new(0.01, 0.025, 0.055);
    bencher.bench(|| {
        parts
            .iter()
            .map(|(located, plane)| {
                let (face, _) = Face::lowest(located.mean(), &half, &plane.normal);
                Rest::new(located, face, *plane).posterior(located)
            })
            .collect::<Vec<_>>()
    });
}

/// One part's 5 000 joint draws conditioned on the table (what a grasp and
/// an insertion do to draws made through a shared camera).
#[divan::bench]
fn table_conditioned_draws_5000(bencher: Bencher) {
    use sigmatask::estimate::surface::{Face, Rest};
    let (located, plane) = standing(3);
    let (face, _) = Face::lowest(
        located.mean(),
        &Vector3::new(0.01, 0.025, 0.055),
        &plane.normal,
    );
    let rest = Rest::new(&located, face, plane);
    let draws = located.sample(5000, &mut StdRng::seed_from_u64(1));
    bencher.bench(|| {
        let mut rng = StdRng::seed_from_u64(2);
        draws
            .poses()
            .iter()
            .map(|d| rest.condition_draw(d, &mut rng))
            .collect::<Vec<_>>()
    });
}
