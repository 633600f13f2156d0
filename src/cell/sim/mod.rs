//! The simulated cell: a physically simulated assembly cell on rapier3d,
//! the built-in default. It stands in for the paper's platform (a Denso
//! VS060 arm, a Robotiq 2F-85 gripper, an ATI Gamma F/T sensor, an Ensenso
//! N35 3D camera on a tripod) and is the ground truth every belief is
//! judged against. The only module that imports rapier; `convert.rs` is the
//! one place that converts between nalgebra and rapier's glam types.
//!
//! What is physical and what is modelled:
//! - parts, table, pins and holes are colliders (holes are compounds of
//!   convex wedges, so the clearance is physical); the gripper's pads push,
//!   turn and squeeze parts by contact; a pressed part drops into a hole;
//! - the wrist is kinematic; the hand hangs on it through a compliant joint
//!   (lateral springs, z stiff or pressing with a force-limited motor);
//! - after a closing, the grasped part is welded to the hand where the
//!   squeeze left it (no slip in the grasp, measured ≤ 1 µm in SIMULATION.md);
//! - the wrist force sensor reads the force through the compliant joint
//!   (the motors' law applied to the hand's displacement), tared at the start
//!   of each contact motion, plus its noise; the torque from the impulses
//!   of the joint's locked rotations (half of them: see `wrist_torque`);
//! - the arm rests the description's `robot.settle_s` before each motion
//!   (the tare) and after each free move, as the searches' predicted times
//!   count;
//! - the camera reports pose estimates drawn from the covariance it reports
//!   (in the camera frame: depth worse than lateral), and the camera's true
//!   pose differs from the described one by a draw from the described
//!   hand-eye covariance, once per run.
//!
//! A run is reproducible from its seed: same seed, same world, same trace.

mod contacts;
mod convert;
mod world;

use crate::cell::description::{CameraDescription, CellDescription};
use crate::cell::*;
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::collections::HashMap;
use world::{SimWorld, ZMode};

/// Where the tool waits when the cell starts: 0.3 m above the table, pointing down.
fn park_pose() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.4, 0.0, 0.3),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// Time one camera acquisition and pose estimation takes (s).
const OBSERVE_TIME: f64 = 0.5;
/// The most a closing may take (s).
const CLOSE_TIMEOUT: f64 = 3.0;
/// How long a guarded move takes to reach its speed (s).
const ACCELERATION_TIME: f64 = 0.05;
/// How fast a compliant path closes the gap between the tool and its path
/// (s), and the most the wrist leads the path by to do it (m): 1 mm is
/// 15 N at the default lateral stiffness, under the cell's force limits.
const TRACKING_TIME_S: f64 = 0.05;
const MAX_LEAD_M: f64 = 1.0e-3;

/// The simulated cell.
pub struct SimCell {
    description: CellDescription,
    rng: StdRng,
    world: Option<SimWorld>,
    /// The cameras' true poses in the base.
    cameras: HashMap<String, Isometry3<f64>>,
    /// Point-cloud cameras' true intrinsics (focal, principal point; px):
    /// their calibration is off by a draw of its stated uncertainty.
    intrinsics: HashMap<String, ([f64; 2], [f64; 2])>,
    /// Time spent outside physics steps (camera acquisitions), s.
    idle: f64,
    /// The force-sensor bias removed by the last tare (tool frame, N).
    tare: Vector3<f64>,
    /// The torque bias removed by the last tare (tool frame, N·m).
    tare_torque: Vector3<f64>,
    /// The run's largest force, speed and search excursion so far.
    extremes: Extremes,
    /// The hand's position after the last physics step (for its speed).
    last_hand: Option<Vector3<f64>>,
    /// The seed of this run's table: its true height and tilts.
    table_seed: u64,
    /// Each part's box (full sides, m), for which part the jaws close on.
    bounds: HashMap<String, (Vector3<f64>, Vector3<f64>)>,
}

fn standard_normal(rng: &mut StdRng) -> Vector3<f64> {
    Vector3::from_fn(|_, _| rng.sample(rand_distr::StandardNormal))
}

