//! Embedding sigmatask: a task run in-process against a cell of your own.
//!
//! `BenchCamera` is a bench with one camera and nothing else, so it
//! implements three methods of the `Cell` trait (`name`, `now`, `observe`);
//! every arm, gripper and probe method keeps its default, which answers
//! "not supported". It knows where the part really is and reports it as a
//! pose estimate drawn from the covariance its (pretend) vendor estimator
//! reports. The run returns the trace and every part's final belief; over
//! 200 seeds the NEES of the truth under the final `PoseGaussian` averages
//! its 6 degrees of freedom and 95 % of the truths lie inside the 95 %
//! region (χ²₆ ≤ 12.59): the belief is honest.
//!
//! Run: `cargo run --release --example embed`

use nalgebra::{Isometry3, Matrix3, Translation3, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use sigmatask::cell::PartGeometry;
use sigmatask::{Cell, CellError, ExecConfig, Observation};

const TASK: &str = "\
task bench
part obj1 = box(20 mm, 50 mm, 110 mm) fixed
locate obj1 via camera
expect obj1 after locate: sigma(x) <= 3 mm
";

/// A camera 1 m above the bench, with a 1–2 mm / 5 mrad pose estimator.
struct BenchCamera {
    rng: StdRng,
    clock: f64,
    camera_from_part: Isometry3<f64>,
    cov_rot: Matrix3<f64>,
    cov_trans: Matrix3<f64>,
}

impl Cell for BenchCamera {
    fn name(&self) -> &str {
        "bench camera"
    }

    fn now(&self) -> f64 {
        self.clock
    }

    fn observe(
        &mut self,
        _camera: &str,
        _part: &PartGeometry,
        _hint: Option<&Isometry3<f64>>,
    ) -> Result<Observation, CellError> {
        self.clock += 0.2;
        // The estimate's error drawn from the covariance the vendor reports
        // (left perturbations in the camera frame).
        let mut normal = || Vector3::from_fn(|_, _| self.rng.sample(rand_distr::StandardNormal));
        let rot = self.cov_rot.cholesky().map(|c| c.l()).unwrap_or_default() * normal();
        let trans = self.cov_trans.cholesky().map(|c| c.l()).unwrap_or_default() * normal();
        let truth = self.camera_from_part;
        let seen = Isometry3::from_parts(
            Translation3::from(truth.translation.vector + trans),
            nalgebra::UnitQuaternion::from_scaled_axis(rot) * truth.rotation,
        );
        Ok(Observation::Pose {
            camera_from_part: seen,
            cov_rot: self.cov_rot,
            cov_trans: self.cov_trans,
        })
    }
}

fn main() {
    let mut compiled = sigmatask::compile(TASK, None);
    // The description says where the camera is and how well that is known:
    // here exactly.
    let base_from_camera = Isometry3::new(
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::x() * std::f64::consts::PI,
    );
    if let Some(camera) = compiled.cell.cameras.first_mut() {
        camera.base_from_camera =
            Some(sigmatask::cell::description::PoseDescription::from_isometry(&base_from_camera));
        camera.sigma_rot_rad = [0.0; 3];
        camera.sigma_trans_m = [0.0; 3];
    }
    let base_from_part = Isometry3::translation(0.5, 0.1, 0.055);
    let runs = 200;
    let mut total_nees = 0.0;
    let mut inside = 0;
    for seed in 0..runs {
        let mut cell = BenchCamera {
            rng: StdRng::seed_from_u64(seed),
            clock: 0.0,
            camera_from_part: base_from_camera.inverse() * base_from_part,
            cov_rot: Matrix3::identity() * 0.005f64.powi(2),
            cov_trans: Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 4e-6)),
        };
        let config = ExecConfig {
            seed,
            ..ExecConfig::default()
        };
        let done = match compiled.run(&mut cell, &config) {
            Ok(done) => done,
            Err(error) => {
                eprintln!("error: {error}");
                std::process::exit(2);
            }
        };
        if seed == 0 {
            print!("{}", done.trace.table());
        }
        let Some(obj1) = done.gaussian("obj1") else {
            eprintln!("seed {seed}: no belief about obj1");
            std::process::exit(1);
        };
        let nees = obj1.nees(&base_from_part).0;
        total_nees += nees;
        // The 95 % quantile of χ² with 6 degrees of freedom.
        if nees <= 12.592 {
            inside += 1;
        }
    }
    println!(
        "\nover {runs} runs, the truth under the final belief: mean NEES {:.2} (honest: 6), {:.1} % inside the 95 % region (honest: 95 %)",
        total_nees / runs as f64,
        100.0 * inside as f64 / runs as f64
    );
}
