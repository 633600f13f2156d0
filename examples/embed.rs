//! Embedding sigmatask: a task run in-process against a cell of your own.
//!
//! `BenchCamera` implements the `Cell` trait for a bench with one camera and
//! nothing else: it knows where the parts really are and reports each as a
//! pose estimate with the covariance its (pretend) vendor estimator
//! reports, the estimate drawn from exactly that covariance. Running the
//! task over many seeds shows the beliefs are honest: the NEES of the truth
//! averages its 6 degrees of freedom.
//!
//! Run: `cargo run --release --example embed`

use nalgebra::{Isometry3, Matrix3, Translation3, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use sigmatask::cell::{
    CancelToken, Cell, CellError, CompliantPath, GripOutcome, GroundTruth, GuardedMove,
    GuardedOutcome, Observation, PartGeometry, PathOutcome, Station, StopCondition, Wrench,
};
use sigmatask::exec::{ExecConfig, run};
use std::collections::HashMap;

const TASK: &str = "\
task bench
part obj1 = box(20 mm, 50 mm, 110 mm) fixed
locate obj1 via camera
expect obj1 after locate: sigma(x) <= 3 mm
";

/// A camera 1 m above the bench, with a 2 mm / 5 mrad pose estimator.
struct BenchCamera {
    rng: StdRng,
    clock: f64,
    camera_in_base: Isometry3<f64>,
    truth: HashMap<String, Isometry3<f64>>,
    cov_rot: Matrix3<f64>,
    cov_trans: Matrix3<f64>,
}

impl BenchCamera {
    fn new(seed: u64, camera_in_base: Isometry3<f64>) -> BenchCamera {
        BenchCamera {
            rng: StdRng::seed_from_u64(seed),
            clock: 0.0,
            camera_in_base,
            truth: HashMap::new(),
            cov_rot: Matrix3::identity() * 0.005f64.powi(2),
            cov_trans: Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 4e-6)),
        }
    }

    fn normal(&mut self) -> Vector3<f64> {
        Vector3::from_fn(|_, _| self.rng.sample(rand_distr::StandardNormal))
    }
}

fn no_robot() -> CellError {
    CellError::NotSupported {
        capability: "a robot arm (this bench has only a camera)".to_string(),
    }
}

impl GroundTruth for BenchCamera {
    fn part_in_base(&self, part: &str) -> Option<Isometry3<f64>> {
        self.truth.get(part).copied()
    }

    fn part_in_gripper(&self, _part: &str) -> Option<Isometry3<f64>> {
        None
    }
}

impl Cell for BenchCamera {
    fn name(&self) -> &str {
        "bench camera"
    }

    fn now(&self) -> f64 {
        self.clock
    }

    fn prepare(&mut self, parts: &[PartGeometry]) -> Result<(), CellError> {
        // Each part stands somewhere on the bench, turned about z.
        for part in parts {
            let xy = Vector3::new(
                self.rng.random_range(-0.1..0.1),
                self.rng.random_range(-0.1..0.1),
                0.0,
            );
            let yaw = self.rng.random_range(-0.5..0.5);
            self.truth.insert(
                part.name.clone(),
                Isometry3::new(xy + Vector3::z() * part.size.z / 2.0, Vector3::z() * yaw),
            );
        }
        Ok(())
    }

    fn observe(
        &mut self,
        _camera: &str,
        part: &PartGeometry,
        _hint: Option<&Isometry3<f64>>,
    ) -> Result<Observation, CellError> {
        self.clock += 0.2;
        let truth = self
            .truth
            .get(&part.name)
            .copied()
            .ok_or_else(|| CellError::Device {
                message: format!("{} is not on the bench", part.name),
            })?;
        // The estimate: the true camera-frame pose moved by noise drawn from
        // the covariance the estimator reports (left perturbation).
        let camera_from_part = self.camera_in_base.inverse() * truth;
        let rot = self.cov_rot.cholesky().map(|c| c.l()).unwrap_or_default() * self.normal();
        let trans = self.cov_trans.cholesky().map(|c| c.l()).unwrap_or_default() * self.normal();
        let estimate = Isometry3::from_parts(
            Translation3::from(camera_from_part.translation.vector + trans),
            nalgebra::UnitQuaternion::from_scaled_axis(rot) * camera_from_part.rotation,
        );
        Ok(Observation::Pose {
            camera_from_part: estimate,
            cov_rot: self.cov_rot,
            cov_trans: self.cov_trans,
        })
    }

    fn calibration_stations(
        &mut self,
        _camera: &str,
        _n: usize,
    ) -> Result<Vec<Station>, CellError> {
        Err(no_robot())
    }

    fn move_to(&mut self, _pose: &Isometry3<f64>, _speed: f64) -> Result<(), CellError> {
        Err(no_robot())
    }

    fn guarded_move(&mut self, _motion: &GuardedMove) -> Result<GuardedOutcome, CellError> {
        Err(no_robot())
    }

    fn follow_compliant(
        &mut self,
        _path: &CompliantPath,
        _stop: &StopCondition,
        _cancel: &CancelToken,
    ) -> Result<PathOutcome, CellError> {
        Err(no_robot())
    }

    fn wrench(&mut self) -> Result<Wrench, CellError> {
        Err(no_robot())
    }

    fn tool_pose(&mut self) -> Result<Isometry3<f64>, CellError> {
        Err(no_robot())
    }

    fn open_gripper(&mut self, _width: f64) -> Result<(), CellError> {
        Err(no_robot())
    }

    fn close_gripper(&mut self, _speed: f64, _force: f64) -> Result<GripOutcome, CellError> {
        Err(no_robot())
    }

    fn truth(&self) -> Option<&dyn GroundTruth> {
        Some(self)
    }
}

fn main() {
    let compiled = sigmatask::compile(TASK, None);
    let Some(task) = compiled.task else {
        eprintln!("the task does not check: {:?}", compiled.diagnostics);
        std::process::exit(2);
    };
    // The description says where the camera is and how well that is known:
    // here exactly (the bench camera's own pose is the ground truth).
    let mut description = compiled.cell.clone();
    let camera_in_base = Isometry3::new(
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::x() * std::f64::consts::PI,
    );
    if let Some(camera) = description.cameras.first_mut() {
        camera.base_from_camera =
            Some(sigmatask::cell::description::PoseDescription::from_isometry(&camera_in_base));
        camera.sigma_rot_rad = [0.0; 3];
        camera.sigma_trans_m = [0.0; 3];
    }
    let runs = 200;
    let mut total_nees = 0.0;
    for seed in 0..runs {
        let mut cell = BenchCamera::new(seed, camera_in_base);
        let config = ExecConfig {
            seed,
            ..ExecConfig::default()
        };
        let trace = match run(&task, &description, &mut cell, &config) {
            Ok(trace) => trace,
            Err(error) => {
                eprintln!("error: {error}");
                std::process::exit(2);
            }
        };
        if seed == 0 {
            print!("{}", trace.table());
        }
        total_nees += trace.steps[0].parts["obj1"].nees.unwrap_or(f64::NAN);
    }
    println!(
        "\nmean NEES of the truth over {runs} runs: {:.2} (an honest belief averages 6)",
        total_nees / runs as f64
    );
}