/// A draw `L z` from a covariance (`L Lᵀ = Σ`, eigen-decomposition).
fn draw(rng: &mut StdRng, cov: &Matrix3<f64>) -> Vector3<f64> {
    let eigen = nalgebra::SymmetricEigen::new(*cov);
    let z = standard_normal(rng);
    eigen.eigenvectors
        * eigen
            .eigenvalues
            .map(|l| l.max(0.0).sqrt())
            .component_mul(&z)
}

/// `pose` moved by a world-side perturbation drawn from the covariances.
fn perturbed(
    rng: &mut StdRng,
    pose: &Isometry3<f64>,
    cov_rot: &Matrix3<f64>,
    cov_trans: &Matrix3<f64>,
) -> Isometry3<f64> {
    let rot = draw(rng, cov_rot);
    let trans = draw(rng, cov_trans);
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + trans),
        UnitQuaternion::from_scaled_axis(rot) * pose.rotation,
    )
}

/// The noise covariances of a camera's pose estimates (camera frame).
fn camera_noise(camera: &CameraDescription) -> (Matrix3<f64>, Matrix3<f64>) {
    camera.estimate_noise()
}

impl SimCell {
    /// A simulated cell for a description, with the run's seed.
    pub fn new(description: &CellDescription, seed: u64) -> SimCell {
        SimCell {
            description: description.clone(),
            rng: StdRng::seed_from_u64(seed ^ 0x5eed_5eed_5eed_5eed),
            world: None,
            cameras: HashMap::new(),
            intrinsics: HashMap::new(),
            idle: 0.0,
            tare: Vector3::zeros(),
            tare_torque: Vector3::zeros(),
            extremes: Extremes::default(),
            last_hand: None,
            table_seed: seed ^ 0x7ab1_e7ab_1e7a_b1e7,
            bounds: HashMap::new(),
        }
    }

    /// How this run's table stands off its description: a rigid motion of
    /// the nominal world (the described height and level), drawn from the
    /// description's σ about its centre. Parts on the table, clamped ones
    /// included, move with it; the cameras do not.
    fn table_motion(&self) -> Isometry3<f64> {
        let Some(table) = &self.description.table else {
            return Isometry3::identity();
        };
        let mut rng = StdRng::seed_from_u64(self.table_seed);
        let z = standard_normal(&mut rng);
        let centre = Vector3::new(table.centre_xy_m[0], table.centre_xy_m[1], 0.0);
        let tilt =
            UnitQuaternion::from_scaled_axis(Vector3::new(z.x, z.y, 0.0) * table.sigma_tilt_rad);
        let up = table.height_m + table.sigma_height_m * z.z;
        // Tilted about the centre, then up to its height.
        Isometry3::from_parts(Translation3::from(centre + Vector3::z() * up), tilt)
            * Isometry3::from_parts(Translation3::from(-centre), UnitQuaternion::identity())
    }

    fn world(&mut self) -> Result<&mut SimWorld, CellError> {
        self.world.as_mut().ok_or_else(|| CellError::Device {
            message: "the simulated cell was not prepared".to_string(),
        })
    }

    /// One physics step with the wrist at `target`; a force beyond the safety
    /// limit is a fault.
    fn step_to(&mut self, target: &Isometry3<f64>) -> Result<(), CellError> {
        let limit = self.description.limits.max_force_n;
        let tare = self.tare;
        let dt = self.dt();
        let world = self.world()?;
        world.set_wrist_target(target);
        world.step();
        let force = (world.wrist_force() - tare).norm();
        let hand = world.hand_pose().translation.vector;
        if let Some(last) = self.last_hand {
            let speed = (hand - last).norm() / dt;
            self.extremes.max_tool_speed_m_s = self.extremes.max_tool_speed_m_s.max(speed);
        }
        self.last_hand = Some(hand);
        self.extremes.max_contact_force_n = self.extremes.max_contact_force_n.max(force);
        if force > limit {
            return Err(CellError::ForceLimit {
                measured: force,
                limit,
            });
        }
        Ok(())
    }

    /// A motion's cancel token, checked between physics steps.
    fn cancelled(&self, cancel: &CancelToken) -> Result<(), CellError> {
        if cancel.is_cancelled() {
            return Err(CellError::Cancelled);
        }
        Ok(())
    }

    fn check_speed(&self, speed: f64) -> Result<(), CellError> {
        let limit = self.description.limits.max_speed_m_s;
        if !(speed > 0.0 && speed <= limit) {
            return Err(CellError::SpeedLimit {
                commanded: speed,
                limit,
            });
        }
        Ok(())
    }

    fn check_workspace(pose: &Isometry3<f64>) -> Result<(), CellError> {
        let p = pose.translation.vector;
        if !(p.x > -0.1 && p.x < 1.1 && p.y.abs() < 0.6 && p.z > -0.01 && p.z < 0.8) {
            return Err(CellError::Workspace {
                xyz: [p.x, p.y, p.z],
            });
        }
        Ok(())
    }

    /// The steps of one rest (the description's `robot.settle_s`).
    fn settle_steps(&self) -> usize {
        (self.description.robot.settle_s / self.dt()).round() as usize
    }

    /// Zeroes the force sensor at rest.
    fn tare_sensor(&mut self) -> Result<(), CellError> {
        let steps = self.settle_steps();
        let world = self.world()?;
        let wrist = world.wrist_pose();
        for _ in 0..steps {
            world.set_wrist_target(&wrist);
            world.step();
        }
        let (force, torque) = (world.wrist_force(), world.wrist_torque());
        self.tare = force;
        self.tare_torque = torque;
        Ok(())
    }

    fn sensor_wrench(&mut self) -> Result<Wrench, CellError> {
        let sigma = self.description.force_sensor.force_sigma_n;
        let tare = self.tare;
        let force = self.world()?.wrist_force() - tare;
        let noise = standard_normal(&mut self.rng) * sigma;
        let torque = self.world()?.wrist_torque() - self.tare_torque;
        let torque_noise =
            standard_normal(&mut self.rng) * self.description.force_sensor.torque_sigma_nm;
        Ok(Wrench {
            force: force + noise,
            torque: torque + torque_noise,
        })
    }

    /// A camera's true pose and its description.
    fn camera(&self, name: &str) -> Result<(Isometry3<f64>, CameraDescription), CellError> {
        let missing = || CellError::NotSupported {
            capability: format!("a camera named `{name}`"),
        };
        let pose = *self.cameras.get(name).ok_or_else(missing)?;
        let description = self.description.camera(name).cloned().ok_or_else(missing)?;
        Ok((pose, description))
    }

    /// The pose the robot reports for the hand at `hand`: off by its
    /// repeatability.
    fn reported(&mut self, hand: &Isometry3<f64>) -> Isometry3<f64> {
        let sigma = self.description.robot.repeatability_m;
        let error = standard_normal(&mut self.rng) * sigma;
        Isometry3::from_parts(
            Translation3::from(hand.translation.vector + error),
            hand.rotation,
        )
    }

    fn dt(&self) -> f64 {
        self.description.sim.dt_s
    }

    /// Default placement of parts without one: a row along y at x = 0.5 m.
    fn placement(&mut self, index: usize, part: &PartGeometry) -> Isometry3<f64> {
        let (mean_xy, yaw, sigma_xy, sigma_yaw) = match self
            .description
            .placements
            .iter()
            .find(|p| p.part == part.name)
        {
            Some(p) => (
                p.xy_m,
                p.yaw_deg.to_radians(),
                p.sigma_xy_m,
                p.sigma_yaw_deg.to_radians(),
            ),
            None => (
                [0.5, -0.15 + 0.1 * index as f64],
                0.0,
                0.005,
                3f64.to_radians(),
            ),
        };
        let noise = standard_normal(&mut self.rng);
        Isometry3::new(
            Vector3::new(
                mean_xy[0] + sigma_xy * noise.x,
                mean_xy[1] + sigma_xy * noise.y,
                -part.bounds().0.z,
            ),
            Vector3::z() * (yaw + sigma_yaw * noise.z),
        )
    }
}

impl SimCell {
    /// What a stereo camera sees of `part`: a ray per `stride` pixels over
    /// the part's image, cast in the world with the camera's true pose and
    /// true intrinsics; where it first meets the part, the depth gets the
    /// camera's noise (σ growing with depth²), and the point is reported as
    /// the camera computes it, with its nominal calibration.
    fn point_cloud(
        &mut self,
        camera: &str,
        base_from_camera: &Isometry3<f64>,
        cloud: &crate::cell::description::CloudDescription,
        part: &PartGeometry,
        truth: &Isometry3<f64>,
    ) -> Result<Observation, CellError> {
        let (focal, principal) = self
            .intrinsics
            .get(camera)
            .copied()
            .unwrap_or((cloud.focal_px, cloud.principal_px));
        let camera_from_part = base_from_camera.inverse() * truth;
        // The part's image: its bounds, grown by its tallest pin.
        let reach = part
            .features
            .iter()
            .filter(|f| f.shape == FeatureShape::Pin)
            .map(|f| f.length)
            .fold(0.0, f64::max);
        let (lo, hi) = part.bounds();
        let (lo, hi) = (lo - Vector3::repeat(reach), hi + Vector3::repeat(reach));
        let (mut u0, mut u1, mut v0, mut v1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for i in 0..8 {
            let corner = Vector3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            let p = camera_from_part * nalgebra::Point3::from(corner);
            if p.z <= 1e-3 {
                return Err(CellError::NotSupported {
                    capability: format!(
                        "seeing `{}`, which is behind camera `{camera}`",
                        part.name
                    ),
                });
            }
            let (u, v) = (
                focal[0] * p.x / p.z + principal[0],
                focal[1] * p.y / p.z + principal[1],
            );
            (u0, u1, v0, v1) = (u0.min(u), u1.max(u), v0.min(v), v1.max(v));
        }
        let [width, height] = cloud.resolution_px.map(|r| r as f64);
        let (u0, u1) = (
            u0.max(0.0).floor() as usize,
            u1.min(width - 1.0).ceil().max(0.0) as usize,
        );
        let (v0, v1) = (
            v0.max(0.0).floor() as usize,
            v1.min(height - 1.0).ceil().max(0.0) as usize,
        );
        let stride = cloud.stride_px.max(1);
        let origin = base_from_camera.translation.vector;
        let mut points = Vec::new();
        for v in (v0..=v1).step_by(stride) {
            for u in (u0..=u1).step_by(stride) {
                let (uf, vf) = (u as f64, v as f64);
                let ray = Vector3::new(
                    (uf - principal[0]) / focal[0],
                    (vf - principal[1]) / focal[1],
                    1.0,
                );
                let direction = base_from_camera.rotation * ray.normalize();
                let hit = self.world()?.cast_ray(&origin, &direction, 5.0);
                let Some((distance, Some(name))) = hit else {
                    continue;
                };
                if name != part.name {
                    continue;
                }
                let depth = distance * ray.normalize().z;
                let noisy = depth
                    + cloud.depth_sigma_m
                        * depth
                        * depth
                        * self.rng.sample::<f64, _>(rand_distr::StandardNormal);
                points.push(nalgebra::Point3::new(
                    noisy * (uf - cloud.principal_px[0]) / cloud.focal_px[0],
                    noisy * (vf - cloud.principal_px[1]) / cloud.focal_px[1],
                    noisy,
                ));
            }
        }
        Ok(Observation::PointCloud {
            points_in_camera: points,
            intrinsics: Intrinsics {
                focal: cloud.focal_px,
                principal: cloud.principal_px,
                focal_sigma: cloud.focal_sigma_px,
                principal_sigma: cloud.principal_sigma_px,
            },
            depth_sigma: cloud.depth_sigma_m,
        })
    }
}

impl GroundTruth for SimCell {
    fn part_in_base(&self, part: &str) -> Option<Isometry3<f64>> {
        self.world.as_ref()?.part_pose(part)
    }

    fn camera_in_base(&self, camera: &str) -> Option<Isometry3<f64>> {
        self.cameras.get(camera).copied()
    }

    fn part_in_gripper(&self, part: &str) -> Option<Isometry3<f64>> {
        let world = self.world.as_ref()?;
        match &world.weld {
            Some((held, _)) if held == part => {
                Some(world.hand_pose().inverse() * world.part_pose(part)?)
            }
            _ => None,
        }
    }
}

impl Cell for SimCell {
    fn name(&self) -> &str {
        "sim"
    }

    fn now(&self) -> f64 {
        self.world.as_ref().map_or(0.0, |w| w.time) + self.idle
    }

    fn prepare(&mut self, parts: &[PartGeometry]) -> Result<(), CellError> {
        let settings = self.description.sim.clone();
        let opening = self.description.gripper.max_opening_m;
        let mut world = SimWorld::new(&settings, &park_pose(), opening);
        let table = self.table_motion();
        world.set_table(&table);
        for (index, part) in parts.iter().enumerate() {
            self.bounds.insert(part.name.clone(), part.bounds());
            let pose = table * self.placement(index, part);
            world
                .add_part(part, &pose, &settings)
                .map_err(|e| CellError::NotSupported {
                    capability: format!("building part `{}`: {e}", part.name),
                })?;
        }
        // The cameras stand where the description says, up to its own
        // uncertainty: the hand-eye error of this run.
        for camera in self.description.cameras.clone() {
            let described = camera
                .base_from_camera
                .map(|p| p.isometry())
                .unwrap_or_else(Isometry3::identity);
            let (cov_rot, cov_trans) = camera.covariances();
            let truth = perturbed(&mut self.rng, &described, &cov_rot, &cov_trans);
            self.cameras.insert(camera.name.clone(), truth);
            if let Some(cloud) = &camera.cloud {
                let mut off = |nominal: [f64; 2], sigma: [f64; 2]| {
                    let z = standard_normal(&mut self.rng);
                    [nominal[0] + sigma[0] * z.x, nominal[1] + sigma[1] * z.y]
                };
                let focal = off(cloud.focal_px, cloud.focal_sigma_px);
                let principal = off(cloud.principal_px, cloud.principal_sigma_px);
                self.intrinsics
                    .insert(camera.name.clone(), (focal, principal));
            }
        }
        // Let the parts settle on the table.
        for _ in 0..200 {
            world.set_wrist_target(&park_pose());
            world.step();
        }
        self.world = Some(world);
        Ok(())
    }

    fn observe(
        &mut self,
        camera: &str,
        part: &PartGeometry,
        _hint: Option<&Isometry3<f64>>,
    ) -> Result<Observation, CellError> {
        let (base_from_camera, description) = self.camera(camera)?;
        let truth = self
            .world()?
            .part_pose(&part.name)
            .ok_or_else(|| CellError::Device {
                message: format!("`{}` is not in the cell", part.name),
            })?;
        self.idle += OBSERVE_TIME;
        if let Some(cloud) = &description.cloud {
            return self.point_cloud(camera, &base_from_camera, cloud, part, &truth);
        }
        let (cov_rot, cov_trans) = camera_noise(&description);
        let camera_from_part = perturbed(
            &mut self.rng,
            &(base_from_camera.inverse() * truth),
            &cov_rot,
            &cov_trans,
        );
        Ok(Observation::Pose {
            camera_from_part,
            cov_rot,
            cov_trans,
        })
    }

    fn calibration_stations(&mut self, camera: &str, n: usize) -> Result<Vec<Station>, CellError> {
        let (base_from_camera, description) = self.camera(camera)?;
        let (cov_rot, cov_trans) = camera_noise(&description);
        let robot_sigma = self.description.robot.position_sigma_m;
        let robot_rot = self.description.robot.orientation_sigma_rad;
        // The pattern rides 0.1 m out along the tool's z.
        let gripper_from_pattern = Isometry3::translation(0.0, 0.0, 0.1);
        let mut stations = Vec::with_capacity(n);
        for _ in 0..n {
            let position = Vector3::new(
                self.rng.random_range(0.3..0.6),
                self.rng.random_range(-0.2..0.2),
                self.rng.random_range(0.2..0.45),
            );
            let tilt = Vector3::new(
                self.rng.random_range(-0.5..0.5),
                self.rng.random_range(-0.5..0.5),
                self.rng.random_range(-1.5..1.5),
            );
            let gripper = Isometry3::from_parts(
                Translation3::from(position),
                UnitQuaternion::from_scaled_axis(tilt) * park_pose().rotation,
            );
            let pattern = base_from_camera.inverse() * gripper * gripper_from_pattern;
            self.idle += OBSERVE_TIME;
            stations.push(Station {
                base_from_gripper: perturbed(
                    &mut self.rng,
                    &gripper,
                    &(Matrix3::identity() * robot_rot * robot_rot),
                    &(Matrix3::identity() * robot_sigma * robot_sigma),
                ),
                camera_from_pattern: perturbed(&mut self.rng, &pattern, &cov_rot, &cov_trans),
            });
        }
        Ok(stations)
    }

    fn move_to(
        &mut self,
        base_from_tool: &Isometry3<f64>,
        speed: f64,
        cancel: &CancelToken,
    ) -> Result<(), CellError> {
        self.check_speed(speed)?;
        Self::check_workspace(base_from_tool)?;
        let start = self.world()?.wrist_pose();
        let distance = (base_from_tool.translation.vector - start.translation.vector).norm();
        let angle = start.rotation.angle_to(&base_from_tool.rotation);
        // A minimum-jerk profile whose peak speed is `speed` (rotations at
        // 1 rad/s): no step in velocity for the compliance to ring on.
        let duration = 1.875 * (distance / speed).max(angle);
        let steps = (duration / self.dt()).ceil().max(1.0) as usize;
        self.tare = Vector3::zeros();
        self.tare_sensor()?;
        for i in 1..=steps {
            let t = i as f64 / steps as f64;
            let s = t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
            let target = start.lerp_slerp(base_from_tool, s);
            self.step_to(&target)?;
            self.cancelled(cancel)?;
        }
        for _ in 0..self.settle_steps() {
            self.step_to(base_from_tool)?;
        }
        Ok(())
    }

    fn guarded_move(
        &mut self,
        motion: &GuardedMove,
        cancel: &CancelToken,
    ) -> Result<GuardedOutcome, CellError> {
        self.check_speed(motion.speed)?;
        self.tare_sensor()?;
        let start = self.world()?.wrist_pose();
        let threshold = stop_force(&motion.stop).unwrap_or(f64::INFINITY);
        let timeout = stop_timeout(&motion.stop).unwrap_or(f64::INFINITY);
        let direction = motion.direction.into_inner();
        let dt = self.dt();
        let t0 = self.now();
        let mut travelled: f64 = 0.0;
        let mut elapsed: f64 = 0.0;
        while travelled < motion.travel {
            // Up to speed over 50 ms: a step in velocity would read as a force.
            elapsed += dt;
            let speed = motion.speed * (elapsed / ACCELERATION_TIME).min(1.0);
            travelled = (travelled + speed * dt).min(motion.travel);
            let target = Isometry3::from_parts(
                Translation3::from(start.translation.vector + direction * travelled),
                start.rotation,
            );
            Self::check_workspace(&target)?;
            self.step_to(&target)?;
            self.cancelled(cancel)?;
            let wrench = self.sensor_wrench()?;
            let hand = self.world()?.hand_pose();
            // The resisting force along the motion, in the base frame.
            let resisting = -(hand.rotation * wrench.force).dot(&direction);
            if resisting > threshold {
                let reported = self.reported(&hand);
                return Ok(GuardedOutcome::Contact {
                    base_from_tool: reported,
                    wrench,
                    travelled,
                });
            }
            if self.now() - t0 > timeout {
                return Err(CellError::Timeout {
                    after: self.now() - t0,
                    limit: timeout,
                });
            }
        }
        let hand = self.world()?.hand_pose();
        Ok(GuardedOutcome::NoContact {
            base_from_tool: self.reported(&hand),
        })
    }

    fn follow_compliant(
        &mut self,
        path: &CompliantPath,
        stop: &StopCondition,
        cancel: &CancelToken,
    ) -> Result<PathOutcome, CellError> {
        self.check_speed(path.speed)?;
        if path.press_force > self.description.limits.max_force_n {
            return Err(CellError::ForceLimit {
                measured: path.press_force,
                limit: self.description.limits.max_force_n,
            });
        }
        self.tare_sensor()?;
        let start = self.world()?.wrist_pose();
        let tool_z = start.rotation * Vector3::z();
        if tool_z.dot(&path.press_axis.into_inner()) < 0.999 {
            return Err(CellError::NotSupported {
                capability: "pressing along an axis other than the tool's z".to_string(),
            });
        }
        self.world()?.set_z_mode(ZMode::Press(path.press_force));
        let dt = self.dt();
        let t0 = self.now();
        // Let the press settle, then measure depth from there.
        for _ in 0..100 {
            self.step_to(&start)?;
        }
        let reference = self.world()?.hand_pose().translation.vector.dot(&tool_z);
        // Where the tool should be on the path, and how far the wrist leads
        // it: the waypoints are the tool's, and the compliant wrist drags the
        // hand behind by friction over stiffness (0.4–0.7 mm at 10 N on the
        // hexagon, more than its 0.25 mm clearance). The arm reads the
        // tool's position and closes the gap with integral action, bounded.
        let mut along = start.translation.vector;
        let mut lead = Vector3::zeros();
        let lateral = |v: Vector3<f64>| v - tool_z * v.dot(&tool_z);
        let mut outcome = None;
        'path: for (index, waypoint) in path.waypoints_in_base.iter().enumerate() {
            // Waypoints are positions in the plane; the wrist keeps its height.
            let goal = Vector3::new(waypoint.x, waypoint.y, start.translation.z);
            loop {
                if cancel.is_cancelled() {
                    outcome = Some(Err(CellError::Cancelled));
                    break 'path;
                }
                let to_goal = goal - along;
                let reached = to_goal.norm() <= path.speed * dt;
                along = if reached {
                    goal
                } else {
                    along + to_goal.normalize() * path.speed * dt
                };
                let wrist = Isometry3::from_parts(Translation3::from(along + lead), start.rotation);
                self.step_to(&wrist)?;
                let wrench = self.sensor_wrench()?;
                let hand = self.world()?.hand_pose();
                lead += lateral(along - hand.translation.vector) * (dt / TRACKING_TIME_S);
                if lead.norm() > MAX_LEAD_M {
                    lead *= MAX_LEAD_M / lead.norm();
                }
                let offset = hand.translation.vector - start.translation.vector;
                let excursion = (offset - tool_z * offset.dot(&tool_z)).norm();
                self.extremes.max_search_excursion_m =
                    self.extremes.max_search_excursion_m.max(excursion);
                let depth = hand.translation.vector.dot(&tool_z) - reference;
                let elapsed = self.now() - t0;
                if let Some(reason) = fired(stop, depth, &wrench, elapsed) {
                    outcome = Some(Ok(PathOutcome::Stopped {
                        at_index: index,
                        base_from_tool: hand,
                        wrench,
                        reason,
                    }));
                    break 'path;
                }
                if reached {
                    break;
                }
            }
        }
        let hand = self.world()?.hand_pose();
        // Back to stiff, with the wrist where the hand is (no jerk).
        let world = self.world()?;
        world.set_wrist_target(&hand);
        world.step();
        world.set_z_mode(ZMode::Stiff);
        outcome.unwrap_or(Ok(PathOutcome::Completed {
            base_from_tool: hand,
        }))
    }

    /// Where the hand is, as the arm reads it: consistently (its
    /// repeatability is µm). Its absolute error does not show: the cameras
    /// and the table are stated in the arm's own frame (hand-eye
    /// calibration, a survey with the probe), where it cancels.
    fn tool_pose(&mut self) -> Result<Isometry3<f64>, CellError> {
        self.world().map(|w| w.hand_pose())
    }

    fn open_gripper(&mut self, width: f64) -> Result<(), CellError> {
        let wrist = self.world()?.wrist_pose();
        let world = self.world()?;
        world.unweld();
        world.drive_pads(-0.05, 40.0);
        let target = width.min(self.description.gripper.max_opening_m);
        for _ in 0..2000 {
            let world = self.world()?;
            if world.finger_width() >= target - 1e-4 {
                break;
            }
            self.step_to(&wrist)?;
        }
        // Hold open without pushing further than asked.
        self.world()?.drive_pads(0.0, 40.0);
        Ok(())
    }

    fn close_gripper(&mut self, speed: f64, force: f64) -> Result<GripOutcome, CellError> {
        let gripper = &self.description.gripper;
        if force < gripper.min_force_n || force > gripper.max_force_n {
            return Err(CellError::ForceLimit {
                measured: force,
                limit: gripper.max_force_n,
            });
        }
        let sigma = gripper.width_sigma_m;
        let wrist = self.world()?.wrist_pose();
        self.world()?.drive_pads(speed, force);
        let dt = self.dt();
        let window = (0.02 / dt).ceil() as usize;
        let mut history: Vec<f64> = Vec::new();
        let mut elapsed = 0.0;
        while elapsed < CLOSE_TIMEOUT {
            self.step_to(&wrist)?;
            elapsed += dt;
            let width = self.world()?.finger_width();
            history.push(width);
            if history.len() > window && (history[history.len() - 1 - window] - width).abs() < 1e-6
            {
                break;
            }
        }
        // Let the squeeze settle.
        for _ in 0..100 {
            self.step_to(&wrist)?;
        }
        let world = self.world()?;
        let width = world.finger_width();
        let measured = width + sigma * self.rng.sample::<f64, _>(rand_distr::StandardNormal);
        if width < 1e-3 {
            return Ok(GripOutcome::Empty { width: measured });
        }
        // The part between the pads: the one whose box holds the TCP (a
        // part set down on another stands over it, centre over centre).
        let bounds = self.bounds.clone();
        let world = self.world()?;
        let tcp = world.hand_pose().translation.vector;
        let held = world
            .parts
            .keys()
            .filter_map(|name| {
                let pose = world.part_pose(name)?;
                let local = pose.inverse_transform_point(&tcp.into()).coords;
                let (lo, hi) = bounds.get(name)?;
                let inside = (0..3).all(|k| local[k] >= lo[k] - 3e-3 && local[k] <= hi[k] + 3e-3);
                inside.then(|| (name.clone(), (local - (lo + hi) / 2.0).norm()))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(name, _)| name);
        match held {
            Some(name) => {
                self.world()?.weld(&name);
                Ok(GripOutcome::Holding { width: measured })
            }
            None => Ok(GripOutcome::Empty { width: measured }),
        }
    }

    fn deploy_probe(&mut self, deployed: bool) -> Result<(), CellError> {
        let probe = self.description.probe.clone();
        self.world()?.set_probe(
            deployed,
            probe.tip_radius_m,
            probe.tip_offset_m,
            probe.tip_friction,
        );
        Ok(())
    }

    fn extremes(&self) -> Option<Extremes> {
        Some(self.extremes)
    }

    fn truth(&self) -> Option<&dyn GroundTruth> {
        Some(self)
    }
}

/// The force threshold of a stop condition, if it has one.
fn stop_force(stop: &StopCondition) -> Option<f64> {
    match stop {
        StopCondition::ForceAbove { newtons } => Some(*newtons),
        StopCondition::Any(all) => all.iter().filter_map(stop_force).reduce(f64::min),
        _ => None,
    }
}

/// The timeout of a stop condition, if it has one.
fn stop_timeout(stop: &StopCondition) -> Option<f64> {
    match stop {
        StopCondition::Timeout { seconds } => Some(*seconds),
        StopCondition::Any(all) => all.iter().filter_map(stop_timeout).reduce(f64::min),
        _ => None,
    }
}

/// Which stop condition fires now, if any. `depth` is how far the hand has
/// sunk along the press axis since the press settled.
fn fired(stop: &StopCondition, depth: f64, wrench: &Wrench, elapsed: f64) -> Option<StopReason> {
    match stop {
        StopCondition::DepthDrop { metres } => {
            (depth > *metres).then_some(StopReason::DepthDrop { metres: depth })
        }
        StopCondition::ForceAbove { newtons } => {
            let force = wrench.force.norm();
            (force > *newtons).then_some(StopReason::ForceAbove { newtons: force })
        }
        StopCondition::ForceBand { min, max, .. } => {
            let f = -wrench.force.z;
            (f >= *min && f <= *max).then_some(StopReason::ForceBand)
        }
        StopCondition::Timeout { seconds } => {
            (elapsed > *seconds).then_some(StopReason::Timeout { seconds: elapsed })
        }
        StopCondition::Any(all) => all.iter().find_map(|s| fired(s, depth, wrench, elapsed)),
    }
}
